"""Reader for particle VTK files (``.vtk`` legacy, ``.vtp``, ``.vtu``, and ``.pvd`` collections).

As written by LIGGGHTS ``dump custom/vtk`` or ParaView: the points are the particle centres, point data
holds ``radius`` or ``diameter``, ``v``, ``omega``, ``mass`` or ``density``, ``id``, ``type`` (other
spellings are recognised, see ``ARRAY_NAMES``; ``arrays=`` maps our names to the file's). No contacts.

A folder (or a glob) of files is a series, one file per snapshot; the time is the field-data array
``TIME`` (or ``TimeValue``) when present, else the last number in the file name times ``dt=`` (or the
number itself, noted in ``metadata["time_unit"]``); without ``dt=``, the ``timestep`` of a LAMMPS/LIGGGHTS
log or input script in the folder or its parent is used (and its ``boundary`` gives the periodicity). A ``.pvd`` gives the times of its data sets.
The domain comes from ``bounds=`` (2x3), else from a LIGGGHTS ``*_boundingBox_<step>.vtk`` file next to
the data, else from the particles' extent; ``periodic=`` (3 bools, default none) marks periodic axes,
along which the positions are wrapped into the box. ``fixed_types=`` marks particles of those types fixed.
LIGGGHTS writes positions in single precision (about 1e-5 m here).
"""

from __future__ import annotations

import glob as _glob
import re
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError, ParameterError
from ..snapshot import Particles, Snapshot
from .script import Script, parse_script, script_candidates

FloatArray = NDArray[np.float64]

__all__ = ["guess_can_open", "detect", "list_times", "read", "read_series", "ARRAY_NAMES"]

EXTS = (".vtk", ".vtp", ".vtu")
#: accepted array names per quantity (first found wins)
ARRAY_NAMES: dict[str, tuple[str, ...]] = {
    "id": ("id", "ID", "Id", "particle_id", "ids"),
    "type": ("type", "Type", "types"),
    "radius": ("radius", "Radius", "r", "radii"),
    "diameter": ("diameter", "Diameter", "d", "diameters"),
    "velocity": ("v", "velocity", "Velocity", "vel", "U", "Velocities"),
    "angular_velocity": ("omega", "angular_velocity", "AngularVelocity", "angularVelocity", "omegas", "w"),
    "mass": ("mass", "Mass", "masses"),
    "density": ("density", "Density", "rho"),
}
_NUM = re.compile(r"(\d+(?:\.\d+)?(?:[eE][-+]?\d+)?)")


@dataclass
class _Item:
    path: Path
    time: float
    number: float | None


def _is_bbox(p: Path) -> bool:
    return "boundingbox" in p.name.lower()


def _number(p: Path) -> float | None:
    stem = p.name
    for ext in EXTS:
        stem = stem.removesuffix(ext)
    nums = re.findall(r"\d+", stem)
    return float(nums[-1]) if nums else None


def _files(path: Path) -> list[Path]:
    s = str(path)
    if any(c in s for c in "*?[") and not path.exists():
        files = sorted(Path(f) for f in _glob.glob(s))
    elif path.is_dir():
        files = sorted(q for q in path.iterdir() if q.suffix in EXTS)
    else:
        return [path]
    # hidden files are skipped: e.g. the temporary files of an interrupted atomic write (.NAME.XXXX.tmp.vtu)
    files = [f for f in files if f.suffix in EXTS and not _is_bbox(f) and not f.name.startswith(".")]
    if not files:
        raise InputError(path, "no particle VTK files (.vtk, .vtp, .vtu) here")
    groups: dict[str, list[Path]] = {}
    for f in files:
        groups.setdefault(re.sub(r"\d+", "*", f.name), []).append(f)
    if len(groups) > 1:
        named = [g for g in groups if "part" in g.lower()]
        if len(named) != 1:
            raise InputError(path, "several series of VTK files here (" + ", ".join(sorted(groups))
                             + "); give a file or a glob")
        files = groups[named[0]]
    return sorted(files, key=lambda f: (_number(f) is None, _number(f) or 0.0, f.name))


def guess_can_open(path: Path) -> bool:
    """True for a ``.vtk``/``.vtp``/``.vtu``/``.pvd`` file, or a folder/glob of such files."""
    p = Path(path)
    if p.is_file():
        return p.suffix in EXTS + (".pvd",)
    try:
        _files(p)
    except (InputError, OSError):
        return False
    return True


#: the former name of :func:`guess_can_open`
detect = guess_can_open


def _read(path: Path) -> Any:
    import logging

    import pyvista as pv

    if path.suffix == ".vtk":
        _check_legacy(path)
    try:
        # VTK reports a bad file on stderr and through logging; turn that into one InputError
        logging.disable(logging.CRITICAL)
        with warnings.catch_warnings(), pv.vtk_verbosity("off"), \
                pv.VtkErrorCatcher(raise_errors=True, send_to_logging=False):
            warnings.simplefilter("ignore")
            mesh = pv.read(str(path))
    except Exception as exc:  # vtk raises many kinds
        msg = [ln for ln in str(exc).splitlines() if ln.strip() and not ln.startswith("ERROR: In ")]
        first = msg[0].split("): ", 1)[-1].strip() if msg else type(exc).__name__
        first = re.sub(r"\s*\(0x[0-9a-fA-F]+\)", "", first)
        raise InputError(path, f"cannot read as VTK: {first[:120]}") from None
    finally:
        logging.disable(logging.NOTSET)
    if isinstance(mesh, pv.MultiBlock):
        blocks = [b for b in mesh if b is not None and b.n_points]
        if len(blocks) != 1:
            raise InputError(path, "multi-block VTK files with several particle blocks are not supported")
        mesh = blocks[0]
    return mesh


_LEGACY_PER_POINT = {"VECTORS": 3, "NORMALS": 3, "TENSORS": 9, "TENSORS6": 6}


def _check_legacy(path: Path) -> None:
    """Check that every section of a legacy ASCII ``.vtk`` file holds as many numbers as its header says.

    VTK's legacy reader fills a truncated file with zeros without an error; this walk catches that (and
    non-numeric entries) and names the line. Binary legacy files and unknown sections are not checked.
    """
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(path, f"cannot read: {exc.strerror}") from None
    if not data.strip():
        raise InputError(path, "file is empty")
    lines = data.split(b"\n")
    if not lines[0].startswith(b"# vtk DataFile"):
        raise InputError(path, "line 1: not a legacy VTK file (no '# vtk DataFile Version' header)")
    if len(lines) < 4 or lines[2].strip().upper() != b"ASCII":
        return
    n = len(lines)
    k = 4

    def numbers(count: int, start: int, what: str) -> int:
        """Consume ``count`` numbers from line ``start``; return the next line index."""
        got = 0
        i = start
        while got < count:
            if i >= n:
                raise InputError(path, f"line {n}: file ends inside {what}: {got} of {count} numbers (truncated?)")
            toks = lines[i].split()
            for t in toks:
                try:
                    float(t)
                except ValueError:
                    raise InputError(path, f"line {i + 1}: {t[:20].decode('ascii', 'replace')!r} in {what} is not a "
                                           f"number ({got} of {count} numbers read)") from None
                got += 1
            i += 1
        if got != count:
            raise InputError(path, f"line {i}: {what} holds {got} numbers, expected {count}")
        return i

    npts = 0
    try:
        while k < n:
            w = lines[k].split()
            if not w:
                k += 1
                continue
            key = w[0].decode("ascii", "replace").upper()
            if key == "POINTS":
                npts = int(w[1])
                k = numbers(3 * npts, k + 1, "POINTS")
            elif key in ("VERTICES", "LINES", "POLYGONS", "TRIANGLE_STRIPS", "CELLS"):
                k += 1
                if k < n and lines[k].split()[:1] == [b"OFFSETS"]:
                    k = numbers(int(w[1]), k + 1, f"{key} OFFSETS")
                    if k < n and lines[k].split()[:1] == [b"CONNECTIVITY"]:
                        k = numbers(int(w[2]), k + 1, f"{key} CONNECTIVITY")
                else:
                    k = numbers(int(w[2]), k, key)
            elif key == "CELL_TYPES":
                k = numbers(int(w[1]), k + 1, key)
            elif key in ("POINT_DATA", "CELL_DATA"):
                npts = int(w[1])
                k += 1
            elif key == "FIELD":
                k += 1
                for _ in range(int(w[2])):
                    while k < n and not lines[k].split():
                        k += 1
                    if k >= n:
                        raise InputError(path, f"line {n}: file ends inside a FIELD block (truncated?)")
                    a = lines[k].split()
                    k = numbers(int(a[1]) * int(a[2]), k + 1, f"array {a[0].decode('ascii', 'replace')}")
            elif key == "SCALARS":
                ncomp = int(w[3]) if len(w) > 3 else 1
                k += 1
                if k < n and lines[k].split()[:1] == [b"LOOKUP_TABLE"]:
                    k += 1
                k = numbers(ncomp * npts, k, f"SCALARS {w[1].decode('ascii', 'replace')}")
            elif key in _LEGACY_PER_POINT:
                k = numbers(_LEGACY_PER_POINT[key] * npts, k + 1, f"{key} {w[1].decode('ascii', 'replace')}")
            elif key == "METADATA":
                return  # free-form block: stop checking
            else:
                return  # a section this walk does not know: leave it to VTK
    except (IndexError, ValueError):
        raise InputError(path, f"line {k + 1}: malformed legacy VTK header line "
                               f"{lines[k][:40].decode('ascii', 'replace')!r}") from None


def _field_time(mesh: Any) -> float | None:
    for key in ("TIME", "TimeValue", "time", "Time"):
        if key in mesh.field_data:
            arr = np.asarray(mesh.field_data[key]).reshape(-1)
            if arr.size:
                try:
                    t = float(arr[0])
                except (TypeError, ValueError):
                    return None
                return t if np.isfinite(t) else None
    return None


def _log(path: Path) -> Script:
    """A LAMMPS/LIGGGHTS log or input next to the files (LIGGGHTS dump custom/vtk): dt, boundary."""
    folder = path if path.is_dir() else path.parent
    return parse_script(script_candidates(folder)) if folder.is_dir() else Script()


def _items(path: Path, opts: dict[str, Any]) -> list[_Item]:
    dt = opts.get("dt")
    if dt is None:
        dt = _log(path).dt
    if dt is not None and not float(dt) > 0:
        raise ParameterError(f"dt must be positive, got {dt}")
    if path.suffix == ".pvd" and path.is_file():
        try:
            root = ET.parse(path).getroot()
        except (ET.ParseError, OSError) as exc:
            raise InputError(path, f"not a ParaView .pvd collection: {exc}") from None
        items: list[_Item] = []
        for ds in root.iter("DataSet"):
            fname = ds.get("file")
            if fname is None:
                continue
            try:
                tv = float(ds.get("timestep", len(items)))
            except ValueError:
                raise InputError(path, f"data set {fname!r} has a non-numeric timestep") from None
            items.append(_Item(path.parent / fname, tv, tv))
        if not items:
            raise InputError(path, "the .pvd collection lists no data sets")
        return sorted(items, key=lambda it: it.time)
    files = _files(path)
    items = []
    for f in files:
        num = _number(f)
        t = _xml_or_legacy_time(f)
        if t is None and f.suffix in (".vtp", ".vtu"):
            t = _field_time(_read(f))  # binary XML: read it (the TIME value is not in plain text)
        if t is None:
            t = (num if num is not None else float(len(items))) * (float(dt) if dt is not None else 1.0)
            t = float(f"{t:.12g}")
        items.append(_Item(f, t, num))
    times = [it.time for it in items]
    if len(set(times)) != len(times):
        raise InputError(path, "two VTK files give the same time; give dt= or a single file")
    return sorted(items, key=lambda it: it.time)


def _xml_or_legacy_time(f: Path) -> float | None:
    """TIME field-data value by a cheap text scan (avoids parsing the whole file for list_times)."""
    try:
        with open(f, "rb") as fh:
            head = fh.read(20000)
    except OSError:
        return None
    m = re.search(rb'Name="(?:TIME|TimeValue)"[^>]*>\s*([-+0-9.eE]+)', head)
    if m is None and f.suffix == ".vtk":
        m = re.search(rb"\n(?:TIME|TimeValue) 1 1 \w+\s*\n\s*([-+0-9.eE]+)", head)
    if m is None:
        return None
    try:
        t = float(m.group(1))
    except ValueError:
        raise InputError(f, f"TIME field value {m.group(1)[:20].decode('ascii', 'replace')!r} is not a number") from None
    if not np.isfinite(t):
        raise InputError(f, f"TIME field value {t!r} is not finite")
    return t


def list_times(path: Path, **options: Any) -> list[float]:
    """Times of the files of the series (see the module docstring)."""
    return [it.time for it in _items(Path(path), options)]


def read_series(path: Path, times: Sequence[float], **options: Any) -> Iterator[Snapshot]:
    """One :class:`Snapshot` per requested time (particles only)."""
    items = _items(Path(path), options)
    for t in times:
        cand = [it for it in items if abs(it.time - t) <= 1e-9 * max(abs(t), abs(it.time), 1e-300) or it.time == t]
        if not cand:
            raise InputError(path, f"no VTK file at time {t:g}")
        yield _build(cand[0], options, items)


def read(path: Path, time: float, **options: Any) -> Snapshot:
    """The snapshot at ``time`` [s], one of :func:`list_times`."""
    return next(iter(read_series(path, [time], **options)))


def _array(mesh: Any, key: str, opts: dict[str, Any], path: Path, ncomp: int) -> FloatArray | None:
    user = (opts.get("arrays") or {}).get(key)
    names = (user,) if user else ARRAY_NAMES[key]
    for nm in names:
        for data in (mesh.point_data, mesh.cell_data if mesh.n_cells == mesh.n_points else {}):
            if nm in data:
                a = np.asarray(data[nm], dtype=np.float64)
                if a.ndim == 1:
                    a = a[:, None]
                if a.shape != (mesh.n_points, ncomp):
                    raise InputError(path, f"array {nm!r} has shape {a.shape}, expected ({mesh.n_points}, {ncomp})")
                return a if ncomp > 1 else a[:, 0]
    if user:
        raise InputError(path, f"no array {user!r} (given for {key!r}); arrays: {', '.join(mesh.point_data.keys())}")
    return None


def _bbox(f: Path) -> FloatArray | None:
    num = re.findall(r"\d+", f.name)
    for q in sorted(f.parent.glob("*oundingBox*")):
        if num and num[-1] not in q.name:
            continue
        try:
            b = _read(q).bounds
        except InputError:
            continue
        return np.array([[b[0], b[2], b[4]], [b[1], b[3], b[5]]], dtype=np.float64)
    return None


def _build(it: _Item, opts: dict[str, Any], items: list[_Item]) -> Snapshot:
    """The snapshot of one VTK file (particles only)."""
    f = it.path
    mesh = _read(f)
    n = int(mesh.n_points)
    pos = np.asarray(mesh.points, dtype=np.float64).reshape(n, 3).copy()
    notes: list[str] = []
    diam, mass, rho = _size_and_mass(mesh, opts, f)
    vel = _array(mesh, "velocity", opts, f, 3)
    if vel is None:
        vel = np.zeros((n, 3))
        notes.append("no velocity array: v = 0")
    om = _array(mesh, "angular_velocity", opts, f, 3)
    if om is None:
        om = np.zeros((n, 3))
        notes.append("no angular velocity array: omega = 0")
    idf = _array(mesh, "id", opts, f, 1)
    ids = idf.astype(np.int64) if idf is not None else np.arange(n, dtype=np.int64)
    typ = _array(mesh, "type", opts, f, 1)
    fixed = np.zeros(n, bool)
    if opts.get("fixed_types") is not None:
        if typ is None:
            raise InputError(f, "fixed_types given but the file has no type array")
        ft = opts["fixed_types"]
        ft = [ft] if isinstance(ft, int | np.integer) else list(ft)
        fixed = np.isin(typ.astype(np.int64), np.asarray(ft, np.int64))
    bounds = _domain(f, pos, diam, opts, notes)
    periodic = _periodic(f, opts)
    L = bounds[1] - bounds[0]
    for ax in range(3):
        if periodic[ax] and L[ax] > 0:
            pos[:, ax] = bounds[0, ax] + np.mod(pos[:, ax] - bounds[0, ax], L[ax])
    order = np.argsort(ids, kind="stable")
    particles = Particles(ids[order], pos[order], vel[order], om[order], diam[order], mass[order], rho[order],
                          fixed[order])
    meta = _meta(it, mesh, typ, order, opts, notes)
    snap = Snapshot(time=float(it.time), particles=particles, bounds=bounds, periodic=periodic,
                    gravity=None if opts.get("gravity") is None else np.asarray(opts["gravity"], float).reshape(3),
                    source=str(f), format="vtk", metadata=meta)
    return snap.validate()


def _size_and_mass(mesh: Any, opts: dict[str, Any], f: Path) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Diameters [m], masses [kg] and densities [kg/m^3] (from the arrays, else ``diameter=``/``density=``)."""
    n = int(mesh.n_points)
    rad = _array(mesh, "radius", opts, f, 1)
    diam = 2.0 * rad if rad is not None else _array(mesh, "diameter", opts, f, 1)
    if diam is None:
        if opts.get("diameter") is None:
            raise InputError(f, "no radius or diameter point array (give arrays={'radius': NAME} or diameter=)")
        diam = np.full(n, float(opts["diameter"]))
    vol = np.pi / 6.0 * diam**3
    mass = _array(mesh, "mass", opts, f, 1)
    if mass is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            rho = mass / vol
    else:
        rho_a = _array(mesh, "density", opts, f, 1)
        if rho_a is None:
            if opts.get("density") is None:
                raise InputError(f, "no mass or density point array (give density=)")
            rho_a = np.full(n, float(opts["density"]))
        rho = rho_a
        mass = rho * vol
    return diam, mass, rho


def _domain(f: Path, pos: FloatArray, diam: FloatArray, opts: dict[str, Any], notes: list[str]) -> FloatArray:
    """(2, 3) domain [m]: ``bounds=``, else the LIGGGHTS boundingBox file, else the particles' extent."""
    n = pos.shape[0]
    if opts.get("bounds") is not None:
        return np.asarray(opts["bounds"], dtype=np.float64).reshape(2, 3)
    bb = _bbox(f)
    if bb is not None:
        return bb
    r = float(diam.max()) / 2 if n else 0.0
    notes.append("domain = particle extent (no bounds= and no boundingBox file)")
    return np.array([pos.min(0) - r, pos.max(0) + r]) if n else np.zeros((2, 3))


def _periodic(f: Path, opts: dict[str, Any]) -> tuple[bool, bool, bool]:
    """Periodic axes: ``periodic=``, else the ``boundary`` of a LAMMPS/LIGGGHTS log next to the file, else none."""
    per = opts.get("periodic")
    if per is None:
        bnd = _log(f).boundary
        per = tuple(b == "p" for b in bnd) if bnd is not None else (False, False, False)
    periodic = tuple(bool(x) for x in per)
    if len(periodic) != 3:
        raise ParameterError("periodic must be three booleans")
    return (periodic[0], periodic[1], periodic[2])


def _meta(it: _Item, mesh: Any, typ: FloatArray | None, order: NDArray[np.intp], opts: dict[str, Any],
          notes: list[str]) -> dict[str, Any]:
    """Types, where the time comes from, the file number, the other point arrays (``per_atom``), notes."""
    meta: dict[str, Any] = {}
    if typ is not None:
        meta["types"] = typ[order].astype(np.int64)
    if _field_time(mesh) is None and opts.get("dt") is None and _log(it.path).dt is None:
        meta["time_unit"] = "file number"
        notes.append("no TIME field data and no dt=: time = the number in the file name")
    if it.number is not None:
        meta["file_number"] = it.number
    known = {nm for names in ARRAY_NAMES.values() for nm in names}
    meta["per_atom"] = {k: np.asarray(mesh.point_data[k])[order] for k in mesh.point_data.keys() if k not in known}
    if notes:
        meta["notes"] = notes
    return meta
