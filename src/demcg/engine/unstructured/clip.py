"""Segment clipping on unstructured meshes and periodic splitting/wrapping (numba).

:func:`clip_segments` splits segments exactly among the cells they cross (the parameters where a segment
meets a cell's triangles, each piece assigned by the exact membership of its midpoint);
:func:`split_periodic` cuts segments at the periodic faces and wraps each piece into the primary box.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray

from .cells import _bin_of, _in_bbox, _in_cell

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["clip_segments", "split_periodic", "wrap_points"]


@nb.njit(cache=True)
def _seg_tri_param(points: FloatArray, t0: int, t1: int, t2: int, a: FloatArray, d: FloatArray) -> float:
    """Parameter s in (0, 1) where a + s d meets the triangle (inclusive, tolerant), else -1."""
    A = points[t0]
    e1x = points[t1, 0] - A[0]
    e1y = points[t1, 1] - A[1]
    e1z = points[t1, 2] - A[2]
    e2x = points[t2, 0] - A[0]
    e2y = points[t2, 1] - A[1]
    e2z = points[t2, 2] - A[2]
    px = d[1] * e2z - d[2] * e2y
    py = d[2] * e2x - d[0] * e2z
    pz = d[0] * e2y - d[1] * e2x
    det = e1x * px + e1y * py + e1z * pz
    scale = (abs(e1x) + abs(e1y) + abs(e1z)) * (abs(e2x) + abs(e2y) + abs(e2z)) * (
        abs(d[0]) + abs(d[1]) + abs(d[2]))
    if abs(det) <= 1e-14 * scale:
        return -1.0
    inv = 1.0 / det
    tx = a[0] - A[0]
    ty = a[1] - A[1]
    tz = a[2] - A[2]
    u = (tx * px + ty * py + tz * pz) * inv
    tol = 1e-9
    if u < -tol or u > 1.0 + tol:
        return -1.0
    qx = ty * e1z - tz * e1y
    qy = tz * e1x - tx * e1z
    qz = tx * e1y - ty * e1x
    v = (d[0] * qx + d[1] * qy + d[2] * qz) * inv
    if v < -tol or u + v > 1.0 + tol:
        return -1.0
    s = (e2x * qx + e2y * qy + e2z * qz) * inv
    if s <= 0.0 or s >= 1.0:
        return -1.0
    return s


@nb.njit(cache=True)
def clip_segments(a: FloatArray, b: FloatArray, points: FloatArray, tri: IntArray, cell_tri_ptr: IntArray,
                  cell_tri: IntArray, bb: FloatArray, origin: FloatArray, h: FloatArray, nbin: IntArray,
                  bin_ptr: IntArray, bin_cells: IntArray) -> tuple[IntArray, IntArray, FloatArray]:
    """Exact split of segments among cells (see :meth:`CellLocator.clip`)."""
    m = a.shape[0]
    cap = 2 * m + 16
    o_seg = np.empty(cap, np.int64)
    o_cell = np.empty(cap, np.int64)
    o_frac = np.empty(cap)
    n_out = 0
    cand = np.empty(64, np.int64)
    svals = np.empty(256)
    d = np.empty(3)
    mid = np.empty(3)
    lo = np.empty(3, np.int64)
    hi = np.empty(3, np.int64)
    stamp = np.full(bb.shape[0], -1, np.int64)
    for g in range(m):
        for k in range(3):
            d[k] = b[g, k] - a[g, k]
        # fast path: a's cell, no crossing of its boundary, b inside it -> the whole segment
        ca = -1
        bi = _bin_of(a[g], origin, h, nbin)
        if bi >= 0:
            for k in range(bin_ptr[bi], bin_ptr[bi + 1]):
                c = bin_cells[k]
                if _in_bbox(bb, c, a[g]) and _in_cell(points, tri, cell_tri_ptr, cell_tri, c, a[g]):
                    ca = c
                    break
        if ca >= 0 and _in_bbox(bb, ca, b[g]):
            crossed = False
            for k in range(cell_tri_ptr[ca], cell_tri_ptr[ca + 1]):
                t = cell_tri[k]
                if _seg_tri_param(points, tri[t, 0], tri[t, 1], tri[t, 2], a[g], d) >= 0.0:
                    crossed = True
                    break
            if not crossed and _in_cell(points, tri, cell_tri_ptr, cell_tri, ca, b[g]):
                if n_out >= cap:
                    cap *= 2
                    o_seg = _grow_i(o_seg, cap)
                    o_cell = _grow_i(o_cell, cap)
                    o_frac = _grow_f(o_frac, cap)
                o_seg[n_out] = g
                o_cell[n_out] = ca
                o_frac[n_out] = 1.0
                n_out += 1
                continue
        # general path: candidate cells overlapping the segment's bounding box
        nc = 0
        for k in range(3):
            x0 = min(a[g, k], b[g, k])
            x1 = max(a[g, k], b[g, k])
            lo[k] = int(np.floor((x0 - origin[k]) / h[k]))
            hi[k] = int(np.floor((x1 - origin[k]) / h[k]))
            lo[k] = min(max(lo[k], 0), nbin[k] - 1)
            hi[k] = min(max(hi[k], 0), nbin[k] - 1)
        for i in range(lo[0], hi[0] + 1):
            for j in range(lo[1], hi[1] + 1):
                for kk in range(lo[2], hi[2] + 1):
                    bn = (i * nbin[1] + j) * nbin[2] + kk
                    for k in range(bin_ptr[bn], bin_ptr[bn + 1]):
                        c = bin_cells[k]
                        if stamp[c] == g:
                            continue
                        stamp[c] = g
                        # bbox overlap with the segment's bbox
                        ok = True
                        for q in range(3):
                            if max(a[g, q], b[g, q]) < bb[c, 0, q] or min(a[g, q], b[g, q]) > bb[c, 1, q]:
                                ok = False
                                break
                        if not ok:
                            continue
                        if nc >= cand.shape[0]:
                            cand = _grow_i(cand, 2 * cand.shape[0])
                        cand[nc] = c
                        nc += 1
        if nc == 0:
            continue
        ns = 0
        svals[ns] = 0.0
        ns += 1
        for ic in range(nc):
            c = cand[ic]
            for k in range(cell_tri_ptr[c], cell_tri_ptr[c + 1]):
                t = cell_tri[k]
                s = _seg_tri_param(points, tri[t, 0], tri[t, 1], tri[t, 2], a[g], d)
                if s > 0.0:
                    if ns >= svals.shape[0] - 1:
                        svals = _grow_f(svals, 2 * svals.shape[0])
                    svals[ns] = s
                    ns += 1
        svals[ns] = 1.0
        ns += 1
        sv = np.sort(svals[:ns])
        zero_len = d[0] == 0.0 and d[1] == 0.0 and d[2] == 0.0
        for k in range(ns - 1):
            ds = sv[k + 1] - sv[k]
            if ds <= 0.0 and not (zero_len and k == 0):
                continue
            sm = 0.5 * (sv[k] + sv[k + 1])
            for q in range(3):
                mid[q] = a[g, q] + sm * d[q]
            cell = -1
            for ic in range(nc):
                c = cand[ic]
                if (cell < 0 or c < cell) and _in_bbox(bb, c, mid) and _in_cell(
                        points, tri, cell_tri_ptr, cell_tri, c, mid):
                    cell = c
            if cell < 0:
                continue
            if n_out >= cap:
                cap *= 2
                o_seg = _grow_i(o_seg, cap)
                o_cell = _grow_i(o_cell, cap)
                o_frac = _grow_f(o_frac, cap)
            # merge with the previous piece of the same segment and cell
            if n_out > 0 and o_seg[n_out - 1] == g and o_cell[n_out - 1] == cell:
                o_frac[n_out - 1] += ds
            else:
                o_seg[n_out] = g
                o_cell[n_out] = cell
                o_frac[n_out] = 1.0 if zero_len else ds
                n_out += 1
    return o_seg[:n_out].copy(), o_cell[:n_out].copy(), o_frac[:n_out].copy()


@nb.njit(cache=True)
def _grow_i(x: IntArray, n: int) -> IntArray:
    y = np.empty(n, np.int64)
    y[: x.shape[0]] = x
    return y


@nb.njit(cache=True)
def _grow_f(x: FloatArray, n: int) -> FloatArray:
    y = np.empty(n)
    y[: x.shape[0]] = x
    return y


# --------------------------------------------------------------------------------------------- periodic
@nb.njit(cache=True)
def _split_periodic(a: FloatArray, b: FloatArray, lower: FloatArray, period: FloatArray,
                    periodic: NDArray[np.bool_]) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    m = a.shape[0]
    cap = m + 16
    o_seg = np.empty(cap, np.int64)
    o_a = np.empty((cap, 3))
    o_b = np.empty((cap, 3))
    o_w = np.empty(cap)
    n = 0
    svals = np.empty(64)
    for g in range(m):
        ns = 0
        svals[ns] = 0.0
        ns += 1
        for ax in range(3):
            if not periodic[ax] or period[ax] <= 0.0:
                continue
            x0 = a[g, ax]
            x1 = b[g, ax]
            dx = x1 - x0
            if dx == 0.0:
                continue
            k0 = int(np.ceil((min(x0, x1) - lower[ax]) / period[ax]))
            k1 = int(np.floor((max(x0, x1) - lower[ax]) / period[ax]))
            for kk in range(k0, k1 + 1):
                s = (lower[ax] + kk * period[ax] - x0) / dx
                if 0.0 < s < 1.0:
                    if ns >= svals.shape[0] - 1:
                        svals = _grow_f(svals, 2 * svals.shape[0])
                    svals[ns] = s
                    ns += 1
        svals[ns] = 1.0
        ns += 1
        sv = np.sort(svals[:ns])
        for k in range(ns - 1):
            ds = sv[k + 1] - sv[k]
            if ds <= 0.0 and not (ns == 2):
                continue
            if n >= cap:
                cap *= 2
                o_seg = _grow_i(o_seg, cap)
                o_w = _grow_f(o_w, cap)
                ta = np.empty((cap, 3))
                ta[:n] = o_a[:n]
                o_a = ta
                tb = np.empty((cap, 3))
                tb[:n] = o_b[:n]
                o_b = tb
            for ax in range(3):
                xa = a[g, ax] + sv[k] * (b[g, ax] - a[g, ax])
                xb = a[g, ax] + sv[k + 1] * (b[g, ax] - a[g, ax])
                shift = 0.0
                if periodic[ax] and period[ax] > 0.0:
                    xm = 0.5 * (xa + xb)
                    shift = np.floor((xm - lower[ax]) / period[ax]) * period[ax]
                o_a[n, ax] = xa - shift
                o_b[n, ax] = xb - shift
            o_seg[n] = g
            o_w[n] = ds if ns > 2 else 1.0
            n += 1
    return o_seg[:n].copy(), o_a[:n].copy(), o_b[:n].copy(), o_w[:n].copy()


def split_periodic(a: FloatArray, b: FloatArray, lower: FloatArray, period: FloatArray,
                   periodic: tuple[bool, bool, bool]) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """Split segments at the periodic faces and wrap each piece into the primary box.

    Returns ``(segment, a_piece, b_piece, weight)``: weight is the fraction of the segment's parameter
    range covered by the piece.
    """
    return _split_periodic(np.ascontiguousarray(a, np.float64).reshape(-1, 3),
                           np.ascontiguousarray(b, np.float64).reshape(-1, 3),
                           np.asarray(lower, np.float64), np.asarray(period, np.float64),
                           np.asarray(periodic, np.bool_))


def wrap_points(q: FloatArray, lower: FloatArray, period: FloatArray, periodic: tuple[bool, bool, bool]) -> FloatArray:
    """Wrap points into the primary periodic box ``[lower, lower + period)`` along periodic axes [m]."""
    out = np.array(q, dtype=np.float64, copy=True).reshape(-1, 3)
    for ax in range(3):
        if periodic[ax] and period[ax] > 0:
            x = lower[ax] + np.mod(out[:, ax] - lower[ax], period[ax])
            x[x >= lower[ax] + period[ax]] = lower[ax]  # np.mod can round up to the period
            out[:, ax] = x
    return out
