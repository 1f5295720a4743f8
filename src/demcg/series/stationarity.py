"""Is a time average over a steady state? The drift of the bulk motion across the averaging window.

A time average stands for the steady flow only when the flow is steady over the window. :class:`Drift` records,
per snapshot, the kinetic energy ``sum m |v|^2 / 2`` and the mass-weighted mean velocity of the moving (not
fixed) particles; :meth:`Drift.check` fits a straight line to each against time and calls the series **not
stationary** when the change across the window (slope x window) is larger than its own standard error by more
than the two-sided 1 % point of Student's t (n - 2 degrees of freedom): a trend the fluctuations cannot explain.
A steady series (fluctuations only) passes 99 % of the time; a chute still accelerating does not. It needs at
least 4 snapshots (fewer: not tested, and said so).

Units: the run's (J and m/s for SI runs); drifts are also given relative to the window's mean.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..snapshot import Snapshot

__all__ = ["Drift", "Stationarity", "MIN_SNAPSHOTS", "checked_metadata"]

#: the fewest snapshots whose drift is tested (two for the line, two degrees of freedom)
MIN_SNAPSHOTS = 4
#: two-sided significance of a drift
ALPHA = 0.01


@dataclass(frozen=True)
class Stationarity:
    """The verdict of :meth:`Drift.check`.

    Attributes
    ----------
    stationary:
        ``False`` when some quantity drifts significantly; ``None`` with too few snapshots to tell.
    drifts:
        Per quantity (``"kinetic_energy"``, ``"u_x"``, ...): ``(change across the window, its standard error,
        the window's mean)``.
    drifting:
        The quantities that drift.
    window:
        First and last time of the series.
    """

    stationary: bool | None
    drifts: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    drifting: tuple[str, ...] = ()
    window: tuple[float, float] = (math.nan, math.nan)
    n: int = 0

    def message(self) -> str | None:
        """One warning line when the series is not stationary, else ``None``."""
        if self.stationary is not False:
            return None
        parts = []
        for name in self.drifting:
            change, se, mean = self.drifts[name]
            rel = f" ({100 * change / abs(mean):+.1f} %)" if mean != 0 else ""
            parts.append(f"{name} changes by {change:+.3g}{rel} +- {se:.2g}")
        t0, t1 = self.window
        return (f"the series is not stationary over t = {t0:g} .. {t1:g} ({self.n} snapshots): "
                + "; ".join(parts) + ": its time average mixes states; use --time-smooth (or a later window)")

    def metadata(self) -> dict[str, Any]:
        """What the output's metadata records: ``stationary`` (1, 0 or ``untested``) and each drift."""
        meta: dict[str, Any] = {"stationary": "untested" if self.stationary is None else int(self.stationary)}
        for name, (change, se, _mean) in self.drifts.items():
            meta[f"drift_{name}"] = [change, se]
        return meta


class Drift:
    """Per-snapshot kinetic energy and mean velocity of the moving particles, merged across blocks of a series."""

    def __init__(self) -> None:
        self.records: list[tuple[float, float, float, float, float]] = []

    def add(self, snap: Snapshot) -> None:
        """Record ``snap`` (time, kinetic energy, mean velocity); snapshots without time or moving mass are skipped."""
        p = snap.particles
        if snap.time is None or p.n == 0:
            return
        moving = ~np.asarray(p.fixed, dtype=bool)
        m = p.mass[moving]
        total = float(np.sum(m))
        if not total > 0:
            return
        v = p.velocity[moving]
        ke = 0.5 * float(np.sum(m * np.einsum("ij,ij->i", v, v)))
        u = np.sum(m[:, None] * v, axis=0) / total
        self.records.append((float(snap.time), ke, float(u[0]), float(u[1]), float(u[2])))

    def merge(self, other: Drift) -> None:
        """Add the records of ``other`` (another block of the same series)."""
        self.records.extend(other.records)

    def check(self) -> Stationarity:
        """The drift of each quantity across the window and the verdict (see the module docstring)."""
        from scipy.stats import t as t_dist

        rec = np.array(sorted(self.records), dtype=np.float64).reshape(-1, 5)
        n = rec.shape[0]
        if n < MIN_SNAPSHOTS or np.ptp(rec[:, 0]) <= 0:
            window = (float(rec[0, 0]), float(rec[-1, 0])) if n else (math.nan, math.nan)
            return Stationarity(None, window=window, n=n)
        t = rec[:, 0]
        span = float(t[-1] - t[0])
        names = ["kinetic_energy", "u_x", "u_y", "u_z"]
        # the velocity components that move: those whose mean is not negligible next to the speed
        speed = float(np.max(np.abs(rec[:, 2:].mean(axis=0)))) if n else 0.0
        crit = float(t_dist.ppf(1.0 - ALPHA / 2.0, n - 2))
        drifts: dict[str, tuple[float, float, float]] = {}
        drifting: list[str] = []
        for k, name in enumerate(names, start=1):
            y = rec[:, k]
            if k > 1 and not abs(float(y.mean())) > 0.1 * speed:
                continue
            change, se = _line_change(t, y, span)
            drifts[name] = (change, se, float(y.mean()))
            if (se > 0 and abs(change) > crit * se) or (se == 0 and change != 0):
                drifting.append(name)
        return Stationarity(not drifting, drifts, tuple(drifting), (float(t[0]), float(t[-1])), n)


def _line_change(t: np.ndarray, y: np.ndarray, span: float) -> tuple[float, float]:
    """The least-squares line through ``(t, y)``: its change over ``span`` and that change's standard error."""
    tc = t - t.mean()
    sxx = float(np.sum(tc**2))
    slope = float(np.sum(tc * (y - y.mean()))) / sxx
    res = y - y.mean() - slope * tc
    s2 = float(np.sum(res**2)) / (t.size - 2)
    return slope * span, math.sqrt(s2 / sxx) * span


def checked_metadata(drift: Drift, stacklevel: int = 3) -> dict[str, Any]:
    """:meth:`Drift.check` of a finished time average: one warning when it is not stationary, and the metadata
    that records the verdict (the same in every time-averaging call)."""
    import warnings

    verdict = drift.check()
    note = verdict.message()
    if note is not None:
        warnings.warn(note, stacklevel=stacklevel)
    return verdict.metadata()
