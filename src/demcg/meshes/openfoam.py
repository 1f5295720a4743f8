"""An OpenFOAM case's own ``constant/polyMesh`` as the evaluation mesh (:class:`OpenFOAMMesh`).

Every cell becomes a VTK polyhedron in OpenFOAM's cell order, so the coarse-grained fields line up with the
CFD fields cell by cell; the deposit itself is :class:`~demcg.meshes.vtk.Mesh`'s.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pyvista as pv
from numpy.typing import NDArray

from ..engine.unstructured import CellLocator, triangulate_faces
from ..errors import InputError
from .vtk import _POLYHEDRON, Mesh, _binsum

FloatArray = NDArray[np.float64]

__all__ = ["OpenFOAMMesh", "read_with_openfoam_reader"]


def _read_foam_list(path: Path) -> Any:
    from foamlib import FoamFile

    if not path.exists() and path.with_name(path.name + ".gz").exists():
        path = path.with_name(path.name + ".gz")
    if not path.exists():
        raise InputError(path, "missing polyMesh file")
    try:
        return FoamFile(path)[None]
    except Exception as exc:
        raise InputError(path, f"cannot parse OpenFOAM file: {exc}") from exc


def _parse_boundary(path: Path) -> list[dict[str, Any]]:
    from foamlib import FoamFile

    if not path.exists():
        raise InputError(path, "missing polyMesh file")
    try:
        raw = FoamFile(path)[None]
    except Exception as exc:
        raise InputError(path, f"cannot parse OpenFOAM boundary file: {exc}") from exc
    out: list[dict[str, Any]] = []
    entries: Any = raw
    if isinstance(entries, dict):
        items = list(entries.items())
    elif isinstance(entries, (list, tuple)) and entries and isinstance(entries[0], tuple):
        items = [tuple(x) for x in entries]
    elif isinstance(entries, (list, tuple)):
        items = list(zip(entries[::2], entries[1::2], strict=False))
    else:
        raise InputError(path, "unexpected boundary file layout")
    for name, d in items:
        out.append({"name": str(name), "type": str(d.get("type", "")), "nFaces": int(d.get("nFaces", 0)),
                    "startFace": int(d.get("startFace", 0))})
    return out


class OpenFOAMMesh(Mesh):
    """An OpenFOAM case's own ``constant/polyMesh`` as the evaluation mesh; cell i is OpenFOAM's cell i.

    Parameters
    ----------
    case:
        The case directory (containing ``constant/polyMesh``), its ``.foam`` file, or the polyMesh
        directory itself (ascii, binary or gzipped files, read with foamlib).

    Notes
    -----
    * Every cell becomes a VTK polyhedron with outward-oriented faces (owner faces as stored, neighbour
      faces reversed), in OpenFOAM's cell order, so the fields line up with the CFD fields cell by cell.
    * ``centers()`` and ``cell_volume()`` are computed as OpenFOAM does (face-centre triangle and cell
      pyramid decomposition), i.e. they equal OpenFOAM's ``C`` and ``V``.
    * ``empty`` patches (2-D, one-cell-thick cases): the cells keep their thickness, so every field is
      per unit volume (e.g. rho in kg/m^3 with the particles' mass spread over the thickness);
      :attr:`empty_axis` and :attr:`thickness` record it.
    * ``cyclic`` patches are listed in :attr:`cyclic_patches`; periodic wrapping itself follows the
      snapshot's ``periodic`` and ``bounds`` (which the OpenFOAM reader derives from the same patches).
    """

    def __init__(self, case: str | Path) -> None:
        case = Path(case)
        if case.is_file() and case.suffix == ".foam":
            case = case.parent
        poly = case if (case / "faces").exists() and (case / "owner").exists() else case / "constant" / "polyMesh"
        if not poly.is_dir():
            raise InputError(case, "no constant/polyMesh directory")
        self.case = case
        self.poly_mesh = poly
        points = np.ascontiguousarray(np.asarray(_read_foam_list(poly / "points"), np.float64).reshape(-1, 3))
        faces_raw = _read_foam_list(poly / "faces")
        owner = np.asarray(_read_foam_list(poly / "owner"), np.int64).reshape(-1)
        neigh = np.asarray(_read_foam_list(poly / "neighbour"), np.int64).reshape(-1)
        self.boundary = _parse_boundary(poly / "boundary")
        if isinstance(faces_raw, np.ndarray) and faces_raw.ndim == 2:
            face_len = np.full(faces_raw.shape[0], faces_raw.shape[1], np.int64)
            face_pts = faces_raw.astype(np.int64).reshape(-1)
        else:
            flist = [np.asarray(f, np.int64) for f in faces_raw]
            face_len = np.array([f.size for f in flist], np.int64)
            face_pts = np.concatenate(flist) if flist else np.zeros(0, np.int64)
        nf = face_len.size
        if owner.size != nf:
            raise InputError(poly / "owner", f"has {owner.size} entries but there are {nf} faces")
        if neigh.size > nf:
            raise InputError(poly / "neighbour", f"has {neigh.size} entries, more than the {nf} faces")
        if face_pts.size and (face_pts.min() < 0 or face_pts.max() >= points.shape[0]):
            raise InputError(poly / "faces", "a face names a point outside the points list")
        n_cells = int(max(owner.max(initial=-1), neigh.max(initial=-1)) + 1)
        if n_cells <= 0:
            raise InputError(poly / "owner", "no cells")
        face_ptr = np.concatenate([[0], np.cumsum(face_len)]).astype(np.int64)
        self.points = points
        self.face_ptr, self.face_pts = face_ptr, face_pts
        self.owner, self.neighbour = owner, neigh
        self.n_internal_faces = int(neigh.size)
        self.cyclic_patches = tuple(b["name"] for b in self.boundary if b["type"] == "cyclic")
        self.empty_patches = tuple(b["name"] for b in self.boundary if b["type"] == "empty")

        # cell -> faces (owner side as stored, neighbour side reversed)
        f_all = np.arange(nf, dtype=np.int64)
        fcell = np.concatenate([owner, neigh])
        fid = np.concatenate([f_all, f_all[: neigh.size]])
        flip = np.concatenate([np.zeros(nf, bool), np.ones(neigh.size, bool)])
        order = np.argsort(fcell, kind="stable")
        self._cell_faces_ptr = np.concatenate([[0], np.cumsum(np.bincount(fcell, minlength=n_cells))]
                                              ).astype(np.int64)
        self._cell_faces = fid[order]
        self._cell_faces_flip = flip[order]
        if np.any(np.diff(self._cell_faces_ptr) < 4):
            raise InputError(poly / "owner", "a cell has fewer than 4 faces")

        centres, volume = self._foam_geometry(n_cells)
        bad = np.flatnonzero(~(volume > 0))
        if bad.size:
            raise InputError(poly, f"cell {int(bad[0])} has a non-positive volume ({volume[bad[0]]:.3g} m^3)")
        self._centres = centres
        self._volume = volume
        self._dataset = self._build_grid(n_cells)
        self._ug = self._dataset
        self._locator = None
        self.empty_axis, self.thickness = self._empty_axis()

    # ----------------------------------------------------------------- geometry
    def _face_geometry(self) -> tuple[FloatArray, FloatArray]:
        """OpenFOAM face centres and area vectors (triangles about the face's point mean)."""
        p = self.points
        ln = np.diff(self.face_ptr)
        fidx = np.repeat(np.arange(ln.size), ln)
        pts = p[self.face_pts]
        nxt_local = np.arange(self.face_pts.size) + 1
        last = self.face_ptr[1:] - 1
        nxt_local[last] = self.face_ptr[:-1]
        pn = p[self.face_pts[nxt_local]]
        c0 = np.zeros((ln.size, 3))
        np.add.at(c0, fidx, pts)
        c0 /= ln[:, None]
        a = 0.5 * np.cross(pts - c0[fidx], pn - c0[fidx])
        ctr = (c0[fidx] + pts + pn) / 3.0
        area = np.zeros((ln.size, 3))
        np.add.at(area, fidx, a)
        nhat = area / np.maximum(np.linalg.norm(area, axis=1, keepdims=True), 1e-300)
        wa = np.einsum("ij,ij->i", a, nhat[fidx])
        sw = _binsum(fidx, wa, ln.size)
        fc = np.stack([_binsum(fidx, wa * ctr[:, k], ln.size) for k in range(3)], 1)
        fc /= np.where(np.abs(sw) > 0, sw, 1.0)[:, None]
        return fc, area

    def _foam_geometry(self, n_cells: int) -> tuple[FloatArray, FloatArray]:
        fc, area = self._face_geometry()
        cptr = self._cell_faces_ptr
        cf = self._cell_faces
        sign = np.where(self._cell_faces_flip, -1.0, 1.0)
        ccell = np.repeat(np.arange(n_cells), np.diff(cptr))
        nface = np.diff(cptr).astype(np.float64)
        cest = np.stack([_binsum(ccell, fc[cf, k], n_cells) for k in range(3)], 1)
        cest /= nface[:, None]
        pyr_v = np.einsum("ij,ij->i", sign[:, None] * area[cf], fc[cf] - cest[ccell]) / 3.0
        pyr_c = 0.75 * fc[cf] + 0.25 * cest[ccell]
        vol = _binsum(ccell, pyr_v, n_cells)
        ctr = np.stack([_binsum(ccell, pyr_v * pyr_c[:, k], n_cells) for k in range(3)], 1)
        ctr /= np.where(np.abs(vol) > 0, vol, 1.0)[:, None]
        return ctr, vol

    def _build_grid(self, n_cells: int) -> pv.UnstructuredGrid:
        ln = np.diff(self.face_ptr)
        stream: list[int] = []
        offsets = []
        for c in range(n_cells):
            fs = self._cell_faces[self._cell_faces_ptr[c]:self._cell_faces_ptr[c + 1]]
            fl = self._cell_faces_flip[self._cell_faces_ptr[c]:self._cell_faces_ptr[c + 1]]
            item: list[int] = [len(fs)]
            for f, flp in zip(fs, fl, strict=True):
                ids = self.face_pts[self.face_ptr[f]:self.face_ptr[f + 1]]
                item.append(int(ln[f]))
                item.extend((ids[::-1] if flp else ids).tolist())
            offsets.append(len(stream))
            stream.append(len(item))
            stream.extend(item)
        cells = np.asarray(stream, np.int64)
        types = np.full(n_cells, _POLYHEDRON, np.uint8)
        return pv.UnstructuredGrid(cells, types, self.points.copy())

    def _build_locator(self) -> CellLocator:
        tri, tri_ptr = triangulate_faces(self.face_ptr, self.face_pts)
        ntri = np.diff(tri_ptr)
        cf = self._cell_faces
        counts = ntri[cf]
        starts = np.repeat(tri_ptr[cf], counts)
        within = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
        cell_tri = (starts + within).astype(np.int64)
        ccell = np.repeat(np.arange(self.n_cells), np.diff(self._cell_faces_ptr))
        per_cell = _binsum(ccell, counts, self.n_cells).astype(np.int64)
        cell_tri_ptr = np.concatenate([[0], np.cumsum(per_cell)]).astype(np.int64)
        return CellLocator(self.points, tri, cell_tri_ptr, cell_tri)

    def _empty_axis(self) -> tuple[int | None, float | None]:
        empty = [b for b in self.boundary if b["type"] == "empty" and b["nFaces"] > 0]
        if not empty:
            return None, None
        fc, area = self._face_geometry()
        faces = np.concatenate([np.arange(b["startFace"], b["startFace"] + b["nFaces"]) for b in empty])
        ax = int(np.argmax(np.abs(area[faces]).sum(axis=0)))
        thick = float(self.points[:, ax].max() - self.points[:, ax].min())
        return ax, thick

    def vtk_cell_centres(self) -> FloatArray:
        """(C, 3) vertex mean of each cell's points computed from the polyMesh faces [m] (VTK's centre)."""
        out = np.empty((self.n_cells, 3))
        for c in range(self.n_cells):
            fs = self._cell_faces[self._cell_faces_ptr[c]:self._cell_faces_ptr[c + 1]]
            ids = np.unique(np.concatenate([self.face_pts[self.face_ptr[f]:self.face_ptr[f + 1]] for f in fs]))
            out[c] = self.points[ids].mean(axis=0)
        return out


def read_with_openfoam_reader(case: str | Path) -> pv.UnstructuredGrid:
    """The internal mesh of ``case`` as read by pyvista's OpenFOAMReader (no polyhedron decomposition).

    The case is not touched: a temporary directory mirrors its ``constant`` and ``system`` folders by
    symlinks and holds the empty ``case.foam`` file the reader needs.
    """
    case = Path(case).resolve()
    with tempfile.TemporaryDirectory() as tmp:
        mirror = Path(tmp)
        for name in ("constant", "system"):
            if (case / name).exists():
                os.symlink(case / name, mirror / name)
        (mirror / "0").mkdir()
        foam = mirror / "case.foam"
        foam.touch()
        reader = pv.OpenFOAMReader(str(foam))
        try:
            reader.decompose_polyhedra = False
        except AttributeError:  # VTK >= 9.4 never decomposes polyhedra
            pass
        reader.cell_to_point_creation = False
        reader.disable_all_patch_arrays()
        reader.enable_patch_array("internalMesh")
        mesh = reader.read()
        internal = mesh["internalMesh"]
        if not isinstance(internal, pv.UnstructuredGrid):
            raise InputError(case, "OpenFOAMReader returned no internal mesh")
        return internal.copy(deep=True)
