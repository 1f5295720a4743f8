"""The point-mode Gaussian's fast paths for segments (contact branch vectors, 9 stress values each).

The exact line integral of the truncated Gaussian, ``v * int_0^1 G(x_cell - a - s e) ds``, at every cell
centre within the cutoff of the segment, computed three ways (:mod:`demcg.engine.dispatch` sends each
segment to one of them; every one agrees with the closed form to round-off):

* :func:`seg_gauss_point`: 2-D maps and 1-D profiles (closed form, exp by recurrence, erf tabulated);
* :func:`seg_gauss_point3`: 3-D grids, cutoffs up to ``ERF_POLY_XMAX`` sqrt(2) w and segments of at least
  ``POLY_MIN_L`` w (quadrature inside the interior runs, vectorised closed form elsewhere);
* :func:`seg_gauss_point3_tab`: the other 3-D cases (quadrature and tabulated erf, recurrences).

Each has its driver ``run_*`` over one thread's list of blocks (:mod:`.schedule`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from .. import kfuncs as kf
from .geometry import ALL3, add9, column_range, interior_run, load_segment, segment_box, segment_frame
from .records import Grid, Images, Out
from .simd import _dot4n, _erf_poly, _exp_poly, _fma9


class PolyScratch(NamedTuple):
    """Per-thread scratch of :func:`seg_gauss_point3` (``maxc`` cells per axis at most)."""

    ibuf: NDArray[np.int64]  #: (3, 2) the footprint's cell ranges
    DN: NDArray[np.float64]  #: (maxc^3,) distances along the segment of the closed-form cells
    Q2: NDArray[np.float64]  #: (maxc^3,) their squared distances from the segment's start
    W: NDArray[np.float64]  #: (maxc^3,) their weights
    runs: NDArray[np.int64]  #: (maxc^2, 4) per column: first flat index, cells before, in and after the run
    tq: NDArray[np.float64]  #: (3 maxc 32,) per-axis Gaussian factors at the quadrature nodes
    fxy: NDArray[np.float64]  #: (32,) x-y node products of a column
    WQ: NDArray[np.float64]  #: (maxc^3,) the quadrature weights of the interior runs' cells
    a: NDArray[np.float64]  #: (3,) the segment's start [m] (the driver's)
    e: NDArray[np.float64]  #: (3,) its vector [m]
    v: NDArray[np.float64]  #: (9,) its values


class TabScratch(NamedTuple):
    """Per-thread scratch of :func:`seg_gauss_point3_tab`."""

    ibuf: NDArray[np.int64]  #: (3, 2) the footprint's cell ranges
    tab: NDArray[np.float64]  #: (3, maxc, 32) per-axis Gaussian factors at the quadrature nodes
    fxy: NDArray[np.float64]  #: (32,) x-y node products of a column
    gw: NDArray[np.float64]  #: (32,) normalised quadrature weights
    a: NDArray[np.float64]  #: (3,) the segment's start [m] (the driver's)
    e: NDArray[np.float64]  #: (3,) its vector [m]
    v: NDArray[np.float64]  #: (9,) its values


@njit(cache=True, fastmath=True, error_model="numpy")
def seg_gauss_point(a: np.ndarray, e: np.ndarray, v: np.ndarray, out: Out, g: Grid, p: np.ndarray,
                    etab: np.ndarray, ibuf: np.ndarray) -> None:
    """Point-mode truncated-Gaussian line integral of one segment a -> a + e (9 values ``v``), D < 3.

    On 2-D maps and 1-D profiles (one or a few cells per column, where per-segment quadrature tables
    cost more than they save; 3-D grids use :func:`seg_gauss_point3`): the exact closed form at every
    cell, with ``exp(-q^2 / 2w^2)`` by recurrence along the column and erf tabulated.
    """
    accf, nch, ch0 = out.flat, out.nch, out.ch0
    glo, gh, gn, res, D, inv_vavg = g.lo, g.h, g.n, g.res, g.dim, g.inv_vavg
    c = p[2]
    w = p[3]
    c2 = c * c
    i0 = ibuf[:, 0]  # views of a per-thread buffer: no allocation per item
    i1 = ibuf[:, 1]
    if not segment_box(a, e, c, g, res, ibuf):
        return
    ex, ey, ez = e[0], e[1], e[2]
    L, nx, ny, nz, inv2w2, ws2i, pref = segment_frame(e, w, p[6 + D] * inv_vavg)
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
                k0, k1 = column_range(dx, dy, ex, ey, c2, zlo, zhi, glo[2], hz, k0, k1)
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
                        add9(accf, base, wgt, v0, v1, v2, v3, v4, v5, v6, v7, v8)
                base += nch


@njit(cache=True, fastmath=True, error_model="numpy")
def seg_gauss_point3_tab(a: np.ndarray, e: np.ndarray, v: np.ndarray, out: Out, g: Grid, p: np.ndarray,
                         etab: np.ndarray, sc: TabScratch) -> None:
    """Point-mode truncated-Gaussian line integral of one segment a -> a + e on a 3-D grid (9 values ``v``),
    for the cases :func:`seg_gauss_point3` leaves out (cutoffs beyond ``ERF_POLY_XMAX`` sqrt(2) w, segments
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
    accf, nch, ch0 = out.flat, out.nch, out.ch0
    glo, gh, gn, inv_vavg = g.lo, g.h, g.n, g.inv_vavg
    ibuf, tab, fxy, gw = sc.ibuf, sc.tab, sc.fxy, sc.gw
    c = p[2]
    w = p[3]
    c2 = c * c
    i0 = ibuf[:, 0]  # views of a per-thread buffer: no allocation per item
    i1 = ibuf[:, 1]
    if not segment_box(a, e, c, g, ALL3, ibuf):
        return
    ex, ey, ez = e[0], e[1], e[2]
    A = p[9] * inv_vavg
    L, nx, ny, nz, inv2w2, ws2i, pref = segment_frame(e, w, A)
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
            k0, k1 = column_range(dx, dy, ex, ey, c2, zlo, zhi, glo[2], hz, kb, i1[2])
            if k1 < k0:
                continue
            kA = 0
            kB = -1
            if use_q:
                # interior run from a sphere shrunk by 1e-10 c^2: rounding can only move a cell from the
                # quadrature to the closed form, which is exact everywhere
                kA, kB = interior_run(dx, dy, ex, ey, ez, c2in, gz0, ihz, k0, k1)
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
                add9(accf, base, wgt, v0, v1, v2, v3, v4, v5, v6, v7, v8)
                base += nch


@njit(cache=True, fastmath=True, error_model="numpy")
def seg_gauss_point3(a: np.ndarray, e: np.ndarray, v: np.ndarray, out: Out, g: Grid, p: np.ndarray,
                     cf: np.ndarray, sc: PolyScratch) -> None:
    """Point-mode truncated-Gaussian line integral of one segment a -> a + e on a 3-D grid (9 values ``v``).

    The exact line integral of the truncated kernel at every cell centre x within the cutoff c of the
    segment, in three passes over the segment's footprint:

    1. per grid column, the cells within c of the segment: the column's z-interval inside the capsule
       (the hull of its parts in the two end spheres and the cylinder, computed for a capsule grown by
       1e-10 c^2, so that rounding only ever adds cells of zero weight; :func:`~.geometry.column_range` first drops
       the columns that miss it), split into the run of cells within c of *both* segment ends
       (:func:`~.geometry.interior_run`) and the rest. Inside the run
       the whole segment is inside the kernel's support, the integrand is a smooth Gaussian in s, and the
       weight is a Gauss-Legendre sum over ``nq = 6 + ceil(2 L / w)`` nodes of products of per-axis
       Gaussian factors (tables ``tq`` built once per segment by :func:`~.simd._exp_poly`; a four-wide dot
       product per cell, :func:`~.simd._dot4n`; error < 5e-15 of the line integral's maximum for L / w <= 12).
       For the other cells the distances along and to the segment's line are stored.
    2. those cells' weights by the closed form
       ``pref exp(-q^2 / 2w^2) (erf(u_hi / sqrt(2) w) - erf(u_lo / sqrt(2) w))`` (q the distance from x to
       the line, [u_lo, u_hi] the part of the segment inside the sphere of radius c about x) in one
       branch-free loop that LLVM vectorises: exp and erf by polynomials (:func:`~.simd._exp_poly`,
       :func:`~.simd._erf_poly`; relative error < 6e-15, absolute < 4e-15); cells outside the sphere get zero.
    3. ``v`` times the weights added to the column's cells, 4-wide (:func:`~.simd._fma9`).

    ``DN``, ``Q2``, ``W``, ``WQ`` (cells), ``runs`` (columns), ``tq`` (3 x maxc x 32 tables) and ``fxy``
    (32) are per-thread scratch.
    """
    accf, nch, ch0 = out.flat, out.nch, out.ch0
    glo, gh, gn, inv_vavg = g.lo, g.h, g.n, g.inv_vavg
    ibuf, DN, Q2, W, runs, tq, fxy, WQ = sc.ibuf, sc.DN, sc.Q2, sc.W, sc.runs, sc.tq, sc.fxy, sc.WQ
    c = p[2]
    w = p[3]
    c2 = c * c
    i0 = ibuf[:, 0]
    i1 = ibuf[:, 1]
    if not segment_box(a, e, c, g, ALL3, ibuf):
        return
    ex, ey, ez = e[0], e[1], e[2]
    A = p[9] * inv_vavg
    L, nx, ny, nz, inv2w2, ws2i, pref = segment_frame(e, w, A)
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
            k0, k1 = column_range(dx, dy, ex, ey, c2, zlo, zhi, glo[2], hz, i0[2], i1[2])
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
                kA, kB = interior_run(dx, dy, ex, ey, ez, c2in, gz0, ihz, k0, k1)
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


# ----------------------------------------------------------------------------------------- drivers
def poly_scratch(maxc: int, n_values: int) -> PolyScratch:
    """Scratch of :func:`run_gauss3` for footprints of up to ``maxc`` cells per axis."""
    n3 = maxc * maxc * maxc
    return PolyScratch(np.zeros((3, 2), np.int64), np.zeros(n3), np.zeros(n3), np.zeros(n3),
                       np.zeros((maxc * maxc, 4), np.int64), np.zeros(3 * maxc * 32), np.zeros(32), np.zeros(n3),
                       np.zeros(3), np.zeros(3), np.zeros(n_values))


def tab_scratch(maxc: int, n_values: int) -> TabScratch:
    """Scratch of :func:`run_gauss3_tab` (and of :func:`run_gauss`, which uses its ``ibuf``, ``a``, ``e``, ``v``)."""
    return TabScratch(np.zeros((3, 2), np.int64), np.zeros((3, maxc, 32)), np.zeros(32), np.zeros(32),
                      np.zeros(3), np.zeros(3), np.zeros(n_values))


# One per path: the images of one thread's blocks (``blocks``), in order; ``a0``, ``e0`` the segments'
# starts and vectors (M, 3), ``vals`` their 9 values.

@njit(cache=True, nogil=True)
def run_gauss(a0: np.ndarray, e0: np.ndarray, vals: np.ndarray, out: Out, g: Grid, p: np.ndarray, im: Images,
              blocks: np.ndarray, sc: TabScratch, etab: np.ndarray) -> None:
    for s in blocks:
        for r in range(im.start[s], im.start[s + 1]):
            load_segment(a0, e0, vals, im, r, sc.a, sc.e, sc.v)
            seg_gauss_point(sc.a, sc.e, sc.v, out, g, p, etab, sc.ibuf)


@njit(cache=True, nogil=True)
def run_gauss3_tab(a0: np.ndarray, e0: np.ndarray, vals: np.ndarray, out: Out, g: Grid, p: np.ndarray,
                   im: Images, blocks: np.ndarray, sc: TabScratch, etab: np.ndarray) -> None:
    for s in blocks:
        for r in range(im.start[s], im.start[s + 1]):
            load_segment(a0, e0, vals, im, r, sc.a, sc.e, sc.v)
            seg_gauss_point3_tab(sc.a, sc.e, sc.v, out, g, p, etab, sc)


@njit(cache=True, nogil=True)
def run_gauss3(a0: np.ndarray, e0: np.ndarray, vals: np.ndarray, out: Out, g: Grid, p: np.ndarray, im: Images,
               blocks: np.ndarray, sc: PolyScratch, cf: np.ndarray) -> None:
    for s in blocks:
        for r in range(im.start[s], im.start[s + 1]):
            load_segment(a0, e0, vals, im, r, sc.a, sc.e, sc.v)
            seg_gauss_point3(sc.a, sc.e, sc.v, out, g, p, cf, sc)
