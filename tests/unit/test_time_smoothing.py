"""Gaussian smoothing in time (MercuryCG's -timesmooth): synthetic snapshots whose answer is known by hand,
the streaming smoother on its own, and the bundled real OpenFOAM demo case against per-snapshot fields."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv
from test_fields import BoxMesh

import demcg
from demcg.cli import main
from demcg.engine.sums import Sums
from demcg.errors import ParameterError
from demcg.series.averaging import TimeSmoother
from demcg.writers.csv import read_csv

DEMO = Path(demcg.__file__).parent / "data" / "demo_chute"
V = 0.1 * 0.1 * 0.1 / 2  # volume of one of the two boxes [m^3]
DT = 0.5  # snapshot interval [s]


def mesh() -> BoxMesh:
    return BoxMesh([0, 0, 0], [0.1, 0.1, 0.1], (2, 1, 1))


def mass(t: float) -> tuple[float, float]:
    return 1.0 + t * t, 2.0 + 0.5 * t


def velocity(t: float) -> list[list[float]]:
    return [[1.0 + t, 0.0, 0.0], [-1.0, 0.5 * t, 2.0]]


def snapshot(k: int) -> demcg.Snapshot:
    """Snapshot k at t = 0.5 k: two particles in box 0 with time-dependent masses and velocities."""
    t = DT * k
    return demcg.Snapshot.from_arrays([[0.02, 0.05, 0.05], [0.03, 0.05, 0.05]], 0.01, mass=list(mass(t)),
                                      velocity=velocity(t), bounds=[[0, 0, 0], [0.1, 0.1, 0.1]], time=t)


def weights(t_out: float, width: float, n: int) -> dict[int, float]:
    """Normalised Gaussian weights of snapshots 0..n-1 within 3 widths of t_out, by the definition."""
    w = {k: math.exp(-((DT * k - t_out) ** 2) / (2 * width**2)) for k in range(n)
         if abs(DT * k - t_out) <= 3 * width}
    total = sum(w.values())
    return {k: v / total for k, v in w.items()}


def test_density_and_velocity_are_the_weighted_means_of_the_sums_by_hand() -> None:
    n, width = 9, 0.6
    out = list(demcg.time_smooth([snapshot(k) for k in range(n)], mesh(), None, width))
    assert [f.times[0] for f in out] == [DT * k for k in range(n)]
    for f in out:
        w = weights(f.times[0], width, n)
        m = {k: np.array(mass(DT * k)) for k in w}
        v = {k: np.array(velocity(DT * k)) for k in w}
        rho = sum(wk * m[k].sum() for k, wk in w.items()) / V
        mom = sum(wk * (m[k][:, None] * v[k]).sum(0) for k, wk in w.items()) / V
        assert f["rho"][0] == pytest.approx(rho, rel=1e-13)
        assert f["rho"][1] == 0.0
        # the velocity is the smoothed momentum over the smoothed density, not a mean of velocities
        np.testing.assert_allclose(f["u"][0], mom / rho, rtol=1e-13)
        assert f.n_snapshots == len(w)
        assert f.metadata["smoothing_times"] == [DT * k for k in w]
        np.testing.assert_allclose(f.metadata["smoothing_weights"], list(w.values()), rtol=1e-14)
        assert f.attrs["smoothing_width"] == width and f.attrs["times"] == [f.times[0]]


def test_a_quantity_linear_in_time_is_reproduced_where_the_window_is_symmetric() -> None:
    """Symmetric weights about t average a linear function to its value at t (analytic)."""
    n, width = 21, 0.5

    def snap(k: int) -> demcg.Snapshot:
        t = DT * k
        return demcg.Snapshot.from_arrays([[0.02, 0.05, 0.05]], 0.01, mass=[3.0 + 2.0 * t],
                                          bounds=[[0, 0, 0], [0.1, 0.1, 0.1]], time=t)

    out = {f.times[0]: f for f in demcg.time_smooth([snap(k) for k in range(n)], mesh(), None, width)}
    reach = 3 * width
    interior = [t for t in out if t - reach >= 0 and t + reach <= DT * (n - 1)]
    assert len(interior) == n - 2 * 3
    for t in interior:
        assert out[t]["rho"][0] == pytest.approx((3.0 + 2.0 * t) / V, rel=1e-14)
    # at the ends the window is one-sided: pulled towards the interior, not towards zero
    assert (3.0 + 2.0 * 0.0) / V < out[0.0]["rho"][0] < (3.0 + 2.0 * reach) / V


def test_a_narrow_width_gives_each_snapshot_unchanged() -> None:
    snaps = [snapshot(k) for k in range(4)]
    out = list(demcg.time_smooth(snaps, mesh(), None, 1e-6))
    for f, s in zip(out, snaps, strict=True):
        g = demcg.coarse_grain(s, mesh(), None)
        assert f.n_snapshots == 1
        for name in ("rho", "u", "sigma_k", "T"):
            np.testing.assert_array_equal(f[name], g[name])


def _sums(value: float, n_cells: int = 3) -> Sums:
    s = Sums.zeros(n_cells)
    s.mass[:] = value
    s.momentum[:, 0] = 2 * value
    return s


def test_the_smoother_streams_with_a_bounded_number_of_accumulators() -> None:
    sm = TimeSmoother(3, width=1.0, every=1.0)
    got: list[float] = []
    most = 0
    for k in range(200):
        for o in sm.add(_sums(5.0), float(k)):
            got.append(o.time)
            # an output is handed back as soon as no later snapshot can reach it
            assert o.time + 3.0 < k
            np.testing.assert_allclose(o.sums.mass, 5.0, rtol=1e-15)
        most = max(most, sm.n_open)
    got += [o.time for o in sm.finish()]
    assert got == [float(k) for k in range(200)]
    assert most <= 2 * 3 + 2


def test_gaps_skip_output_times_and_bad_input_is_refused() -> None:
    sm = TimeSmoother(3, width=0.1, times=[0.0, 0.5, 1.0, 1.5, 2.0, 9.0])
    outs = []
    for t in (0.0, 0.05, 1.5, 2.0):
        outs += sm.add(_sums(t), t)
    outs += sm.finish()
    assert [o.time for o in outs] == [0.0, 1.5, 2.0]
    assert sm.skipped == [0.5, 1.0, 9.0]
    w0 = math.exp(-0.5 * (0.05 / 0.1) ** 2)
    np.testing.assert_allclose(outs[0].sums.mass, 0.05 * w0 / (1 + w0), rtol=1e-14)
    with pytest.raises(ParameterError, match="time order"):
        sm2 = TimeSmoother(3, width=1.0, every=1.0)
        sm2.add(_sums(1.0), 2.0)
        sm2.add(_sums(1.0), 1.0)
    for kw in ({"width": 0.0, "every": 1.0}, {"width": 1.0}, {"width": 1.0, "every": 1.0, "times": [1.0]},
               {"width": 1.0, "times": [2.0, 1.0]}, {"width": 1.0, "every": -1.0}):
        with pytest.raises(ParameterError):
            TimeSmoother(3, **kw)  # type: ignore[arg-type]

    def lazy() -> Iterator[demcg.Snapshot]:
        yield snapshot(0)

    with pytest.raises(ParameterError, match="output times"):
        demcg.time_smooth(lazy(), mesh(), None, 1.0)
    with pytest.raises(ParameterError, match="iterable of Snapshots"):
        demcg.time_smooth(snapshot(0), mesh(), None, 1.0)  # type: ignore[arg-type]


def test_demo_case_equals_the_weighted_mean_of_per_snapshot_sums() -> None:
    """Real OpenFOAM output (the bundled demo chute): the smoothed sums against the per-snapshot sums."""
    first = demcg.read(DEMO, time="latest")
    grid = demcg.UniformGrid(first.lower, first.upper, (1, 30, 1), average=("x", "z"))
    kern = demcg.Gaussian(0.004)
    per = {s.time: demcg.coarse_grain(s, grid, kern).sums for s in demcg.read_series(DEMO, "all")}
    assert len(per) >= 3
    step = float(np.diff(sorted(per)).min())
    out = list(demcg.time_smooth(demcg.read_series(DEMO, "all"), grid, kern, width=step, every=step))
    assert len(out) == len(per)
    for f in out:
        ref = {name: sum(w * per[t].as_dict()[name] for t, w in zip(f.metadata["smoothing_times"],
                                                                    f.metadata["smoothing_weights"], strict=True))
               for name in ("mass", "momentum", "momentum_flux", "contact_stress", "wall_stress")}
        for name, r in ref.items():
            scale = np.abs(r).max()
            assert scale > 0
            assert np.abs(f.sums.as_dict()[name] - r).max() <= 1e-12 * scale, name
        assert f.metadata["format"] == "openfoam"


def test_cli_writes_one_vtk_file_per_smoothed_time(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ts"
    rc = main(["fields", str(DEMO), "--grid", "1x20x1", "--average", "x,z", "-w", "1d", "-t", "all",
               "--time-smooth", "0.3", "-o", str(out), "-q"])
    assert rc == 0
    times = demcg.list_times(DEMO)
    files = sorted(out.glob("fields_*.vti"))
    assert len(files) == len(times)
    ds = pv.read(files[-1])
    assert "gaussian, width 0.3 s" in str(ds.field_data["time_smoothing"][0])
    assert float(ds.field_data["smoothing_width"][0]) == 0.3
    assert float(ds.field_data["times"][0]) == pytest.approx(times[-1])
    assert (out / "fields.pvd").read_text().count("<DataSet") == len(times)
    capsys.readouterr()
    for extra in (["--time-average"], ["--resume"], ["--smooth-every", "-1"]):
        rc = main(["fields", str(DEMO), "--grid", "1x20x1", "--average", "x,z", "-w", "1d", "--time-smooth", "0.3",
                   "-o", str(tmp_path / "bad"), *extra])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and err.startswith("error: ") and len(err.splitlines()) == 1, (extra, err)
    assert not (tmp_path / "bad").exists()
    rc = main(["fields", str(DEMO), "--grid", "1x20x1", "-w", "1d", "--smooth-every", "0.1", "-o", str(tmp_path / "b")])
    assert rc == 2 and "--smooth-every needs --time-smooth" in capsys.readouterr().err


def test_cli_profile_writes_one_block_of_rows_per_smoothed_time(tmp_path: Path) -> None:
    import pandas as pd

    out = tmp_path / "smooth.csv"
    first = demcg.read(DEMO, time="latest")
    assert main(["profile", str(DEMO), "--axis", "y", "--bins", "12", "-w", "1d", "-t", "all", "--time-smooth", "0.3",
                 "--range", str(first.lower[1]), str(first.upper[1]),
                 "--smooth-every", "0.5", "-o", str(out), "-q"]) == 0
    table = pd.read_csv(out, comment="#")
    grid = demcg.UniformGrid(first.lower, first.upper, (1, 12, 1), average=("x", "z"))
    kern = demcg.Gaussian(float(first.particles.diameter.mean()))
    api = list(demcg.time_smooth(demcg.read_series(DEMO, "all"), grid, kern, 0.3, every=0.5))
    assert len(api) >= 2
    np.testing.assert_allclose(np.unique(table["time"]), [f.times[0] for f in api], rtol=1e-14)
    for f in api:
        rows = table[np.isclose(table["time"], f.times[0], rtol=1e-14)]
        assert len(rows) == 12
        np.testing.assert_allclose(rows["y"], grid.centers()[:, 1], rtol=1e-14)
        for col, name, k in (("rho", "rho", None), ("u_x", "u", 0), ("sigma_c_yy", "sigma_c", (1, 1))):
            ref = f[name] if k is None else f[name][(slice(None), *np.atleast_1d(k))]
            np.testing.assert_allclose(rows[col], ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max())
    meta = read_csv(out)[1]
    assert meta["times"].count(",") == len(api) - 1 and "width 0.3 s" in meta["time_smoothing"]


def test_cli_profile_plots_and_a_bad_plot_field_writes_nothing(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    from demcg.cli.fields import _plot_column

    args = ["profile", str(DEMO), "--axis", "y", "--bins", "30", "-w", "1d", "-t", "all", "-q"]
    assert main([*args, "-o", str(tmp_path / "a.csv"), "--plot", str(tmp_path / "a.png")]) == 0
    assert main([*args, "--time-smooth", "0.3", "-o", str(tmp_path / "s.csv"), "--plot", str(tmp_path / "s.png"),
                 "--plot-field", "p"]) == 0
    for name in ("a.png", "s.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    capsys.readouterr()
    assert main([*args, "-o", str(tmp_path / "b.csv"), "--plot", str(tmp_path / "b.png"), "--plot-field", "u_q"]) == 2
    err = capsys.readouterr().err
    assert "--plot-field 'u_q' is not a column" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "b.csv").exists() and not (tmp_path / "b.png").exists()
    # velocities are left blank (NaN) where there is no mass; densities are drawn as they are
    first = demcg.read(DEMO, time="latest")
    grid = demcg.UniformGrid(first.lower, first.upper, (1, 30, 1), average=("x", "z"))
    f = demcg.coarse_grain(first, grid, demcg.Gaussian(float(first.particles.diameter.mean())))
    empty = ~np.asarray(f["occupied"], bool)
    assert empty.any() and not empty.all()
    u = _plot_column(f, "u_x")[0]
    assert np.isnan(u[empty]).all() and np.array_equal(u[~empty], f["u"][~empty, 0])
    np.testing.assert_array_equal(_plot_column(f, "rho")[0], f["rho"])


def test_cli_fields_netcdf_has_a_time_dimension(tmp_path: Path) -> None:
    import xarray as xr

    out = tmp_path / "smooth.nc"
    assert main(["fields", str(DEMO), "--grid", "1x16x1", "--average", "x,z", "-w", "1d", "-t", "all",
                 "--time-smooth", "0.3", "-o", str(out), "-q"]) == 0
    first = demcg.read(DEMO, time="latest")
    grid = demcg.UniformGrid(first.lower, first.upper, (1, 16, 1), average=("x", "z"))
    kern = demcg.Gaussian(float(first.particles.diameter.mean()))
    api = list(demcg.time_smooth(demcg.read_series(DEMO, "all"), grid, kern, 0.3, times=demcg.list_times(DEMO)))
    with xr.open_dataset(out) as ds:
        assert ds.sizes["time"] == len(api) and ds.attrs["smoothing_width"] == 0.3
        np.testing.assert_allclose(ds["time"], [f.times[0] for f in api], rtol=1e-14)
        np.testing.assert_array_equal(ds["n_snapshots"], [f.n_snapshots for f in api])
        np.testing.assert_allclose(ds["smoothing_weights"].sum("snapshot", skipna=True), 1.0, rtol=1e-14)
        for k, f in enumerate(api):
            ref = f.to_xarray()
            for name in ("rho", "u", "sigma", "T"):
                np.testing.assert_allclose(ds[name].isel(time=k), ref[name], rtol=1e-13,
                                           atol=1e-13 * float(np.abs(ref[name]).max()))


def test_cli_profile_time_smooth_on_a_threads_cluster_equals_serial(tmp_path: Path) -> None:
    import pandas as pd

    args = ["profile", str(DEMO), "--axis", "y", "--bins", "24", "-w", "1d", "-t", "all", "--time-smooth", "0.3", "-q"]
    assert main([*args, "-o", str(tmp_path / "serial.csv")]) == 0
    assert main([*args, "--scheduler", "threads", "-o", str(tmp_path / "dask.csv")]) == 0
    a = pd.read_csv(tmp_path / "serial.csv", comment="#")
    b = pd.read_csv(tmp_path / "dask.csv", comment="#")
    assert list(a.columns) == list(b.columns) and len(a) == 24 * len(demcg.list_times(DEMO))
    for col in ("time", "y", "rho", "u_x", "sigma_c_yy", "p"):
        np.testing.assert_allclose(b[col], a[col], rtol=1e-12, atol=1e-12 * np.abs(a[col]).max())
