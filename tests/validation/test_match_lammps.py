"""demcg reproduces LAMMPS's own profiles of the inclined chute (shared/data/lammps/chute, README.md there;
definitions: shared/docs/liggghts-lammps-dump-format.md section 3).

* ``fix ave/chunk`` 5 mm z-slabs (``profile_sums_per_volume.txt``, ``profile_atom_averages.txt``): demcg's
  Heaviside slab binning, 5 snapshots averaged. The particle columns (density, solid fraction, momentum,
  momentum flux, number-averaged velocity, number density) agree to the printed precision (6 digits).
  The per-atom-virial contact stress with ``contacts="particles"`` agrees to ~1e-3 of its maximum: the
  contact dump's forces are re-evaluated at output time (pair/local), not the integrated ones behind
  ``c_sp`` (check_lammps.txt shows the same per atom); LAMMPS's own ``c_sp`` columns binned the same way
  give the profile to print precision, and demcg's attribution equals the per-atom virial rebuilt from
  the contacts to round-off.
* ``compute stress/cartesian`` (``stress_cartesian_*.txt``, normal forces only, pressure-positive):
  demcg's Heaviside line attribution of the normal forces reproduces it to 0.17 Pa (5-snapshot average;
  <= 0.33 Pa per snapshot, < 2e-4 of the maximum), the floor set by the 2025 rerun's recomputed forces vs
  the 2021 dump (check_stress_cartesian.txt).

Always run: the committed step-210000 snapshot (tests/fixtures/lammps) against the matching rows of
stress_cartesian_per_snapshot.txt (tests/fixtures/match) and against the snapshot's own c_sp columns.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from demcg import validation as C
from demcg.api import coarse_grain
from demcg.kernels import Heaviside
from demcg.readers import lammps as L
from demcg.snapshot import Snapshot
from shared_data import shared_root

FIX = Path(__file__).parents[1] / "fixtures"
DZ = 0.005


SHARED = shared_root()
CHUTE = SHARED / "data" / "lammps" / "chute" if SHARED else None
needs_shared = pytest.mark.skipif(CHUTE is None or not (CHUTE / "profile_sums_per_volume.txt").is_file(),
                                  reason="needs /work/shared/data/lammps/chute")


def half_ulp(ref: np.ndarray, digits: int = 6) -> np.ndarray:
    """Half a unit in the last printed digit of %g-printed values (0 for zeros)."""
    a = np.abs(ref)
    e = np.floor(np.log10(np.where(a > 0, a, 1.0)))
    return np.where(a > 0, 0.5 * 10.0 ** (e - digits + 1), 0.0)


def assert_printed(ours: np.ndarray, ref: np.ndarray, what: str, digits: int = 6) -> float:
    """|ours - ref| within half a printed unit (+ 10 % and 1e-7 of the maximum for input rounding)."""
    d = np.abs(ours - ref)
    tol = 1.1 * half_ulp(ref, digits) + 1e-7 * np.abs(ref).max()
    worst = np.max(d / np.maximum(tol, 1e-300))
    assert np.all(d <= tol), f"{what}: max |d| {d.max():.3g}, worst |d| / tolerance {worst:.3g}"
    return float(np.max(np.where(ref != 0, d / np.maximum(half_ulp(ref, digits), 1e-300), 0.0)))


def atom_virial(snap: Snapshot) -> np.ndarray:
    """(N, 6) per-atom -1/2 sum b_a F_b from the contacts, LAMMPS's component order [N m]."""
    c = snap.contacts
    out = np.zeros((snap.particles.n, 6))
    for q, (_, (a, b)) in enumerate(C.LAMMPS_SYM):
        v = -0.5 * c.branch[:, a] * c.force[:, b]
        np.add.at(out[:, q], c.i, v)
        np.add.at(out[:, q], c.j, v)
    return out


def c_sp(snap: Snapshot) -> np.ndarray:
    t = snap.metadata["atom_stress"]["sp"]
    return np.stack([t[:, a, b] for _, (a, b) in C.LAMMPS_SYM], axis=1)


@pytest.fixture(scope="module")
def fixture_snap() -> Snapshot:
    path = FIX / "lammps" / "post" / "particles_210000.dump.gz"
    return next(L.read_series(path, L.list_times(path)))


@pytest.fixture(scope="module")
def series() -> list[Snapshot]:
    assert CHUTE is not None
    path = CHUTE / "post" / "particles_*.dump"
    snaps = list(L.read_series(path, L.list_times(path)))
    assert [s.metadata["timestep"] for s in snaps] == [202000, 204000, 206000, 208000, 210000]
    return snaps


def stress_cartesian(snaps: list[Snapshot]) -> dict[str, np.ndarray]:
    grid = C.lammps_slab_grid(snaps[0], DZ, 160)  # stress/cartesian bins from z = 0 (box lo) to 0.8
    return C.stress_cartesian_columns(C.mean_sums(grid.deposit(C.normal_only(s), Heaviside(), contacts="line")
                                                  for s in snaps))


def test_fixture_stress_cartesian_per_snapshot(fixture_snap: Snapshot) -> None:
    (ref,) = C.read_ave_time(FIX / "match" / "stress_cartesian_per_snapshot_210000.txt")
    assert ref.timestep == fixture_snap.metadata["timestep"] == 210000
    ours = stress_cartesian([fixture_snap])
    np.testing.assert_allclose(ref["c_sc[1]"], (np.arange(160) + 0.5) * DZ, rtol=1e-9)
    for k in ("c_sc[6]", "c_sc[7]", "c_sc[8]"):
        d = np.abs(ours[k] - ref[k])
        assert d.max() < 2e-4 * np.abs(ref[k]).max(), (k, d.max())
    # the tangential forces do matter here (stress/cartesian has the normal part only)
    grid = C.lammps_slab_grid(fixture_snap, DZ, 160)
    full = C.stress_cartesian_columns(grid.deposit(fixture_snap, Heaviside()))
    assert np.abs(full["c_sc[8]"] - ref["c_sc[8]"]).max() > 10.0


def test_fixture_particles_attribution_vs_lammps_per_atom_virial(fixture_snap: Snapshot) -> None:
    grid = C.lammps_slab_grid(fixture_snap, DZ, 60)
    ours = C.lammps_chunk_columns(grid.deposit(fixture_snap, Heaviside(), contacts="particles"))
    rebuilt = C.bin_per_atom(grid, fixture_snap, atom_virial(fixture_snap))
    lammps = C.bin_per_atom(grid, fixture_snap, c_sp(fixture_snap))
    for q, (name, _) in enumerate(C.LAMMPS_SYM):
        # the engine's "particles" attribution is exactly the binned per-atom virial of the contacts
        np.testing.assert_allclose(ours["v_c" + name], rebuilt[:, q], rtol=1e-10,
                                   atol=1e-10 * np.abs(rebuilt).max())
        # and LAMMPS's own c_sp (integrated forces) to the known re-evaluation error of pair/local
        # (one snapshot: 1.1e-3 of the maximum measured; 5 snapshots: 7e-4, see test_shared_chunk_profiles)
        assert np.abs(ours["v_c" + name] - lammps[:, q]).max() < 2e-3 * np.abs(lammps).max(), name


@needs_shared
@pytest.mark.shared
def test_shared_chunk_profiles(series: list[Snapshot]) -> None:
    assert CHUTE is not None
    (ref,) = C.read_ave_chunk(CHUTE / "profile_sums_per_volume.txt")[-1:]
    assert ref.timestep == 210000 and ref.data.shape[0] == 60
    grid = C.lammps_slab_grid(series[0], DZ, 60)
    np.testing.assert_allclose(ref["Coord1"], grid.axis_centers(2), rtol=1e-9)
    ours = C.lammps_chunk_columns(C.mean_sums(grid.deposit(s, Heaviside(), contacts="particles")
                                              for s in series))
    for name in ref.names[3:]:
        if name.startswith(("v_c", "v_t")):
            continue
        assert_printed(ours[name], ref[name], name)
    # contact (virial) stress from the contact dumps: ~1e-3 of the maximum (forces re-evaluated at output)
    cmax = max(np.abs(ref["v_c" + n]).max() for n, _ in C.LAMMPS_SYM)
    for name, _ in C.LAMMPS_SYM:
        for pre in ("v_c", "v_t"):
            d = np.abs(ours[pre + name] - ref[pre + name]).max()
            assert d < 1e-3 * cmax, (pre + name, d)
    # the public API gives the same (tension-positive Cauchy stress, like LAMMPS)
    fields = coarse_grain(series, grid, Heaviside(), contacts="particles", fields="rho,sigma_c")
    np.testing.assert_allclose(fields["rho"], ours["v_rho"], rtol=1e-12)
    np.testing.assert_allclose(fields["sigma_c"][:, 2, 0], ours["v_cxz"], rtol=1e-12, atol=1e-9)
    # LAMMPS's own per-atom virial binned on demcg's grid: printed precision
    lammps = np.mean([C.bin_per_atom(grid, s, c_sp(s)) for s in series], axis=0)
    for q, (name, _) in enumerate(C.LAMMPS_SYM):
        d = np.abs(lammps[:, q] - ref["v_c" + name])
        assert np.all(d <= 1.1 * half_ulp(ref["v_c" + name]) + 2e-7 * cmax), name


@needs_shared
@pytest.mark.shared
def test_shared_atom_averages(series: list[Snapshot]) -> None:
    assert CHUTE is not None
    ref = C.read_ave_chunk(CHUTE / "profile_atom_averages.txt")[-1]
    sums_ref = C.read_ave_chunk(CHUTE / "profile_sums_per_volume.txt")[-1]
    grid = C.lammps_slab_grid(series[0], DZ, 60)
    unit = C.mean_sums(grid.deposit(C.unit_masses(s), Heaviside(), contacts="particles") for s in series)
    ours = C.lammps_atom_average_columns(unit, grid)
    for name in ("vx", "vy", "vz", "density/number"):
        assert_printed(ours[name], ref[name], name)
    assert_printed(ours["Ncount"], ref["Ncount"], "Ncount")
    mass = C.mean_sums(grid.deposit(s, Heaviside()) for s in series).mass
    assert_printed(mass, ref["density/mass"], "density/mass")
    assert_printed(mass, sums_ref["v_rho"], "v_rho")
    # number-averaged != mass-weighted velocity for these polydisperse spheres
    jx = C.lammps_chunk_columns(C.mean_sums(grid.deposit(s, Heaviside()) for s in series))["v_jx"]
    u = np.where(mass > 0, jx / np.where(mass > 0, mass, 1.0), 0.0)
    assert np.abs(u - ref["vx"]).max() > 1e-3


@needs_shared
@pytest.mark.shared
@pytest.mark.parametrize("which", ["avg5", "per_snapshot"])
def test_shared_stress_cartesian(series: list[Snapshot], which: str) -> None:
    assert CHUTE is not None
    blocks = C.read_ave_time(CHUTE / f"stress_cartesian_{which}.txt")
    if which == "avg5":
        pairs = [(blocks[-1], series)]
    else:
        assert [b.timestep for b in blocks] == [s.metadata["timestep"] for s in series]
        pairs = [(b, [s]) for b, s in zip(blocks, series, strict=True)]
    for ref, snaps in pairs:
        ours = stress_cartesian(snaps)
        for k in ("c_sc[6]", "c_sc[7]", "c_sc[8]"):
            d = np.abs(ours[k] - ref[k]).max()
            assert d < 2e-4 * np.abs(ref[k]).max(), (ref.timestep, k, d)


def test_read_ave_files_reject_malformed(tmp_path: Path) -> None:
    from demcg.errors import InputError

    good = (FIX / "match" / "stress_cartesian_per_snapshot_210000.txt").read_text().splitlines()
    cases = {"nohead.txt": good[3:], "rows.txt": good[:-1],
             "nan.txt": [*good[:5], "2 x 0 0 0 0 1 2 3", *good[6:]]}
    for name, lines in cases.items():
        p = tmp_path / name
        p.write_text("\n".join(lines) + "\n")
        with pytest.raises(InputError, match=name):
            C.read_ave_time(p)
