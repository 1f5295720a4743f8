"""Continuum fields derived from the engine's kernel-weighted sums.

* :mod:`demcg.fields.vocab`: the vocabulary (names, units, kinds, components, sign conventions; the table of
  every derived field and its definition);
* :mod:`demcg.fields.derive`: :func:`derive`, every field from a :class:`~demcg.engine.sums.Sums`;
* :mod:`demcg.fields.core`: :class:`Fields`, the result of a coarse-graining on a mesh, and its outputs.

All names are re-exported here (``from demcg.fields import Fields, FIELD_NAMES, derive``).
"""

from __future__ import annotations

from .core import Fields, kernel_metadata
from .derive import derive
from .vocab import (
    AXES,
    CSV_SYM_ORDER,
    DESCRIPTION,
    FIELD_KIND,
    FIELD_NAMES,
    SIGNS,
    STRESSES,
    UNITS,
    VTK_SYM_ORDER,
    check_names,
    check_sign,
    components,
    in_plane_axes,
    sign_label,
)

__all__ = [
    "Fields", "FIELD_NAMES", "FIELD_KIND", "UNITS", "DESCRIPTION", "SIGNS", "STRESSES", "AXES", "VTK_SYM_ORDER",
    "CSV_SYM_ORDER", "derive", "check_names", "check_sign", "kernel_metadata", "sign_label", "in_plane_axes",
    "components",
]
