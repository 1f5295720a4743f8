"""Compiled geometry and deposit loops for unstructured meshes (numba): point location, segment clipping.

* :mod:`.cells`: the cells as triangulated boundaries, their bounding boxes and bin grid, and the exact
  membership test (parity of ray crossings with half-open tie rules: every point in exactly one cell);
* :mod:`.locate`: :class:`CellLocator` and :func:`locate_points`;
* :mod:`.clip`: :func:`clip_segments` (segments split exactly among the cells they cross),
  :func:`split_periodic` and :func:`wrap_points`;
* :mod:`.deposit`: :func:`deposit_heaviside` (exact cell binning) and :func:`deposit_smooth` (kernels at
  the cell centres).

:mod:`demcg.engine.dispatch` chooses between the two deposits.
"""

from .cells import _in_cell, triangulate_faces
from .clip import clip_segments, split_periodic, wrap_points
from .deposit import CONTACT_MODES, deposit_heaviside, deposit_smooth
from .locate import CellLocator, locate_points

__all__ = [
    "CellLocator",
    "triangulate_faces",
    "locate_points",
    "clip_segments",
    "split_periodic",
    "wrap_points",
    "deposit_heaviside",
    "deposit_smooth",
    "CONTACT_MODES",
    "_in_cell",
]
