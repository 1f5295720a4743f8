"""An OpenFOAM case on disk: output times, controlDict, mesh facts (bounds, cyclic axes, empty axis,
wall patches), gravity, wall velocities and the collision sub-cycle count per time step from the
solver log(s).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...errors import InputError, ParameterError
from .lists import exists, find
from .mesh import Patch, PolyMesh

FloatArray = NDArray[np.float64]

DEFAULT_CLOUD = "kinematicCloud"
_PROC = re.compile(r"^processor(\d+)$")
_LOG_RE = re.compile(rb"^Time = (\S+)[ \t]*$|^Solving [23]-D cloud (\S+)[ \t]*$|^[ \t]*(\d+) move-collide subCycles",
                     re.M)


def _is_time_name(name: str) -> bool:
    try:
        v = float(name)
    except ValueError:
        return False
    return math.isfinite(v)


def _foam_dict(path: Path) -> dict[str, Any]:
    """A dictionary file (or its ``.gz``) parsed with foamlib, as plain nested dicts."""
    from foamlib import FoamFile

    found = find(path)
    if found is None:
        raise InputError(path, "file is missing")
    path = found
    try:
        d: Any = FoamFile(path).as_dict()
        return dict(d)
    except Exception as exc:
        first = str(exc).strip().splitlines()[0].rstrip(": ") if str(exc).strip() else type(exc).__name__
        raise InputError(path, f"cannot parse ({first})") from None


def _float(d: dict[str, Any], key: str, path: Path, where: str = "") -> float:
    """``d[key]`` as a finite float, else an :class:`InputError` naming ``path`` (and ``where`` in it)."""
    v = d[key]
    entry = f"{where} entry" if where else "entry"
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise InputError(path, f"{entry} {key} = {str(v)[:30]!r} is not a number") from None
    if not math.isfinite(x):
        raise InputError(path, f"{entry} {key} = {v!r} is not finite")
    return x


def _vector(v: Any, path: Path, key: str) -> FloatArray:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(path, f"entry {key} is not a vector of numbers") from None
    if not np.all(np.isfinite(a)):
        raise InputError(path, f"entry {key} is not finite")
    return a


def find_root(path: Path) -> tuple[Path, str | None] | None:
    """The case root for ``path`` (case dir, its ``system/controlDict`` or one time directory), and
    the time-directory name when a time directory was given; ``None`` if it is not a case."""
    p = Path(path)
    if p.is_file():
        if p.name == "controlDict" and p.parent.name == "system":
            return p.parent.parent, None
        return None
    if (p / "system" / "controlDict").is_file():
        return p, None
    if _is_time_name(p.name):
        parent = p.parent
        if (parent / "system" / "controlDict").is_file():
            return parent, p.name
        if _PROC.match(parent.name) and (parent.parent / "system" / "controlDict").is_file():
            return parent.parent, p.name
    return None


@dataclass
class TimeEntry:
    """One output time: directory name, its float value and the directories holding the cloud."""

    name: str
    value: float
    dirs: list[Path]  # <case>/<t> (serial) or processorN/<t> (decomposed), sorted by N


class FoamCase:
    """An OpenFOAM case with a Lagrangian cloud.

    Parameters
    ----------
    path:
        The case directory, its ``system/controlDict``, or one time directory of it.
    cloud:
        Cloud name; default: ``kinematicCloud`` if present, else the only cloud found.
    """

    def __init__(self, path: str | Path, cloud: str | None = None) -> None:
        found = find_root(Path(path))
        if found is None:
            if Path(path).is_dir() and ((Path(path) / "constant" / "polyMesh").is_dir()
                                        or any((d / "lagrangian").is_dir() for d in Path(path).iterdir())):
                raise InputError(Path(path) / "system" / "controlDict",
                                 "file is missing (the folder looks like an OpenFOAM case otherwise)")
            raise InputError(path, "not an OpenFOAM case (no system/controlDict)")
        self.root, self.only_time = found
        self.cloud = cloud or self._detect_cloud()

    # ------------------------------------------------------------------ layout
    @cached_property
    def processors(self) -> list[Path]:
        procs = [d for d in self.root.iterdir() if d.is_dir() and _PROC.match(d.name)]
        return sorted(procs, key=lambda d: int(_PROC.match(d.name).group(1)))  # type: ignore[union-attr]

    def _time_parents(self) -> list[Path]:
        """Where the time directories are: the root if it holds cloud times (serial or reconstructed),
        else the processor directories of a decomposed case."""
        if not self.processors or any(self._cloud_dirs(self.root)):
            return [self.root]
        if any(self._cloud_dirs(self.processors[0])):
            return self.processors
        return [self.root]

    @staticmethod
    def _cloud_dirs(parent: Path) -> list[Path]:
        out = []
        for d in parent.iterdir():
            if d.is_dir() and _is_time_name(d.name) and (d / "lagrangian").is_dir():
                out.append(d)
        return out

    def _detect_cloud(self) -> str:
        names: set[str] = set()
        for parent in [self.root, *self.processors[:1]]:
            for d in self._cloud_dirs(parent):
                for c in (d / "lagrangian").iterdir():
                    if c.is_dir() and (exists(c / "positions") or exists(c / "coordinates")
                                       or exists(c / "origId")):
                        names.add(c.name)
        if not names or DEFAULT_CLOUD in names:
            return DEFAULT_CLOUD
        if len(names) == 1:
            return names.pop()
        raise ParameterError(f"{self.root}: several clouds ({', '.join(sorted(names))}); choose one with cloud=...")

    @cached_property
    def times(self) -> list[TimeEntry]:
        """Output times holding the cloud, ascending (restricted to one if a time dir was given)."""
        parents = self._time_parents()
        by_name: dict[str, list[Path]] = {}
        for parent in parents:
            for d in self._cloud_dirs(parent):
                if (d / "lagrangian" / self.cloud).is_dir():
                    by_name.setdefault(d.name, []).append(d)
        if self.only_time is not None:
            if self.only_time not in by_name:
                raise InputError(self.root / self.only_time, f"time directory has no lagrangian/{self.cloud}")
            by_name = {self.only_time: by_name[self.only_time]}
        entries = [TimeEntry(n, float(n), dirs) for n, dirs in by_name.items()]
        entries.sort(key=lambda e: e.value)
        return entries

    @property
    def decomposed(self) -> bool:
        return self._time_parents() != [self.root]

    def entry(self, t: float | str) -> TimeEntry:
        """The output time matching ``t`` (a directory name or a float matched to the names)."""
        if isinstance(t, str):
            for e in self.times:
                if e.name == t:
                    return e
            t = float(t)
        for e in self.times:
            if e.value == t or abs(e.value - t) <= 1e-9 * max(abs(e.value), abs(t)):
                return e
        raise InputError(self.root, f"time {t:g} does not exist (no {t:g}/lagrangian/{self.cloud})")

    def exact_time(self, e: TimeEntry) -> float:
        """The exact time value from ``<t>/uniform/time`` (falls back to the directory name)."""
        f = find(e.dirs[0] / "uniform" / "time")
        if f is not None:
            d = _foam_dict(f)
            if "value" in d:
                return _float(d, "value", f)
        return e.value

    def time_dict(self, e: TimeEntry) -> dict[str, Any]:
        f = find(e.dirs[0] / "uniform" / "time")
        return _foam_dict(f) if f is not None else {}

    # ------------------------------------------------------------------ dictionaries
    @cached_property
    def control_dict(self) -> dict[str, Any]:
        return _foam_dict(self.root / "system" / "controlDict")

    def delta_t(self, e: TimeEntry | None = None) -> float:
        """The time step of the step that ended at ``e`` [s] (``uniform/time`` deltaT, else controlDict)."""
        if e is not None:
            d = self.time_dict(e)
            if "deltaT" in d:
                dt = _float(d, "deltaT", e.dirs[0] / "uniform" / "time")
                if dt <= 0:
                    raise InputError(e.dirs[0] / "uniform" / "time", f"deltaT = {dt!r} is not positive")
                return dt
        cd = self.root / "system" / "controlDict"
        if "deltaT" not in self.control_dict:
            raise InputError(cd, "no deltaT entry")
        dt = _float(self.control_dict, "deltaT", cd)
        if dt <= 0:
            raise InputError(cd, f"deltaT = {dt!r} is not positive")
        return dt

    @cached_property
    def cloud_properties(self) -> dict[str, Any]:
        return _foam_dict(self.root / "constant" / f"{self.cloud}Properties")

    @cached_property
    def gravity(self) -> FloatArray | None:
        f = find(self.root / "constant" / "g")
        if f is None:
            return None
        v = _foam_dict(f).get("value")
        if v is None:
            return None
        g = _vector(v, f, "value")
        if g.shape != (3,):
            raise InputError(f, f"gravity value has {g.size} components, expected 3")
        return g

    @cached_property
    def rho_inf(self) -> float | None:
        f = find(self.root / "constant" / "transportProperties")
        if f is None:
            return None
        v = _foam_dict(f).get("rhoInf")
        if isinstance(v, list | tuple):  # rhoInf [1 -3 0 0 0 0 0] 1.2 style
            v = v[-1]
        try:
            return None if v is None else float(v)
        except (TypeError, ValueError):
            return None

    # ------------------------------------------------------------------ mesh
    @cached_property
    def mesh(self) -> PolyMesh:
        return PolyMesh(self.root / "constant" / "polyMesh")

    def processor_mesh(self, proc_time_dir: Path) -> PolyMesh:
        """The mesh of one processor directory (for barycentric coordinates), else the root mesh."""
        if proc_time_dir.parent == self.root:
            return self.mesh
        d = proc_time_dir.parent / "constant" / "polyMesh"
        return PolyMesh(d) if exists(d / "points") else self.mesh

    @cached_property
    def patches(self) -> list[Patch]:
        return self.mesh.boundary

    @cached_property
    def wall_patches(self) -> list[str]:
        return [p.name for p in self.patches if p.type == "wall"]

    @cached_property
    def bounds(self) -> FloatArray:
        pts = self.mesh.points
        return np.array([pts.min(axis=0), pts.max(axis=0)])

    def _patch_axis(self, patch: Patch) -> int:
        """Dominant axis of a patch's summed |face area vectors|."""
        _, areas = self.mesh.face_centres_areas
        a = np.abs(areas[patch.start : patch.start + patch.size]).sum(axis=0)
        return int(np.argmax(a))

    @cached_property
    def periodic(self) -> tuple[bool, bool, bool]:
        per = [False, False, False]
        for p in self.patches:
            if p.type == "cyclic" and p.size > 0:
                tr = str(p.extra.get("transform", "unknown"))
                if tr == "rotational":
                    raise InputError(self.mesh.dir / "boundary",
                                     f"cyclic patch {p.name} is rotational; only translational periodicity is supported")
                per[self._patch_axis(p)] = True
        return (per[0], per[1], per[2])

    @cached_property
    def empty_axis(self) -> int | None:
        for p in self.patches:
            if p.type == "empty" and p.size > 0:
                return self._patch_axis(p)
        return None

    @property
    def dim(self) -> int:
        return 2 if self.empty_axis is not None else 3

    @cached_property
    def wall_velocity(self) -> dict[str, FloatArray]:
        """Per wall patch the boundary value of ``0/U`` (noSlip, missing or non-uniform -> 0) [m/s]."""
        out = {w: np.zeros(3) for w in self.wall_patches}
        f = find(self.root / "0" / "U")
        if f is None:
            return out
        bf = _foam_dict(f).get("boundaryField", {})
        if not isinstance(bf, dict):
            raise InputError(f, "boundaryField is not a dictionary")
        for w in self.wall_patches:
            d = bf.get(w)
            if not isinstance(d, dict):
                continue
            if d.get("type") in ("noSlip",):
                continue
            v = d.get("value")
            if v is None:
                continue
            arr = _vector(v, f, f"boundaryField {w} value")
            if arr.shape == (3,):
                out[w] = arr
            elif arr.ndim == 2 and arr.shape[1] == 3 and len(arr):
                if np.ptp(arr, axis=0).max() > 0:
                    raise InputError(f, f"patch {w}: non-uniform wall velocity is not supported")
                out[w] = arr[0]
        return out

    # ------------------------------------------------------------------ logs
    @cached_property
    def log_files(self) -> list[Path]:
        logs = [p for p in self.root.glob("log*") if p.is_file()]
        logs = [p for p in logs if not any(x in p.name for x in ("blockMesh", "decomposePar", "reconstructPar",
                                                                    "snappyHexMesh", "checkMesh"))]
        return sorted(logs, key=lambda p: (p.stat().st_mtime, p.name))

    @cached_property
    def log_nsub(self) -> dict[str, int]:
        """Per time-step name found in the log(s): the collision sub-cycle count (1 when not printed).

        A step counts as covered once its block reaches ``Solving N-D cloud <cloud>``; the count is the
        ``N move-collide subCycles`` line that follows (absent = 1). Several log files (restarts) are
        merged, later files winning.
        """
        out: dict[str, int] = {}
        for f in self.log_files:
            try:
                data = f.read_bytes()
            except OSError:
                continue
            cur: str | None = None  # time of the current block
            mine = False  # inside this cloud's part of the block
            for m in _LOG_RE.finditer(data):
                if m.group(1) is not None:
                    cur, mine = m.group(1).decode(), False
                elif m.group(2) is not None:
                    mine = cur is not None and m.group(2).decode() == self.cloud
                    if mine:
                        out[cur] = 1  # type: ignore[index]  # the block reached this cloud's evolution
                elif mine and cur is not None:
                    out[cur] = int(m.group(3))
        return out

    def nsub_from_log(self, e: TimeEntry) -> int | None:
        """nSub of the step that ended at ``e`` if a log covers it, else None."""
        d = self.log_nsub
        if e.name in d:
            return d[e.name]
        for k, v in d.items():
            try:
                if abs(float(k) - e.value) <= 1e-9 * max(abs(e.value), 1e-300):
                    return v
            except ValueError:
                continue
        return None
