"""Reader for MercuryDPM output: ``<name>.data`` (particles), ``<name>.fstat`` (contacts), ``<name>.restart``.

Conventions (shared/docs/mercury-format.md, matched to MercuryCG's reading):

* ``.data`` blocks: header ``N t xmin ymin zmin xmax ymax zmax`` (3-D, 14 columns per particle:
  ``x y z vx vy vz r euler(3) omega(3) info``) or ``N t xmin ymin xmax ymax`` (2-D, 8 columns:
  ``x y vx vy r angleZ -omegaZ info``). The particle index in ``.fstat`` is the 0-based row of the block.
* ``.fstat`` blocks: three ``#`` header lines, then ``t i j cx cy cz delta deltat fn ft nx ny nz tx ty tz``.
  Force on i = ``fn n + ft t`` (n from j to i). Each pair of flowing particles is written twice; like
  MercuryCG we keep the line with ``j >= i`` or whose partner j is fixed. The contact point is recomputed
  as ``x_i - (a_i - delta/2) n`` and the branch vector is ``(a_i + a_j - delta) n`` (correct for
  periodic contacts, whose j is the real, far-away particle). Wall lines (``j < 0``, wall ``-j-1``) carry
  the opposite sign: force on i = ``-(fn n + ft t)``, normal towards the particle ``-n``.
* ``.restart``: domain, species densities, periodic boundaries, gravity, time step, and which particles
  are fixed (``invMass 0``), matched by index.

Units are those of the simulation, which MercuryDPM does not write down: ``metadata["unit_system"]`` is
``"si"`` when the restart's gravity has the magnitude of the Earth's (9.7 to 9.9, as in MercuryDPM's SI
demos), else ``"dimensionless"`` (the usual d = m = g = 1 set-up); ``unit_system=`` says it instead.

Fixed particles are those of zero inverse mass (``invMass 0``) in the ``.restart`` file (a rough base), or
those of the species ``fixed_species=``.

Options
-------
density: float or dict species -> density, used when there is no ``.restart`` (mass = rho 4/3 pi a^3).
fixed_species: int or list of ints, species marked fixed when the restart cannot tell (or to override it).
periodic: three bools, when there is no ``.restart``.
contacts: ``False`` to ignore the ``.fstat`` file.
unit_system: the run's unit system (``"si"``, ``"dimensionless"``, ...; see
:data:`demcg.fields.vocab.UNIT_SYSTEMS`).

Any other option is refused (:data:`OPTIONS`).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError, ParameterError
from ..fields.vocab import UNIT_SYSTEMS
from ..snapshot import Contacts, Particles, Snapshot, Walls
from .contract import check_options
from .fixed import as_type_list
from .text import Unusual as _Slow
from .text import fast_else_lines, head_lines, open_text, parse_block, parse_rows, read_bytes

FloatArray = NDArray[np.float64]

__all__ = ["guess_can_open", "detect", "list_times", "read", "read_series", "Restart", "read_restart", "OPTIONS"]

#: the options this reader takes (see the module docstring); any other is refused
OPTIONS = ("density", "fixed_species", "periodic", "contacts", "unit_system")

_EXTS = (".data", ".fstat", ".restart")


# ----------------------------------------------------------------------------------------- paths
@dataclass
class _Files:
    data: Path
    fstat: Path | None
    restart: Path | None


def _strip(p: Path) -> Path:
    name = p.name.removesuffix(".gz")
    for ext in _EXTS:
        if name.endswith(ext):
            return p.with_name(name[: -len(ext)])
    return p


def _with(base: Path, ext: str) -> Path | None:
    for cand in (base.with_name(base.name + ext), base.with_name(base.name + ext + ".gz")):
        if cand.is_file():
            return cand
    return None


def _looks_data(p: Path) -> bool:
    head = head_lines(p, 2)
    if not head:
        return False
    w = head[0].split()
    if len(w) not in (6, 8):
        return False
    try:
        [float(x) for x in w]
        n = int(w[0])
    except ValueError:
        return False
    if n == 0:
        return True
    return len(head) > 1 and len(head[1].split()) in (8, 14)


def _files(path: Path) -> _Files:
    p = Path(path)
    if p.is_dir():
        datas = sorted(q for q in p.iterdir() if q.name.endswith((".data", ".data.gz")) and _looks_data(q))
        if not datas:
            raise InputError(p, "no MercuryDPM .data file in this folder")
        if len(datas) > 1:
            raise InputError(p, "several MercuryDPM .data files here (" + ", ".join(q.name for q in datas)
                             + "); give one")
        base = _strip(datas[0])
    else:
        base = _strip(p)
    data = _with(base, ".data")
    if data is None:
        raise InputError(p, f"no MercuryDPM data file {base.name}.data")
    if not _looks_data(data):
        raise InputError(data, "not a MercuryDPM .data file (first line is not 'N t xmin ymin zmin xmax ymax zmax')", 1)
    return _Files(data, _with(base, ".fstat"), _with(base, ".restart"))


def guess_can_open(path: Path) -> bool:
    """True for ``<name>.data``/``.fstat``/``.restart`` (or the bare ``<name>``) of a MercuryDPM run, or its folder."""
    p = Path(path)
    if p.is_file():
        name = p.name.removesuffix(".gz")
        if not name.endswith(_EXTS):
            return False
        if name.endswith(".data"):  # named .data: a broken header is reported by the reader, not ignored
            head = head_lines(p, 1)
            return bool(head) and len(head[0].split()) in (6, 8)
        if name.endswith(".restart"):
            head = head_lines(p, 1)
            if not head or not head[0].startswith("MercuryDPM"):
                return False
    elif p.is_dir():
        if not any(q.name.endswith((".data", ".data.gz")) for q in p.iterdir()):
            return False
    elif not p.parent.is_dir():
        return False
    try:
        _files(p)
    except InputError:
        return False
    return True


#: the former name of :func:`guess_can_open`
detect = guess_can_open


# ----------------------------------------------------------------------------------------- restart
@dataclass
class Restart:
    """What a MercuryDPM ``.restart`` file says (the parts a reader needs)."""

    path: Path
    lower: FloatArray
    upper: FloatArray
    periodic: tuple[bool, bool, bool]
    densities: dict[int, float]
    gravity: FloatArray | None
    dt: float | None
    dim: int
    species: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    inv_mass: FloatArray = field(default_factory=lambda: np.zeros(0))
    radius: FloatArray = field(default_factory=lambda: np.zeros(0))
    walls: list[str] = field(default_factory=list)
    time: float | None = None


def _kv(words: Sequence[str], key: str, n: int, path: Path, line: int) -> list[float]:
    try:
        k = list(words).index(key)
        vals = [float(x) for x in words[k + 1 : k + 1 + n]]
        if len(vals) != n or not all(np.isfinite(vals)):
            raise ValueError
        return vals
    except (ValueError, IndexError):
        raise InputError(path, f"expected '{key}' followed by {n} number(s)", line) from None


def _int(v: float, key: str, path: Path, line: int) -> int:
    if not (np.isfinite(v) and v == np.floor(v)):
        raise InputError(path, f"'{key}' {v!r} is not an integer", line)
    return int(v)


def read_restart(path: Path) -> Restart:
    """Parse the setup part of a MercuryDPM restart file (interactions are skipped)."""
    lo = np.zeros(3)
    hi = np.zeros(3)
    per = [False, False, False]
    dens: dict[int, float] = {}
    grav = None
    dt = None
    time = None
    dim = 3
    walls: list[str] = []
    sp: list[int] = []
    inv: list[float] = []
    rad: list[float] = []
    with open_text(path) as fh:
        first = fh.readline()
        if not first.startswith("MercuryDPM"):
            raise InputError(path, "not a MercuryDPM restart file (first line does not start with 'MercuryDPM')", 1)
        lineno = 1
        mode = ""
        remaining = 0
        for line in fh:
            lineno += 1
            w = line.split()
            if not w:
                continue
            if remaining > 0 and mode == "Species" and not w[0].endswith("Species"):
                remaining = 0
            if remaining > 0:
                remaining -= 1
                if mode == "Particles":
                    sp.append(_int(_kv(w, "indSpecies", 1, path, lineno)[0], "indSpecies", path, lineno))
                    rad.append(_kv(w, "radius", 1, path, lineno)[0])
                    inv.append(_kv(w, "invMass", 1, path, lineno)[0])
                elif mode == "Species" and "density" in w and "id" in w:
                    dens[_int(_kv(w, "id", 1, path, lineno)[0], "id", path, lineno)] = _kv(w, "density", 1, path,
                                                                                       lineno)[0]
                elif mode == "Walls":
                    walls.append(f"{w[0]}{_int(_kv(w, 'id', 1, path, lineno)[0], 'id', path, lineno)}" if "id" in w
                                 else w[0])
                elif mode == "Boundaries" and w[0] == "PeriodicBoundary":
                    nrm = np.abs(np.array(_kv(w, "normal", 3, path, lineno)))
                    if nrm.max() > 0:
                        per[int(np.argmax(nrm))] = True
                elif mode == "Interactions":
                    remaining = 0
                    break
                continue
            key = w[0]
            if key == "xMin":
                for ax, a in enumerate("xyz"):
                    if f"{a}Min" in w:
                        lo[ax] = _kv(w, f"{a}Min", 1, path, lineno)[0]
                        hi[ax] = _kv(w, f"{a}Max", 1, path, lineno)[0]
            elif key == "timeStep":
                dt = _kv(w, "timeStep", 1, path, lineno)[0]
                if "time" in w:
                    time = _kv(w, "time", 1, path, lineno)[0]
            elif key == "systemDimensions":
                dim = _int(_kv(w, "systemDimensions", 1, path, lineno)[0], "systemDimensions", path, lineno)
                if dim not in (2, 3):
                    raise InputError(path, f"systemDimensions {dim} is not 2 or 3", lineno)
                if "gravity" in w:
                    grav = np.array(_kv(w, "gravity", 3, path, lineno))
            elif key in ("Species", "Walls", "Boundaries", "Particles", "Interactions") and len(w) >= 2:
                mode = key
                try:
                    remaining = int(w[1])
                except ValueError:
                    raise InputError(path, f"bad count after {key}", lineno) from None
                if key == "Species":
                    remaining = 10**9  # species and mixed-species lines, until the next section
                if key == "Interactions":
                    break
    if mode in ("Particles",) and remaining > 0:
        raise InputError(path, f"restart file ends {remaining} particle line(s) early", lineno)
    return Restart(path, lo, hi, (per[0], per[1], per[2]), dens, grav, dt, dim,
                   np.asarray(sp, np.int64), np.asarray(inv), np.asarray(rad), walls, time)


# ----------------------------------------------------------------------------------------- data / fstat
@dataclass
class _Block:
    time: float
    header: list[float]
    rows: FloatArray | None
    line: int


def _lines(raw: bytes) -> tuple[bytes, NDArray[np.int64]]:
    """The bytes (newline-terminated) and the offset of every newline."""
    raw = raw if raw.endswith(b"\n") or not raw else raw + b"\n"
    return raw, np.flatnonzero(np.frombuffer(raw, np.uint8) == 10)


def _data_blocks(path: Path, want: set[float] | None, parse: bool = True) -> Iterator[_Block]:
    """The blocks of a ``.data`` file: whole file at once, rows parsed in C; the line-by-line reader (which names
    errors) for the rest of the file at anything unusual (same blocks)."""
    raw = read_bytes(path)
    fast = None if raw is None else (lambda: _fast_data_blocks(raw, want, parse))
    yield from fast_else_lines(fast, lambda: _line_data_blocks(path, want, parse))


def _fast_data_blocks(raw: bytes, want: set[float] | None, parse: bool) -> Iterator[_Block]:
    """:func:`_data_blocks` over the bytes of the file; raises :class:`_Slow` at anything unusual."""
    raw, nl = _lines(raw)
    nlines, line = len(nl), 0
    prev_ncol: int | None = None
    while line < nlines:
        a = 0 if line == 0 else int(nl[line - 1]) + 1
        words = raw[a:int(nl[line])].split()
        if not words:
            line += 1
            continue
        try:
            hdr = [float(x) for x in words]
        except ValueError:
            raise _Slow from None
        if len(hdr) == prev_ncol or len(hdr) not in (6, 8) or not all(np.isfinite(hdr)) or hdr[0] != np.floor(hdr[0]) \
                or hdr[0] < 0 or hdr[0] > 2**40 or line + int(hdr[0]) >= nlines:
            raise _Slow
        n = int(hdr[0])
        ncol = 14 if len(hdr) == 8 else 8
        data = None
        if parse and (want is None or _has(want, hdr[1])):
            data = parse_block(raw[int(nl[line]) + 1:int(nl[line + n]) + 1], n, ncol, counted=True)
            if data is None:
                raise _Slow
        yield _Block(hdr[1], hdr, data, line + 2)
        prev_ncol = ncol
        line += n + 1


def _line_data_blocks(path: Path, want: set[float] | None, parse: bool = True) -> Iterator[_Block]:
    """:func:`_data_blocks` line by line (the reference parse, and the one that names errors)."""
    with open_text(path) as fh:
        lineno = 0
        prev: tuple[int, int, int] | None = None  # (header line, columns, N) of the block just read
        while True:
            line = fh.readline()
            if not line:
                return
            lineno += 1
            if not line.strip():
                continue
            w = line.split()
            try:
                hdr = [float(x) for x in w]
            except ValueError:
                raise InputError(path, f"expected a block header 'N t xmin ... zmax', found {line.strip()[:40]!r}",
                                 lineno) from None
            if prev is not None and len(hdr) == prev[1]:
                raise InputError(path, f"more particle lines than the block header at line {prev[0]} announces "
                                       f"(N = {prev[2]})", lineno)
            if len(hdr) not in (6, 8):
                raise InputError(path, f"expected a block header 'N t xmin ... zmax' (8 numbers), found "
                                       f"{len(hdr)} numbers", lineno)
            if not all(np.isfinite(hdr)) or hdr[0] != np.floor(hdr[0]) or hdr[0] < 0 or hdr[0] > 2**40:
                raise InputError(path, "bad block header: N must be a non-negative integer and all values finite "
                                       f"(found {line.strip()[:60]!r})", lineno)
            n = int(hdr[0])
            ncol = 14 if len(hdr) == 8 else 8
            first = lineno + 1
            rows = fh.readlines_n(n)
            if len(rows) < n:
                raise InputError(path, f"truncated block at t = {hdr[1]:g}: {n} particles announced, "
                                       f"{len(rows)} found", lineno + len(rows) + 1)
            lineno += n
            data = None
            if parse and (want is None or _has(want, hdr[1])):
                data = parse_rows(rows, ncol, path, first, what="particle line")
            yield _Block(hdr[1], hdr, data, first)
            prev = (first - 1, ncol, n)


def _has(want: set[float], t: float) -> bool:
    return any(abs(t - x) <= 1e-9 * max(abs(t), abs(x), 1e-300) or t == x for x in want)


#: each .fstat file indexed in this process: (path, mtime, size) -> (its blocks [(time, line of the first '#'
#: header line)], the byte range of each block's rows; ``None`` when the file was indexed line by line)
_FSTAT: dict[tuple[str, int, int], tuple[list[tuple[float, int]], list[tuple[int, int]] | None]] = {}


def _fstat_entry(path: Path) -> tuple[list[tuple[float, int]], list[tuple[int, int]] | None]:
    """The blocks of a .fstat file and their byte ranges (see :data:`_FSTAT`), checked once.

    Cached per file (path, modification time, size; the 16 latest), so reading a series costs one scan of the
    file plus each block's own lines, not a scan from the start per snapshot.
    """
    try:
        st = path.stat()
        key: tuple[str, int, int] | None = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    except OSError:
        key = None
    if key is not None and key in _FSTAT:
        return _FSTAT[key]
    raw = read_bytes(path)
    ranges: list[tuple[int, int]] | None
    try:
        if raw is None:
            raise _Slow
        blocks, ranges = _fast_fstat_index(raw)
    except _Slow:
        blocks, ranges = _line_fstat_index(path), None
    if key is not None:
        if len(_FSTAT) >= 16:
            _FSTAT.pop(next(iter(_FSTAT)))
        _FSTAT[key] = (blocks, ranges)
    return blocks, ranges


def _fstat_index(path: Path) -> list[tuple[float, int]]:
    """The blocks of a .fstat file: (time, line number of its first '#' header line)."""
    return _fstat_entry(path)[0]


def _fast_fstat_index(raw: bytes) -> tuple[list[tuple[float, int]], list[tuple[int, int]]]:
    """:func:`_fstat_index` over the bytes of the file (the '#' lines found with numpy), and the byte range of each
    block's rows; :class:`_Slow` at anything unusual (a data line first, a header of other than 3 '#' lines, a bad
    time)."""
    if not raw:
        return [], []
    raw, nl = _lines(raw)
    starts = np.r_[0, nl[:-1] + 1]
    hashes = np.flatnonzero(np.frombuffer(raw, np.uint8)[starts] == ord("#"))
    if not hashes.size or hashes[0] != 0:
        raise _Slow
    runs = np.split(hashes, np.flatnonzero(np.diff(hashes) != 1) + 1)
    blocks: list[tuple[float, int]] = []
    for run in runs:
        if run.size % 3:
            raise _Slow
        for li in run[::3]:
            words = raw[int(starts[li]) + 1:int(nl[li])].split()
            try:
                blocks.append((float(words[0]), int(li) + 1))
            except (ValueError, IndexError):
                raise _Slow from None
    heads = [li - 1 for _, li in blocks]  # 0-based header lines
    ends = [int(starts[h]) for h in heads[1:]] + [len(raw)]
    return blocks, [(int(nl[h + 2]) + 1, e) for h, e in zip(heads, ends, strict=True)]


def _line_fstat_index(path: Path) -> list[tuple[float, int]]:
    """:func:`_fstat_index` line by line (the reference, and the one that names errors)."""
    blocks: list[tuple[float, int]] = []
    with open_text(path) as fh:
        lineno = 0
        cur_t: float | None = None
        hdr_left = 0
        for line in fh:
            lineno += 1
            if line.startswith("#"):
                if hdr_left == 0:
                    w = line[1:].split()
                    try:
                        cur_t = float(w[0])
                    except (ValueError, IndexError):
                        raise InputError(path, "bad .fstat block header (expected '# t 1')", lineno) from None
                    blocks.append((cur_t, lineno))
                    hdr_left = 2
                else:
                    hdr_left -= 1
                continue
            if cur_t is None:
                raise InputError(path, "not a MercuryDPM .fstat file (no '# t' block header)", lineno)
            if hdr_left:
                raise InputError(path, "truncated .fstat block header (expected 3 '#' lines)", lineno)
        if hdr_left:
            raise InputError(path, "file ends inside a .fstat block header", lineno)
    return blocks


def _fast_fstat_rows(path: Path, ranges: list[tuple[int, int]] | None, k: int) -> FloatArray | None:
    """The (n, 16) contact rows of block ``k`` of a .fstat file (its byte range in ``ranges`` read alone from a
    plain file), parsed in C; None when the line-by-line parse must say what is wrong."""
    if ranges is None:
        return None
    try:
        a, b = ranges[k]
        if path.suffix == ".gz":
            raw = read_bytes(path)
            rows = None if raw is None else raw[a:b]
        else:
            with open(path, "rb") as fh:
                fh.seek(a)
                rows = fh.read(b - a)
    except (OSError, IndexError):
        return None
    if rows is None or b"\r" in rows:
        return None
    return parse_block(rows if rows.endswith(b"\n") or not rows else rows + b"\n", None, 16)


def _fstat_block(path: Path, t: float) -> _Block | None:
    """The .fstat block at time t (None if absent)."""
    blocks, ranges = _fstat_entry(path)
    for k, (bt, start) in enumerate(blocks):
        if not _has({t}, bt):
            continue
        first = start + 3
        stop = blocks[k + 1][1] if k + 1 < len(blocks) else None
        fast = _fast_fstat_rows(path, ranges, k)
        if fast is not None:
            return _Block(bt, [], fast, first)
        with open_text(path) as fh:
            it = iter(fh)
            for _ in itertools.islice(it, first - 1):
                pass
            lines = list(itertools.islice(it, None if stop is None else stop - first))
        rows = [ln for ln in lines if ln.strip()]
        return _Block(bt, [], parse_rows(rows, 16, path, first, what="contact line"), first)
    return None


# ----------------------------------------------------------------------------------------- API
def list_times(path: Path, **options: Any) -> list[float]:
    """Times of the ``.data`` blocks (simulation units)."""
    check_options("MercuryDPM", options, OPTIONS)
    f = _files(Path(path))
    return [b.time for b in _data_blocks(f.data, None, parse=False)]


def read_series(path: Path, times: Sequence[float], **options: Any) -> Iterator[Snapshot]:
    """One :class:`Snapshot` per requested time, from the matching ``.data`` and ``.fstat`` blocks."""
    check_options("MercuryDPM", options, OPTIONS)
    f = _files(Path(path))
    rs = read_restart(f.restart) if f.restart is not None else None
    want = set(float(t) for t in times)
    blocks: dict[float, _Block] = {}
    for b in _data_blocks(f.data, want):
        if b.rows is not None:
            blocks[b.time] = b
            if len(blocks) == len(want):
                break
    for t in times:
        match = [k for k in blocks if _has({float(t)}, k)]
        if not match:
            raise InputError(f.data, f"no block at t = {t:g}")
        yield _build(f, rs, blocks[match[0]], options)


def read(path: Path, time: float, **options: Any) -> Snapshot:
    """The snapshot at ``time`` (simulation units), one of :func:`list_times`."""
    return next(iter(read_series(path, [time], **options)))


def _build(f: _Files, rs: Restart | None, b: _Block, opts: dict[str, Any]) -> Snapshot:
    """The snapshot of ``.data`` block ``b``, with the restart's setup and the matching ``.fstat`` block."""
    assert b.rows is not None
    notes: list[str] = []
    dim, pos, vel, rad, om, info, lo, hi = _columns(b, notes)
    if np.any(rad <= 0):
        k = int(np.nonzero(rad <= 0)[0][0])
        raise InputError(f.data, "particle radius must be positive", b.line + k)
    n = pos.shape[0]
    species, use_restart = _species(info, rs, notes)
    rho = _densities(species, f, rs, opts)
    vol = (4.0 / 3.0 * np.pi * rad**3) if dim == 3 else (np.pi * rad**2)  # MercuryDPM 2-D: disc area
    mass = rho * vol
    fixed, fixed_by = _fixed(species, rs, use_restart, opts, notes)
    periodic = _periodic(rs, opts, notes)
    particles = Particles(np.arange(n, dtype=np.int64), pos, vel, om, 2.0 * rad, mass, rho, fixed)

    contacts = Contacts.empty()
    walls = Walls.empty()
    system = _unit_system(rs, opts)
    meta: dict[str, Any] = {"unit_system": system, "species": species,
                            "units": "SI (the restart's gravity is the Earth's)" if system == "si" and
                            opts.get("unit_system") is None else f"{system} (MercuryDPM writes no units)"}
    if fixed_by is not None:
        meta["fixed_by"] = fixed_by
    if f.fstat is not None and opts.get("contacts") is not False:
        fb = _fstat_block(f.fstat, b.time)
        if fb is None:
            notes.append(f"no .fstat block at t = {b.time:g}")
        else:
            contacts, walls, stats = _contacts(fb, f.fstat, particles)
            meta.update(stats)
            meta["contact_file"] = str(f.fstat)
    if notes:
        meta["notes"] = notes
    if rs is not None and rs.dt is not None:
        meta["dt"] = rs.dt
    wall_names = tuple(rs.walls) if rs is not None else ()
    if walls.n and walls.wall.max() >= len(wall_names):
        wall_names = tuple(list(wall_names) + [f"wall{k}" for k in range(len(wall_names), int(walls.wall.max()) + 1)])
    snap = Snapshot(time=float(b.time), particles=particles, contacts=contacts, walls=walls,
                    bounds=np.array([lo, hi]), periodic=periodic, dim=dim, empty_axis=2 if dim == 2 else None,
                    gravity=None if rs is None or rs.gravity is None else rs.gravity.copy(),
                    source=str(f.data), format="mercury", wall_names=wall_names, metadata=meta)
    return snap.validate()


def _columns(b: _Block, notes: list[str]) -> tuple[int, FloatArray, FloatArray, FloatArray, FloatArray,
                                                    FloatArray, FloatArray, FloatArray]:
    """(dim, position, velocity, radius, angular velocity, info, lower, upper) of a 3-D or 2-D block."""
    assert b.rows is not None
    d = b.rows
    n = d.shape[0]
    hdr = b.header
    if len(hdr) == 8:
        return (3, d[:, 0:3].copy(), d[:, 3:6].copy(), d[:, 6].copy(), d[:, 10:13].copy(), d[:, 13],
                np.array(hdr[2:5]), np.array(hdr[5:8]))
    notes.append("2-D run: z set to 0, domain thickness 1 along z")
    return (2, np.column_stack([d[:, 0], d[:, 1], np.zeros(n)]), np.column_stack([d[:, 2], d[:, 3], np.zeros(n)]),
            d[:, 4].copy(), np.column_stack([np.zeros(n), np.zeros(n), -d[:, 6]]), d[:, 7],
            np.array([hdr[2], hdr[3], -0.5]), np.array([hdr[4], hdr[5], 0.5]))


def _species(info: FloatArray, rs: Restart | None, notes: list[str]) -> tuple[NDArray[np.int64], bool]:
    """Species per particle (the restart's when it has as many particles, else the info column) and
    whether the restart's particles match the block's."""
    n = info.shape[0]
    species = info.astype(np.int64)
    use_restart = rs is not None and rs.species.size == n
    if rs is not None and not use_restart:
        notes.append(f"restart file has {rs.species.size} particles, data block {n}: species from column 14, "
                     "fixed flags from fixed_species=")
    if use_restart and rs is not None:
        species = rs.species.copy()
    return species, use_restart


def _densities(species: NDArray[np.int64], f: _Files, rs: Restart | None, opts: dict[str, Any]) -> FloatArray:
    """Material density per particle: ``density=`` (a number or species -> number), else the restart's."""
    dens_opt = opts.get("density")
    if dens_opt is not None:
        if isinstance(dens_opt, dict):
            dens = {int(k): float(v) for k, v in dens_opt.items()}
        else:
            dens = {int(s): float(dens_opt) for s in np.unique(species)}
    elif rs is not None and rs.densities:
        dens = rs.densities
    else:
        raise InputError(f.data, "no .restart file next to it to give the species densities; pass density=")
    miss = sorted(set(np.unique(species).tolist()) - set(dens))
    if miss:
        raise InputError(f.restart or f.data, f"no density for species {miss}")
    return np.array([dens[int(s)] for s in species])


def _fixed(species: NDArray[np.int64], rs: Restart | None, use_restart: bool, opts: dict[str, Any],
           notes: list[str]) -> tuple[NDArray[np.bool_], str | None]:
    """Fixed particles: of the species ``fixed_species=``, else those of zero inverse mass in the restart;
    and how they were found (``None``: none identified)."""
    fixed = np.zeros(species.shape[0], bool)
    if opts.get("fixed_species") is not None:
        fs = as_type_list(opts["fixed_species"], "fixed_species")
        return np.isin(species, np.asarray(fs, np.int64)), f"species {', '.join(str(k) for k in fs)}"
    if use_restart and rs is not None:
        fixed = rs.inv_mass == 0
        return fixed, (f"invMass 0 in {rs.path.name}" if fixed.any() else None)
    notes.append("fixed particles unknown (no matching .restart): none marked fixed")
    return fixed, None


def _unit_system(rs: Restart | None, opts: dict[str, Any]) -> str:
    """``unit_system=``, else "si" if the restart's gravity has the Earth's magnitude, else "dimensionless"."""
    given = opts.get("unit_system")
    if given is not None:
        if given not in UNIT_SYSTEMS:
            raise ParameterError(f"unknown unit system {given!r}; known: {', '.join(UNIT_SYSTEMS)}")
        return str(given)
    if rs is not None and rs.gravity is not None and 9.7 <= float(np.linalg.norm(rs.gravity)) <= 9.9:
        return "si"
    return "dimensionless"


def _periodic(rs: Restart | None, opts: dict[str, Any], notes: list[str]) -> tuple[bool, bool, bool]:
    """Periodic axes: ``periodic=``, else the restart's periodic boundaries, else none."""
    if opts.get("periodic") is not None:
        pp = [bool(x) for x in opts["periodic"]]
        if len(pp) != 3:
            raise ParameterError("periodic must be three booleans")
        return (pp[0], pp[1], pp[2])
    if rs is not None:
        return rs.periodic
    notes.append("periodicity unknown (no .restart): none assumed")
    return (False, False, False)


def _contacts(fb: _Block, path: Path, p: Particles) -> tuple[Contacts, Walls, dict[str, Any]]:
    assert fb.rows is not None
    d = fb.rows
    n = p.n
    i = d[:, 1]
    j = d[:, 2]
    for arr, nm in ((i, "i"), (j, "j")):
        bad = np.nonzero(arr != np.round(arr))[0]
        if bad.size:
            raise InputError(path, f"particle index {nm} = {arr[bad[0]]!r} is not an integer", fb.line + int(bad[0]))
    ii = i.astype(np.int64)
    jj = j.astype(np.int64)
    bad = np.nonzero((ii < 0) | (ii >= n) | (jj >= n))[0]
    if bad.size:
        k = int(bad[0])
        raise InputError(path, f"contact names particle {ii[k]} / {jj[k]}, but the .data block has {n} particles "
                               f"(0..{n - 1})", fb.line + k)
    delta = d[:, 6]
    fn = d[:, 8]
    ft = d[:, 9]
    nv = d[:, 10:13]
    tv = d[:, 13:16]
    force = fn[:, None] * nv + ft[:, None] * tv
    wall = jj < 0
    pair = ~wall
    fixed = p.fixed
    jc = np.where(pair, jj, 0)
    keep = pair & ((jj >= ii) | fixed[jc])
    ki, kj = ii[keep], jj[keep]
    # a pair kept twice (both lines j >= i cannot happen; fixed partner twice would) -> keep first
    a = np.minimum(ki, kj)
    bb = np.maximum(ki, kj)
    key = a * (n + 1) + bb
    _, first = np.unique(key, return_index=True)
    sel = np.nonzero(keep)[0][np.sort(first)]
    ri, rj = p.radius[ii[sel]], p.radius[jj[sel]]
    nsel = nv[sel]
    branch = (ri + rj - delta[sel])[:, None] * nsel
    point = p.position[ii[sel]] - (ri - 0.5 * delta[sel])[:, None] * nsel
    contacts = Contacts(ii[sel], jj[sel], force[sel], branch, point)
    w = np.nonzero(wall)[0]
    n_true = -nv[w]
    wpoint = p.position[ii[w]] - (p.radius[ii[w]] - 0.5 * delta[w])[:, None] * n_true
    walls = Walls(ii[w], -force[w], wpoint, p.position[ii[w]] - wpoint, (-jj[w] - 1).astype(np.int64))
    fixed_partner = fixed[jj[sel]] | fixed[ii[sel]]
    stats = {
        "fstat_lines": int(d.shape[0]),
        "contact_overlap": delta[sel].copy(),
        "n_base_contacts": int(fixed_partner.sum()),
        "n_dropped_duplicates": int(keep.sum() - sel.size),
    }
    return contacts, walls, stats


