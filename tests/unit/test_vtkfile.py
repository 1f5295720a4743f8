"""Particle VTK reader.

Real slice: tests/fixtures/liggghts/post/particles_210000.vtk.gz (LIGGGHTS dump custom/vtk, legacy VTK
5.1, gunzipped into a temporary folder by the test) and its particles_boundingBox_210000.vtk; compared with
the LIGGGHTS text dump of the same step. Synthetic .vtp/.pvd files (labelled) test TIME field data and
other array names.
"""

from __future__ import annotations

import gzip
import shutil
from pathlib import Path

import numpy as np
import pytest

from demcg.errors import InputError
from demcg.readers import lammps as L
from demcg.readers import vtkfile as V

POST = Path(__file__).parents[1] / "fixtures" / "liggghts" / "post"


def unpack(tmp_path: Path) -> Path:
    with gzip.open(POST / "particles_210000.vtk.gz", "rb") as src, open(tmp_path / "particles_210000.vtk", "wb") as dst:
        shutil.copyfileobj(src, dst)
    shutil.copy(POST / "particles_boundingBox_210000.vtk", tmp_path)
    return tmp_path / "particles_210000.vtk"


def test_liggghts_vtk_matches_dump(tmp_path: Path) -> None:
    f = unpack(tmp_path)
    assert V.guess_can_open(f) and V.guess_can_open(tmp_path)
    assert V.list_times(tmp_path) == [210000.0]
    assert V.list_times(tmp_path, dt=1e-4) == [pytest.approx(21.0)]
    (s,) = V.read_series(tmp_path, [21.0], dt=1e-4, periodic=(True, True, False), fixed_types=[2])
    d = next(L.read_series(POST, [21.0], fixed_types=[2]))
    assert s.particles.n == 2770 and int(s.particles.fixed.sum()) == 70
    np.testing.assert_array_equal(s.particles.id, d.particles.id)
    np.testing.assert_allclose(s.bounds, d.bounds)  # from particles_boundingBox_210000.vtk
    # positions are single precision (%g) in the VTK file: |x| <= 0.17 m -> about 1e-6 m
    dx = np.abs(s.particles.position - d.particles.position)
    assert dx.max() < 1e-6
    np.testing.assert_allclose(s.particles.velocity, d.particles.velocity, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(s.particles.angular_velocity, d.particles.angular_velocity, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(s.particles.mass, d.particles.mass, rtol=1e-8)
    np.testing.assert_allclose(s.particles.diameter, d.particles.diameter, rtol=1e-8)
    assert s.contacts.n == 0
    assert "f" in s.metadata["per_atom"]
    # with the LIGGGHTS log next to it: dt (timestep 1e-4) and periodicity (boundary p p f) from the log
    shutil.copy(POST.parent / "log.liggghts", tmp_path)
    assert V.list_times(f) == [21.0]
    (s2,) = V.read_series(f, [21.0])
    assert s2.periodic == (True, True, False) and "time_unit" not in s2.metadata


def test_synthetic_vtp_series_with_time_and_pvd(tmp_path: Path) -> None:
    """SYNTHETIC: .vtp files with TIME field data, 'diameter'/'density'/'velocity' arrays; a .pvd."""
    import pyvista as pv

    rng = np.random.default_rng(4)
    ref = []
    for k, t in enumerate((0.5, 1.25)):
        n = 7
        pts = rng.uniform(0, 1, (n, 3))
        mesh = pv.PolyData(pts)
        ids = rng.permutation(n) + 1
        mesh.point_data["ID"] = ids
        mesh.point_data["diameter"] = rng.uniform(0.01, 0.02, n)
        mesh.point_data["density"] = np.full(n, 2000.0)
        mesh.point_data["velocity"] = rng.normal(size=(n, 3))
        mesh.field_data["TIME"] = np.array([t])
        mesh.save(tmp_path / f"out_{k * 7}.vtp")
        ref.append((t, pts, ids, mesh))
    assert V.list_times(tmp_path) == [0.5, 1.25]
    snaps = list(V.read_series(tmp_path, [0.5, 1.25], bounds=[[0, 0, 0], [1, 1, 1]]))
    for s, (t, pts, ids, mesh) in zip(snaps, ref, strict=True):
        o = np.argsort(ids)
        assert s.time == t and "time_unit" not in s.metadata
        np.testing.assert_array_equal(s.particles.id, ids[o])
        np.testing.assert_allclose(s.particles.position, pts[o], rtol=1e-6)
        np.testing.assert_allclose(s.particles.mass,
                                   2000.0 * np.pi / 6 * np.asarray(mesh.point_data["diameter"])[o] ** 3, rtol=1e-12)
        np.testing.assert_allclose(s.particles.velocity, np.asarray(mesh.point_data["velocity"])[o])
        assert "no angular velocity array: omega = 0" in s.metadata["notes"]
    pvd = tmp_path / "series.pvd"
    pvd.write_text('<?xml version="1.0"?><VTKFile type="Collection"><Collection>'
                   '<DataSet timestep="3" file="out_7.vtp"/><DataSet timestep="2" file="out_0.vtp"/>'
                   "</Collection></VTKFile>")
    assert V.guess_can_open(pvd) and V.list_times(pvd) == [2.0, 3.0]
    (s,) = V.read_series(pvd, [3.0])
    np.testing.assert_array_equal(np.sort(s.particles.id), np.arange(1, 8))


def test_bad_vtk_files(tmp_path: Path) -> None:
    import pyvista as pv

    pv.PolyData(np.zeros((3, 3))).save(tmp_path / "noradius.vtp")
    with pytest.raises(InputError, match=r"noradius\.vtp: no radius or diameter point array"):
        next(V.read_series(tmp_path / "noradius.vtp", V.list_times(tmp_path / "noradius.vtp")))
    f = unpack(tmp_path / "x" if (tmp_path / "x").mkdir() is None else tmp_path)
    text = f.read_text().splitlines(keepends=True)
    f.write_text("".join(text[:100]))
    with pytest.raises(InputError, match=r"particles_210000\.vtk: "):
        next(V.read_series(f, V.list_times(f)))
