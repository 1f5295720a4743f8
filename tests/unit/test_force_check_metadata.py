"""The reader's force check (OpenFOAM: ``force_check*``, ``force_reconcile*``) reaches every output's metadata.

Real data: the hopper slices (hopper15 exact, hopper6 the same state written with 6 digits, whose check fails
and which the default ``reconcile="auto"`` reconciles). The fields of one snapshot carry that snapshot's check;
an average, a smoothing or a rheology average carries the worst check of the snapshots that went into it.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import demcg
from demcg.kernels import Gaussian
from demcg.meshes.uniform import UniformGrid
from demcg.readers.openfoam import read_time
from demcg.series import worst_force_check
from demcg.writers import csv as csvw
from demcg.writers import netcdf as ncw
from demcg.writers import vtk as vtkw
from openfoam_helpers import FIXTURES

H15 = FIXTURES / "hopper15"
H6 = FIXTURES / "hopper6"
GRID = UniformGrid([0.0, 0.0, 0.0], [0.3, 0.1, 0.0062], [6, 4, 1], average=("z",))


@pytest.fixture(scope="module")
def snaps() -> dict[str, demcg.Snapshot]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {"6": read_time(H6, 0.05), "15": read_time(H15, 0.05)}


def test_fields_csv_vtk_netcdf_carry_the_check(snaps: dict[str, demcg.Snapshot], tmp_path) -> None:  # type: ignore[no-untyped-def]
    m = snaps["6"].metadata
    assert m["force_check"].startswith("failed: the data are written with 6 significant digits")
    assert m["force_reconciled"] == "yes"
    f = demcg.coarse_grain(snaps["6"], GRID, Gaussian(0.006), fields=["sigma_c"])
    for k in ("force_check", "force_check_force", "force_check_torque", "force_check_precision",
              "force_reconciled", "force_reconcile_mode", "force_reconcile_force_change_max",
              "force_reconcile_residual_force", "force_reconcile_undetermined_at_least"):
        assert f.attrs[k] == m[k], k
    _, meta = csvw.read_csv(csvw.write_fields(f, tmp_path / "f.csv"))
    assert meta["force_check"] == m["force_check"] and meta["force_reconciled"] == "yes"
    assert float(meta["force_check_force"]) == pytest.approx(m["force_check_force"], rel=1e-12)
    assert float(meta["force_reconcile_force_change_max"]) == pytest.approx(m["force_reconcile_force_change_max"])
    import pyvista as pv

    ds = pv.read(vtkw.write_fields(f, tmp_path / "f.vti"))
    assert str(ds.field_data["force_check"][0]) == m["force_check"]
    assert float(ds.field_data["force_check_force"][0]) == pytest.approx(m["force_check_force"], rel=1e-12)
    assert str(ds.field_data["force_reconciled"][0]) == "yes"
    import xarray as xr

    with xr.open_dataset(ncw.write_series([f], tmp_path / "f.nc")) as nc:
        assert nc.attrs["force_check"] == m["force_check"]
        assert float(nc.attrs["force_check_force"]) == pytest.approx(m["force_check_force"], rel=1e-12)
    f15 = demcg.coarse_grain(snaps["15"], GRID, Gaussian(0.006), fields=["sigma_c"])
    assert f15.attrs["force_check"] == "passed" and f15.attrs["force_reconciled"] == "no"
    assert f15.attrs["force_check_force"] <= 1e-8 and "force_reconcile_iterations" not in f15.attrs


def test_average_and_smoothing_carry_the_worst_check(snaps: dict[str, demcg.Snapshot]) -> None:
    from dataclasses import replace

    s15, s6 = snaps["15"], replace(snaps["6"], time=snaps["15"].time + 0.01)
    avg = demcg.coarse_grain([s15, s6], GRID, Gaussian(0.006), fields=["sigma_c"])
    assert avg.attrs["force_check"] == s6.metadata["force_check"]  # the failure wins
    assert avg.attrs["force_check_force"] == s6.metadata["force_check_force"]  # the largest error
    assert avg.attrs["force_reconciled"] == "no | yes"
    assert avg.attrs["force_reconcile_force_change_max"] == s6.metadata["force_reconcile_force_change_max"]
    from demcg.analysis.rheology import coarse_grain_rheology

    rh = coarse_grain_rheology([s15, s6], GRID, Gaussian(0.006, cutoff=5.0))
    assert rh.attrs["force_check"] == s6.metadata["force_check"] and rh.attrs["force_reconciled"] == "no | yes"
    late = replace(s15, time=s6.time + 1.0)  # far from the first output's window
    outs = list(demcg.time_smooth([s15, s6, late], GRID, Gaussian(0.006), width=0.01, times=[s15.time, late.time],
                                  fields=["sigma_c"]))
    assert outs[0].attrs["force_check"].startswith("failed") and outs[0].attrs["force_reconciled"] == "no | yes"
    assert outs[1].attrs["force_check"] == "passed" and outs[1].attrs["force_reconciled"] == "no"
    assert np.isclose(outs[1].attrs["force_check_force"], s15.metadata["force_check_force"])


def test_worst_force_check_rules() -> None:
    a = {"source": "a", "force_check": "passed", "force_check_force": 1e-10, "force_check_precision": 15}
    b = {"source": "b", "force_check": "failed: x", "force_check_force": 0.1, "force_check_precision": 6,
         "force_reconciled": "yes"}
    w = worst_force_check(a, b)
    assert w == {"source": "a", "force_check": "failed: x", "force_check_force": 0.1, "force_check_precision": 6,
                 "force_reconciled": "yes"}
    assert worst_force_check(b, a)["force_check"] == "failed: x"
