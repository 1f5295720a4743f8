"""Compiled deposit loops on uniform (regular, axis-aligned) grids.

Items are points (particles, contact points) carrying K values each, or segments (contact branch
vectors) carrying 9 values each; each is added with its kernel weight to the cells within the kernel's
support, found by index arithmetic (cost O(items x cells in the support), memory O(items + grid)).

Periodic directions are handled by explicit images: every item is expanded into the images (shifts
-L, 0, +L along each periodic resolved axis) whose footprint meets the grid.

Parallelism without races: the item images are sorted into blocks of ``Ws`` cells along the grid axis
with the most cells and ``W2`` cells along the next one, both larger than any footprint; the blocks are
coloured by the parities of their two indices and the four colours are processed one after the other,
all blocks of a colour in parallel (``prange`` over one list of blocks per thread, the lists balanced
by item count):
two blocks of the same colour never write the same cell, so a single
accumulation array suffices (no per-thread copies of the grid).

Accumulator layout: ``acc[ix, iy, iz, channel]`` (C order over the cells, then the channels).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from llvmlite import ir
from numba import get_num_threads, njit, prange, types
from numba.core import cgutils
from numba.extending import intrinsic

from . import kfuncs as kf

# methods
M_BIN = 0
M_POINT_GAUSS = 1
M_POINT_RADIAL = 2
M_CELL = 3
M_POINT_MERCURY = 4  # segments: point mode, visiting only MercuryCG's cells (_mercury_axis_range)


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
def _second_axis(gn: np.ndarray, res: np.ndarray, slab_axis: int, span: float, gh: np.ndarray) -> tuple[int, int]:
    """Second blocking axis (resolved, most cells, not ``slab_axis``; -1 if none) and its block width.

    ``span`` [m] bounds the extent of any item's footprint; blocks are wider than that, so two blocks
    whose indices differ by 2 or more along either axis never write the same cell.
    """
    ax2 = -1
    for k in range(3):
        if k != slab_axis and res[k] and gn[k] > 1 and (ax2 < 0 or gn[k] > gn[ax2]):
            ax2 = k
    if ax2 < 0:
        return -1, 1
    return ax2, int(math.ceil(span / gh[ax2])) + 2


@njit(cache=True)
def _bins(start: np.ndarray, nb1: int, nb2: int, color: int, nbins: int) -> tuple[np.ndarray, np.ndarray]:
    """The blocks of one colour split into ``nbins`` lists of about equal item counts (greedy, largest first).

    Returns ``ptr`` (nbins + 1,) and ``blocks``: bin b holds ``blocks[ptr[b]:ptr[b + 1]]``.
    """
    n1 = (nb1 - color // 2 + 1) // 2
    n2 = (nb2 - color % 2 + 1) // 2
    nbl = n1 * n2
    ids = np.empty(nbl, np.int64)
    cnt = np.empty(nbl, np.int64)
    for t in range(nbl):
        s = (2 * (t // n2) + color // 2) * nb2 + 2 * (t % n2) + color % 2
        ids[t] = s
        cnt[t] = start[s + 1] - start[s]
    order = np.argsort(-cnt)
    load = np.zeros(nbins, np.int64)
    owner = np.empty(nbl, np.int64)
    for q in range(nbl):
        t = order[q]
        b = int(np.argmin(load))
        owner[t] = b
        load[b] += cnt[t] + 1
    ptr = np.zeros(nbins + 1, np.int64)
    for t in range(nbl):
        ptr[owner[t] + 1] += 1
    for b in range(nbins):
        ptr[b + 1] += ptr[b]
    fill = ptr[:-1].copy()
    blocks = np.empty(nbl, np.int64)
    for t in range(nbl):
        blocks[fill[owner[t]]] = ids[t]
        fill[owner[t]] += 1
    return ptr, blocks


@njit(cache=True)
def expand_images(cmin: np.ndarray, cmax: np.ndarray, reach: float, glo: np.ndarray, gh: np.ndarray,
                  gn: np.ndarray, res: np.ndarray, per: np.ndarray, period: np.ndarray,
                  slab_axis: int, slab_w: int, ax2: int = -1,
                  w2: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Images of items (bounding boxes cmin..cmax) that meet the grid, and their block numbers.

    Blocks are ``slab_w`` cells wide along ``slab_axis`` and ``w2`` cells along ``ax2`` (-1: none).
    Returns ``item`` (K,), ``shift`` (K, 3) [m] and the sort key ``block * n_cells + reference cell`` (K,)
    with ``block = slab * nb2 + block2``, ``nb2 = gn[ax2] // w2 + 1``.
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
                            blk = j0 // slab_w
                            if ax2 >= 0:
                                j2 = int(math.floor((cmin[i, ax2] + sh[ax2] - reach - glo[ax2]) / gh[ax2]))
                                j2 = min(max(j2, 0), gn[ax2] - 1)
                                blk = blk * (gn[ax2] // w2 + 1) + j2 // w2
                            slab[cnt] = blk * (gn[0] * gn[1] * gn[2]) + flat
                        cnt += 1
        if rep == 0:
            total = cnt
    return item, shift, slab


@njit(cache=True)
def _schedule(cmin: np.ndarray, cmax: np.ndarray, reach: float, span: float, glo: np.ndarray, gh: np.ndarray,
              gn: np.ndarray, res: np.ndarray, per: np.ndarray, period: np.ndarray, slab_axis: int,
              slab_w: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, int, int]:
    """The images of items with bounding boxes cmin..cmax, sorted into blocks (see the module doc).

    ``reach`` is the kernel's reach beyond the box, ``span`` bounds a footprint's extent [m]. Returns
    ``item``, ``shift`` (as :func:`expand_images`), ``order`` (images sorted by block, then cell), the
    first sorted position of each block ``start`` (nb1 * nb2 + 1,), the block counts ``nb1``, ``nb2``
    along the two blocking axes and ``maxc``, the most cells a footprint spans along any axis (+ margin).
    """
    ax2, w2 = _second_axis(gn, res, slab_axis, span, gh)
    item, shift, slab = expand_images(cmin, cmax, reach, glo, gh, gn, res, per, period, slab_axis, slab_w, ax2, w2)
    order = np.argsort(slab)
    nb1 = gn[slab_axis] // slab_w + 1
    nb2 = gn[ax2] // w2 + 1 if ax2 >= 0 else 1
    ncell = gn[0] * gn[1] * gn[2]
    start = np.searchsorted(slab[order], np.arange(nb1 * nb2 + 1) * ncell)
    maxc = 1
    for k in range(3):
        maxc = max(maxc, int(math.ceil(span / gh[k])) + 3)
    return item, shift, order, start, nb1, nb2, maxc


@njit(cache=True)
def _mercury_axis_range(lo_coord: float, hi_coord: float, c: float, glo: float, gh: float,
                        n: int) -> tuple[int, int]:
    """Cells [i0, i1] MercuryCG visits for a contact spanning [lo_coord, hi_coord] along one axis.

    MercuryCG (CG::evaluateContact) evaluates a contact only at the cells whose centre lies within the
    cutoff ``c`` of the bounding box of its end points (in cell-index units: ``i > lo - c`` and
    ``i <= hi + c`` with ``lo``, ``hi`` the end points' fractional centre indices). Its Gauss stress
    weight reaches ``c sqrt(2)`` from the segment ends, so this clips it (``M_POINT_MERCURY``, used by
    ``UniformGrid.deposit(..., mercury_visit=True)``).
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


# ----------------------------------------------------------------------------------------- points
_ALL3 = np.ones(3, dtype=np.bool_)


@njit(cache=True, inline="always")
def _segment_box(a: np.ndarray, e: np.ndarray, c: float, glo: np.ndarray, gh: np.ndarray, gn: np.ndarray,
                 res: np.ndarray, ibuf: np.ndarray) -> bool:
    """Cell ranges ``ibuf[k] = (first, last)`` within ``c`` of the segment a -> a + e along each resolved
    axis (0, 0 along averaged ones); False if the segment's footprint misses the grid."""
    for k in range(3):
        if res[k]:
            j0, j1 = _axis_range(min(a[k], a[k] + e[k]), max(a[k], a[k] + e[k]), c, glo[k], gh[k], gn[k])
            if j1 < j0:
                return False
            ibuf[k, 0] = j0
            ibuf[k, 1] = j1
        else:
            ibuf[k, 0] = 0
            ibuf[k, 1] = 0
    return True


@njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _column_range(dx: float, dy: float, ex: float, ey: float, c2: float, zlo: float, zhi: float, gz: float,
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
def _interior_run(dx: float, dy: float, ex: float, ey: float, ez: float, c2in: float, gz0: float, ihz: float,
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
def _add(cell: np.ndarray, v: np.ndarray, ch0: int, kv: int, wgt: float) -> None:
    for q in range(kv):
        cell[ch0 + q] += wgt * v[q]


@njit(cache=True, fastmath=True)
def _point_item(y0: float, y1: float, y2: float, row: int, vals: np.ndarray, ch0: int, acc: np.ndarray,
                glo: np.ndarray, gh: np.ndarray, gn: np.ndarray, res: np.ndarray, p: np.ndarray, D: int,
                inv_vavg: float, method: int, buf: np.ndarray, ibuf: np.ndarray, accf: np.ndarray,
                v: np.ndarray) -> None:
    """Deposit one point item (``v`` = its values, copied from ``vals[row]``; ``accf`` = flat ``acc``)."""
    y = (y0, y1, y2)
    c = p[2]
    kv = vals.shape[1]
    if method == M_BIN:
        idx = ibuf[:, 0]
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
    # flat unsigned indices: no negative-index wrap-around code in the accumulation (about 1.4x faster)
    nch = np.uint64(acc.shape[3])
    sj = np.uint64(gn[2]) * nch
    si = np.uint64(gn[1]) * sj
    uch0 = np.uint64(ch0)
    ukv = np.uint64(kv)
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
            rxy = 0.0
            if method == M_CELL:
                fxy = gx[a] * gy[b] * inv_vavg
                if fxy == 0.0:
                    continue
            else:
                rxy = ux[a] + uy[b]
                if rxy >= c2:
                    continue
                fxy = gx[a] * gy[b]
            k0 = ibuf[2, 0]
            k1 = ibuf[2, 1]
            if method != M_CELL and res[2]:
                rz = math.sqrt(c2 - rxy)
                k0 = max(k0, int(math.floor((y[2] - rz - glo[2]) / gh[2] - 0.5)))
                k1 = min(k1, int(math.floor((y[2] + rz - glo[2]) / gh[2] - 0.5)) + 1)
            if k1 < k0:
                continue
            base = np.uint64(i) * si + np.uint64(j) * sj + np.uint64(k0) * nch + uch0
            if method == M_CELL:
                for kk in range(k0, k1 + 1):
                    wgt = fxy * gz[kk - ax2]
                    if wgt != 0.0:
                        if kv == 26:
                            _fma26(accf, base, wgt, v)  # type: ignore[call-arg]
                        else:
                            for q in range(ukv):
                                accf[base + q] += wgt * v[q]
                    base += nch
            elif method == M_POINT_GAUSS:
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
def _point_gauss3(y0: float, y1: float, y2: float, v: np.ndarray, accf: np.ndarray, nch: int, ch0: int,
                  glo: np.ndarray, gh: np.ndarray, gn: np.ndarray, p: np.ndarray, inv_vavg: float,
                  buf: np.ndarray, ibuf: np.ndarray) -> None:
    """Point-mode truncated Gaussian of one point on a grid with all three axes resolved.

    The same weights as :func:`_point_item` (``M_POINT_GAUSS``: products of per-axis factors inside the
    cutoff sphere), with the per-axis factors from a recurrence (exponent quadratic in the cell index;
    restarted every 16 cells) and the common 26-value rows (particles) added with a fixed trip count.
    """
    c = p[2]
    w = p[3]
    c2 = c * c
    inv2w2 = 0.5 / (w * w)
    y = (y0, y1, y2)
    for k in range(3):
        hk = gh[k]
        i0, i1 = _axis_range(y[k], y[k], c, glo[k], hk, gn[k])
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
    A = p[9] * inv_vavg
    kv = v.shape[0]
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
            base = i * si + j * sj + k0 * nch + ch0
            for kk in range(k0, k1 + 1):
                cidx = kk - kz0
                if rxy + uz[cidx] < c2:
                    wgt = fa * gz[cidx]
                    ub = np.uint64(base)
                    if kv == 26:
                        _fma26(accf, ub, wgt, v)  # type: ignore[call-arg]
                    else:
                        for q in range(kv):
                            accf[ub + np.uint64(q)] += wgt * v[q]
                base += nch


def deposit_points(pos: np.ndarray, vals: np.ndarray, ch0: int, acc: np.ndarray, glo: np.ndarray,
                   gh: np.ndarray, gn: np.ndarray, res: np.ndarray, per: np.ndarray, period: np.ndarray,
                   p: np.ndarray, D: int, inv_vavg: float, method: int, slab_axis: int, slab_w: int) -> None:
    """Add ``vals[m, :] * G(x_cell - pos[m])`` to ``acc[..., ch0:ch0+K]`` for every point m."""
    _deposit_points(pos, vals, ch0, acc, glo, gh, gn, res, per, period, p, D, inv_vavg, method, slab_axis, slab_w,
                    get_num_threads())


@njit(cache=True, parallel=True)
def _deposit_points(pos: np.ndarray, vals: np.ndarray, ch0: int, acc: np.ndarray, glo: np.ndarray,
                    gh: np.ndarray, gn: np.ndarray, res: np.ndarray, per: np.ndarray, period: np.ndarray,
                    p: np.ndarray, D: int, inv_vavg: float, method: int, slab_axis: int, slab_w: int,
                    nbins: int) -> None:
    c = p[2]
    item, shift, order, start, nb1, nb2, maxc = _schedule(pos, pos, c, 2.0 * c, glo, gh, gn, res, per, period,
                                                          slab_axis, slab_w)
    accf = acc.reshape(-1)
    nch = acc.shape[3]
    fast3 = method == M_POINT_GAUSS and D == 3
    for color in range(4):
        ptr, blocks = _bins(start, nb1, nb2, color, nbins)
        for bn in prange(nbins):
            buf = np.zeros((3, 2, maxc))
            ibuf = np.zeros((3, 2), np.int64)
            v = np.empty(vals.shape[1])
            for bq in range(ptr[bn], ptr[bn + 1]):
                s = blocks[bq]
                for q in range(start[s], start[s + 1]):
                    r = order[q]
                    m = item[r]
                    for k in range(vals.shape[1]):
                        v[k] = vals[m, k]
                    if fast3:
                        _point_gauss3(pos[m, 0] + shift[r, 0], pos[m, 1] + shift[r, 1], pos[m, 2] + shift[r, 2], v,
                                      accf, nch, ch0, glo, gh, gn, p, inv_vavg, buf, ibuf)
                    else:
                        _point_item(pos[m, 0] + shift[r, 0], pos[m, 1] + shift[r, 1], pos[m, 2] + shift[r, 2], m,
                                    vals, ch0, acc, glo, gh, gn, res, p, D, inv_vavg, method, buf, ibuf, accf, v)


# --------------------------------------------------------------------------------------- segments
@njit(cache=True, fastmath=True)
def _segment_item(a: np.ndarray, e: np.ndarray, row: int, vals: np.ndarray, ch0: int, acc: np.ndarray,
                  glo: np.ndarray, gh: np.ndarray, gn: np.ndarray, res: np.ndarray, p: np.ndarray, D: int,
                  inv_vavg: float, method: int, buf: np.ndarray, ibuf: np.ndarray, fbuf: np.ndarray) -> None:
    """Deposit one segment a -> a + e (a, e 3-vectors, e zero along averaged axes; fbuf: (32,) scratch)."""
    # MercuryCG's Gauss formula reaches c sqrt(2); M_POINT_MERCURY visits only MercuryCG's cells
    c = p[2] if method == M_POINT_MERCURY else (p[2] * math.sqrt(2.0) if p[4] != 0.0 else p[2])
    kv = vals.shape[1]
    for k in range(3):
        if res[k]:
            lo_ = min(a[k], a[k] + e[k])
            hi_ = max(a[k], a[k] + e[k])
            if method == M_POINT_MERCURY:
                i0, i1 = _mercury_axis_range(lo_, hi_, c, glo[k], gh[k], gn[k])
            else:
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
        # bt[k, i, q]: cell factor along axis k at node q (buf's memory, nodes contiguous)
        bt = buf.reshape((3, buf.shape[2], buf.shape[1]))
        for k in range(3):
            i0 = ibuf[k, 0]
            for q in range(nq):
                if not res[k]:
                    bt[k, 0, q] = 1.0
                    continue
                yk = a[k] + xs[q] * e[k]
                f_prev = kf.cdf1p(p, glo[k] + i0 * gh[k] - yk)
                for i in range(i0, ibuf[k, 1] + 1):
                    f_next = kf.cdf1p(p, glo[k] + (i + 1) * gh[k] - yk)
                    bt[k, i - i0, q] = (f_next - f_prev) / gh[k]
                    f_prev = f_next
        fxy = fbuf
        accf = acc.reshape(-1)
        vrow = vals[row]
        nch = np.uint64(acc.shape[3])
        sj = np.uint64(gn[2]) * nch
        si = np.uint64(gn[1]) * sj
        uch0 = np.uint64(ch0)
        ukv = np.uint64(kv)
        for i in range(ibuf[0, 0], ibuf[0, 1] + 1):
            ia = i - ibuf[0, 0]
            for j in range(ibuf[1, 0], ibuf[1, 1] + 1):
                jb = j - ibuf[1, 0]
                anyv = False
                for q in range(nq):
                    fxy[q] = ws[q] * bt[0, ia, q] * bt[1, jb, q] * inv_vavg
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
                            _fma9(accf, base, wgt, vrow)  # type: ignore[call-arg]
                        else:
                            for q in range(ukv):
                                accf[base + q] += wgt * vrow[q]
                    base += nch
        return
    # point mode: exact line integral per cell centre, columns pruned by their distance to the segment
    kind = int(p[0])
    inline_gauss = kind == kf.KIND_GAUSS and p[4] == 0.0 and D > 0
    merc = p[4] != 0.0
    c2 = c * c
    cc = p[2]  # the kernel's own cutoff (c may be enlarged for MercuryCG's formula)
    L2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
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
                k0, k1 = _column_range(dx, dy, e[0], e[1], c2, zlo, zhi, glo[2], gh[2], k0, k1)
                if k1 < k0:
                    continue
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


# ------------------------------------------------------------ point-mode Gaussian segments (fast path)
@njit(cache=True, inline="always", fastmath=True)
def _segment_frame(e: np.ndarray, w: float, A: float) -> tuple[float, float, float, float, float, float, float]:
    """A segment's length L, unit vector (nx, ny, nz), 1 / 2w^2, 1 / (sqrt(2) w) and the closed form's
    prefactor A w sqrt(pi / 2) / L (A the kernel's normalisation) for the point-mode Gaussian paths."""
    L = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    return L, e[0] / L, e[1] / L, e[2] / L, 0.5 / (w * w), 1.0 / (kf.SQRT2 * w), A * w * kf.SQRT_PI_2 / L


@njit(cache=True, inline="always", fastmath=True)
def _add9(accf: np.ndarray, base: int, wgt: float, v0: float, v1: float, v2: float, v3: float, v4: float,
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


@njit(cache=True, fastmath=True, error_model="numpy")
def _seg_gauss_point(a: np.ndarray, e: np.ndarray, v: np.ndarray, accf: np.ndarray, nch: int, ch0: int,
                     glo: np.ndarray, gh: np.ndarray, gn: np.ndarray, res: np.ndarray, p: np.ndarray, D: int,
                     inv_vavg: float, etab: np.ndarray, ibuf: np.ndarray) -> None:
    """Point-mode truncated-Gaussian line integral of one segment a -> a + e (9 values ``v``), D < 3.

    On 2-D maps and 1-D profiles (one or a few cells per column, where per-segment quadrature tables
    cost more than they save; 3-D grids use :func:`_seg_gauss_point3`): the exact closed form at every
    cell, with ``exp(-q^2 / 2w^2)`` by recurrence along the column and erf tabulated.
    """
    c = p[2]
    w = p[3]
    c2 = c * c
    i0 = ibuf[:, 0]  # views of a per-thread buffer: no allocation per item
    i1 = ibuf[:, 1]
    if not _segment_box(a, e, c, glo, gh, gn, res, ibuf):
        return
    ex, ey, ez = e[0], e[1], e[2]
    L, nx, ny, nz, inv2w2, ws2i, pref = _segment_frame(e, w, p[6 + D] * inv_vavg)
    v0, v1, v2, v3, v4, v5, v6, v7, v8 = v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8]
    zlo = min(a[2], a[2] + ez)
    zhi = max(a[2], a[2] + ez)
    gz0 = glo[2] - a[2]
    hz = gh[2]
    aq = hz * hz * (1.0 - nz * nz) if res[2] else 0.0  # q2 = q2_0 + bq m + aq m^2 along a column
    qq = math.exp(-2.0 * aq * inv2w2)
    sy = gn[2] * nch
    sx = gn[1] * sy
    for i in range(i0[0], i1[0] + 1):
        dx = (glo[0] + (i + 0.5) * gh[0] - a[0]) if res[0] else 0.0
        for j in range(i0[1], i1[1] + 1):
            dy = (glo[1] + (j + 0.5) * gh[1] - a[1]) if res[1] else 0.0
            k0 = i0[2]
            k1 = i1[2]
            if res[2]:
                k0, k1 = _column_range(dx, dy, ex, ey, c2, zlo, zhi, glo[2], hz, k0, k1)
                if k1 < k0:
                    continue
            rxy = dx * dx + dy * dy
            txy = dx * nx + dy * ny
            base = i * sx + j * sy + k0 * nch + ch0
            # exp(-q2 / 2w^2) along the column by recurrence: q2 is quadratic in the cell index (relative
            # error ~ m^2 ulp after m cells; restarted every 16 cells)
            dz0 = (gz0 + (k0 + 0.5) * hz) if res[2] else 0.0
            dn0 = txy + dz0 * nz
            bq = 2.0 * hz * (dz0 - dn0 * nz) if res[2] else 0.0
            eq = math.exp(-(rxy + dz0 * dz0 - dn0 * dn0) * inv2w2)
            rq = math.exp(-(bq + aq) * inv2w2) if res[2] else 1.0
            for kk in range(k0, k1 + 1):
                mrow = kk - k0
                if mrow > 0 and (mrow & 15) == 0:  # restart the recurrence (bounds the error growth)
                    dzr = gz0 + (kk + 0.5) * hz
                    dnr = txy + dzr * nz
                    eq = math.exp(-(rxy + dzr * dzr - dnr * dnr) * inv2w2)
                    rq = math.exp(-(bq + aq * (2 * mrow + 1)) * inv2w2)
                ecur = eq
                eq *= rq
                rq *= qq
                dz = (gz0 + (kk + 0.5) * hz) if res[2] else 0.0
                dn = txy + dz * nz
                q2 = max(rxy + dz * dz - dn * dn, 0.0)
                if q2 < c2:
                    hh = math.sqrt(c2 - q2)
                    u_hi = min(L - dn, hh)
                    u_lo = max(-dn, -hh)
                    if u_hi > u_lo:
                        wgt = pref * ecur * (kf.erf_fast(u_hi * ws2i, etab) - kf.erf_fast(u_lo * ws2i, etab))
                        _add9(accf, base, wgt, v0, v1, v2, v3, v4, v5, v6, v7, v8)
                base += nch


@njit(cache=True, fastmath=True, error_model="numpy")
def _seg_gauss_point3_tab(a: np.ndarray, e: np.ndarray, v: np.ndarray, accf: np.ndarray, nch: int, ch0: int,
                          glo: np.ndarray, gh: np.ndarray, gn: np.ndarray, p: np.ndarray, inv_vavg: float,
                          tab: np.ndarray, fxy: np.ndarray, gw: np.ndarray, etab: np.ndarray,
                          ibuf: np.ndarray) -> None:
    """Point-mode truncated-Gaussian line integral of one segment a -> a + e on a 3-D grid (9 values ``v``),
    for the cases :func:`_seg_gauss_point3` leaves out (cutoffs beyond ``ERF_POLY_XMAX`` sqrt(2) w, segments
    shorter than ``POLY_MIN_L`` w).

    Along each grid column the cells whose centre lies within the cutoff of both segment ends (the whole
    segment inside the kernel support: an interval of the column, found in closed form from a sphere
    shrunk by 1e-10 c^2, so rounding can only send a cell to the exact branch) get a Gauss-Legendre sum
    over ``nq = 6 + ceil(2 L / w)`` nodes of products of per-axis Gaussian factors (``tab[k, i, q]``,
    built once per segment; measured error < 5e-15 of the line integral's maximum for L / w <= 12). The
    other cells (segment clipped by the cutoff sphere, or L / w > 12) use the exact closed form with two
    tabulated erf. Every ``exp(-u^2 / 2w^2)`` on a line of equally spaced cells comes from a two-term
    recurrence (the exponent is quadratic in the cell index): 2 exp per (axis, node) for the tables and
    3 per x-row of cells for ``exp(-q^2 / 2w^2)`` (q the distance to the segment's line), restarted
    every 16 steps (relative error below ~1e-13).
    """
    c = p[2]
    w = p[3]
    c2 = c * c
    i0 = ibuf[:, 0]  # views of a per-thread buffer: no allocation per item
    i1 = ibuf[:, 1]
    if not _segment_box(a, e, c, glo, gh, gn, _ALL3, ibuf):
        return
    ex, ey, ez = e[0], e[1], e[2]
    A = p[9] * inv_vavg
    L, nx, ny, nz, inv2w2, ws2i, pref = _segment_frame(e, w, A)
    lam = L / w
    use_q = lam <= 12.0
    nq = 0
    if use_q:
        nq = min(32, 6 + int(math.ceil(2.0 * lam)))
        xs = kf.GL_X[nq - 1]
        wq = kf.GL_W[nq - 1]
        for q in range(nq):
            gw[q] = A * wq[q]
        for k in range(3):
            hk = gh[k]
            qk = math.exp(-2.0 * hk * hk * inv2w2)
            for q in range(nq):
                u0 = glo[k] + (i0[k] + 0.5) * hk - a[k] - xs[q] * e[k]
                t = 0.0
                r = 0.0
                for i in range(i0[k], i1[k] + 1):
                    m = i - i0[k]
                    if (m & 15) == 0:
                        u = u0 + m * hk
                        t = math.exp(-u * u * inv2w2)
                        r = math.exp(-(2.0 * u * hk + hk * hk) * inv2w2)
                    tab[k, m, q] = t
                    t *= r
                    r *= qk
    v0, v1, v2, v3, v4, v5, v6, v7, v8 = v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8]
    zlo = min(a[2], a[2] + ez)
    zhi = max(a[2], a[2] + ez)
    gz0 = glo[2] - a[2]
    hy = gh[1]
    hz = gh[2]
    kb = i0[2]
    ihz = 1.0 / hz
    c2in = c2 * (1.0 - 1e-10)
    dzb = gz0 + (kb + 0.5) * hz
    aq = hz * hz * (1.0 - nz * nz)  # q2 = q2_b + bq m + aq m^2 along a column from kb
    qq = math.exp(-2.0 * aq * inv2w2)
    ay = hy * hy * (1.0 - ny * ny)  # the same along y at kb
    sig = math.exp(-2.0 * ay * inv2w2)
    rho = math.exp(2.0 * hz * hy * ny * nz * inv2w2)  # ratio of the column's first z-ratio from j to j + 1
    sy = gn[2] * nch
    sx = gn[1] * sy
    for i in range(i0[0], i1[0] + 1):
        dx = glo[0] + (i + 0.5) * gh[0] - a[0]
        ia = i - i0[0]
        Ej = 0.0
        sj = 0.0
        Rj = 0.0
        for j in range(i0[1], i1[1] + 1):
            dy = glo[1] + (j + 0.5) * hy - a[1]
            mj = j - i0[1]
            if (mj & 15) == 0:  # (re)start the y recurrences at (i, j, kb)
                dnb = dx * nx + dy * ny + dzb * nz
                Ej = math.exp(-(dx * dx + dy * dy + dzb * dzb - dnb * dnb) * inv2w2)
                sj = math.exp(-(2.0 * hy * (dy - ny * dnb) + ay) * inv2w2)
                Rj = math.exp(-(2.0 * hz * (dzb - nz * dnb) + aq) * inv2w2)
            eq = Ej
            rq = Rj
            Ej *= sj
            sj *= sig
            Rj *= rho
            jb = j - i0[1]
            k0, k1 = _column_range(dx, dy, ex, ey, c2, zlo, zhi, glo[2], hz, kb, i1[2])
            if k1 < k0:
                continue
            kA = 0
            kB = -1
            if use_q:
                # interior run from a sphere shrunk by 1e-10 c^2: rounding can only move a cell from the
                # quadrature to the closed form, which is exact everywhere
                kA, kB = _interior_run(dx, dy, ex, ey, ez, c2in, gz0, ihz, k0, k1)
            if kA <= kB:
                for q in range(nq):
                    fxy[q] = gw[q] * tab[0, ia, q] * tab[1, jb, q]
            txy = dx * nx + dy * ny
            rxy = dx * dx + dy * dy
            # advance the z recurrence from kb to k0 (a long way: restart it at k0 instead)
            m0 = k0 - kb
            if m0 < 16:
                for _ in range(m0):
                    eq *= rq
                    rq *= qq
            base = i * sx + j * sy + k0 * nch + ch0
            for kk in range(k0, k1 + 1):
                if ((kk - k0) & 15) == 0 and (kk > k0 or m0 >= 16):  # restart (bounds the error growth)
                    dzr = gz0 + (kk + 0.5) * hz
                    dnr = txy + dzr * nz
                    eq = math.exp(-(rxy + dzr * dzr - dnr * dnr) * inv2w2)
                    rq = math.exp(-(2.0 * hz * (dzr - nz * dnr) + aq) * inv2w2)
                ecur = eq
                eq *= rq
                rq *= qq
                if kA <= kk <= kB:  # the whole segment inside the cutoff sphere: quadrature
                    kc = kk - kb
                    wgt = 0.0
                    for q in range(nq):
                        wgt += fxy[q] * tab[2, kc, q]
                else:  # clipped by the cutoff sphere: closed form
                    dz = gz0 + (kk + 0.5) * hz
                    dn = txy + dz * nz
                    q2 = max(rxy + dz * dz - dn * dn, 0.0)
                    if q2 >= c2:
                        base += nch
                        continue
                    hh = math.sqrt(c2 - q2)
                    u_hi = min(L - dn, hh)
                    u_lo = max(-dn, -hh)
                    if u_hi <= u_lo:
                        base += nch
                        continue
                    wgt = pref * ecur * (kf.erf_fast(u_hi * ws2i, etab) - kf.erf_fast(u_lo * ws2i, etab))
                _add9(accf, base, wgt, v0, v1, v2, v3, v4, v5, v6, v7, v8)
                base += nch


_F64 = ir.DoubleType()
_V4 = ir.VectorType(_F64, 4)
_I64 = ir.IntType(64)
_I32 = ir.IntType(32)


def _elem_ptr(context, builder, aty, arr, idx):  # type: ignore[no-untyped-def]
    """LLVM pointer to ``arr[idx]`` of a 1-D numba array (no wrap-around, no bounds check)."""
    a = context.make_array(aty)(context, builder, arr)
    return cgutils.get_item_pointer(context, builder, aty, a, [idx], wraparound=False, boundscheck=False)


def _load4(builder, ptr, off):  # type: ignore[no-untyped-def]
    """The four doubles at ``ptr + off`` as one vector (unaligned)."""
    return builder.load(builder.bitcast(builder.gep(ptr, [_I64(off)]), _V4.as_pointer()), align=8)


def _fmuladd(builder, ty):  # type: ignore[no-untyped-def]
    """LLVM's ``llvm.fmuladd`` for ``ty`` (a double or a vector of four)."""
    name = "llvm.fmuladd.v4f64" if ty == _V4 else "llvm.fmuladd.f64"
    return cgutils.get_or_insert_function(builder.module, ir.FunctionType(ty, [ty, ty, ty]), name)


def _fma_intrinsic(n: int):  # type: ignore[no-untyped-def]
    """An intrinsic ``f(arr, base, wgt, v)``: ``arr[base:base + n] += wgt * v[:n]`` as n // 4 four-wide fused
    multiply-adds and n % 4 scalar ones (numba leaves LLVM's SLP vectoriser off, so n scalar updates are
    not combined by themselves, and a loop vectoriser's version checks for aliasing at every call).
    Unchecked: ``base + n <= arr.size`` and ``v.size >= n`` are the caller's (both C-contiguous float64)."""

    def fma(typingctx, arr, base, wgt, v):  # type: ignore[no-untyped-def]
        sig = types.void(arr, base, wgt, v)

        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            aty, _, _, vty = signature.args
            ap = _elem_ptr(context, builder, aty, args[0], args[1])
            vp = _elem_ptr(context, builder, vty, args[3], _I64(0))
            w = args[2]
            wv = builder.insert_element(ir.Constant(_V4, None), w, _I32(0))
            wv = builder.shuffle_vector(wv, ir.Constant(_V4, None), ir.Constant(ir.VectorType(_I32, 4), [0] * 4))
            fma4 = _fmuladd(builder, _V4)
            fma1 = _fmuladd(builder, _F64)
            for off in range(0, n - n % 4, 4):
                pa = builder.bitcast(builder.gep(ap, [_I64(off)]), _V4.as_pointer())
                builder.store(builder.call(fma4, [wv, _load4(builder, vp, off), builder.load(pa, align=8)]), pa,
                              align=8)
            for off in range(n - n % 4, n):
                pa = builder.gep(ap, [_I64(off)])
                pv = builder.gep(vp, [_I64(off)])
                builder.store(builder.call(fma1, [w, builder.load(pv), builder.load(pa)]), pa)
            return context.get_dummy_value()

        return sig, codegen

    fma.__name__ = fma.__qualname__ = f"_fma{n}"
    return intrinsic(fma)


_fma9 = _fma_intrinsic(9)  # a contact's nine stress values
_fma26 = _fma_intrinsic(26)  # a particle's 26 values (N_PARTICLE_CHANNELS)


def _dot_intrinsic(n: int):  # type: ignore[no-untyped-def]
    """An intrinsic ``f(x, ix, y, iy) = sum_k x[ix + k] y[iy + k]`` over k < n (n a multiple of 4) by
    four-wide fused multiply-adds into one accumulator and a final horizontal sum (1-D C-contiguous float64
    arrays; bounds unchecked, the caller's)."""

    def dot(typingctx, x, ix, y, iy):  # type: ignore[no-untyped-def]
        sig = types.float64(x, ix, y, iy)

        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            xty, _, yty, _ = signature.args
            xp = _elem_ptr(context, builder, xty, args[0], args[1])
            yp = _elem_ptr(context, builder, yty, args[2], args[3])
            fma4 = _fmuladd(builder, _V4)
            acc = None
            for off in range(0, n, 4):
                lx = _load4(builder, xp, off)
                ly = _load4(builder, yp, off)
                acc = builder.fmul(lx, ly) if acc is None else builder.call(fma4, [lx, ly, acc])
            lo = builder.shuffle_vector(acc, acc, ir.Constant(ir.VectorType(_I32, 2), [0, 1]))
            hi = builder.shuffle_vector(acc, acc, ir.Constant(ir.VectorType(_I32, 2), [2, 3]))
            s2 = builder.fadd(lo, hi)
            return builder.fadd(builder.extract_element(s2, _I32(0)), builder.extract_element(s2, _I32(1)))

        return sig, codegen

    dot.__name__ = dot.__qualname__ = f"_dot{n}"
    return intrinsic(dot)


_dot4 = _dot_intrinsic(4)
_dot8 = _dot_intrinsic(8)


@njit(cache=True, inline="always")
def _dot4n(n4: int, x: np.ndarray, ix: int | np.uint64, y: np.ndarray, iy: int | np.uint64) -> float:
    """``sum_k x[ix + k] y[iy + k]`` over k < n4, n4 in 8, 12, .., 32: one eight-wide dot product and one
    four-wide one per further four terms."""
    s: float = _dot8(x, ix, y, iy)
    for off in range(8, n4, 4):
        s += _dot4(x, ix + off, y, iy + off)
    return s


_IF = tuple(1.0 / math.factorial(k) for k in range(14))  # 1 / k!
ERF_POLY_DEG = 18
#: :func:`_seg_gauss_point3` for cutoffs up to ``ERF_POLY_XMAX sqrt(2) w`` (3.53 w; |error| of the erf
#: polynomial < 4e-15 up to there) and segments of at least ``POLY_MIN_L w`` (below, the difference of two
#: erf loses digits: :func:`_seg_gauss_point3_tab` integrates those by quadrature)
ERF_POLY_XMAX = 2.5
POLY_MIN_L = 0.05


@njit(cache=True, inline="always", fastmath=True)
def _erf_poly(x: float, cf: np.ndarray, it2: float) -> float:
    """erf(x) for |x| <= xmax by ``x P(2 x^2 / xmax^2 - 1)`` (``cf`` monomial coefficients, it2 = 2 / xmax^2):
    straight-line code (no table, no branch), so a loop of them vectorises."""
    y = min(x * x * it2, 2.0) - 1.0
    # Estrin's scheme (degree 18): short dependency chains, so consecutive cells overlap in the pipeline
    y2 = y * y
    y4 = y2 * y2
    y8 = y4 * y4
    q0 = (cf[0] + cf[1] * y) + (cf[2] + cf[3] * y) * y2
    q1 = (cf[4] + cf[5] * y) + (cf[6] + cf[7] * y) * y2
    q2 = (cf[8] + cf[9] * y) + (cf[10] + cf[11] * y) * y2
    q3 = (cf[12] + cf[13] * y) + (cf[14] + cf[15] * y) * y2
    q4 = (cf[16] + cf[17] * y) + cf[18] * y2
    return x * (((q0 + q1 * y4) + (q2 + q3 * y4) * y8) + q4 * (y8 * y8))


@njit(cache=True, inline="always", fastmath=True)
def _exp_poly(y: float) -> float:
    """exp(y) for -6.25 <= y <= 0 (relative error < 6e-15): Taylor polynomial of degree 13 of exp(y / 16)
    by Estrin's scheme, squared four times. Straight-line code, so a loop of them vectorises."""
    z = y * 0.0625
    z2 = z * z
    z4 = z2 * z2
    z8 = z4 * z4
    p0 = (1.0 + z) + (_IF[2] + _IF[3] * z) * z2
    p1 = (_IF[4] + _IF[5] * z) + (_IF[6] + _IF[7] * z) * z2
    p2 = (_IF[8] + _IF[9] * z) + (_IF[10] + _IF[11] * z) * z2
    p3 = _IF[12] + _IF[13] * z
    r = (p0 + p1 * z4) + (p2 + p3 * z4) * z8
    r *= r
    r *= r
    r *= r
    return r * r


@njit(cache=True, fastmath=True, error_model="numpy")
def _seg_gauss_point3(a: np.ndarray, e: np.ndarray, v: np.ndarray, accf: np.ndarray, nch: int, ch0: int,
                      glo: np.ndarray, gh: np.ndarray, gn: np.ndarray, p: np.ndarray, inv_vavg: float,
                      cf: np.ndarray, ibuf: np.ndarray, DN: np.ndarray, Q2: np.ndarray, W: np.ndarray,
                      runs: np.ndarray, tq: np.ndarray, fxy: np.ndarray, WQ: np.ndarray) -> None:
    """Point-mode truncated-Gaussian line integral of one segment a -> a + e on a 3-D grid (9 values ``v``).

    The exact line integral of the truncated kernel at every cell centre x within the cutoff c of the
    segment, in three passes over the segment's footprint:

    1. per grid column, the cells within c of the segment: the column's z-interval inside the capsule
       (the hull of its parts in the two end spheres and the cylinder, computed for a capsule grown by
       1e-10 c^2, so that rounding only ever adds cells of zero weight; :func:`_column_range` first drops
       the columns that miss it), split into the run of cells within c of *both* segment ends
       (:func:`_interior_run`) and the rest. Inside the run
       the whole segment is inside the kernel's support, the integrand is a smooth Gaussian in s, and the
       weight is a Gauss-Legendre sum over ``nq = 6 + ceil(2 L / w)`` nodes of products of per-axis
       Gaussian factors (tables ``tq`` built once per segment by :func:`_exp_poly`; a four-wide dot
       product per cell, :func:`_dot4n`; error < 5e-15 of the line integral's maximum for L / w <= 12).
       For the other cells the distances along and to the segment's line are stored.
    2. those cells' weights by the closed form
       ``pref exp(-q^2 / 2w^2) (erf(u_hi / sqrt(2) w) - erf(u_lo / sqrt(2) w))`` (q the distance from x to
       the line, [u_lo, u_hi] the part of the segment inside the sphere of radius c about x) in one
       branch-free loop that LLVM vectorises: exp and erf by polynomials (:func:`_exp_poly`,
       :func:`_erf_poly`; relative error < 6e-15, absolute < 4e-15); cells outside the sphere get zero.
    3. ``v`` times the weights added to the column's cells, 4-wide (:func:`_fma9`).

    ``DN``, ``Q2``, ``W``, ``WQ`` (cells), ``runs`` (columns), ``tq`` (3 x maxc x 32 tables) and ``fxy``
    (32) are per-thread scratch.
    """
    c = p[2]
    w = p[3]
    c2 = c * c
    i0 = ibuf[:, 0]
    i1 = ibuf[:, 1]
    if not _segment_box(a, e, c, glo, gh, gn, _ALL3, ibuf):
        return
    ex, ey, ez = e[0], e[1], e[2]
    A = p[9] * inv_vavg
    L, nx, ny, nz, inv2w2, ws2i, pref = _segment_frame(e, w, A)
    xm = c * ws2i
    it2 = 2.0 / (xm * xm)
    lam = L / w
    use_q = lam <= 12.0
    nq4 = 0
    ms = np.uint64(32)
    tstride = np.uint64(0)
    if use_q:
        nq = min(32, 6 + int(math.ceil(2.0 * lam)))
        nq4 = (nq + 3) // 4 * 4  # padded nodes have zero weight (GL tables are zero beyond nq)
        xs = kf.GL_X[nq - 1]
        wq = kf.GL_W[nq - 1]
        # tq[(k * maxc + m) * 32 + q]: exp(-u^2 / 2w^2) of axis k's m-th cell centre at node q (|u| <= c
        # wherever it is used, i.e. in the interior runs)
        maxc = np.uint64(tq.shape[0] // 96)
        tstride = maxc * ms
        for k in range(3):
            hk = gh[k]
            ek = e[k]
            tb = np.uint64(k) * tstride
            for m in range(i1[k] - i0[k] + 1):
                um = glo[k] + (i0[k] + m + 0.5) * hk - a[k]
                row = tb + np.uint64(m) * ms
                for q in range(nq4):
                    u = um - xs[q] * ek
                    tq[row + np.uint64(q)] = _exp_poly(max(-u * u * inv2w2, -6.25))
    zlo = min(a[2], a[2] + ez)
    zhi = max(a[2], a[2] + ez)
    gz0 = glo[2] - a[2]
    hz = gh[2]
    ihz = 1.0 / hz
    c2in = c2 * (1.0 - 1e-10)
    c2o = c2 * (1.0 + 1e-10)
    axy = nx * nx + ny * ny  # 1 - nz^2
    kb = i0[2]
    sy = gn[2] * nch
    sx = gn[1] * sy
    npt = 0
    nqc = 0
    nr = 0
    for i in range(i0[0], i1[0] + 1):
        dx = glo[0] + (i + 0.5) * gh[0] - a[0]
        rowx = np.uint64(i - i0[0]) * ms
        for j in range(i0[1], i1[1] + 1):
            dy = glo[1] + (j + 0.5) * gh[1] - a[1]
            k0, k1 = _column_range(dx, dy, ex, ey, c2, zlo, zhi, glo[2], hz, i0[2], i1[2])
            if k1 < k0:
                continue
            txy = dx * nx + dy * ny
            rxy = dx * dx + dy * dy
            # the column's cells inside the capsule (the cells within c of the segment: a z-interval, the
            # hull of its parts in the two end spheres and the cylinder), from a capsule grown by 1e-10 c^2
            # so that rounding only keeps cells whose weight is zero
            zc0 = 1e300
            zc1 = -1e300
            if rxy < c2o:
                s = math.sqrt(c2o - rxy)
                zc0 = -s
                zc1 = s
            rb2 = (dx - ex) * (dx - ex) + (dy - ey) * (dy - ey)
            if rb2 < c2o:
                s = math.sqrt(c2o - rb2)
                zc0 = min(zc0, ez - s)
                zc1 = max(zc1, ez + s)
            if axy > 0.0:
                bq = txy * nz
                disc = bq * bq - axy * (rxy - txy * txy - c2o)
                if disc > 0.0:
                    sq = math.sqrt(disc)
                    z1 = (bq - sq) / axy
                    z2 = (bq + sq) / axy
                    if nz != 0.0:
                        zt0 = -txy / nz
                        zt1 = (L - txy) / nz
                        z1 = max(z1, min(zt0, zt1))
                        z2 = min(z2, max(zt0, zt1))
                    elif txy < 0.0 or txy > L:
                        z2 = z1 - 1.0
                    if z2 >= z1:
                        zc0 = min(zc0, z1)
                        zc1 = max(zc1, z2)
            if zc1 < zc0:
                continue
            k0 = max(k0, int(math.ceil((zc0 - gz0) * ihz - 0.5)))
            k1 = min(k1, int(math.floor((zc1 - gz0) * ihz - 0.5)))
            if k1 < k0:
                continue
            kA = k0
            kB = k0 - 1
            if use_q:
                kA, kB = _interior_run(dx, dy, ex, ey, ez, c2in, gz0, ihz, k0, k1)
            runs[nr, 0] = i * sx + j * sy + k0 * nch + ch0
            runs[nr, 1] = kA - k0
            runs[nr, 2] = kB - kA + 1
            runs[nr, 3] = k1 - kB
            nr += 1
            up = np.uint64(npt - k0)
            for kk in range(k0, kA):
                dz = gz0 + (kk + 0.5) * hz
                DN[up + np.uint64(kk)] = txy + dz * nz
                Q2[up + np.uint64(kk)] = rxy + dz * dz
            npt += kA - k0
            up = np.uint64(npt - (kB + 1))
            for kk in range(kB + 1, k1 + 1):
                dz = gz0 + (kk + 0.5) * hz
                DN[up + np.uint64(kk)] = txy + dz * nz
                Q2[up + np.uint64(kk)] = rxy + dz * dz
            npt += k1 - kB
            if kB >= kA:
                rowy = tstride + np.uint64(j - i0[1]) * ms
                for q in range(nq4):
                    fxy[q] = A * wq[q] * tq[rowx + np.uint64(q)] * tq[rowy + np.uint64(q)]
                rowz = np.uint64(2) * tstride + np.uint64(kA - kb) * ms
                uq = np.uint64(nqc)
                for t in range(np.uint64(kB - kA + 1)):
                    WQ[uq + t] = _dot4n(nq4, fxy, 0, tq, rowz + t * ms)
                nqc += kB - kA + 1
    for t in range(np.uint64(npt)):
        dn = DN[t]
        q2 = max(Q2[t] - dn * dn, 0.0)
        hh = math.sqrt(max(c2 - q2, 0.0))
        ul = max(-dn, -hh) * ws2i
        uh = max(min(L - dn, hh) * ws2i, ul)
        ec = _exp_poly(-min(q2, c2) * inv2w2)
        W[t] = pref * ec * (_erf_poly(uh, cf, it2) - _erf_poly(ul, cf, it2))
    u = np.uint64(0)
    uq = np.uint64(0)
    for r in range(nr):
        base = runs[r, 0]
        for _ in range(runs[r, 1]):
            _fma9(accf, np.uint64(base), W[u], v)  # type: ignore[call-arg]
            base += nch
            u += np.uint64(1)
        for _ in range(runs[r, 2]):
            _fma9(accf, np.uint64(base), WQ[uq], v)  # type: ignore[call-arg]
            base += nch
            uq += np.uint64(1)
        for _ in range(runs[r, 3]):
            _fma9(accf, np.uint64(base), W[u], v)  # type: ignore[call-arg]
            base += nch
            u += np.uint64(1)


def deposit_segments(a0: np.ndarray, e0: np.ndarray, vals: np.ndarray, ch0: int, acc: np.ndarray,
                     glo: np.ndarray, gh: np.ndarray, gn: np.ndarray, res: np.ndarray, per: np.ndarray,
                     period: np.ndarray, p: np.ndarray, D: int, inv_vavg: float, method: int,
                     slab_axis: int, slab_w: int) -> None:
    """Add ``vals[m, :] * int_0^1 G(x_cell - a_m - s e_m) ds`` to ``acc[..., ch0:ch0+K]``."""
    xm = float(p[2]) / (math.sqrt(2.0) * float(p[3])) if p[3] > 0.0 else 0.0
    # the erf polynomial when the cutoff is in its range (which segments take that path is decided in the
    # compiled loop, with the other fast-path conditions)
    cf = erf_poly_coeffs(xm) if D == 3 and 0.0 < xm <= ERF_POLY_XMAX else np.zeros(1)
    _deposit_segments(a0, e0, vals, ch0, acc, glo, gh, gn, res, per, period, p, D, inv_vavg, method, slab_axis,
                      slab_w, get_num_threads(), cf)


@functools.lru_cache(maxsize=16)
def erf_poly_coeffs(xmax: float) -> np.ndarray:
    """Monomial coefficients (ERF_POLY_DEG + 1,) of P with erf(x) = x P(2 x^2 / xmax^2 - 1), |x| <= xmax:
    Chebyshev interpolation of erf(sqrt(t)) / sqrt(t) in t = x^2 at 64 nodes (|error| < 4e-15 for
    xmax <= ERF_POLY_XMAX; measured in the tests)."""
    nodes = np.cos(np.pi * (np.arange(64) + 0.5) / 64)
    t = (nodes + 1.0) * 0.5 * xmax * xmax
    r = np.sqrt(t)
    f = np.array([math.erf(x) / x for x in r])
    cheb = np.polynomial.chebyshev.chebfit(nodes, f, ERF_POLY_DEG)
    out = np.ascontiguousarray(np.polynomial.chebyshev.cheb2poly(cheb), dtype=np.float64)
    out.setflags(write=False)
    return out


@njit(cache=True, parallel=True)
def _deposit_segments(a0: np.ndarray, e0: np.ndarray, vals: np.ndarray, ch0: int, acc: np.ndarray,
                      glo: np.ndarray, gh: np.ndarray, gn: np.ndarray, res: np.ndarray, per: np.ndarray,
                      period: np.ndarray, p: np.ndarray, D: int, inv_vavg: float, method: int,
                      slab_axis: int, slab_w: int, nbins: int, cf: np.ndarray) -> None:
    c = p[2] * math.sqrt(2.0) if p[4] != 0.0 else p[2]
    m = a0.shape[0]
    cmin = np.empty((m, 3))
    cmax = np.empty((m, 3))
    for i in range(m):
        for k in range(3):
            cmin[i, k] = min(a0[i, k], a0[i, k] + e0[i, k])
            cmax[i, k] = max(a0[i, k], a0[i, k] + e0[i, k])
    maxe = 0.0
    for i in range(m):
        for k in range(3):
            maxe = max(maxe, abs(e0[i, k]))
    item, shift, order, start, nb1, nb2, maxc = _schedule(cmin, cmax, c, 2.0 * c + maxe, glo, gh, gn, res, per,
                                                          period, slab_axis, slab_w)
    # fast path: point-mode Gaussian (own formula), 9 values per segment
    fast_gauss = (method == M_POINT_RADIAL and int(p[0]) == kf.KIND_GAUSS and p[4] == 0.0 and D > 0
                  and vals.shape[1] == 9)
    etab = kf.erf_table(p[2] / (kf.SQRT2 * p[3]) + 0.1) if fast_gauss else np.zeros((1, kf.ERF_DEG + 1))
    use_poly = cf.shape[0] == ERF_POLY_DEG + 1
    lmin2 = (POLY_MIN_L * p[3]) ** 2
    nch = acc.shape[3]
    accf = acc.reshape(-1)
    for color in range(4):
        ptr, blocks = _bins(start, nb1, nb2, color, nbins)
        for bn in prange(nbins):
            buf = np.zeros((3, 32, maxc))
            ibuf = np.zeros((3, 2), np.int64)
            a = np.empty(3)
            e = np.empty(3)
            tab = np.empty((3, maxc, 32))
            fxy = np.empty(32)
            gw = np.empty(32)
            v = np.empty(vals.shape[1])
            DN = np.empty(maxc * maxc * maxc)
            Q2 = np.empty(maxc * maxc * maxc)
            W = np.empty(maxc * maxc * maxc)
            runs = np.empty((maxc * maxc, 4), np.int64)
            tq = np.zeros(3 * maxc * 32)
            WQ = np.empty(maxc * maxc * maxc)
            for bq in range(ptr[bn], ptr[bn + 1]):
                s = blocks[bq]
                for q in range(start[s], start[s + 1]):
                    r = order[q]
                    mm = item[r]
                    for k in range(3):
                        a[k] = a0[mm, k] + shift[r, k]
                        e[k] = e0[mm, k]
                    l2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
                    if fast_gauss and l2 > 1e-24 * p[2] * p[2]:
                        for k in range(vals.shape[1]):
                            v[k] = vals[mm, k]
                        if D == 3 and use_poly and l2 >= lmin2:
                            _seg_gauss_point3(a, e, v, accf, nch, ch0, glo, gh, gn, p, inv_vavg, cf, ibuf, DN, Q2,
                                              W, runs, tq, fxy, WQ)
                        elif D == 3:
                            _seg_gauss_point3_tab(a, e, v, accf, nch, ch0, glo, gh, gn, p, inv_vavg, tab, fxy, gw,
                                                  etab, ibuf)
                        else:
                            _seg_gauss_point(a, e, v, accf, nch, ch0, glo, gh, gn, res, p, D, inv_vavg, etab,
                                             ibuf)
                    else:
                        _segment_item(a, e, mm, vals, ch0, acc, glo, gh, gn, res, p, D, inv_vavg, method, buf,
                                      ibuf, fxy)
