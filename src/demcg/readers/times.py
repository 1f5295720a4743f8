"""Which of a case's output times a user means: ``time=`` / ``times=`` (times) and ``index=`` (positions).

A number is always a time (an ``int`` too: ``time=3`` is t = 3, never the fourth output), matched to the
nearest output time within :data:`INTERVAL_TOLERANCE` of the output interval there (the gap to the
neighbouring output times; 1e-9 relative for a case with one output time), else an
:class:`~demcg.errors.InputError` naming the nearest ones. An index into the output times (negative
counts from the end) has its own keyword, ``index=``. The times matched are the readers' own, i.e. the
output's time values as written (OpenFOAM: the time directory's name), so a selected time is exact.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import InputError, ParameterError

__all__ = ["INTERVAL_TOLERANCE", "TimeSpec", "TimesSpec", "IndexSpec", "select_times", "select_index",
           "match_time", "time_tolerance", "format_times"]

#: a requested time matches an output time within this fraction of the output interval there
INTERVAL_TOLERANCE = 1e-3
#: relative tolerance where there is no interval (one output time) and the floor of every tolerance
_REL = 1e-9

TimeSpec = str | float | int
TimesSpec = str | Sequence[float] | Sequence[int] | float | int
IndexSpec = int | Sequence[int] | slice


def format_times(avail: Sequence[float]) -> str:
    """``avail`` as a short list for a message (the first and last three of more than eight)."""
    if len(avail) > 8:
        return ", ".join(f"{t:.12g}" for t in avail[:3]) + ", ..., " + ", ".join(f"{t:.12g}" for t in avail[-3:])
    return ", ".join(f"{t:.12g}" for t in avail)


def _sorted(avail: Sequence[float]) -> np.ndarray:
    return np.unique(np.asarray(avail, dtype=np.float64))


def time_tolerance(avail: Sequence[float] | np.ndarray, k: int) -> float:
    """Half-width [s] of the window in which a requested time is ``avail[k]`` (``avail`` ascending, unique):
    :data:`INTERVAL_TOLERANCE` of the smaller gap to its neighbours, never below 1e-9 of its value."""
    a = np.asarray(avail, dtype=np.float64)
    floor = _REL * max(abs(float(a[k])), 1e-300)
    gaps = [float(a[k] - a[k - 1])] if k > 0 else []
    gaps += [float(a[k + 1] - a[k])] if k + 1 < a.size else []
    return max(INTERVAL_TOLERANCE * min(gaps), floor) if gaps else floor


def match_time(avail: Sequence[float], t: float, path: str | Path = "", what: str = "an output time") -> float:
    """The output time of ``avail`` that ``t`` means (the nearest, within :func:`time_tolerance`), else an
    :class:`InputError` naming the nearest output times (``what``: what ``avail`` is, for the message)."""
    if isinstance(t, bool) or not isinstance(t, int | float | np.integer | np.floating):
        raise ParameterError(f"a time must be a number (in the run's time unit), got {t!r}")
    t = float(t)
    if not np.isfinite(t):
        raise ParameterError(f"a time must be finite, got {t!r}")
    a = _sorted(avail)
    if a.size == 0:
        raise InputError(path, "no output times found")
    k = int(np.argmin(np.abs(a - t)))
    if abs(float(a[k]) - t) <= time_tolerance(a, k):
        return float(a[k])
    below, above = a[a < t], a[a > t]
    near = ([f"{below[-1]:.12g}"] if below.size else []) + ([f"{above[0]:.12g}"] if above.size else [])
    span = f"{a.size} output times, {a[0]:.12g} to {a[-1]:.12g}" if a.size > 1 else "the only output time"
    raise InputError(path, f"time {t:.12g} is not {what}; nearest: {', '.join(near)} ({span}; a time "
                           f"matches within {INTERVAL_TOLERANCE:g} of the output interval; an index goes to index=)")


def select_times(available: Sequence[float], spec: TimesSpec | None, path: str | Path = "") -> list[float]:
    """Resolve a time selection against the available times (see the module docstring for the matching).

    ``spec`` is ``"all"`` (or ``None``), ``"latest"`` (or ``"first"``), a time (a number), a
    comma-separated string of times (``"4,4.5,5"``), a ``"T1:T2"`` range (inclusive, either end may be
    empty), or a sequence of times. Indices go to :func:`select_index`.
    """
    avail = list(available)
    if not avail:
        raise InputError(path, "no output times found")
    if spec is None:
        return avail
    if isinstance(spec, str):
        return _select_text(avail, spec, path)
    if isinstance(spec, bool):
        raise ParameterError(f"bad time selection {spec!r}")
    if isinstance(spec, int | float | np.integer | np.floating):
        return [match_time(avail, spec, path)]
    return [match_time(avail, t, path) for t in spec]


def _select_text(avail: list[float], spec: str, path: str | Path) -> list[float]:
    s = spec.strip().lower()
    if s == "all":
        return avail
    if s == "latest":
        return [avail[-1]]
    if s == "first":
        return [avail[0]]
    if ":" in s:
        lo_s, hi_s = s.split(":", 1)
        try:
            lo = float(lo_s) if lo_s.strip() else -np.inf
            hi = float(hi_s) if hi_s.strip() else np.inf
        except ValueError:
            raise ParameterError(f"bad time range {spec!r}: use T1:T2 with numbers (either may be empty)") from None
        a = _sorted(avail)
        gaps = np.diff(a)
        tol = INTERVAL_TOLERANCE * float(gaps.min()) if gaps.size else 0.0
        sel = [t for t in avail if lo - max(tol, _REL * abs(t)) <= t <= hi + max(tol, _REL * abs(t))]
        if not sel:
            raise InputError(path, f"no output time in {spec}; output times: {format_times(avail)}")
        return sel
    try:
        items = [float(x) for x in s.split(",") if x.strip()]
    except ValueError:
        raise ParameterError(f"bad time selection {spec!r}: use all, latest, first, T, T1,T2,... or T1:T2") from None
    if not items:
        raise ParameterError(f"bad time selection {spec!r}: use all, latest, first, T, T1,T2,... or T1:T2")
    return [match_time(avail, t, path) for t in items]


def select_index(available: Sequence[float], index: IndexSpec, path: str | Path = "") -> list[float]:
    """The output times at positions ``index`` of ``available``: an int (negative counts from the end), a
    sequence of ints or a slice."""
    avail = list(available)
    if not avail:
        raise InputError(path, "no output times found")
    if isinstance(index, slice):
        sel = avail[index]
        if not sel:
            raise InputError(path, f"index {index} selects none of the {len(avail)} output times")
        return sel
    items = [index] if not isinstance(index, Sequence) or isinstance(index, str) else list(index)
    out = []
    for i in items:
        if isinstance(i, bool) or not isinstance(i, int | np.integer):
            raise ParameterError(f"index must be an int (negative counts from the end), a list of ints or a "
                                 f"slice, got {i!r}; a time goes to time=")
        if not -len(avail) <= int(i) < len(avail):
            raise InputError(path, f"index {int(i)} is out of range: {len(avail)} output times")
        out.append(avail[int(i)])
    return out
