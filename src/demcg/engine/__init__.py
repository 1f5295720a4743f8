"""The compiled coarse-graining loops (numba): deposit particles and contact segments; no I/O.

* :mod:`.sums`: :class:`Sums`, the output contract of every mesh's ``deposit``;
* :mod:`.items`: snapshot -> weighted points and segments (numpy), the accumulator channel layout;
* :mod:`.kfuncs`: scalar kernel mathematics (numba), shared with :mod:`demcg.kernels`;
* :mod:`.dispatch`: the one table that picks the loop for a mesh, kernel, item and visiting rule;
* :mod:`.uniform`: the deposit loops on uniform grids (numba, parallel, race-free block colouring);
* :mod:`.unstructured`: point location, segment clipping and deposits on unstructured meshes;
* :mod:`.jit`: the status line shown while numba compiles (first run on a machine).

Importing this package imports none of them (nor numba): the names below load their module on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["Sums", "SUM_NAMES", "CHANNELS", "N_CHANNELS", "Items", "prepare_items", "sums_from_acc"]

_HOME = {"Sums": "sums", "SUM_NAMES": "sums", "CHANNELS": "items", "N_CHANNELS": "items", "Items": "items",
         "prepare_items": "items", "sums_from_acc": "items"}


def __getattr__(name: str) -> Any:
    if name in _HOME:
        return getattr(importlib.import_module(f".{_HOME[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
