"""Compiled deposit loops on uniform (regular, axis-aligned) grids.

Items are points (particles, contact points) carrying K values each, or segments (contact branch
vectors) carrying 9 values each; each is added with its kernel weight to the cells within the kernel's
support, found by index arithmetic (cost O(items x cells in the support), memory O(items + grid)).

Periodic directions are handled by explicit images: every item is expanded into the images (shifts
-L, 0, +L along each periodic resolved axis) whose footprint meets the grid.

Parallelism without races: the item images are sorted into slabs of ``Ws`` cells along the grid axis
with the most cells, ``Ws`` larger than any footprint; all even slabs are processed in parallel
(``prange``), then all odd slabs: two slabs of the same colour never write the same cell, so a single
accumulation array suffices (no per-thread copies of the grid).

Accumulator layout: ``acc[ix, iy, iz, channel]`` (C order over the cells, then the channels).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from . import kfuncs as kf

# methods
M_BIN = 0
M_POINT_GAUSS = 1
M_POINT_RADIAL = 2
M_CELL = 3


@njit(cache=True)
def _axis_range(lo_coord: float, hi_coord: float, reach: float, glo: float, gh: float, n: int) -> tuple[int, int]:
    """Cells [i0, i1] (clipped) whose extent may lie within ``reach`` of [lo_coord, hi_coord]."""
    i0 = int(math.floor((lo_coord - reach - glo) / gh))
    i1 = int(math.floor((hi_coord + reach - glo) / gh))
    if i0 < 0:
        i0 = 0
    if i1 > n - 1:
        i1 = n - 1
    return i0, i1


@njit(cache=True)
def expand_images(cmin: np.ndarray, cmax: np.ndarray, reach: float, glo: np.ndarray, gh: np.ndarray,
                  gn: np.ndarray, res: np.ndarray, per: np.ndarray, period: np.ndarray,
                  slab_axis: int, slab_w: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Images of items (bounding boxes cmin..cmax) that meet the grid, and their slab numbers.

    Returns ``item`` (K,), ``shift`` (K, 3) [m] and the sort key ``slab * n_cells + reference cell`` (K,).
    """
    m = cmin.shape[0]
    nsh = np.ones(3, np.int64)
    for k in range(3):
        if res[k] and per[k]:
            nsh[k] = 3
    ghi = np.empty(3)
    for k in range(3):
        ghi[k] = glo[k] + gn[k] * gh[k]
    total = 0
    item = np.empty(0, np.int64)
    shift = np.empty((0, 3))
    slab = np.empty(0, np.int64)
    for rep in range(2):
        cnt = 0
        if rep == 1:
            item = np.empty(total, np.int64)
            shift = np.empty((total, 3))
            slab = np.empty(total, np.int64)
        for i in range(m):
            for a in range(nsh[0]):
                sx = (a - 1.0) * period[0] if nsh[0] == 3 else 0.0
                for b in range(nsh[1]):
                    sy = (b - 1.0) * period[1] if nsh[1] == 3 else 0.0
                    for c in range(nsh[2]):
                        sz = (c - 1.0) * period[2] if nsh[2] == 3 else 0.0
                        sh = (sx, sy, sz)
                        ok = True
                        for k in range(3):
                            if res[k]:
                                if cmax[i, k] + sh[k] + reach < glo[k] or cmin[i, k] + sh[k] - reach > ghi[k]:
                                    ok = False
                        if not ok:
                            continue
                        if rep == 1:
                            item[cnt] = i
                            shift[cnt, 0] = sx
                            shift[cnt, 1] = sy
                            shift[cnt, 2] = sz
                            if res[slab_axis]:
                                j0 = int(math.floor((cmin[i, slab_axis] + sh[slab_axis] - reach - glo[slab_axis])
                                                    / gh[slab_axis]))
                                j0 = min(max(j0, 0), gn[slab_axis] - 1)
                            else:
                                j0 = 0
                            flat = 0
                            for k in range(3):
                                jk = 0
                                if res[k]:
                                    jk = int(math.floor((cmin[i, k] + sh[k] - glo[k]) / gh[k]))
                                    jk = min(max(jk, 0), gn[k] - 1)
                                flat = flat * gn[k] + jk
                            slab[cnt] = (j0 // slab_w) * (gn[0] * gn[1] * gn[2]) + flat
                        cnt += 1
        if rep == 0:
            total = cnt
    return item, shift, slab


# ----------------------------------------------------------------------------------------- points
@njit(cache=True, inline="always", fastmath=True)
def _add(cell: np.ndarray, v: np.ndarray, ch0: int, kv: int, wgt: float) -> None:
    for q in range(kv):
        cell[ch0 + q] += wgt * v[q]


@njit(cache=True, fastmath=True)
def _point_item(y0: float, y1: float, y2: float, row: int, vals: np.ndarray, ch0: int, acc: np.ndarray,
                glo: np.ndarray, gh: np.ndarray, gn: np.ndarray, res: np.ndarray, p: np.ndarray, D: int,
                inv_vavg: float, method: int, buf: np.ndarray, ibuf: np.ndarray) -> None:
    y = (y0, y1, y2)
    c = p[2]
    kv = vals.shape[1]
    if method == M_BIN:
        idx = np.empty(3, np.int64)
        for k in range(3):
            if res[k]:
                t = (y[k] - glo[k]) / gh[k]
                i = int(math.floor(t))
                if i == gn[k] and t <= gn[k] * (1.0 + 1e-12):
                    i = gn[k] - 1
                if i < 0 or i >= gn[k]:
                    return
                idx[k] = i
            else:
                idx[k] = 0
        wgt = inv_vavg
        for k in range(3):
            if res[k]:
                wgt /= gh[k]
        _add(acc[idx[0], idx[1], idx[2]], vals[row], ch0, kv, wgt)
        return
    # per-axis ranges and factor arrays: buf[k, 0, :] = squared offsets, buf[k, 1, :] = factors
    w = p[3]
    for k in range(3):
        if res[k]:
            i0, i1 = _axis_range(y[k], y[k], c, glo[k], gh[k], gn[k])
            ibuf[k, 0] = i0
            ibuf[k, 1] = i1
            if method == M_CELL:
                f_prev = kf.cdf1p(p, glo[k] + i0 * gh[k] - y[k])
                for i in range(i0, i1 + 1):
                    f_next = kf.cdf1p(p, glo[k] + (i + 1) * gh[k] - y[k])
                    buf[k, 1, i - i0] = (f_next - f_prev) / gh[k]
                    f_prev = f_next
                continue
            for i in range(i0, i1 + 1):
                u = glo[k] + (i + 0.5) * gh[k] - y[k]
                buf[k, 0, i - i0] = u * u
                if method == M_POINT_GAUSS:
                    buf[k, 1, i - i0] = math.exp(-0.5 * u * u / (w * w))
        else:
            ibuf[k, 0] = 0
            ibuf[k, 1] = 0
            buf[k, 0, 0] = 0.0
            buf[k, 1, 0] = 1.0
    c2 = c * c
    A = p[6 + D] * inv_vavg
    kind = int(p[0])
    for i in range(ibuf[0, 0], ibuf[0, 1] + 1):
        a = i - ibuf[0, 0]
        for j in range(ibuf[1, 0], ibuf[1, 1] + 1):
            b = j - ibuf[1, 0]
            if method == M_CELL:
                fxy = buf[0, 1, a] * buf[1, 1, b] * inv_vavg
                if fxy == 0.0:
                    continue
            else:
                rxy = buf[0, 0, a] + buf[1, 0, b]
                if rxy >= c2:
                    continue
                fxy = buf[0, 1, a] * buf[1, 1, b]
            k0 = ibuf[2, 0]
            k1 = ibuf[2, 1]
            if method != M_CELL and res[2]:
                rz = math.sqrt(c2 - rxy)
                k0 = max(k0, int(math.floor((y[2] - rz - glo[2]) / gh[2] - 0.5)))
                k1 = min(k1, int(math.floor((y[2] + rz - glo[2]) / gh[2] - 0.5)) + 1)
            for kk in range(k0, k1 + 1):
                cidx = kk - ibuf[2, 0]
                if method == M_CELL:
                    wgt = fxy * buf[2, 1, cidx]
                    if wgt == 0.0:
                        continue
                else:
                    r2 = rxy + buf[2, 0, cidx]
                    if r2 >= c2:
                        continue
                    if method == M_POINT_GAUSS:
                        wgt = A * fxy * buf[2, 1, cidx]
                    else:
                        wgt = A * kf.profile(kind, math.sqrt(r2), c, w)
                _add(acc[i, j, kk], vals[row], ch0, kv, wgt)


@njit(cache=True, parallel=True)
def deposit_points(pos: np.ndarray, vals: np.ndarray, ch0: int, acc: np.ndarray, glo: np.ndarray,
                   gh: np.ndarray, gn: np.ndarray, res: np.ndarray, per: np.ndarray, period: np.ndarray,
                   p: np.ndarray, D: int, inv_vavg: float, method: int, slab_axis: int, slab_w: int) -> None:
    """Add ``vals[m, :] * G(x_cell - pos[m])`` to ``acc[..., ch0:ch0+K]`` for every point m."""
    c = p[2]
    item, shift, slab = expand_images(pos, pos, c, glo, gh, gn, res, per, period, slab_axis, slab_w)
    order = np.argsort(slab)
    nsl = gn[slab_axis] // slab_w + 1
    ncell = gn[0] * gn[1] * gn[2]
    start = np.searchsorted(slab[order], np.arange(nsl + 1) * ncell)
    maxc = 1
    for k in range(3):
        maxc = max(maxc, int(math.ceil(2.0 * c / gh[k])) + 3)
    for color in range(2):
        nc = (nsl - color + 1) // 2
        for t in prange(nc):
            s = 2 * t + color
            buf = np.zeros((3, 2, maxc))
            ibuf = np.zeros((3, 2), np.int64)
            for q in range(start[s], start[s + 1]):
                r = order[q]
                m = item[r]
                _point_item(pos[m, 0] + shift[r, 0], pos[m, 1] + shift[r, 1], pos[m, 2] + shift[r, 2], m, vals,
                            ch0, acc, glo, gh, gn, res, p, D, inv_vavg, method, buf, ibuf)


# --------------------------------------------------------------------------------------- segments
@njit(cache=True, fastmath=True)
def _segment_item(a: np.ndarray, e: np.ndarray, row: int, vals: np.ndarray, ch0: int, acc: np.ndarray,
                  glo: np.ndarray, gh: np.ndarray, gn: np.ndarray, res: np.ndarray, p: np.ndarray, D: int,
                  inv_vavg: float, method: int, buf: np.ndarray, ibuf: np.ndarray) -> None:
    """Deposit one segment a -> a + e (a, e 3-vectors, e zero along averaged axes)."""
    c = p[2] * math.sqrt(2.0) if p[4] != 0.0 else p[2]  # MercuryCG's Gauss formula reaches c sqrt(2)
    kv = vals.shape[1]
    for k in range(3):
        if res[k]:
            lo_ = min(a[k], a[k] + e[k])
            hi_ = max(a[k], a[k] + e[k])
            i0, i1 = _axis_range(lo_, hi_, c, glo[k], gh[k], gn[k])
            ibuf[k, 0] = i0
            ibuf[k, 1] = i1
        else:
            ibuf[k, 0] = 0
            ibuf[k, 1] = 0
    for k in range(3):
        if ibuf[k, 1] < ibuf[k, 0]:
            return
    if method == M_BIN:
        # t-interval of the segment inside each cell slab, per axis: buf[k, 0, i] .. buf[k, 1, i]
        for k in range(3):
            i0 = ibuf[k, 0]
            for i in range(i0, ibuf[k, 1] + 1):
                if not res[k]:
                    buf[k, 0, 0] = 0.0
                    buf[k, 1, 0] = 1.0
                elif e[k] == 0.0:
                    pl = glo[k] + i * gh[k]
                    ph = glo[k] + (i + 1) * gh[k]
                    inside = (a[k] >= pl) and (a[k] < ph or (i == gn[k] - 1 and a[k] <= ph))
                    buf[k, 0, i - i0] = 0.0 if inside else 1.0
                    buf[k, 1, i - i0] = 1.0 if inside else 0.0
                else:
                    t0 = (glo[k] + i * gh[k] - a[k]) / e[k]
                    t1 = (glo[k] + (i + 1) * gh[k] - a[k]) / e[k]
                    if t0 > t1:
                        t0, t1 = t1, t0
                    buf[k, 0, i - i0] = max(t0, 0.0)
                    buf[k, 1, i - i0] = min(t1, 1.0)
        inv_cv = inv_vavg
        for k in range(3):
            if res[k]:
                inv_cv /= gh[k]
        for i in range(ibuf[0, 0], ibuf[0, 1] + 1):
            ia = i - ibuf[0, 0]
            for j in range(ibuf[1, 0], ibuf[1, 1] + 1):
                jb = j - ibuf[1, 0]
                tl = max(buf[0, 0, ia], buf[1, 0, jb])
                th = min(buf[0, 1, ia], buf[1, 1, jb])
                if th <= tl:
                    continue
                for kk in range(ibuf[2, 0], ibuf[2, 1] + 1):
                    kc = kk - ibuf[2, 0]
                    frac = min(th, buf[2, 1, kc]) - max(tl, buf[2, 0, kc])
                    if frac <= 0.0:
                        continue
                    wgt = frac * inv_cv
                    _add(acc[i, j, kk], vals[row], ch0, kv, wgt)
        return
    if method == M_CELL:
        seg_len = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        nq = kf.cell_line_nodes(p, seg_len)
        xs = kf.GL_X[nq - 1]
        ws = kf.GL_W[nq - 1]
        # buf[k, q, i]: cell factor along axis k at node q
        for k in range(3):
            i0 = ibuf[k, 0]
            for q in range(nq):
                if not res[k]:
                    buf[k, q, 0] = 1.0
                    continue
                yk = a[k] + xs[q] * e[k]
                f_prev = kf.cdf1p(p, glo[k] + i0 * gh[k] - yk)
                for i in range(i0, ibuf[k, 1] + 1):
                    f_next = kf.cdf1p(p, glo[k] + (i + 1) * gh[k] - yk)
                    buf[k, q, i - i0] = (f_next - f_prev) / gh[k]
                    f_prev = f_next
        fxy = np.empty(nq)
        for i in range(ibuf[0, 0], ibuf[0, 1] + 1):
            ia = i - ibuf[0, 0]
            for j in range(ibuf[1, 0], ibuf[1, 1] + 1):
                jb = j - ibuf[1, 0]
                anyv = False
                for q in range(nq):
                    fxy[q] = ws[q] * buf[0, q, ia] * buf[1, q, jb] * inv_vavg
                    if fxy[q] != 0.0:
                        anyv = True
                if not anyv:
                    continue
                for kk in range(ibuf[2, 0], ibuf[2, 1] + 1):
                    kc = kk - ibuf[2, 0]
                    wgt = 0.0
                    for q in range(nq):
                        wgt += fxy[q] * buf[2, q, kc]
                    if wgt == 0.0:
                        continue
                    _add(acc[i, j, kk], vals[row], ch0, kv, wgt)
        return
    # point mode: exact line integral per cell centre, columns pruned by their distance to the segment
    kind = int(p[0])
    inline_gauss = kind == kf.KIND_GAUSS and p[4] == 0.0 and D > 0
    merc = p[4] != 0.0
    c2 = c * c
    cc = p[2]  # the kernel's own cutoff (c may be enlarged for MercuryCG's formula)
    L2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
    exy2 = e[0] * e[0] + e[1] * e[1]
    if L2 <= 1e-24 * cc * cc:
        inline_gauss = False
    L = math.sqrt(L2)
    w = p[3]
    ws2 = kf.SQRT2 * w
    pref = p[6 + D] * w * kf.SQRT_PI_2 / L * inv_vavg if L > 0.0 else 0.0
    zlo = min(a[2], a[2] + e[2])
    zhi = max(a[2], a[2] + e[2])
    for i in range(ibuf[0, 0], ibuf[0, 1] + 1):
        dx = (glo[0] + (i + 0.5) * gh[0] - a[0]) if res[0] else 0.0
        for j in range(ibuf[1, 0], ibuf[1, 1] + 1):
            dy = (glo[1] + (j + 0.5) * gh[1] - a[1]) if res[1] else 0.0
            k0 = ibuf[2, 0]
            k1 = ibuf[2, 1]
            if res[2] and not merc:
                # squared distance of the column to the x-y projection of the segment
                if exy2 > 0.0:
                    t = min(max((dx * e[0] + dy * e[1]) / exy2, 0.0), 1.0)
                else:
                    t = 0.0
                qx = dx - t * e[0]
                qy = dy - t * e[1]
                dxy2 = qx * qx + qy * qy
                if dxy2 >= c2:
                    continue
                rz = math.sqrt(c2 - dxy2)
                k0 = max(k0, int(math.floor((zlo - rz - glo[2]) / gh[2] - 0.5)))
                k1 = min(k1, int(math.floor((zhi + rz - glo[2]) / gh[2] - 0.5)) + 1)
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
                    wgt = kf.line_weight_point(p, dx, dy, dz, e[0], e[1], e[2], D)
                    if wgt == 0.0:
                        continue
                    wgt *= inv_vavg
                _add(acc[i, j, kk], vals[row], ch0, kv, wgt)


@njit(cache=True, parallel=True)
def deposit_segments(a0: np.ndarray, e0: np.ndarray, vals: np.ndarray, ch0: int, acc: np.ndarray,
                     glo: np.ndarray, gh: np.ndarray, gn: np.ndarray, res: np.ndarray, per: np.ndarray,
                     period: np.ndarray, p: np.ndarray, D: int, inv_vavg: float, method: int,
                     slab_axis: int, slab_w: int) -> None:
    """Add ``vals[m, :] * int_0^1 G(x_cell - a_m - s e_m) ds`` to ``acc[..., ch0:ch0+K]``."""
    c = p[2] * math.sqrt(2.0) if p[4] != 0.0 else p[2]
    m = a0.shape[0]
    cmin = np.empty((m, 3))
    cmax = np.empty((m, 3))
    for i in range(m):
        for k in range(3):
            cmin[i, k] = min(a0[i, k], a0[i, k] + e0[i, k])
            cmax[i, k] = max(a0[i, k], a0[i, k] + e0[i, k])
    item, shift, slab = expand_images(cmin, cmax, c, glo, gh, gn, res, per, period, slab_axis, slab_w)
    order = np.argsort(slab)
    nsl = gn[slab_axis] // slab_w + 1
    ncell = gn[0] * gn[1] * gn[2]
    start = np.searchsorted(slab[order], np.arange(nsl + 1) * ncell)
    maxc = 1
    maxe = 0.0
    for i in range(m):
        for k in range(3):
            maxe = max(maxe, abs(e0[i, k]))
    for k in range(3):
        maxc = max(maxc, int(math.ceil((2.0 * c + maxe) / gh[k])) + 3)
    for color in range(2):
        nc = (nsl - color + 1) // 2
        for t in prange(nc):
            s = 2 * t + color
            buf = np.zeros((3, 32, maxc))
            ibuf = np.zeros((3, 2), np.int64)
            a = np.empty(3)
            e = np.empty(3)
            for q in range(start[s], start[s + 1]):
                r = order[q]
                mm = item[r]
                for k in range(3):
                    a[k] = a0[mm, k] + shift[r, k]
                    e[k] = e0[mm, k]
                _segment_item(a, e, mm, vals, ch0, acc, glo, gh, gn, res, p, D, inv_vavg, method, buf, ibuf)
