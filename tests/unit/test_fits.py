"""Fits of the validation laws (Bagnold, hydrostatic, Janssen, mu(inum), phi(inum)) on SYNTHETIC profiles.

Every profile here is synthetic: made from the analytic law with known parameters, so the fit must
recover them (to 1e-6 relative without noise); with noise, the reported standard errors must match
the scatter of the estimates over many noise realisations.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.special import erf

from demcg.analysis.fits import (
    bagnold,
    fit_bagnold,
    fit_hydrostatic,
    fit_janssen,
    fit_mui,
    fit_phi_i,
    janssen,
    janssen_part_ratio,
    mu_of_i,
)
from demcg.analysis.profiles import bed_limits, bulk_value, read_profile
from demcg.errors import DemcgError, ParameterError

RTOL = 1e-6
D = 0.005  # particle diameter, m


def smoothed_step(y, surface, bulk, width, bottom=None):
    """Synthetic coarse-grained density of a uniform bed: a Gaussian-smoothed top hat."""
    top = 0.5 * (1 - erf((y - surface) / (np.sqrt(2) * width)))
    if bottom is not None:
        top = top * 0.5 * (1 + erf((y - bottom) / (np.sqrt(2) * width)))
    return bulk * top


# ----------------------------------------------------------------------------------------- profiles
def test_bed_limits_half_bulk_crossing_is_the_surface():
    # bins placed so the surface is midway between two bin centres: by the antisymmetry of the
    # smoothed step the interpolated half-bulk crossing is exactly the surface
    dy = 0.0025
    s = 0.114
    y = s + dy / 2 + dy * np.arange(-45, 30)
    rho = smoothed_step(y, s, 1480.0, 0.004)
    assert bulk_value(rho) == pytest.approx(1480.0, rel=1e-12)
    bottom, surface = bed_limits(y, rho)
    assert surface == pytest.approx(s, rel=1e-9)
    assert bottom == y[0]
    # a bed that fills the whole profile has no surface
    with pytest.raises(ParameterError, match="surface not inside"):
        bed_limits(y, np.full_like(y, 1.0))


# ------------------------------------------------------------------------------------------ Bagnold
@pytest.mark.parametrize("fit_h", [False, True])
def test_bagnold_recovers_synthetic_parameters(fit_h):
    base, A, h, U = 0.005, 32.5, 19.8 * D, 0.08
    y = np.linspace(base, base + h, 41)
    u = bagnold(y - base, A, h, U)
    f = fit_bagnold(y, u, h=0.9 * h if fit_h else h, base=base, fit_h=fit_h)
    assert f.A == pytest.approx(A, rel=RTOL)
    assert f.h == pytest.approx(h, rel=RTOL)
    assert f.U_min == pytest.approx(U, rel=RTOL)
    assert f.r2 == pytest.approx(1.0, abs=1e-12)
    assert f.rms < 1e-9
    assert f.h_source == ("fitted" if fit_h else "given")
    np.testing.assert_allclose(f.predict(y), u, rtol=1e-9)


def test_bagnold_h_from_density_and_points_outside_the_layer_ignored():
    base, A, U = 0.005, 32.5, 0.08
    dy = 0.0025
    s = 0.114
    y = s + dy / 2 + dy * np.arange(-45, 12)
    rho = smoothed_step(y, s, 1480.0, 0.004)
    u = bagnold(y - base, A, s - base, U)
    u[y < base] = -5.0  # inside the corrugation: must not be used
    u[y > s] = 99.0  # above the surface: must not be used
    f = fit_bagnold(y, u, rho=rho, base=base)
    assert f.h_source == "density"
    assert f.h == pytest.approx(s - base, rel=1e-9)
    assert f.A == pytest.approx(A, rel=RTOL)
    assert f.U_min == pytest.approx(U, rel=RTOL)
    assert f.y_range[0] >= base and f.y_range[1] <= s


def test_bagnold_standard_errors_match_the_scatter():
    rng = np.random.default_rng(0)
    base, A, h, U, sigma = 0.005, 32.5, 0.1, 0.08, 0.01
    y = np.linspace(base, base + h, 40)
    clean = bagnold(y - base, A, h, U)
    fits = [fit_bagnold(y, clean + rng.normal(0, sigma, y.size), h=h, base=base) for _ in range(400)]
    a = np.array([f.A for f in fits])
    se = np.array([f.A_se for f in fits])
    assert a.mean() == pytest.approx(A, abs=4 * a.std() / np.sqrt(a.size))
    assert se.mean() == pytest.approx(a.std(), rel=0.15)
    # rms is the noise level
    assert np.mean([f.rms for f in fits]) == pytest.approx(sigma, rel=0.1)


def test_bagnold_too_few_points():
    with pytest.raises(ParameterError, match="too few points"):
        fit_bagnold([0.01, 0.02], [0.1, 0.2], h=0.1, base=0.0)


# ------------------------------------------------------------------------------- hydrostatic/Janssen
def silo_profile(a=1480.0 * 9.81, ys=0.21, lam=0.12, n=70):
    y = 0.0025 + 0.005 * np.arange(n)
    return y, janssen(ys - y, a, lam), a, ys, lam


def test_hydrostatic_recovers_slope_and_surface():
    y = 0.0025 + 0.005 * np.arange(70)
    a, ys = 1480.0 * 9.81, 0.2113
    p = a * np.maximum(ys - y, 0)
    f = fit_hydrostatic(y, p)
    assert f.rho_b_g == pytest.approx(a, rel=RTOL)
    assert f.y_s == pytest.approx(ys, rel=RTOL)
    assert f.r2 == pytest.approx(1.0, abs=1e-12)
    # the fit used only the upper quarter of the bed
    assert f.y_range[0] >= ys - 0.25 * ys - 0.005 and f.y_range[1] <= ys
    g = fit_hydrostatic(y, p, max_depth=0.03)
    assert g.y_range[0] >= ys - 0.03 - 1e-12
    assert g.rho_b_g == pytest.approx(a, rel=RTOL)


@pytest.mark.parametrize("mode", ["free", "given", "measured"])
def test_janssen_recovers_lambda(mode):
    y, p, a, ys, lam = silo_profile()
    rho = smoothed_step(y, ys + 0.0, 1480.0, 0.004)
    arg = {"free": "free", "given": a, "measured": "measured"}[mode]
    f = fit_janssen(y, p, rho=rho, g=9.81, width=0.075, rho_b_g=arg)
    assert f.lam == pytest.approx(lam, rel=RTOL)
    assert f.y_s == pytest.approx(ys, rel=RTOL)
    assert f.rho_b_g == pytest.approx(a, rel=RTOL)
    assert f.mu_w_K == pytest.approx(0.075 / (2 * lam), rel=RTOL)
    assert f.r2 == pytest.approx(1.0, abs=1e-12)
    assert f.r2_hydrostatic < f.r2
    assert f.rho_b_g_source == mode
    d = f.to_dict()
    assert d["lambda"] == f.lam and d["r2_janssen"] == f.r2


def test_janssen_part_depths():
    x = janssen_part_ratio(0.05)
    assert -np.expm1(-x) / x == pytest.approx(0.95, rel=1e-12)
    y, p, a, ys, lam = silo_profile()
    f = fit_janssen(y, p, rho_b_g="free", width=0.075)
    assert f.depth_part_janssen == pytest.approx(x * lam, rel=RTOL)
    # at depth_part the two fitted laws differ by part_tol, and less just above it
    z = f.depth_part
    pj = janssen(z, f.rho_b_g, f.lam)
    ph = f.hydrostatic.predict(f.y_s - z)
    assert abs(ph - pj) / pj == pytest.approx(0.05, rel=1e-3)
    assert 0 < z < f.max_depth


def test_janssen_standard_errors_match_the_scatter():
    rng = np.random.default_rng(1)
    y, p, a, ys, lam = silo_profile()
    lams, ses = [], []
    for _ in range(60):
        f = fit_janssen(y, p + rng.normal(0, 10.0, y.size), rho_b_g=a)
        lams.append(f.lam)
        ses.append(f.lam_se)
    lams_a = np.array(lams)
    assert np.mean(ses) == pytest.approx(lams_a.std(), rel=0.3)
    assert lams_a.mean() == pytest.approx(lam, abs=4 * lams_a.std() / np.sqrt(lams_a.size))


def test_janssen_bad_options():
    y, p, *_ = silo_profile()
    with pytest.raises(ParameterError, match="measured"):
        fit_janssen(y, p, rho_b_g="measured")
    with pytest.raises(ParameterError, match="width"):
        fit_janssen(y, p, width=-1.0)


# ---------------------------------------------------------------------------------- mu(inum), phi(inum)
def test_mui_recovers_synthetic_parameters():
    inum = np.geomspace(1e-3, 1.0, 30)
    f = fit_mui(inum, mu_of_i(inum, 0.38, 0.64, 0.279))
    assert (f.mu_s, f.mu_2, f.I0) == pytest.approx((0.38, 0.64, 0.279), rel=RTOL)
    assert f.n == 30


def test_mui_standard_errors_and_exclusions():
    rng = np.random.default_rng(2)
    inum = np.geomspace(3e-3, 1.0, 40)
    clean = mu_of_i(inum, 0.38, 0.64, 0.279)
    fits = [fit_mui(inum, clean + rng.normal(0, 0.005, inum.size)) for _ in range(60)]
    for name in ("mu_s", "mu_2", "I0"):
        est = np.array([getattr(f, name) for f in fits])
        se = np.array([getattr(f, f"{name}_se") for f in fits])
        assert se.mean() == pytest.approx(est.std(), rel=0.35), name
    # dilute points and points near a wall are corrupted; the options drop them
    phi = np.where(np.arange(inum.size) % 5 == 0, 0.2, 0.58)
    wall = np.where(np.arange(inum.size) % 7 == 0, 0.001, 0.05)
    bad = clean.copy()
    bad[phi < 0.3] += 0.3
    bad[wall < 0.01] -= 0.2
    f = fit_mui(inum, bad, phi=phi, phi_min=0.3, wall_distance=wall, min_wall_distance=0.01)
    assert (f.mu_s, f.mu_2, f.I0) == pytest.approx((0.38, 0.64, 0.279), rel=RTOL)
    assert f.n == int(np.sum((phi >= 0.3) & (wall >= 0.01)))


def test_phi_i_linear_and_custom_form():
    inum = np.linspace(0.001, 0.5, 25)
    f = fit_phi_i(inum, 0.6 - (0.6 - 0.45) * inum)
    assert f.params["phi_max"] == pytest.approx(0.6, rel=RTOL)
    assert f.params["phi_min"] == pytest.approx(0.45, rel=RTOL)

    def expo(i, phi_c, b):
        return phi_c * np.exp(-b * i)

    g = fit_phi_i(inum, expo(inum, 0.59, 0.7), expo, param_names=("phi_c", "b"), p0=(0.5, 1.0))
    assert g.params == pytest.approx({"phi_c": 0.59, "b": 0.7}, rel=RTOL)
    assert g.form == "expo"
    with pytest.raises(ParameterError, match="unknown"):
        fit_phi_i(inum, 0.6 - inum, "cubic")


def test_mui_errors_are_one_line():
    with pytest.raises(ParameterError, match="too few") as e:
        fit_mui([0.1, 0.2], [0.4, 0.5])
    assert "\n" not in str(e.value)
    with pytest.raises(DemcgError):
        fit_mui([0.1, 0.1, 0.1, 0.1], [0.4, 0.5, 0.4, 0.5])


# ------------------------------------------------------------------------------- real chute data
FIXTURE = Path(__file__).parents[1] / "fixtures" / "fits" / "chute_particles_y_ux.csv"


def binned_chute():
    """Particle velocities and number density of the real OpenFOAM chute, binned by height (0.5 d bins)."""
    prof = read_profile(FIXTURE)
    y, u = prof.coord, prof.column("u_x")
    n_times, lx, lz = 8, 0.05, 0.015  # shared/data/openfoam/chute/README.md
    edges = np.arange(0.0, 0.13 + 1e-12, D / 2)
    centres = 0.5 * (edges[1:] + edges[:-1])
    idx = np.digitize(y, edges) - 1
    n = np.bincount(idx, minlength=centres.size)[: centres.size]
    u_mean = np.bincount(idx, weights=u, minlength=centres.size)[: centres.size] / np.maximum(n, 1)
    rho = n / n_times * 2500.0 * np.pi / 6 * D**3 / (lx * lz * D / 2)
    keep = n > 0
    return centres[keep], u_mean[keep], rho[keep]


def test_real_chute_surface_and_bagnold_profile():
    """README of the chute: surface at about 22.8 d; Bagnold-like within +-6 % above 10 d (base 3 d)."""
    assert len(read_profile(FIXTURE)) == 8 * 720
    y, u, rho = binned_chute()
    bottom, surface = bed_limits(y, rho)
    assert surface / D == pytest.approx(22.8, abs=0.15)
    f = fit_bagnold(y, u, rho=rho, base=3 * D, fit_range=(7 * D, np.inf))
    assert f.h_source == "density" and f.h / D == pytest.approx(19.8, abs=0.15)
    assert f.r2 > 0.98 and f.rms < 0.03
    above = (y > 10 * D) & (y < surface)
    np.testing.assert_allclose(f.predict(y[above]), u[above], rtol=0.06)
    # the README's ratio u / (h^1.5 - (h - y)^1.5), lengths in d, lies in 0.0110-0.0123 above 10 d
    hd, zd = f.h / D, (y[above] - 3 * D) / D
    ratio = u[above] / (hd**1.5 - (hd - zd) ** 1.5)
    assert ratio.min() > 0.0105 and ratio.max() < 0.0128
