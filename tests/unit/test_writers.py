"""Writers: VTK (.vti/.vtu/.pvd) and CSV read back, atomicity of every write (synthetic fields)."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import pyvista as pv
from test_fields import BoxMesh

import demcg
from demcg.api import coarse_grain
from demcg.errors import OutputError
from demcg.writers import csv as csv_writer
from demcg.writers.csv import read_csv
from demcg.writers.vtk import write_pvd


class UnstructuredBoxMesh(BoxMesh):
    """The same boxes, written as an unstructured grid (dims ("cell",))."""

    def __init__(self, *args: Any) -> None:
        super().__init__(*args, dims=("cell",))

    @property
    def shape(self) -> tuple[int, ...]:
        return (self.n_cells,)

    def coords(self) -> dict[str, Any]:
        c = self.centers()
        return {"cell": np.arange(self.n_cells), "xc": ("cell", c[:, 0])}

    def to_pyvista(self) -> Any:
        return super().to_pyvista().cast_to_unstructured_grid()


def grid_snapshot(time: float = 0.0, scale: float = 1.0) -> demcg.Snapshot:
    # particle 0 in box (1, 2, 0) of a 2x3x2 grid on [0,0.2]x[0,0.3]x[0,0.2]; a sheared contact in box (0,0,1)
    pos = [[0.15, 0.25, 0.05], [0.03, 0.03, 0.13], [0.03, 0.045, 0.13]]
    vel = [[1.0, -2.0, 3.0], [0, 0, 0], [0, 0, 0]]
    return demcg.Snapshot.from_arrays(pos, [0.01, 0.015, 0.015], mass=[1.0, 2.0, 2.0], velocity=vel,
                                      contact_i=[1], contact_j=[2], contact_force=[[scale * 2.0, scale * -5.0, 0]],
                                      contact_point=[[0.03, 0.0375, 0.13]], bounds=[[0, 0, 0], [0.2, 0.3, 0.2]],
                                      time=time)


def grid_mesh() -> BoxMesh:
    return BoxMesh([0, 0, 0], [0.2, 0.3, 0.2], (2, 3, 2))


def cell_at(ds: Any, point: list[float]) -> int:
    cid = int(ds.find_containing_cell(point))
    assert cid >= 0
    return cid


# ------------------------------------------------------------------------------------------- VTK
def test_vti_arrays_values_and_tensor_order(tmp_path: Path) -> None:
    mesh = grid_mesh()
    f = coarse_grain(grid_snapshot(), mesh, None)
    path = f.to_vtk(tmp_path / "out")
    assert path.suffix == ".vti" and path.is_file()
    ds = pv.read(path)
    assert isinstance(ds, pv.ImageData)
    V = 0.1 * 0.1 * 0.1
    # particle 0's box: VTK's x-fastest cell order differs from the mesh's C order; values must follow
    k = cell_at(ds, [0.15, 0.25, 0.05])
    flat = int(mesh.cell_of(np.array([0.15, 0.25, 0.05]))[0])
    assert k != flat  # the two orders really differ at this cell
    assert ds.cell_data["rho"][k] == pytest.approx(1.0 / V, rel=1e-14)
    np.testing.assert_allclose(ds.cell_data["u"][k], [1.0, -2.0, 3.0], rtol=1e-14)
    assert ds.cell_data["occupied"][k] == 1
    # the contact's box: sigma_c = -f (x) b / V, b = x1 - x2 = (0, -0.015, 0); 9 components row-major
    j = cell_at(ds, [0.03, 0.0375, 0.13])
    b = np.array([0.0, -0.015, 0.0])
    fc = np.array([2.0, -5.0, 0.0])
    sig_c = -np.outer(fc, b) / V
    assert ds.cell_data["sigma_c"].shape == (12, 9)
    np.testing.assert_allclose(ds.cell_data["sigma_c"][j], sig_c.reshape(9), rtol=1e-13)
    assert sig_c[0, 1] != sig_c[1, 0]  # non-symmetric: the row-major order is tested
    # symmetric tensors: 6 components in VTK's order XX, YY, ZZ, XY, YZ, XZ
    fab = np.asarray(f.grid("fabric")[0, 0, 1])  # box (0, 0, 1): both contact particles
    sym = ds.cell_data["fabric"]
    assert sym.shape == (12, 6)
    np.testing.assert_allclose(sym[j], [fab[0, 0], fab[1, 1], fab[2, 2], fab[0, 1], fab[1, 2], fab[0, 2]])
    assert sym[j][1] == pytest.approx(1.0)  # yy: the normal is along y
    arr = ds.GetCellData().GetArray("fabric")
    assert [arr.GetComponentName(i) for i in range(6)] == ["XX", "YY", "ZZ", "XY", "YZ", "XZ"]
    assert ds.GetCellData().GetArray("sigma_c").GetComponentName(1) == "XY"
    assert ds.cell_data["p"][j] == pytest.approx(-np.trace(sig_c) / 3, rel=1e-13)
    assert ds.cell_data["cell_volume"][j] == pytest.approx(V)
    # metadata in field data
    assert str(ds.field_data["sign"][0]) == "tension-positive (Cauchy)"
    assert int(ds.field_data["n_snapshots"][0]) == 1


def test_vtu_for_unstructured_and_time_averaged_se(tmp_path: Path) -> None:
    mesh = UnstructuredBoxMesh([0, 0, 0], [0.2, 0.3, 0.2], (2, 3, 2))
    f = coarse_grain([grid_snapshot(0.0, 1.0), grid_snapshot(1.0, 3.0)], mesh, None, sign="compression")
    path = f.to_vtk(tmp_path / "avg")
    assert path.suffix == ".vtu"
    ds = pv.read(path)
    j = cell_at(ds, [0.03, 0.0375, 0.13])
    V = 1e-3
    sig_c = +np.outer([2.0, -5.0, 0.0], [0.0, -0.015, 0.0]) / V * 2.0  # compression sign, mean scale 2
    np.testing.assert_allclose(ds.cell_data["sigma_c"][j], sig_c.reshape(9), rtol=1e-13)
    se = np.abs(sig_c) / 2.0  # values s and 3s: std(ddof=1)/sqrt(2) = s
    np.testing.assert_allclose(ds.cell_data["sigma_c_se"][j], se.reshape(9), rtol=1e-13, atol=1e-9)
    assert str(ds.field_data["sign"][0]) == "compression-positive (MercuryCG)"
    np.testing.assert_allclose(ds.field_data["times"], [0.0, 1.0])


def test_pvd_collection(tmp_path: Path) -> None:
    mesh = grid_mesh()
    paths = [coarse_grain(grid_snapshot(t), mesh, None).to_vtk(tmp_path / "series" / f"f_{t:g}.vti")
             for t in (0.5, 1.0)]
    pvd = write_pvd(paths, [0.5, 1.0], tmp_path / "series" / "fields.pvd")
    root = ET.parse(pvd).getroot()
    entries = root.findall("./Collection/DataSet")
    assert [(e.get("timestep"), e.get("file")) for e in entries] == [("0.5", "f_0.5.vti"), ("1.0", "f_1.vti")]
    reader = pv.get_reader(str(pvd))
    assert list(reader.time_values) == [0.5, 1.0]


def test_wrong_vtk_suffix_is_a_clear_error(tmp_path: Path) -> None:
    f = coarse_grain(grid_snapshot(), grid_mesh(), None)
    with pytest.raises(demcg.ParameterError, match=".vti"):
        f.to_vtk(tmp_path / "x.vtp")
    assert f.to_vtk(tmp_path / "x.vtu").suffix == ".vtu"  # an ImageData can be cast to .vtu


# ------------------------------------------------------------------------------------------- CSV
def profile_mesh() -> BoxMesh:
    return BoxMesh([0, 0, 0], [0.2, 0.3, 0.2], (1, 3, 1), dims=("y",))


def test_csv_profile_round_trip_with_pandas_and_numpy(tmp_path: Path) -> None:
    f = coarse_grain([grid_snapshot(0.0, 1.0), grid_snapshot(1.0, 2.0), grid_snapshot(2.0, 4.0)],
                     profile_mesh(), None)
    path = f.to_csv(tmp_path / "profile.csv")
    text = path.read_text().splitlines()
    assert "# sign: tension-positive (Cauchy)" in text
    df = pd.read_csv(path, comment="#")
    cols = list(df.columns)
    assert cols[:6] == ["y", "rho", "phi", "n", "d_mean", "momentum_x"]
    assert cols.index("u_x") < cols.index("sigma_k_xx") < cols.index("p") < cols.index("tau") < cols.index("T")
    assert [c for c in cols if c.startswith("sigma_k_") and not c.endswith("_se")] == [
        "sigma_k_xx", "sigma_k_xy", "sigma_k_xz", "sigma_k_yy", "sigma_k_yz", "sigma_k_zz"]
    assert len([c for c in cols if c.startswith("sigma_c_") and not c.endswith("_se")]) == 9
    assert "sigma_c_xy_se" in cols and "p_se" in cols and "occupied_se" not in cols
    assert len(df) == 3
    np.testing.assert_allclose(df["y"], [0.05, 0.15, 0.25])
    np.testing.assert_allclose(df["rho"], f["rho"], rtol=1e-14)
    np.testing.assert_allclose(df["sigma_c_xy"], f["sigma_c"][:, 0, 1], rtol=1e-14)
    np.testing.assert_allclose(df["sigma_c_yx"], f["sigma_c"][:, 1, 0], rtol=1e-14)
    np.testing.assert_allclose(df["sigma_c_xy_se"], f.se["sigma_c"][:, 0, 1], rtol=1e-14)
    np.testing.assert_allclose(df["u_z"], f["u"][:, 2], rtol=1e-14)
    np.testing.assert_allclose(df["p"], f["p"], rtol=1e-14)
    assert df["p_se"].iloc[0] > 0
    # numpy: skip the comment lines named in '# header_lines:'
    k = int(text[0].split(":")[1])
    arr = np.genfromtxt(path, delimiter=",", names=True, skip_header=k)
    np.testing.assert_allclose(arr["T"], f["T"], rtol=1e-14)
    cols2, meta = read_csv(path)
    np.testing.assert_allclose(cols2["tau"], f["tau"], rtol=1e-14)
    assert meta["sign"] == "tension-positive (Cauchy)" and meta["n_snapshots"] == "3"


def test_csv_any_mesh_has_xyz_columns(tmp_path: Path) -> None:
    mesh = grid_mesh()
    f = coarse_grain(grid_snapshot(), mesh, None, fields=["rho", "u"])
    df = pd.read_csv(f.to_csv(tmp_path / "cells.csv"), comment="#")
    assert list(df.columns) == ["x", "y", "z", "rho", "u_x", "u_y", "u_z"]
    assert len(df) == 12
    row = df[(np.isclose(df.x, 0.15)) & (np.isclose(df.y, 0.25)) & (np.isclose(df.z, 0.05))]
    assert row["u_y"].item() == -2.0


# ------------------------------------------------------------------------------------------- atomicity
def test_interrupted_csv_write_leaves_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "p.csv"
    old = "# written_by: demcg 0.1.0 (an earlier run)\nold content\n"
    path.write_text(old)
    f = coarse_grain(grid_snapshot(), profile_mesh(), None)

    def boom(fh: Any, table: Any, precision: int) -> None:
        fh.write("1,2,3\n4,5")  # half a table...
        raise OSError("disk full")

    monkeypatch.setattr(csv_writer, "_write_rows", boom)
    with pytest.raises(OutputError, match="cannot be written: disk full .the existing file is unchanged"):
        f.to_csv(path)
    assert path.read_text() == old
    assert os.listdir(tmp_path) == ["p.csv"]  # no temporary file left behind
    monkeypatch.undo()
    f.to_csv(path)
    assert pd.read_csv(path, comment="#")["rho"].shape == (3,)


def test_interrupted_vtk_write_leaves_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    f = coarse_grain(grid_snapshot(), grid_mesh(), None)
    path = f.to_vtk(tmp_path / "g.vti")
    before = path.read_bytes()
    from demcg.writers import vtk as vtk_writer

    def half_save(ds: Any, tmp: Path, target: Path) -> None:
        Path(tmp).write_bytes(before[: len(before) // 3])
        raise KeyboardInterrupt

    monkeypatch.setattr(vtk_writer, "save_xml", half_save)
    f2 = coarse_grain(grid_snapshot(scale=5.0), grid_mesh(), None)
    with pytest.raises(KeyboardInterrupt):
        f2.to_vtk(path)
    assert path.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["g.vti"]
    monkeypatch.undo()
    f2.to_vtk(path)
    assert path.read_bytes() != before


def test_netcdf_round_trip(tmp_path: Path) -> None:
    import xarray as xr

    f = coarse_grain([grid_snapshot(0.0, 1.0), grid_snapshot(1.0, 2.0)], grid_mesh(), None)
    path = f.to_netcdf(tmp_path / "f.nc")
    with xr.open_dataset(path) as ds:
        ref = f.to_xarray()
        for name in ("rho", "u", "sigma_c", "sigma_c_se", "p", "occupied"):
            np.testing.assert_array_equal(ds[name].values, ref[name].values)
        assert ds.attrs["sign"] == "tension-positive (Cauchy)"
    assert os.listdir(tmp_path) == ["f.nc"]
    kernels = pytest.importorskip("demcg.kernels")  # a kernel with a mode (scipy's netCDF3 trap)
    g = coarse_grain(grid_snapshot(), grid_mesh(), kernels.Gaussian(width=0.01, mode="cell"))
    with xr.open_dataset(g.to_netcdf(tmp_path / "g.nc")) as ds:
        assert ds.attrs.get("mode", ds.attrs.get("kernel_mode")) == "cell"
        np.testing.assert_array_equal(ds["p"].values, g.to_xarray()["p"].values)
