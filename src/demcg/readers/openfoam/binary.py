"""OpenFOAM ``writeFormat binary`` list bodies, decoded with :func:`numpy.frombuffer` (no per-entry Python).

Layouts (OpenFOAM v1912 ``UList::writeList``, ``CompactIOField``, ``IOPosition``; the ``FoamFile`` header stays
ASCII):

* flat list of a contiguous type (``scalarField``, ``labelList``, ``vectorField`` ...): ``N`` then ``(`` + the
  N entries' raw bytes + ``)``; an empty list is the bare count ``0``;
* compact list of lists (``labelFieldCompactField``, ``vectorFieldCompactField``, ``faceCompactList``): the
  N+1 start offsets as such a flat label list, then the flat data list;
* nested list of lists (``labelFieldField`` / ``vectorFieldField`` / ``faceList`` in binary, as
  ``foamFormatConvert`` writes them): ``N ( k (bytes) ... )``, an empty sub-list as the bare ``0``;
* cloud positions (``Cloud<...>``): ``N ( `` then one record ``(`` + raw bytes + ``)`` + newline per parcel:
  ``positions`` = 3 scalars + celli (the v1706 layout), ``coordinates`` = 4 barycentric scalars + celli,
  tetFacei, tetPti.

The header's ``arch`` (``"LSB;label=32;scalar=64"``: byte order, label and scalar width in bits) sets the
element types; OpenFOAM's default applies when it is absent. Every byte count is checked against the list
sizes, so a truncated file, a wrong arch or a corrupted count is an :class:`~demcg.errors.InputError`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ...errors import InputError
from . import walks

__all__ = ["Arch", "parse_arch", "list_kind", "read_flat", "read_cloud", "read_compact", "read_nested"]

_COUNT = re.compile(rb"[ \t\r\n]*(\d+)[ \t\r\n]*")
_WS = b" \t\r\n\f\v"


@dataclass(frozen=True)
class Arch:
    """Byte order (``<`` / ``>``) and label / scalar widths in bytes of a binary file."""

    order: str = "<"
    label: int = 4
    scalar: int = 8

    def dtype(self, kind: str) -> np.dtype[np.generic]:
        """numpy dtype of one ``"label"`` or ``"scalar"`` component."""
        if kind == "label":
            return np.dtype(f"{self.order}i{self.label}")
        return np.dtype(f"{self.order}f{self.scalar}")

    def __str__(self) -> str:
        return f"{'LSB' if self.order == '<' else 'MSB'};label={8 * self.label};scalar={8 * self.scalar}"


def parse_arch(header: dict[str, str], path: Path) -> Arch:
    """The header's ``arch`` entry; OpenFOAM's default (LSB, 32-bit labels, 64-bit scalars) if absent."""
    text = header.get("arch")
    if text is None:
        return Arch()
    order, label, scalar = "<", 4, 8
    for part in (p.strip() for p in text.split(";") if p.strip()):
        key, _, val = part.partition("=")
        if part in ("LSB", "MSB"):
            order = "<" if part == "LSB" else ">"
        elif key == "label" and val in ("32", "64"):
            label = int(val) // 8
        elif key == "scalar" and val in ("32", "64"):
            scalar = int(val) // 8
        else:
            raise InputError(path, f"arch {text!r} is not understood (expected e.g. \"LSB;label=32;scalar=64\")")
    return Arch(order, label, scalar)


def list_kind(cls: str, path: Path) -> tuple[str, int]:
    """(component kind, components per entry) of a list class: ``labelField`` -> ("label", 1),
    ``vectorFieldCompactField`` -> ("scalar", 3), ``faceCompactList`` -> ("label", 1)."""
    c = cls.strip()
    if c.startswith(("label", "face", "cell")):
        return "label", 1
    if c.startswith("scalar"):
        return "scalar", 1
    if c.startswith(("vector", "point")):
        return "scalar", 3
    raise InputError(path, f"class {cls!r}: binary lists of this type are not supported")


def _skip_ws(data: bytes, pos: int) -> int:
    n = len(data)
    while pos < n and data[pos] in _WS:
        pos += 1
    return pos


def _count(data: bytes, pos: int, path: Path, what: str) -> tuple[int, int]:
    """The list size at ``pos`` and the offset after it (and the white space that follows)."""
    m = _COUNT.match(data, pos)
    if m is None:
        if _skip_ws(data, pos) >= len(data):
            raise InputError(path, f"the {what} is missing: the file is truncated (or still being written)")
        raise InputError(path, f"expected the size of the {what} (a number) at byte {pos}")
    return int(m.group(1)), m.end()


def _truncated(path: Path, what: str, need: int, have: int) -> InputError:
    return InputError(path, f"the binary {what} needs {need} bytes but the file ends after {max(have, 0)}: "
                            "the file is truncated (or still being written)")


def read_flat(data: bytes, pos: int, dtype: np.dtype[np.generic], width: int, path: Path, arch: Arch,
              what: str = "list") -> tuple[NDArray[np.generic], int]:
    """A flat binary list at ``pos``: (N, width) values (a read-only view of ``data``) and the end offset.

    ``N ( bytes )``, the uniform ``N { one entry }`` and the bare ``0`` of an empty list are accepted.
    """
    n, pos = _count(data, pos, path, what)
    item = dtype.itemsize * width
    opener = data[pos : pos + 1]
    if n == 0 and opener not in (b"(", b"{"):
        return np.zeros((0, width), dtype), pos
    if opener not in (b"(", b"{"):
        raise InputError(path, f"expected '(' after the size {n} of the binary {what}, found "
                               f"{'the end of the file' if not opener else repr(opener)}")
    k = n if opener == b"(" else 1
    end = pos + 1 + k * item
    closer = b")" if opener == b"(" else b"}"
    if end >= len(data):
        raise _truncated(path, f"{what} of {n} entries ({item} bytes each, arch {arch})", 2 + k * item,
                         len(data) - pos)
    if data[end : end + 1] != closer:
        raise InputError(path, f"the binary {what} of {n} entries ({item} bytes each, arch {arch}) does not end "
                               f"with '{closer.decode()}' after {k * item} bytes: the size, the data and the "
                               "arch disagree (corrupted file?)")
    a = np.frombuffer(data, dtype, count=k * width, offset=pos + 1).reshape(k, width)
    if opener == b"{":
        a = np.broadcast_to(a, (n, width))
    return a, end + 1


def read_compact(data: bytes, pos: int, kind: str, width: int, path: Path, arch: Arch
                 ) -> tuple[NDArray[np.int64], NDArray[np.generic], int]:
    """A compact list of lists: per-entry counts (N,), flat values (M, width) and the end offset."""
    offs, pos = read_flat(data, pos, arch.dtype("label"), 1, path, arch, "list of start offsets")
    vals, pos = read_flat(data, pos, arch.dtype(kind), width, path, arch, "list of values")
    o = offs[:, 0] if offs.shape[0] else np.zeros(1, arch.dtype("label"))
    d = np.diff(o).astype(np.int64)
    if o[0] != 0 or (d.size and d.min() < 0) or o[-1] != vals.shape[0]:
        k = 0 if o[0] != 0 else (int(np.argmax(d < 0)) + 1 if d.size and d.min() < 0 else o.size - 1)
        raise InputError(path, f"start offset {k} ({int(o[k])}) of the compact list is inconsistent: the offsets "
                               f"must rise from 0 to the {vals.shape[0]} values")
    return d, vals, pos


def read_nested(data: bytes, pos: int, kind: str, width: int, path: Path, arch: Arch
                ) -> tuple[NDArray[np.int64], NDArray[np.generic], int]:
    """A nested binary list of lists: per-entry counts (N,), flat values (M, width) and the end offset."""
    n, pos = _count(data, pos, path, "list of lists")
    if n == 0 and data[pos : pos + 1] != b"(":
        return np.zeros(0, np.int64), np.zeros((0, width), arch.dtype(kind)), pos
    if data[pos : pos + 1] != b"(":
        raise InputError(path, f"expected '(' after the size {n} of the binary list of lists")
    dtype = arch.dtype(kind)
    item = dtype.itemsize * width
    buf = np.frombuffer(data, np.uint8)
    counts, starts, end, err = walks.run(walks.binary_nested, n, buf, pos + 1, n, item)
    if err:
        raise InputError(path, f"binary list of lists: sub-list {err - 1} is not 'k (k x {item} bytes)' (arch {arch}): "
                               "the file is truncated or corrupted")
    end = _skip_ws(data, end)
    if data[end : end + 1] != b")":
        raise InputError(path, f"the binary list of lists of {n} entries is not closed with ')': the file is "
                               "truncated or corrupted")
    nb = counts * item
    total = int(nb.sum())
    idx = np.arange(total, dtype=np.int64) + np.repeat(starts - (np.cumsum(nb) - nb), nb)
    vals = buf[idx].view(dtype).reshape(-1, width)
    return counts, vals, end + 1


def read_cloud(data: bytes, pos: int, n_scalar: int, n_label: int, path: Path, arch: Arch
               ) -> tuple[NDArray[np.float64], NDArray[np.int64], int]:
    """``positions`` / ``coordinates`` records: (N, n_scalar) float64 and (N, n_label) int64 values (both
    C-contiguous) and the end offset."""
    n, pos = _count(data, pos, path, "cloud list")
    if n == 0 and data[pos : pos + 1] != b"(":
        return np.zeros((0, n_scalar)), np.zeros((0, n_label), np.int64), pos
    if data[pos : pos + 1] != b"(":
        raise InputError(path, f"expected '(' after the size {n} of the binary cloud list")
    p0 = _skip_ws(data, pos + 1)
    size = n_scalar * arch.scalar + n_label * arch.label
    rec = np.dtype([("open", "u1"), ("s", arch.dtype("scalar"), (n_scalar,)), ("l", arch.dtype("label"), (n_label,)),
                    ("close", "u1"), ("nl", "u1")])
    if n and p0 + n * rec.itemsize > len(data):
        raise _truncated(path, f"cloud list of {n} records ({size} bytes each, arch {arch})", n * rec.itemsize,
                         len(data) - p0)
    r = np.frombuffer(data, rec, count=n, offset=p0)
    bad = (r["open"] != 40) | (r["close"] != 41) | (r["nl"] != 10)
    if bad.any():
        k = int(np.argmax(bad))
        raise InputError(path, f"record {k} of the binary cloud list is not '(' + {size} bytes + ')' (arch {arch}, "
                               f"{n_scalar} scalars and {n_label} label{'s' if n_label != 1 else ''} per parcel): the size, the data and the "
                               "arch disagree (corrupted file?)")
    end = _skip_ws(data, p0 + n * rec.itemsize)
    if data[end : end + 1] != b")":
        raise InputError(path, f"the binary cloud list of {n} records is not closed with ')' after the last one: "
                               "the count and the data disagree (corrupted or truncated file?)")
    return r["s"].astype(np.float64), r["l"].astype(np.int64), end + 1
