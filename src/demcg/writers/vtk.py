"""VTK XML output of fields (ParaView-ready) and ``.pvd`` time-series collections.

Layout of the arrays (cell data, or point data when the mesh's evaluation points are the dataset's
points), with the same names as everywhere else (``rho``, ``u``, ``sigma_c``, ``p``, ..., ``<name>_se``):

* scalars: 1 component; ``occupied`` as uint8 0/1;
* vectors: 3 components x, y, z;
* symmetric tensors (``sigma_k``, ``fabric``): 6 components in **VTK's own order XX, YY, ZZ, XY, YZ, XZ**
  (``vtkMath::TensorFromSymmetricTensor``), which is what ParaView assumes when it shows a 6-component
  array as a tensor; the component names are set explicitly (``XX``, ``YY``, ..., ``XZ``), so ParaView's
  component menu and the spreadsheet view are labelled right. (The CSV uses xx, xy, xz, yy, yz, zz.)
* other tensors (``sigma_c``, ``sigma_w``, ``sigma``: not symmetric in general): 9 components, row-major
  ``XX, XY, XZ, YX, YY, YZ, ZX, ZY, ZZ`` with the first index the row (force component for the contact
  stress), component names set.

Field data (dataset metadata) holds the metadata of :attr:`demcg.fields.Fields.attrs` as strings or
numbers: ``sign`` ("tension-positive (Cauchy)" / "compression-positive (MercuryCG)"), ``kernel``, ``width``,
``times``, ``n_snapshots``, ``demcg_version``, ``unit_system``, ..., and one ``units_<array>`` string per
array (``units_rho = "kg/m^3"``, ``units_p = "Pa"``, ``units_cell_volume = "m^3"``; for runs in other unit
systems the run's own units, e.g. ``"M L^-3 (lj units)"``).

File type: ``.vti`` for :class:`pyvista.ImageData` (uniform grids), ``.vtu`` for unstructured grids
(``.vtr``, ``.vts``, ``.vtp`` for the other dataset types). A path without a VTK suffix gets the right
one appended (``fields_4.25`` -> ``fields_4.25.vti``);
``.vtu`` for any other dataset type casts it to an unstructured grid.

Cell order: the arrays are in the mesh's flat order (:meth:`~demcg.meshes.MeshBase.centers`). A mesh
with a ``to_vtk_order(values)`` method (``UniformGrid``) says how to reorder them; otherwise, when the
dataset's cell centres are not in that order (e.g. a C-ordered (x, y, z) grid and VTK's x-fastest
ImageData), the writer matches each VTK cell to its evaluation point by position; if the positions do
not match one to one, the flat order is used as is.
"""

from __future__ import annotations

import html
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import OutputError, ParameterError
from .atomic import atomic_path, atomic_write_text, mark, written_by_demcg

if TYPE_CHECKING:
    from ..fields import Fields

__all__ = ["write_fields", "write_pvd", "write_collection", "remove_replaced", "vtk_components", "EXTENSIONS"]

EXTENSIONS: dict[str, str] = {
    "ImageData": ".vti", "UniformGrid": ".vti", "UnstructuredGrid": ".vtu", "RectilinearGrid": ".vtr",
    "StructuredGrid": ".vts", "PolyData": ".vtp", "ExplicitStructuredGrid": ".vtu",
}

VTK_SYM = ((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2))
_AX = "XYZ"


def vtk_components(a: NDArray[Any], kind: str) -> tuple[NDArray[Any], list[str]]:
    """Flatten a (C,), (C, 3) or (C, 3, 3) array for VTK; returns (array, component names)."""
    if kind == "scalar":
        return a, []
    if kind == "vector":
        return np.ascontiguousarray(a), list(_AX)
    if kind == "sym":
        out = np.stack([a[:, i, j] for i, j in VTK_SYM], axis=1)
        return out, [_AX[i] + _AX[j] for i, j in VTK_SYM]
    return np.ascontiguousarray(a.reshape(a.shape[0], 9)), [_AX[i] + _AX[j] for i in range(3) for j in range(3)]


def _order(ds: Any, centers: NDArray[np.float64], use_points: bool) -> NDArray[np.int64] | None:
    """Index of the evaluation point of each VTK cell (None: flat order is the VTK order)."""
    pts = np.asarray(ds.points if use_points else ds.cell_centers().points, dtype=np.float64)
    if pts.shape != centers.shape:
        return None
    scale = float(np.max(np.ptp(np.vstack([pts, centers]), axis=0))) if len(pts) else 0.0
    tol = 1e-6 * max(scale, 1e-300)
    if np.allclose(pts, centers, rtol=0.0, atol=tol):
        return None
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(centers).query(pts)
    if np.all(dist <= tol) and np.unique(idx).size == idx.size:
        return np.asarray(idx, dtype=np.int64)
    return None


def _field_data(ds: Any, attrs: dict[str, Any]) -> None:
    for key, val in attrs.items():
        if isinstance(val, bool):
            ds.field_data[key] = np.array([int(val)])
        elif isinstance(val, int | float | np.integer | np.floating):
            ds.field_data[key] = np.array([val])
        elif isinstance(val, list | tuple):
            if all(isinstance(x, int | float) and not isinstance(x, bool) for x in val) and val:
                ds.field_data[key] = np.asarray(val, dtype=np.float64)
            else:
                ds.field_data[key] = np.array([",".join(str(x) for x in val)])
        else:
            ds.field_data[key] = np.array([str(val)])


def _target(path: Path, ds: Any) -> tuple[Path, Any]:
    kind = type(ds).__name__
    ext = EXTENSIONS.get(kind)
    if ext is None:
        raise ParameterError(f"cannot write a {kind} dataset as VTK XML")
    suffix = path.suffix.lower()
    if suffix not in set(EXTENSIONS.values()):  # no (or a non-VTK) suffix, e.g. fields_4.25: append
        return path.with_name(path.name + ext), ds
    if suffix == ext:
        return path, ds
    if suffix == ".vtu":
        return path, ds.cast_to_unstructured_grid()
    raise ParameterError(f"{path}: a {kind} mesh is written as {ext} (or .vtu), not {suffix}")


def write_fields(fields: Fields, path: str | Path) -> Path:
    """Write ``fields`` on its mesh's pyvista dataset to ``path`` (atomically); returns the path written."""
    from ..fields.vocab import FIELD_KIND, unit_label

    mesh = fields.mesh
    ds = mesh.to_pyvista().copy(deep=True)
    n = mesh.n_cells
    if ds.n_cells == n:
        use_points = False
    elif ds.n_points == n:
        use_points = True
    else:
        raise ParameterError(f"the mesh's dataset has {ds.n_cells} cells and {ds.n_points} points, "
                             f"but the fields have {n} values")
    target, ds = _target(Path(path), ds)
    to_vtk_order = getattr(mesh, "to_vtk_order", None)
    if callable(to_vtk_order) and not use_points:  # the mesh knows its VTK cell order (UniformGrid)
        order: NDArray[np.int64] | None = np.asarray(to_vtk_order(np.arange(n)), dtype=np.int64)
    else:
        order = _order(ds, np.asarray(mesh.centers(), dtype=np.float64), use_points)
    data = ds.point_data if use_points else ds.cell_data
    vtk_data = ds.GetPointData() if use_points else ds.GetCellData()
    for name in fields.output_names():
        base = name[:-3] if name.endswith("_se") else name
        a = np.asarray(fields[name])
        if a.dtype == bool:
            a = a.astype(np.uint8)
        if order is not None:
            a = a[order]
        flat, comps = vtk_components(a, FIELD_KIND[base])
        data[name] = flat
        arr = vtk_data.GetArray(name)
        for k, c in enumerate(comps):
            arr.SetComponentName(k, c)
    if not use_points:
        cv = np.asarray(mesh.cell_volume(), dtype=np.float64)
        data["cell_volume"] = cv if order is None else cv[order]
    _field_data(ds, fields.attrs)
    for name in [*fields.output_names(), *([] if use_points else ["cell_volume"])]:  # a units entry per array
        unit = unit_label((0, 3, 0), fields.unit_system) if name == "cell_volume" else fields.unit(name)
        ds.field_data[f"units_{name}"] = np.array([unit])
    with atomic_path(target) as tmp:
        save_xml(ds, tmp, target)
    return target


def save_xml(ds: Any, tmp: Path, target: Path) -> None:
    """Write ``ds`` as VTK XML (binary, zlib) to ``tmp``; raise :class:`OutputError` when VTK reports failure.

    VTK's XML writers report a failed write (a full disk, say) through their return value and error code and
    print to VTK's log instead of raising; both are checked here, and the log is kept quiet during the write,
    so that :func:`~demcg.writers.atomic.atomic_path` never renames a partial file into place.
    """
    from vtkmodules import vtkIOXML
    from vtkmodules.vtkCommonCore import vtkObject
    from vtkmodules.vtkCommonMisc import vtkErrorCode

    writers = {".vti": vtkIOXML.vtkXMLImageDataWriter, ".vtu": vtkIOXML.vtkXMLUnstructuredGridWriter,
               ".vtr": vtkIOXML.vtkXMLRectilinearGridWriter, ".vts": vtkIOXML.vtkXMLStructuredGridWriter,
               ".vtp": vtkIOXML.vtkXMLPolyDataWriter}
    writer = writers[target.suffix.lower()]()
    writer.SetFileName(str(tmp))
    writer.SetInputData(ds)
    writer.SetDataModeToBinary()
    writer.SetCompressorTypeToZLib()
    shown = vtkObject.GetGlobalWarningDisplay()
    vtkObject.GlobalWarningDisplayOff()
    try:
        ok = writer.Write()
        code = writer.GetErrorCode()
    finally:
        vtkObject.SetGlobalWarningDisplay(shown)
    if ok != 1 or code != 0:
        why = vtkErrorCode.GetStringFromErrorCode(code) if code else "the VTK writer failed"
        why = {"OutOfDiskSpaceError": "no space left on device"}.get(why, why[:1].lower() + why[1:])
        kept = "the existing file is unchanged" if target.exists() else "nothing was written"
        raise OutputError(target, f"cannot be written: {why} ({kept})")


def write_pvd(paths: Sequence[str | Path], times: Sequence[float], out: str | Path) -> Path:
    """Write a ParaView ``.pvd`` collection of ``paths`` at ``times`` [s] (file names relative to ``out``)."""
    if len(paths) != len(times):
        raise ParameterError(f"{len(paths)} files but {len(times)} times")
    out = Path(out)
    base = out.parent.resolve()
    rows = []
    for p, t in zip(paths, times, strict=True):
        rel = os.path.relpath(Path(p).resolve(), base)
        rows.append(f'    <DataSet timestep="{float(t)!r}" group="" part="0" '
                    f'file="{html.escape(Path(rel).as_posix(), quote=True)}"/>')
    text = ('<?xml version="1.0"?>\n'
            f"<!-- {mark()} -->\n"
            '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
            "  <Collection>\n" + "\n".join(rows) + ("\n" if rows else "") + "  </Collection>\n</VTKFile>\n")
    return atomic_write_text(out, text)


def remove_replaced(folder: str | Path, keep: Iterable[str | Path], stem: str) -> list[Path]:
    """Delete demcg's earlier outputs ``stem*`` (VTK files and ``.pvd``) in ``folder`` that are not in ``keep``.

    A series written into a folder replaces the earlier run's whole set: per-time files of another grid,
    kernel or time selection would otherwise stay beside the new ones and a ParaView user would mix them.
    Only files that carry demcg's mark are removed; nothing else in the folder is touched.
    """
    kept = {Path(k).resolve() for k in keep}
    removed = []
    for p in sorted(Path(folder).glob(f"{stem}*")):
        if p.suffix.lower() not in (*EXTENSIONS.values(), ".vtk", ".pvd") or not p.is_file():
            continue
        if p.resolve() in kept or not written_by_demcg(p):
            continue
        try:
            p.unlink()
        except OSError as exc:
            raise OutputError(p, f"an output of an earlier run could not be removed: {exc.strerror}") from exc
        removed.append(p)
    return removed


def write_collection(paths: Sequence[str | Path], times: Sequence[float], out: str | Path, stem: str,
                     keep: Sequence[str | Path] = ()) -> tuple[Path, list[Path]]:
    """:func:`write_pvd`, then :func:`remove_replaced` (the files ``stem*`` of an earlier run in ``out``'s folder
    that are neither in the collection nor in ``keep``).

    Returns the ``.pvd`` written and the files removed. The new files are all written before this is called,
    and the ``.pvd`` is replaced before the old files go, so the folder always holds one complete set.
    """
    pvd = write_pvd(paths, times, out)
    return pvd, remove_replaced(Path(out).parent, [*paths, pvd, *keep], stem)
