"""Exact point location on unstructured meshes: :class:`CellLocator` and :func:`locate_points` (numba)."""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .cells import _bin_of, _build_bins, _cell_bboxes, _in_bbox, _in_cell
from .clip import clip_segments

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["CellLocator", "locate_points"]


class CellLocator:
    """Exact point location and segment clipping on a mesh given by triangulated cell boundaries.

    Parameters
    ----------
    points:
        (P, 3) mesh points [m].
    tri:
        (T, 3) triangles as sorted point ids (from :func:`triangulate_faces`).
    cell_tri_ptr, cell_tri:
        CSR list of the triangles bounding each cell.
    """

    def __init__(self, points: FloatArray, tri: IntArray, cell_tri_ptr: IntArray, cell_tri: IntArray) -> None:
        self.points = np.ascontiguousarray(points, np.float64)
        self.tri = np.ascontiguousarray(tri, np.int64)
        self.cell_tri_ptr = np.ascontiguousarray(cell_tri_ptr, np.int64)
        self.cell_tri = np.ascontiguousarray(cell_tri, np.int64)
        self.n_cells = int(self.cell_tri_ptr.shape[0] - 1)
        bb = _cell_bboxes(self.points, self.tri, self.cell_tri_ptr, self.cell_tri)
        self.bboxes = bb
        lo = bb[:, 0].min(axis=0)
        hi = bb[:, 1].max(axis=0)
        ext = np.maximum(hi - lo, 1e-300)
        size = np.median(bb[:, 1] - bb[:, 0], axis=0)
        size = np.where(size > 0, size, ext)
        nbin = np.clip(np.ceil(ext / size), 1, 512).astype(np.int64)
        # keep the bin count bounded (about 4 bins per cell at most)
        while int(np.prod(nbin)) > 4 * self.n_cells + 64:
            nbin = np.maximum(nbin // 2, 1)
        self.origin = lo
        self.h = ext / nbin
        self.nbin = nbin
        self.bin_ptr, self.bin_cells = _build_bins(bb, self.origin, self.h, self.nbin)
        self._centre_tree: cKDTree | None = None

    def locate(self, q: FloatArray) -> IntArray:
        """(M,) index of the cell containing each point of ``q`` (M, 3), -1 outside the mesh."""
        q = np.ascontiguousarray(q, np.float64).reshape(-1, 3)
        return locate_points(q, self.points, self.tri, self.cell_tri_ptr, self.cell_tri, self.bboxes,
                             self.origin, self.h, self.nbin, self.bin_ptr, self.bin_cells)

    def clip(self, a: FloatArray, b: FloatArray) -> tuple[IntArray, IntArray, FloatArray]:
        """Split segments ``a -> b`` among the cells they cross.

        Returns ``(segment, cell, fraction)``: for each piece the segment index, the cell and the
        fraction of the segment's length inside that cell (pieces outside the mesh are dropped; a
        segment fully inside the mesh has fractions summing to 1). Zero-length segments give one piece
        at their point.
        """
        a = np.ascontiguousarray(a, np.float64).reshape(-1, 3)
        b = np.ascontiguousarray(b, np.float64).reshape(-1, 3)
        return clip_segments(a, b, self.points, self.tri, self.cell_tri_ptr, self.cell_tri, self.bboxes,
                             self.origin, self.h, self.nbin, self.bin_ptr, self.bin_cells)

@nb.njit(cache=True)
def locate_points(q: FloatArray, points: FloatArray, tri: IntArray, cell_tri_ptr: IntArray, cell_tri: IntArray,
                  bb: FloatArray, origin: FloatArray, h: FloatArray, nbin: IntArray, bin_ptr: IntArray,
                  bin_cells: IntArray) -> IntArray:
    """Cell containing each point (-1 if none); the lowest-index cell if a mesh overlaps itself."""
    m = q.shape[0]
    out = np.full(m, -1, np.int64)
    for p in range(m):
        qp = q[p]
        b = _bin_of(qp, origin, h, nbin)
        if b < 0:
            continue
        best = -1
        for k in range(bin_ptr[b], bin_ptr[b + 1]):
            c = bin_cells[k]
            if best >= 0 and c > best:
                continue
            if _in_bbox(bb, c, qp) and _in_cell(points, tri, cell_tri_ptr, cell_tri, c, qp):
                best = c
        out[p] = best
    return out
