"""Compiled deposit loops on uniform (regular, axis-aligned) grids.

Items are points (particles, contact points) carrying K values each, or segments (contact branch
vectors) carrying 9 values each; each is added with its kernel weight to the cells within the kernel's
support, found by index arithmetic (cost O(items x cells in the support), memory O(items + grid)).

* :mod:`.schedule`: periodic images, blocks, the four colours and the threads (numpy, no compilation);
* :mod:`.points`, :mod:`.segments`, :mod:`.gauss_segments`, :mod:`.mercury_segments`: one compiled loop per
  deposit rule, each with its driver; :mod:`demcg.engine.dispatch` picks the rule, so a call compiles only
  the loop it uses (:mod:`.mercury_segments` also holds MercuryCG's periodic-face emulation);
* :mod:`.geometry`: the cells within reach of an item; :mod:`.simd`: LLVM intrinsics, erf/exp polynomials;
* :mod:`.records`: the typed records the loops take (:class:`Grid`, :class:`Out`, :class:`Images`).

:func:`deposit_points` and :func:`deposit_segments` schedule a batch of items and run one driver over it.
Accumulator layout: C order over the cells ``(ix, iy, iz)``, then the channels.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .. import kfuncs as kf
from .records import Grid, Images, Out
from .schedule import images, run, slab_axis
from .simd import ERF_POLY_DEG, ERF_POLY_XMAX, POLY_MIN_L, _erf_poly, _exp_poly, erf_poly_coeffs

__all__ = ["Grid", "Out", "Images", "Loop", "deposit_points", "deposit_segments", "segment_reach", "ERF_POLY_DEG",
           "ERF_POLY_XMAX", "POLY_MIN_L", "erf_poly_coeffs", "_erf_poly", "_exp_poly"]

FloatArray = NDArray[np.float64]


def segment_reach(p: FloatArray) -> float:
    """How far a segment's weight reaches from it [m]: the cutoff (sqrt(2) cutoffs for MercuryCG's Gauss
    formula)."""
    c = float(p[kf.P_CUTOFF])
    return c * math.sqrt(2.0) if p[kf.P_MERCURY] != 0.0 else c


class Loop(NamedTuple):
    """A compiled driver ``driver(*data, out, g, p, images, blocks, scratch, *extra)`` and the factory of its
    per-thread scratch, ``scratch(maxc, n_values)`` (``maxc`` cells per axis at most in a footprint)."""

    driver: Callable[..., None]
    scratch: Callable[[int, int], Any]


def deposit_points(loop: Loop, extra: Sequence[Any], pos: FloatArray, vals: FloatArray, out: Out, g: Grid,
                   p: FloatArray, periodic: NDArray[np.bool_], period: FloatArray) -> None:
    """Add ``vals[m, :] * G(x_cell - pos[m])`` to ``out`` for every point m (and its periodic images) with
    ``loop`` (a driver of :mod:`.points`)."""
    c = float(p[kf.P_CUTOFF])
    sa = slab_axis(g)
    sw = int(math.ceil(2.0 * c / g.h[sa])) + 2
    im, nb1, nb2, maxc = images(pos, pos, c, 2.0 * c, g, periodic, period, sa, sw)
    run(loop.driver, (pos, vals, out, g, p), im, lambda: loop.scratch(maxc, vals.shape[1]), extra, nb1, nb2)


def deposit_segments(loop: Loop, extra: Sequence[Any], a0: FloatArray, e0: FloatArray, vals: FloatArray, out: Out,
                     g: Grid, p: FloatArray, periodic: NDArray[np.bool_], period: FloatArray) -> None:
    """Add ``vals[m, :] * int_0^1 G(x_cell - a0[m] - s e0[m]) ds`` to ``out`` for every segment m (``e0`` zero
    along averaged axes) with ``loop`` (a driver of :mod:`.segments`, :mod:`.gauss_segments` or
    :mod:`.mercury_segments`)."""
    c = segment_reach(p)
    sa = slab_axis(g)
    emax = np.abs(e0).max(axis=0)  # the longest extent along each axis
    sw = int(math.ceil((2.0 * c + float(emax[sa])) / g.h[sa])) + 2
    cmax = a0 + e0
    cmin = np.minimum(a0, cmax)
    np.maximum(a0, cmax, out=cmax)
    span = 2.0 * c + float(emax.max())
    im, nb1, nb2, maxc = images(cmin, cmax, c, span, g, periodic, period, sa, sw)
    run(loop.driver, (a0, e0, vals, out, g, p), im, lambda: loop.scratch(maxc, vals.shape[1]), extra, nb1, nb2)
