"""Format detection and dispatch for :func:`demcg.read` and :func:`demcg.read_series`.

Each reader module (``openfoam``, ``mercury``, ``lammps``, ``vtkfile``) satisfies the reader contract
:class:`~demcg.readers.contract.Reader`:

* ``guess_can_open(path: Path) -> bool``: whether ``path`` looks like its format;
* ``list_times(path: Path, **options) -> list[float]``: the output times available [s];
* ``read(path: Path, time: float, **options) -> Snapshot``: the snapshot at one of those times;
* ``read_series(path: Path, times: Sequence[float], **options) -> Iterator[Snapshot]``: one snapshot per
  requested time, in order, holding one in memory at a time.

:func:`detect_format` asks the readers in the order of :data:`FORMATS`; :func:`reader` gives the module of
a format. :func:`read_series` returns a :class:`Series`, which iterates like a generator and knows its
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

__all__ = ["FORMATS", "Series", "reader", "detect_format", "list_times", "select_times", "read",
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


def read_series(path: str | Path, times: TimesSpec = "all", format: str | None = None, **options: Any) -> Series:
    """Iterate over snapshots, one in memory at a time.

    ``times`` is ``"all"`` (default), ``"latest"``, a list of times [s] or indices, or a string such as
    ``"4,4.5,5"`` or ``"4:5"``; see :func:`select_times`. The :class:`Series` returned iterates once, like
    a generator, and reads nothing before it is first used.
    """
    return Series(path, times, format, **options)


class Series(Iterator[Snapshot]):
    """The snapshots of one case at the selected times, read one at a time: what :func:`read_series` returns.

    It iterates once, exactly like a generator (``for snap in series``, ``next(series)``, ``close()``), and
    says what it reads: :attr:`path`, :attr:`format`, :attr:`times`, :attr:`options`. Nothing is read
    (not even the list of output times) before one of them, or the first snapshot, is asked for, so a bad
    path or time selection is reported at that first use. ``len(series.times)`` is the number of
    snapshots; a ``Series`` is deliberately not ``Sized`` (today's callers treat a sized iterable as a list).
    :meth:`read` reads any one of the times again, independently of the iteration.

    Parameters
    ----------
    path, times, format, **options:
        As for :func:`read_series`.
    """

    def __init__(self, path: str | Path, times: TimesSpec = "all", format: str | None = None,
                 **options: Any) -> None:
        self.path = Path(path)
        #: the reader options (e.g. ``cloud=``, ``dt=``), passed to every reading call
        self.options: dict[str, Any] = dict(options)
        self._spec = times
        self._format = format
        self._times: list[float] | None = None
        self._it: Iterator[Snapshot] | None = None
        self._closed = False

    @property
    def format(self) -> str:
        """The reader's name (one of :data:`FORMATS`; detected on first use unless given)."""
        if self._format is None:
            self._format = detect_format(self.path)
        return self._format

    @property
    def times(self) -> list[float]:
        """The selected output times [s], in reading order (listed on first use)."""
        if self._times is None:
            self._times = select_times(reader(self.format).list_times(self.path, **self.options), self._spec,
                                       self.path)
        return list(self._times)

    @property
    def started(self) -> bool:
        """Whether iteration has begun (or the series was closed): it can then not be restarted."""
        return self._it is not None or self._closed

    def __iter__(self) -> Series:
        return self

    def __next__(self) -> Snapshot:
        if self._closed:
            raise StopIteration
        if self._it is None:
            try:
                self._it = iter(reader(self.format).read_series(self.path, self.times, **self.options))
            except BaseException:
                self._closed = True  # like a generator that raised: finished
                raise
        return next(self._it)

    def close(self) -> None:
        """Stop the iteration and release the reader's open files (as ``generator.close()``)."""
        self._closed = True
        close = getattr(self._it, "close", None)
        if close is not None:
            close()

    def read(self, time: float) -> Snapshot:
        """The snapshot at ``time`` [s], one of :attr:`times` to 1e-9 relative (read again, whatever the
        iteration's state)."""
        (t,) = select_times(self.times, float(time), self.path)
        return reader(self.format).read(self.path, t, **self.options)

    def __getstate__(self) -> dict[str, Any]:
        if self._it is not None:
            raise TypeError("a Series cannot be pickled once its iteration has begun")
        return dict(self.__dict__)

    def __repr__(self) -> str:
        n = "?" if self._times is None else str(len(self._times))
        return f"Series({str(self.path)!r}, {n} times, format={self._format!r})"
