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
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from ..errors import InputError, ParameterError
from ..snapshot import Snapshot
from .contract import Reader
from .times import IndexSpec, TimeSpec, TimesSpec, match_time, select_index, select_times

if TYPE_CHECKING:  # mypy checks that every reader module satisfies the contract
    from . import lammps, mercury, openfoam, vtkfile

    _openfoam: Reader = openfoam
    _mercury: Reader = mercury
    _lammps: Reader = lammps
    _vtkfile: Reader = vtkfile

__all__ = ["FORMATS", "Series", "reader", "detect_format", "list_times", "select_times", "select_index", "read",
           "read_series"]

#: reader modules, tried in this order by :func:`detect_format`
FORMATS: tuple[str, ...] = ("openfoam", "mercury", "lammps", "vtkfile")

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


def read(path: str | Path, time: TimeSpec | None = None, format: str | None = None, *,
         index: int | None = None, **options: Any) -> Snapshot:
    """Read one snapshot.

    Parameters
    ----------
    path:
        A case directory or a file; the format is detected unless ``format`` is given.
    time:
        ``"latest"`` (the default), ``"first"``, or a time in the run's time unit (s for SI runs; an ``int``
        is a time too), matched to the nearest output time within 1e-3 of the output interval, else an
        :class:`~demcg.errors.InputError` naming the nearest (see :mod:`demcg.readers.times`).
    index:
        Instead of ``time``: the position in the output times (negative counts from the end).
    **options:
        Passed to the reader (e.g. ``cloud="kinematicCloud"`` for OpenFOAM); an option the reader does not
        know is refused.
    """
    p = Path(path)
    if time is not None and index is not None:
        raise ParameterError("give time= or index=, not both")
    if index is not None and (isinstance(index, bool) or not isinstance(index, int)):
        raise ParameterError(f"read() takes one index (an int, negative counts from the end), got {index!r}")
    if isinstance(time, str) and time.strip().lower() == "all":
        raise ParameterError("read() takes one time; use read_series() for all of them")
    fmt = format or detect_format(p)
    mod = reader(fmt)
    avail = mod.list_times(p, **options)
    sel = select_index(avail, index, p) if index is not None else select_times(avail, time or "latest", p)
    if len(sel) != 1:
        raise ParameterError(f"read() takes one time; {time!r} selects {len(sel)}: use read_series()")
    return mod.read(p, sel[0], **options)


def read_series(path: str | Path, times: TimesSpec | None = None, format: str | None = None, *,
                index: IndexSpec | None = None, **options: Any) -> Series:
    """Iterate over snapshots, one in memory at a time.

    ``times`` is ``"all"`` (the default), ``"latest"``, a list of times, or a string such as ``"4,4.5,5"``
    or ``"4:5"``; numbers are times, matched as in :func:`read` (see :func:`select_times`). ``index``
    selects by position instead: an int, a list of ints or a slice. The :class:`Series` returned iterates
    once, like a generator, and reads nothing before it is first used.
    """
    return Series(path, times, format, index=index, **options)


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
    path, times, format, index, **options:
        As for :func:`read_series`.
    """

    def __init__(self, path: str | Path, times: TimesSpec | None = None, format: str | None = None, *,
                 index: IndexSpec | None = None, **options: Any) -> None:
        if times is not None and index is not None:
            raise ParameterError("give times= or index=, not both")
        self.path = Path(path)
        #: the reader options (e.g. ``cloud=``, ``dt=``), passed to every reading call
        self.options: dict[str, Any] = dict(options)
        self._spec = times
        self._index = index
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
            avail = reader(self.format).list_times(self.path, **self.options)
            self._times = (select_index(avail, self._index, self.path) if self._index is not None
                           else select_times(avail, self._spec, self.path))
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
        """The snapshot at ``time`` [s], one of :attr:`times` (matched as by :func:`read`; read again, whatever
        the iteration's state)."""
        t = match_time(self.times, time, self.path, what="one of this series' times")
        return reader(self.format).read(self.path, t, **self.options)

    def __getstate__(self) -> dict[str, Any]:
        if self._it is not None:
            raise TypeError("a Series cannot be pickled once its iteration has begun")
        return dict(self.__dict__)

    def __repr__(self) -> str:
        n = "?" if self._times is None else str(len(self._times))
        return f"Series({str(self.path)!r}, {n} times, format={self._format!r})"
