"""Format detection and dispatch for :func:`demcg.read` and :func:`demcg.read_series`.

Each reader module (``openfoam``, ``mercury``, ``lammps``, ``vtkfile``) satisfies the reader contract
:class:`~demcg.readers.contract.Reader`:

* ``guess_can_open(path: Path) -> bool``: whether ``path`` looks like its format;
* ``list_times(path: Path, **options) -> list[float]``: the output times available [s];
* ``read(path: Path, time: float, **options) -> Snapshot``: the snapshot at one of those times;
* ``read_series(path: Path, times: Sequence[float], **options) -> Iterator[Snapshot]``: one snapshot per
  requested time, in order, holding one in memory at a time.

:func:`detect_format` asks the readers in the order of :data:`FORMATS`; :func:`reader` gives the module of
a format. :func:`read_series` returns a :class:`SnapshotSeries`, which iterates like a generator and knows its
path, format and times. Readers turn files into :class:`~demcg.snapshot.Snapshot` objects and nothing else.
"""

from __future__ import annotations

import glob as _glob
import importlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from ..errors import InputError, ParameterError
from ..snapshot import Snapshot
from .contract import Reader

if TYPE_CHECKING:  # mypy checks that every reader module satisfies the contract
    from . import lammps, mercury, openfoam, vtkfile

    _openfoam: Reader = openfoam
    _mercury: Reader = mercury
    _lammps: Reader = lammps
    _vtkfile: Reader = vtkfile

__all__ = ["FORMATS", "SnapshotSeries", "Series", "reader", "detect_format", "list_times", "select_times", "read",
           "read_series"]

#: reader modules, tried in this order by :func:`detect_format`
FORMATS: tuple[str, ...] = ("openfoam", "mercury", "lammps", "vtkfile")

TimeSpec = str | float | int
TimesSpec = str | Sequence[float] | Sequence[int] | float | int


def reader(fmt: str) -> Reader:
    """The reader module of format ``fmt`` (one of :data:`FORMATS`), imported on first use."""
    if fmt not in FORMATS:
        raise ParameterError(f"unknown format {fmt!r}; known: {', '.join(FORMATS)}")
    return cast(Reader, importlib.import_module(f"{__name__}.{fmt}"))


_module = reader  # the former name (demcg.cli.info)


def detect_format(path: str | Path) -> str:
    """Return the name of the reader for ``path`` (a case directory or a file)."""
    p = Path(path)
    if not p.exists() and not _glob.glob(str(p)) and not p.with_name(p.name + ".data").exists():
        raise InputError(p, "no such file or directory")
    for fmt in FORMATS:
        if reader(fmt).guess_can_open(p):
            return fmt
    raise InputError(p, "not a recognised DEM output (OpenFOAM case, LAMMPS/LIGGGHTS dump, "
                        "MercuryDPM .data/.fstat, or particle VTK file)")


def list_times(path: str | Path, format: str | None = None, **options: Any) -> list[float]:
    """Output times [s] available at ``path``, ascending."""
    p = Path(path)
    fmt = format or detect_format(p)
    return list(reader(fmt).list_times(p, **options))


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
    mod = reader(fmt)
    if isinstance(time, str) and time.strip().lower() == "all":
        raise ParameterError("read() takes one time; use read_series() for all of them")
    sel = select_times(mod.list_times(p, **options), time, p)
    if len(sel) != 1:
        raise ParameterError(f"read() takes one time; {time!r} selects {len(sel)}: use read_series()")
    return mod.read(p, sel[0], **options)


def read_series(
    path: str | Path, times: TimesSpec = "all", format: str | None = None, **options: Any
) -> SnapshotSeries:
    """Iterate over snapshots, one in memory at a time.

    ``times`` is ``"all"`` (default), ``"latest"``, a list of times [s] or indices, or a string such as
    ``"4,4.5,5"`` or ``"4:5"``; see :func:`select_times`. The result is a :class:`SnapshotSeries`: an
    iterator like a generator's, which also knows its path, format and selected times (so that its
    length is known and Dask workers can read their own snapshots).
    """
    return SnapshotSeries(path, times, format, **options)


class SnapshotSeries(Iterator[Snapshot]):
    """The snapshots of one case at the selected times, read one at a time: what :func:`read_series` returns.

    An iterator (``next(series)``, ``for snap in series``), consumed once like a generator; the format is
    detected and the times are selected when it is made, the snapshots are read as it is iterated.
    ``len(series)`` is the number of snapshots still to come; :meth:`peek` reads the next one without
    consuming it (e.g. to build a grid from the first snapshot). It pickles as its description (path, format,
    times, options; never a snapshot), and :meth:`part` / :meth:`read` give fresh readers of some of its
    times, so that Dask workers read their snapshots themselves.

    Parameters
    ----------
    path:
        Case directory or DEM output file.
    times:
        Time selection, as for :func:`read_series` (``"all"``, ``"4:5"``, a list, ...).
    format:
        Reader name (default: detected).
    first:
        The first selected snapshot if it was already read (e.g. to build the grid): as if :meth:`peek` had
        read it.
    **options:
        Passed to the reader.
    """

    def __init__(self, path: str | Path, times: TimesSpec = "all", format: str | None = None, *,
                 first: Snapshot | None = None, **options: Any) -> None:
        self.path = Path(path)
        self.format = format or detect_format(self.path)
        self.options = dict(options)
        #: the selected output times [s], in reading order
        self.times: list[float] = select_times(reader(self.format).list_times(self.path, **self.options),
                                               times, self.path)
        self._peeked = first  # read, not yet yielded
        self._done = 0  # snapshots yielded so far
        self._reading: Iterator[Snapshot] | None = None

    @property
    def started(self) -> bool:
        """Whether a snapshot has been yielded (or the series closed); :meth:`peek` does not start it."""
        return self._done > 0

    @property
    def remaining(self) -> list[float]:
        """The times [s] of the snapshots still to come."""
        return self.times[self._done:]

    def __len__(self) -> int:
        return len(self.times) - self._done

    def __iter__(self) -> SnapshotSeries:
        return self

    def __next__(self) -> Snapshot:
        snap = self.peek()
        self._peeked = None
        self._done += 1
        return snap

    def peek(self) -> Snapshot:
        """The next snapshot, without consuming it: the next ``next()`` yields it (``StopIteration`` at the end)."""
        if self._peeked is None:
            if self._done >= len(self.times):
                raise StopIteration
            if self._reading is None:
                self._reading = reader(self.format).read_series(self.path, self.remaining, **self.options)
            self._peeked = next(self._reading)
        return self._peeked

    def close(self) -> None:
        """Stop: nothing more is read or yielded (as ``generator.close()``)."""
        self._done = len(self.times)
        self._peeked = None
        reading, self._reading = self._reading, None
        close = getattr(reading, "close", None)
        if callable(close):
            close()

    def part(self, times: Sequence[float]) -> SnapshotSeries:
        """A new, unstarted series of ``times`` (a subset of :attr:`times`) of the same case, by absolute path."""
        new = object.__new__(SnapshotSeries)
        new.__setstate__({**self.__getstate__(), "times": [float(t) for t in times]})
        return new

    def read(self, time: float) -> Snapshot:
        """Read the snapshot at ``time`` [s] (one of :attr:`times`)."""
        (t,) = select_times(self.times, float(time), self.path)
        return reader(self.format).read(self.path, t, **self.options)

    def __getstate__(self) -> dict[str, Any]:
        # the description only: no snapshot, no open reader; the absolute path for processes elsewhere
        return {"path": self.path.absolute(), "format": self.format, "options": dict(self.options),
                "times": self.remaining}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._peeked = None
        self._done = 0
        self._reading = None

    def __repr__(self) -> str:
        return f"SnapshotSeries({str(self.path)!r}, {len(self)} of {len(self.times)} times, format={self.format!r})"


#: the former name of :class:`SnapshotSeries`
Series = SnapshotSeries
