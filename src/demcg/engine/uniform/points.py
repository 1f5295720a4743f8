"""Point items on uniform grids: each point's K values added with its kernel weight to the cells in reach.

One compiled function per deposit rule (:mod:`demcg.engine.dispatch` picks it), each with its driver
``run_*`` that walks one thread's list of blocks (:mod:`.schedule`): a call compiles only the rule it uses.

* ``bin``: Heaviside cell binning (the cell holding the point);
* ``cell``: cell-mode kernels (products of per-axis cell averages, box cutoff);
* ``sphere``: point-mode kernels on any grid (kernel at the cell centres, spherical cutoff; the Gaussian as
  products of per-axis factors);
* ``gauss3``: the point-mode Gaussian with all three axes resolved (per-axis factors by recurrence).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from .. import kfuncs as kf
from .geometry import add_row, axis_range, image_point
from .records import Grid, Images, Out
from .simd import _fma20, _fma_run13, _fma_run20, _fman


# ------------------------------------------------------------------------------------------- items
@njit(cache=True, fastmath=True)
def point_bin(y0: float, y1: float, y2: float, v: np.ndarray, out: Out, g: Grid) -> None:
    """Add ``v / V_cell`` to the cell holding the point (a point on the grid's upper face counts in the last
    cell; points outside are dropped)."""
    y = (y0, y1, y2)
    base = 0
    for k in range(3):
        i = 0
        if g.res[k]:
            t = (y[k] - g.lo[k]) / g.h[k]
            i = int(math.floor(t))
            if i == g.n[k] and t <= g.n[k] * (1.0 + 1e-12):
                i = g.n[k] - 1
            if i < 0 or i >= g.n[k]:
                return
        base = base * g.n[k] + i
    wgt = g.inv_vavg
    for k in range(3):
        if g.res[k]:
            wgt /= g.h[k]
    add_row(out.flat, base * out.nch + out.ch0, wgt, v)


@njit(cache=True, fastmath=True)
def point_cell(y0: float, y1: float, y2: float, v: np.ndarray, out: Out, g: Grid, p: np.ndarray,
               buf: np.ndarray, ibuf: np.ndarray) -> None:
    """Cell-mode kernel: products of the per-axis cell averages of the 1-D kernel (``buf[k, 1, :]``)."""
    y = (y0, y1, y2)
    c = p[kf.P_CUTOFF]
    for k in range(3):
        if g.res[k]:
            i0, i1 = axis_range(y[k], y[k], c, g.lo[k], g.h[k], g.n[k])
            ibuf[k, 0] = i0
            ibuf[k, 1] = i1
            f_prev = kf.cdf1p(p, g.lo[k] + i0 * g.h[k] - y[k])
            for i in range(i0, i1 + 1):
                f_next = kf.cdf1p(p, g.lo[k] + (i + 1) * g.h[k] - y[k])
                buf[k, 1, i - i0] = (f_next - f_prev) / g.h[k]
                f_prev = f_next
        else:
            ibuf[k, 0] = 0
            ibuf[k, 1] = 0
            buf[k, 0, 0] = 0.0
            buf[k, 1, 0] = 1.0
    kv = v.shape[0]
    # flat unsigned indices: no negative-index wrap-around code in the accumulation (about 1.4x faster)
    nch = np.uint64(out.nch)
    sj = np.uint64(g.n[2]) * nch
    si = np.uint64(g.n[1]) * sj
    uch0 = np.uint64(out.ch0)
    ukv = np.uint64(kv)
    accf = out.flat
    ax0 = ibuf[0, 0]
    ax1 = ibuf[1, 0]
    ax2 = ibuf[2, 0]
    gx = buf[0, 1]
    gy = buf[1, 1]
    gz = buf[2, 1]
    for i in range(ibuf[0, 0], ibuf[0, 1] + 1):
        a = i - ax0
        for j in range(ibuf[1, 0], ibuf[1, 1] + 1):
            b = j - ax1
            fxy = gx[a] * gy[b] * g.inv_vavg
            if fxy == 0.0:
                continue
            k0 = ibuf[2, 0]
            k1 = ibuf[2, 1]
            if k1 < k0:
                continue
            base = np.uint64(i) * si + np.uint64(j) * sj + np.uint64(k0) * nch + uch0
            for kk in range(k0, k1 + 1):
                wgt = fxy * gz[kk - ax2]
                if wgt != 0.0:
                    if kv == 20:
                        _fma20(accf, base, wgt, v)  # type: ignore[call-arg]
                    else:
                        for q in range(ukv):
                            accf[base + q] += wgt * v[q]
                base += nch


@njit(cache=True, fastmath=True)
def point_sphere(y0: float, y1: float, y2: float, v: np.ndarray, out: Out, g: Grid, p: np.ndarray,
                 buf: np.ndarray, ibuf: np.ndarray) -> None:
    """Point-mode kernel at the cell centres within the cutoff sphere; the Gaussian as the product of its
    per-axis factors ``buf[k, 1, :]`` (``buf[k, 0, :]`` the squared per-axis offsets)."""
    y = (y0, y1, y2)
    c = p[kf.P_CUTOFF]
    w = p[kf.P_WIDTH]
    kind = int(p[kf.P_KIND])
    gauss = kind == kf.KIND_GAUSS
    for k in range(3):
        if g.res[k]:
            i0, i1 = axis_range(y[k], y[k], c, g.lo[k], g.h[k], g.n[k])
            ibuf[k, 0] = i0
            ibuf[k, 1] = i1
            for i in range(i0, i1 + 1):
                u = g.lo[k] + (i + 0.5) * g.h[k] - y[k]
                buf[k, 0, i - i0] = u * u
                if gauss:
                    buf[k, 1, i - i0] = math.exp(-0.5 * u * u / (w * w))
        else:
            ibuf[k, 0] = 0
            ibuf[k, 1] = 0
            buf[k, 0, 0] = 0.0
            buf[k, 1, 0] = 1.0
    c2 = c * c
    A = p[kf.P_NORM + g.dim] * g.inv_vavg
    nch = np.uint64(out.nch)
    sj = np.uint64(g.n[2]) * nch
    si = np.uint64(g.n[1]) * sj
    uch0 = np.uint64(out.ch0)
    ukv = np.uint64(v.shape[0])
    accf = out.flat
    ax0 = ibuf[0, 0]
    ax1 = ibuf[1, 0]
    ax2 = ibuf[2, 0]
    ux = buf[0, 0]
    uy = buf[1, 0]
    uz = buf[2, 0]
    gx = buf[0, 1]
    gy = buf[1, 1]
    gz = buf[2, 1]
    for i in range(ibuf[0, 0], ibuf[0, 1] + 1):
        a = i - ax0
        for j in range(ibuf[1, 0], ibuf[1, 1] + 1):
            b = j - ax1
            rxy = ux[a] + uy[b]
            if rxy >= c2:
                continue
            fxy = gx[a] * gy[b]
            k0 = ibuf[2, 0]
            k1 = ibuf[2, 1]
            if g.res[2]:
                rz = math.sqrt(c2 - rxy)
                k0 = max(k0, int(math.floor((y[2] - rz - g.lo[2]) / g.h[2] - 0.5)))
                k1 = min(k1, int(math.floor((y[2] + rz - g.lo[2]) / g.h[2] - 0.5)) + 1)
            if k1 < k0:
                continue
            base = np.uint64(i) * si + np.uint64(j) * sj + np.uint64(k0) * nch + uch0
            if gauss:
                fa = A * fxy
                for kk in range(k0, k1 + 1):
                    cidx = kk - ax2
                    if rxy + uz[cidx] < c2:
                        wgt = fa * gz[cidx]
                        for q in range(ukv):
                            accf[base + q] += wgt * v[q]
                    base += nch
            else:
                for kk in range(k0, k1 + 1):
                    r2 = rxy + uz[kk - ax2]
                    if r2 < c2:
                        wgt = A * kf.profile(kind, math.sqrt(r2), c, w)
                        for q in range(ukv):
                            accf[base + q] += wgt * v[q]
                    base += nch


@njit(cache=True, fastmath=True, error_model="numpy")
def point_gauss3(y0: float, y1: float, y2: float, v: np.ndarray, out: Out, g: Grid, p: np.ndarray,
                 buf: np.ndarray, ibuf: np.ndarray) -> None:
    """Point-mode truncated Gaussian of one point on a grid with all three axes resolved.

    The same weights as :func:`point_sphere` (products of per-axis factors inside the cutoff sphere), with
    the per-axis factors from a recurrence (exponent quadratic in the cell index; restarted every 16 cells)
    and the values added along each column's run of cells inside the sphere with ``v`` in registers for the
    common 20-value rows (particles) and MercuryCG's 13 (:data:`~.simd._fma_run20`, ``_fma_run13``), other
    rows four values at a time (:func:`~.simd._fman`): the same numbers, cell by cell, as a per-cell test.
    """
    c = p[kf.P_CUTOFF]
    w = p[kf.P_WIDTH]
    c2 = c * c
    inv2w2 = 0.5 / (w * w)
    y = (y0, y1, y2)
    glo = g.lo
    gh = g.h
    gn = g.n
    for k in range(3):
        hk = gh[k]
        i0, i1 = axis_range(y[k], y[k], c, glo[k], hk, gn[k])
        if i1 < i0:
            return
        ibuf[k, 0] = i0
        ibuf[k, 1] = i1
        qk = math.exp(-2.0 * hk * hk * inv2w2)
        u0 = glo[k] + (i0 + 0.5) * hk - y[k]
        t = 0.0
        r = 0.0
        for i in range(i0, i1 + 1):
            m = i - i0
            u = u0 + m * hk
            if (m & 15) == 0:
                t = math.exp(-u * u * inv2w2)
                r = math.exp(-(2.0 * u * hk + hk * hk) * inv2w2)
            buf[k, 0, m] = u * u
            buf[k, 1, m] = t
            t *= r
            r *= qk
    A = p[kf.P_NORM + 3] * g.inv_vavg
    kv = v.shape[0]
    nch = out.nch
    accf = out.flat
    sj = gn[2] * nch
    si = gn[1] * sj
    ax0 = ibuf[0, 0]
    ax1 = ibuf[1, 0]
    kz0 = ibuf[2, 0]
    kz1 = ibuf[2, 1]
    ux = buf[0, 0]
    uy = buf[1, 0]
    uz = buf[2, 0]
    gx = buf[0, 1]
    gy = buf[1, 1]
    gz = buf[2, 1]
    ihz = 1.0 / gh[2]
    for i in range(ax0, ibuf[0, 1] + 1):
        a = i - ax0
        for j in range(ax1, ibuf[1, 1] + 1):
            b = j - ax1
            rxy = ux[a] + uy[b]
            if rxy >= c2:
                continue
            fa = A * gx[a] * gy[b]
            rz = math.sqrt(c2 - rxy)
            k0 = max(kz0, int(math.floor((y2 - rz - glo[2]) * ihz - 0.5)))
            k1 = min(kz1, int(math.floor((y2 + rz - glo[2]) * ihz - 0.5)) + 1)
            # the cells of [k0, k1] inside the sphere: one run (uz is (u0 + m h)^2, monotone on either side
            # of its minimum, and so is its rounding), trimmed from both ends with the per-cell test
            while k0 <= k1 and rxy + uz[k0 - kz0] >= c2:
                k0 += 1
            while k1 >= k0 and rxy + uz[k1 - kz0] >= c2:
                k1 -= 1
            if k1 < k0:
                continue
            base = i * si + j * sj + k0 * nch + out.ch0
            if kv == 20:
                _fma_run20(accf, np.uint64(base), np.uint64(nch), np.uint64(k1 - k0 + 1), fa, gz,  # type: ignore[call-arg]
                           np.uint64(k0 - kz0), v)
            elif kv == 13:
                _fma_run13(accf, np.uint64(base), np.uint64(nch), np.uint64(k1 - k0 + 1), fa, gz,  # type: ignore[call-arg]
                           np.uint64(k0 - kz0), v)
            else:
                for kk in range(k0, k1 + 1):
                    _fman(accf, np.uint64(base), fa * gz[kk - kz0], v, kv)
                    base += nch


# ----------------------------------------------------------------------------------------- drivers
class PointScratch(NamedTuple):
    """Per-thread scratch of the point drivers (allocated by the caller: the drivers allocate nothing)."""

    buf: NDArray[np.float64]  #: (3, 2, maxc) per-axis squared offsets and factors
    ibuf: NDArray[np.int64]  #: (3, 2) per-axis cell ranges
    v: NDArray[np.float64]  #: (K,) one item's values


def point_scratch(maxc: int, n_values: int) -> PointScratch:
    """Scratch for footprints of up to ``maxc`` cells per axis and items of ``n_values`` values."""
    return PointScratch(np.zeros((3, 2, maxc)), np.zeros((3, 2), np.int64), np.zeros(n_values))


# One per rule: the images of one thread's blocks (``blocks``), in order.

@njit(cache=True, nogil=True)
def run_bin(pos: np.ndarray, vals: np.ndarray, out: Out, g: Grid, p: np.ndarray, im: Images, blocks: np.ndarray,
            sc: PointScratch) -> None:
    v = sc.v
    for s in blocks:
        for r in range(im.start[s], im.start[s + 1]):
            m = im.item[r]
            for k in range(vals.shape[1]):
                v[k] = vals[m, k]
            y0, y1, y2 = image_point(pos, im, r)
            point_bin(y0, y1, y2, v, out, g)


@njit(cache=True, nogil=True)
def run_cell(pos: np.ndarray, vals: np.ndarray, out: Out, g: Grid, p: np.ndarray, im: Images, blocks: np.ndarray,
             sc: PointScratch) -> None:
    v = sc.v
    for s in blocks:
        for r in range(im.start[s], im.start[s + 1]):
            m = im.item[r]
            for k in range(vals.shape[1]):
                v[k] = vals[m, k]
            y0, y1, y2 = image_point(pos, im, r)
            point_cell(y0, y1, y2, v, out, g, p, sc.buf, sc.ibuf)


@njit(cache=True, nogil=True)
def run_sphere(pos: np.ndarray, vals: np.ndarray, out: Out, g: Grid, p: np.ndarray, im: Images,
               blocks: np.ndarray, sc: PointScratch) -> None:
    v = sc.v
    for s in blocks:
        for r in range(im.start[s], im.start[s + 1]):
            m = im.item[r]
            for k in range(vals.shape[1]):
                v[k] = vals[m, k]
            y0, y1, y2 = image_point(pos, im, r)
            point_sphere(y0, y1, y2, v, out, g, p, sc.buf, sc.ibuf)


@njit(cache=True, nogil=True)
def run_gauss3(pos: np.ndarray, vals: np.ndarray, out: Out, g: Grid, p: np.ndarray, im: Images,
               blocks: np.ndarray, sc: PointScratch) -> None:
    v = sc.v
    for s in blocks:
        for r in range(im.start[s], im.start[s + 1]):
            m = im.item[r]
            for k in range(vals.shape[1]):
                v[k] = vals[m, k]
            y0, y1, y2 = image_point(pos, im, r)
            point_gauss3(y0, y1, y2, v, out, g, p, sc.buf, sc.ibuf)
