"""Write coarse-grained fields into an OpenFOAM case as vol*Fields on the case's own mesh.

The fields must live on :class:`~demcg.meshes.openfoam.OpenFOAMMesh` of that case (cell i = OpenFOAM cell i).
Each field becomes ``<time dir>/<name><suffix>`` (default suffix ``.cg``: ``rho.cg``, ``phi.cg``,
``U.cg``, ``p.cg``, ``sigma.cg``, ...), written atomically (a temporary file in the same
folder, then ``os.replace``), in the case's own ``writeFormat`` (ascii, or binary with the arch of the case's
mesh) and ``writeCompression`` (``NAME.gz``) from ``system/controlDict`` (:func:`case_format`). As OpenFOAM
does, writing ``NAME.gz`` removes a stale ``NAME`` and writing ``NAME`` a stale ``NAME.gz``.

==============  =====================  ===================  ===========================================
demcg field     OpenFOAM name          class                dimensions
==============  =====================  ===================  ===========================================
``rho``         ``rho<suffix>``        volScalarField       [1 -3 0 0 0 0 0]  (kg/m^3)
``phi``         ``phi<suffix>``        volScalarField       dimensionless (solid fraction, not a flux)
``n``           ``n<suffix>``          volScalarField       [0 -3 0 ...]
``u``           ``U<suffix>``          volVectorField       [0 1 -1 ...] (m/s)
``momentum``    ``momentum<suffix>``   volVectorField       [1 -2 -1 ...]
``p`` ``p_k``.. ``p<suffix>`` ...      volScalarField       [1 -1 -2 ...] (Pa; *kinematic* p of
                                                            incompressible solvers is m^2/s^2: not this)
``tau``         ``tau<suffix>``        volScalarField       Pa
``T``           ``T<suffix>``          volScalarField       [0 2 -2 ...] (granular temperature)
``sigma*``      ``sigma<suffix>``      volSymmTensorField   Pa (symmetric part; ``symmetric=False``
                                                            writes volTensorField with all 9)
``sigma_k``,    same                   volSymmTensorField   Pa / dimensionless
``fabric``
rheology        ``gamma_dot``, ``I``,  volScalarField       1/s, dimensionless
                ``mu``
==============  =====================  ===================  ===========================================

Boundary fields, per patch of ``constant/polyMesh/boundary``: ``empty`` -> empty, ``cyclic`` -> cyclic,
``cyclicAMI``/``symmetryPlane``/``symmetry``/``wedge`` -> the same constraint type; every other patch
(patch, wall, ...) -> ``calculated`` with ``value`` = the values of the cells next to it (``boundary=
"calculated"``, default) or ``zeroGradient`` (``boundary="zeroGradient"``). Processor patches of
decomposed cases are not written (write into the reconstructed case).
"""

from __future__ import annotations

import gzip
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError, ParameterError
from .atomic import atomic_path, check_target, mark

if TYPE_CHECKING:
    from ..fields import Fields

__all__ = ["write_openfoam", "write_foam_field", "foam_name", "time_directory", "case_format", "FoamFormat",
           "FOAM_DIMENSIONS", "DEFAULT_FIELDS"]

#: dimension exponents (mass, length, time) of each writable field
FOAM_DIMENSIONS: dict[str, tuple[int, int, int]] = {
    "rho": (1, -3, 0), "phi": (0, 0, 0), "n": (0, -3, 0), "d_mean": (0, 1, 0), "momentum": (1, -2, -1),
    "u": (0, 1, -1), "occupied": (0, 0, 0), "sigma_k": (1, -1, -2), "sigma_c": (1, -1, -2),
    "sigma_w": (1, -1, -2), "sigma": (1, -1, -2), "wall_force": (1, -2, -2), "p": (1, -1, -2),
    "p_k": (1, -1, -2), "p_c": (1, -1, -2), "p_w": (1, -1, -2), "tau": (1, -1, -2), "T": (0, 2, -2),
    "coordination": (0, 0, 0), "fabric": (0, 0, 0),
    "gamma_dot": (0, 0, -1), "I": (0, 0, 0), "mu": (0, 0, 0),
}
DEFAULT_FIELDS: tuple[str, ...] = ("rho", "phi", "u", "p", "sigma")
_CONSTRAINT = {"empty", "cyclic", "cyclicAMI", "cyclicACMI", "cyclicSlip", "symmetryPlane", "symmetry",
               "wedge", "nonConformalCyclic"}
_SYM = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))  # OpenFOAM symmTensor order xx xy xz yy yz zz


@dataclass(frozen=True)
class FoamFormat:
    """How a case writes its files: ``writeFormat`` binary or ascii, ``writeCompression``, and the ``arch``
    header of binary files (demcg writes little-endian 64-bit scalars)."""

    binary: bool = False
    compress: bool = False
    arch: str = "LSB;label=32;scalar=64"


_ON = {True, "on", "yes", "true", "compressed"}
_OFF = {False, "off", "no", "false", "uncompressed", None}


def case_format(case: str | Path) -> FoamFormat:
    """The case's ``writeFormat`` and ``writeCompression`` (``system/controlDict``; ascii, uncompressed when
    unset) and, for binary, the arch of its mesh files (OpenFOAM's default when they are ASCII).

    A binary case whose arch is big-endian or has 32-bit scalars is refused (demcg writes LSB, 64-bit).
    """
    from foamlib import FoamFile

    from ..readers.openfoam.binary import parse_arch
    from ..readers.openfoam.lists import find, read_bytes, read_header

    cd = Path(case) / "system" / "controlDict"
    if not cd.is_file():
        return FoamFormat()
    try:
        d = FoamFile(cd)
        fmt, comp = d.get("writeFormat", "ascii"), d.get("writeCompression")
    except Exception as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(cd, f"cannot parse ({first})") from None
    if fmt not in ("ascii", "binary"):
        raise InputError(cd, f"writeFormat {fmt!r} is not ascii or binary")
    if comp not in _ON and comp not in _OFF:
        raise InputError(cd, f"writeCompression {comp!r} is not on or off")
    if fmt == "ascii":
        return FoamFormat(False, comp in _ON)
    label = 32
    points = find(Path(case) / "constant" / "polyMesh" / "points")
    if points is not None:
        path, data = read_bytes(points)
        hdr, _ = read_header(data[:4096], path)
        a = parse_arch(hdr, path)
        if a.order != "<" or a.scalar != 8:
            raise ParameterError(f"{path}: the case's arch is {a}; demcg writes binary fields as LSB with 64-bit "
                                 "scalars only: set writeFormat ascii in system/controlDict (OpenFOAM reads it)")
        label = 8 * a.label
    return FoamFormat(True, comp in _ON, f"LSB;label={label};scalar=64")


def foam_name(name: str, suffix: str = ".cg") -> str:
    """OpenFOAM file name of a demcg field: ``u`` -> ``U.cg``, ``u_se`` -> ``U_se.cg``, others ``<name><suffix>``."""
    if name == "u" or name.startswith("u_"):
        name = "U" + name[1:]
    return name + suffix


def _format_time(t: float) -> str:
    return f"{t:.12g}"


def time_directory(case: str | Path, time: float | str) -> Path:
    """The case's time directory whose name equals ``time`` numerically (created as ``%.12g`` if absent)."""
    case = Path(case)
    if isinstance(time, str):
        try:
            tval = float(time)
        except ValueError:
            raise ParameterError(f"time directory must be a number, got {time!r}") from None
    else:
        tval = float(time)
    for entry in case.iterdir() if case.is_dir() else ():
        if not entry.is_dir():
            continue
        try:
            v = float(entry.name)
        except ValueError:
            continue
        if math.isclose(v, tval, rel_tol=1e-9, abs_tol=1e-12):
            return entry
    return case / _format_time(tval)


def _values(kind: str, a: NDArray[Any], symmetric: bool) -> tuple[str, NDArray[np.float64]]:
    """OpenFOAM class and (C,), (C, 3), (C, 6) or (C, 9) values."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 1:
        return "volScalarField", a
    if a.ndim == 2 and a.shape[1] == 3:
        return "volVectorField", a
    if a.ndim == 3 and a.shape[1:] == (3, 3):
        if symmetric or kind == "sym":
            s = 0.5 * (a + np.swapaxes(a, 1, 2))
            return "volSymmTensorField", np.stack([s[:, i, j] for i, j in _SYM], axis=1)
        return "volTensorField", a.reshape(a.shape[0], 9)
    raise ParameterError(f"cannot write an array of shape {a.shape} as an OpenFOAM field")


_TYPE = {1: "scalar", 3: "vector", 6: "symmTensor", 9: "tensor"}
_BANNER = b"""/*--------------------------------*- C++ -*----------------------------------*\\
  coarse-grained DEM fields
\\*---------------------------------------------------------------------------*/
"""


def _ascii_value(row: NDArray[np.float64]) -> str:
    """One entry as OpenFOAM writes it: ``1.5`` or ``(1 2 3)`` (shortest round-trip digits)."""
    return repr(float(row[0])) if row.size == 1 else "(" + " ".join(map(repr, row.tolist())) + ")"


def _list_entry(values: NDArray[np.float64], fmt: FoamFormat) -> bytes:
    """``nonuniform List<T> N(...)``: N entries, ASCII or raw little-endian float64 bytes."""
    v = values.reshape(values.shape[0], -1)
    head = f"nonuniform List<{_TYPE[v.shape[1]]}> ".encode()
    if fmt.binary:
        return head + f"\n{v.shape[0]}\n(".encode() + np.ascontiguousarray(v, "<f8").tobytes() + b")"
    body = "\n".join(_ascii_value(r) for r in v)
    return head + f"\n{v.shape[0]}\n(\n{body}\n)\n".encode()


def _boundary_field(mesh: Any, values: NDArray[np.float64], boundary: str, fmt: FoamFormat) -> bytes:
    """The ``boundaryField`` dictionary: constraint types kept, other patches ``calculated`` with the
    adjacent cells' values (or ``zeroGradient``)."""
    out = [b"boundaryField\n{"]
    owner = mesh.owner
    width = 1 if values.ndim == 1 else values.shape[1]
    for patch in mesh.boundary:
        ptype = str(patch["type"])
        name = str(patch["name"])
        if ptype == "processor" or ptype.startswith("processor"):
            raise ParameterError(f"patch {name} is a processor patch: write into the reconstructed case")
        if ptype in _CONSTRAINT or boundary == "zeroGradient":
            out.append(f"    {name}\n    {{\n        type            {ptype if ptype in _CONSTRAINT else boundary};"
                       f"\n    }}".encode())
            continue
        n, start = int(patch["nFaces"]), int(patch["startFace"])
        if n == 0:
            value = ("uniform " + _ascii_value(np.zeros(width))).encode()
        else:
            value = _list_entry(values[owner[start:start + n]], fmt)
        out.append(f"    {name}\n    {{\n        type            calculated;\n        value           ".encode()
                   + value + b";\n    }")
    out.append(b"}\n")
    return b"\n".join(out)


def field_file_bytes(cls: str, values: NDArray[np.float64], mesh: Any, dimensions: tuple[int, int, int],
                     boundary: str, fmt: FoamFormat, location: str, name: str, note: str | None) -> bytes:
    """The bytes of one vol*Field file as OpenFOAM lays it out (uncompressed)."""
    hdr = [b"FoamFile\n{", b"    version     2.0;", f"    format      {'binary' if fmt.binary else 'ascii'};".encode(),
           f"    class       {cls};".encode()]
    if fmt.binary:
        hdr.append(f'    arch        "{fmt.arch}";'.encode())
    hdr += [f'    location    "{location}";'.encode(), f"    object      {name};".encode(),
            f'    note        "{mark()}{"; " + note if note else ""}";'.encode()]
    m, length, t = dimensions
    return (_BANNER + b"\n".join(hdr) + b"\n}\n// " + b"* " * 37 + b"//\n\n"
            + f"dimensions      [{m} {length} {t} 0 0 0 0];\n\n".encode()
            + b"internalField   " + _list_entry(values, fmt) + b";\n\n"
            + _boundary_field(mesh, values, boundary, fmt)
            + b"\n\n// " + b"*" * 73 + b" //\n")


def _names(path: Path, fmt: FoamFormat) -> tuple[Path, Path, Path]:
    """(plain name, file to write, its twin to remove): ``NAME.gz`` and ``NAME`` when compressing, else the
    other way round."""
    plain = path.with_name(path.name.removesuffix(".gz"))
    gz = plain.with_name(plain.name + ".gz")
    return (plain, gz, plain) if fmt.compress else (plain, plain, gz)


def write_foam_field(path: str | Path, values: NDArray[Any], mesh: Any, *, kind: str = "auto",
                     dimensions: tuple[int, int, int] = (0, 0, 0), symmetric: bool = True,
                     boundary: str = "calculated", note: str | None = None,
                     fmt: FoamFormat | None = None) -> Path:
    """Write one vol*Field file atomically; returns the path written (``path.gz`` if compressed).

    Parameters
    ----------
    path:
        Target file, e.g. ``case/5/rho.cg``.
    values:
        (C,), (C, 3) or (C, 3, 3) cell values, C = the mesh's cell count.
    mesh:
        The :class:`~demcg.meshes.openfoam.OpenFOAMMesh` (patches for the boundary field).
    kind:
        ``"sym"`` forces a symmetric tensor; else decided by the shape (and ``symmetric``).
    dimensions:
        Exponents of (mass, length, time).
    boundary:
        ``"calculated"`` (owner-cell values on ordinary patches) or ``"zeroGradient"``.
    fmt:
        Binary or ascii, compressed or not (default: ascii, uncompressed); see :func:`case_format`.
    """
    if boundary not in ("calculated", "zeroGradient"):
        raise ParameterError(f"boundary must be 'calculated' or 'zeroGradient', got {boundary!r}")
    path = Path(path)
    cls, vals = _values(kind, values, symmetric)
    if vals.shape[0] != mesh.n_cells:
        raise ParameterError(f"{path.name}: {vals.shape[0]} values for a mesh of {mesh.n_cells} cells")
    if not np.all(np.isfinite(vals)):
        raise ParameterError(f"{path.name}: values must be finite (NaN/inf cannot be read by OpenFOAM)")
    fmt = fmt or FoamFormat()
    plain, target, twin = _names(path, fmt)
    check_target(target)
    if twin.is_file():
        check_target(twin)  # removed below: only if demcg wrote it (or overwriting is allowed)
    data = field_file_bytes(cls, vals, mesh, dimensions, boundary, fmt, plain.parent.name, plain.name, note)
    with atomic_path(target) as tmp:
        tmp.write_bytes(gzip.compress(data, mtime=0) if fmt.compress else data)
    if twin.is_file():  # OpenFOAM would read a stale plain NAME before NAME.gz (and demcg refuses both)
        twin.unlink()
    return target


def write_openfoam(
    fields: Fields,
    case: str | Path | None = None,
    *,
    time: float | str | None = None,
    names: Iterable[str] | None = None,
    suffix: str = ".cg",
    symmetric: bool = True,
    boundary: str = "calculated",
    extra: Mapping[str, NDArray[Any]] | None = None,
    with_se: bool = False,
) -> list[Path]:
    """Write ``fields`` (on an OpenFOAMMesh) into the case's time directory, in the case's writeFormat and
    writeCompression (:func:`case_format`); returns the files written.

    Parameters
    ----------
    fields:
        Fields computed on :class:`~demcg.meshes.openfoam.OpenFOAMMesh` (of ``case``).
    case:
        The case directory (default: the mesh's case).
    time:
        Time directory (default: the fields' last time); an existing directory with the same numeric
        value is reused, otherwise one is created.
    names:
        demcg field names (default rho, phi, u, p, sigma); see the module table.
    suffix:
        Appended to the OpenFOAM names (``""`` writes plain ``rho``, ``U``: careful, may overwrite the
        CFD fields; refused for ``U`` and ``p``).
    symmetric:
        Write stress tensors as volSymmTensorField (their symmetric part) instead of volTensorField.
    boundary:
        ``"calculated"`` or ``"zeroGradient"`` on ordinary patches.
    extra:
        More cell arrays ``{name: (C,) ...}`` (e.g. ``gamma_dot``, ``I``, ``mu`` from the rheology);
        NaN values are written as 0.
    with_se:
        For time averages, also write the standard errors ``<name>_se<suffix>`` (same class and
        dimensions; NaN, e.g. with one snapshot, written as 0).
    """
    from ..fields.vocab import FIELD_KIND
    from ..meshes.openfoam import OpenFOAMMesh

    mesh = fields.mesh
    if not isinstance(mesh, OpenFOAMMesh):
        raise ParameterError(f"write_openfoam needs fields on the case's OpenFOAMMesh, not {type(mesh).__name__}")
    case_dir = Path(case) if case is not None else Path(mesh.case)
    if not (case_dir / "constant").is_dir() and not (case_dir / "system").is_dir():
        raise InputError(case_dir, "not an OpenFOAM case (no constant/ or system/)")
    if case is not None and Path(mesh.case).resolve() != case_dir.resolve():
        other = OpenFOAMMesh(case_dir)
        if other.n_cells != mesh.n_cells or not np.allclose(other.centers(), mesh.centers()):
            raise ParameterError(f"the fields' mesh ({mesh.case}) is not the mesh of {case_dir}")
    if time is None:
        if not fields.times:
            raise ParameterError("the fields have no time: give time=")
        time = fields.times[-1]
    tdir = time_directory(case_dir, time)
    fmt = case_format(case_dir)
    sel = list(DEFAULT_FIELDS if names is None else names)
    bad = [n for n in sel if n not in FIELD_KIND]
    if bad:
        raise ParameterError(f"unknown field(s) {', '.join(bad)}")
    if suffix == "" and any(n in ("u", "p") for n in sel):
        raise ParameterError("suffix '' would overwrite the CFD fields U and p; choose a suffix like .cg")
    note = f"coarse-grained fields ({fields.attrs.get('kernel', '')}, {fields.sign})"
    targets = [tdir / foam_name(n, suffix) for n in sel]
    targets += [tdir / foam_name(f"{n}_se", suffix) for n in sel if with_se and n in fields.se]
    targets += [tdir / foam_name(n, suffix) for n in (extra or {})]
    for target in targets:  # refuse before anything is written: never a case file demcg did not write
        _, name, twin = _names(target, fmt)
        check_target(name)
        if twin.is_file():  # the stale twin that write_foam_field removes
            check_target(twin)
    out: list[Path] = []
    for n in sel:
        a = np.asarray(fields[n], dtype=np.float64)
        out.append(write_foam_field(tdir / foam_name(n, suffix), a, mesh, kind=FIELD_KIND[n],
                                    dimensions=FOAM_DIMENSIONS[n], symmetric=symmetric, boundary=boundary,
                                    note=note, fmt=fmt))
    if with_se:
        for n in sel:
            if n not in fields.se:
                continue
            se = np.nan_to_num(np.asarray(fields.se[n], dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
            out.append(write_foam_field(tdir / foam_name(f"{n}_se", suffix), se, mesh, kind=FIELD_KIND[n],
                                        dimensions=FOAM_DIMENSIONS[n], symmetric=symmetric, boundary=boundary,
                                        note=note + " standard error", fmt=fmt))
    for n, a in (extra or {}).items():
        arr = np.nan_to_num(np.asarray(a, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        dims = FOAM_DIMENSIONS.get(n, (0, 0, 0))
        out.append(write_foam_field(tdir / foam_name(n, suffix), arr, mesh, dimensions=dims,
                                    symmetric=symmetric, boundary=boundary, note=note, fmt=fmt))
    return out
