"""Physics-aware defaults (issue 18): geometry from the data, wall zones left out of the fits, bounded mu(I) with
identifiability, the stationarity check. Synthetic cases with known answers (said so in each test), on shapes the
shared runs do not have: depth along x or along -z, a base below 0 under a header box, gravity along +axis.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.special import erfc

from demcg import Snapshot
from demcg.analysis.fits import bagnold, fit_bagnold, fit_mui, fit_phi_i, janssen, mu_of_i
from demcg.analysis.geometry import (
    boundary_particles,
    default_bins,
    depth_axis,
    fixed_top,
    flow_axis,
    profile_layout,
    shear_component,
    wall_zone,
)
from demcg.analysis.profiles import flow_base
from demcg.errors import ParameterError
from demcg.kernels import Gaussian, Heaviside, Lucy
from demcg.series.stationarity import Drift


def run(args: list[Any], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    from demcg.cli import main

    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def bed(n_flow: int = 400, axis: int = 0, up: int = 1, seed: int = 0, base_below: float = 0.0,
        velocity: float = 1.0, frozen: bool = True) -> Snapshot:
    """A synthetic bed: frozen base particles (v = 0 exactly) under moving ones, depth along ``up * axis``."""
    rng = np.random.default_rng(seed)
    d = 0.01
    h = rng.uniform(0.0, 0.1, n_flow) + 0.02  # heights of the flowing particles
    hb = rng.uniform(0.0, 0.004, 30) + 0.005 + base_below  # base centres
    heights = np.concatenate([hb, h])
    lateral = rng.uniform(0, 0.1, (heights.size, 2))
    pos = np.empty((heights.size, 3))
    pos[:, axis] = up * heights
    others = [k for k in range(3) if k != axis]
    pos[:, others[0]], pos[:, others[1]] = lateral[:, 0], lateral[:, 1]
    vel = np.zeros_like(pos)
    flow = others[0]
    vel[30:, flow] = velocity * (1.0 + rng.normal(0, 0.1, n_flow))
    vel[30:, axis] = rng.normal(0, 0.01, n_flow)
    om = np.zeros_like(pos)
    om[30:] = rng.normal(0, 1.0, (n_flow, 3))
    if not frozen:
        vel[:30] = rng.normal(0, 1e-3, (30, 3))
    g = np.zeros(3)
    g[axis] = -up * 9.0
    g[flow] = 4.0
    lo = np.zeros(3)
    hi = np.full(3, 0.1)
    lo[axis], hi[axis] = (0.0, 0.5) if up > 0 else (-0.5, 0.0)
    return Snapshot.from_arrays(pos, d, velocity=vel, angular_velocity=om, density=2500.0, gravity=g,
                                bounds=np.array([lo, hi]), periodic=tuple(k != axis for k in range(3)))


# ------------------------------------------------------------------------------------------------- geometry
def test_depth_axis_is_the_one_most_against_gravity() -> None:
    assert depth_axis([-9.0, 0.5, 4.0]) == (0, 1)  # gravity along -x: profile along x, up +x
    assert depth_axis([0.0, 3.99, 8.96]) == (2, -1)  # gravity along +z: up is -z
    assert depth_axis([3.99, -8.96, 0.0]) == (1, 1)  # the OpenFOAM chute
    assert depth_axis([0.0, -1.0, -9.0], empty_axis=2) == (1, 1)  # 2-D: never the empty axis
    with pytest.raises(ParameterError, match="--axis"):
        depth_axis(None)
    with pytest.raises(ParameterError, match="--axis"):
        depth_axis([0.0, 0.0, 0.0])


def test_flow_axis_and_shear_component() -> None:
    assert flow_axis([0.1, 2.0, 0.3], depth=0) == 1
    assert flow_axis([0.0, 0.0, 0.0], depth=2, gravity=[0.4, 0.0, -0.9]) == 0  # at rest: down-slope gravity
    assert shear_component(1, 0) == "xy" and shear_component(0, 2) == "xz"


def test_frozen_base_particles_are_the_base() -> None:
    s = bed(axis=0)
    still = boundary_particles(s)
    assert still.sum() == 30 and still[:30].all()
    top = fixed_top(s, 0, 1)
    expect = float(np.max(s.particles.position[:30, 0] + 0.005))
    assert top == pytest.approx(expect, rel=1e-12)
    # particles that creep are not frozen: no base found (the flow base then comes from the velocity profile)
    assert fixed_top(bed(axis=0, frozen=False), 0, 1) is None


def test_layout_from_gravity_and_particles_on_a_minus_z_bed_below_its_box() -> None:
    """Depth along -z (gravity along +z), base particles below the box's lower corner (as MercuryDPM's header)."""
    s = bed(axis=2, up=-1, base_below=0.0)
    lay = profile_layout(s, None, None, None, 0.005, 0.015)
    assert (lay.axis, lay.up, lay.axis_source) == (2, -1, "gravity")
    z = s.particles.position[:, 2]
    assert lay.hi == pytest.approx(float(np.max(z + 0.005)), rel=1e-12)  # the base's outer surface, "below"
    assert lay.lo < float(np.min(z - 0.005)) - 0.014  # room above the free surface for the smoothed edge
    assert lay.spacing <= 0.5 * 0.005 + 1e-15 and lay.bins_source == "kernel width"
    assert lay.base == pytest.approx(float(np.min(z[:30] - 0.005)), rel=1e-12)  # top of the base, along -z
    # a given coarse binning is kept, with a note
    coarse = profile_layout(s, 2, None, 5, 0.005, 0.015)
    assert coarse.bins == 5 and coarse.notes and "wider than the kernel width" in coarse.notes[0]


def test_default_bins_and_wall_zone() -> None:
    assert default_bins(0.2, 0.01) == 50 and default_bins(0.8, 0.01) == 160 and default_bins(0.8, None) == 50
    assert wall_zone(Gaussian(width=1.0, cutoff=3.0)) == pytest.approx(2.3263, abs=1e-4)  # P(X > r) = 1 %
    assert wall_zone(Gaussian(width=1.0, cutoff=2.0)) == pytest.approx(2.0)  # at most the cutoff
    assert wall_zone(Lucy(radius=0.3)) == pytest.approx(0.3) and wall_zone(Heaviside()) == 0.0


def test_profile_cli_on_an_x_depth_bed(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """Without --axis, --range, --bins: the profile goes along x (gravity along -x), over the particles."""
    import demcg.readers as readers

    s = bed(axis=0)

    monkeypatch.setattr(readers, "read_series", lambda *a, **k: iter([s]))
    out = tmp_path / "p.csv"
    code, so, err = run(["profile", "case", "-w", "0.005", "-o", out], capsys)
    assert code == 0, err
    assert "axis x (against gravity" in so
    text = out.read_text()
    assert "# axis_source: gravity" in text and "# flow_axis: y" in text and "# shear: xy" in text
    header = next(line for line in text.splitlines() if not line.startswith("#"))
    assert header.startswith("x,")
    from demcg.analysis.profiles import read_profile

    xs = read_profile(out).coord
    assert xs.min() < 0.006 and xs.max() < 0.2  # the particles (0.005 .. 0.125), not the 0.5 box


# -------------------------------------------------------------------------------------------------- Bagnold
def chute_profile(base: float = 0.015, h: float = 0.1, u_min: float = 0.2, A: float = 30.0,
                  ell: float = 0.004) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Synthetic chute profile: Bagnold above ``base``, a creeping layer below it (u decays as exp((y-base)/ell),
    a shear rate below Bagnold's at the base), uniform density up to the surface ``base + h`` (known answer)."""
    y = np.linspace(0.0005, 0.14, 180)
    u = np.where(y >= base, bagnold(y - base, A, h, u_min), u_min * np.exp((y - base) / ell))
    rho = 1500.0 * 0.5 * erfc((y - (base + h)) / (math.sqrt(2) * 0.002))
    return y, u, rho


def test_bagnold_flow_base_on_a_creeping_layer() -> None:
    y, u, rho = chute_profile()
    assert flow_base(y, u, 0.0, 0.115) == pytest.approx(0.015, abs=1e-3)
    f = fit_bagnold(y, u, rho=rho, base="flow", wall_zone=0.005)
    assert f.base_source == "shear-rate peak"
    assert f.U_min == pytest.approx(0.2, abs=0.02) and f.A == pytest.approx(30.0, rel=0.05) and f.r2 > 0.999
    assert f.fit_range[0] == pytest.approx(0.005) and f.y_range[0] >= f.base + 0.005 - 1e-12
    # the old default (base at the bed bottom) fits the creeping layer and finds a backward slip
    g = fit_bagnold(y, u, rho=rho)
    assert g.U_min < 0


def test_bagnold_cli_defaults_from_the_csv(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    y, u, rho = chute_profile()
    csv = tmp_path / "chute.csv"
    lines = ["# axis: x", "# up: 1", "# flow_axis: y", "# kernel_reach: 0.005", "# units: x=m, rho=kg/m^3, u_y=m/s",
             "x,rho,u_y"] + [f"{a:.17g},{b:.17g},{c:.17g}" for a, b, c in zip(y, rho, u, strict=True)]
    csv.write_text("\n".join(lines) + "\n")
    code, out, err = run(["fit", "bagnold", csv, "--json", "--no-plot"], capsys)
    assert code == 0, err
    d = json.loads(out)
    assert d["column"] == "u_y" and d["base_source"] == "shear-rate peak" and d["wall_zone"] == 0.005
    assert d["U_min"] == pytest.approx(0.2, abs=0.02) and d["r2"] > 0.999
    # the override: --wall-zone 0 and --base keep their meaning
    code, out, err = run(["fit", "bagnold", csv, "--json", "--no-plot", "--base", "0.0", "--wall-zone", "0"], capsys)
    d0 = json.loads(out)
    assert d0["base_source"] == "given" and d0["wall_zone"] == 0 and d0["U_min"] < 0
    assert "backward slip" in err


# -------------------------------------------------------------------------------------------------- Janssen
def test_janssen_leaves_out_the_floor_zone(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Synthetic silo: Janssen pressure (lambda 0.3 m) and uniform density, both diluted near the floor as a
    Gaussian kernel (w = 2.5 mm) cut by the floor dilutes them; the default leaves the cut zone out."""
    w, lam, rho_b, g = 0.0025, 0.3, 1400.0, 9.81
    y = np.linspace(0.0006, 0.23, 160)
    ys = 0.2
    cut = 0.5 * erfc(-y / (math.sqrt(2) * w)) * 0.5 * erfc((y - ys) / (math.sqrt(2) * w))
    p = janssen(ys - y, rho_b * g, lam) * 0.5 * erfc(-y / (math.sqrt(2) * w))
    rho = rho_b * cut
    csv = tmp_path / "silo.csv"
    lines = ["# axis: y", "# up: 1", f"# kernel_reach: {2.3263 * w!r}", "# gravity: 0,-9.81,0", "y,rho,p"]
    lines += [f"{a:.17g},{b:.17g},{c:.17g}" for a, b, c in zip(y, rho, p, strict=True)]
    csv.write_text("\n".join(lines) + "\n")
    code, out, err = run(["fit", "janssen", csv, "--json", "--no-plot"], capsys)
    assert code == 0, err
    d = json.loads(out)
    assert d["g_source"] == "run" and d["y_min"] == pytest.approx(d["floor"] + 2.3263 * w)
    assert d["lambda"] == pytest.approx(lam, rel=0.02) and d["r2_janssen"] > 0.999
    code, out, err = run(["fit", "janssen", csv, "--json", "--no-plot", "--wall-zone", "0"], capsys)
    d0 = json.loads(out)
    assert abs(d0["lambda"] / lam - 1) > 3 * abs(d["lambda"] / lam - 1)  # the cut floor bins bias lambda


# ---------------------------------------------------------------------------------------------------- mu(I)
def test_mui_recovers_a_known_law_within_its_bounds() -> None:
    rng = np.random.default_rng(3)
    inum = np.geomspace(0.005, 1.0, 50)
    f = fit_mui(inum, mu_of_i(inum, 0.38, 0.64, 0.279) + rng.normal(0, 0.003, inum.size))
    assert f.unconstrained == ()
    assert f.mu_s == pytest.approx(0.38, abs=5 * f.mu_s_se) and f.mu_2 == pytest.approx(0.64, abs=5 * f.mu_2_se)
    assert f.I0 == pytest.approx(0.279, abs=5 * f.I0_se) and 0 <= f.mu_s <= f.mu_2
    d = f.to_dict()
    assert d["unconstrained"] == [] and d["bounds"]["mu_s"] == [0.0, None]


def test_mui_steady_chute_leaves_mu2_and_i0_free() -> None:
    """A steady chute: mu = tan(24 deg) at every depth (noise only): mu_s is determined, mu_2 and I0 are not."""
    rng = np.random.default_rng(4)
    inum = np.linspace(0.2, 0.35, 30)
    mu = math.tan(math.radians(24)) + rng.normal(0, 0.01, inum.size)
    f = fit_mui(inum, mu)
    assert set(f.unconstrained) == {"mu_2", "I0"}
    assert f.mu_s == pytest.approx(math.tan(math.radians(24)), abs=4 * f.mu_s_se)
    assert math.isnan(f.mu_2) and math.isnan(f.I0)
    assert fit_mui(inum, mu, mu_s_only=True).mu_s == pytest.approx(f.mu_s)


def test_mui_fixed_i0_and_mu2() -> None:
    rng = np.random.default_rng(5)
    inum = np.geomspace(0.001, 0.005, 40)  # the linear regime only (I << I0): mu_2 and I0 trade off
    mu = mu_of_i(inum, 0.38, 0.64, 0.279) + rng.normal(0, 0.0002, inum.size)
    free = fit_mui(inum, mu)
    assert {"mu_2", "I0"} <= set(free.unconstrained)
    f = fit_mui(inum, mu, fix_I0=0.279)
    assert f.fixed == ("I0",) and f.unconstrained == () and f.mu_2 == pytest.approx(0.64, abs=4 * f.mu_2_se)
    g = fit_mui(inum, mu, fix_I0=0.279, fix_mu_2=0.64)
    assert g.mu_s == pytest.approx(0.38, abs=0.005) and math.isnan(g.I0_se)
    with pytest.raises(ParameterError):
        fit_mui(inum, mu, mu_s_only=True, fix_I0=0.3)


def test_phi_i_is_bounded() -> None:
    inum = np.linspace(0.1, 0.3, 20)
    rising = 0.55 + 0.1 * inum  # phi rising with I: not a dilation, the bound holds phi_min = phi_max
    f = fit_phi_i(inum, rising)
    assert f.params["phi_min"] == pytest.approx(f.params["phi_max"]) and "phi_min" in f.unconstrained


def test_mui_cli_several_runs_together(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Two 'chutes' at different I ranges: each alone leaves mu_2 and I0 free, together they fix the law."""
    rng = np.random.default_rng(6)
    paths = []
    for k, (lo, hi) in enumerate(((0.001, 0.005), (0.3, 2.0))):
        inum = np.geomspace(lo, hi, 25)
        mu = mu_of_i(inum, 0.38, 0.64, 0.279) + rng.normal(0, 0.002, inum.size)
        p = tmp_path / f"run{k}.csv"
        p.write_text("I,mu\n" + "\n".join(f"{a:.17g},{b:.17g}" for a, b in zip(inum, mu, strict=True)) + "\n")
        paths.append(p)
    code, out, err = run(["fit", "mui", paths[0], "--json", "--no-plot"], capsys)
    assert code == 0, err
    assert {"mu_2", "I0"} <= set(json.loads(out)["unconstrained"])
    code, out, err = run(["fit", "mui", *paths, "--json", "--no-plot"], capsys)
    d = json.loads(out)
    assert code == 0 and d["unconstrained"] == [] and d["n"] == 50 and len(d["runs"]) == 2
    assert d["mu_s"] == pytest.approx(0.38, abs=0.01) and d["I0"] == pytest.approx(0.279, rel=0.1)
    code, out, err = run(["fit", "mui", paths[1], "--fix-i0", "0.279", "--json", "--no-plot"], capsys)
    d = json.loads(out)
    assert d["fixed"] == ["I0"] and d["mu_2"] == pytest.approx(0.64, abs=0.05)


# ------------------------------------------------------------------------------------------------ stationarity
def series(accel: float, n: int = 8, seed: int = 7) -> list[Snapshot]:
    """Synthetic series: 200 particles whose mean flow velocity is 1 + accel t plus noise (known drift)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        t = 0.1 * k
        v = np.zeros((200, 3))
        v[:, 0] = 1.0 + accel * t + rng.normal(0, 0.05, 200)
        v[:, 2] = rng.normal(0, 0.05, 200)
        pos = rng.uniform(0, 0.1, (200, 3))
        out.append(Snapshot.from_arrays(pos, 0.005, velocity=v, density=2500.0, time=t,
                                        bounds=[[0, 0, 0], [0.1, 0.1, 0.1]]))
    return out


def test_drift_check() -> None:
    steady, accel = Drift(), Drift()
    for s in series(0.0):
        steady.add(s)
    for s in series(0.5):
        accel.add(s)
    assert steady.check().stationary is True and steady.check().message() is None
    st = accel.check()
    assert st.stationary is False and "u_x" in st.drifting and "kinetic_energy" in st.drifting
    change, se, mean = st.drifts["u_x"]
    assert change == pytest.approx(0.5 * 0.7, abs=5 * se)  # the drift measured: a (t_last - t_first)
    msg = st.message()
    assert msg is not None and "not stationary" in msg and "--time-smooth" in msg and "\n" not in msg
    few = Drift()
    for s in series(0.5, n=3):
        few.add(s)
    assert few.check().stationary is None and few.check().metadata()["stationary"] == "untested"


def test_time_average_warns_when_not_stationary() -> None:
    from demcg import coarse_grain
    from demcg.meshes.uniform import UniformGrid

    grid = UniformGrid([0, 0, 0], [0.1, 0.1, 0.1], (4,), average=("x", "z"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        f = coarse_grain(series(0.5), grid, Gaussian(width=0.005))
    notes = [str(w.message) for w in caught if "not stationary" in str(w.message)]
    assert len(notes) == 1 and f.attrs["stationary"] == 0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        g = coarse_grain(series(0.0), grid, Gaussian(width=0.005))
    assert not [w for w in caught if "not stationary" in str(w.message)] and g.attrs["stationary"] == 1


# ------------------------------------------------------------------------------------ real solver runs
XCHUTE = Path(__file__).parents[1] / "fixtures" / "liggghts_xchute"


def test_real_x_depth_chute_profile_axis_and_drift(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A real LIGGGHTS run (tests/fixtures/liggghts_xchute, made with its in.xchute): depth along x, flow along +y,
    dumped while the flow accelerates. Defaults only: the profile goes along x, the time average is refused as
    not stationary (one warning), the Bagnold fit takes u_y over the frozen base."""
    out = tmp_path / "x.csv"
    code, so, err = run(["profile", XCHUTE / "post", "-w", "0.5d", "-t", "all", "-o", out], capsys)
    assert code == 0, err
    assert "axis x (against gravity, up = +x)" in so
    lines = [ln for ln in err.splitlines() if "not stationary" in ln]
    assert len(lines) == 1 and "kinetic_energy" in lines[0] and "--time-smooth" in lines[0]
    meta = out.read_text()
    assert "# stationary: 0" in meta and "# flow_axis: y" in meta and "# base_fixed_top: 0.01388" in meta
    code, so, err = run(["fit", "bagnold", out, "--json", "--no-plot"], capsys)
    d = json.loads(so)
    assert d["column"] == "u_y" and d["axis"] == "x" and d["base_source"] == "fixed particles"


def test_real_steady_chute_has_no_drift_warning(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The shared LIGGGHTS chute (steady over its 5 dumps): no warning; axis z from its gravity."""
    from shared_data import shared_root

    root = shared_root()
    case = None if root is None else root / "data" / "liggghts" / "chute" / "post"
    if case is None or not case.is_dir():
        pytest.skip("../shared (LIGGGHTS chute) not found")
    out = tmp_path / "z.csv"
    code, so, err = run(["profile", case, "-w", "1d", "-t", "all", "-o", out, "--fields", "rho,u"], capsys)
    assert code == 0, err
    assert "not stationary" not in err and "axis z" in so and "# stationary: 1" in out.read_text()
