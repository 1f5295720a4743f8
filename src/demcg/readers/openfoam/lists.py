"""Fast parser of OpenFOAM ASCII list files (``scalarField``, ``vectorField``, ``labelField``,
the ``...FieldField`` collision-record files and the ``positions`` / ``coordinates`` cloud files).

foamlib is correct but far too slow on the nested lists of the cloud (tens of seconds for a few
hundred parcels), so this module strips the parentheses and converts all numbers in one call to
:func:`numpy.fromstring`; the nested structure of field-fields (``k(e1 .. ek)``, ``k{v}``, ``0()``)
is recovered afterwards by a small compiled walk over the token counts.

Grammar handled (OpenFOAM ``UList::writeList`` / ``List::writeEntry`` output):

* top level: ``N ( e_1 ... e_N )`` or ``N{e}`` (uniform);
* entries: numbers, ``(x y z)`` vectors, ``(x y z) celli`` cloud lines, and for field-fields
  ``k(e1 ... ek)``, ``k{e}`` or the multi-line ``k ( ... )`` form of long sub-lists.

All numbers are parsed with correct rounding (``strtod``), so values are bit-identical to OpenFOAM's.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
from numpy.typing import NDArray

from ...errors import InputError

__all__ = [
    "FoamListFile",
    "as_labels",
    "read_header",
    "read_list",
    "read_field_field",
    "parse_list_body",
    "parse_field_field_body",
]

_STRIP = bytes.maketrans(b"(){}", b"    ")
# field-fields: '{' marks a uniform sub-list; turn it into a 'nan' token the walk recognises
_STRIP_FF = bytes.maketrans(b"()}", b"   ")
_HEADER_KV = re.compile(rb"^\s*(\w+)\s+([^;]*);", re.M)
_COUNT_RE = re.compile(rb"(\d+)\s*([({])")
MAX_COUNT = 2**31 - 1  # OpenFOAM labels are 32-bit
_TEXT = bytes(range(32, 127)) + b"\t\n\r\f\v"  # bytes an ASCII list may hold


@dataclass
class FoamListFile:
    """The raw pieces of one OpenFOAM list file.

    Attributes
    ----------
    path: the file.
    header: the ``FoamFile`` header entries (``format``, ``class``, ``object``, ...).
    count: the list length N written before the body.
    uniform: True for the ``N{value}`` form.
    body: the bytes between the outer parentheses (or braces) of the list.
    """

    path: Path
    header: dict[str, str]
    count: int
    uniform: bool
    body: bytes
    body_line: int = 1  # 1-based line number of the first byte of ``body`` in the file

    @property
    def nbytes(self) -> int:
        return len(self.body)


def _skip_comments(data: bytes, pos: int) -> int:
    """Index of the first byte at or after ``pos`` that is neither white space nor a comment."""
    n = len(data)
    while pos < n:
        c = data[pos : pos + 1]
        if c.isspace():
            pos += 1
        elif data.startswith(b"//", pos):
            e = data.find(b"\n", pos)
            pos = n if e < 0 else e + 1
        elif data.startswith(b"/*", pos):
            e = data.find(b"*/", pos + 2)
            pos = n if e < 0 else e + 2
        else:
            break
    return pos


def read_header(data: bytes, path: Path) -> tuple[dict[str, str], int]:
    """Parse the ``FoamFile { ... }`` header; return its entries and the offset just after it."""
    pos = _skip_comments(data, 0)
    if not data.startswith(b"FoamFile", pos):
        raise InputError(path, "not an OpenFOAM file (no FoamFile header)")
    a = data.find(b"{", pos)
    b = data.find(b"}", a)
    if a < 0 or b < 0:
        raise InputError(path, "unterminated FoamFile header")
    hdr = {k.decode("ascii", "replace"): v.decode("ascii", "replace").strip().strip('"')
           for k, v in _HEADER_KV.findall(data[a + 1 : b])}
    return hdr, b + 1


def open_list(path: Path) -> FoamListFile:
    """Read ``path`` and split it into header, count and list body (no number conversion yet)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(path, "file is missing") from None
    except IsADirectoryError:
        raise InputError(path, "is a directory, expected a list file") from None
    except OSError as exc:
        raise InputError(path, f"cannot read: {exc.strerror}") from None
    if not data.strip():
        raise InputError(path, "file is empty (still being written?)")
    hdr, pos = read_header(data, path)
    fmt = hdr.get("format", "ascii")
    if fmt != "ascii":
        raise InputError(path, f"format {fmt} is not supported (only writeFormat ascii); "
                               "convert with foamFormatConvert or rerun with writeFormat ascii")
    pos = _skip_comments(data, pos)
    m = _COUNT_RE.match(data, pos)
    if m is None:
        if data.startswith(b"(", pos):  # list without a leading size
            count, opener, start = -1, b"(", pos + 1
        elif pos >= len(data) or re.match(rb"\d+\s*$", data[pos:]):
            raise InputError(path, "the list is missing after the header: the file is truncated "
                                   "(or still being written)")
        else:
            raise InputError(path, "expected a list 'N (...)' or 'N{...}' after the header",
                             data.count(b"\n", 0, pos) + 1)
    else:
        count, opener, start = int(m.group(1)), m.group(2), m.end()
        if count > MAX_COUNT:
            raise InputError(path, f"list size {count} is larger than any OpenFOAM label allows")
    closer = b")" if opener == b"(" else b"}"
    body_line = data.count(b"\n", 0, start) + 1
    junk = data[start:].translate(None, _TEXT)
    if junk:
        k = data.index(junk[:1], start)
        raise InputError(path, "binary data where ASCII numbers are expected (writeFormat binary or a "
                               "corrupted file? only ascii is supported)", data.count(b"\n", 0, k) + 1)
    if opener == b"(" and data.count(b"(", start) > data.count(b")", start):
        raise InputError(path, "the list is not closed: the file is truncated (or still being written)")
    end = data.rfind(closer)
    if end < start - 1 or end < 0:
        raise InputError(path, f"the list is not closed with '{closer.decode()}': the file is truncated "
                               "(or still being written)")
    tail = _skip_comments(data, end + 1)
    if tail < len(data):
        raise InputError(path, f"unexpected text after the end of the list: {_show(data[tail:tail + 20])}",
                         data.count(b"\n", 0, tail) + 1)
    return FoamListFile(path, hdr, count, opener == b"{", data[start:end], body_line)


def _show(tok: bytes) -> str:
    """A short printable rendering of a token of the file."""
    t = tok.split(b"\n")[0][:24]
    if any(c < 32 or c > 126 for c in t):
        return "binary data"
    return repr(t.decode("ascii"))


def _locate(f: FoamListFile, nonfinite: bool) -> tuple[int, str] | None:
    """Line (1-based, in the file) and rendering of the first token that is not a number (or, with
    ``nonfinite``, not a finite number); slow, only used to report an error."""
    for k, line in enumerate(f.body.split(b"\n")):
        for tok in line.translate(_STRIP).split():
            try:
                v = float(tok)
            except ValueError:
                return f.body_line + k, _show(tok)
            if nonfinite and not np.isfinite(v):
                return f.body_line + k, _show(tok)
    return None


def _bad_token(f: FoamListFile) -> InputError:
    loc = _locate(f, False)
    if loc is None:
        return InputError(f.path, "malformed list: a token is not a number")
    line, tok = loc
    if tok == "binary data":
        return InputError(f.path, "binary data where ASCII numbers are expected (writeFormat binary? only "
                                  "ascii is supported)", line)
    return InputError(f.path, f"malformed list: {tok} is not a number", line)


def _nonfinite(f: FoamListFile) -> InputError:
    loc = _locate(f, True)
    if loc is None:
        return InputError(f.path, "a value is not finite (nan or inf)")
    return InputError(f.path, f"value {loc[1]} is not finite (nan or inf)", loc[0])


def _fromstring(tb: bytes, f: FoamListFile) -> NDArray[np.float64]:
    """All numbers of ``tb`` (correctly rounded); a bad token raises :class:`InputError` naming the line."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return np.fromstring(tb, sep=" ")
        except ValueError:
            raise _bad_token(f) from None


def _numbers(f: FoamListFile, table: bytes) -> NDArray[np.float64]:
    tb = f.body.translate(table)
    if not tb.strip():
        return np.zeros(0)
    return _fromstring(tb, f)


def parse_list_body(f: FoamListFile, width: int) -> NDArray[np.float64]:
    """Numbers of a flat list with ``width`` numbers per entry, shape (N, width).

    ``width`` is 1 for scalar/label fields, 3 for vectors, 4 for ``positions`` lines
    ``(x y z) celli`` and 7 for ``coordinates`` lines ``(b0 b1 b2 b3) celli tetFacei tetPti``.
    """
    arr = _numbers(f, _STRIP)
    if not np.all(np.isfinite(arr)):
        raise _nonfinite(f)
    if f.uniform:
        if arr.size != width:
            raise InputError(f.path, f"uniform list value has {arr.size} numbers, expected {width}")
        return np.tile(arr, (max(f.count, 0), 1))
    n = arr.size // width if f.count < 0 else f.count
    if arr.size != n * width:
        raise InputError(f.path, f"list announces {n} entries but holds {arr.size} numbers "
                                 f"(expected {n * width}: {width} per entry)")
    return arr.reshape(n, width)


def as_labels(a: NDArray[np.float64], path: Path, what: str = "label", minimum: int = 0) -> NDArray[np.int64]:
    """``a`` as int64 labels; raise :class:`InputError` (naming ``path`` and the entry) if an entry is not
    an integer in ``[minimum, 2^31)``."""
    flat = a.reshape(-1)
    ok = (flat == np.floor(flat)) & (flat >= minimum) & (flat <= MAX_COUNT)
    if not np.all(ok):
        k = int(np.argmin(ok))
        row = k // (a.shape[1] if a.ndim == 2 else 1)
        raise InputError(path, f"entry {row}: {what} {float(flat[k])!r} is not an integer >= {minimum}")
    return flat.astype(np.int64).reshape(a.shape)


def read_list(path: Path, width: int) -> NDArray[np.float64]:
    """Read a flat list file; see :func:`parse_list_body`."""
    return parse_list_body(open_list(path), width)


@numba.njit(cache=True)
def _scan(tok: NDArray[np.float64], n: int,
          width: int) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], int]:
    """Walk the token stream ``k v.. | k nan v`` of a field-field: per entry its count, the token index of its
    first value and 1 if it is uniform (``k{v}``); error 0 on success, else 1 + the index of the bad entry
    (one allocation type only: little to compile)."""
    counts = np.empty(n, np.int64)
    starts = np.empty(n, np.int64)
    unif = np.empty(n, np.int64)
    pos = np.int64(0)
    ntok = tok.shape[0]
    for e in range(n):
        if pos >= ntok:
            return counts, starts, unif, e + 1
        kf = tok[pos]
        if not (kf >= 0.0) or kf != np.floor(kf) or kf > 2147483647.0:
            return counts, starts, unif, e + 1
        k = np.int64(kf)
        counts[e] = k
        uniform = pos + 1 < ntok and np.isnan(tok[pos + 1])
        if not uniform and k * width > ntok - pos - 1:
            return counts, starts, unif, e + 1
        unif[e] = 1 if uniform else 0
        if uniform:
            starts[e] = pos + 2
            pos += 2 + width
        else:
            starts[e] = pos + 1
            pos += 1 + k * width
        if pos > ntok:
            return counts, starts, unif, e + 1
    if pos != ntok:
        return counts, starts, unif, n + 1
    return counts, starts, unif, 0


def _walk(tok: NDArray[np.float64], n: int, width: int) -> tuple[NDArray[np.int64], NDArray[np.float64], int]:
    """Counts, values (sum counts, width) and error (see :func:`_scan`) of a field-field's token stream."""
    counts, starts, unif, err = _scan(tok, n, width)
    if err:
        return counts, np.zeros((0, width)), err
    entry = np.repeat(np.arange(n), counts)  # the entry of every output row
    within = np.arange(entry.size) - np.repeat(np.cumsum(counts) - counts, counts)  # row within its entry
    first = starts[entry] + np.where(unif[entry] != 0, 0, within * width)  # token of the row's first value
    return counts, tok[first[:, None] + np.arange(width)], 0


def parse_field_field_body(f: FoamListFile, width: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Counts (N,) and flattened values (sum counts, width) of a ``labelFieldField`` /
    ``vectorFieldField`` list (``width`` 1 or 3)."""
    tb = f.body.replace(b"{", b" nan ").translate(_STRIP_FF)
    tok = _fromstring(tb, f) if tb.strip() else np.zeros(0)
    # 'nan' marks a uniform sub-list 'k{v}'; any other nan or inf is bad data
    if np.isinf(tok).any() or int(np.isnan(tok).sum()) != f.body.count(b"{"):
        raise _nonfinite(f)
    if f.uniform:  # N{k(...)}: one sub-list repeated
        counts1, vals1, err = _walk(tok, 1, width)
        if err:
            raise InputError(f.path, "malformed uniform sub-list")
        n = max(f.count, 0)
        return np.full(n, counts1[0], np.int64), np.tile(vals1, (n, 1))
    if f.count < 0:
        raise InputError(f.path, "a list of lists needs its size before '('")
    counts, vals, err = _walk(tok, f.count, width)
    if err:
        where = "after the last entry" if err == f.count + 1 else f"in entry {err - 1}"
        raise InputError(f.path, f"malformed list of lists {where} (expected {f.count} sub-lists of "
                                 f"{'labels' if width == 1 else 'vectors'})")
    return counts, vals


def read_field_field(path: Path, width: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Read a field-field file; see :func:`parse_field_field_body`."""
    return parse_field_field_body(open_list(path), width)
