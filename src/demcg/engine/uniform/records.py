"""The small typed records the compiled uniform-grid loops take instead of long argument lists.

They are ``NamedTuple`` s, which numba passes as plain structs (no boxing inside compiled code): a loop
reads ``g.lo[k]`` as it read ``glo[k]``. The kernel itself travels as its float64 parameter vector ``p``
(layout and named indices in :mod:`demcg.engine.kfuncs`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["Grid", "Out", "Images"]


class Grid(NamedTuple):
    """A uniform grid as the loops see it: cells ``lo + (i + 1/2) h`` along each axis.

    Averaged axes have one cell (``n[k] == 1``, ``res[k]`` False); items' coordinates along them are
    ignored and their extent enters through ``inv_vavg``.
    """

    lo: NDArray[np.float64]  #: (3,) lower corner [m]
    h: NDArray[np.float64]  #: (3,) cell sizes [m]
    n: NDArray[np.int64]  #: (3,) cell counts (1 along averaged axes)
    res: NDArray[np.bool_]  #: (3,) resolved (not averaged) axes
    dim: int  #: number of resolved axes, D
    inv_vavg: float  #: 1 / (product of the averaged axes' extents) [1/m^(3-D)]


class Out(NamedTuple):
    """Where a loop adds: the flat C-order accumulator ``(nx * ny * nz * nch,)`` of one channel group."""

    flat: NDArray[np.float64]  #: the accumulator, cell after cell, ``nch`` channels each
    nch: int  #: channels per cell
    ch0: int  #: first channel the items' values go to


class Images(NamedTuple):
    """The items' periodic images, sorted into blocks of cells (see :mod:`.schedule`)."""

    item: NDArray[np.int64]  #: (K,) item row of each image, sorted by block, then by cell
    shift: NDArray[np.float64]  #: (K, 3) periodic shift of each image [m]
    start: NDArray[np.int64]  #: (blocks + 1,) first image of each block
