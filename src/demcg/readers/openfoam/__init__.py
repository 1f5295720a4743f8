"""OpenFOAM reader: ``icoUncoupledKinematicParcelFoam`` / ``basicKinematicCollidingCloud`` output (v1912;
v2312 has the same layout apart from ``positions``), ``writeFormat`` ascii or binary, plain or gzipped
(``writeCompression on``), serial, decomposed (``processor*/``) or reconstructed.

The pair and wall contact forces are not written by OpenFOAM; they are recovered exactly from the
collision records (tangential overlaps, wall contact vectors), the written state and the model
coefficients, after undoing the last half kick of the velocities (see :mod:`.forces`).

Options of :func:`list_times` / :func:`read_series`: ``cloud`` (default ``kinematicCloud``) and
``nsub`` (collision sub-cycles of the written step; default from the solver log, else fitted).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from ...errors import ParameterError
from ...snapshot import Snapshot
from .case import FoamCase, find_root
from .check import check_mode
from .cloud import force_check, read_raw, recover, to_snapshot

__all__ = ["guess_can_open", "detect", "list_times", "read", "read_series", "read_time", "demo_case", "force_check", "check_forces",
           "FoamCase", "read_raw", "recover"]


def detect(path: Path) -> bool:
    """True for an OpenFOAM case directory with a Lagrangian cloud, its controlDict or a time dir."""
    try:
        found = find_root(Path(path))
        if found is None:
            return looks_like_case(Path(path))
        root, tname = found
        if tname is not None:
            return (Path(path) / "lagrangian").is_dir()
        return any(_has_time_with_lagrangian(parent) for parent in [root, *sorted(root.glob("processor*"))[:1]])
    except OSError:
        return False


#: the reader contract's name (:class:`demcg.readers.contract.Reader`) of :func:`detect`
guess_can_open = detect


def _has_time_with_lagrangian(p: Path) -> bool:
    """Whether ``p`` holds a time directory (a number) with a ``lagrangian`` folder."""
    for d in p.iterdir():
        if d.is_dir() and (d / "lagrangian").is_dir():
            try:
                float(d.name)
            except ValueError:
                continue
            return True
    return False


def looks_like_case(p: Path) -> bool:
    """A directory with OpenFOAM's layout (``constant/polyMesh`` or ``<time>/lagrangian``) but no
    ``system/controlDict``: detected, so that the reader can say the controlDict is missing."""
    if not p.is_dir() or (p / "system" / "controlDict").is_file():
        return False
    return (p / "constant" / "polyMesh").is_dir() or _has_time_with_lagrangian(p)


def _check_opts(options: dict[str, Any]) -> None:
    unknown = set(options) - {"cloud", "nsub", "reconcile"}
    if unknown:
        raise ParameterError(f"unknown option(s) for the OpenFOAM reader: {', '.join(sorted(unknown))}")


def list_times(path: Path, cloud: str | None = None, **options: Any) -> list[float]:
    """Output times (directory names as floats) of the time directories holding the cloud [s]."""
    _check_opts(options)
    return [e.value for e in FoamCase(path, cloud).times]


def read_series(path: Path, times: Sequence[float], cloud: str | None = None, nsub: int | None = None,
                reconcile: str | bool | None = "auto", **options: Any) -> Iterator[Snapshot]:
    """One snapshot per requested time (matched to the directory names), in the order given.

    ``reconcile``: ``"auto"`` (default) reconciles the recovered contact forces with the written f and
    torque when they fail the check (:mod:`.check`), ``"on"`` always, ``"off"`` never.
    """
    _check_opts(options)
    check_mode(reconcile)
    case = FoamCase(path, cloud)
    entries = [case.entry(t) for t in times]
    for e in entries:
        yield to_snapshot(case, e, nsub, reconcile)


def read(path: Path, time: float, cloud: str | None = None, nsub: int | None = None, **options: Any) -> Snapshot:
    """The snapshot at ``time`` [s], one of :func:`list_times` (as :func:`read_series` with one time)."""
    return next(iter(read_series(path, [time], cloud=cloud, nsub=nsub, **options)))


def read_time(path: str | Path, time: float | str, cloud: str | None = None, nsub: int | None = None,
              reconcile: str | bool | None = "auto") -> Snapshot:
    """Read one output time (a float matched to the directory names, or the directory name)."""
    case = FoamCase(path, cloud)
    return to_snapshot(case, case.entry(time), nsub, reconcile)


def check_forces(path: str | Path, time: float | str, cloud: str | None = None, nsub: int | None = None,
                 half_kick: bool = True, reconcile: str | bool | None = "off") -> dict[str, Any]:
    """Per-parcel recovered force sums (pair + wall) and OpenFOAM's ``f`` at one time.

    Returns a dict: ``sum`` and ``f`` (N, 3) [N], ``rel`` = max|sum - f| / max|f| (plain recovery),
    ``torque_sum``, ``torque``, ``rel_torque``, ``nsub``, ``nsub_source`` ("log", "fit", "given"),
    ``dt_s`` [s], ``meta`` (the check and, with ``reconcile`` auto/on, the reconciliation report).
    """
    case = FoamCase(path, cloud)
    return force_check(case, case.entry(time), nsub, half_kick, reconcile)


def demo_case() -> Path:
    """Path of the bundled demo case (the shared chute trimmed to t = 4.25, 4.5, 4.75, 5 s)."""
    p = resources.files("demcg") / "data" / "demo_chute"
    return Path(str(p))
