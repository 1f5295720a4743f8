"""Fields: derived-field identities on synthetic sums (analytic values, no DEM data).

``BoxMesh`` below is a test-only MeshBase whose ``deposit`` is Heaviside binning written by hand in numpy
(each particle in the box that holds its centre, each contact's -f (x) b in the box of its contact
point): synthetic, with answers known in closed form. Other test modules import it from here.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import demcg
from demcg.api import coarse_grain
from demcg.engine.sums import Sums
from demcg.errors import ParameterError
from demcg.fields import FIELD_NAMES, Fields, derive
from demcg.meshes import MeshBase


class BoxMesh(MeshBase):
    """Synthetic uniform boxes on [lower, upper], C-order flat (x slowest, z fastest), Heaviside binning.

    ``dims`` are the resolved axes; averaged axes have one box spanning the whole extent.
    """

    def __init__(self, lower: Any, upper: Any, counts: tuple[int, int, int],
                 dims: tuple[str, ...] = ("x", "y", "z")) -> None:
        self.lower = np.asarray(lower, float)
        self.upper = np.asarray(upper, float)
        self.counts = tuple(int(c) for c in counts)
        self.dims = dims
        self.h = (self.upper - self.lower) / np.asarray(self.counts)

    @property
    def n_cells(self) -> int:
        return int(np.prod(self.counts))

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self.counts["xyz".index(d)] for d in self.dims)

    def axis_centers(self, k: int) -> np.ndarray:
        return self.lower[k] + (np.arange(self.counts[k]) + 0.5) * self.h[k]

    def centers(self) -> np.ndarray:
        g = np.meshgrid(*(self.axis_centers(k) for k in range(3)), indexing="ij")
        return np.stack([a.ravel() for a in g], axis=1)

    def cell_volume(self) -> np.ndarray:
        return np.full(self.n_cells, float(np.prod(self.h)))

    def coords(self) -> dict[str, Any]:
        return {d: self.axis_centers("xyz".index(d)) for d in self.dims}

    def to_pyvista(self) -> Any:
        import pyvista as pv

        return pv.ImageData(dimensions=tuple(c + 1 for c in self.counts), spacing=tuple(self.h),
                            origin=tuple(self.lower))

    def cell_of(self, x: np.ndarray) -> np.ndarray:
        idx = np.floor((np.atleast_2d(x) - self.lower) / self.h).astype(int)
        idx = np.clip(idx, 0, np.asarray(self.counts) - 1)
        return np.ravel_multi_index(idx.T, self.counts)

    def deposit(self, snapshot: demcg.Snapshot, kernel: Any, contacts: str = "line") -> Sums:
        p, c, w = snapshot.particles, snapshot.contacts, snapshot.walls
        V = float(np.prod(self.h))
        s = Sums.zeros(self.n_cells)
        cell = self.cell_of(p.position)
        np.add.at(s.mass, cell, p.mass / V)
        np.add.at(s.volume, cell, p.volume / V)
        np.add.at(s.number, cell, 1.0 / V)
        np.add.at(s.diameter, cell, p.diameter / V)
        np.add.at(s.momentum, cell, p.mass[:, None] * p.velocity / V)
        np.add.at(s.momentum_flux, cell, p.mass[:, None, None] * np.einsum("pi,pj->pij", p.velocity, p.velocity) / V)
        if c.n:
            cc = self.cell_of(c.point)
            np.add.at(s.contact_stress, cc, -np.einsum("ci,cj->cij", c.force, c.branch) / V)
            z = np.bincount(np.concatenate([c.i, c.j]), minlength=p.n).astype(float)
            np.add.at(s.contact_number, cell, z / V)
            nn = np.einsum("ci,cj->cij", c.normal, c.normal)
            fab = np.zeros((p.n, 3, 3))
            np.add.at(fab, c.i, nn)
            np.add.at(fab, c.j, nn)
            np.add.at(s.fabric, cell, fab / V)
        if w.n:
            wc = self.cell_of(w.point)
            np.add.at(s.wall_stress, wc, -np.einsum("ci,cj->cij", w.force, w.branch) / V)
            np.add.at(s.wall_force, wc, w.force / V)
        return s


def one_cell() -> BoxMesh:
    return BoxMesh([0, 0, 0], [0.1, 0.1, 0.1], (1, 1, 1), dims=("x", "y", "z"))


def two_particles(v1: Any, v2: Any, m1: float = 1.0, m2: float = 1.0, **kw: Any) -> demcg.Snapshot:
    return demcg.Snapshot.from_arrays([[0.03, 0.05, 0.05], [0.07, 0.05, 0.05]], 0.01, mass=[m1, m2],
                                      velocity=[v1, v2], bounds=[[0, 0, 0], [0.1, 0.1, 0.1]], **kw)


# --------------------------------------------------------------------------------------- kinetic part
def test_kinetic_stress_and_temperature_two_particles_exact() -> None:
    mesh = one_cell()
    V = 1e-3
    snap = two_particles([1.0, 0, 0], [-1.0, 0, 2.0])
    f = coarse_grain(snap, mesh, kernel=None)
    # u = (m1 v1 + m2 v2)/(m1 + m2) = (0, 0, 1); v' = +-(1, 0, -1)
    assert f["rho"][0] == pytest.approx(2.0 / V, rel=1e-14)
    np.testing.assert_allclose(f["u"][0], [0.0, 0.0, 1.0], atol=1e-14)
    expected = -2.0 * np.array([[1.0, 0, -1.0], [0, 0, 0], [-1.0, 0, 1.0]]) / V
    np.testing.assert_allclose(f["sigma_k"][0], expected, rtol=1e-13, atol=1e-10)
    # T = sum m |v'|^2 / (3 sum m) = (2 * 2) / (3 * 2)
    assert f["T"][0] == pytest.approx(2.0 / 3.0, rel=1e-13)
    assert f["p_k"][0] == pytest.approx(f["rho"][0] * f["T"][0], rel=1e-13)  # ideal-gas identity p_k = rho T
    # kinetic stress is negative semi-definite (tension-positive)
    assert np.all(np.linalg.eigvalsh(f["sigma_k"][0]) <= 1e-9)


def test_unequal_masses_mean_velocity_is_mass_weighted() -> None:
    snap = two_particles([3.0, 0, 0], [0.0, 0, 0], m1=1.0, m2=2.0)
    f = coarse_grain(snap, one_cell(), None)
    np.testing.assert_allclose(f["u"][0], [1.0, 0, 0], rtol=1e-14)
    # sum m v'^2 = 1*(2)^2 + 2*(1)^2 = 6 ; T = 6 / (3 * 3)
    assert f["T"][0] == pytest.approx(6.0 / 9.0, rel=1e-13)
    assert f["sigma_k"][0][0, 0] == pytest.approx(-6.0 / 1e-3, rel=1e-13)


# --------------------------------------------------------------------------------------- contacts
def contact_snapshot(F: float = 10.0) -> demcg.Snapshot:
    # particle 0 at x = 0.045, 1 at x = 0.055 (d = 0.01, touching); repulsive: force on 0 by 1 is along
    # b = x0 - x1 = (-0.01, 0, 0), i.e. -F x-hat
    return demcg.Snapshot.from_arrays([[0.045, 0.05, 0.05], [0.055, 0.05, 0.05]], 0.01, mass=1.0,
                                      contact_i=[0], contact_j=[1], contact_force=[[-F, 0, 0]],
                                      bounds=[[0, 0, 0], [0.1, 0.1, 0.1]])


def test_contact_stress_pressure_and_sign_flip() -> None:
    F, d, V = 10.0, 0.01, 1e-3
    snap = contact_snapshot(F)
    t = coarse_grain(snap, one_cell(), None)
    c = coarse_grain(snap, one_cell(), None, sign="compression")
    assert t["sigma_c"][0][0, 0] == pytest.approx(-F * d / V, rel=1e-13)  # compressive: negative
    assert t["p_c"][0] == pytest.approx(F * d / (3 * V), rel=1e-13)
    assert t["p"][0] == pytest.approx(F * d / (3 * V), rel=1e-13)
    for name in ("sigma_k", "sigma_c", "sigma_w", "sigma"):
        np.testing.assert_array_equal(c[name], -t[name])
    for name in ("p", "p_k", "p_c", "p_w", "tau", "T", "rho", "u", "wall_force"):
        np.testing.assert_array_equal(c[name], t[name])
    assert t.attrs["sign"] == "tension-positive (Cauchy)"
    assert c.attrs["sign"] == "compression-positive (MercuryCG)"
    # uniaxial: deviator diag(-2/3, 1/3, 1/3) * (-sxx) -> tau = |sxx| / sqrt(3)
    assert t["tau"][0] == pytest.approx(F * d / V / np.sqrt(3.0), rel=1e-13)
    # coordination: two particles with one contact each; fabric trace = coordination
    assert t["coordination"][0] == pytest.approx(1.0, rel=1e-14)
    np.testing.assert_allclose(t["fabric"][0], np.diag([1.0, 0, 0]), atol=1e-14)
    assert t["n"][0] == pytest.approx(2 / V)
    assert t["d_mean"][0] == pytest.approx(0.01, rel=1e-14)
    assert t["phi"][0] == pytest.approx(2 * np.pi / 6 * d**3 / V, rel=1e-13)


def test_wall_stress_enters_sigma_and_wall_force() -> None:
    snap = demcg.Snapshot.from_arrays([[0.05, 0.005, 0.05]], 0.01, mass=1.0, wall_i=[0],
                                      wall_force=[[0, 4.0, 0]], wall_point=[[0.05, 0.0, 0.05]],
                                      bounds=[[0, 0, 0], [0.1, 0.1, 0.1]])
    f = coarse_grain(snap, one_cell(), None)
    V = 1e-3
    assert f["sigma_w"][0][1, 1] == pytest.approx(-4.0 * 0.005 / V, rel=1e-13)
    np.testing.assert_allclose(f["sigma"][0], f["sigma_k"][0] + f["sigma_c"][0] + f["sigma_w"][0])
    np.testing.assert_allclose(f["wall_force"][0], [0, 4.0 / V, 0], rtol=1e-14)
    assert f["p"][0] == pytest.approx(f["p_k"][0] + f["p_c"][0] + f["p_w"][0], rel=1e-14)


# --------------------------------------------------------------------------------------- pure sums
def sums_with(contact_stress: np.ndarray) -> Sums:
    s = Sums.zeros(1)
    s.contact_stress[0] = contact_stress
    return s


def test_tau_pure_shear_and_isotropic() -> None:
    s = 3.0
    f = derive(sums_with(np.array([[0, s, 0], [s, 0, 0], [0, 0, 0.0]])))
    assert f["p"][0] == 0.0
    assert f["tau"][0] == pytest.approx(s, rel=1e-14)
    iso = derive(sums_with(-5.0 * np.eye(3)))
    assert iso["p"][0] == pytest.approx(5.0, rel=1e-14)
    assert iso["tau"][0] == pytest.approx(0.0, abs=1e-14)


def test_two_dimensional_uses_in_plane_axes() -> None:
    sig = np.array([[-4.0, 1.0, 0], [1.0, -2.0, 0], [0, 0, -100.0]])
    f = derive(sums_with(sig), dim=2, empty_axis=2)
    assert f["p"][0] == pytest.approx(3.0, rel=1e-14)  # -(sxx + syy)/2, szz ignored
    # in-plane deviator [[-1, 1], [1, 1]] -> tau = sqrt((1 + 1 + 1 + 1)/2)
    assert f["tau"][0] == pytest.approx(np.sqrt(2.0), rel=1e-14)
    g = derive(sums_with(sig[[0, 2, 1]][:, [0, 2, 1]]), dim=2, empty_axis=1)  # the same with y empty
    assert g["p"][0] == pytest.approx(3.0, rel=1e-14)
    assert g["tau"][0] == pytest.approx(np.sqrt(2.0), rel=1e-14)
    # T in 2-D: (v'_x^2 + v'_y^2)/2 for one velocity-fluctuation tensor
    s = Sums.zeros(1)
    s.mass[0] = 2.0
    s.momentum_flux[0] = np.diag([2.0, 4.0, 50.0])  # sum m v v with zero mean velocity
    assert derive(s, dim=2)["T"][0] == pytest.approx((1.0 + 2.0) / 2, rel=1e-14)


def test_empty_cells_have_zero_velocity_and_no_nan() -> None:
    mesh = BoxMesh([0, 0, 0], [0.1, 0.1, 0.1], (2, 1, 1))
    snap = demcg.Snapshot.from_arrays([[0.02, 0.05, 0.05]], 0.01, mass=1.0, velocity=[[1.0, 2.0, 3.0]],
                                      bounds=[[0, 0, 0], [0.1, 0.1, 0.1]])
    f = coarse_grain(snap, mesh, None)
    assert f["occupied"].tolist() == [True, False]
    for name in FIELD_NAMES:
        assert np.all(np.isfinite(np.asarray(f[name], float))), name
    np.testing.assert_array_equal(f["u"][1], 0.0)
    np.testing.assert_allclose(f["u"][0], [1.0, 2.0, 3.0], rtol=1e-14)
    assert f["T"][1] == 0.0 and f["coordination"][1] == 0.0
    # one particle: no fluctuation about its own velocity
    np.testing.assert_allclose(f["sigma_k"][0], 0.0, atol=1e-9)


def test_fields_selection_and_bad_options() -> None:
    snap = contact_snapshot()
    f = coarse_grain(snap, one_cell(), None, fields=["p", "rho"])
    assert f.variables == ("rho", "p")
    assert set(f.to_xarray().data_vars) == {"rho", "p", "cell_volume"}
    with pytest.raises(ParameterError, match="unknown field"):
        coarse_grain(snap, one_cell(), None, fields=["pressure"])
    with pytest.raises(ParameterError, match="sign"):
        coarse_grain(snap, one_cell(), None, sign="positive")
    with pytest.raises(ParameterError, match="contacts"):
        coarse_grain(snap, one_cell(), None, contacts="nearest")
    with pytest.raises(ParameterError, match="scheduler"):
        coarse_grain(snap, one_cell(), None, scheduler="dask")
    assert coarse_grain(snap, one_cell(), None, scheduler="serial")["p"][0] > 0
    with pytest.raises(ParameterError):
        Fields(Sums.zeros(3), one_cell())


def test_to_xarray_layout_units_and_metadata() -> None:
    mesh = BoxMesh([0, 0, 0], [0.1, 0.2, 0.1], (2, 3, 1))
    snap = demcg.Snapshot.from_arrays([[0.02, 0.15, 0.05], [0.08, 0.02, 0.05]], 0.01, mass=1.0,
                                      velocity=[[0, 1.0, 0], [2.0, 0, 0]], bounds=[[0, 0, 0], [0.1, 0.2, 0.1]],
                                      time=1.5)
    f = coarse_grain(snap, mesh, None)
    ds = f.to_xarray()
    assert ds["rho"].dims == ("x", "y", "z") and ds["rho"].shape == (2, 3, 1)
    assert ds["u"].dims == ("x", "y", "z", "i")
    assert ds["sigma_c"].dims == ("x", "y", "z", "i", "j")
    assert list(ds["i"].values) == ["x", "y", "z"]
    np.testing.assert_allclose(ds["y"].values, [0.2 / 6, 0.1, 0.5 / 3])
    # the particle at (0.02, 0.15) is in box (0, 2, 0); its velocity reads back there
    np.testing.assert_allclose(ds["u"].sel(x=0.025, y=0.2 * 5 / 6, z=0.05, method="nearest").values, [0, 1, 0])
    np.testing.assert_allclose(ds["cell_volume"].values, 0.05 * 0.2 / 3 * 0.1)
    assert ds["sigma"].attrs["units"] == "Pa" and ds["u"].attrs["units"] == "m/s"
    assert ds["T"].attrs["units"] == "m^2/s^2"
    assert ds.attrs["sign"] == "tension-positive (Cauchy)"
    assert ds.attrs["n_snapshots"] == 1 and ds.attrs["times"] == [1.5]
    assert ds.attrs["demcg_version"] == demcg.__version__
    assert "rho_se" not in ds


def test_kernel_metadata_from_kernel_objects() -> None:
    kernels = pytest.importorskip("demcg.kernels")
    f = coarse_grain(contact_snapshot(), one_cell(), kernels.Gaussian(width=0.002, mode="cell"))
    a = f.attrs
    assert a["width"] == 0.002 and a["cutoff"] == 3.0 and a["mode"] == "cell"
    assert "Gaussian" in a["kernel"]
