"""Symmetric tensors stored as their upper triangle (6 channels) mirrored into full (C, 3, 3) arrays.

A mesh's accumulator holds ``m v (x) v`` and the fabric as 6 channels (the upper triangle, :data:`SYM6`);
the fields want (C, 3, 3). NumPy's fancy indexing of the strided accumulator columns costs ~0.1 s per
tensor on a 3-D grid of 8e5 cells (memory traffic of the whole row), a compiled loop ~10 ms; small meshes
stay in NumPy so that a small job (the demo) never compiles it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["COMPILE_ABOVE", "SYM6", "mirror", "mirror_all"]

FloatArray = NDArray[np.float64]

#: cells above which the mirror runs compiled
COMPILE_ABOVE = 1 << 17

#: the upper-triangle components (a, b) of a symmetric tensor stored in 6 channels, in channel order
SYM6: tuple[tuple[int, int], ...] = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
#: the stored channel of each of the 9 entries (C order) of the (3, 3) tensor
_SYM_TO_FULL = np.array([SYM6.index((min(a, b), max(a, b))) for a in range(3) for b in range(3)], dtype=np.int64)
_compiled: list[Callable[..., Any]] = []


def _mirror_loop(v: FloatArray, out: FloatArray, w: FloatArray, out_w: FloatArray) -> None:
    # ``w`` (the second tensor, mirrored in the same pass over the cells) has as many rows as ``v``, or none
    two = w.shape[0] == v.shape[0]
    for c in range(v.shape[0]):
        out[c, 0, 0] = v[c, 0]
        out[c, 0, 1] = out[c, 1, 0] = v[c, 1]
        out[c, 0, 2] = out[c, 2, 0] = v[c, 2]
        out[c, 1, 1] = v[c, 3]
        out[c, 1, 2] = out[c, 2, 1] = v[c, 4]
        out[c, 2, 2] = v[c, 5]
        if two:
            out_w[c, 0, 0] = w[c, 0]
            out_w[c, 0, 1] = out_w[c, 1, 0] = w[c, 1]
            out_w[c, 0, 2] = out_w[c, 2, 0] = w[c, 2]
            out_w[c, 1, 1] = w[c, 3]
            out_w[c, 1, 2] = out_w[c, 2, 1] = w[c, 4]
            out_w[c, 2, 2] = w[c, 5]


def mirror(v: FloatArray) -> FloatArray:
    """(C, 3, 3) symmetric tensors from their upper triangles ``v`` ((C, 6), any strides; in :data:`SYM6` order,
    which the compiled loop spells out). The same numbers either way (copies only)."""
    return mirror_all(v)[0]


def mirror_all(v: FloatArray, *more: FloatArray) -> tuple[FloatArray, ...]:
    """:func:`mirror` of ``v`` and of each of ``more``: compiled, two tensors of the same cells with the same
    strides (an accumulator's momentum flux and fabric) are mirrored in one pass over the cells (the
    accumulator's rows read once: ~0.01 s less on 8e5 cells)."""
    n = v.shape[0]
    if n <= COMPILE_ABOVE:
        return tuple(x[:, _SYM_TO_FULL].reshape(n, 3, 3) for x in (v, *more))
    if not _compiled:
        import numba

        _compiled.append(numba.njit(cache=True, nogil=True)(_mirror_loop))
    outs: list[FloatArray] = []
    todo = [v, *more]
    while todo:
        a = todo.pop(0)
        b = todo.pop(0) if todo and todo[0].shape == a.shape and todo[0].strides == a.strides else a[:0]
        oa, ob = np.empty((n, 3, 3)), np.empty((b.shape[0], 3, 3))
        _compiled[0](a, oa, b, ob)
        outs += [oa, ob] if b.shape[0] else [oa]
    return tuple(outs)
