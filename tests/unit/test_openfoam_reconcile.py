"""The force check of every OpenFOAM read and the reconciliation of the recovered contact forces.

Known answers: the fixtures are real runs written with writePrecision 15, where the plain recovery is exact
(check <= 2.1e-9). Rounding every written number of such a time to 6 significant digits in memory (as
``writePrecision 6`` would have written it; synthetic rounding of real data) gives a case whose true contact
forces are known: the recovery from the 15-digit files.

Measured (silo t = 2, 624 parcels, 1041 pairs, 68 wall contacts, rounded to 6 digits):
plain recovery: check 1.28 of max|f|, contact forces off the truth by 9.0e-3 of max|F| (rms 8.4e-4);
reconciled: sums meet the (slightly moved) written f and torque to 3e-14, forces off by 4.4e-5 (rms 6.5e-6).
Cohesion fixture (t = 0.08): 6.5e-4 -> 2.2e-5 (rms 1.3e-4 -> 2.4e-6).
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from demcg.errors import InputError
from demcg.readers.openfoam import FoamCase, read_raw, read_time, recover
from demcg.readers.openfoam import check as ck
from demcg.readers.openfoam import reconcile as rc
from demcg.readers.openfoam.cloud import assign_walls
from demcg.readers.openfoam.forces import PairState, contact_model, pair_force, pair_force_jacobian
from openfoam_helpers import COHESION, SILO, copy_case


def _round(a: np.ndarray, p: int) -> np.ndarray:
    return np.array([float(f"{v:.{p}g}") for v in np.asarray(a, float).ravel()]).reshape(np.shape(a))


def _setup(case: Path, t: float) -> tuple:
    fc = FoamCase(case)
    e = fc.entry(t)
    raw = read_raw(fc, e)
    model = contact_model(fc.cloud_properties, fc.wall_patches, fc.root / "constant" / "kinematicCloudProperties")
    dt_s = fc.delta_t(e) / fc.nsub_from_log(e)  # type: ignore[operator]
    widx = assign_walls(fc, raw.x[raw.wall_owner] + raw.wall_prel)
    return fc, e, raw, model, dt_s, widx


def _rounded(raw, p: int):  # type: ignore[no-untyped-def]
    return replace(raw, x=_round(raw.x, p), U=_round(raw.U, p), L=_round(raw.L, p), f=_round(raw.f, p),
                   torque=_round(raw.torque, p), pair_xi=_round(raw.pair_xi, p), wall_prel=_round(raw.wall_prel, p),
                   wall_xi=_round(raw.wall_xi, p), d=_round(raw.d, p))


def test_digits_and_units() -> None:
    assert rc.digits_needed(np.array([0.123456, 1.5, -2.0])) == 6
    assert rc.digits_needed(np.array([0.1 + 0.2])) == 17
    np.testing.assert_allclose(rc.unit_in_last_digit(np.array([0.304736, 5.0e-6, 0.0]), 6), [1e-6, 1e-11, 0.0])
    fc, e, raw, *_ = _setup(SILO, 2.0)
    assert ck.precision(fc, raw) == (15, 15)


def test_pair_jacobian_matches_the_model_and_finite_differences() -> None:
    """The smooth pair model equals pair_force at the written state and its derivative is right."""
    fc, e, raw, model, dt_s, widx = _setup(SILO, 2.0)
    plain = recover(raw, fc, model, dt_s, wall_index=widx)
    inp = ck.inputs(fc, raw, plain, dt_s, model)
    keep, _ = rc.unique_pairs(inp.pair_owner, inp.pair_other)
    st = rc._pair_state(inp, keep, model)
    a, b = inp.pair_owner[keep], inp.pair_other[keep]
    r = inp.x[a] - inp.x[b] + inp.pair_shift[keep]
    F, tA, tB, dF, dtA, _ = pair_force_jacobian(r, st, model.pair, np.zeros(a.size))
    scale = np.abs(F).max()
    assert np.abs(F - plain.pair_force[keep]).max() <= 1e-14 * scale
    assert np.abs(tA - plain.pair_torque[keep]).max() <= 1e-14 * np.abs(tA).max()
    rng = np.random.default_rng(3)
    v = rng.standard_normal(r.shape) * 1e-10
    Fp = pair_force_jacobian(r + v, st, model.pair, np.zeros(a.size))
    Fm = pair_force_jacobian(r - v, st, model.pair, np.zeros(a.size))
    lin = np.einsum("ijk,ik->ij", dF, v)
    assert np.abs((Fp[0] - Fm[0]) / 2 - lin).max() <= 1e-6 * np.abs(lin).max()
    lin_t = np.einsum("ijk,ik->ij", dtA, v)
    assert np.abs((Fp[1] - Fm[1]) / 2 - lin_t).max() <= 1e-6 * np.abs(lin_t).max()
    assert isinstance(st, PairState) and pair_force is not None


def test_auto_leaves_exact_forces_alone() -> None:
    """Precision-15 data pass the check: auto does not touch them (bit-identical to off)."""
    auto = read_time(SILO, 2.0)
    off = read_time(SILO, 2.0, reconcile="off")
    assert auto.metadata["force_check"] == "passed" and auto.metadata["force_reconciled"] == "no"
    assert auto.metadata["force_check_force"] <= 1e-8 and auto.metadata["force_check_precision"] == 15
    np.testing.assert_array_equal(auto.contacts.force, off.contacts.force)
    np.testing.assert_array_equal(auto.walls.force, off.walls.force)


def test_on_with_exact_data_changes_little_and_meets_the_sums() -> None:
    on = read_time(SILO, 2.0, reconcile="on")
    off = read_time(SILO, 2.0, reconcile="off")
    m = on.metadata
    assert m["force_reconciled"] == "yes"
    assert m["force_reconcile_check_force"] <= 1e-12 and m["force_reconcile_check_torque"] <= 1e-12
    scale = np.abs(off.contacts.force).max()
    assert np.abs(on.contacts.force - off.contacts.force).max() <= 1e-6 * scale
    f = np.zeros((on.particles.n, 3))
    np.add.at(f, on.contacts.i, on.contacts.force)
    np.add.at(f, on.contacts.j, -on.contacts.force)
    np.add.at(f, on.walls.i, on.walls.force)
    raw = read_raw(FoamCase(SILO), FoamCase(SILO).entry(2.0))
    assert np.abs(f - raw.f).max() <= 1e-12 * np.abs(raw.f).max()


@pytest.mark.parametrize(("case", "t", "gain"), [(SILO, 2.0, 50.0), (COHESION, 0.08, 10.0)], ids=["silo", "cohesion"])
def test_rounded_to_6_digits_reconciles_towards_the_truth(case: Path, t: float, gain: float) -> None:
    fc, e, raw, model, dt_s, widx = _setup(case, t)
    truth = recover(raw, fc, model, dt_s, wall_index=widx)
    low = _rounded(raw, 6)
    plain = recover(low, fc, model, dt_s, wall_index=widx)
    res = rc.solve(ck.inputs(fc, low, plain, dt_s, model), model, 6, fc.root, fc.empty_axis)
    r = res.report
    assert r["residual_force"] <= 1e-12 and r["residual_torque"] <= 1e-12  # exact to round-off
    assert r["slack_max_digits"] <= rc.SLACK_MAX and r["position_shift_max_digits"] <= rc.SHIFT_MAX
    s, tq = np.zeros_like(low.f), np.zeros_like(low.f)
    np.add.at(s, low.pair_owner, res.pair_force)
    np.add.at(s, low.wall_owner, res.wall_force)
    np.add.at(tq, low.pair_owner, res.pair_torque)
    np.add.at(tq, low.wall_owner, res.wall_torque)
    # the sums meet the written (6-digit) f within its last digit: the rounding is all they may differ by
    ulp = rc.unit_in_last_digit(low.f, 6)
    assert np.all(np.abs(s - low.f) <= rc.SLACK_MAX * np.maximum(ulp, 1e-12 * np.abs(low.f).max()))
    F = np.abs(truth.pair_force).max()
    err_plain = np.abs(plain.pair_force - truth.pair_force).max() / F
    err_rec = np.abs(res.pair_force - truth.pair_force).max() / F
    assert err_rec * gain <= err_plain, (err_plain, err_rec)


def test_fails_loudly_when_the_data_cannot_be_reconciled() -> None:
    """A written f that no contact force can give (one parcel's f doubled) is refused, not absorbed."""
    fc, e, raw, model, dt_s, widx = _setup(SILO, 2.0)
    bad = raw.f.copy()  # type: ignore[union-attr]
    k = int(np.argmax(np.linalg.norm(bad, axis=1)))
    bad[k] *= 2.0
    raw2 = replace(raw, f=bad)
    plain = recover(raw2, fc, model, dt_s, wall_index=widx)
    with pytest.raises(rc.ReconcileError, match="cannot reconcile"):
        rc.solve(ck.inputs(fc, raw2, plain, dt_s, model), model, 15, fc.root, fc.empty_axis)


def test_missing_collision_records(tmp_path: Path) -> None:
    """f written but no collision records (reconstructPar without -lagrangianFields): auto refuses with the
    cause, off warns and names it."""
    case = copy_case(SILO, tmp_path / "c")
    for p in (case / "2" / "lagrangian" / "kinematicCloud").glob("collisionRecords*"):
        p.unlink()
    with pytest.raises(InputError, match="lagrangianFields"):
        read_time(case, 2.0)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        snap = read_time(case, 2.0, reconcile="off")
    assert snap.contacts.n == 0 and snap.metadata["force_check"].startswith("failed")
    assert any("lagrangianFields" in str(x.message) for x in w)


def test_bad_mode() -> None:
    from demcg.errors import ParameterError

    with pytest.raises(ParameterError, match="reconcile must be one of"):
        read_time(SILO, 2.0, reconcile="sometimes")
