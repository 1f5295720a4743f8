"""Contact forces recovered from OpenFOAM collision records reproduce OpenFOAM's own per-parcel f.

Measured (max|sum - f| / max|f| over parcels, sum = recovered pair + wall forces per parcel):

* chute (all 8 shared times 3.25 ... 5; bundled demo 4.25 ... 5): 4.2e-12 ... 3.6e-11 (torque 2.7e-12 ... 3.8e-11)
* silo (all 5 shared times 1.6 ... 2; fixture 1.9, 2): 9.1e-10 ... 2.1e-9
* cohesion fixture (real run with cohesionEnergyDensity 5000): 1.5e-12; ignoring cohesion 7.9e-2
* without removing the last half kick from U and omega: 0.14 ... 1.11 (chute), 0.020 ... 0.10 (silo)

so the test demands <= 1e-8 with the correction and > 1e-2 without it.
"""

from __future__ import annotations

import re
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from demcg.readers.openfoam import FoamCase, check_forces, list_times, read_raw, read_time, recover
from demcg.readers.openfoam.forces import contact_model
from openfoam_helpers import COHESION, DEMO, SILO, copy_case, shared_root

TOL = 1e-8


def _check_case(path: Path) -> list[tuple[float, float, float]]:
    out = []
    for t in list_times(path):
        good = check_forces(path, t)
        bad = check_forces(path, t, half_kick=False)
        assert good["nsub_source"] == "log"
        assert good["rel"] <= TOL, (path, t, good["rel"])
        assert good["rel_torque"] <= TOL, (path, t, good["rel_torque"])
        assert bad["rel"] > 1e-2, (path, t, bad["rel"])
        out.append((t, good["rel"], bad["rel"]))
    return out


@pytest.mark.parametrize("case", [DEMO, SILO], ids=["demo_chute", "silo_fixture"])
def test_forces_match_openfoam_f(case: Path) -> None:
    res = _check_case(case)
    assert len(res) == (4 if case == DEMO else 2)


@pytest.mark.shared
@pytest.mark.parametrize("name", ["chute", "silo"])
def test_forces_match_openfoam_f_shared(name: str) -> None:
    root = shared_root()
    if root is None:
        pytest.skip("/work/shared is absent")
    res = _check_case(root / name)
    assert len(res) == (8 if name == "chute" else 5)


@pytest.mark.parametrize("case", [DEMO, SILO], ids=["demo_chute", "silo_fixture"])
def test_newton_third_law_and_pair_count(case: Path) -> None:
    fc = FoamCase(case)
    e = fc.times[-1]
    raw = read_raw(fc, e)
    model = contact_model(fc.cloud_properties, fc.wall_patches, fc.root / "constant" / "kinematicCloudProperties")
    rec = recover(raw, fc, model, fc.delta_t(e) / fc.nsub_from_log(e))  # type: ignore[operator]
    a, b = raw.pair_owner, raw.pair_other
    key = {(int(i), int(j)): k for k, (i, j) in enumerate(zip(a, b, strict=True))}
    assert len(key) == a.size  # no duplicate records
    rev = np.array([key[(int(j), int(i))] for i, j in zip(a, b, strict=True)])  # every record has its partner
    scale = np.abs(rec.pair_force).max()
    assert np.abs(rec.pair_force + rec.pair_force[rev]).max() <= 1e-12 * scale
    # xi_BA = -xi_AB (the doc says exactly; measured: most records bit-exact, the rest, mostly pairs across
    # the cyclic patches, differ by <= 2.2e-17 m on the chute where max|xi| = 4.3e-5 m)
    assert np.abs(raw.pair_xi + raw.pair_xi[rev]).max() <= 1e-9 * np.abs(raw.pair_xi).max()
    snap = read_time(case, e.name)
    assert snap.contacts.n * 2 == a.size == snap.metadata["n_pair_records"]
    pairs = {(min(i, j), max(i, j)) for i, j in zip(snap.contacts.i.tolist(), snap.contacts.j.tolist(), strict=True)}
    assert len(pairs) == snap.contacts.n  # each pair once, none lost
    # the snapshot's contact + wall forces summed per particle give OpenFOAM's f again
    f = np.zeros((snap.particles.n, 3))
    np.add.at(f, snap.contacts.i, snap.contacts.force)
    np.add.at(f, snap.contacts.j, -snap.contacts.force)
    np.add.at(f, snap.walls.i, snap.walls.force)
    assert raw.f is not None
    assert np.abs(f - raw.f).max() <= TOL * np.abs(raw.f).max()
    # branch vectors: minimum image, |b| < (d_i + d_j)/2 for every contact in the snapshot
    bl = np.linalg.norm(snap.contacts.branch, axis=1)
    d = snap.particles.diameter
    assert np.all(bl < 0.5 * (d[snap.contacts.i] + d[snap.contacts.j]))
    # wall branch = x - point, |branch| = r - overlap < r
    wb = np.linalg.norm(snap.walls.branch, axis=1)
    assert np.all(wb < 0.5 * d[snap.walls.i])


def test_periodic_contacts_present() -> None:
    """The chute has contacts across the cyclic x and z boundaries; their branch is the minimum image."""
    snap = read_time(DEMO, 5.0)
    x = snap.particles.position
    raw_d = x[snap.contacts.i] - x[snap.contacts.j]
    across = np.any(np.abs(raw_d - snap.contacts.branch) > 1e-9, axis=1)
    assert across.sum() > 10
    assert snap.periodic == (True, False, True)


def test_nsub_fitted_without_log(tmp_path: Path) -> None:
    case = copy_case(DEMO, tmp_path / "c")
    for log in case.glob("log.*"):
        log.unlink()
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        r = check_forces(case, 5.0)
    assert r["nsub"] == 2 and r["nsub_source"] == "fit" and r["rel"] <= TOL
    assert any("fitted" in str(x.message) for x in w)


def test_log_split_across_restarts(tmp_path: Path) -> None:
    """A log split into two files (as after a restart) still gives nSub for every time."""
    case = copy_case(DEMO, tmp_path / "c")
    log = case / "log.icoUncoupledKinematicParcelFoam"
    lines = log.read_text().splitlines(keepends=True)
    cut = next(i for i, ln in enumerate(lines) if ln.startswith("Time = 4.75"))
    (case / "log.run1").write_text("".join(lines[:cut]))
    (case / "log.run2").write_text("".join(lines[cut:]))
    log.unlink()
    fc = FoamCase(case)
    assert [fc.nsub_from_log(e) for e in fc.times] == [2, 2, 2, 2]
    shutil.rmtree(case / "4.25")
    assert list_times(case) == [4.5, 4.75, 5.0]


def test_cohesion_terms(tmp_path: Path) -> None:
    """Real solver run with cohesionEnergyDensity 5000 J/m^3 (fixture README): measured 1.5e-12;
    recomputing the same files as if cohesion were 0 gives 7.9e-2, so the cohesion terms are exercised."""
    case = COHESION
    r = check_forces(case, 0.08)
    assert r["rel"] <= TOL and r["rel_torque"] <= TOL
    no = copy_case(case, tmp_path / "c")
    props = no / "constant" / "kinematicCloudProperties"
    props.write_text(props.read_text().replace("cohesionEnergyDensity 5000;", "cohesionEnergyDensity 0;"))
    assert check_forces(no, 0.08)["rel"] > 1e-2


def test_truncated_log_block_is_not_trusted(tmp_path: Path) -> None:
    """A log block cut before its cloud evolution line does not count as covering that step."""
    case = copy_case(DEMO, tmp_path / "c")
    log = case / "log.icoUncoupledKinematicParcelFoam"
    lines = log.read_text().splitlines(keepends=True)
    k = next(i for i, ln in enumerate(lines) if ln.startswith("Time = 5\n"))
    log.write_text("".join(lines[: k + 1]))
    fc = FoamCase(case)
    assert fc.nsub_from_log(fc.entry(5.0)) is None
    assert fc.nsub_from_log(fc.entry(4.75)) == 2


def test_wall_velocity_from_0U(tmp_path: Path) -> None:
    """0/U boundary value of the wall patch is the wall velocity (noSlip -> 0). Synthetic edit of 0/U."""
    case = copy_case(SILO, tmp_path / "c")
    assert np.all(FoamCase(case).wall_velocity["walls"] == 0)
    u = case / "0" / "U"
    txt = u.read_text()
    u.write_text(re.sub(r"walls\s*\{[^}]*\}", "walls { type fixedValue; value uniform (0.1 0 0); }", txt))
    fc = FoamCase(case)
    np.testing.assert_array_equal(fc.wall_velocity["walls"], [0.1, 0, 0])
    # the real data were produced with a resting wall: a moving wall must spoil the agreement
    assert check_forces(case, 2.0)["rel"] > 1e-2
