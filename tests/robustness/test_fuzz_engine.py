"""Property-based conservation tests of the engine (hypothesis), and parameter validation.

For random (synthetic) particle sets with random pair contacts in a fully periodic box, on a grid that
tiles the box, the cell-integrated sums of Heaviside binning and of ``Gaussian(mode="cell")`` must
conserve exactly (to 1e-10 relative):

* mass:      sum_c mass_c V_c = sum_p m_p;
* momentum:  sum_c momentum_c V_c = sum_p m_p v_p;
* the virial: sum_c contact_stress_c V_c = Snapshot.contact_virial() = -sum_c f_c (x) b_c.

Also: bad parameters (non-positive widths, grids with zero cells, a grid that does not overlap the
particles, periodic lengths shorter than the kernel support) raise :class:`ParameterError` with a clear
message, never NaN fields.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from demcg.errors import ParameterError
from demcg.kernels import Gaussian, Heaviside, Lucy
from demcg.meshes.uniform import UniformGrid
from demcg.snapshot import Snapshot

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _random_snapshot(seed: int, n: int, ncontacts: int, lengths: np.ndarray, dim: int = 3) -> Snapshot:
    """Synthetic: random positions, velocities, sizes in a periodic box, random pair contacts/forces."""
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-1.0, 1.0, 3)
    hi = lo + lengths
    pos = lo + rng.uniform(0.0, 1.0, (n, 3)) * lengths
    d = rng.uniform(0.02, 0.08, n) * float(lengths.min())
    kw: dict = {}
    if ncontacts and n >= 2:
        i = rng.integers(0, n, ncontacts)
        j = (i + rng.integers(1, n, ncontacts)) % n  # j != i
        kw = {"contact_i": i, "contact_j": j, "contact_force": rng.normal(size=(ncontacts, 3))}
    return Snapshot.from_arrays(pos, d, velocity=rng.normal(size=(n, 3)), density=rng.uniform(500, 3000, n),
                                bounds=[lo, hi], periodic=(True, True, True), dim=dim, **kw)


def _totals(grid: UniformGrid, snap: Snapshot, kernel) -> tuple[float, np.ndarray, np.ndarray]:
    s = grid.deposit(snap, kernel)
    vol = np.broadcast_to(grid.cell_volume(), (grid.n_cells,))
    mass = float(np.sum(s.mass * vol))
    mom = np.einsum("c,ck->k", vol, s.momentum)
    vir = np.einsum("c,ckl->kl", vol, s.contact_stress)
    return mass, mom, vir


def _check(snap: Snapshot, grid: UniformGrid, kernel) -> None:
    mass, mom, vir = _totals(grid, snap, kernel)
    p = snap.particles
    m_ref = float(p.mass.sum())
    mom_ref = (p.mass[:, None] * p.velocity).sum(axis=0)
    vir_ref = snap.contact_virial(walls=False)
    assert abs(mass - m_ref) <= 1e-10 * m_ref
    scale_p = float(np.abs(p.mass[:, None] * p.velocity).sum()) or 1.0
    np.testing.assert_allclose(mom, mom_ref, rtol=0, atol=1e-10 * scale_p)
    scale_v = float(np.abs(snap.contacts.force).sum(axis=1) @ np.abs(snap.contacts.branch).sum(axis=1)) or 1.0
    np.testing.assert_allclose(vir, vir_ref, rtol=0, atol=1e-10 * scale_v)


geometry = st.tuples(
    st.integers(0, 2**32 - 1),  # seed
    st.integers(1, 60),  # particles
    st.integers(0, 80),  # contacts
    st.lists(st.floats(0.5, 2.0), min_size=3, max_size=3),  # box lengths
    st.lists(st.integers(1, 7), min_size=3, max_size=3),  # cells per axis
)


@SETTINGS
@given(geometry)
def test_heaviside_binning_conserves_mass_momentum_virial(g: tuple) -> None:
    seed, n, nc, lengths, shape = g
    snap = _random_snapshot(seed, n, nc, np.array(lengths))
    grid = UniformGrid(snap.lower, snap.upper, shape)
    _check(snap, grid, Heaviside())


@SETTINGS
@given(geometry, st.floats(0.02, 0.15), st.sampled_from([1.0, 2.0, 3.0]))
def test_gaussian_cell_mode_conserves_mass_momentum_virial(g: tuple, wfrac: float, cutoff: float) -> None:
    seed, n, nc, lengths, shape = g
    snap = _random_snapshot(seed, n, nc, np.array(lengths))
    # support c = cutoff * width must stay below half the shortest periodic length
    width = wfrac * float(min(lengths)) / cutoff
    grid = UniformGrid(snap.lower, snap.upper, shape)
    _check(snap, grid, Gaussian(width=width, cutoff=cutoff, mode="cell"))


@SETTINGS
@given(geometry, st.sampled_from(["x", "y", "z", ("x", "z")]))
def test_averaged_axes_conserve_too(g: tuple, avg: str | tuple[str, ...]) -> None:
    seed, n, nc, lengths, shape = g
    snap = _random_snapshot(seed, n, nc, np.array(lengths))
    grid = UniformGrid.from_snapshot(snap, shape=[s for k, s in enumerate(shape) if "xyz"[k] not in avg],
                                     average=avg)
    _check(snap, grid, Gaussian(width=0.03 * float(min(lengths)), mode="cell"))
    _check(snap, grid, Heaviside())


# ------------------------------------------------------------------------------------ parameter validation
@pytest.mark.parametrize("make", [
    lambda: Gaussian(width=0.0),
    lambda: Gaussian(width=-1e-3),
    lambda: Gaussian(width=float("nan")),
    lambda: Gaussian(width=1e-3, cutoff=0.0),
    lambda: Lucy(radius=-0.01),
    lambda: Heaviside(radius=0.0),
    lambda: Gaussian(width=1e-3, mode="banana"),
], ids=["gauss-zero", "gauss-negative", "gauss-nan", "gauss-cutoff-zero", "lucy-negative", "tophat-zero",
        "bad-mode"])
def test_bad_kernel_parameters_raise(make) -> None:
    with pytest.raises(ParameterError):
        make()


@pytest.mark.parametrize("shape", [(0, 4, 4), (4, -1, 4), (2.5, 2, 2), ()], ids=["zero", "negative", "float", "empty"])
def test_grids_with_zero_cells_raise(shape) -> None:
    with pytest.raises(ParameterError, match="grid"):
        UniformGrid([0, 0, 0], [1, 1, 1], shape)


def test_degenerate_grid_box_raises() -> None:
    with pytest.raises(ParameterError, match="upper must exceed lower"):
        UniformGrid([0, 0, 0], [1, 0, 1], (2, 2, 2))
    with pytest.raises(ParameterError, match="finite"):
        UniformGrid([0, 0, 0], [1, np.inf, 1], (2, 2, 2))


def test_grid_not_overlapping_the_particles_raises() -> None:
    snap = Snapshot.from_arrays([[0.1, 0.1, 0.1], [0.2, 0.2, 0.2]], 0.01, density=2500.0,
                                bounds=[[0, 0, 0], [0.3, 0.3, 0.3]])
    grid = UniformGrid([5, 5, 5], [6, 6, 6], (2, 2, 2))
    with pytest.raises(ParameterError, match="does not overlap"):
        grid.deposit(snap, Gaussian(width=0.01))


def test_periodic_length_shorter_than_kernel_support_raises() -> None:
    snap = _random_snapshot(1, 10, 5, np.array([1.0, 1.0, 0.1]))
    grid = UniformGrid(snap.lower, snap.upper, (4, 4, 2))
    with pytest.raises(ParameterError, match="wider than half the periodic length"):
        grid.deposit(snap, Gaussian(width=0.02, cutoff=3.0))  # support 0.06 > 0.1 / 2


def test_empty_snapshot_gives_zero_fields_not_nan() -> None:
    snap = Snapshot.from_arrays(np.zeros((0, 3)), np.zeros(0), density=2500.0, bounds=[[0, 0, 0], [1, 1, 1]])
    grid = UniformGrid(snap.lower, snap.upper, (3, 3, 3))
    for k in (Heaviside(), Gaussian(width=0.05, mode="cell"), Gaussian(width=0.05)):
        s = grid.deposit(snap, k)
        for name in ("mass", "momentum", "contact_stress", "momentum_flux"):
            a = getattr(s, name)
            assert np.all(a == 0.0), name


def test_unstructured_mesh_not_overlapping_or_too_short_period_raises() -> None:
    """The same two checks for any mesh through demcg.api.coarse_grain (here a VTK mesh, synthetic)."""
    import pyvista as pv

    from demcg.api import coarse_grain
    from demcg.meshes.vtk import Mesh

    snap = _random_snapshot(3, 40, 20, np.array([0.1, 0.1, 0.1]))
    lo = snap.lower
    far = Mesh(pv.ImageData(dimensions=(4, 4, 4), spacing=(0.01,) * 3, origin=tuple(lo + 5.0))
               .cast_to_unstructured_grid())
    for kernel in (Heaviside(), Gaussian(width=0.005)):
        with pytest.raises(ParameterError, match="does not overlap"):
            coarse_grain(snap, far, kernel)
        with pytest.raises(ParameterError, match="does not overlap"):
            coarse_grain(iter([snap, snap]), far, kernel)  # a lazy series: checked per snapshot
    box = Mesh(pv.ImageData(dimensions=(6, 6, 6), spacing=(0.02,) * 3, origin=tuple(lo))
               .cast_to_unstructured_grid())
    with pytest.raises(ParameterError, match="wider than the periodic length"):
        coarse_grain(snap, box, Gaussian(width=0.04))  # support 0.12 m > 0.1 m (images one period away only)
    f = coarse_grain(snap, box, Gaussian(width=0.005))  # fine: finite fields
    assert np.all(np.isfinite(f["rho"])) and f["rho"].max() > 0
