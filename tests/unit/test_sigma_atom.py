"""The ``sigma_atom`` field: the program's own per-particle virial (``Snapshot.atom_stress``, e.g. LAMMPS's
``compute stress/atom``) deposited at the particle centres, on uniform grids and unstructured meshes.

SYNTHETIC snapshots whose answer is analytic: Heaviside cells hold ``S_p / V_cell``; a Gaussian spreads one
particle's ``S_p`` exactly as it spreads its mass; fixed particles are left out with ``exclude_fixed``. The
real LAMMPS/LIGGGHTS runs are in tests/test_examples_lammps.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import demcg
from demcg.errors import InputError, ParameterError


def _one_particle(fixed: bool = False) -> demcg.Snapshot:
    s = demcg.Snapshot.from_arrays([[0.25, 0.5, 0.5], [0.75, 0.5, 0.5]], 0.1, density=1000.0,
                                   bounds=[[0, 0, 0], [1, 1, 1]], fixed=[False, fixed])
    s.atom_stress = np.array([np.diag([-1.0, -2.0, -3.0]), [[0, 4.0, 0], [4.0, 0, 0], [0, 0, 0]]])
    return s.validate()


def test_sigma_atom_deposits_each_particles_virial() -> None:
    """SYNTHETIC (analytic): Heaviside cells hold S_p / V_cell; a Gaussian spreads S_p as the mass; fixed excluded."""
    s = _one_particle()
    grid = demcg.UniformGrid([0, 0, 0], [1, 1, 1], (2, 1, 1))
    f = demcg.coarse_grain(s, grid, demcg.Heaviside(), fields="sigma_atom,p")
    assert f.variables == ("p", "sigma_atom")
    np.testing.assert_allclose(f["sigma_atom"], s.atom_stress / 0.5, rtol=1e-14)
    comp = demcg.coarse_grain(s, grid, demcg.Heaviside(), fields="sigma_atom", sign="compression")
    np.testing.assert_allclose(comp["sigma_atom"], -f["sigma_atom"])
    one = demcg.Snapshot.from_arrays([[0.4, 0.5, 0.5]], 0.1, mass=2.0, bounds=[[0, 0, 0], [1, 1, 1]])
    one.atom_stress = s.atom_stress[1:]
    g = demcg.coarse_grain(one, demcg.UniformGrid([0, 0, 0], [1, 1, 1], (10, 10, 10)), demcg.Gaussian(0.08),
                           fields="sigma_atom,rho")
    np.testing.assert_allclose(g["sigma_atom"], g["rho"][:, None, None] / 2.0 * one.atom_stress[0], atol=1e-12)
    assert g["rho"].max() > 0
    fx = demcg.coarse_grain(_one_particle(fixed=True), grid, demcg.Heaviside(), fields="sigma_atom",
                            exclude_fixed=True)
    np.testing.assert_allclose(fx["sigma_atom"][1], 0.0)
    np.testing.assert_allclose(fx["sigma_atom"][0], s.atom_stress[0] / 0.5)


def test_sigma_atom_on_an_unstructured_mesh_and_in_the_default_selection() -> None:
    import pyvista as pv

    from demcg.meshes.vtk import Mesh

    s = _one_particle()
    mesh = Mesh(pv.ImageData(dimensions=(3, 2, 2), spacing=(0.5, 1, 1)).cast_to_unstructured_grid())
    f = demcg.coarse_grain(s, mesh, demcg.Heaviside(), fields="sigma_atom")
    np.testing.assert_allclose(f["sigma_atom"], s.atom_stress / 0.5, rtol=1e-12)
    grid = demcg.UniformGrid([0, 0, 0], [1, 1, 1], (2, 1, 1))
    assert "sigma_atom" not in demcg.coarse_grain(s, grid, demcg.Heaviside()).variables  # asked for only
    plain = demcg.Snapshot.from_arrays([[0.25, 0.5, 0.5]], 0.1, density=1000.0, bounds=[[0, 0, 0], [1, 1, 1]])
    with pytest.raises(ParameterError, match="sigma_atom needs snapshots with a per-particle stress"):
        demcg.coarse_grain(plain, grid, demcg.Heaviside(), fields="sigma_atom")
    bad = _one_particle()
    bad.atom_stress = np.zeros((2, 3))
    with pytest.raises((ParameterError, InputError), match=r"atom_stress has shape \(2, 3\)"):
        bad.validate()


def test_spatial_blocks_keep_each_particles_stress() -> None:
    """Dask's spatial blocks (series.blocks.split_snapshot) subset atom_stress with the particles."""
    from demcg.series.blocks import split_snapshot

    s = _one_particle()
    part = split_snapshot(s, 0, 0.6, 1.0, 0.1)
    assert part.particles.n == 1 and part.atom_stress is not None
    np.testing.assert_array_equal(part.atom_stress, s.atom_stress[1:])
    part.validate()


FIX = Path(__file__).parents[1] / "fixtures"


def _whole_box(s: demcg.Snapshot, fields: str) -> demcg.Fields:
    lo, hi = s.bounds
    return demcg.coarse_grain(s, demcg.UniformGrid(lo, hi, (1, 1, 1)), demcg.Heaviside(), fields=fields)


def test_sigma_atom_equals_the_contact_route_on_in_pour() -> None:
    """REAL (LAMMPS's in.pour, a run's first step): over the whole box sigma_atom (compute stress/atom NULL
    pair) equals the contact route sigma_c to 1e-11 of its largest component, LAMMPS's xy being sigma_c[y, x]."""
    s = demcg.read(FIX / "lammps_pour", 8.0)
    assert s.metadata["atom_stress_terms"] == "c_sa: compute stress/atom NULL pair"
    f = _whole_box(s, "sigma_c,sigma_atom")
    assert f.metadata["atom_stress"] == "c_sa: compute stress/atom NULL pair"
    sa, sc = f["sigma_atom"][0], f["sigma_c"][0]
    for a, b in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)):
        assert abs(sa[a, b] - sc[b, a]) < 1e-11 * np.abs(sc).max(), (a, b)
    assert np.abs(sc - sc.T).max() > 1e-3 * np.abs(sc).max()  # the tangential forces make sigma_c asymmetric


def test_sigma_atom_is_right_where_lammps_zeroes_the_jkr_rows() -> None:
    """REAL (in.pour.flatwall, pair_style granular jkr): the contact route misses the zeroed rows' forces,
    sigma_atom does not: their whole-box zz differ by more than half of sigma_atom's."""
    with pytest.warns(UserWarning, match="carry zero force"):
        s = demcg.read(FIX / "lammps_jkr", 3.0)
    f = _whole_box(s, "sigma_c,sigma_atom")
    sa, sc = f["sigma_atom"][0], f["sigma_c"][0]
    np.testing.assert_allclose(np.trace(sa) * f.mesh.cell_volume()[0],
                               np.trace(s.metadata["atom_stress"]["sa"].sum(axis=0)), rtol=1e-12)
    assert abs(sc[2, 2] - sa[2, 2]) > 0.5 * abs(sa[2, 2]) and sa[0, 0] > 0 > sc[0, 0]
