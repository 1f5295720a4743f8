"""Kernels: normalisation, exact line integrals, MercuryCG-compatible Gauss formula, validation.

All data here are synthetic (analytic kernels evaluated at chosen points).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from demcg.errors import ParameterError
from demcg.kernels import Gaussian, Heaviside, Linear, Lucy, parse_kernel

SMOOTH_POINT = [Gaussian(0.7), Gaussian(0.5, cutoff=2.0), Lucy(1.3), Linear(1.1), Heaviside(radius=0.9)]
SMOOTH_CELL = [Gaussian(0.7, mode="cell"), Lucy(1.3, mode="cell"), Linear(1.1, mode="cell"),
               Heaviside(radius=0.9, mode="cell")]


def _radial(k, r: float, dim: int) -> float:
    v = np.zeros((1, dim))
    v[0, 0] = r
    return float(k.weight(v, dim=dim)[0])


@pytest.mark.parametrize("k", SMOOTH_POINT, ids=lambda k: k.name)
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_point_kernels_integrate_to_one(k, dim):
    c = k.support
    surf = {1: 2.0, 2: 2.0 * math.pi, 3: 4.0 * math.pi}[dim]
    tot = integrate.quad(lambda r: surf * r ** (dim - 1) * _radial(k, r, dim), 0.0, c,
                         epsabs=1e-14, epsrel=1e-13, limit=200)[0]
    assert tot == pytest.approx(1.0, abs=1e-10)
    assert _radial(k, 1.0001 * c, dim) == 0.0


@pytest.mark.parametrize("k", SMOOTH_CELL, ids=lambda k: k.name)
def test_cell_kernels_are_separable_products_integrating_to_one(k):
    c = k.support
    one = integrate.quad(lambda x: float(k.weight([[x]], dim=1)[0]), -c, c, points=[0.0], epsabs=1e-14)[0]
    assert one == pytest.approx(1.0, abs=1e-10)
    # product structure with a box cutoff: nonzero at a corner inside the box but outside the sphere
    u = 0.8 * c
    w3 = float(k.weight([[u, u, u]], dim=3)[0])
    w1 = float(k.weight([[u]], dim=1)[0])
    assert w3 == pytest.approx(w1**3, rel=1e-13) and w3 > 0


def _quad_line(k, x, a, b, dim):
    f = lambda s: float(k.weight((x - a - s * (b - a))[None, :], dim=dim)[0])  # noqa: E731
    return integrate.quad(f, 0.0, 1.0, epsabs=1e-15, epsrel=1e-12, limit=400)[0]


@pytest.mark.parametrize("k", SMOOTH_POINT + SMOOTH_CELL, ids=lambda k: k.name)
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_line_weight_equals_quadrature_of_the_kernel(k, dim):
    rng = np.random.default_rng(3)
    c = k.support
    for _ in range(6):
        a = rng.uniform(-c, c, dim)
        b = a + rng.normal(0, c, dim)
        x = rng.uniform(-c, c, dim)
        got = float(k.line_weight(x, a, b, dim=dim)[0])
        ref = _quad_line(k, x, a, b, dim)
        scale = float(k.weight(np.zeros((1, dim)), dim=dim)[0])
        assert got == pytest.approx(ref, abs=1e-8 * scale)


@pytest.mark.parametrize("k", [Gaussian(0.6), Lucy(1.5), Linear(1.2)], ids=lambda k: k.name)
def test_line_weight_integrates_to_one_over_space_1d(k):
    a, b = np.array([0.2]), np.array([1.9])
    c = k.support
    tot = integrate.quad(lambda x: float(k.line_weight([[x]], a, b, dim=1)[0]), a[0] - c, b[0] + c,
                         points=[a[0], b[0], a[0] + c, b[0] - c], epsabs=1e-14, limit=200)[0]
    assert tot == pytest.approx(1.0, abs=1e-10)


def test_zero_length_segment_is_the_point_weight():
    k = Lucy(1.0)
    x = np.array([[0.3, 0.1, -0.2]])
    assert float(k.line_weight(x, [0, 0, 0], [0, 0, 0])[0]) == pytest.approx(float(k.weight(x)[0]), rel=1e-14)


def test_line_weight_broadcasts_points_against_segments():
    k = Gaussian(0.5)
    x = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [3.0, 0.0, 0.0]])
    one = k.line_weight(x, [0, 0, 0], [1, 0, 0])
    many = k.line_weight(x, np.zeros((3, 3)), np.tile([1.0, 0, 0], (3, 1)))
    np.testing.assert_array_equal(one, many)
    assert one[2] == 0.0 and one[1] > one[0] > 0


def test_mercury_gauss_line_formula_is_close_to_but_not_the_exact_one():
    w = 0.5
    exact, merc = Gaussian(w), Gaussian(w, mercury_compatible=True)
    a, b = np.array([0.0]), np.array([1.0])
    z = np.linspace(-1.4, 2.4, 39)[:, None]
    e, m = exact.line_weight(z, a, b, dim=1), merc.line_weight(z, a, b, dim=1)
    # the documented 1-D formula: K (erf(pN/(w sqrt2)) - erf(iN/(w sqrt2))), K = 1/(2 int_{-c}^{c+L} erf)
    ws2 = w * math.sqrt(2)
    c = 3 * w

    def erf_int(u: float) -> float:
        return u * math.erf(u / ws2) + ws2 / math.sqrt(math.pi) * math.exp(-((u / ws2) ** 2))

    K = 0.5 / (erf_int(c + 1.0) - erf_int(-c))
    ref = np.array([K * (math.erf((1.0 - zz) / ws2) - math.erf((0.0 - zz) / ws2)) for zz in z[:, 0]])
    np.testing.assert_allclose(m, ref, rtol=1e-13, atol=0)
    inner = np.abs(z[:, 0] - 0.5) < 1.0
    rel = np.abs(m[inner] - e[inner]) / e[inner]
    assert 1e-4 < rel.max() < 1e-2
    # 3-D: MercuryCG's 3-D prefactor (2-D Gauss normalisation x 1-D erf integral) is ~1.8 % low
    x = np.array([[0.3, 0.2, 0.1]])
    e3 = float(exact.line_weight(x, [0, 0, 0], [1.0, 0, 0])[0])
    m3 = float(merc.line_weight(x, [0, 0, 0], [1.0, 0, 0])[0])
    assert m3 == pytest.approx(e3, rel=3e-2) and m3 != e3


def test_mercury_normalisations():
    # docs/mercury-format.md section 6: 1-D and 3-D truncated-Gauss prefactors, Lucy sums
    w = 0.5
    g = Gaussian(w)
    a1 = 1 / (math.sqrt(2 * math.pi) * w * math.erf(3 / math.sqrt(2)))
    a3 = (2 * math.pi * w * w) ** -1.5 / (math.erf(3 / math.sqrt(2)) - math.sqrt(2 / math.pi) * 3 * math.exp(-4.5))
    assert float(g.weight([[0.0]], dim=1)[0]) == pytest.approx(a1, rel=1e-14)
    assert float(g.weight([[0.0, 0, 0]], dim=3)[0]) == pytest.approx(a3, rel=1e-14)
    c = 1.5
    lucy3 = 1 / (4 * math.pi * c**3 * (1 / 3 - 6 / 5 + 8 / 6 - 3 / 7))
    assert float(Lucy(c).weight([[0.0, 0, 0]])[0]) == pytest.approx(lucy3, rel=1e-13)
    assert float(Lucy(c).weight([[0.0]], dim=1)[0]) == pytest.approx(1 / (2 * c * 0.4), rel=1e-13)


def test_standard_deviation_of_lucy_matches_numerics():
    k = Lucy(1.0)
    var = integrate.quad(lambda x: x * x * float(k.weight([[x]], dim=1)[0]), -1, 1, points=[0])[0]
    assert k.standard_deviation(1) == pytest.approx(math.sqrt(var), rel=1e-10)


@pytest.mark.parametrize("make", [
    lambda: Gaussian(0.0), lambda: Gaussian(-1.0), lambda: Gaussian(1.0, cutoff=0), lambda: Gaussian(float("nan")),
    lambda: Lucy(0.0), lambda: Linear(-2.0), lambda: Heaviside(radius=0.0), lambda: Gaussian(1.0, mode="bad"),
    lambda: Heaviside(contacts="centre"), lambda: Gaussian(1.0, mode="cell", mercury_compatible=True),
    lambda: Gaussian(1.0, quadrature_nodes=0),
])
def test_invalid_kernels_raise_parameter_error(make):
    with pytest.raises(ParameterError):
        make()


def test_binning_has_no_point_weight_and_kernels_are_frozen():
    with pytest.raises(ParameterError, match="binning"):
        Heaviside().weight([[0.0, 0, 0]])
    k = Gaussian(1.0)
    with pytest.raises(AttributeError):
        k.width = 2.0  # type: ignore[misc]
    assert k.support == 3.0 and Heaviside().support == 0.0
    with pytest.raises(ParameterError):
        k.weight(np.zeros((2, 2)), dim=3)


def test_parse_kernel():
    assert parse_kernel("Gauss", 0.5) == Gaussian(0.5)
    assert parse_kernel("heaviside") == Heaviside()
    with pytest.raises(ParameterError):
        parse_kernel("cubic", 1.0)
