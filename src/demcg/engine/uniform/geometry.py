"""Index arithmetic shared by the uniform-grid loops: the cells within reach of a point or a segment.

All compiled (numba); the small ones are ``inline="always"`` (no compilation of their own). The axis ranges
stay separate functions compiled without ``fastmath``, so that the cells a loop visits never depend on the
floating-point flags of the loop that asks.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .. import kfuncs as kf
from .records import Grid, Images

#: every axis resolved (the 3-D paths)
ALL3 = np.ones(3, dtype=np.bool_)


@njit(cache=True)
def axis_range(lo_coord: float, hi_coord: float, reach: float, glo: float, gh: float, n: int) -> tuple[int, int]:
    """Cells [i0, i1] (clipped) whose extent may lie within ``reach`` of [lo_coord, hi_coord]."""
    i0 = int(math.floor((lo_coord - reach - glo) / gh))
    i1 = int(math.floor((hi_coord + reach - glo) / gh))
    if i0 < 0:
        i0 = 0
    if i1 > n - 1:
        i1 = n - 1
    return i0, i1


@njit(cache=True)
def mercury_axis_range(lo_coord: float, hi_coord: float, c: float, glo: float, gh: float,
                       n: int) -> tuple[int, int]:
    """Cells [i0, i1] MercuryCG visits for a contact spanning [lo_coord, hi_coord] along one axis.

    MercuryCG (CG::evaluateContact) evaluates a contact only at the cells whose centre lies within the
    cutoff ``c`` of the bounding box of its end points (in cell-index units: ``i > lo - c`` and
    ``i <= hi + c`` with ``lo``, ``hi`` the end points' fractional centre indices). Its Gauss stress
    weight reaches ``c sqrt(2)`` from the segment ends, so this clips it (the ``"mercurycg"`` visiting
    rule of :mod:`demcg.engine.dispatch`).
    """
    if n == 1:
        return 0, 0
    inv = 1.0 / gh
    lo_i = (lo_coord - glo) * inv - 0.5
    hi_i = (hi_coord - glo) * inv - 0.5
    ck = c * inv
    i0 = int(math.floor(max(0.0, lo_i - ck + 1.0)))
    i1 = min(n, int(math.floor(hi_i + ck + 1.0))) - 1
    return i0, i1


@njit(cache=True, inline="always")
def image_point(pos: np.ndarray, im: Images, r: int) -> tuple[float, float, float]:
    """The position of image ``r`` of a point: its item's position plus the image's shift [m] (inlined into
    the drivers, which are compiled without ``fastmath``: plain IEEE sums)."""
    m = im.item[r]
    return pos[m, 0] + im.shift[r, 0], pos[m, 1] + im.shift[r, 1], pos[m, 2] + im.shift[r, 2]


@njit(cache=True, inline="always")
def load_segment(a0: np.ndarray, e0: np.ndarray, vals: np.ndarray, im: Images, r: int, a: np.ndarray,
                 e: np.ndarray, v: np.ndarray) -> None:
    """Image ``r`` of a segment into ``a`` (start plus the image's shift), ``e`` (vector) and ``v`` (values),
    as :func:`image_point`."""
    m = im.item[r]
    for k in range(3):
        a[k] = a0[m, k] + im.shift[r, k]
        e[k] = e0[m, k]
    for k in range(vals.shape[1]):
        v[k] = vals[m, k]


@njit(cache=True, inline="always")
def segment_box(a: np.ndarray, e: np.ndarray, c: float, g: Grid, res: np.ndarray, ibuf: np.ndarray) -> bool:
    """Cell ranges ``ibuf[k] = (first, last)`` within ``c`` of the segment a -> a + e along each axis with
    ``res[k]`` (0, 0 along the others); False if the segment's footprint misses the grid."""
    for k in range(3):
        if res[k]:
            j0, j1 = axis_range(min(a[k], a[k] + e[k]), max(a[k], a[k] + e[k]), c, g.lo[k], g.h[k], g.n[k])
            if j1 < j0:
                return False
            ibuf[k, 0] = j0
            ibuf[k, 1] = j1
        else:
            ibuf[k, 0] = 0
            ibuf[k, 1] = 0
    return True


@njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def column_range(dx: float, dy: float, ex: float, ey: float, c2: float, zlo: float, zhi: float, gz: float,
                 hz: float, k0: int, k1: int) -> tuple[int, int]:
    """Cells [k0, k1] of the z-column at (dx, dy) from a segment's start that may lie within the cutoff
    (c^2 = ``c2``) of the segment (its x-y projection (ex, ey), z extent [zlo, zhi]); k1 < k0 if none."""
    exy2 = ex * ex + ey * ey
    t = min(max((dx * ex + dy * ey) / exy2, 0.0), 1.0) if exy2 > 0.0 else 0.0
    qx = dx - t * ex
    qy = dy - t * ey
    dxy2 = qx * qx + qy * qy
    if dxy2 >= c2:
        return k0, k0 - 1
    rz = math.sqrt(c2 - dxy2)
    ihz = 1.0 / hz
    return (max(k0, int(math.floor((zlo - rz - gz) * ihz - 0.5))),
            min(k1, int(math.floor((zhi + rz - gz) * ihz - 0.5)) + 1))


@njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def interior_run(dx: float, dy: float, ex: float, ey: float, ez: float, c2in: float, gz0: float, ihz: float,
                 k0: int, k1: int) -> tuple[int, int]:
    """Cells [kA, kB] of the column [k0, k1] at (dx, dy) from a segment's start (e its vector) whose centres
    lie within the cutoff of both segment ends, from spheres of squared radius ``c2in`` (the cutoff's,
    shrunk by 1e-10 so that rounding can only move a cell out of the run); kB < kA if none. ``gz0`` is the
    grid's lower z minus the segment start's, ``ihz`` 1 / (cell height)."""
    r0 = c2in - dx * dx - dy * dy
    r1 = c2in - (dx - ex) * (dx - ex) - (dy - ey) * (dy - ey)
    if r0 > 0.0 and r1 > 0.0:
        r0 = math.sqrt(r0)
        r1 = math.sqrt(r1)
        ka = max(k0, int(math.ceil((max(-r0, ez - r1) - gz0) * ihz - 0.5)))
        kb = min(k1, int(math.floor((min(r0, ez + r1) - gz0) * ihz - 0.5)))
        if kb >= ka:
            return ka, kb
    return k0, k0 - 1


@njit(cache=True, inline="always", fastmath=True)
def segment_frame(e: np.ndarray, w: float, A: float) -> tuple[float, float, float, float, float, float, float]:
    """A segment's length L, unit vector (nx, ny, nz), 1 / 2w^2, 1 / (sqrt(2) w) and the closed form's
    prefactor A w sqrt(pi / 2) / L (A the kernel's normalisation) for the point-mode Gaussian paths."""
    L = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    return L, e[0] / L, e[1] / L, e[2] / L, 0.5 / (w * w), 1.0 / (kf.SQRT2 * w), A * w * kf.SQRT_PI_2 / L


@njit(cache=True, inline="always", fastmath=True)
def add_row(accf: np.ndarray, base: int, wgt: float, v: np.ndarray) -> None:
    """``accf[base:base + len(v)] += wgt * v``."""
    for q in range(v.shape[0]):
        accf[base + q] += wgt * v[q]


@njit(cache=True, inline="always", fastmath=True)
def add9(accf: np.ndarray, base: int, wgt: float, v0: float, v1: float, v2: float, v3: float, v4: float,
         v5: float, v6: float, v7: float, v8: float) -> None:
    """Add ``wgt * v`` to the nine channels at ``accf[base:base + 9]`` (unsigned indices, no wrap-around code)."""
    ub = np.uint64(base)
    accf[ub] += wgt * v0
    accf[ub + np.uint64(1)] += wgt * v1
    accf[ub + np.uint64(2)] += wgt * v2
    accf[ub + np.uint64(3)] += wgt * v3
    accf[ub + np.uint64(4)] += wgt * v4
    accf[ub + np.uint64(5)] += wgt * v5
    accf[ub + np.uint64(6)] += wgt * v6
    accf[ub + np.uint64(7)] += wgt * v7
    accf[ub + np.uint64(8)] += wgt * v8
