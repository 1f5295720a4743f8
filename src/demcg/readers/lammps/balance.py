"""The force balance of every LAMMPS/LIGGGHTS snapshot whose particle dump has ``fx fy fz``.

The dumped per-particle force is the total force the program integrated (pair contacts, walls, gravity and
any other force fix). demcg compares it with what it read: the sum of the pair contact forces on each
particle, plus its wall contacts and ``m g``. The result goes into the snapshot metadata (scalars and strings):

``force_balance``            ``"exact"`` (max residual <= 1e-6 of the force scale), ``"off"``, or
                             ``"unchecked"`` (no ``fx fy fz`` columns)
``force_balance_error``      max_i |F_i - m_i g - sum_c f_c - sum_w f_w| / scale; scale = the largest dumped
                             force, contact force or weight
``force_balance_particles``  particles whose residual exceeds 1e-6 of the scale, ``"k of N"``
``force_balance_cause``      the likely cause, in words (only when ``off``)
``force_balance_held``       particles left out: dumped force exactly zero and no contact read (held by a fix,
                             e.g. LIGGGHTS ``insert/stream`` while inserting; only when there are such)

Above :data:`WARN` (1e-2) of the scale, or whenever pair rows of touching pairs carry zero force, a one-line
warning names the likely cause: one per reading of a series (:class:`BalanceWarnings`: the worst snapshot, and
how many of the snapshots read exceeded), the per-snapshot numbers staying in each snapshot's metadata. The causes, measured on LAMMPS 29 Sep 2021's own examples:

* pair/local rows zeroed: ``pair_style granular`` with ``jkr`` writes many touching pairs (overlap > 0) with
  zero force and a zero branch vector (``examples/granular/in.pour.flatwall``: 1201 of 10925 rows), and
  drops stretched cohesive pairs; the contact virial is then wrong by a factor 2-3;
* wall forces absent from the files (``fix wall/gran`` without ``contacts``, LIGGGHTS primitive walls);
* forces re-evaluated after the step: ``compute pair/local`` evaluates the forces again with the
  end-of-step velocities (a dump on a run's first step balances to round-off; later steps do not).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...snapshot import Contacts, Particles, Walls

FloatArray = NDArray[np.float64]

__all__ = ["EXACT", "WARN", "BalanceWarnings", "zero_force_rows", "check_balance", "missing_walls"]

EXACT = 1e-6  #: residual / scale at or below which the balance is exact
WARN = 1e-2  #: residual / scale above which a warning is printed


@dataclass
class BalanceWarnings:
    """The force-balance warnings of the snapshots of one reading, said once (:meth:`flush`): the worst
    snapshot's numbers and cause, with how many of the snapshots read exceeded :data:`WARN` (or had zeroed rows).

    ``off`` holds ``(error, time, message)`` of each snapshot to warn about, ``walls`` the message about wall forces
    in no file of the snapshots without ``fx fy fz`` (said once too), ``read`` the number of snapshots checked.
    """

    off: list[tuple[float, float, str]] = field(default_factory=list)
    walls: str | None = None
    read: int = 0

    def flush(self) -> None:
        """Warn (once) about what was collected, and forget it."""
        if self.walls:
            warnings.warn(self.walls, stacklevel=3)
        if self.off:
            err, t, msg = max(self.off, key=lambda x: x[0])
            if self.read > 1:
                src, _, rest = msg.partition(": dumped particle forces differ")
                head, _, cause = rest.partition("): ")
                msg = (f"{src}: dumped particle forces differ{head}) at t = {t:g}, the worst of {len(self.off)} of "
                       f"the {self.read} snapshots read above {WARN:g} (each snapshot's force_balance_error in its "
                       f"metadata): {cause}")
            warnings.warn(msg, stacklevel=3)
        self.off, self.walls, self.read = [], None, 0


def zero_force_rows(force: FloatArray, overlap: FloatArray) -> NDArray[np.bool_]:
    """Rows of touching pairs (overlap > 0 [m]) whose force is exactly zero: forces the file does not hold."""
    return np.all(force == 0.0, axis=1) & (overlap > 0.0)


def _residual(p: Particles, c: Contacts, w: Walls, g: FloatArray | None,
              total: FloatArray) -> tuple[FloatArray, float]:
    """Per-particle residual forces [N] and the force scale [N]."""
    summed = np.zeros((p.n, 3))
    for ax in range(3):  # np.bincount: ~10x np.add.at (the sums of a particle's contacts in the same order)
        summed[:, ax] = (np.bincount(c.i, c.force[:, ax], p.n) - np.bincount(c.j, c.force[:, ax], p.n)
                         + np.bincount(w.i, w.force[:, ax], p.n))
    weight = p.mass[:, None] * (np.zeros(3) if g is None else g)
    res = total - weight - summed
    parts = [np.abs(total).max(initial=0.0), np.abs(c.force).max(initial=0.0), np.abs(w.force).max(initial=0.0),
             np.abs(weight).max(initial=0.0)]
    return res, float(max(parts))


def _held(p: Particles, c: Contacts, w: Walls, total: FloatArray) -> NDArray[np.bool_]:
    """Particles whose dumped force is exactly zero and that touch nothing read: held by a fix, not integrated
    under the forces (LIGGGHTS ``fix insert/stream`` moves the particles it is inserting at a constant velocity
    with f = 0, measured on the chute_wear tutorial); left out of the check (``force_balance_held`` counts them)."""
    held = np.all(total == 0.0, axis=1)
    held[c.i] = False
    held[c.j] = False
    held[w.i] = False
    return held


def check_balance(p: Particles, c: Contacts, w: Walls, g: FloatArray | None, total: FloatArray | None,
                  zeroed: int, missing_walls: str | None, source: str, time: float = 0.0,
                  said: BalanceWarnings | None = None) -> dict[str, Any]:
    """The ``force_balance*`` metadata of one snapshot at ``time`` (see the module docstring); above :data:`WARN`
    a warning, collected in ``said`` (said once for the series by its :meth:`~BalanceWarnings.flush`), else at once.

    ``total`` is the dumped (N, 3) force [N] (None without ``fx fy fz``), ``zeroed`` the number of touching
    pair rows with zero force, ``missing_walls`` a description of walls the input has but the files do not.
    """
    now = said is None
    said = BalanceWarnings() if said is None else said
    out = _balance(p, c, w, g, total, zeroed, missing_walls, source, time, said)
    if now:
        said.flush()
    return out


def _balance(p: Particles, c: Contacts, w: Walls, g: FloatArray | None, total: FloatArray | None, zeroed: int,
             missing_walls: str | None, source: str, time: float, said: BalanceWarnings) -> dict[str, Any]:
    """:func:`check_balance`, its warnings collected in ``said``."""
    if total is None:
        if missing_walls and said.walls is None:
            said.walls = f"{source}: wall forces not in the files ({missing_walls}): no wall stress"
        return {"force_balance": "unchecked"}
    said.read += 1
    res, scale = _residual(p, c, w, g, total)
    mag = np.linalg.norm(res, axis=1)
    held = _held(p, c, w, total)
    mag[held] = 0.0
    err = float(mag.max(initial=0.0) / scale) if scale > 0 else 0.0
    off = int(np.count_nonzero(mag > EXACT * scale))
    out: dict[str, Any] = {"force_balance": "exact" if err <= EXACT and not zeroed else "off",
                           "force_balance_error": err, "force_balance_particles": f"{off} of {p.n}"}
    if held.any():
        out["force_balance_held"] = int(held.sum())
    if out["force_balance"] == "exact":
        return out
    causes = []
    if zeroed:
        causes.append(f"{zeroed} pair rows of touching pairs carry zero force (LAMMPS's compute pair/local "
                      "zeroes the rows of pair_style granular jkr contacts): the contact stress misses their "
                      "forces; use the per-particle stress (compute stress/atom, field sigma_atom)")
    if missing_walls:
        causes.append(f"wall forces not in the files ({missing_walls}): no wall stress")
    if g is None and p.n:
        causes.append("gravity unknown (no fix gravity in the log/input; give gravity=)")
    if not causes:
        causes.append("contact forces re-evaluated after the step by compute pair/local (dumps on a run's "
                      "first step balance to round-off), or pairs missing from the contact file")
    out["force_balance_cause"] = "; ".join(causes)
    if err > WARN or zeroed:
        said.off.append((err, time, f"{source}: dumped particle forces differ from the contacts read by {err:.2g} of "
                                    f"the largest force ({off} of {p.n} particles): {out['force_balance_cause']}"))
    return out


def missing_walls(fixes: dict[str, list[str]], read_fixes: set[str], wall_file: bool) -> str | None:
    """The granular walls of the log/input whose forces no file read holds, in words (None if none).

    ``fixes`` maps fix ids to their words (``group style args...``); ``read_fixes`` are the ids whose per-atom
    ``f_ID[1..8]`` columns were read, ``wall_file`` whether a wall ``dump local`` file was. LIGGGHTS primitive
    walls (``wall/gran ... primitive``) cannot be dumped by any compute; LAMMPS's ``fix wall/gran`` and
    ``wall/gran/region`` write theirs only with ``contacts`` (per-atom columns in the particle dump).
    """
    out = []
    for fid, a in fixes.items():
        style = a[1] if len(a) > 1 else ""
        if not style.startswith("wall/gran") or fid in read_fixes:
            continue
        if "primitive" in a:
            out.append(f"fix {fid}: LIGGGHTS primitive wall, which no compute can dump")
        elif "mesh" in a or "meshes" in a:
            if not wall_file:
                out.append(f"fix {fid}: mesh wall without a compute wall/gran/local dump")
        elif "contacts" not in a:
            out.append(f"fix {fid}: {style} without the 'contacts' keyword")
        else:
            out.append(f"fix {fid}: its f_{fid}[1..8] columns are not in the particle dump")
    return "; ".join(out) or None
