"""Text-file helpers shared by the text readers (LAMMPS/LIGGGHTS dumps, MercuryDPM ``.data``/``.fstat``).

Plain or gzipped files are opened the same way (:func:`open_text`); read errors (a corrupt gzip stream,
an I/O error) become one :class:`~demcg.errors.InputError` naming the file; whitespace-separated numeric
rows are parsed in one numpy call, with the file and line of the first bad value on failure
(:func:`parse_rows`).

Fast path (issue 21: readers at disk speed): :func:`read_bytes` reads a whole (possibly gzipped) file at once and
:func:`parse_block` parses a block of rows in C: a big one with pandas' parser (``read_csv(engine="c")``: since
pandas 3.1 its one float converter is fast_float, correctly rounded; and it releases the GIL, so the series loop's
read-ahead thread parses while the engine deposits), a small one with ``np.loadtxt`` (also correctly rounded): the
same floats bit for bit as Python's ``float``. The readers locate their blocks with ``bytes.find``/``count`` and
fall back to the line-by-line parse (:func:`parse_rows`) whenever anything is unusual, so that a bad file gets the
same message, naming its line.
"""

from __future__ import annotations

import gzip
import io
import itertools
import zlib
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import IO, TypeVar

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError

FloatArray = NDArray[np.float64]

__all__ = ["SafeText", "open_text", "head_lines", "parse_rows", "read_bytes", "parse_block", "Unusual",
           "fast_else_lines"]

_T = TypeVar("_T")


class SafeText:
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

    def __enter__(self) -> SafeText:
        return self

    def __exit__(self, *args: object) -> None:
        self.close()


def open_text(path: Path) -> SafeText:
    """Open a text file for reading, transparently decompressing ``.gz`` files; read errors (a corrupt
    gzip stream, ...) raise :class:`InputError` naming the file."""
    try:
        if path.suffix == ".gz":
            return SafeText(gzip.open(path, "rt", encoding="utf-8", errors="replace"), path)
        return SafeText(open(path, encoding="utf-8", errors="replace"), path)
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


def read_bytes(path: Path) -> bytes | None:
    """The whole content of a (possibly gzipped) file, ``None`` when it cannot be read that way (an unreadable or
    corrupt file, a line end other than ``\\n``): the caller then reads it line by line, which names the error."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
        if path.suffix == ".gz":
            raw = gzip.decompress(raw)
    except (OSError, EOFError, zlib.error):
        return None
    return None if b"\r" in raw else raw


#: a block of this many bytes or more is parsed by pandas' C parser, a smaller one by ``np.loadtxt``: pandas costs
#: ~5 ms a call (0.4 ms for loadtxt: the two are even at ~1 MB) and ~0.3 s to import, which ``demcg info`` on a run
#: of small snapshots need not pay; both are correctly rounded (the same bits, tests/unit/test_text_fast.py)
PANDAS_FROM = 1 << 20

#: the bytes of a block's rows that pandas' parse takes: anything else (letters: ``nan``, ``inf``, ``TRUE``, which
#: pandas would read as numbers; tabs, ``\r``, ``_``) sends the block to the line-by-line parse
_PLAIN = b"0123456789.+-eE \n"


def parse_block(rows: bytes, n: int | None, ncol: int, counted: bool = False) -> FloatArray | None:
    """The (n, ncol) floats of ``n`` whitespace-separated rows (``rows``: their bytes, newline-terminated), parsed in
    C; ``None`` when they are not exactly that (a wrong count, a non-numeric or non-finite value): the caller then
    parses them with :func:`parse_rows`, which names what is wrong. ``n=None``: the non-blank lines, however many;
    ``counted``: the caller has cut ``rows`` at the ``n``-th newline (they are not counted again; a big block's
    rows never are: pandas' parse gives their number).

    Big blocks (:data:`PANDAS_FROM`) are parsed by pandas (:func:`_pandas_block`, which releases the GIL while it
    parses), small ones by ``np.loadtxt``.
    """
    if not rows or rows.isspace():  # (isspace stops at the first other byte: no pass over the block, no copy)
        return np.zeros((0, ncol)) if n in (0, None) else None
    if n == 0:
        return None
    if len(rows) >= PANDAS_FROM:  # (its count of rows is its shape: a blank line is an error there, not skipped)
        return _pandas_block(rows, n, ncol)
    if n is not None and not counted and rows.count(b"\n") != n:  # a blank line among the rows (loadtxt skips it)
        return None
    try:
        arr = np.loadtxt(io.BytesIO(rows), dtype=np.float64, comments=None, encoding="latin1", ndmin=2)
    except ValueError:
        return None
    if arr.shape != (arr.shape[0] if n is None else n, ncol) or not np.all(np.isfinite(arr)):
        return None
    return arr


def _pandas_block(rows: bytes, n: int | None, ncol: int) -> FloatArray | None:
    """:func:`parse_block` by pandas' C parser (imported here: ``demcg --help`` must not pay its import), whose float
    converter is fast_float (correctly rounded: the same bits as ``float``); ``None`` at anything but digits,
    ``.+-eE``, single spaces between values and at most one after a row's last. With ``na_filter=False`` an empty
    field is an error, never a NaN, so a short row, a doubled or a leading space fail; a space after the last value
    (LAMMPS's ``dump local``, MercuryDPM's ``.fstat``) makes one more, empty, column: read as text and checked empty
    in every row (a row with one value too many fails there)."""
    if ncol < 1 or rows.startswith(b"\n") or rows.translate(None, _PLAIN):
        return None
    first = rows[:rows.find(b"\n")]
    trailing = first.endswith(b" ")
    if len(first.split()) != ncol:
        return None
    import pandas as pd

    dtype: dict[int, type] = dict.fromkeys(range(ncol), np.float64)
    if trailing:
        dtype[ncol] = object
    try:
        df = pd.read_csv(io.BytesIO(rows), sep=" ", header=None, dtype=dtype, engine="c", na_filter=False,
                         skip_blank_lines=False)
    except (ValueError, pd.errors.ParserError):
        return None
    if df.shape != (df.shape[0] if n is None else n, ncol + trailing):
        return None
    if trailing:
        if not (df[ncol].to_numpy() == "").all():
            return None
        df = df.iloc[:, :ncol]
    arr = df.to_numpy(dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        return None
    return arr


class Unusual(Exception):
    """A fast whole-file parse met something it does not handle: read the file line by line instead (the
    line-by-line reader names what is wrong)."""


def fast_else_lines(fast: Callable[[], Iterator[_T]] | None, lines: Callable[[], Iterator[_T]]) -> Iterator[_T]:
    """The blocks of ``fast()`` (``None``: no fast path, e.g. the file could not be read whole); at an
    :class:`Unusual` the rest of the file's blocks from ``lines()``, which yields the same blocks from the first
    (those already given are skipped)."""
    done = 0
    if fast is not None:
        try:
            for b in fast():
                yield b
                done += 1
            return
        except Unusual:
            pass
    for k, b in enumerate(lines()):
        if k >= done:
            yield b
