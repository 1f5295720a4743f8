"""The reader contract: what every reader module (``openfoam``, ``mercury``, ``lammps``, ``vtkfile``) provides.

Written down as a :class:`typing.Protocol` (the pattern of xarray's ``BackendEntrypoint``, as module
functions): :func:`demcg.readers.detect_format` asks each reader's ``guess_can_open`` in turn, and
:func:`demcg.read` / :func:`demcg.read_series` call the chosen reader's ``list_times``, ``read`` and
``read_series``. mypy checks every reader module against it (``readers/__init__.py``), and
``tests/test_reader_contract.py`` checks it at run time.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from ..snapshot import Snapshot

__all__ = ["Reader"]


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
