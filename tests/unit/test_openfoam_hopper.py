"""OpenFOAM's own hopper tutorial (hopperInitialState: 3300 parcels, 4 processors, wallLocalSpringSliderDashpot
with two wall patches, nSub 16 at the written step): a slice of 259 parcels (whole contact clusters) of one
parallel run at t = 0.05 s, reconstructed twice from the same processor files, at writePrecision 15
(``hopper15``) and at the tutorial's 6 (``hopper6``). See make_hopper_fixture.py.

Measured: plain recovery vs OpenFOAM's f: 1.2e-10 (torque 1.6e-11) at 15 digits, 9.4e-2 (6.0e-3) at 6.
Reconciled from the 6-digit files: contact forces off the 15-digit recovery by 7.2e-7 of max|F| (plain:
4.4e-2), rms 4.7e-8 (plain 6.9e-3); sums meet the written f within 0.34 of its last digit.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from demcg.readers.openfoam import FoamCase, check_forces, read_raw, read_time
from openfoam_helpers import FIXTURES, copy_case

H15 = FIXTURES / "hopper15"
H6 = FIXTURES / "hopper6"


def test_precision_15_is_exact_with_both_wall_patches() -> None:
    r = check_forces(H15, 0.05)
    assert r["nsub"] == 16 and r["nsub_source"] == "log"
    assert r["rel"] <= 1e-8 and r["rel_torque"] <= 1e-8
    snap = read_time(H15, 0.05)
    assert snap.metadata["force_check"] == "passed" and snap.metadata["force_reconciled"] == "no"
    assert set(snap.metadata["wall_coeffs"]) == {"walls", "frontAndBack"}
    assert snap.metadata["wall_coeffs"]["walls"]["mu"] == 0.43 and snap.metadata["wall_coeffs"]["frontAndBack"]["mu"] == 0.1
    assert set(np.unique(snap.walls.wall).tolist()) == {0, 1}  # contacts on both patches


def test_the_walls_patch_coefficients_are_used(tmp_path: Path) -> None:
    case = copy_case(H15, tmp_path / "c")
    props = case / "constant" / "kinematicCloudProperties"
    txt = props.read_text()
    head, tail = txt.split("wallLocalSpringSliderDashpotCoeffs", 1)
    props.write_text(head + "wallLocalSpringSliderDashpotCoeffs" + tail.replace("youngsModulus   1e10;",
                                                                                 "youngsModulus   1e9;", 1))
    assert check_forces(case, 0.05)["rel"] > 1e-3


def test_precision_6_check_fails_and_says_why() -> None:
    r = check_forces(H6, 0.05)
    assert r["rel"] > 1e-2
    assert r["meta"]["force_check"].startswith("failed: the data are written with 6 significant digits")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        read_time(H6, 0.05, reconcile="off")
    assert any("writePrecision 12 to 15" in str(x.message) for x in w)


def test_precision_6_reconciled_against_the_15_digit_truth() -> None:
    truth = read_time(H15, 0.05, reconcile="off")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = read_time(H6, 0.05, reconcile="off")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = read_time(H6, 0.05)  # auto: the check fails, so it reconciles
    m = rec.metadata
    assert m["force_reconciled"] == "yes"
    assert m["force_reconcile_residual_force"] <= 1e-12 and m["force_reconcile_residual_torque"] <= 1e-12
    assert m["force_reconcile_slack_max_digits"] <= 1.0  # within the written digits of f and torque
    assert np.array_equal(truth.contacts.i, rec.contacts.i) and np.array_equal(truth.contacts.j, rec.contacts.j)
    F = np.abs(truth.contacts.force).max()
    e_plain = np.abs(plain.contacts.force - truth.contacts.force).max() / F
    e_rec = np.abs(rec.contacts.force - truth.contacts.force).max() / F
    assert e_plain > 1e-2 and e_rec * 1000 <= e_plain, (e_plain, e_rec)
    ew_plain = np.abs(plain.walls.force - truth.walls.force).max() / F
    ew_rec = np.abs(rec.walls.force - truth.walls.force).max() / F
    assert ew_rec * 10 <= ew_plain
    raw = read_raw(FoamCase(H6), FoamCase(H6).entry(0.05))
    f = np.zeros((rec.particles.n, 3))
    np.add.at(f, rec.contacts.i, rec.contacts.force)
    np.add.at(f, rec.contacts.j, -rec.contacts.force)
    np.add.at(f, rec.walls.i, rec.walls.force)
    assert raw.f is not None
    assert np.abs(f - raw.f).max() <= 1e-6 * np.abs(raw.f).max()


@pytest.mark.parametrize("mode", ["off", "on"])
def test_cli_check_forces(mode: str, capsys: pytest.CaptureFixture[str]) -> None:
    from demcg.cli import main

    rc = main(["info", str(H6), "--check-forces", "--reconcile", mode])
    out = capsys.readouterr()
    assert rc == 0
    assert "warning: t = 0.05: recovered forces differ from the written f by 9.36e-02" in out.err
    assert "writePrecision" in out.err
    if mode == "on":
        import json

        assert main(["info", str(H6), "--check-forces", "--reconcile", mode, "--json"]) == 0
        row = json.loads(capsys.readouterr().out)["check_forces"][0]
        assert row["force_reconciled"] == "yes" and row["force_reconcile_check_force"] <= 1e-6
