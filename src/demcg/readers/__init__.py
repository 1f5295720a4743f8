"""Format detection and dispatch for :func:`demcg.read` and :func:`demcg.read_series`.

Each reader module (``openfoam``, ``lammps``, ``mercury``, ``vtkfile``) provides three functions:

* ``detect(path: Path) -> bool``: whether ``path`` looks like its format;
* ``list_times(path: Path, **options) -> list[float]``: the output times available [s];
* ``read_series(path: Path, times: list[float], **options) -> Iterator[Snapshot]``: one snapshot per
  requested time, in order, holding one in memory at a time.

Readers turn files into :class:`~demcg.snapshot.Snapshot` objects and nothing else.
"""

from __future__ import annotations

import glob as _glob
import importlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

from ..errors import InputError, ParameterError
from ..snapshot import Snapshot

#: reader modules, tried in this order by :func:`detect_format`
FORMATS: tuple[str, ...] = ("openfoam", "mercury", "lammps", "vtkfile")

TimeSpec = str | float | int
TimesSpec = str | Sequence[float] | Sequence[int] | float | int


def _module(fmt: str) -> ModuleType:
    if fmt not in FORMATS:
        raise ParameterError(f"unknown format {fmt!r}; known: {', '.join(FORMATS)}")
    return importlib.import_module(f"{__name__}.{fmt}")


def detect_format(path: str | Path) -> str:
    """Return the name of the reader for ``path`` (a case directory or a file)."""
    p = Path(path)
    if not p.exists() and not _glob.glob(str(p)) and not p.with_name(p.name + ".data").exists():
        raise InputError(p, "no such file or directory")
    for fmt in FORMATS:
        if _module(fmt).detect(p):
            return fmt
    raise InputError(p, "not a recognised DEM output (OpenFOAM case, LAMMPS/LIGGGHTS dump, "
                        "MercuryDPM .data/.fstat, or particle VTK file)")


def list_times(path: str | Path, format: str | None = None, **options: Any) -> list[float]:
    """Output times [s] available at ``path``, ascending."""
    p = Path(path)
    fmt = format or detect_format(p)
    return list(_module(fmt).list_times(p, **options))


def select_times(available: Sequence[float], spec: TimesSpec, path: str | Path = "") -> list[float]:
    """Resolve a time selection against the available times.

    ``spec`` is ``"all"``, ``"latest"`` (or ``"first"``), a float time [s], an int index (negative counts
    from the end), a comma-separated string of times (``"4,4.5,5"``), a ``"T1:T2"`` range (inclusive),
    or a sequence of floats (times) or ints (indices). A float matches a time to within 1e-9 relative.
    """
    avail = list(available)
    if not avail:
        raise InputError(path, "no output times found")
    if isinstance(spec, str):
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
                lo = float(lo_s) if lo_s else -float("inf")
                hi = float(hi_s) if hi_s else float("inf")
            except ValueError:
                raise ParameterError(f"bad time range {spec!r}: use T1:T2 with numbers (either may be empty)") from None
            sel = [t for t in avail if lo - 1e-9 * abs(lo if lo_s else 0) <= t <= hi + 1e-9 * abs(hi if hi_s else 0)]
            if not sel:
                raise InputError(path, f"no output time in {spec}; available: {_fmt_times(avail)}")
            return sel
        try:
            items: list[float | int] = [float(x) for x in s.split(",") if x.strip()]
        except ValueError:
            raise ParameterError(f"bad time selection {spec!r}: use all, latest, T, T1,T2,... or T1:T2") from None
        return [_match(avail, t, path) for t in items]
    if isinstance(spec, bool):
        raise ParameterError(f"bad time selection {spec!r}")
    if isinstance(spec, int | float):
        return [_match(avail, spec, path)]
    return [_match(avail, t, path) for t in spec]


def _fmt_times(avail: Sequence[float]) -> str:
    if len(avail) > 8:
        return ", ".join(f"{t:g}" for t in avail[:3]) + ", ..., " + ", ".join(f"{t:g}" for t in avail[-3:])
    return ", ".join(f"{t:g}" for t in avail)


def _match(avail: Sequence[float], t: float | int, path: str | Path) -> float:
    if isinstance(t, int) and not isinstance(t, bool):
        if -len(avail) <= t < len(avail):
            return avail[t]
        raise InputError(path, f"time index {t} out of range: {len(avail)} output times")
    for a in avail:
        if abs(a - t) <= 1e-9 * max(abs(a), abs(t), 1e-300) or a == t:
            return a
    raise InputError(path, f"time {t:g} does not exist; available: {_fmt_times(avail)}")


def read(path: str | Path, time: TimeSpec = "latest", format: str | None = None, **options: Any) -> Snapshot:
    """Read one snapshot.

    Parameters
    ----------
    path:
        A case directory or a file; the format is detected unless ``format`` is given.
    time:
        ``"latest"`` (default), ``"first"``, a time in seconds (float), or an index into the output times
        (int; negative counts from the end).
    **options:
        Passed to the reader (e.g. ``cloud="kinematicCloud"`` for OpenFOAM).
    """
    p = Path(path)
    fmt = format or detect_format(p)
    mod = _module(fmt)
    if isinstance(time, str) and time.strip().lower() == "all":
        raise ParameterError("read() takes one time; use read_series() for all of them")
    t = select_times(mod.list_times(p, **options), time, p)
    return next(iter(mod.read_series(p, t, **options)))


def read_series(
    path: str | Path, times: TimesSpec = "all", format: str | None = None, **options: Any
) -> Iterator[Snapshot]:
    """Iterate over snapshots, one in memory at a time.

    ``times`` is ``"all"`` (default), ``"latest"``, a list of times [s] or indices, or a string such as
    ``"4,4.5,5"`` or ``"4:5"``; see :func:`select_times`.
    """
    p = Path(path)
    fmt = format or detect_format(p)
    mod = _module(fmt)
    sel = select_times(mod.list_times(p, **options), times, p)
    yield from mod.read_series(p, sel, **options)
