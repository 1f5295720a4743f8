"""CSV output of fields: one row per cell, coordinate column(s) first, metadata as ``#`` comment lines.

Layout::

    # demcg_version: 0.1.0
    # sign: tension-positive (Cauchy)
    # kernel: Gaussian
    # ...
    # units: y=m, rho=kg/m^3, ...
    y,rho,phi,...,u_x,u_y,u_z,...,sigma_c_xx,sigma_c_xy,...,p,tau,T,...,rho_se,...
    0.0005,1234.5,...

Coordinates: a 1-D mesh along x, y or z writes that coordinate only (a profile); any other mesh writes
``x, y, z`` (the evaluation points). Vectors are ``name_x, name_y, name_z``; symmetric tensors
(``sigma_k``, ``fabric``) ``_xx, _xy, _xz, _yy, _yz, _zz``; the other tensors all nine, ``_xx, _xy, ..,
_zz`` (first index = row). Time averages add ``<column>_se`` standard-error columns after the others.
``occupied`` is written as 0/1.

Read it with ``pandas.read_csv(path, comment="#")`` or :func:`read_csv`; with numpy,
``numpy.genfromtxt(path, delimiter=",", names=True, skip_header=K)`` where ``K`` is the number of
comment lines (written in the ``# header_lines:`` line; genfromtxt would otherwise take the first
comment line for the column names).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .._version import __version__
from ..errors import InputError
from .atomic import atomic_open

if TYPE_CHECKING:
    from ..fields import Fields

__all__ = ["write_fields", "write_series", "write_table", "read_csv", "columns"]

_XYZ = ("x", "y", "z")


def _coord_columns(fields: Fields) -> list[tuple[str, NDArray[Any], str]]:
    centers = np.asarray(fields.mesh.centers(), dtype=np.float64)
    dims = tuple(fields.mesh.dims)
    if len(dims) == 1 and dims[0] in _XYZ:
        ax = _XYZ.index(dims[0])
        return [(dims[0], centers[:, ax], fields.length_unit)]
    return [(c, centers[:, k], fields.length_unit) for k, c in enumerate(_XYZ)]


def columns(fields: Fields) -> list[tuple[str, NDArray[Any], str]]:
    """The table written by :func:`write_fields`: ``[(column, values (C,), unit), ...]``."""
    from ..fields.vocab import components

    cols = _coord_columns(fields)
    names = list(fields.variables) + [f"{n}_se" for n in fields.variables if n in fields.se]
    for name in names:
        base = name[:-3] if name.endswith("_se") else name
        a = np.asarray(fields[name])
        for suffix, idx in components(base):
            col = base + (f"_{suffix}" if suffix else "") + ("_se" if name != base else "")
            v = a if idx == () else a[(slice(None), *np.atleast_1d(idx))]
            cols.append((col, np.asarray(v, dtype=np.float64), fields.unit(base)))
    return cols


def _meta_value(v: Any) -> str:
    if isinstance(v, list | tuple):
        return ",".join(f"{x:.12g}" if isinstance(x, float) else str(x) for x in v)
    if isinstance(v, float):
        return f"{v:.12g}"
    return str(v).replace("\n", " ")


def _write_rows(fh: IO[str], table: NDArray[np.float64], precision: int) -> None:
    """Write the numeric rows (separate so that tests can interrupt it)."""
    buf = io.StringIO()
    np.savetxt(buf, table, delimiter=",", fmt=f"%.{precision}g")
    fh.write(buf.getvalue())


def write_table(path: str | Path, cols: list[tuple[str, NDArray[Any], str]], meta: dict[str, Any],
                precision: int = 15) -> Path:
    """Write named columns with ``# key: value`` metadata lines, atomically; returns the path."""
    path = Path(path)
    lines = [f"# written_by: demcg {__version__}"] + [f"# {k}: {_meta_value(v)}" for k, v in meta.items()]
    lines.append("# units: " + ", ".join(f"{c}={u}" for c, _, u in cols))
    lines.insert(0, f"# header_lines: {len(lines) + 1}")
    n = len(cols[0][1]) if cols else 0
    table = np.column_stack([np.asarray(v, dtype=np.float64).reshape(n) for _, v, _ in cols]) if cols \
        else np.zeros((0, 0))
    with atomic_open(path) as fh:
        fh.write("\n".join(lines) + "\n")
        fh.write(",".join(c for c, _, _ in cols) + "\n")
        _write_rows(fh, table, precision)
    return path


def write_fields(fields: Fields, path: str | Path, precision: int = 15) -> Path:
    """Write ``fields`` as CSV (see the module doc); ``precision`` significant digits."""
    return write_table(path, columns(fields), fields.attrs, precision)


def write_series(series: Sequence[Fields], path: str | Path, precision: int = 15) -> Path:
    """Write several fields on one mesh (e.g. the outputs of :func:`demcg.time_smooth`) as one CSV in long
    format: a ``time`` column [s] first, then the columns of :func:`write_fields`, one block of rows per
    output time. The metadata are the first output's, with ``times`` the output times and ``n_snapshots``
    the number of snapshots behind each output."""
    if not series:
        raise ValueError("write_series needs at least one Fields")
    per = [columns(f) for f in series]
    names = [c for c, _, _ in per[0]]
    if any([c for c, _, _ in cols] != names for cols in per):
        raise ValueError("write_series needs fields with the same columns")
    cols: list[tuple[str, NDArray[Any], str]] = [
        ("time", np.concatenate([np.full(f.mesh.n_cells, f.times[-1]) for f in series]), "s")]
    for k, (name, _, unit) in enumerate(per[0]):
        cols.append((name, np.concatenate([c[k][1] for c in per]), unit))
    meta = {k: v for k, v in series[0].attrs.items() if k not in ("smoothing_times", "smoothing_weights")}
    meta["times"] = [f.times[-1] for f in series]
    meta["n_snapshots"] = [f.n_snapshots for f in series]
    return write_table(path, cols, meta, precision)


def read_csv(path: str | Path) -> tuple[dict[str, NDArray[np.float64]], dict[str, str]]:
    """Read a demcg CSV: ``({column: values}, {metadata key: value})``."""
    p = Path(path)
    if not p.is_file():
        raise InputError(p, "no such file")
    meta: dict[str, str] = {}
    header: list[str] | None = None
    k = 0
    with open(p, encoding="utf-8") as fh:
        for k, line in enumerate(fh, start=1):  # noqa: B007
            if line.startswith("#"):
                key, _, val = line[1:].partition(":")
                meta[key.strip()] = val.strip()
                continue
            header = [h.strip() for h in line.strip().split(",")]
            break
    if header is None:
        raise InputError(p, "no header line")
    data = np.genfromtxt(p, delimiter=",", skip_header=k, dtype=np.float64, ndmin=2)
    if data.size == 0:
        data = np.zeros((0, len(header)))
    if data.shape[1] != len(header):
        raise InputError(p, f"{data.shape[1]} columns but {len(header)} names in the header", k)
    return {h: data[:, i].copy() for i, h in enumerate(header)}, meta
