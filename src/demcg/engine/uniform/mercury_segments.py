"""MercuryCG's Gauss stress weight on 3-D grids, fast, and its periodic-face artefact, compiled.

MercuryCG integrates a contact's stress with its own renormalised erf formula (``Gaussian(w,
mercury_compatible=True)``; :func:`~demcg.engine.kfuncs.mercury_gauss_line`): for a cell centre x, with
``dn = (x - a) . n`` the distance along the segment a -> a + L n and ``q^2`` the squared distance from its line,

    psi = K (erf((L - dn) / sqrt(2) w) + erf(dn / sqrt(2) w)) exp(-q^2 / 2 w^2)
          if -c <= dn <= L + c and q^2 <= c^2, else 0,

with ``K = A_3 / (2 (g(c + L) - g(-c)))``, ``g(u) = u erf(u / sqrt(2) w) + sqrt(2/pi) w exp(-u^2 / 2 w^2)``
and ``A_3 = 1 / (2 pi w^2 (1 - exp(-c^2 / 2 w^2)))``. The scalar loop (:func:`.segments.segment_mercury_gauss`)
evaluates this cell by cell with libm's erf; :func:`seg_mercury_gauss3` does the same in three passes, as
the exact Gaussian's :func:`~.gauss_segments.seg_gauss_point3`:

1. per grid column of the visited box, the cells inside the weight's support (a cylinder of radius c about
   the segment's line between the planes dn = -c and dn = L + c, grown by 1e-10 c so that rounding only
   adds cells of zero weight): their dn and |x - a|^2;
2. their weights in one branch-free loop that LLVM vectorises: exp and erf by polynomials
   (:func:`~.simd._exp_poly`; :func:`_erf_poly30`, |error| < 1e-14 for |x| <= ``MERCURY_ERF_XMAX``), the
   support test as a select;
3. ``v`` times the weights added to the cells, 4-wide (:func:`~.simd._fma9`).

:mod:`demcg.engine.dispatch` sends a segment here when ``(L + c) / (sqrt(2) w) <= MERCURY_ERF_XMAX`` (every
erf argument inside the polynomial's range), ``c / (sqrt(2) w) <= ERF_POLY_XMAX`` (exp's range) and
``L >= POLY_MIN_L w``; the others take the scalar loop.

:func:`mercury_periodic_stress` is MercuryCG's treatment of a contact across a periodic face (no periodic
images: the real, far-apart centres bound the integral; :func:`demcg.validation.mercurycg_sums`).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

from .. import kfuncs as kf
from .gauss_segments import PolyScratch
from .geometry import load_segment
from .records import Grid, Images, Out
from .segments import _box
from .simd import _exp_poly, _fma9

__all__ = ["MERCURY_ERF_XMAX", "mercury_erf_coeffs", "seg_mercury_gauss3", "run_mercury_gauss3",
           "mercury_periodic_stress"]

#: the range of :func:`_erf_poly30` (erf(5) = 1 - 1.5e-12; the polynomial's |error| < 1e-14 up to there)
MERCURY_ERF_XMAX = 5.0
_DEG = 31  # 32 coefficients (the last one zero): Estrin's scheme in five levels


@functools.lru_cache(maxsize=1)
def mercury_erf_coeffs() -> np.ndarray:
    """Monomial coefficients (32,) of P with erf(x) = x P(2 x^2 / X^2 - 1) for |x| <= X = ``MERCURY_ERF_XMAX``:
    Chebyshev interpolation (degree 30) of erf(sqrt(t)) / sqrt(t) in t = x^2 at 96 nodes."""
    nodes = np.cos(np.pi * (np.arange(96) + 0.5) / 96)
    r = np.sqrt((nodes + 1.0) * 0.5) * MERCURY_ERF_XMAX
    f = np.array([math.erf(x) / x for x in r])
    cheb = np.polynomial.chebyshev.chebfit(nodes, f, 30)
    out = np.zeros(_DEG + 1)
    out[:31] = np.polynomial.chebyshev.cheb2poly(cheb)
    out.setflags(write=False)
    return out


@njit(cache=True, inline="always", fastmath=True)
def _erf_poly30(x: float, cf: np.ndarray) -> float:
    """erf(x) for |x| <= MERCURY_ERF_XMAX (``cf`` from :func:`mercury_erf_coeffs`; x is clamped to the range):
    straight-line code (Estrin's scheme), so that a loop of them vectorises."""
    xc = min(max(x, -MERCURY_ERF_XMAX), MERCURY_ERF_XMAX)
    y = xc * xc * (2.0 / (MERCURY_ERF_XMAX * MERCURY_ERF_XMAX)) - 1.0
    y2 = y * y
    y4 = y2 * y2
    y8 = y4 * y4
    y16 = y8 * y8
    r0 = (cf[0] + cf[1] * y) + (cf[2] + cf[3] * y) * y2
    r1 = (cf[4] + cf[5] * y) + (cf[6] + cf[7] * y) * y2
    r2 = (cf[8] + cf[9] * y) + (cf[10] + cf[11] * y) * y2
    r3 = (cf[12] + cf[13] * y) + (cf[14] + cf[15] * y) * y2
    r4 = (cf[16] + cf[17] * y) + (cf[18] + cf[19] * y) * y2
    r5 = (cf[20] + cf[21] * y) + (cf[22] + cf[23] * y) * y2
    r6 = (cf[24] + cf[25] * y) + (cf[26] + cf[27] * y) * y2
    r7 = (cf[28] + cf[29] * y) + (cf[30] + cf[31] * y) * y2
    lo = (r0 + r1 * y4) + (r2 + r3 * y4) * y8
    hi = (r4 + r5 * y4) + (r6 + r7 * y4) * y8
    return xc * (lo + hi * y16)


@njit(cache=True, inline="always")
def mercury_k3(c: float, w: float, L: float) -> float:
    """MercuryCG's 3-D prefactor K of a segment of (signed) length L [1/m^3] (see the module's docstring)."""
    ws2 = kf.SQRT2 * w
    J = kf._erf_int(c + L, ws2) - kf._erf_int(-c, ws2)
    return 0.5 / J / (2.0 * math.pi * w * w * (1.0 - math.exp(-0.5 * c * c / (w * w))))


@njit(cache=True, fastmath=True, error_model="numpy")
def seg_mercury_gauss3(a: np.ndarray, e: np.ndarray, v: np.ndarray, out: Out, g: Grid, p: np.ndarray,
                       cf: np.ndarray, sc: PolyScratch, mercury_visit: bool) -> None:
    """MercuryCG's Gauss weight of the segment a -> a + e (9 values ``v``) at the cells of a 3-D grid within
    its reach (sqrt(2) cutoffs) or, with ``mercury_visit``, at the cells MercuryCG visits (the module's
    docstring: three passes). ``sc``'s ``DN``, ``Q2``, ``W`` (cells) and ``runs`` (columns) are scratch."""
    accf, nch, ch0 = out.flat, out.nch, out.ch0
    glo, gh, gn = g.lo, g.h, g.n
    ibuf, DN, Q2, W, runs = sc.ibuf, sc.DN, sc.Q2, sc.W, sc.runs
    c = p[kf.P_CUTOFF]
    w = p[kf.P_WIDTH]
    if not _box(a, e, c if mercury_visit else c * math.sqrt(2.0), g, ibuf, mercury_visit):
        return
    ex, ey, ez = e[0], e[1], e[2]
    L = math.sqrt(ex * ex + ey * ey + ez * ez)
    nx, ny, nz = ex / L, ey / L, ez / L
    K = mercury_k3(c, w, L) * g.inv_vavg
    ws2i = 1.0 / (kf.SQRT2 * w)
    inv2w2 = 0.5 / (w * w)
    c2 = c * c
    cg = c * (1.0 + 1e-10)  # the grown support of pass 1
    c2g = cg * cg
    axy = nx * nx + ny * ny
    gz0 = glo[2] - a[2]
    hz = gh[2]
    ihz = 1.0 / hz
    sy = gn[2] * nch
    sx = gn[1] * sy
    npt = 0
    nr = 0
    for i in range(ibuf[0, 0], ibuf[0, 1] + 1):
        dx = glo[0] + (i + 0.5) * gh[0] - a[0]
        for j in range(ibuf[1, 0], ibuf[1, 1] + 1):
            dy = glo[1] + (j + 0.5) * gh[1] - a[1]
            txy = dx * nx + dy * ny
            rxy = dx * dx + dy * dy
            z1 = -1e300
            z2 = 1e300
            if axy > 1e-12:  # q^2(dz) = axy dz^2 - 2 txy nz dz + rxy - txy^2 <= c^2
                bq = txy * nz
                disc = bq * bq - axy * (rxy - txy * txy - c2g)
                if disc < 0.0:
                    continue
                sq = math.sqrt(disc)
                z1 = (bq - sq) / axy
                z2 = (bq + sq) / axy
            if nz != 0.0:  # -c <= txy + dz nz <= L + c
                zt0 = (-cg - txy) / nz
                zt1 = (L + cg - txy) / nz
                z1 = max(z1, min(zt0, zt1))
                z2 = min(z2, max(zt0, zt1))
            elif txy < -cg or txy > L + cg:
                continue
            k0 = max(ibuf[2, 0], int(math.ceil(max((z1 - gz0) * ihz - 0.5, -1e9))))
            k1 = min(ibuf[2, 1], int(math.floor(min((z2 - gz0) * ihz - 0.5, 1e9))))
            if k1 < k0:
                continue
            runs[nr, 0] = i * sx + j * sy + k0 * nch + ch0
            runs[nr, 1] = k1 - k0 + 1
            nr += 1
            up = np.uint64(npt - k0)
            for kk in range(k0, k1 + 1):
                dz = gz0 + (kk + 0.5) * hz
                DN[up + np.uint64(kk)] = txy + dz * nz
                Q2[up + np.uint64(kk)] = rxy + dz * dz
            npt += k1 - k0 + 1
    for t in range(np.uint64(npt)):
        dn = DN[t]
        q2 = max(Q2[t] - dn * dn, 0.0)
        val = K * _exp_poly(-min(q2, c2) * inv2w2) * (_erf_poly30((L - dn) * ws2i, cf) + _erf_poly30(dn * ws2i, cf))
        W[t] = val if (dn >= -c) and (dn <= L + c) and (q2 <= c2) else 0.0
    u = np.uint64(0)
    for r in range(nr):
        base = runs[r, 0]
        for _ in range(runs[r, 1]):
            _fma9(accf, np.uint64(base), W[u], v)  # type: ignore[call-arg]
            base += nch
            u += np.uint64(1)


@njit(cache=True, nogil=True)
def run_mercury_gauss3(a0: np.ndarray, e0: np.ndarray, vals: np.ndarray, out: Out, g: Grid, p: np.ndarray,
                       im: Images, blocks: np.ndarray, sc: PolyScratch, cf: np.ndarray, mercury_visit: bool) -> None:
    """The driver of :func:`seg_mercury_gauss3` over one thread's blocks (``sc``: :func:`~.gauss_segments.poly_scratch`)."""
    for s in blocks:
        for r in range(im.start[s], im.start[s + 1]):
            load_segment(a0, e0, vals, im, r, sc.a, sc.e, sc.v)
            seg_mercury_gauss3(sc.a, sc.e, sc.v, out, g, p, cf, sc, mercury_visit)


@njit(cache=True, nogil=True)
def mercury_periodic_stress(xp: np.ndarray, xq: np.ndarray, nrm: np.ndarray, fb: np.ndarray, cx: np.ndarray,
                            cy: np.ndarray, cz: np.ndarray, lower: np.ndarray, spacing: np.ndarray,
                            averaged: np.ndarray, c: float, w: float, cs: np.ndarray) -> None:
    """Add MercuryCG's Gauss stress of contacts across a periodic face, evaluated without periodic images, to
    ``cs`` (cutoff ``c``, width ``w``).

    Contact m: ``xp[m]`` the real centre of the particle the force acts on, ``xq[m]`` its partner's (about a
    box length away), ``nrm[m]`` the short contact normal, ``fb[m]`` the 9 values ``-f (x) b``. Visited cells:
    per resolved axis those whose centre index lies within the cutoff of the two centres' bounding box
    (every cell along averaged axes); weight: the projections of both centres on the normal bound the line
    integral and the tangential distance is measured from P, i.e. the segment from ``P - ((P - I).n) n``
    to P, with MercuryCG's formula and K of that signed length (other kernels:
    ``validation.mercurycg._periodic_stress_numpy``). ``cx``, ``cy``, ``cz`` the cell centres along each axis
    (the grid's ``axis_centers``), ``cs`` the (C * 9,) stresses, C order over the cells.
    """
    ws2 = kf.SQRT2 * w
    shape = np.array([cx.size, cy.size, cz.size], np.int64)
    r = np.zeros(3)
    lo3 = np.zeros(3, np.int64)
    hi3 = np.zeros(3, np.int64)
    for m in range(xp.shape[0]):
        empty = False
        for k in range(3):
            n = shape[k]
            if averaged[k] or n == 1:
                lo3[k] = 0
                hi3[k] = n
                continue
            inv = 1.0 / spacing[k]
            pk = (xp[m, k] - lower[k]) * inv - 0.5
            qk = (xq[m, k] - lower[k]) * inv - 0.5
            ck = c * inv
            lo3[k] = int(max(0.0, min(pk, qk) - ck + 1.0))
            hi3[k] = max(lo3[k], min(n, int(math.floor(max(pk, qk) + ck + 1.0))))
            if hi3[k] == lo3[k]:
                empty = True
        if empty:
            continue
        D = 0.0
        for k in range(3):
            D += (xp[m, k] - xq[m, k]) * nrm[m, k]
        K = mercury_k3(c, w, D)
        for ix in range(lo3[0], hi3[0]):
            r[0] = cx[ix]
            for iy in range(lo3[1], hi3[1]):
                r[1] = cy[iy]
                for iz in range(lo3[2], hi3[2]):
                    r[2] = cz[iz]
                    cell = (ix * shape[1] + iy) * shape[2] + iz
                    iN = 0.0
                    pN = 0.0
                    r2 = 0.0
                    for k in range(3):
                        iN += (xq[m, k] - r[k]) * nrm[m, k]
                        pN += (xp[m, k] - r[k]) * nrm[m, k]
                        r2 += (xp[m, k] - r[k]) * (xp[m, k] - r[k])
                    t2 = max(r2 - pN * pN, 0.0)
                    if iN > c or pN < -c or t2 > c * c:
                        continue
                    psi = K * (math.erf(pN / ws2) - math.erf(iN / ws2)) * math.exp(-0.5 * t2 / (w * w))
                    for q in range(9):
                        cs[cell * 9 + q] += psi * fb[m, q]
