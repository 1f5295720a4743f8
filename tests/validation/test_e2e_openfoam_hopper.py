"""End to end: OpenFOAM's own hopper tutorial run the way its Allrun does, shortened for CI
(``tests/e2e/hopper_case.py``: the tutorial's mesh, models, both wall patches and 4-processor decomposition;
its 6 lowest rows of parcels, 276 of 3300; endTime 0.04 s; writePrecision 15), read with demcg directly from
the processor directories and after reconstructPar.

Checked at every written time with contacts (0.03 s: pair contacts, also across processors; 0.04 s: contacts
with both wall patches): the recovered contact forces summed per parcel reproduce OpenFOAM's written f and
torque to 1e-8 of max|f|; the decomposed and the reconstructed case give the same snapshot; the
``walls`` patch's own coefficients are the ones used (with its Young's modulus changed, the check fails).

Measured on this 2-core machine: the module takes ~2.5 min at load 6-8 (the solver 100-150 s of it), 4.5 min
in the whole suite at load 9 (setup 270 s).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from demcg.readers.openfoam import FoamCase, check_forces, read_raw, read_time

sys.path.insert(0, str(Path(__file__).parents[1] / "e2e"))
import hopper_case as hc  # noqa: E402

pytestmark = [
    pytest.mark.openfoam,
    pytest.mark.slow,
    pytest.mark.skipif(any(shutil.which(p) is None for p in hc.PROGRAMS) or not hc.TUTORIAL.is_dir(),
                       reason="OpenFOAM (blockMesh, decomposePar, icoUncoupledKinematicParcelFoam, reconstructPar, "
                              "mpirun) or the hopper tutorial (openfoam-examples) missing: ci/install_system.sh"),
]

TIMES = (0.03, 0.04)


@pytest.fixture(scope="module")
def cases(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("hopper")
    run = root / "run"
    n = hc.prepare(run, rows=6, end_time=0.04, write_interval=0.01)
    assert n == 276
    hc.allrun(run)
    dec = root / "decomposed"  # the processor directories only, as the run left them
    dec.mkdir()
    for name in ("constant", "system", "0"):
        shutil.copytree(run / name, dec / name)
    shutil.copy(run / f"log.{hc.SOLVER}", dec)
    for k in range(4):
        shutil.copytree(run / f"processor{k}", dec / f"processor{k}")
    hc.reconstruct(run)
    return {"decomposed": dec, "reconstructed": run}


@pytest.mark.parametrize("kind", ["decomposed", "reconstructed"])
def test_forces_match_the_written_f_and_torque(cases: dict[str, Path], kind: str) -> None:
    case = cases[kind]
    assert FoamCase(case).decomposed == (kind == "decomposed")
    for t in TIMES:
        r = check_forces(case, t)
        assert r["nsub_source"] == "log" and r["n"] == 276
        assert r["rel"] <= 1e-8 and r["rel_torque"] <= 1e-8, (t, r["rel"], r["rel_torque"])
        snap = read_time(case, t)
        assert snap.metadata["force_check"] == "passed" and snap.metadata["force_reconciled"] == "no"
    s3, s4 = read_time(case, 0.03), read_time(case, 0.04)
    assert s3.contacts.i.size >= 100
    proc = np.floor(s3.particles.position[:, 0] / 0.075).astype(int)  # simple (4 1 1): 5 of the 20 cells in x each
    assert np.sum(proc[s3.contacts.i] != proc[s3.contacts.j]) >= 3  # partners on other processors
    assert set(np.unique(s4.walls.wall).tolist()) == {0, 1} and s4.wall_names == ("walls", "frontAndBack")
    raw = read_raw(FoamCase(case), FoamCase(case).entry(0.03))
    assert np.unique(raw.orig_id).size < raw.n  # origIds repeat across processors


def test_decomposed_equals_reconstructed(cases: dict[str, Path]) -> None:
    for t in TIMES:
        a, b = read_time(cases["decomposed"], t), read_time(cases["reconstructed"], t)
        oa, ob = np.argsort(a.particles.id), np.argsort(b.particles.id)
        assert np.array_equal(a.particles.id[oa], b.particles.id[ob])
        # reconstructPar rewrites the positions from the barycentric coordinates: the last of 15 digits moves
        np.testing.assert_allclose(a.particles.position[oa], b.particles.position[ob], rtol=0, atol=1e-14)
        ka = {(int(a.particles.id[i]), int(a.particles.id[j])): f for i, j, f in zip(a.contacts.i, a.contacts.j, a.contacts.force, strict=True)}
        kb = {(int(b.particles.id[i]), int(b.particles.id[j])): f for i, j, f in zip(b.contacts.i, b.contacts.j, b.contacts.force, strict=True)}
        assert ka.keys() == kb.keys() and len(ka) == a.contacts.i.size
        scale = np.abs(a.contacts.force).max(initial=1.0)
        assert all(np.abs(ka[k] - kb[k]).max() <= 1e-8 * scale for k in ka)


def test_the_walls_patch_coefficients_are_used(cases: dict[str, Path], tmp_path: Path) -> None:
    """With the ``walls`` patch's Young's modulus changed in constant/, its contact no longer reproduces f.
    (The ``frontAndBack`` contacts of this short run carry no force: the parcels sit at z = 0.0032 m, one
    radius from the front wall, and do not move in z; its records are read, its coefficients kept.)"""
    case = tmp_path / "c"
    shutil.copytree(cases["reconstructed"], case, ignore=shutil.ignore_patterns("processor*"))
    props = case / "constant" / "kinematicCloudProperties"
    head, tail = props.read_text().split("wallLocalSpringSliderDashpotCoeffs", 1)
    before, block = tail.split("walls\n", 1)
    assert "youngsModulus   1e10;" in block.split("}", 1)[0]
    props.write_text(head + "wallLocalSpringSliderDashpotCoeffs" + before + "walls\n"
                     + block.replace("youngsModulus   1e10;", "youngsModulus   1e9;", 1))
    assert check_forces(case, 0.04)["rel"] > 1e-6
    assert check_forces(cases["reconstructed"], 0.04)["rel"] <= 1e-8
    snap = read_time(cases["reconstructed"], 0.04)
    assert snap.metadata["wall_coeffs"]["walls"]["mu"] == 0.43 and snap.metadata["wall_coeffs"]["frontAndBack"]["mu"] == 0.1
    fab = snap.walls.wall == 1
    assert fab.sum() >= 10 and np.abs(snap.walls.force[fab]).max() <= 1e-12
