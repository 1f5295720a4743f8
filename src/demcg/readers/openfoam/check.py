"""The force check of every OpenFOAM read: the recovered contact forces summed per parcel against the
written ``f`` and ``torque``, what explains a mismatch, and the reconciliation when it is asked for.

The result goes into the snapshot metadata (``force_check_*``, ``force_reconcile*`` keys, scalars and
strings, which every output writes), and a failed check that was not reconciled is a warning.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from ...errors import ParameterError
from ...snapshot import minimum_image
from . import reconcile as rc

if TYPE_CHECKING:
    from .case import FoamCase, TimeEntry
    from .cloud import RawCloud, Recovered
    from .forces import ContactModel

THRESHOLD = 1e-6  #: max|sum - f| / max|f| above which the check fails
MODES = ("auto", "on", "off")
FIX = "set writePrecision 12 to 15 in system/controlDict (and writeFormat binary or ascii) and rerun"


def check_mode(reconcile: str | bool | None) -> str:
    """``reconcile=`` as one of :data:`MODES` (``True``/``False`` are ``on``/``off``; ``None`` is ``auto``)."""
    if reconcile is None:
        return "auto"
    if isinstance(reconcile, bool):
        return "on" if reconcile else "off"
    m = str(reconcile).strip().lower()
    if m not in MODES:
        raise ParameterError(f"reconcile must be one of {', '.join(MODES)}, got {reconcile!r}")
    return m


def rel_error(s: np.ndarray, f: np.ndarray | None, floor: float = 0.0) -> float | None:
    """max|s - f| / max(max|f|, floor) (None without ``f``)."""
    if f is None:
        return None
    scale = max(float(np.abs(f).max()) if f.size else 0.0, floor)
    if scale == 0.0:
        return 0.0 if not s.size or float(np.abs(s).max()) == 0.0 else float("inf")
    return float(np.abs(s - f).max() / scale)


def precision(case: FoamCase, raw: RawCloud) -> tuple[int, int | None]:
    """Significant digits of the written data (from the digits of positions and f) and controlDict's
    ``writePrecision`` (None if absent)."""
    digits = max(rc.digits_needed(raw.x), rc.digits_needed(raw.f) if raw.f is not None else 1)
    wp = case.control_dict.get("writePrecision")
    try:
        cd = int(wp) if wp is not None else None
    except (TypeError, ValueError):
        cd = None
    return digits, cd


def _missing(case: FoamCase, e: TimeEntry) -> list[str]:
    """Cloud files of this time that the force recovery would need but are absent."""
    out = []
    for name in ("angularMomentum", "torque", "collisionRecordsPairData", "collisionRecordsWallPRel"):
        if not all((d / "lagrangian" / case.cloud / name).is_file() for d in e.dirs):
            out.append(name)
    return out


def diagnose(case: FoamCase, e: TimeEntry, raw: RawCloud, rel: float, digits: int, nsub: tuple[int, str],
             refit: Any = None) -> str:
    """The cause of a failed check and its fix, as one phrase."""
    miss = _missing(case, e)
    if any(m.startswith("collisionRecords") for m in miss):
        return (f"collision record files missing ({', '.join(m for m in miss if m.startswith('collision'))}): "
                "reconstructPar needs -lagrangianFields with the collisionRecords* fields")
    if "angularMomentum" in miss:
        return "angularMomentum missing (rotation taken as zero): keep it in the output"
    if digits <= 10:
        return f"the data are written with {digits} significant digits (writePrecision {digits}): {FIX}"
    if refit is not None:
        best, err = refit()
        if best != nsub[0] and err < 0.1 * rel:
            return (f"nSub = {nsub[0]} ({nsub[1]}) does not match: nSub = {best} reproduces f to {err:.1e}; "
                    "pass nsub= / --nsub, or keep the solver log beside the case")
    return "unexplained: check the contact model coefficients in constant/ against the run"


def inputs(case: FoamCase, raw: RawCloud, rec: Recovered, dt_s: float, model: ContactModel) -> rc.Inputs:
    """What :func:`.reconcile.solve` needs, from the read cloud and its plain recovery."""
    assert raw.f is not None and raw.torque is not None
    m = raw.mass
    U = raw.U - 0.5 * dt_s * raw.f / m[:, None]
    om = (raw.L - 0.5 * dt_s * raw.torque) / (0.1 * m * raw.d**2)[:, None]
    a, b = raw.pair_owner, raw.pair_other
    d0 = raw.x[a] - raw.x[b]
    shift = minimum_image(d0, case.bounds[1] - case.bounds[0], case.periodic) - d0
    wd = raw.d[raw.wall_owner]
    if model.wall_use_equivalent_size:
        wd = wd * np.cbrt(raw.n_particle[raw.wall_owner] * model.wall_volume_factor)
    return rc.Inputs(raw.x, raw.d, m, U, om, raw.f, raw.torque, a, b, raw.pair_xi, shift, rec.pair_force,
                     rec.pair_overlap, raw.wall_owner, raw.wall_prel, rec.wall_force, rec.wall_torque, wd,
                     raw.n_particle)


def check_and_reconcile(case: FoamCase, e: TimeEntry, raw: RawCloud, rec: Recovered, model: ContactModel,
                        dt_s: float, nsub: tuple[int, str], mode: str, refit: Any = None
                        ) -> tuple[Recovered, dict[str, Any]]:
    """Check the recovered forces against the written f and torque and reconcile them (``mode`` auto: when
    the check fails; on: always; off: never). Returns the forces to use and the metadata."""
    from dataclasses import replace

    meta: dict[str, Any] = {"force_reconcile_mode": mode}
    if raw.f is None:
        meta.update(force_check="not possible: no f file", force_reconciled="no")
        return rec, meta
    s, t = rec.per_parcel(raw)
    # errors relative to max|f|, or to the largest parcel weight when all contact forces are smaller
    # (before the first real contact f is round-off, ~1e-17 N, and so is its relative error's scale)
    wmax = float(raw.mass.max(initial=0.0)) * float(np.linalg.norm(case.gravity)) if case.gravity is not None else 0.0
    rmax = 0.5 * float(raw.d.max(initial=0.0))
    rel_f = float(rel_error(s, raw.f, wmax) or 0.0)
    rel_t = rel_error(t, raw.torque, wmax * rmax)
    digits, cd = precision(case, raw)
    meta.update(force_check_force=rel_f, force_check_precision=digits)
    if rel_t is not None:
        meta["force_check_torque"] = rel_t
    if cd is not None:
        meta["force_check_controlDict_writePrecision"] = cd
    ok = rel_f <= THRESHOLD and (rel_t is None or rel_t <= THRESHOLD)
    cause = "" if ok else diagnose(case, e, raw, max(rel_f, rel_t or 0.0), digits, nsub, refit)
    meta["force_check"] = "passed" if ok else f"failed: {cause}"
    if mode == "off" or (mode == "auto" and ok) or raw.torque is None:
        meta["force_reconciled"] = "no"
        if not ok:
            warnings.warn(f"{raw.source}: recovered contact forces differ from the written f by "
                          f"{rel_f:.2e} of max|f| (torque {rel_t if rel_t is not None else float('nan'):.2e}) at "
                          f"t = {e.name}: {cause}" + ("" if mode == "off" else "; reconcile='on' cannot run "
                                                      "without the torque file"), stacklevel=3)
        return rec, meta
    res = rc.solve(inputs(case, raw, rec, dt_s, model), model, digits, raw.source, case.empty_axis)
    meta["force_reconciled"] = "yes"
    meta.update({f"force_reconcile_{k}": v for k, v in res.report.items()})
    if not ok:
        r = res.report
        warnings.warn(f"{raw.source}: recovered contact forces differ from the written f by {rel_f:.2e} of max|f| "
                      f"at t = {e.name} ({cause}); reconciled with the written f and torque (contact forces "
                      f"changed by up to {r['force_change_max']:.2e} of max|F|, rms {r['force_change_rms']:.2e}; "
                      f"at least {r['undetermined_at_least']} of {r['force_unknowns']} contact-force components "
                      f"not fixed by the sums)", stacklevel=3)
    new = replace(rec, pair_force=res.pair_force, pair_torque=res.pair_torque, wall_force=res.wall_force,
                  wall_torque=res.wall_torque)
    return new, meta


def no_records(case: FoamCase, e: TimeEntry, raw: RawCloud, mode: str) -> dict[str, Any]:
    """The check of a time whose parcels have a written f but no contact record at all: refused when a
    reconciliation is asked for (auto, on), a warning otherwise."""
    assert raw.f is not None
    digits, _ = precision(case, raw)
    cause = diagnose(case, e, raw, 1.0, digits, (0, "none"))
    msg = f"parcels have a written f (max {float(np.abs(raw.f).max()):.3g} N) but no contact record: {cause}"
    if mode != "off":
        raise rc.ReconcileError(raw.source, msg + " (read with reconcile='off' to accept zero contact forces)")
    warnings.warn(f"{raw.source}: {msg}", stacklevel=3)
    return {"force_reconcile_mode": mode, "force_check_force": 1.0, "force_check_precision": digits,
            "force_check": f"failed: {cause}", "force_reconciled": "no"}
