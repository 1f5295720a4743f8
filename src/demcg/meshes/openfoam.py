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
from ..readers.openfoam.lists import exists
from ..readers.openfoam.mesh import PolyMesh
from .vtk import _POLYHEDRON, Mesh, _binsum

FloatArray = NDArray[np.float64]

__all__ = ["OpenFOAMMesh", "read_with_openfoam_reader"]


class OpenFOAMMesh(Mesh):
    """An OpenFOAM case's own ``constant/polyMesh`` as the evaluation mesh; cell i is OpenFOAM's cell i.

    Parameters
    ----------
    case:
        The case directory (containing ``constant/polyMesh``), its ``.foam`` file, or the polyMesh
        directory itself (ascii or binary files, gzipped or not; read by
        :class:`demcg.readers.openfoam.mesh.PolyMesh`, kept as :attr:`polymesh`).

    Notes
    -----
    * Every cell becomes a VTK polyhedron with outward-oriented faces (owner faces as stored, neighbour
      faces reversed), in OpenFOAM's cell order, so the fields line up with the CFD fields cell by cell.
    * ``centers()`` and ``cell_volume()`` are computed as OpenFOAM v1912 does (face-centre triangle and
      cell pyramid decomposition, :class:`~demcg.readers.openfoam.mesh.PolyMesh`), i.e. they equal
      OpenFOAM's ``C`` and ``V``.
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
        poly = case if exists(case / "faces") and exists(case / "owner") else case / "constant" / "polyMesh"
        if not poly.is_dir():
            raise InputError(case, "no constant/polyMesh directory")
        self.case = case
        self.poly_mesh = poly
        pm = PolyMesh(poly)  # checks face labels, face sizes and the owner / neighbour lengths
        self.polymesh = pm
        self.points = np.ascontiguousarray(pm.points)
        self.face_ptr, self.face_pts = pm.face_offsets, pm.face_points
        self.owner, self.neighbour = pm.owner, pm.neighbour
        self.boundary: list[dict[str, Any]] = [{"name": b.name, "type": b.type, "nFaces": b.size, "startFace": b.start}
                         for b in pm.boundary]
        nf = pm.n_faces
        n_cells = pm.n_cells
        if n_cells <= 0:
            raise InputError(poly / "owner", "no cells")
        owner, neigh = self.owner, self.neighbour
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

        centres, volume = pm.cell_centres, pm.cell_volumes  # OpenFOAM's C and V (v1912 formulas)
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
        _, area = self.polymesh.face_centres_areas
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
