"""CLI ``demcg fields`` / ``demcg profile``: synthetic snapshots via a monkeypatched reader, and the bundled
real OpenFOAM demo case (src/demcg/data/demo_chute)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import pyvista as pv

import demcg
import demcg.readers
from demcg.cli import main

DEMO = Path(demcg.__file__).parent / "data" / "demo_chute"
BOUNDS = [[0.0, 0.0, 0.0], [0.04, 0.1, 0.02]]


def synthetic(k: int) -> demcg.Snapshot:
    """Synthetic snapshot k: particle 0 at (0.01, 0.015, 0.005) moving (k+1, 0, 0) m/s, particle 1 at rest
    at (0.03, 0.085, 0.015); masses 2 and 1 kg, d = 4 mm."""
    return demcg.Snapshot.from_arrays([[0.01, 0.015, 0.005], [0.03, 0.085, 0.015]], 0.004, mass=[2.0, 1.0],
                                      velocity=[[k + 1.0, 0, 0], [0, 0, 0]], bounds=BOUNDS, time=1.0 + k)


@pytest.fixture
def fake_reader(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    calls: list[Any] = []

    def read_series(path: Any, times: Any = "all", **kw: Any) -> Iterator[demcg.Snapshot]:
        calls.append((path, times))
        ks = [0, 1, 2] if times == "all" else [2] if times == "latest" else [int(float(t)) - 1
                                                                             for t in str(times).split(",")]
        for k in ks:
            yield synthetic(k)

    monkeypatch.setattr(demcg.readers, "read_series", read_series)
    return calls


def run(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


def test_fields_one_vtk_per_time_and_pvd(tmp_path: Path, fake_reader: list[Any],
                                         capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    rc, stdout, err = run(["fields", "case", "--kernel", "heaviside", "--grid", "4x5x2", "--times", "all",
                           "-o", out], capsys)
    assert rc == 0, err
    assert fake_reader == [(Path("case"), "all")]
    files = sorted(p.name for p in out.iterdir())
    assert files == ["fields.pvd", "fields_1.vti", "fields_2.vti", "fields_3.vti"]
    ds = pv.read(out / "fields_2.vti")
    V = 0.01 * 0.02 * 0.01  # cell of the 4x5x2 grid on the domain bounds (the default)
    k = int(ds.find_containing_cell([0.01, 0.015, 0.005]))
    assert ds.cell_data["rho"][k] == pytest.approx(2.0 / V, rel=1e-12)
    np.testing.assert_allclose(ds.cell_data["u"][k], [2.0, 0, 0], rtol=1e-12)
    k1 = int(ds.find_containing_cell([0.03, 0.085, 0.015]))
    assert ds.cell_data["rho"][k1] == pytest.approx(1.0 / V, rel=1e-12)
    assert float(ds.cell_data["rho"].sum()) == pytest.approx(3.0 / V, rel=1e-12)  # nothing else anywhere
    assert str(ds.field_data["sign"][0]) == "tension-positive (Cauchy)"
    reader = pv.get_reader(str(out / "fields.pvd"))
    assert list(reader.time_values) == [1.0, 2.0, 3.0]


def test_fields_time_average_compression_and_width_in_diameters(
        tmp_path: Path, fake_reader: list[Any], capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = run(["fields", "case", "--kernel", "gaussian", "--width", "1.5d", "--grid", "4x1x1",
                      "--average", "y,z", "--times", "1,2,3", "--time-average", "--sign", "compression",
                      "-o", tmp_path, "-q"], capsys)
    assert rc == 0, err
    ds = pv.read(tmp_path / "fields_mean.vti")
    assert float(ds.field_data["width"][0]) == pytest.approx(1.5 * 0.004)
    assert str(ds.field_data["sign"][0]) == "compression-positive (MercuryCG)"
    assert int(ds.field_data["n_snapshots"][0]) == 3
    assert "u_se" in ds.cell_data.keys() and "sigma_se" in ds.cell_data.keys()
    # a time-averaged x-profile of particle 0 (velocity 1, 2, 3 m/s): u_se = std([1,2,3])/sqrt(3) where
    # only particle 0 contributes
    from demcg.kernels import Gaussian
    from demcg.meshes.uniform import UniformGrid

    grid = UniformGrid(BOUNDS[0], BOUNDS[1], (4,), average=("y", "z"))
    ref = demcg_coarse_grain([synthetic(k) for k in range(3)], grid, Gaussian(width=0.006), sign="compression")
    np.testing.assert_allclose(ds.cell_data["u_se"], ref.se["u"], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ds.cell_data["sigma_k"][:, 0], ref["sigma_k"][:, 0, 0], rtol=1e-12, atol=1e-9)
    assert np.all(ref["sigma_k"][:, 0, 0] >= -1e-9)  # compression-positive kinetic stress


def demcg_coarse_grain(*args: Any, **kw: Any) -> Any:
    from demcg.api import coarse_grain

    return coarse_grain(*args, **kw)


def test_profile_csv_with_standard_errors(tmp_path: Path, fake_reader: list[Any],
                                          capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "profile.csv"
    rc, _, err = run(["profile", "case", "--axis", "y", "--bins", "5", "--kernel", "heaviside", "--range", "0", "0.1",
                      "--times", "all", "-o", path], capsys)
    assert rc == 0, err
    df = pd.read_csv(path, comment="#")
    assert list(df.columns[:3]) == ["y", "rho", "phi"] and len(df) == 5
    np.testing.assert_allclose(df["y"], [0.01, 0.03, 0.05, 0.07, 0.09])
    V = 0.04 * 0.02 * 0.02
    np.testing.assert_allclose(df["rho"], [2.0 / V, 0, 0, 0, 1.0 / V], rtol=1e-12)
    np.testing.assert_allclose(df["u_x"], [2.0, 0, 0, 0, 0], rtol=1e-12)  # <momentum>/<rho>
    np.testing.assert_allclose(df["u_x_se"], [np.std([1, 2, 3], ddof=1) / np.sqrt(3), 0, 0, 0, 0], rtol=1e-12)
    assert "# sign: tension-positive (Cauchy)" in path.read_text()
    # --no-se: the same averaged profile, no standard-error columns
    rc, _, err = run(["profile", "case", "--axis", "y", "--bins", "5", "--kernel", "heaviside",
                      "--times", "all", "--no-se", "-o", path], capsys)
    assert rc == 0, err
    df2 = pd.read_csv(path, comment="#")
    assert not any(c.endswith("_se") for c in df2.columns)
    np.testing.assert_array_equal(df2["u_x"], df["u_x"])
    # one time: a plain profile without _se columns, --range restricts the axis
    rc, _, err = run(["profile", "case", "--axis", "x", "--bins", "2", "--range", "0", "0.02",
                      "--kernel", "heaviside", "--times", "latest", "-o", path], capsys)
    assert rc == 0, err
    df = pd.read_csv(path, comment="#")
    assert not any(c.endswith("_se") for c in df.columns)
    np.testing.assert_allclose(df["x"], [0.005, 0.015])
    np.testing.assert_allclose(df["rho"], [0, 2.0 / (0.01 * 0.1 * 0.02)], rtol=1e-12)


@pytest.mark.parametrize(("args", "message"), [
    (["fields", "c", "--width", "0", "--grid", "2x2x2"], "--width must be positive"),
    (["fields", "c", "--width", "-1", "--grid", "2x2x2"], "--width must be positive"),
    (["fields", "c", "--width", "abc", "--grid", "2x2x2"], "--width must be a length"),
    (["fields", "c", "--width", "0.01", "--grid", "0x2x2"], "--grid is empty"),
    (["fields", "c", "--width", "0.01", "--grid", "2x2"], "three cell counts"),
    (["fields", "c", "--width", "0.01"], "exactly one of --grid"),
    (["fields", "c", "--width", "0.01", "--grid", "2x2x2", "--average", "w"], "bad axis name"),
    (["fields", "c", "--kernel", "box", "--width", "0.01", "--grid", "2x2x2"], "unknown kernel"),
    (["fields", "c", "--kernel", "lucy", "--grid", "2x2x2"], "needs --width"),
    (["fields", "c", "--width", "0.01", "--grid", "2x2x2", "--sign", "up"], "sign must be"),
    (["fields", "c", "--width", "0.01", "--grid", "2x2x2", "--mode", "node"], "--mode must be"),
    (["fields", "c", "--width", "0.01", "--grid", "2x2x2", "--lower", "0,0"], "--lower must be three"),
    (["fields", "c", "--width", "0.01", "--grid", "2x2x2", "--lower", "1,1,1", "--upper", "0,0,0"], "grid is empty"),
    (["profile", "c", "--axis", "w", "--width", "0.01"], "bad axis name"),
    (["profile", "c", "--bins", "0", "--width", "0.01"], "--bins must be"),
    (["profile", "c", "--range", "0.5", "0.1", "--width", "0.01"], "--range must be"),
    (["profile", "c", "--width", "0.01", "--fields", "rho,pressure"], "unknown field"),
])
def test_bad_options_are_one_line_errors(args: list[str], message: str, tmp_path: Path, fake_reader: list[Any],
                                         capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = run([*args, "-o", tmp_path / "o"], capsys)
    assert rc == 2
    assert err.startswith("error: ") and message in err and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- the bundled real demo case
@pytest.mark.skipif(not (DEMO / "5").is_dir(), reason="demo_chute not bundled")
def test_demo_chute_profile_matches_the_api(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from demcg.api import coarse_grain
    from demcg.kernels import Heaviside
    from demcg.meshes.uniform import UniformGrid

    path = tmp_path / "chute.csv"
    snaps = list(demcg.read_series(DEMO, "4.75,5"))
    s = snaps[-1]
    rc, _, err = run(["profile", DEMO, "--axis", "y", "--bins", "10", "--kernel", "heaviside", "--range",
                      str(s.lower[1]), str(s.upper[1]), "--times", "4.75,5", "-o", path, "-q"], capsys)
    assert rc == 0, err
    df = pd.read_csv(path, comment="#")
    grid = UniformGrid(s.lower, s.upper, (10,), average=("x", "z"))
    ref = coarse_grain(snaps, grid, Heaviside())
    np.testing.assert_allclose(df["p"], ref["p"], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(df["p_se"], ref.se["p"], rtol=1e-12, atol=1e-9)
    # mass conservation of cell binning: sum rho V = total particle mass (mean of the two times)
    mass = np.mean([sn.particles.mass.sum() for sn in snaps])
    vol = np.prod(s.upper - s.lower) / 10
    assert float((df["rho"] * vol).sum()) == pytest.approx(mass, rel=1e-12)
    # a dense chute under gravity: contact pressure positive at the base, decreasing upwards
    assert df["p"].iloc[0] > 0 and df["p"].iloc[0] > df["p"].iloc[3] and df["phi"].iloc[0] > 0.3


@pytest.mark.skipif(not (DEMO / "5").is_dir(), reason="demo_chute not bundled")
def test_demo_chute_fields_latest(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = run(["fields", DEMO, "--kernel", "gaussian", "--width", "0.0025", "--grid", "5x10x1",
                      "--average", "z", "--times", "latest", "-o", tmp_path, "-q"], capsys)
    assert rc == 0, err
    (vti,) = tmp_path.glob("*.vti")
    ds = pv.read(vti)
    assert ds.n_cells == 50 and np.all(np.isfinite(ds.cell_data["sigma"]))
    assert float(ds.cell_data["phi"].max()) > 0.3


def test_fields_on_a_vtk_mesh_file(tmp_path: Path, fake_reader: list[Any],
                                   capsys: pytest.CaptureFixture[str]) -> None:
    # a synthetic unstructured mesh: the 4x5x2 boxes of the domain as hexahedra
    img = pv.ImageData(dimensions=(5, 6, 3), spacing=(0.01, 0.02, 0.01), origin=(0, 0, 0))
    img.cast_to_unstructured_grid().save(tmp_path / "mesh.vtu")
    rc, _, err = run(["fields", "case", "--kernel", "heaviside", "--mesh", tmp_path / "mesh.vtu",
                      "--times", "latest", "-o", tmp_path / "out", "-q"], capsys)
    assert rc == 0, err
    ds = pv.read(tmp_path / "out" / "fields_3.vtu")
    k = int(ds.find_containing_cell([0.01, 0.015, 0.005]))
    V = 0.01 * 0.02 * 0.01
    assert ds.cell_data["rho"][k] == pytest.approx(2.0 / V, rel=1e-9)
    np.testing.assert_allclose(ds.cell_data["u"][k], [3.0, 0, 0], rtol=1e-12)
    rc, _, err = run(["fields", "case", "--kernel", "heaviside", "--mesh", tmp_path / "missing.vtu", "-o", tmp_path / "o2"], capsys)
    assert rc == 2 and "missing.vtu: no such mesh file" in err and err.count("\n") == 1
    assert len(fake_reader) == 1  # the mesh file is checked before the case is read


@pytest.mark.skipif(not (DEMO / "5").is_dir(), reason="demo_chute not bundled")
def test_demo_chute_on_its_openfoam_mesh(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = run(["fields", DEMO, "--kernel", "heaviside", "--openfoam-mesh", "--times", "latest",
                      "-o", tmp_path, "-q"], capsys)
    assert rc == 0, err
    ds = pv.read(next(tmp_path.glob("*.vtu")))
    s = demcg.read(DEMO, "latest")
    # cell binning conserves mass: sum rho V over the case's cells = total particle mass
    total = float((ds.cell_data["rho"] * ds.cell_data["cell_volume"]).sum())
    assert total == pytest.approx(float(s.particles.mass.sum()), rel=1e-9)


def test_fields_netcdf_output_is_the_time_average(tmp_path: Path, fake_reader: list[Any],
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    import xarray as xr

    path = tmp_path / "f.nc"
    rc, _, err = run(["fields", "case", "--kernel", "heaviside", "--grid", "1x5x1", "--average", "x,z",
                      "--times", "all", "-o", path, "-q"], capsys)
    assert rc == 0, err
    with xr.open_dataset(path) as ds:
        assert ds["u"].dims == ("y", "i") and int(ds.attrs["n_snapshots"]) == 3
        np.testing.assert_allclose(ds["u"].values[0], [2.0, 0, 0], rtol=1e-12)
        np.testing.assert_allclose(ds["u_se"].values[0], [np.std([1, 2, 3], ddof=1) / np.sqrt(3), 0, 0],
                                   rtol=1e-12)
        assert ds["sigma"].attrs["units"] == "Pa" and ds.attrs["sign"] == "tension-positive (Cauchy)"
