"""Physics on the real OpenFOAM data: the bundled chute (4 times) and the silo fixture (2 times).

The chute is steady flow down a 24 deg incline, g = (3.99, -8.96, 0) m/s^2, y the depth direction; the silo a
2-D bed at rest. The checks are what a continuum description must satisfy, not numbers copied from a run.
"""

import numpy as np
import pytest
from scipy.stats import spearmanr

import demcg
from demcg.readers.openfoam import demo_case

SILO = "tests/fixtures/openfoam/silo"


@pytest.fixture(scope="module")
def chute_profile():
    case = demo_case()
    s = demcg.read(case, index=0)
    grid = demcg.UniformGrid(s.lower, s.upper, (1, 100, 1), average=("x", "z"))
    f = demcg.coarse_grain(demcg.read_series(case), grid, demcg.Gaussian(width=0.0025, mode="cell"))
    return s, grid, f


def test_chute_velocity_profile_is_smooth_and_increasing(chute_profile):
    s, grid, f = chute_profile
    y = grid.axis_centers(1)
    u = f.grid("u")[..., 0].ravel()
    bulk = (y > 0.02) & (y < 0.10)
    du = np.diff(u[bulk])
    assert np.all(du > 0)                                     # faster towards the free surface
    # smooth: the second difference is small against the velocity range (measured 0.011 of it)
    assert np.abs(np.diff(u[bulk], 2)).max() < 0.03 * np.ptp(u[bulk])


def test_chute_stress_signs_and_momentum_balance(chute_profile):
    s, grid, f = chute_profile
    y = grid.axis_centers(1)
    rho = f.grid("rho").ravel()
    sig = f.grid("sigma").reshape(-1, 3, 3)
    sk = f.grid("sigma_k").reshape(-1, 3, 3)
    sc = f.grid("sigma_c").reshape(-1, 3, 3)
    bulk = (y > 0.02) & (y < 0.10)
    # kinetic stress is negative semi-definite in the tension-positive convention (diagonal <= 0)
    assert sk[:, [0, 1, 2], [0, 1, 2]].max() <= 1e-12 * np.abs(sk).max()
    assert np.all(sk[bulk, 1, 1] < 0)
    # contacts are compressive in the bed and the shear stress is positive (flow along +x, y up)
    assert np.all(sc[bulk, 0, 0] < 0) and np.all(sc[bulk, 1, 1] < 0) and np.all(sig[bulk, 0, 1] > 0)
    # steady flow: friction coefficient -sigma_xy / sigma_yy = tan(24 deg) within 10 % in the bulk
    mu = -sig[bulk, 0, 1] / sig[bulk, 1, 1]
    assert np.all(np.abs(mu / np.tan(np.radians(24.0)) - 1) < 0.10)
    # deep in the bed sigma_yy carries the overburden; with the instantaneous forces of only 4 snapshots the
    # balance holds to about 20 % (measured -sigma_yy / overburden = 0.82 - 0.97 for y = 0.02 - 0.05 m)
    dy = y[1] - y[0]
    over = np.cumsum((rho * dy)[::-1])[::-1] * abs(s.gravity[1])
    deep = (y > 0.02) & (y < 0.05)
    assert np.all(np.abs(-sig[deep, 1, 1] / over[deep] - 1) < 0.20)


def test_silo_pressure_grows_with_depth():
    s = demcg.read(SILO, index=0)
    assert s.dim == 2
    grid = demcg.UniformGrid.from_snapshot(s, shape=(1, 70, 1), average=("x",))
    f = demcg.coarse_grain(demcg.read_series(SILO), grid, demcg.Gaussian(width=0.0025, mode="cell"))
    y = grid.axis_centers(1)
    p = f.grid("p").ravel()
    rho = f.grid("rho").ravel()
    bed = rho > 0.5 * np.median(rho[rho > 0.5 * rho.max()])
    assert spearmanr(y[bed], p[bed]).statistic < -0.85      # measured -0.93: p rises towards the base
    assert p[bed][:5].mean() > 10 * p[bed][-5:].mean() > 0
