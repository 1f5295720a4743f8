"""The reader contract: what every reader module (``openfoam``, ``mercury``, ``lammps``, ``vtkfile``) provides.

Written down as a :class:`typing.Protocol` (the pattern of xarray's ``BackendEntrypoint``, as module
functions): :func:`demcg.readers.detect_format` asks each reader's ``guess_can_open`` in turn, and
:func:`demcg.read` / :func:`demcg.read_series` call the chosen reader's ``list_times``, ``read`` and
``read_series``. mypy checks every reader module against it (``readers/__init__.py``), and
``tests/unit/test_reader_contract.py`` checks it at run time.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from ..errors import ParameterError
from ..snapshot import Snapshot

__all__ = ["Reader", "check_options"]


@runtime_checkable
class Reader(Protocol):
    """A reader of one DEM output format: turns files into :class:`~demcg.snapshot.Snapshot` objects.

    Reader options (``**options``, e.g. ``cloud=`` for OpenFOAM, ``dt=`` for LAMMPS) are the same for
    the three reading functions; an option a reader does not know is refused by it, not ignored.
    """

    def guess_can_open(self, path: Path) -> bool:
        """Whether ``path`` (a file, a folder, a glob) looks like this format; never raises for a bad file."""
        ...

    def list_times(self, path: Path, **options: Any) -> list[float]:
        """The output times available at ``path``, ascending [s] (simulation units where the format has no SI)."""
        ...

    def read(self, path: Path, time: float, **options: Any) -> Snapshot:
        """The snapshot at ``time``, one of :meth:`list_times` (matched to 1e-9 relative)."""
        ...

    def read_series(self, path: Path, times: Sequence[float], **options: Any) -> Iterator[Snapshot]:
        """One snapshot per time of ``times`` (each one of :meth:`list_times`), in that order, one in memory at a time."""
        ...


def check_options(reader: str, options: Mapping[str, Any], accepted: Iterable[str]) -> None:
    """Refuse the ``options`` that ``reader`` (its name in words, e.g. "LAMMPS/LIGGGHTS") does not take:
    one :class:`ParameterError` naming them, a close spelling, and the options it takes."""
    known = sorted(accepted)
    unknown = sorted(k for k in options if k not in known)
    if not unknown:
        return
    hints = [f"{k} (did you mean {m[0]}?)" if (m := difflib.get_close_matches(k, known, n=1)) else k for k in unknown]
    raise ParameterError(f"unknown option{'s' if len(unknown) > 1 else ''} {', '.join(hints)} for the {reader} "
                         f"reader; it takes: {', '.join(known) or 'none'}")
