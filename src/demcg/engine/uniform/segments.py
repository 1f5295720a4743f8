"""Segment items on uniform grids (contact branch vectors): ``v * int_0^1 G(x_cell - a - s e) ds`` per cell.

One compiled function per deposit rule (:mod:`demcg.engine.dispatch` picks it), each with its driver
``run_*`` over one thread's list of blocks (:mod:`.schedule`). The point-mode Gaussian's fast paths are in
:mod:`.gauss_segments`.

* ``bin``: Heaviside binning, the segment shared among the cells it crosses by the length inside each;
* ``cell``: cell-mode kernels, Gauss-Legendre quadrature in s of the per-axis cell averages;
* ``sphere``: point-mode kernels, the exact line integral at each cell centre (closed forms in
  :mod:`demcg.engine.kfuncs`);
* ``mercury_gauss``: MercuryCG's Gauss formula (``Gaussian(mercury_compatible=True)``), the segment's
  constants hoisted out of the cell loop; on 3-D grids most segments take the vectorised
  :mod:`.mercury_segments` instead.

The last two take MercuryCG's visiting rule as a run-time flag.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from .. import kfuncs as kf
from .geometry import add_row, axis_range, column_range, load_segment, mercury_axis_range
from .records import Grid, Images, Out
from .simd import _fma9


@njit(cache=True, inline="always")
def _reach(p: np.ndarray) -> float:
    """How far a segment's weight reaches from it: the cutoff, times sqrt(2) for MercuryCG's Gauss formula."""
    return p[kf.P_CUTOFF] * math.sqrt(2.0) if p[kf.P_MERCURY] != 0.0 else p[kf.P_CUTOFF]


@njit(cache=True, inline="always")
def _box(a: np.ndarray, e: np.ndarray, c: float, g: Grid, ibuf: np.ndarray, mercury_visit: bool) -> bool:
    """Per-axis cell ranges ``ibuf[k] = (first, last)`` of the segment's footprint (MercuryCG's cells with
    ``mercury_visit``); False if it misses the grid."""
    for k in range(3):
        if g.res[k]:
            lo_ = min(a[k], a[k] + e[k])
            hi_ = max(a[k], a[k] + e[k])
            if mercury_visit:
                i0, i1 = mercury_axis_range(lo_, hi_, c, g.lo[k], g.h[k], g.n[k])
            else:
                i0, i1 = axis_range(lo_, hi_, c, g.lo[k], g.h[k], g.n[k])
            ibuf[k, 0] = i0
            ibuf[k, 1] = i1
        else:
            ibuf[k, 0] = 0
            ibuf[k, 1] = 0
    for k in range(3):
        if ibuf[k, 1] < ibuf[k, 0]:
            return False
    return True


@njit(cache=True, fastmath=True, inline="always")
def segment_bin(a: np.ndarray, e: np.ndarray, v: np.ndarray, out: Out, g: Grid, p: np.ndarray,
                buf: np.ndarray, ibuf: np.ndarray) -> None:
    """Heaviside binning of the segment a -> a + e: each cell gets ``v`` times the fraction of the segment
    inside it, over the cell volume.

    Inlined into its driver :func:`run_bin`, which is compiled with ``fastmath`` for it (one call per segment
    cost a fifth of the loop on 2-D and 1-D grids); the sums are the same bit for bit as with the call."""
    if not _box(a, e, _reach(p), g, ibuf, False):
        return
    # t-interval of the segment inside each cell slab, per axis: buf[k, 0, i] .. buf[k, 1, i]
    for k in range(3):
        i0 = ibuf[k, 0]
        for i in range(i0, ibuf[k, 1] + 1):
            if not g.res[k]:
                buf[k, 0, 0] = 0.0
                buf[k, 1, 0] = 1.0
            elif e[k] == 0.0:
                pl = g.lo[k] + i * g.h[k]
                ph = g.lo[k] + (i + 1) * g.h[k]
                inside = (a[k] >= pl) and (a[k] < ph or (i == g.n[k] - 1 and a[k] <= ph))
                buf[k, 0, i - i0] = 0.0 if inside else 1.0
                buf[k, 1, i - i0] = 1.0 if inside else 0.0
            else:
                t0 = (g.lo[k] + i * g.h[k] - a[k]) / e[k]
                t1 = (g.lo[k] + (i + 1) * g.h[k] - a[k]) / e[k]
                if t0 > t1:
                    t0, t1 = t1, t0
                buf[k, 0, i - i0] = max(t0, 0.0)
                buf[k, 1, i - i0] = min(t1, 1.0)
    inv_cv = g.inv_vavg
    for k in range(3):
        if g.res[k]:
            inv_cv /= g.h[k]
    nch = out.nch
    for i in range(ibuf[0, 0], ibuf[0, 1] + 1):
        ia = i - ibuf[0, 0]
        for j in range(ibuf[1, 0], ibuf[1, 1] + 1):
            jb = j - ibuf[1, 0]
            tl = max(buf[0, 0, ia], buf[1, 0, jb])
            th = min(buf[0, 1, ia], buf[1, 1, jb])
            if th <= tl:
                continue
            row = (i * g.n[1] + j) * g.n[2]
            for kk in range(ibuf[2, 0], ibuf[2, 1] + 1):
                kc = kk - ibuf[2, 0]
                frac = min(th, buf[2, 1, kc]) - max(tl, buf[2, 0, kc])
                if frac <= 0.0:
                    continue
                add_row(out.flat, (row + kk) * nch + out.ch0, frac * inv_cv, v)


@njit(cache=True, fastmath=True)
def segment_cell(a: np.ndarray, e: np.ndarray, v: np.ndarray, out: Out, g: Grid, p: np.ndarray,
                 buf: np.ndarray, ibuf: np.ndarray, fbuf: np.ndarray) -> None:
    """Cell-mode kernel: Gauss-Legendre quadrature along the segment of the per-axis cell averages
    (``fbuf``: (32,) scratch)."""
    if not _box(a, e, _reach(p), g, ibuf, False):
        return
    kv = v.shape[0]
    seg_len = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    nq = kf.cell_line_nodes(p, seg_len)
    xs = kf.GL_X[nq - 1]
    ws = kf.GL_W[nq - 1]
    # bt[k, i, q]: cell factor along axis k at node q (buf's memory, nodes contiguous)
    bt = buf.reshape((3, buf.shape[2], buf.shape[1]))
    for k in range(3):
        i0 = ibuf[k, 0]
        for q in range(nq):
            if not g.res[k]:
                bt[k, 0, q] = 1.0
                continue
            yk = a[k] + xs[q] * e[k]
            f_prev = kf.cdf1p(p, g.lo[k] + i0 * g.h[k] - yk)
            for i in range(i0, ibuf[k, 1] + 1):
                f_next = kf.cdf1p(p, g.lo[k] + (i + 1) * g.h[k] - yk)
                bt[k, i - i0, q] = (f_next - f_prev) / g.h[k]
                f_prev = f_next
    fxy = fbuf
    accf = out.flat
    nch = np.uint64(out.nch)
    sj = np.uint64(g.n[2]) * nch
    si = np.uint64(g.n[1]) * sj
    uch0 = np.uint64(out.ch0)
    ukv = np.uint64(kv)
    for i in range(ibuf[0, 0], ibuf[0, 1] + 1):
        ia = i - ibuf[0, 0]
        for j in range(ibuf[1, 0], ibuf[1, 1] + 1):
            jb = j - ibuf[1, 0]
            anyv = False
            for q in range(nq):
                fxy[q] = ws[q] * bt[0, ia, q] * bt[1, jb, q] * g.inv_vavg
                if fxy[q] != 0.0:
                    anyv = True
            if not anyv:
                continue
            base = np.uint64(i) * si + np.uint64(j) * sj + np.uint64(ibuf[2, 0]) * nch + uch0
            for kk in range(ibuf[2, 0], ibuf[2, 1] + 1):
                kc = kk - ibuf[2, 0]
                wgt = 0.0
                for q in range(nq):
                    wgt += fxy[q] * bt[2, kc, q]
                if wgt != 0.0:
                    if kv == 9:
                        _fma9(accf, base, wgt, v)  # type: ignore[call-arg]
                    else:
                        for q in range(ukv):
                            accf[base + q] += wgt * v[q]
                base += nch


@njit(cache=True, fastmath=True)
def segment_sphere(a: np.ndarray, e: np.ndarray, v: np.ndarray, out: Out, g: Grid, p: np.ndarray,
                   ibuf: np.ndarray, mercury_visit: bool) -> None:
    """Point-mode kernel: the exact line integral at every cell centre within reach, columns pruned by their
    distance to the segment; with ``mercury_visit`` only at the cells MercuryCG visits
    (:func:`~.geometry.mercury_axis_range`)."""
    # MercuryCG's Gauss formula reaches c sqrt(2); MercuryCG's visiting rule is relative to the cutoff c
    c = p[kf.P_CUTOFF] if mercury_visit else _reach(p)
    if not _box(a, e, c, g, ibuf, mercury_visit):
        return
    D = g.dim
    kind = int(p[kf.P_KIND])
    inline_gauss = kind == kf.KIND_GAUSS and p[kf.P_MERCURY] == 0.0 and D > 0
    merc = p[kf.P_MERCURY] != 0.0
    c2 = c * c
    cc = p[kf.P_CUTOFF]  # the kernel's own cutoff (c may be enlarged for MercuryCG's formula)
    L2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
    if L2 <= 1e-24 * cc * cc:
        inline_gauss = False
    L = math.sqrt(L2)
    w = p[kf.P_WIDTH]
    ws2 = kf.SQRT2 * w
    pref = p[kf.P_NORM + D] * w * kf.SQRT_PI_2 / L * g.inv_vavg if L > 0.0 else 0.0
    zlo = min(a[2], a[2] + e[2])
    zhi = max(a[2], a[2] + e[2])
    glo = g.lo
    gh = g.h
    res = g.res
    nch = out.nch
    for i in range(ibuf[0, 0], ibuf[0, 1] + 1):
        dx = (glo[0] + (i + 0.5) * gh[0] - a[0]) if res[0] else 0.0
        for j in range(ibuf[1, 0], ibuf[1, 1] + 1):
            dy = (glo[1] + (j + 0.5) * gh[1] - a[1]) if res[1] else 0.0
            k0 = ibuf[2, 0]
            k1 = ibuf[2, 1]
            if res[2] and not merc:
                k0, k1 = column_range(dx, dy, e[0], e[1], c2, zlo, zhi, glo[2], gh[2], k0, k1)
                if k1 < k0:
                    continue
            row = (i * g.n[1] + j) * g.n[2]
            for kk in range(k0, k1 + 1):
                dz = (glo[2] + (kk + 0.5) * gh[2] - a[2]) if res[2] else 0.0
                if inline_gauss:
                    d2 = dx * dx + dy * dy + dz * dz
                    s0 = (dx * e[0] + dy * e[1] + dz * e[2]) / L2
                    q2 = d2 - s0 * s0 * L2
                    if q2 < 0.0:
                        q2 = 0.0
                    if q2 >= c2:
                        continue
                    hh = math.sqrt(c2 - q2) / L
                    s_lo = max(0.0, s0 - hh)
                    s_hi = min(1.0, s0 + hh)
                    if s_hi <= s_lo:
                        continue
                    wgt = pref * math.exp(-0.5 * q2 / (w * w)) * (
                        math.erf(L * (s_hi - s0) / ws2) - math.erf(L * (s_lo - s0) / ws2))
                else:
                    wgt = kf.line_weight_exact(p, dx, dy, dz, e[0], e[1], e[2], D)
                    if wgt == 0.0:
                        continue
                    wgt *= g.inv_vavg
                add_row(out.flat, (row + kk) * nch + out.ch0, wgt, v)


@njit(cache=True, fastmath=True)
def segment_mercury_gauss(a: np.ndarray, e: np.ndarray, v: np.ndarray, out: Out, g: Grid, p: np.ndarray,
                          ibuf: np.ndarray, mercury_visit: bool) -> None:
    """MercuryCG's Gauss line-integral formula (``Gaussian(mercury_compatible=True)``,
    :func:`~demcg.engine.kfuncs.mercury_gauss_line`) at every cell centre within its reach (sqrt(2)
    cutoffs) or, with ``mercury_visit``, at the cells MercuryCG visits."""
    c = p[kf.P_CUTOFF] if mercury_visit else _reach(p)
    if not _box(a, e, c, g, ibuf, mercury_visit):
        return
    D = g.dim
    glo = g.lo
    gh = g.h
    res = g.res
    nch = out.nch
    # the segment's constants (kf.mercury_gauss_line per cell, hoisted): unit vector, prefactor K
    cc = p[kf.P_CUTOFF]
    w = p[kf.P_WIDTH]
    ws2 = kf.SQRT2 * w
    L = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    inline = D > 0 and L >= 1e-10
    nx = ny = nz = K = 0.0
    if inline:
        nx, ny, nz = e[0] / L, e[1] / L, e[2] / L
        K = 0.5 / (kf._erf_int(cc + L, ws2) - kf._erf_int(-cc, ws2)) * g.inv_vavg
        if D == 2:
            K *= 1.0 / (math.sqrt(2.0 * math.pi) * w * math.erf(cc / ws2))
        elif D == 3:
            K *= 1.0 / (2.0 * math.pi * w * w * (1.0 - math.exp(-0.5 * cc * cc / (w * w))))
    for i in range(ibuf[0, 0], ibuf[0, 1] + 1):
        dx = (glo[0] + (i + 0.5) * gh[0] - a[0]) if res[0] else 0.0
        for j in range(ibuf[1, 0], ibuf[1, 1] + 1):
            dy = (glo[1] + (j + 0.5) * gh[1] - a[1]) if res[1] else 0.0
            row = (i * g.n[1] + j) * g.n[2]
            for kk in range(ibuf[2, 0], ibuf[2, 1] + 1):
                dz = (glo[2] + (kk + 0.5) * gh[2] - a[2]) if res[2] else 0.0
                if inline:
                    dn = dx * nx + dy * ny + dz * nz
                    if dn < -cc or dn > L + cc:  # iN = -dn > c or pN = L - dn < -c
                        continue
                    wgt = K * (math.erf((L - dn) / ws2) + math.erf(dn / ws2))
                    if D > 1:
                        px, py, pz = e[0] - dx, e[1] - dy, e[2] - dz
                        t2 = max(px * px + py * py + pz * pz - (L - dn) * (L - dn), 0.0)
                        if t2 > cc * cc:
                            continue
                        wgt *= math.exp(-0.5 * t2 / (w * w))
                else:
                    wgt = (kf.mercury_gauss_line(p, dx, dy, dz, e[0], e[1], e[2], D) if D > 0 else 1.0) * g.inv_vavg
                if wgt == 0.0:
                    continue
                add_row(out.flat, (row + kk) * nch + out.ch0, wgt, v)


# ----------------------------------------------------------------------------------------- drivers
class SegmentScratch(NamedTuple):
    """Per-thread scratch of the segment drivers (allocated by the caller: the drivers allocate nothing)."""

    buf: NDArray[np.float64]  #: (3, 32, maxc) per-axis tables (slab intervals, or factors at the nodes)
    ibuf: NDArray[np.int64]  #: (3, 2) per-axis cell ranges
    fbuf: NDArray[np.float64]  #: (32,) per-node products of a column
    a: NDArray[np.float64]  #: (3,) the segment's start [m]
    e: NDArray[np.float64]  #: (3,) its vector [m]
    v: NDArray[np.float64]  #: (K,) its values


def segment_scratch(maxc: int, n_values: int) -> SegmentScratch:
    """Scratch for footprints of up to ``maxc`` cells per axis and segments of ``n_values`` values."""
    return SegmentScratch(np.zeros((3, 32, maxc)), np.zeros((3, 2), np.int64), np.zeros(32), np.zeros(3),
                          np.zeros(3), np.zeros(n_values))


# One per rule: the images of one thread's blocks (``blocks``), in order; ``a0``, ``e0`` the segments'
# starts and vectors (M, 3).

@njit(cache=True, nogil=True, fastmath=True)  # fastmath: segment_bin's, inlined here
def run_bin(a0: np.ndarray, e0: np.ndarray, vals: np.ndarray, out: Out, g: Grid, p: np.ndarray, im: Images,
            blocks: np.ndarray, sc: SegmentScratch) -> None:
    for s in blocks:
        for r in range(im.start[s], im.start[s + 1]):
            load_segment(a0, e0, vals, im, r, sc.a, sc.e, sc.v)
            segment_bin(sc.a, sc.e, sc.v, out, g, p, sc.buf, sc.ibuf)


@njit(cache=True, nogil=True)
def run_cell(a0: np.ndarray, e0: np.ndarray, vals: np.ndarray, out: Out, g: Grid, p: np.ndarray, im: Images,
             blocks: np.ndarray, sc: SegmentScratch) -> None:
    for s in blocks:
        for r in range(im.start[s], im.start[s + 1]):
            load_segment(a0, e0, vals, im, r, sc.a, sc.e, sc.v)
            segment_cell(sc.a, sc.e, sc.v, out, g, p, sc.buf, sc.ibuf, sc.fbuf)


@njit(cache=True, nogil=True)
def run_sphere(a0: np.ndarray, e0: np.ndarray, vals: np.ndarray, out: Out, g: Grid, p: np.ndarray, im: Images,
               blocks: np.ndarray, sc: SegmentScratch, mercury_visit: bool) -> None:
    for s in blocks:
        for r in range(im.start[s], im.start[s + 1]):
            load_segment(a0, e0, vals, im, r, sc.a, sc.e, sc.v)
            segment_sphere(sc.a, sc.e, sc.v, out, g, p, sc.ibuf, mercury_visit)


@njit(cache=True, nogil=True)
def run_mercury_gauss(a0: np.ndarray, e0: np.ndarray, vals: np.ndarray, out: Out, g: Grid, p: np.ndarray,
                      im: Images, blocks: np.ndarray, sc: SegmentScratch, mercury_visit: bool) -> None:
    for s in blocks:
        for r in range(im.start[s], im.start[s + 1]):
            load_segment(a0, e0, vals, im, r, sc.a, sc.e, sc.v)
            segment_mercury_gauss(sc.a, sc.e, sc.v, out, g, p, sc.ibuf, mercury_visit)
