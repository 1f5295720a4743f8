"""Reader for LAMMPS and LIGGGHTS text dumps (``dump custom`` particles, ``dump local`` contacts).

What is read
------------
* Particle dumps (``ITEM: ATOMS ...``): plain or ``.gz``, one or many snapshots per file, any column
  order. Positions from ``x y z`` (wrapped; ``ix iy iz`` are then ignored), ``xu yu zu`` (unwrapped) or
  ``xs ys zs`` / ``xsu ysu zsu`` (scaled); they are wrapped into the box along periodic axes. Size from
  ``radius`` or ``diameter``; mass from ``mass`` or ``density``; ``vx vy vz``; ``omegax..`` or
  ``angmomx..`` (omega = L / (0.4 m r^2)). Unused columns (``fx``, ``c_sp[1]``, ...) are kept in
  ``snapshot.metadata["per_atom"]``; per-atom stress x volume computes (``compute stress/atom``) as
  (N, 3, 3) tensors [Pa m^3], tension-positive, in ``metadata["atom_stress"][compute_id]``.
* Pair contacts from ``dump local`` of LIGGGHTS ``compute pair/gran/local`` or LAMMPS
  ``compute property/local patom1 patom2`` + ``compute pair/local`` (normal ``fx fy fz`` plus the
  tangential ``p1 p2 p3`` and branch ``p10 p11 p12`` of ``pair_style granular``).
* Wall contacts from LIGGGHTS ``compute wall/gran/local`` or from LAMMPS's per-atom
  ``fix wall/gran ... contacts`` columns ``f_ID[1..8]`` in the particle dump.

The meaning of ``c_ID[k]`` columns is taken from the input script / log found next to the dumps (the
dump's folder and its parent), else from the layouts of the documented chute runs; ``contact_columns=``
and ``wall_columns=`` (dicts from our names to file column names) override it.

Options
-------
dt: float
    Time step [s]; default: the last ``timestep`` command of the log/input; else the dump's own
    ``ITEM: TIME`` (``dump_modify time yes``); else time = step number (``metadata["time_unit"] ==
    "timestep"``, with a note in ``metadata["notes"]``).
contacts, walls:
    Contact / wall ``dump local`` file(s): a path, a glob or a list; ``False`` to ignore them. Default:
    found by name in the particle dump's folder (same time step number).
fixed_types: iterable of int
    Atom types marked ``particles.fixed`` (e.g. ``[2]`` for a frozen base).
columns, contact_columns, wall_columns: dict
    Map our names to the file's column names (see ``PARTICLE_NAMES``, ``PAIR_NAMES``, ``WALL_NAMES``).
input: path
    Log file or input script to read compute definitions, dt and gravity from.
gravity: 3 floats
    Overrides the gravity found in the log/input [m/s^2].
density: float
    Material density [kg/m^3] when the dump has neither mass nor density.
"""

from __future__ import annotations

import glob as _glob
import gzip
import itertools
import math
import re
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError, ParameterError
from ..snapshot import Contacts, Particles, Snapshot, Walls, minimum_image

FloatArray = NDArray[np.float64]

__all__ = ["detect", "list_times", "read_series", "read_blocks", "DumpBlock"]

# ----------------------------------------------------------------------------------------- text helpers
_NUM_RE = re.compile(r"(\d+)")


class _SafeText:
    """A text file whose read errors (corrupt gzip stream, I/O error) become :class:`InputError`."""

    def __init__(self, fh: IO[str], path: Path) -> None:
        self._fh = fh
        self.path = path

    def _fail(self, exc: BaseException) -> InputError:
        if isinstance(exc, EOFError) or (self.path.suffix == ".gz" and isinstance(exc, OSError | zlib.error)):
            why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            return InputError(self.path, f"corrupt or truncated gzip file ({why})")
        return InputError(self.path, f"cannot read: {getattr(exc, 'strerror', None) or exc}")

    def readline(self) -> str:
        try:
            return self._fh.readline()
        except (OSError, EOFError, zlib.error) as exc:
            raise self._fail(exc) from None

    def __iter__(self) -> Iterator[str]:
        try:
            yield from self._fh
        except (OSError, EOFError, zlib.error) as exc:
            raise self._fail(exc) from None

    def readlines_n(self, n: int) -> list[str]:
        """The next ``n`` lines (fewer at the end of the file)."""
        try:
            return list(itertools.islice(self._fh, n))
        except (OSError, EOFError, zlib.error) as exc:
            raise self._fail(exc) from None

    def read(self) -> str:
        try:
            return self._fh.read()
        except (OSError, EOFError, zlib.error) as exc:
            raise self._fail(exc) from None

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> _SafeText:
        return self

    def __exit__(self, *args: object) -> None:
        self.close()


def open_text(path: Path) -> _SafeText:
    """Open a text file for reading, transparently decompressing ``.gz`` files; read errors (a corrupt
    gzip stream, ...) raise :class:`InputError` naming the file."""
    try:
        if path.suffix == ".gz":
            return _SafeText(gzip.open(path, "rt", encoding="utf-8", errors="replace"), path)
        return _SafeText(open(path, encoding="utf-8", errors="replace"), path)
    except IsADirectoryError:
        raise InputError(path, "is a directory, expected a file") from None
    except OSError as exc:
        raise InputError(path, f"cannot open: {exc.strerror or exc}") from None


def head_lines(path: Path, n: int) -> list[str]:
    """The first ``n`` lines of a (possibly gzipped) text file; ``[]`` if it cannot be read as text."""
    out: list[str] = []
    try:
        with open_text(path) as fh:
            for _ in range(n):
                line = fh.readline()
                if not line:
                    break
                out.append(line)
    except (OSError, InputError, EOFError, UnicodeDecodeError, zlib.error):
        return []
    return out


def parse_rows(lines: Sequence[str], ncol: int, path: Path, first_line: int, what: str = "row") -> FloatArray:
    """Parse whitespace-separated numeric rows into an (n, ncol) float array.

    ``first_line`` is the 1-based line number of ``lines[0]`` in ``path`` (for error messages). A row
    with the wrong number of values, a non-numeric or a non-finite value (nan, inf) raises
    :class:`InputError` naming the file and line.
    """
    n = len(lines)
    if n == 0:
        return np.zeros((0, ncol))
    tokens = " ".join(lines).split()
    if len(tokens) == n * ncol:
        try:
            arr = np.array(tokens, dtype=np.float64).reshape(n, ncol)
        except ValueError:
            pass
        else:
            if np.all(np.isfinite(arr)):
                return arr
            r, c = (int(v[0]) for v in np.nonzero(~np.isfinite(arr)))
            raise InputError(path, f"value {lines[r].split()[c]!r} in column {c + 1} of the {what} is not "
                                   "finite (nan or inf)", first_line + r)
    for k, line in enumerate(lines):
        parts = line.split()
        if len(parts) != ncol:
            raise InputError(path, f"{what} has {len(parts)} values, expected {ncol}", first_line + k)
        for tok in parts:
            try:
                float(tok)
            except ValueError:
                raise InputError(path, f"non-numeric value {tok[:30]!r} in {what}", first_line + k) from None
    raise InputError(path, f"cannot parse the {what}s", first_line)  # pragma: no cover


def step_from_name(path: Path) -> int | None:
    """The last digit group of the file name (the step of ``particles_210000.dump[.gz]``)."""
    nums = _NUM_RE.findall(path.name.removesuffix(".gz"))
    return int(nums[-1]) if nums else None


def name_pattern(path: Path) -> str:
    """The file name with every digit group replaced by ``*``."""
    return _NUM_RE.sub("*", path.name)


# ----------------------------------------------------------------------------------------- dump blocks
@dataclass
class DumpBlock:
    """One snapshot of a dump file.

    ``kind`` is ``"ATOMS"`` or ``"ENTRIES"``; ``data`` is (n, ncol); ``lo``/``hi`` the box [m];
    ``flags`` the boundary flags per axis (``"pp"``, ``"ff"``, ...); ``line`` the 1-based line of the
    first data row in ``path``.
    """

    path: Path
    timestep: int
    kind: str
    columns: list[str]
    data: FloatArray | None
    lo: FloatArray
    hi: FloatArray
    flags: tuple[str, str, str]
    line: int
    time: float | None = None

    @property
    def n(self) -> int:
        return 0 if self.data is None else int(self.data.shape[0])

    def col(self, name: str) -> FloatArray:
        assert self.data is not None
        return self.data[:, self.columns.index(name)]

    @property
    def periodic(self) -> tuple[bool, bool, bool]:
        return (self.flags[0] == "pp", self.flags[1] == "pp", self.flags[2] == "pp")


def _is_dump(path: Path) -> str | None:
    """``"ATOMS"`` / ``"ENTRIES"`` if ``path`` is a LAMMPS text dump, else ``None``."""
    if not path.is_file():
        return None
    head = head_lines(path, 14)
    if not head or not head[0].startswith("ITEM:"):
        return None
    for line in head:
        if line.startswith("ITEM: ATOMS"):
            return "ATOMS"
        if line.startswith("ITEM: ENTRIES"):
            return "ENTRIES"
    return "BROKEN" if head[0].startswith("ITEM: TIMESTEP") else None


def read_blocks(path: Path, want: set[int] | None = None, parse: bool = True) -> Iterator[DumpBlock]:
    """Iterate over the snapshots of a dump file.

    Blocks whose time step is not in ``want`` (or all, with ``parse=False``) are skipped without
    parsing their rows (``data is None``). Raises :class:`InputError` on malformed headers, truncated
    blocks and non-numeric entries, naming the file and line.
    """
    with open_text(path) as fh:
        lineno = 0

        def nxt() -> str | None:
            nonlocal lineno
            s = fh.readline()
            if not s:
                return None
            lineno += 1
            return s

        def need(what: str) -> str:
            s = nxt()
            if s is None:
                raise InputError(path, f"file ends inside a snapshot header (expected {what})", lineno + 1)
            return s

        line = nxt()
        prev: tuple[int, str] | None = None  # (count, 'NUMBER OF ...') of the block just read
        while line is not None:
            if not line.strip():
                line = nxt()
                continue
            if not line.startswith("ITEM:"):
                if prev is not None:
                    raise InputError(path, f"more rows than the {prev[1]} ({prev[0]}) of the snapshot before "
                                           "announce (or a missing 'ITEM: TIMESTEP' line)", lineno)
                raise InputError(path, f"expected 'ITEM: TIMESTEP', found {line.strip()[:40]!r}", lineno)
            timestep: int | None = None
            time: float | None = None
            natoms: int | None = None
            lo = np.zeros(3)
            hi = np.zeros(3)
            flags: tuple[str, str, str] = ("pp", "pp", "pp")
            columns: list[str] | None = None
            kind = ""
            while columns is None:
                item = line.strip()[5:].strip()
                if item.startswith("TIMESTEP"):
                    s = need("the time step")
                    try:
                        timestep = int(s.split()[0]) if s.split()[0].isdigit() else int(float(s.split()[0]))
                    except (ValueError, IndexError, OverflowError):
                        raise InputError(path, f"bad time step {s.strip()!r}", lineno) from None
                elif item.startswith("TIME"):
                    s = need("the time")
                    try:
                        time = float(s.split()[0])
                        if not math.isfinite(time):
                            raise ValueError
                    except (ValueError, IndexError):
                        raise InputError(path, f"bad time {s.strip()!r}", lineno) from None
                elif item.startswith("UNITS"):
                    need("the units")
                elif item.startswith("NUMBER OF"):
                    s = need("the number of atoms")
                    try:
                        natoms = int(s.split()[0])
                        if natoms < 0:
                            raise ValueError
                    except (ValueError, IndexError):
                        raise InputError(path, f"bad number of atoms/entries {s.strip()!r}", lineno) from None
                elif item.startswith("BOX BOUNDS"):
                    words = item.split()[2:]
                    if words[:3] == ["xy", "xz", "yz"]:
                        raise InputError(path, "triclinic boxes are not supported", lineno)
                    if len(words) >= 3:
                        flags = (words[0], words[1], words[2])
                    for ax in range(3):
                        s = need("box bounds")
                        try:
                            v = [float(x) for x in s.split()]
                            lo[ax], hi[ax] = v[0], v[1]
                            if not (math.isfinite(v[0]) and math.isfinite(v[1]) and v[0] <= v[1]):
                                raise ValueError
                        except (ValueError, IndexError):
                            raise InputError(path, f"bad box bounds {s.strip()!r}", lineno) from None
                elif item.startswith("ATOMS") or item.startswith("ENTRIES"):
                    kind = item.split()[0]
                    columns = item.split()[1:]
                    break
                else:
                    raise InputError(path, f"unknown header item {item[:40]!r}", lineno)
                line = need("'ITEM: ATOMS' or 'ITEM: ENTRIES'")
                if not line.startswith("ITEM:"):
                    raise InputError(path, f"expected an ITEM line (TIMESTEP, NUMBER OF ATOMS, BOX BOUNDS or "
                                           f"ATOMS), found {line.strip()[:40]!r}", lineno)
            if timestep is None or natoms is None:
                what = "ITEM: TIMESTEP" if timestep is None else "ITEM: NUMBER OF ATOMS/ENTRIES"
                raise InputError(path, f"snapshot header lacks the {what} line", lineno)
            first = lineno + 1
            rows: list[str] = []
            for _ in range(natoms):
                row = nxt()
                if row is None or row.startswith("ITEM:"):
                    raise InputError(path, f"truncated snapshot at step {timestep}: {natoms} rows "
                                           f"announced, {len(rows)} found", lineno if row is not None else lineno + 1)
                rows.append(row)
            data = None
            if parse and (want is None or timestep in want):
                data = parse_rows(rows, len(columns), path, first, what="row")
            yield DumpBlock(path, timestep, kind, columns, data, lo.copy(), hi.copy(), flags, first, time)
            prev = (natoms, "NUMBER OF " + ("ATOMS" if kind == "ATOMS" else "ENTRIES"))
            line = nxt()


# ----------------------------------------------------------------------------------------- input script
_LIGGGHTS_ORDER: tuple[tuple[str, int], ...] = (
    ("pos", 6), ("vel", 6), ("id", 3), ("force", 3), ("force_normal", 3), ("force_tangential", 3),
    ("torque", 3), ("history", 3), ("contactArea", 1), ("delta", 1), ("heatFlux", 1), ("contactPoint", 3),
)
_LIGGGHTS_NAMES_PAIR: dict[str, list[str]] = {
    "pos": ["x1", "y1", "z1", "x2", "y2", "z2"], "vel": ["v1x", "v1y", "v1z", "v2x", "v2y", "v2z"],
    "id": ["id1", "id2", "per"], "force": ["fx", "fy", "fz"], "force_normal": ["fnx", "fny", "fnz"],
    "force_tangential": ["ftx", "fty", "ftz"], "torque": ["tqx", "tqy", "tqz"],
    "history": ["h1", "h2", "h3"], "contactArea": ["area"], "delta": ["delta"], "heatFlux": ["heatflux"],
    "contactPoint": ["cx", "cy", "cz"],
}
_LIGGGHTS_NAMES_WALL: dict[str, list[str]] = dict(
    _LIGGGHTS_NAMES_PAIR, pos=["px", "py", "pz", "x", "y", "z"], id=["mesh", "tri", "id"]
)

#: our names for the particle-dump quantities (keys of ``columns=``)
PARTICLE_NAMES = ("id", "type", "x", "y", "z", "xu", "yu", "zu", "xs", "ys", "zs", "xsu", "ysu", "zsu",
                  "vx", "vy", "vz", "omegax", "omegay", "omegaz", "angmomx", "angmomy", "angmomz",
                  "radius", "diameter", "mass", "density")
#: our names for pair-contact columns (keys of ``contact_columns=``): ids, total force on 1 (fx..) or
#: normal (fnx..) + tangential (ftx..) parts, branch x1 - x2 (bx..) or positions, contact point, overlap
PAIR_NAMES = ("id1", "id2", "fx", "fy", "fz", "fnx", "fny", "fnz", "ftx", "fty", "ftz", "bx", "by", "bz",
              "x1", "y1", "z1", "x2", "y2", "z2", "cx", "cy", "cz", "delta", "dist", "per")
#: our names for wall-contact columns (keys of ``wall_columns=``)
WALL_NAMES = ("id", "fx", "fy", "fz", "px", "py", "pz", "mesh", "delta")


@dataclass
class Script:
    """What the log / input script says: computes, fixes, pair style, dt, gravity, program."""

    files: list[Path] = field(default_factory=list)
    computes: dict[str, list[str]] = field(default_factory=dict)
    fixes: dict[str, list[str]] = field(default_factory=dict)
    pair_style: str | None = None
    dt: float | None = None
    dt_values: list[float] = field(default_factory=list)
    gravity: FloatArray | None = None
    program: str | None = None
    boundary: tuple[str, str, str] | None = None


def script_candidates(folder: Path) -> list[Path]:
    out: list[Path] = []
    for d in (folder, folder.parent):
        try:
            names = sorted(d.iterdir())
        except OSError:
            continue
        logs = [p for p in names if p.is_file() and (p.name.startswith("log.") or p.name.endswith(".log")
                                                      or p.name == "log.lammps")]
        ins = [p for p in names if p.is_file() and (p.name.startswith("in.") or p.suffix == ".in")]
        out += logs + ins
        if out:
            break
    return out


def parse_script(files: Sequence[Path]) -> Script:
    """Parse LAMMPS/LIGGGHTS logs or input scripts (logs first: they hold the substituted lines)."""
    sc = Script(files=list(files))
    for f in files:
        try:
            text = f.read_text(encoding="utf-8", errors="replace")
        except OSError:
            continue
        if sc.program is None:
            first = text[:400]
            if "LIGGGHTS" in first:
                sc.program = "liggghts"
            elif first.startswith("LAMMPS"):
                sc.program = "lammps"
        text = re.sub(r"&\s*\n", " ", text)
        dts: list[float] = []
        for raw in text.splitlines():
            line = raw.split("#", 1)[0].strip()
            if not line or "${" in line or "$(" in line:
                continue
            w = line.split()
            try:
                if w[0] == "timestep" and len(w) >= 2:
                    dts.append(float(w[1]))
                elif w[0] == "compute" and len(w) >= 4:
                    sc.computes.setdefault(w[1], w[2:])
                elif w[0] == "fix" and len(w) >= 4:
                    sc.fixes[w[1]] = w[2:]
                    if w[3] == "gravity" and len(w) >= 9 and w[5] == "vector":
                        vec = np.array([float(x) for x in w[6:9]])
                        g = float(w[4]) * vec / np.linalg.norm(vec) if np.linalg.norm(vec) > 0 else None
                        if g is not None and np.all(np.isfinite(g)):
                            sc.gravity = g
                elif w[0] == "boundary" and len(w) >= 4:
                    sc.boundary = (w[1], w[2], w[3])
                elif w[0] == "pair_style" and len(w) >= 2 and sc.pair_style is None:
                    sc.pair_style = w[1]
                    if w[1] == "gran" and sc.program is None:
                        sc.program = "liggghts"
            except (ValueError, IndexError, ZeroDivisionError):
                continue
        if dts and sc.dt is None:
            sc.dt = dts[-1]
            sc.dt_values = dts
        if sc.computes or sc.fixes or sc.dt is not None:
            break  # the first useful file (a log, when there is one) is the whole story
    if sc.program is None and any(a[1:2] == ["pair/gran/local"] for a in sc.computes.values()):
        sc.program = "liggghts"
    return sc


def _compute_names(cid: str, args: list[str], pair_style: str | None, path: Path) -> list[str] | None:
    """Our names for the vector columns 1..k of compute ``cid`` (None if the style is unknown)."""
    style = args[1] if len(args) > 1 else ""
    kw = args[2:]
    if style in ("pair/gran/local", "wall/gran/local"):
        table = _LIGGGHTS_NAMES_PAIR if style.startswith("pair") else _LIGGGHTS_NAMES_WALL
        keys = [k for k in kw if k in table] or ["pos", "vel", "id", "force", "torque"]
        names: list[str] = []
        for k, _nv in _LIGGGHTS_ORDER:
            if k in keys:
                names += table[k]
        return names
    if style == "property/local":
        out = []
        for k in kw:
            if k == "cutoff":
                break
            out.append({"patom1": "id1", "patom2": "id2", "batom1": "id1", "batom2": "id2"}.get(k, k))
        return out
    if style == "pair/local":
        out = []
        gran = pair_style in ("granular",) or pair_style is None
        for k in kw:
            if k == "cutoff":
                break
            if k in ("fx", "fy", "fz"):
                out.append("fn" + k[1])
            elif k == "force":
                out.append("fscalar")
            elif re.fullmatch(r"p\d+", k):
                p = int(k[1:])
                if p in (1, 2, 3) and (gran or (pair_style or "").startswith("gran")):
                    out.append("ft" + "xyz"[p - 1])
                elif p in (10, 11, 12) and gran:
                    out.append("b" + "xyz"[p - 10])
                else:
                    out.append(k)
            else:
                out.append(k)
        return out
    return None


_CREF = re.compile(r"^c_([^\[\]]+)(?:\[(\d+)\])?$")


def _schema(block: DumpBlock, script: Script, user: dict[str, Any] | None) -> dict[str, int]:
    """Map our column names to column indices of a ``dump local`` block."""
    cols = block.columns
    out: dict[str, int] = {}
    if user:
        for ours, theirs in user.items():
            if isinstance(theirs, int):
                if not 0 <= theirs < len(cols):
                    raise ParameterError(f"column index {theirs} for {ours!r} outside 0..{len(cols) - 1}")
                out[ours] = theirs
            elif theirs in cols:
                out[ours] = cols.index(theirs)
            else:
                raise InputError(block.path, f"column {theirs!r} (given for {ours!r}) is not in the header "
                                             f"({' '.join(cols)})", block.line - 1)
        return out
    for k, c in enumerate(cols):
        m = _CREF.match(c)
        if not m or m.group(1) not in script.computes:
            continue
        names = _compute_names(m.group(1), script.computes[m.group(1)], script.pair_style, block.path)
        if names is None:
            continue
        idx = int(m.group(2) or 1) - 1
        if idx < len(names):
            out.setdefault(names[idx], k)
    return out


def _fallback_schema(block: DumpBlock) -> tuple[str, dict[str, int]] | None:
    """Layouts of the documented chute runs, used when no input script says what c_ID[k] means."""
    cols = block.columns
    refs = [_CREF.match(c) for c in cols]
    if not all(refs):
        return None
    ids = [m.group(1) for m in refs if m]
    name = block.path.name.lower()
    if len(cols) == 16 and len(set(ids)) == 1:
        kind = "wall" if ("pw" in name or "wall" in name) else "pair"
        table = _LIGGGHTS_NAMES_WALL if kind == "wall" else _LIGGGHTS_NAMES_PAIR
        names = sum((table[k] for k in ("pos", "id", "force", "delta", "contactPoint")), [])
        return kind, {n: k for k, n in enumerate(names)}
    if len(cols) == 13 and len(set(ids[:2])) == 1 and len(set(ids[2:])) == 1 and ids[0] != ids[2]:
        names = ["id1", "id2", "dist", "fnx", "fny", "fnz", "ftx", "fty", "ftz", "ftmag", "bx", "by", "bz"]
        return "pair", {n: k for k, n in enumerate(names)}
    return None


def _classify(block: DumpBlock, script: Script) -> str | None:
    """``"pair"`` or ``"wall"`` for a dump local block, from the compute styles."""
    for c in block.columns:
        m = _CREF.match(c)
        if m and m.group(1) in script.computes:
            style = script.computes[m.group(1)][1] if len(script.computes[m.group(1)]) > 1 else ""
            if style == "wall/gran/local":
                return "wall"
            if style in ("pair/gran/local", "pair/local"):
                return "pair"
    fb = _fallback_schema(block)
    return fb[0] if fb else None


# ----------------------------------------------------------------------------------------- series
@dataclass
class _Entry:
    timestep: int
    file: Path
    ordinal: int
    time: float | None = None


@dataclass
class _Series:
    entries: list[_Entry]
    times: list[float]
    dt: float | None
    script: Script


def _expand(spec: Any) -> list[Path]:
    if spec is None:
        return []
    if isinstance(spec, str | Path):
        s = str(spec)
        if any(ch in s for ch in "*?["):
            return sorted((Path(p) for p in _glob.glob(s)), key=_sort_key)
        p = Path(s)
        if p.is_dir():
            return sorted((q for q in p.iterdir() if _is_dump(q)), key=_sort_key)
        return [p]
    return [Path(x) for x in spec]


def _sort_key(p: Path) -> tuple[str, int]:
    s = step_from_name(p)
    return (name_pattern(p), -1 if s is None else s)


def _particle_files(path: Path) -> list[Path]:
    s = str(path)
    if any(ch in s for ch in "*?[") and not path.exists():
        files = [p for p in _expand(s) if _is_dump(p) == "ATOMS"]
        if not files:
            raise InputError(path, "no LAMMPS/LIGGGHTS particle dump matches this pattern")
        return files
    if path.is_dir():
        for d in (path, path / "post"):
            if not d.is_dir():
                continue
            files = [p for p in sorted(d.iterdir()) if _is_dump(p) == "ATOMS"]
            if files:
                groups: dict[str, list[Path]] = {}
                for f in files:
                    groups.setdefault(name_pattern(f), []).append(f)
                if len(groups) > 1:
                    named = [g for g in groups if "part" in g.lower()]
                    if len(named) == 1:
                        return sorted(groups[named[0]], key=_sort_key)
                    raise InputError(d, "several series of particle dumps here ("
                                        + ", ".join(sorted(groups)) + "); give a file or a glob")
                return sorted(files, key=_sort_key)
        raise InputError(path, "no LAMMPS/LIGGGHTS particle dump (ITEM: ATOMS) in this folder")
    kind = _is_dump(path)
    if kind == "BROKEN":  # a dump whose header is damaged: let read_blocks say what is wrong
        return [path]
    if kind != "ATOMS":
        raise InputError(path, "not a LAMMPS/LIGGGHTS particle dump (no 'ITEM: ATOMS' header)"
                         if kind is None else "this is a dump local file; give the particle dump")
    return [path]


def _series(path: Path, opts: dict[str, Any]) -> _Series:
    files = _particle_files(path)
    folder = files[0].parent
    sfiles = [Path(opts["input"])] if opts.get("input") else script_candidates(folder)
    script = parse_script(sfiles)
    dt = opts.get("dt")
    if dt is not None:
        dt = float(dt)
        if not dt > 0:
            raise ParameterError(f"dt must be positive, got {dt}")
    else:
        dt = script.dt
    entries: list[_Entry] = []
    for f in files:
        for k, b in enumerate(read_blocks(f, parse=False)):
            entries.append(_Entry(b.timestep, f, k, b.time))
    entries.sort(key=lambda e: e.timestep)
    steps = [e.timestep for e in entries]
    if len(set(steps)) != len(steps):
        dup = sorted({s for s in steps if steps.count(s) > 1})[:3]
        raise InputError(path, f"time step(s) {dup} appear in more than one particle snapshot")
    if dt is None and entries and all(e.time is not None for e in entries):
        times = [float(e.time) for e in entries if e.time is not None]  # 'ITEM: TIME' (dump_modify time yes)
    else:
        times = [float(f"{s * dt:.12g}") if dt is not None else float(s) for s in steps]
    return _Series(entries, times, dt, script)


def detect(path: Path) -> bool:
    """True for a LAMMPS/LIGGGHTS particle dump, a glob of them, or a folder (or its ``post/``) holding them."""
    try:
        _particle_files(Path(path))
    except InputError:
        return False
    return True


def list_times(path: Path, **options: Any) -> list[float]:
    """Snapshot times [s] (time step x dt; the bare step number when dt is unknown)."""
    return _series(Path(path), options).times


def read_series(path: Path, times: list[float], **options: Any) -> Iterator[Snapshot]:
    """Yield one :class:`Snapshot` per requested time (see the module docstring for the options)."""
    ser = _series(Path(path), options)
    cache: _LocalIndex | None = None
    for t in times:
        k = _nearest(ser.times, t, path)
        e = ser.entries[k]
        block = next(b for i, b in enumerate(read_blocks(e.file, want={e.timestep})) if i == e.ordinal)
        if cache is None:
            cache = _LocalIndex(e.file, options, ser.script)
        yield _build(block, ser, cache, options, ser.times[k])


def _nearest(avail: Sequence[float], t: float, path: Path) -> int:
    if not avail:
        raise InputError(path, "no snapshots")
    arr = np.asarray(avail)
    k = int(np.argmin(np.abs(arr - t)))
    if abs(arr[k] - t) > 1e-9 * max(abs(t), abs(arr[k]), 1e-300) and arr[k] != t:
        raise InputError(path, f"no snapshot at time {t:g}")
    return k


# ----------------------------------------------------------------------------------------- local files
class _LocalIndex:
    """Finds the pair and wall ``dump local`` blocks of a time step."""

    def __init__(self, particle_file: Path, opts: dict[str, Any], script: Script) -> None:
        self.script = script
        self.opts = opts
        self.files: dict[str, list[Path]] = {"pair": [], "wall": []}
        self.index: dict[str, dict[int, tuple[Path, int]]] = {"pair": {}, "wall": {}}
        self.scanned: set[Path] = set()
        for kind, key in (("pair", "contacts"), ("wall", "walls")):
            spec = opts.get(key)
            if spec is False:
                continue
            if spec is not None:
                files = _expand(spec)
                for f in files:
                    if not f.is_file():
                        raise InputError(f, f"{key} file not found")
                self.files[kind] = files
        auto = [k for k, key in (("pair", "contacts"), ("wall", "walls")) if opts.get(key) is None]
        if auto:
            for f in sorted(particle_file.parent.iterdir(), key=_sort_key):
                if f == particle_file or _is_dump(f) != "ENTRIES":
                    continue
                b = next(read_blocks(f, parse=False), None)
                if b is None:
                    continue
                lkind = _classify(b, script)
                if lkind is not None and lkind in auto:
                    self.files[lkind].append(f)

    def find(self, kind: str, step: int) -> DumpBlock | None:
        idx = self.index[kind]
        if step not in idx:
            files = self.files[kind]
            byname = [f for f in files if step_from_name(f) == step]
            for f in byname + [f for f in files if f not in byname]:
                if f in self.scanned:
                    continue
                self.scanned.add(f)
                for k, b in enumerate(read_blocks(f, parse=False)):
                    if b.kind != "ENTRIES":
                        raise InputError(f, "not a dump local file (no 'ITEM: ENTRIES' header)", b.line - 1)
                    idx.setdefault(b.timestep, (f, k))
                if step in idx:
                    break
        if step not in idx:
            return None
        f, k = idx[step]
        return next(b for i, b in enumerate(read_blocks(f, want={step})) if i == k)


# ----------------------------------------------------------------------------------------- building
def _pick(cols: dict[str, int], *names: str) -> str | None:
    for n in names:
        if n in cols:
            return n
    return None


def _build(block: DumpBlock, ser: _Series, loc: _LocalIndex, opts: dict[str, Any], time: float) -> Snapshot:
    path = block.path
    assert block.data is not None
    user = dict(opts.get("columns") or {})
    colidx = {c: k for k, c in enumerate(block.columns)}
    for ours, theirs in user.items():
        if theirs not in colidx:
            raise InputError(path, f"column {theirs!r} (given for {ours!r}) is not in the header", block.line - 1)
    cmap: dict[str, int] = {n: colidx[n] for n in PARTICLE_NAMES if n in colidx}
    cmap.update({ours: colidx[theirs] for ours, theirs in user.items()})
    data = block.data
    used: set[int] = set()

    def col(name: str) -> FloatArray:
        used.add(cmap[name])
        return data[:, cmap[name]]

    def missing(what: str) -> InputError:
        return InputError(path, f"missing column(s) for {what} in 'ITEM: ATOMS {' '.join(block.columns)}'",
                          block.line - 1)

    n = block.n
    lo, hi = block.lo, block.hi
    L = hi - lo
    periodic = block.periodic
    if "id" not in cmap:
        raise missing("the atom id (id)")
    ids_f = col("id")
    if n and not np.all((ids_f == np.floor(ids_f)) & (np.abs(ids_f) < 2**62)):
        k = int(np.argmin(ids_f == np.floor(ids_f)))
        raise InputError(path, f"atom id {ids_f[k]!r} is not an integer", block.line + k)
    ids = ids_f.astype(np.int64)
    pos = np.zeros((n, 3))
    for ax, a in enumerate("xyz"):
        if a in cmap:
            pos[:, ax] = col(a)
        elif a + "u" in cmap:
            pos[:, ax] = col(a + "u")
        elif a + "s" in cmap:
            pos[:, ax] = lo[ax] + col(a + "s") * L[ax]
        elif a + "su" in cmap:
            pos[:, ax] = lo[ax] + col(a + "su") * L[ax]
        else:
            raise missing(f"the {a} position ({a}, {a}u, {a}s or {a}su)")
        for extra in ("i" + a,):
            if extra in colidx:
                used.add(colidx[extra])
        if periodic[ax] and L[ax] > 0:
            pos[:, ax] = lo[ax] + np.mod(pos[:, ax] - lo[ax], L[ax])
    if "radius" in cmap:
        diam = 2.0 * col("radius")
    elif "diameter" in cmap:
        diam = col("diameter").copy()
    elif opts.get("diameter") is not None:
        diam = np.full(n, float(opts["diameter"]))
    else:
        raise missing("the size (radius or diameter; or give diameter=)")
    vol = np.pi / 6.0 * diam**3
    if "mass" in cmap:
        mass = col("mass").copy()
        with np.errstate(divide="ignore", invalid="ignore"):
            rho = mass / vol
    elif "density" in cmap:
        rho = col("density").copy()
        mass = rho * vol
    elif opts.get("density") is not None:
        rho = np.full(n, float(opts["density"]))
        mass = rho * vol
    else:
        raise missing("the mass (mass or density; or give density=)")
    notes: list[str] = []
    vel = np.zeros((n, 3))
    if all(a in cmap for a in ("vx", "vy", "vz")):
        vel = np.column_stack([col("vx"), col("vy"), col("vz")])
    else:
        notes.append("no velocity columns: v = 0")
    om = np.zeros((n, 3))
    if all(a in cmap for a in ("omegax", "omegay", "omegaz")):
        om = np.column_stack([col("omegax"), col("omegay"), col("omegaz")])
    elif all(a in cmap for a in ("angmomx", "angmomy", "angmomz")):
        inertia = 0.1 * mass * diam**2
        am = np.column_stack([col("angmomx"), col("angmomy"), col("angmomz")])
        with np.errstate(divide="ignore", invalid="ignore"):
            om = np.where(inertia[:, None] > 0, am / inertia[:, None], 0.0)
    else:
        notes.append("no angular velocity columns: omega = 0")
    types = col("type").astype(np.int64) if "type" in cmap else np.ones(n, np.int64)
    fixed = np.zeros(n, bool)
    if opts.get("fixed_types") is not None:
        ft = opts["fixed_types"]
        ft = [ft] if isinstance(ft, int | np.integer) else list(ft)
        if "type" not in cmap:
            raise missing("the atom type (needed by fixed_types)")
        fixed = np.isin(types, np.asarray(ft, np.int64))

    # sort rows by id so that indices are stable across snapshots
    order = np.argsort(ids, kind="stable")
    if np.any(np.diff(ids[order]) == 0):
        k = int(order[np.nonzero(np.diff(ids[order]) == 0)[0][0]])
        raise InputError(path, f"atom id {ids[k]} appears twice", block.line + k)
    ids_s = ids[order]

    def rows_of(qids: FloatArray, blk: DumpBlock, what: str) -> NDArray[np.int64]:
        q = qids.astype(np.int64)
        if not np.all(q == qids):
            bad = int(np.nonzero(q != qids)[0][0])
            raise InputError(blk.path, f"{what} {qids[bad]!r} is not an integer", blk.line + bad)
        pos_ = np.searchsorted(ids_s, q)
        pos_c = np.minimum(pos_, n - 1)
        ok = (pos_ < n) & (ids_s[pos_c] == q) if n else np.zeros(q.shape, bool)
        if not np.all(ok):
            bad = int(np.nonzero(~ok)[0][0])
            raise InputError(blk.path, f"{what} {q[bad]} is not in the particle dump {path.name} "
                                       f"(step {block.timestep})", blk.line + bad)
        return pos_c.astype(np.int64)

    pos_s = pos[order]
    particles = Particles(ids_s, pos_s, vel[order], om[order], diam[order], mass[order], rho[order], fixed[order])
    meta: dict[str, Any] = {"timestep": block.timestep, "types": types[order]}
    if ser.dt is None and block.time is None:
        meta["time_unit"] = "timestep"
        notes.append("dt unknown (no log/input with 'timestep', no dt= option): time = step number")
    elif ser.dt is not None:
        meta["dt"] = ser.dt
    if block.time is not None:
        meta["dump_time"] = block.time

    # LAMMPS per-atom wall contacts: fix wall/gran ... contacts -> f_ID[1..8]
    wall_fix = _wall_fix_columns(block.columns, ser.script)
    per_atom_walls: list[tuple[str, list[int]]] = []
    for fid, ks in wall_fix.items():
        per_atom_walls.append((fid, ks))
        used.update(ks)

    extras = {c: data[order, k] for k, c in enumerate(block.columns) if k not in used}
    meta["per_atom"] = extras
    for cid, args in ser.script.computes.items():
        if len(args) > 1 and args[1] == "stress/atom":
            names = [f"c_{cid}[{k}]" for k in range(1, 7)]
            if all(nm in colidx for nm in names):
                s6 = np.column_stack([data[order, colidx[nm]] for nm in names])
                meta.setdefault("atom_stress", {})[cid] = _sym(s6)

    # ---------------------------------------------------------------- pair contacts
    contacts = Contacts.empty()
    cblock = None if loc.opts.get("contacts") is False else loc.find("pair", block.timestep)
    overlap = None
    if cblock is not None:
        contacts, overlap = _pairs(cblock, loc, particles, rows_of, lo, hi, periodic)
        meta["contact_file"] = str(cblock.path)
    elif loc.files["pair"]:
        notes.append(f"no pair contact block for step {block.timestep}")
    if overlap is not None:
        meta["contact_overlap"] = overlap

    # ---------------------------------------------------------------- wall contacts
    walls = Walls.empty()
    wall_names: list[str] = []
    wblock = None if loc.opts.get("walls") is False else loc.find("wall", block.timestep)
    if wblock is not None:
        walls, wall_names = _walls_local(wblock, loc, particles, rows_of, lo, hi, periodic)
        meta["wall_file"] = str(wblock.path)
    elif per_atom_walls and loc.opts.get("walls") is not False:
        walls, wall_names = _walls_per_atom(per_atom_walls, data[order], particles, lo, hi, periodic)
    if notes:
        meta["notes"] = notes
    program = ser.script.program or ("liggghts" if cblock is not None and len(cblock.columns) == 16
                                     else "lammps")
    gravity = opts.get("gravity")
    g = np.asarray(gravity, float).reshape(3) if gravity is not None else ser.script.gravity
    snap = Snapshot(time=float(time), particles=particles, contacts=contacts, walls=walls,
                    bounds=np.array([lo, hi]), periodic=periodic, dim=3, gravity=g, source=str(path),
                    format=program, wall_names=tuple(wall_names), metadata=meta)
    return snap.validate()


def _sym(s6: FloatArray) -> FloatArray:
    """(N, 6) xx yy zz xy xz yz -> (N, 3, 3)."""
    t = np.empty((s6.shape[0], 3, 3))
    for k, (a, b) in enumerate(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))):
        t[:, a, b] = s6[:, k]
        t[:, b, a] = s6[:, k]
    return t


def _wall_fix_columns(columns: list[str], script: Script) -> dict[str, list[int]]:
    """Column indices of f_ID[1..8] for each ``fix wall/gran ... contacts`` found in the header."""
    out: dict[str, list[int]] = {}
    cands = {fid for fid, a in script.fixes.items() if len(a) > 1 and a[1].startswith("wall/gran")
             and "contacts" in a}
    if not script.fixes:  # no script: any f_ID with exactly 8 components
        for c in columns:
            m = re.match(r"^f_([^\[\]]+)\[8\]$", c)
            if m and f"f_{m.group(1)}[9]" not in columns:
                cands.add(m.group(1))
    for fid in cands:
        names = [f"f_{fid}[{k}]" for k in range(1, 9)]
        if all(nm in columns for nm in names):
            out[fid] = [columns.index(nm) for nm in names]
    return out


def _schema_for(b: DumpBlock, loc: _LocalIndex) -> tuple[str, dict[str, int]]:
    kind = _classify(b, loc.script) or "pair"
    user = loc.opts.get("contact_columns" if kind == "pair" else "wall_columns")
    cols = _schema(b, loc.script, user)
    if not cols and not user:
        fb = _fallback_schema(b)
        if fb is not None:
            return fb
    return kind, cols


def _pairs(cb: DumpBlock, loc: _LocalIndex, p: Particles, rows_of: Any, lo: FloatArray, hi: FloatArray,
           periodic: tuple[bool, bool, bool]) -> tuple[Contacts, FloatArray | None]:
    assert cb.data is not None
    user = loc.opts.get("contact_columns")
    cols = _schema(cb, loc.script, user)
    if not cols and not user:
        fb = _fallback_schema(cb)
        cols = fb[1] if fb else {}
    need = ("id1", "id2")
    if not all(k in cols for k in need):
        raise InputError(cb.path, "cannot tell which columns hold the two atom ids; give contact_columns="
                                  "{'id1': ..., 'id2': ..., ...}", cb.line - 1)
    d = cb.data

    def vec(*names: str) -> FloatArray | None:
        if all(nm in cols for nm in names):
            return np.column_stack([d[:, cols[nm]] for nm in names])
        return None

    i = rows_of(d[:, cols["id1"]], cb, "atom id1")
    j = rows_of(d[:, cols["id2"]], cb, "atom id2")
    f_tot = vec("fx", "fy", "fz")
    if f_tot is None:
        fn = vec("fnx", "fny", "fnz")
        if fn is None:
            raise InputError(cb.path, "cannot tell which columns hold the contact force; give contact_columns=",
                             cb.line - 1)
        ft = vec("ftx", "fty", "ftz")
        f_tot = fn if ft is None else fn + ft
    L = hi - lo
    b = vec("bx", "by", "bz")
    if b is None:
        x1, x2 = vec("x1", "y1", "z1"), vec("x2", "y2", "z2")
        b = x1 - x2 if (x1 is not None and x2 is not None) else p.position[i] - p.position[j]
    b = minimum_image(b, L, periodic)
    r1, r2 = p.radius[i], p.radius[j]
    cp = vec("cx", "cy", "cz")
    xi = p.position[i]
    if cp is None:
        cp = xi - (r1 / (r1 + r2))[:, None] * b
    else:
        cp = xi - minimum_image(xi - cp, L, periodic)
    ov = d[:, cols["delta"]].copy() if "delta" in cols else r1 + r2 - np.linalg.norm(b, axis=1)
    return Contacts(i, j, f_tot, b, cp), ov


def _walls_local(wb: DumpBlock, loc: _LocalIndex, p: Particles, rows_of: Any, lo: FloatArray, hi: FloatArray,
                 periodic: tuple[bool, bool, bool]) -> tuple[Walls, list[str]]:
    assert wb.data is not None
    user = loc.opts.get("wall_columns")
    cols = _schema(wb, loc.script, user)
    if not cols and not user:
        fb = _fallback_schema(wb)
        cols = fb[1] if fb else {}
    if not all(k in cols for k in ("id", "fx", "fy", "fz", "px", "py", "pz")):
        raise InputError(wb.path, "cannot tell which columns hold the wall contact id, force and point; give "
                                  "wall_columns={'id': ..., 'fx': ..., 'px': ...}", wb.line - 1)
    d = wb.data
    i = rows_of(d[:, cols["id"]], wb, "atom id")
    f = np.column_stack([d[:, cols[k]] for k in ("fx", "fy", "fz")])
    pt = np.column_stack([d[:, cols[k]] for k in ("px", "py", "pz")])
    L = hi - lo
    br = minimum_image(p.position[i] - pt, L, periodic)
    pt = p.position[i] - br
    mesh = d[:, cols["mesh"]].astype(np.int64) if "mesh" in cols else np.zeros(len(i), np.int64)
    names = [f"mesh{k}" for k in range(int(mesh.max()) + 1)] if len(mesh) else []
    return Walls(i, f, pt, br, mesh), names


def _walls_per_atom(fixes: list[tuple[str, list[int]]], data: FloatArray, p: Particles, lo: FloatArray,
                    hi: FloatArray, periodic: tuple[bool, bool, bool]) -> tuple[Walls, list[str]]:
    ii, ff, pp, ww = [], [], [], []
    names: list[str] = []
    for w, (fid, ks) in enumerate(fixes):
        names.append(fid)
        flag = data[:, ks[0]]
        sel = np.nonzero(flag > 0.5)[0]
        ii.append(sel)
        ff.append(data[sel][:, ks[1:4]])
        pp.append(data[sel][:, ks[4:7]])
        ww.append(np.full(sel.size, w, np.int64))
    i = np.concatenate(ii).astype(np.int64)
    pt = np.concatenate(pp)
    br = minimum_image(p.position[i] - pt, hi - lo, periodic)
    return Walls(i, np.concatenate(ff), p.position[i] - br, br, np.concatenate(ww)), names
