"""Scalar kernel mathematics, compiled with numba; shared by :mod:`demcg.kernels` and the deposit loops.

A kernel is described to the compiled code by a small float64 parameter vector ``p`` (built by
``Kernel._params()``):

=====  ==============  =====================================================================
index  name            meaning
=====  ==============  =====================================================================
0      ``P_KIND``      kind: 0 Heaviside cell binning, 1 Gauss, 2 Lucy, 3 Linear, 4 top-hat sphere
1      ``P_MODE``      mode: 0 point (radial kernel, spherical cutoff), 1 cell (separable, box cutoff)
2      ``P_CUTOFF``    c, the support (cutoff radius) [m]
3      ``P_WIDTH``     w, the Gaussian standard deviation [m] (= c for the polynomial kernels)
4      ``P_MERCURY``   1.0 for MercuryCG's Gauss line-integral formula, else 0.0
5      ``P_NODES``     number of Gauss-Legendre nodes for cell-mode line integrals (0 = adaptive)
6..9   ``P_NORM + D``  point-mode normalisation A_D for D = 0, 1, 2, 3 resolved dimensions [1/m^D]
10     ``P_NORM_AXIS`` cell-mode per-axis 1-D normalisation A_1 [1/m]
=====  ==============  =====================================================================

Vectors handed to these functions are always 3-vectors; components along averaged axes are zero
(so distances are measured in the resolved directions only) and ``D`` is the number of resolved axes.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

KIND_BIN = 0
KIND_GAUSS = 1
KIND_LUCY = 2
KIND_LINEAR = 3
KIND_TOPHAT = 4
MODE_POINT = 0
MODE_CELL = 1
N_PARAMS = 11
# indices into the parameter vector (see the module doc)
P_KIND = 0
P_MODE = 1
P_CUTOFF = 2
P_WIDTH = 3
P_MERCURY = 4
P_NODES = 5
P_NORM = 6
P_NORM_AXIS = 10

SQRT2 = math.sqrt(2.0)
SQRT_PI_2 = math.sqrt(math.pi / 2.0)


def normalisations(kind: int, c: float, w: float) -> tuple[float, float, float, float, float]:
    """Point-mode A_0..A_3 and the cell-mode per-axis A_1 for a kernel (plain Python).

    Returns
    -------
    (A0, A1, A2, A3, A1_axis) with A_D the factor making the radially truncated kernel integrate to 1
    in D dimensions [1/m^D], and A1_axis the 1-D normalisation used per axis in cell mode.
    """
    if kind == KIND_GAUSS:
        k = c / w
        a1 = 1.0 / (math.sqrt(2.0 * math.pi) * w * math.erf(k / SQRT2))
        a2 = 1.0 / (2.0 * math.pi * w * w * (1.0 - math.exp(-0.5 * k * k)))
        a3 = (2.0 * math.pi * w * w) ** -1.5 / (
            math.erf(k / SQRT2) - math.sqrt(2.0 / math.pi) * k * math.exp(-0.5 * k * k))
        return 1.0, a1, a2, a3, a1
    if kind == KIND_LUCY:  # (1 + 3x)(1 - x)^3 = 1 - 6x^2 + 8x^3 - 3x^4
        return 1.0, 5.0 / (4.0 * c), 5.0 / (math.pi * c * c), 105.0 / (16.0 * math.pi * c**3), 5.0 / (4.0 * c)
    if kind == KIND_LINEAR:  # 1 - x
        return 1.0, 1.0 / c, 3.0 / (math.pi * c * c), 3.0 / (math.pi * c**3), 1.0 / c
    if kind == KIND_TOPHAT:
        return 1.0, 1.0 / (2.0 * c), 1.0 / (math.pi * c * c), 3.0 / (4.0 * math.pi * c**3), 1.0 / (2.0 * c)
    return 1.0, 1.0, 1.0, 1.0, 1.0


@njit(cache=True, inline="always")
def profile(kind: int, r: float, c: float, w: float) -> float:
    """Unnormalised radial profile f(r) for 0 <= r < c."""
    if kind == KIND_GAUSS:
        return math.exp(-0.5 * r * r / (w * w))
    x = r / c
    if kind == KIND_LUCY:
        om = 1.0 - x
        return (1.0 + 3.0 * x) * om * om * om
    if kind == KIND_LINEAR:
        return 1.0 - x
    return 1.0


@njit(cache=True)
def point_weight(p: np.ndarray, r2: float, D: int) -> float:
    """Point-mode kernel value at squared distance ``r2`` in ``D`` resolved dimensions [1/m^D]."""
    if D == 0:
        return 1.0
    c = p[2]
    if r2 >= c * c:
        return 0.0
    return p[6 + D] * profile(int(p[0]), math.sqrt(r2), c, p[3])


@njit(cache=True, inline="always")
def cdf1(kind: int, u: float, c: float, w: float) -> float:
    """Normalised 1-D cumulative kernel over [-c, c] (an odd function, -1/2 .. 1/2)."""
    if u >= c:
        return 0.5
    if u <= -c:
        return -0.5
    if kind == KIND_GAUSS:
        return 0.5 * math.erf(u / (SQRT2 * w)) / math.erf(c / (SQRT2 * w))
    x = abs(u) / c
    if kind == KIND_LUCY:
        v = 1.25 * (x - 2.0 * x**3 + 2.0 * x**4 - 0.6 * x**5)
    elif kind == KIND_LINEAR:
        v = x - 0.5 * x * x
    else:
        v = 0.5 * x
    return v if u >= 0.0 else -v


@njit(cache=True)
def cdf1p(p: np.ndarray, u: float) -> float:
    """:func:`cdf1` with the Gaussian normalisation taken from ``p[10]`` (one erf per call)."""
    kind = int(p[0])
    c = p[2]
    if kind == KIND_GAUSS:
        if u >= c:
            return 0.5
        if u <= -c:
            return -0.5
        w = p[3]
        return p[10] * SQRT_PI_2 * w * math.erf(u / (SQRT2 * w))
    return cdf1(kind, u, c, p[3])


@njit(cache=True)
def axis_profile1(p: np.ndarray, u: float) -> float:
    """Normalised 1-D per-axis kernel of cell mode at offset u [1/m]."""
    c = p[2]
    if abs(u) >= c:
        return 0.0
    return p[10] * profile(int(p[0]), abs(u), c, p[3])


@njit(cache=True)
def cell_factor(p: np.ndarray, y: float, lo: float, hi: float) -> float:
    """Average over [lo, hi] of the 1-D per-axis kernel centred at y [1/m]."""
    kind = int(p[0])
    return (cdf1(kind, hi - y, p[2], p[3]) - cdf1(kind, lo - y, p[2], p[3])) / (hi - lo)


@njit(cache=True)
def _asinh_term(u: float, q: float) -> float:
    if q < 1e-300:
        return 0.0
    return math.asinh(u / q)


@njit(cache=True)
def _radial_antiderivative(kind: int, u: float, q: float, c: float) -> float:
    """Antiderivative in u of f(sqrt(u^2 + q^2)) for the polynomial kernels (r < c assumed)."""
    if kind == KIND_TOPHAT:
        return u
    q2 = q * q
    R = math.sqrt(u * u + q2)
    f1 = 0.5 * (u * R + q2 * _asinh_term(u, q))  # int R du
    if kind == KIND_LINEAR:
        return u - f1 / c
    f2 = u**3 / 3.0 + q2 * u  # int R^2 du
    f3 = 0.25 * u * R**3 + 0.375 * q2 * u * R + 0.375 * q2 * q2 * _asinh_term(u, q)  # int R^3 du
    f4 = u**5 / 5.0 + 2.0 * q2 * u**3 / 3.0 + q2 * q2 * u  # int R^4 du
    return u - 6.0 * f2 / c**2 + 8.0 * f3 / c**3 - 3.0 * f4 / c**4


@njit(cache=True)
def _erf_int(u: float, ws2: float) -> float:
    """Antiderivative of erf(u / ws2): u erf(u/ws2) + ws2/sqrt(pi) exp(-(u/ws2)^2)."""
    t = u / ws2
    return u * math.erf(t) + ws2 / math.sqrt(math.pi) * math.exp(-t * t)


@njit(cache=True)
def mercury_gauss_line(p: np.ndarray, dx: float, dy: float, dz: float, ex: float, ey: float, ez: float,
                       D: int) -> float:
    """MercuryCG's Gauss line integral (renormalised erf formula), from I = x - d to P = I + e.

    ``d = x - I`` is the offset of the evaluation point from the segment start. Follows the formula
    described in docs/mercury-format.md section 6 (and MercuryDPM's Gauss CG function): zero if the
    segment lies beyond the cutoff, otherwise ``K (erf(pN/(w sqrt2)) - erf(iN/(w sqrt2))) exp(-t^2/2w^2)``.
    """
    c = p[2]
    w = p[3]
    L = math.sqrt(ex * ex + ey * ey + ez * ez)
    if L < 1e-10:
        return point_weight(p, dx * dx + dy * dy + dz * dz, D)
    nx, ny, nz = ex / L, ey / L, ez / L
    iN = -(dx * nx + dy * ny + dz * nz)  # (I - x) . n
    if iN > c:
        return 0.0
    pN = iN + L  # (P - x) . n
    if pN < -c:
        return 0.0
    t2 = 0.0
    if D > 1:
        px, py, pz = ex - dx, ey - dy, ez - dz
        t2 = max(px * px + py * py + pz * pz - pN * pN, 0.0)
        if t2 > c * c:
            return 0.0
    ws2 = SQRT2 * w
    J = _erf_int(c + L, ws2) - _erf_int(-c, ws2)
    K = 0.5 / J
    if D == 2:
        K *= 1.0 / (math.sqrt(2.0 * math.pi) * w * math.erf(c / ws2))
    elif D == 3:
        K *= 1.0 / (2.0 * math.pi * w * w * (1.0 - math.exp(-0.5 * c * c / (w * w))))
    val = K * (math.erf(pN / ws2) - math.erf(iN / ws2))
    if D > 1:
        val *= math.exp(-0.5 * t2 / (w * w))
    return val


@njit(cache=True)
def line_weight_point(p: np.ndarray, dx: float, dy: float, dz: float, ex: float, ey: float, ez: float,
                      D: int) -> float:
    """Point-mode line integral int_0^1 G(d - s e) ds [1/m^D]: :func:`mercury_gauss_line` for
    ``Gaussian(mercury_compatible=True)``, else :func:`line_weight_exact`."""
    if D == 0:
        return 1.0
    if p[4] != 0.0 and int(p[0]) == KIND_GAUSS:
        return mercury_gauss_line(p, dx, dy, dz, ex, ey, ez, D)
    return line_weight_exact(p, dx, dy, dz, ex, ey, ez, D)


@njit(cache=True)
def line_weight_exact(p: np.ndarray, dx: float, dy: float, dz: float, ex: float, ey: float, ez: float,
                      D: int) -> float:
    """Point-mode line integral int_0^1 G(d - s e) ds, exact for the truncated kernel [1/m^D].

    ``d = x - a`` is the evaluation point relative to the segment start ``a``; ``e = b - a``.
    Only the part of the segment inside the cutoff sphere is integrated (closed form).
    """
    if D == 0:
        return 1.0
    c = p[2]
    L2 = ex * ex + ey * ey + ez * ez
    d2 = dx * dx + dy * dy + dz * dz
    if L2 <= 1e-24 * c * c:
        return point_weight(p, d2, D)
    L = math.sqrt(L2)
    s0 = (dx * ex + dy * ey + dz * ez) / L2
    q2 = d2 - s0 * s0 * L2
    if q2 < 0.0:
        q2 = 0.0
    if q2 >= c * c:
        return 0.0
    hh = math.sqrt(c * c - q2) / L
    s_lo = max(0.0, s0 - hh)
    s_hi = min(1.0, s0 + hh)
    if s_hi <= s_lo:
        return 0.0
    u_lo = L * (s_lo - s0)
    u_hi = L * (s_hi - s0)
    kind = int(p[0])
    A = p[6 + D]
    if kind == KIND_GAUSS:
        w = p[3]
        ws2 = SQRT2 * w
        return A * math.exp(-0.5 * q2 / (w * w)) * w * SQRT_PI_2 * (
            math.erf(u_hi / ws2) - math.erf(u_lo / ws2)) / L
    q = math.sqrt(q2)
    return A * (_radial_antiderivative(kind, u_hi, q, c) - _radial_antiderivative(kind, u_lo, q, c)) / L


# Gauss-Legendre nodes and weights on [0, 1] for 1..32 nodes, row n-1 holds n nodes.
_GL_MAX = 32


def _gl_tables() -> tuple[np.ndarray, np.ndarray]:
    xs = np.zeros((_GL_MAX, _GL_MAX))
    ws = np.zeros((_GL_MAX, _GL_MAX))
    for n in range(1, _GL_MAX + 1):
        x, w = np.polynomial.legendre.leggauss(n)
        xs[n - 1, :n] = 0.5 * (x + 1.0)
        ws[n - 1, :n] = 0.5 * w
    return xs, ws


GL_X, GL_W = _gl_tables()


@njit(cache=True)
def cell_line_nodes(p: np.ndarray, seg_len: float) -> int:
    """Number of Gauss-Legendre nodes for a cell-mode line integral of a segment of length seg_len."""
    nq = int(p[5])
    if nq > 0:
        return min(nq, _GL_MAX)
    # adaptive: about 2 nodes per kernel width along the segment, at least 2
    w = p[3] if int(p[0]) == KIND_GAUSS else 0.5 * p[2]
    n = 2 + int(math.ceil(2.0 * seg_len / w))
    return min(n, 16)


@njit(cache=True)
def product_weight(p: np.ndarray, ux: float, uy: float, uz: float, rx: bool, ry: bool, rz: bool) -> float:
    """Cell-mode pointwise kernel: product of the per-axis 1-D kernels over the resolved axes."""
    v = 1.0
    if rx:
        v *= axis_profile1(p, ux)
    if ry:
        v *= axis_profile1(p, uy)
    if rz:
        v *= axis_profile1(p, uz)
    return v


@njit(cache=True)
def line_weight_cell(p: np.ndarray, dx: float, dy: float, dz: float, ex: float, ey: float, ez: float,
                     rx: bool, ry: bool, rz: bool) -> float:
    """Line integral int_0^1 of the cell-mode product kernel at d - s e, accurate to round-off.

    [0, 1] is split where a factor has a kink (|d_k - s e_k| = c or 0) and each piece is integrated
    with 16-node Gauss-Legendre quadrature (the integrand is smooth on each piece).
    """
    c = p[2]
    br = np.empty(11)
    br[0] = 0.0
    br[1] = 1.0
    nb = 2
    ds = (dx, dy, dz)
    es = (ex, ey, ez)
    rs = (rx, ry, rz)
    for k in range(3):
        if not rs[k] or es[k] == 0.0:
            continue
        for off in (-c, 0.0, c):
            s = (ds[k] - off) / es[k]
            if 0.0 < s < 1.0:
                br[nb] = s
                nb += 1
    b = np.sort(br[:nb])
    xs = GL_X[15]
    ws = GL_W[15]
    tot = 0.0
    for m in range(nb - 1):
        s0 = b[m]
        h = b[m + 1] - s0
        if h <= 0.0:
            continue
        for q in range(16):
            s = s0 + h * xs[q]
            tot += h * ws[q] * product_weight(p, dx - s * ex, dy - s * ey, dz - s * ez, rx, ry, rz)
    return tot


# Tabulated erf for the hot loops: Taylor polynomials of degree 6 about the nodes m / 64 (truncation
# error < 1e-16), evaluated with Estrin's scheme (short dependency chain). Measured max |error|
# 2.2e-16 on [-3, 3] (libm: 1.1e-16) at a third of libm's cost for arguments above 1.
ERF_DEG = 6
ERF_INV_DX = 64.0
ERF_XMAX = 6.0  # rows beyond are not needed: erf(6) = 1 - 2e-17


@functools.lru_cache(maxsize=16)
def erf_table(xmax: float) -> np.ndarray:
    """Taylor coefficients of erf about x_m = m / 64, m = 0 .. ceil(min(xmax, 6) * 64) + 1 (rows), read-only.

    Plain Python (a few hundred rows, once per cutoff): libm's erf and exp, as the compiled code would call.
    """
    n = int(math.ceil(min(xmax, ERF_XMAX) * ERF_INV_DX)) + 2
    tab = np.zeros((n, 8))
    h = [0.0] * (ERF_DEG + 1)
    for m in range(n):
        x0 = m / ERF_INV_DX
        # d^k/dx^k erf(x) = 2/sqrt(pi) (-1)^(k-1) H_{k-1}(x) exp(-x^2), Hermite H by recurrence
        h[0] = 1.0
        h[1] = 2.0 * x0
        for k in range(2, ERF_DEG + 1):
            h[k] = 2.0 * x0 * h[k - 1] - 2.0 * (k - 1) * h[k - 2]
        tab[m, 0] = math.erf(x0)
        g = 2.0 / math.sqrt(math.pi) * math.exp(-x0 * x0)
        fact = 1.0
        sgn = 1.0
        for k in range(1, ERF_DEG + 1):
            fact *= k
            tab[m, k] = sgn * g * h[k - 1] / fact
            sgn = -sgn
    tab.setflags(write=False)
    return tab


@njit(cache=True, inline="always")
def erf_fast(x: float, tab: np.ndarray) -> float:
    """erf(x) from :func:`erf_table` (|error| < 3e-16); libm's erf beyond the table."""
    ax = abs(x)
    m = int(ax * ERF_INV_DX + 0.5)
    if m >= tab.shape[0]:
        r = math.erf(ax)
    else:
        t = ax - m * (1.0 / ERF_INV_DX)
        t2 = t * t
        c = tab[m]
        r = (c[0] + c[1] * t) + t2 * ((c[2] + c[3] * t) + t2 * ((c[4] + c[5] * t) + t2 * c[6]))
    return r if x >= 0.0 else -r
