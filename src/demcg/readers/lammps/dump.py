"""LAMMPS/LIGGGHTS text dumps: the snapshot blocks of a file (``ITEM: TIMESTEP`` ... ``ITEM: ATOMS``/``ENTRIES``).

:func:`read_blocks` walks a file block by block, checking every header line and the row count, and parses
the rows of the wanted blocks only; :func:`is_dump` tells a particle dump from a ``dump local`` one by
its first lines.
"""

from __future__ import annotations

import gzip
import io
import math
import re
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ...errors import InputError
from ..text import SafeText, fast_else_lines, head_lines, open_text, parse_block, parse_rows, read_bytes
from ..text import Unusual as _Slow

FloatArray = NDArray[np.float64]

__all__ = ["DumpBlock", "first_header", "is_dump", "atoms_columns", "has_positions", "is_wall_dump", "read_blocks"]

#: a box bound as LAMMPS writes it since 2014 (``%-1.16e``: 16 decimals and an exponent; the
#: real LAMMPS runs in tests/fixtures/lammps, while LIGGGHTS 3 writes ``%g``: tests/fixtures/liggghts)
_FULL_PRECISION = re.compile(r"-?\d\.\d{16}e[+-]\d+\s")


@dataclass
class DumpBlock:
    """One snapshot of a dump file.

    ``kind`` is ``"ATOMS"`` or ``"ENTRIES"``; ``data`` is (n, ncol); ``lo``/``hi`` the box [m];
    ``flags`` the boundary flags per axis (``"pp"``, ``"ff"``, ...); ``line`` the 1-based line of the
    first data row in ``path``; ``units`` the ``ITEM: UNITS`` value (LAMMPS ``dump_modify units yes``);
    ``full_precision_box``: the box bounds are written as ``%-1.16e`` (as current LAMMPS versions do;
    LIGGGHTS writes them as ``%g``).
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
    units: str | None = None
    full_precision_box: bool = False

    @property
    def n(self) -> int:
        return 0 if self.data is None else int(self.data.shape[0])

    def col(self, name: str) -> FloatArray:
        assert self.data is not None
        return self.data[:, self.columns.index(name)]

    @property
    def periodic(self) -> tuple[bool, bool, bool]:
        return (self.flags[0] == "pp", self.flags[1] == "pp", self.flags[2] == "pp")


def is_dump(path: Path) -> str | None:
    """``"ATOMS"`` / ``"ENTRIES"`` if ``path`` is a LAMMPS text dump (``"BROKEN"``: a damaged header), else ``None``."""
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


def atoms_columns(path: Path) -> list[str]:
    """The column names of the first ``ITEM: ATOMS`` header of ``path`` (``[]`` if there is none in its first lines)."""
    for line in head_lines(path, 14):
        if line.startswith("ITEM: ATOMS"):
            return line.split()[2:]
    return []


def has_positions(columns: list[str]) -> bool:
    """True when an ``ITEM: ATOMS`` header holds positions (``x``, ``xu``, ``xs`` or ``xsu``): a particle dump, not
    a per-atom wall dump (``id f_ID[1..8]`` of ``fix wall/gran ... contacts`` written by its own ``dump custom``)."""
    return any(c in columns for c in ("x", "xu", "xs", "xsu"))


def is_wall_dump(path: Path) -> bool:
    """True for a per-atom wall dump: an ``ITEM: ATOMS`` dump without positions whose columns hold every
    ``f_ID[1..8]`` of some fix (``dump custom ... id f_zlower[*]`` of a ``fix wall/gran ... contacts``)."""
    cols = atoms_columns(path) if is_dump(path) == "ATOMS" else []
    if not cols or has_positions(cols):
        return False
    fids = {c[2:-3] for c in cols if c.startswith("f_") and c.endswith("[8]")}
    return any(all(f"f_{fid}[{k}]" in cols for k in range(1, 9)) for fid in fids)


class _Lines:
    """The lines of an open dump, counting them (``lineno``: the 1-based number of the last one read)."""

    __slots__ = ("fh", "path", "lineno")

    def __init__(self, fh: SafeText, path: Path) -> None:
        self.fh = fh
        self.path = path
        self.lineno = 0

    def next(self) -> str | None:
        """The next line, ``None`` at the end of the file."""
        s = self.fh.readline()
        if not s:
            return None
        self.lineno += 1
        return s

    def need(self, what: str) -> str:
        """The next line, which the header needs (``what``): the end of the file is an error."""
        s = self.next()
        if s is None:
            raise InputError(self.path, f"file ends inside a snapshot header (expected {what})", self.lineno + 1)
        return s


@dataclass
class _Header:
    """The items of one snapshot header, as read so far."""

    timestep: int | None = None
    time: float | None = None
    natoms: int | None = None
    lo: FloatArray = field(default_factory=lambda: np.zeros(3))
    hi: FloatArray = field(default_factory=lambda: np.zeros(3))
    flags: tuple[str, str, str] = ("pp", "pp", "pp")
    kind: str = ""
    columns: list[str] = field(default_factory=list)
    units: str | None = None
    full_precision_box: bool = False


def read_blocks(path: Path, want: set[int] | None = None, parse: bool = True) -> Iterator[DumpBlock]:
    """Iterate over the snapshots of a dump file.

    Blocks whose time step is not in ``want`` (or all, with ``parse=False``) are skipped without
    parsing their rows (``data is None``). Raises :class:`InputError` on malformed headers, truncated
    blocks and non-numeric entries, naming the file and line.

    The whole file is read at once, its blocks found with ``bytes.find`` and their rows parsed in C
    (:func:`~demcg.readers.text.parse_block`); anything unusual (a damaged header, a short block, a bad value)
    sends the rest of the file to the line-by-line reader, which yields the same blocks and names the error.
    """
    raw = read_bytes(path)
    fast = None if raw is None else (lambda: _fast_blocks(raw, path, want, parse))
    yield from fast_else_lines(fast, lambda: _line_blocks(path, want, parse))


def first_header(path: Path) -> DumpBlock | None:
    """The first block of a dump, unparsed (``data`` None; ``None`` for a file without blocks), from its first
    64 KB when they hold a well-formed header, else from :func:`read_blocks` (which names what is wrong)."""
    try:
        with (gzip.open(path, "rb") if path.suffix == ".gz" else open(path, "rb")) as fh:
            head = fh.read(65536)
    except (OSError, EOFError, zlib.error):
        head = b""
    item = max(head.find(b"ITEM: ATOMS"), head.find(b"ITEM: ENTRIES"))
    stop = head.find(b"\n", item) + 1 if item >= 0 else 0
    if head.startswith(b"ITEM: TIMESTEP") and stop > 0 and b"\r" not in head[:stop]:
        try:
            h = _fast_header(head[:stop].decode("latin1"), path)
        except _Slow:
            pass
        else:
            assert h.timestep is not None
            line = head.count(b"\n", 0, stop) + 1
            return DumpBlock(path, h.timestep, h.kind, h.columns, None, h.lo, h.hi, h.flags, line, h.time, h.units,
                             h.full_precision_box)
    return next(read_blocks(path, parse=False), None)


def _fast_header(head: str, path: Path) -> _Header:
    """The header of a block from its text (its ``ITEM:`` lines and their values); :class:`_Slow` if it is not
    exactly one well-formed header."""
    src = _Lines(SafeText(io.StringIO(head), path), path)
    try:
        h = _read_header(src, src.need("ITEM"))
    except InputError:
        raise _Slow from None
    if src.next() is not None:  # the header text held more than its items
        raise _Slow
    return h


def _fast_blocks(raw: bytes, path: Path, want: set[int] | None, parse: bool) -> Iterator[DumpBlock]:
    """:func:`read_blocks` over the bytes of the whole file; raises :class:`_Slow` at anything unusual."""
    pos, lineno, end = 0, 0, len(raw)
    while True:
        start = pos
        while start < end and raw[start] in b" \t\n":  # blank lines between blocks
            start += 1
        if start >= end:
            return
        if not raw.startswith(b"ITEM: TIMESTEP", start):
            raise _Slow
        lineno += raw.count(b"\n", pos, start)
        window = min(end, start + 65536)  # a header is a few lines: never search the rest of the file
        a = raw.find(b"ITEM: ATOMS", start, window)
        e = raw.find(b"ITEM: ENTRIES", start, window)
        item = min(x for x in (a, e, end) if x >= 0)
        hend = raw.find(b"\n", item)
        if item == end or hend < 0:
            raise _Slow
        hend += 1
        head = raw[start:hend].decode("latin1")
        h = _fast_header(head, path)
        assert h.timestep is not None and h.natoms is not None
        first = lineno + head.count("\n") + 1
        nxt = raw.find(b"ITEM:", hend)
        nxt = end if nxt < 0 else nxt
        k = nxt  # the rows end before the blank lines after them (found without copying the block)
        while k > hend and raw[k - 1] in b" \t\n":
            k -= 1
        last = k - hend
        stop = hend if last == 0 else raw.find(b"\n", hend + last)
        stop = end if stop < 0 else stop + (last > 0)
        ended = raw.endswith(b"\n", 0, stop) or stop == hend  # else the last row lacks its newline
        data = None
        if parse and (want is None or h.timestep in want):  # the rows copied out only to be parsed (and counted)
            data = parse_block(raw[hend:stop] if ended else raw[hend:stop] + b"\n", h.natoms, len(h.columns))
            if data is None:
                raise _Slow
        elif raw.count(b"\n", hend, stop) + (not ended) != h.natoms:
            raise _Slow
        yield DumpBlock(path, h.timestep, h.kind, h.columns, data, h.lo, h.hi, h.flags, first, h.time, h.units,
                        h.full_precision_box)
        lineno = first - 1 + h.natoms
        pos = stop


def _line_blocks(path: Path, want: set[int] | None, parse: bool) -> Iterator[DumpBlock]:
    """:func:`read_blocks` line by line (the reference parse, and the one that names errors)."""
    with open_text(path) as fh:
        src = _Lines(fh, path)
        line = src.next()
        prev: tuple[int, str] | None = None  # (count, 'NUMBER OF ...') of the block just read
        while line is not None:
            if not line.strip():
                line = src.next()
                continue
            if not line.startswith("ITEM:"):
                if prev is not None:
                    raise InputError(path, f"more rows than the {prev[1]} ({prev[0]}) of the snapshot before "
                                           "announce (or a missing 'ITEM: TIMESTEP' line)", src.lineno)
                raise InputError(path, f"expected 'ITEM: TIMESTEP', found {line.strip()[:40]!r}", src.lineno)
            h = _read_header(src, line)
            assert h.timestep is not None and h.natoms is not None
            first = src.lineno + 1
            rows = _read_rows(src, h.natoms, h.timestep)
            data = None
            if parse and (want is None or h.timestep in want):
                data = parse_rows(rows, len(h.columns), path, first, what="row")
            yield DumpBlock(path, h.timestep, h.kind, h.columns, data, h.lo, h.hi, h.flags, first, h.time, h.units,
                            h.full_precision_box)
            prev = (h.natoms, "NUMBER OF " + ("ATOMS" if h.kind == "ATOMS" else "ENTRIES"))
            line = src.next()


def _read_header(src: _Lines, line: str) -> _Header:
    """The header that starts at ``line`` (an ``ITEM:`` line), up to and including its ATOMS/ENTRIES line."""
    h = _Header()
    while not _header_item(src, line.strip()[5:].strip(), h):
        line = src.need("'ITEM: ATOMS' or 'ITEM: ENTRIES'")
        if not line.startswith("ITEM:"):
            raise InputError(src.path, f"expected an ITEM line (TIMESTEP, NUMBER OF ATOMS, BOX BOUNDS or "
                                       f"ATOMS), found {line.strip()[:40]!r}", src.lineno)
    if h.timestep is None or h.natoms is None:
        what = "ITEM: TIMESTEP" if h.timestep is None else "ITEM: NUMBER OF ATOMS/ENTRIES"
        raise InputError(src.path, f"snapshot header lacks the {what} line", src.lineno)
    return h


def _header_item(src: _Lines, item: str, h: _Header) -> bool:
    """Read one header item (the text after ``ITEM:``) and its value lines into ``h``; True for the last one."""
    path = src.path
    if item.startswith("TIMESTEP"):
        s = src.need("the time step")
        try:
            h.timestep = int(s.split()[0]) if s.split()[0].isdigit() else int(float(s.split()[0]))
        except (ValueError, IndexError, OverflowError):
            raise InputError(path, f"bad time step {s.strip()!r}", src.lineno) from None
    elif item.startswith("TIME"):
        s = src.need("the time")
        try:
            h.time = float(s.split()[0])
            if not math.isfinite(h.time):
                raise ValueError
        except (ValueError, IndexError):
            raise InputError(path, f"bad time {s.strip()!r}", src.lineno) from None
    elif item.startswith("UNITS"):
        words = src.need("the units").split()
        h.units = words[0].lower() if words else None
    elif item.startswith("NUMBER OF"):
        s = src.need("the number of atoms")
        try:
            h.natoms = int(s.split()[0])
            if h.natoms < 0:
                raise ValueError
        except (ValueError, IndexError):
            raise InputError(path, f"bad number of atoms/entries {s.strip()!r}", src.lineno) from None
    elif item.startswith("BOX BOUNDS"):
        _box_bounds(src, item.split()[2:], h)
    elif item.startswith("ATOMS") or item.startswith("ENTRIES"):
        h.kind = item.split()[0]
        h.columns = item.split()[1:]
        return True
    else:
        raise InputError(path, f"unknown header item {item[:40]!r}", src.lineno)
    return False


def _box_bounds(src: _Lines, words: list[str], h: _Header) -> None:
    """``ITEM: BOX BOUNDS <flags>`` and its three ``lo hi`` lines (orthogonal boxes only)."""
    if words[:3] == ["xy", "xz", "yz"]:
        raise InputError(src.path, "triclinic boxes are not supported", src.lineno)
    if len(words) >= 3:
        h.flags = (words[0], words[1], words[2])
    for ax in range(3):
        s = src.need("box bounds")
        try:
            v = [float(x) for x in s.split()]
            h.lo[ax], h.hi[ax] = v[0], v[1]
            if ax == 0:
                h.full_precision_box = _FULL_PRECISION.match(s.strip()) is not None
            if not (math.isfinite(v[0]) and math.isfinite(v[1]) and v[0] <= v[1]):
                raise ValueError
        except (ValueError, IndexError):
            raise InputError(src.path, f"bad box bounds {s.strip()!r}", src.lineno) from None


def _read_rows(src: _Lines, natoms: int, timestep: int) -> list[str]:
    """The ``natoms`` data lines of a block (unparsed); a short block is an error naming the line."""
    rows: list[str] = []
    nxt = src.next
    for _ in range(natoms):
        row = nxt()
        if row is None or row.startswith("ITEM:"):
            raise InputError(src.path, f"truncated snapshot at step {timestep}: {natoms} rows "
                                       f"announced, {len(rows)} found",
                             src.lineno if row is not None else src.lineno + 1)
        rows.append(row)
    return rows
