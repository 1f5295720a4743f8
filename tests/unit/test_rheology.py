"""Velocity gradient / strain rate / inertial number (demcg.analysis.rheology).

All particle data here are SYNTHETIC (random or lattice positions with prescribed smooth velocity
fields), where the answers are known analytically; the chute test uses the bundled real demo case.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import demcg
from demcg.analysis.rheology import (
    coarse_grain_rheology,
    gradient_bias,
    gradient_sums,
    rheology,
    rheology_arrays,
    shear_rate,
    write_rheology_csv,
)
from demcg.errors import ParameterError
from demcg.kernels import Gaussian, Heaviside, Lucy
from demcg.meshes.uniform import UniformGrid
from demcg.snapshot import Snapshot
from shared_data import shared_root

DEMO = Path(demcg.__file__).parent / "data" / "demo_chute"
BOX = 0.1


def _random_snapshot(n: int = 400, seed: int = 1) -> Snapshot:
    """Synthetic: random positions in a box periodic in x and z, smooth velocity field."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, BOX, (n, 3))
    v = np.stack([np.sin(2 * np.pi * x[:, 1] / BOX), 0.3 * np.cos(2 * np.pi * x[:, 0] / BOX),
                  10.0 * x[:, 0] * x[:, 2]], axis=1)
    return Snapshot.from_arrays(x, 0.005, density=2500.0, velocity=v, bounds=[[0, 0, 0], [BOX] * 3],
                                periodic=(True, False, True))


KERNELS = [Gaussian(0.005, cutoff=8.0), Lucy(0.03)]


@pytest.mark.parametrize("kernel", KERNELS, ids=lambda k: k.name)
def test_kernel_sum_matches_engine(kernel: object) -> None:
    """The gradient module's own sum m G equals the engine's rho (same cutoff, images, normalisation)."""
    s = _random_snapshot()
    for grid in (UniformGrid([0, 0, 0], [BOX] * 3, (8, 9, 7)),
                 UniformGrid([0, 0, 0], [BOX] * 3, (1, 40, 1), average=("x", "z"))):
        g = gradient_sums(s, grid, kernel)
        rho = grid.deposit(s, kernel).mass
        assert np.max(np.abs(g.rho - rho)) < 1e-12 * rho.max()


def test_compiled_grid_path_equals_pair_path() -> None:
    """The numba loop on UniformGrid and the cKDTree pair path give the same sums (periodic x, z)."""
    from demcg.kernels import Linear

    s = _random_snapshot(200)
    for grid in (UniformGrid([0, 0, 0], [BOX] * 3, (7, 8, 9)),
                 UniformGrid([0, -0.01, 0], [BOX, 0.11, BOX], (1, 30, 1), average=("x", "z"))):
        for k in (Gaussian(0.008), Lucy(0.03), Linear(0.03)):
            a = gradient_sums(s, grid, k, method="grid")
            b = gradient_sums(s, grid, k, method="pairs")
            for name in ("rho", "grad_rho", "grad_momentum"):
                x, y = getattr(a, name), getattr(b, name)
                assert np.max(np.abs(x - y)) <= 1e-13 * np.abs(y).max()


def test_kernel_sum_matches_engine_on_openfoam_mesh() -> None:
    """Real demo chute on its own OpenFOAM mesh (cyclic x, z; support wider than half the z period)."""
    from demcg.meshes.openfoam import OpenFOAMMesh

    mesh = OpenFOAMMesh(DEMO)
    snap = demcg.read(DEMO, "latest")
    for k in (Gaussian(0.0045), Lucy(0.012)):
        g = gradient_sums(snap, mesh, k)
        rho = mesh.deposit(snap, k).mass
        assert np.max(np.abs(g.rho - rho)) < 1e-12 * rho.max()


def test_kernel_sum_matches_engine_2d_silo() -> None:
    """Real 2-D silo fixture (empty z): in-plane kernel / thickness, zero gradient along the empty axis."""
    from demcg.meshes.openfoam import OpenFOAMMesh

    case = Path(__file__).parents[1] / "fixtures" / "openfoam" / "silo"
    snap = demcg.read(case, "latest")
    assert snap.dim == 2
    for mesh in (OpenFOAMMesh(case), UniformGrid.from_snapshot(snap, shape=(20, 40, 1))):
        g = gradient_sums(snap, mesh, Lucy(0.01))
        rho = mesh.deposit(snap, Lucy(0.01)).mass
        assert np.max(np.abs(g.rho - rho)) < 1e-12 * rho.max()
        assert np.all(g.grad_rho[:, snap.empty_axis] == 0.0)


@pytest.mark.parametrize("kernel", KERNELS, ids=lambda k: k.name)
def test_analytic_gradient_equals_fd_of_engine_field(kernel: object) -> None:
    """grad rho and grad(rho u) equal the central difference (step 1e-7 m) of the engine's fields on
    grids shifted by +-eps: to 1e-6 of the largest gradient (measured ~2e-10)."""
    s = _random_snapshot()
    shape = (10, 10, 10)
    g = gradient_sums(s, UniformGrid([0, 0, 0], [BOX] * 3, shape), kernel)
    eps = 1e-7
    for ax in range(3):
        d = np.zeros(3)
        d[ax] = eps
        sp = UniformGrid(d, np.full(3, BOX) + d, shape).deposit(s, kernel)
        sm = UniformGrid(-d, np.full(3, BOX) - d, shape).deposit(s, kernel)
        fd_rho = (sp.mass - sm.mass) / (2 * eps)
        fd_mom = (sp.momentum - sm.momentum) / (2 * eps)
        assert np.max(np.abs(fd_rho - g.grad_rho[:, ax])) < 1e-6 * np.abs(g.grad_rho).max()
        assert np.max(np.abs(fd_mom - g.grad_momentum[:, :, ax])) < 1e-6 * np.abs(g.grad_momentum).max()


def test_numpy_gradient_converges_to_analytic() -> None:
    """On a fine 1-D profile, numpy.gradient of the engine's rho converges to the analytic gradient at
    second order, and its Richardson extrapolation agrees to 1e-6."""
    s = _random_snapshot()
    k = Gaussian(0.006, cutoff=8.0)
    errs = []
    for n in (1000, 2000):
        grid = UniformGrid([0, -0.05, 0], [BOX, 0.15, BOX], (1, n, 1), average=("x", "z"))
        g = gradient_sums(s, grid, k).grad_rho[:, 1]
        rho = grid.deposit(s, k).mass
        h = float(grid.spacing[1])
        d1 = np.gradient(rho, h)
        errs.append(np.max(np.abs(d1 - g)[2:-2]) / np.abs(g).max())
    assert 3.5 < errs[0] / errs[1] < 4.5  # O(h^2)
    d2 = np.zeros_like(d1)
    d2[2:-2] = (rho[4:] - rho[:-4]) / (4 * h)
    rich = (4 * d1 - d2) / 3
    assert np.max(np.abs(rich - g)[2:-2]) < 1e-6 * np.abs(g).max()


def _lattice_shear(gamma: float = 5.0, a: float = 0.001, L: float = 0.04, H: float = 0.06) -> Snapshot:
    """Synthetic: a cubic lattice (spacing a) in simple shear u_x = gamma (y - H/2)."""
    xs = np.arange(0, L, a) + a / 2
    ys = np.arange(0, H, a) + a / 2
    X, Y, Z = np.meshgrid(xs, ys, xs, indexing="ij")
    pos = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    v = np.zeros_like(pos)
    v[:, 0] = gamma * (pos[:, 1] - H / 2)
    return Snapshot.from_arrays(pos, a, density=2500.0, velocity=v, bounds=[[0, 0, 0], [L, H, L]],
                                periodic=(True, False, True))


def test_uniform_shear_is_exact() -> None:
    """Simple shear on a lattice: gamma_dot = gamma to 1e-12 with a Gaussian (w = 1.5 a, cutoff 10: the
    lattice moments are exact), in 1-D and 3-D; D_xy = gamma/2; tr D = 0."""
    gamma = 5.0
    s = _lattice_shear(gamma)
    k = Gaussian(0.0015, cutoff=10.0)
    for grid in (UniformGrid([0, 0.02, 0], [0.04, 0.04, 0.04], (1, 10, 1), average=("x", "z")),
                 UniformGrid([0, 0.025, 0], [0.04, 0.035, 0.04], (3, 3, 3))):
        f = coarse_grain_rheology(s, grid, k)
        r = rheology_arrays(f)
        assert r["method"] == "analytic"
        np.testing.assert_allclose(r["gamma_dot"], gamma, rtol=1e-12)
        np.testing.assert_allclose(r["D"][:, 0, 1], gamma / 2, rtol=1e-12)
        assert np.max(np.abs(np.trace(r["D"], axis1=1, axis2=2))) < 1e-9 * gamma


def test_truncated_gaussian_bias_is_predicted() -> None:
    """With cutoff 3 the analytic gradient misses the cutoff shell: gamma_dot is low by ~B (1-D: 2.7 %;
    on this lattice the shell is a few discrete planes, so 3-6 %)."""
    gamma = 5.0
    s = _lattice_shear(gamma)
    k = Gaussian(0.0015)
    grid = UniformGrid([0, 0.02, 0], [0.04, 0.04, 0.04], (1, 10, 1), average=("x", "z"))
    with pytest.warns(UserWarning, match="cutoff"):
        f = coarse_grain_rheology(s, grid, k)
    low = 1 - rheology_arrays(f)["gamma_dot"] / gamma
    B = gradient_bias(k, 1)
    assert abs(B - 0.02666) < 1e-4
    assert np.all((low > 0.5 * B) & (low < 2.5 * B))
    assert gradient_bias(Gaussian(0.0015, cutoff=5.0), 3) < 2e-4
    assert gradient_bias(Lucy(0.004), 3) == 0.0


def test_lucy_uniform_shear_converges() -> None:
    """Lucy (no jump at its support): simple shear to the lattice-quadrature error, which falls as
    (a/c)^4 (measured 4.3e-3 at c = 4a, 2.7e-4 at c = 8a)."""
    s = _lattice_shear(5.0)
    grid = UniformGrid([0, 0.02, 0], [0.04, 0.04, 0.04], (1, 10, 1), average=("x", "z"))
    err = [np.max(np.abs(rheology_arrays(coarse_grain_rheology(s, grid, Lucy(c)))["gamma_dot"] / 5.0 - 1))
           for c in (0.004, 0.008)]
    assert err[1] < 3e-4
    assert 12 < err[0] / err[1] < 20


def test_finite_difference_fallback_heaviside() -> None:
    """Cell binning has no kernel gradient: numpy.gradient on the grid; exact for a linear profile."""
    s = _lattice_shear(5.0)
    grid = UniformGrid([0, 0.01, 0], [0.04, 0.05, 0.04], (1, 20, 1), average=("x", "z"))
    f = demcg.coarse_grain(s, grid, Heaviside())
    r = rheology_arrays(f)
    assert r["method"] == "finite-difference"
    np.testing.assert_allclose(r["gamma_dot"], 5.0, rtol=1e-9)


def test_shear_rate_definitions() -> None:
    """gamma_dot = sqrt(2 D':D'): simple shear -> gamma; pure isotropic expansion -> 0; 2-D in-plane."""
    D = np.zeros((3, 3, 3))
    D[0, 0, 1] = D[0, 1, 0] = 1.5  # gamma = 3
    D[1] = np.eye(3) * 2.0
    D[2, 0, 0], D[2, 1, 1] = 1.0, -1.0  # planar extension: gamma_dot = 2
    np.testing.assert_allclose(shear_rate(D), [3.0, 0.0, 2.0], atol=1e-14)
    np.testing.assert_allclose(shear_rate(D, dim=2, empty_axis=2), [3.0, 0.0, 2.0], atol=1e-14)


def test_inertial_number_and_friction() -> None:
    """I = gamma_dot d / sqrt(p / rho_p), mu = tau/p with d_mean and rho_p = rho/phi (synthetic stress-free
    lattice: p = 0 -> I, mu are NaN, never inf)."""
    s = _lattice_shear(5.0)
    grid = UniformGrid([0, 0.02, 0], [0.04, 0.04, 0.04], (1, 5, 1), average=("x", "z"))
    f = coarse_grain_rheology(s, grid, Gaussian(0.0015, cutoff=10.0))
    r = rheology_arrays(f)
    np.testing.assert_allclose(r["rho_p"], 2500.0, rtol=1e-12)
    np.testing.assert_allclose(r["d"], 0.001, rtol=1e-12)
    p = f["p"]
    assert np.all(p > 0)  # kinetic pressure of the velocity fluctuations about u
    expect_I = r["gamma_dot"] * 0.001 / np.sqrt(p / 2500.0)
    np.testing.assert_allclose(r["I"], expect_I, rtol=1e-12)
    np.testing.assert_allclose(r["mu"], f["tau"] / p, rtol=1e-12)
    xr = pytest.importorskip("xarray")
    xr.testing.assert_identical(f.rheology(shear="xy"), rheology(f, shear="xy"))
    ds = rheology(f, shear="xy")
    assert ds["I"].dims == ("y",) and ds["grad_u"].dims == ("y", "i", "j")
    assert ds.attrs["gradient"] == "analytic"


def test_bad_inputs() -> None:
    s = _random_snapshot(50)
    with pytest.raises(ParameterError, match="analytic gradient"):
        gradient_sums(s, UniformGrid([0, 0, 0], [BOX] * 3, (2, 2, 2)), Heaviside())
    from demcg.meshes.openfoam import OpenFOAMMesh

    with pytest.raises(ParameterError, match="finite differences need a UniformGrid"):
        coarse_grain_rheology(demcg.read(DEMO, "latest"), OpenFOAMMesh(DEMO), Heaviside())
    f = demcg.coarse_grain(s, UniformGrid([0, 0, 0], [BOX] * 3, (2, 2, 2)), Lucy(0.03))
    with pytest.raises(ParameterError, match="rho_p"):
        rheology_arrays(f, rho_p=-1.0)
    with pytest.raises(ParameterError, match="shear component"):
        rheology_arrays(f, shear="xx")


def test_demo_chute_profile_momentum_balance(tmp_path: Path) -> None:
    """Real bundled chute (24 deg, steady): sigma_xy / sigma_yy = tan 24 deg in the bulk to 3 %, and the
    profile CSV carries I and mu for ``demcg fit mui``."""
    from demcg.analysis.profiles import bed_limits, read_profile

    series = demcg.read_series(DEMO, "all")
    grid = UniformGrid([0, 0, 0], [0.05, 0.15, 0.015], (1, 60, 1), average=("x", "z"))
    f = coarse_grain_rheology(series, grid, Gaussian(0.005, cutoff=5.0), contacts="particles")
    assert f.n_snapshots == 4 and set(f.rheology_se) == {"gamma_dot", "I", "mu"}
    path = write_rheology_csv(f, tmp_path / "chute.csv", shear="xy")
    prof = read_profile(path)
    for col in ("gamma_dot", "I", "mu", "mu_xy", "rho_p", "I_se"):
        assert col in prof
    y = prof.coord
    lo, hi = bed_limits(y, prof.column("rho"))
    bulk = (y > lo + 0.01) & (y < hi - 0.01)
    ratio = prof.column("sigma_xy")[bulk] / -prof.column("sigma_yy")[bulk]
    assert abs(np.mean(ratio) / math.tan(math.radians(24.0)) - 1) < 0.03
    assert np.all(prof.column("I")[bulk] > 0.02) and np.all(prof.column("I")[bulk] < 0.5)


def test_cli_rheology_then_fit_mui(tmp_path: Path) -> None:
    """``demcg rheology`` writes a profile CSV that ``demcg fit mui`` reads (I, mu columns)."""
    import json

    from demcg.cli import main

    csv = tmp_path / "rheo.csv"
    assert main(["rheology", str(DEMO), "-o", str(csv), "--range", "0", "0.15", "--bins", "60",
                 "--contacts", "particles", "-q"]) == 0
    text = csv.read_text()
    assert "# gradient: analytic" in text and "# mu: tau/p" in text
    out = tmp_path / "mui.png"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["fit", "mui", str(csv), "--margin", "0.01", "--phi-min", "0.5", "--json", "--plot", str(out)])
    assert code == 0
    res = json.loads(buf.getvalue())
    assert res["n"] > 20 and 0.3 < res["mu_s"] < 0.7
    assert out.stat().st_size > 10000
    assert main(["rheology", str(DEMO), "-o", str(csv), "--mu", "yz", "-q"]) == 2


SHARED_CHUTE = (shared_root() or Path(__file__).resolve().parents[3] / "shared") / "data" / "openfoam" / "chute"


@pytest.mark.shared
@pytest.mark.skipif(not SHARED_CHUTE.is_dir(), reason="../shared is absent")
def test_shared_chute_momentum_balance_and_flat_mu() -> None:
    """Real chute, 8 snapshots: sigma_xy/-sigma_yy = tan 24 deg to 1 % in the bulk (steady momentum
    balance); I spans only ~0.07..0.19 there, over which tau/p changes by less than its scatter."""
    from demcg.analysis.profiles import bed_limits

    grid = UniformGrid([0, 0, 0], [0.05, 0.15, 0.015], (1, 120, 1), average=("x", "z"))
    f = coarse_grain_rheology(demcg.read_series(SHARED_CHUTE, "all"), grid, Gaussian(0.005, cutoff=5.0))
    assert f.n_snapshots == 8
    r = rheology_arrays(f)
    y = grid.axis_centers(1)
    lo, hi = bed_limits(y, f["rho"])
    bulk = (y > lo + 0.01) & (y < hi - 0.01) & (f["phi"] > 0.5)
    ratio = f["sigma"][bulk, 0, 1] / -f["sigma"][bulk, 1, 1]
    assert abs(np.mean(ratio) / math.tan(math.radians(24.0)) - 1) < 0.01
    I, mu = r["I"][bulk], r["mu"][bulk]  # noqa: E741
    assert 0.05 < I.min() and I.max() < 0.25
    slope = np.polyfit(I, mu, 1)[0]
    assert abs(slope * np.ptp(I)) < 2 * np.std(mu)
