"""``demcg demo`` end to end on the bundled demo chute (real OpenFOAM v1912 output)."""

import json

import numpy as np
import pyvista as pv

from demcg.analysis.profiles import read_profile
from demcg.cli import main
from demcg.demo import run_demo


def test_run_demo_writes_everything_and_fits_bagnold(tmp_path):
    res = run_demo(tmp_path / "out", progress=False)
    names = {p.name for p in res.files}
    for n in ("map.pvd", "map_time_average.vti", "profile_y.csv", "raw_particles_y.csv",
              "bagnold_fit.json", "bagnold.png", "maps.png"):
        assert n in names
    for p in res.files:
        assert p.exists() and p.stat().st_size > 0
    assert res.times == [4.25, 4.5, 4.75, 5.0]
    # the paper reports R^2 = 99 %; the issue asks >= 0.98 for the time-averaged coarse-grained profile
    assert res.fit is not None and res.fit.r2 >= 0.98
    assert res.raw_fit is not None and res.raw_fit.r2 >= 0.97
    # both curves describe the same flow: A agrees within 3 standard errors
    assert abs(res.fit.A - res.raw_fit.A) < 3 * np.hypot(res.fit.A_se, res.raw_fit.A_se)
    # the averaged VTK map carries the fields and the sign convention
    grid = pv.read(tmp_path / "out" / "map_time_average.vti")
    assert "rho" in grid.cell_data and "sigma" in grid.cell_data
    prof = read_profile(tmp_path / "out" / "profile_y.csv")
    assert prof.get("u_x_se") is not None or prof.se("u_x") is not None
    # the profile's mass lies within the grid except what the kernel spreads below y = 0 (< 0.5 %)
    assert res.mass_error < 5e-3


def test_demo_cli_json(tmp_path, capsys):
    rc = main(["demo", "-o", str(tmp_path / "d"), "--json", "--no-plots"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["bagnold_coarse_grained"]["r2"] >= 0.98
    assert (tmp_path / "d" / "profile_y.csv").exists()
