"""Every output says its units: CSV units line, VTK field data (one entry per array), netCDF/xarray attributes,
in the run's unit system (SI unless the reader recorded another: a LAMMPS ``units lj`` run, a dimensionless
MercuryDPM run)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import demcg
from demcg.errors import ParameterError
from demcg.fields.vocab import DIMENSIONS, UNITS, unit_label, units_of
from demcg.writers.csv import read_csv

DEMO = Path(demcg.__file__).parent / "data" / "demo_chute"


def _fields(system: str | None) -> demcg.Fields:
    snap = demcg.read(DEMO)
    grid = demcg.UniformGrid(snap.lower, snap.upper, (1, 5, 1), average=("x", "z"))
    f = demcg.coarse_grain(snap, grid, demcg.Heaviside())
    if system is not None:
        f.metadata["unit_system"] = system
    return f


def test_si_labels_are_demcg_s_names_and_the_dimensions_agree() -> None:
    assert set(DIMENSIONS) == set(UNITS)
    for name in UNITS:
        assert units_of(name) == UNITS[name]
        assert unit_label(DIMENSIONS[name], "si") == UNITS[name] or UNITS[name] in ("1", "1/m^3")
    assert units_of("p", "cgs") == "g cm^-1 s^-2"
    assert units_of("rho", "lj") == "M L^-3 (lj units)"
    assert units_of("coordination", "dimensionless") == "1"
    with pytest.raises(ParameterError, match="unknown unit system"):
        units_of("p", "imperial")


@pytest.mark.parametrize(("system", "rho", "length"), [(None, "kg/m^3", "m"), ("lj", "M L^-3 (lj units)",
                                                                              "L (lj units)")])
def test_every_output_kind_carries_its_units(tmp_path: Path, system: str | None, rho: str, length: str) -> None:
    import pyvista as pv
    import xarray as xr

    f = _fields(system)
    table, meta = read_csv(f.to_csv(tmp_path / "p.csv"))
    units = dict(item.split("=", 1) for item in meta["units"].split(", "))
    assert units["rho"] == rho and units["y"] == length and units["p"] == units_of("p", system or "si")
    ds = pv.read(f.to_vtk(tmp_path / "p.vti"))
    for name in f.output_names():
        assert str(np.asarray(ds.field_data[f"units_{name}"]).reshape(-1)[0]) == f.unit(name), name
    assert str(np.asarray(ds.field_data["units_rho"]).reshape(-1)[0]) == rho
    assert str(np.asarray(ds.field_data["unit_system"]).reshape(-1)[0]) == (system or "si")
    with xr.open_dataset(f.to_netcdf(tmp_path / "p.nc")) as nc:
        assert nc["rho"].attrs["units"] == rho
        assert nc.attrs["unit_system"] == (system or "si")
