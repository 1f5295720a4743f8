"""Compiled geometry loops for unstructured meshes (numba): point location and segment clipping.

A mesh is represented by its points, a table of triangles (each face of each cell triangulated once, a
fan from the face's lowest point id, every triangle's vertices sorted by point id) and, per cell, the
list of its triangles (CSR: ``cell_tri_ptr``, ``cell_tri``). Cells sharing a face share its triangles,
so the membership test below tiles space exactly: a point lies in exactly one cell of a conforming mesh
that covers it, also on shared faces, edges and vertices, deterministically.

Membership is decided by the parity of crossings of the ray ``q + t e_x`` (t >= 0) with the cell's
triangles, with a symbolic perturbation of ``q`` (``+eps`` along x, ``(eps, eps^2)`` in (y, z))
implemented as half-open tie rules that are evaluated from the canonical (sorted) vertex order, so
that two cells sharing a triangle or an edge see bit-identical numbers. Parity of crossings equals the
winding number modulo 2, so non-convex cells and non-convex (or non-planar) faces are handled.

Candidate cells come from a uniform bin grid over the cells' bounding boxes.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING, Any

import numba as nb
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ..errors import ParameterError
from . import kfuncs as kf
from .sums import SUM_NAMES, Sums

if TYPE_CHECKING:
    from ..snapshot import Snapshot

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = [
    "CellLocator",
    "triangulate_faces",
    "locate_points",
    "clip_segments",
    "split_periodic",
    "wrap_points",
    "deposit_heaviside",
    "deposit_smooth",
    "CONTACT_MODES",
]


# --------------------------------------------------------------------------------------------- build
def triangulate_faces(face_ptr: IntArray, face_pts: IntArray) -> tuple[IntArray, IntArray]:
    """Fan-triangulate polygons from their lowest point id.

    Parameters
    ----------
    face_ptr, face_pts:
        CSR polygons: the points of face ``f`` are ``face_pts[face_ptr[f]:face_ptr[f+1]]`` (cyclic order).

    Returns
    -------
    tri:
        (T, 3) point ids, each row sorted ascending.
    tri_ptr, (F+1,):
        triangles of face ``f`` are ``tri_ptr[f]:tri_ptr[f+1]``.
    """
    return _triangulate(np.ascontiguousarray(face_ptr, np.int64), np.ascontiguousarray(face_pts, np.int64))


@nb.njit(cache=True)
def _triangulate(face_ptr: IntArray, face_pts: IntArray) -> tuple[IntArray, IntArray]:
    nf = face_ptr.shape[0] - 1
    tri_ptr = np.zeros(nf + 1, np.int64)
    for f in range(nf):
        n = face_ptr[f + 1] - face_ptr[f]
        tri_ptr[f + 1] = tri_ptr[f] + max(n - 2, 0)
    tri = np.empty((tri_ptr[nf], 3), np.int64)
    for f in range(nf):
        s = face_ptr[f]
        n = face_ptr[f + 1] - s
        if n < 3:
            continue
        k0 = 0
        for k in range(1, n):
            if face_pts[s + k] < face_pts[s + k0]:
                k0 = k
        t = tri_ptr[f]
        for m in range(1, n - 1):
            a = face_pts[s + k0]
            b = face_pts[s + (k0 + m) % n]
            c = face_pts[s + (k0 + m + 1) % n]
            # sort (a, b, c)
            if a > b:
                a, b = b, a
            if b > c:
                b, c = c, b
            if a > b:
                a, b = b, a
            tri[t, 0] = a
            tri[t, 1] = b
            tri[t, 2] = c
            t += 1
    return tri, tri_ptr


@nb.njit(cache=True)
def _cell_bboxes(points: FloatArray, tri: IntArray, cell_tri_ptr: IntArray, cell_tri: IntArray) -> FloatArray:
    nc = cell_tri_ptr.shape[0] - 1
    bb = np.empty((nc, 2, 3))
    for c in range(nc):
        for d in range(3):
            bb[c, 0, d] = np.inf
            bb[c, 1, d] = -np.inf
        for k in range(cell_tri_ptr[c], cell_tri_ptr[c + 1]):
            t = cell_tri[k]
            for v in range(3):
                p = tri[t, v]
                for d in range(3):
                    x = points[p, d]
                    if x < bb[c, 0, d]:
                        bb[c, 0, d] = x
                    if x > bb[c, 1, d]:
                        bb[c, 1, d] = x
    return bb


@nb.njit(cache=True)
def _build_bins(bb: FloatArray, origin: FloatArray, h: FloatArray, nbin: IntArray) -> tuple[IntArray, IntArray]:
    nc = bb.shape[0]
    ntot = nbin[0] * nbin[1] * nbin[2]
    count = np.zeros(ntot + 1, np.int64)
    lo = np.empty(3, np.int64)
    hi = np.empty(3, np.int64)
    for sweep in range(2):
        if sweep == 1:
            for b in range(ntot):
                count[b + 1] += count[b]
            fill = count[:-1].copy()
            out = np.empty(count[ntot], np.int64)
        for c in range(nc):
            for d in range(3):
                lo[d] = min(max(int(np.floor((bb[c, 0, d] - origin[d]) / h[d])), 0), nbin[d] - 1)
                hi[d] = min(max(int(np.floor((bb[c, 1, d] - origin[d]) / h[d])), 0), nbin[d] - 1)
            for i in range(lo[0], hi[0] + 1):
                for j in range(lo[1], hi[1] + 1):
                    for k in range(lo[2], hi[2] + 1):
                        b = (i * nbin[1] + j) * nbin[2] + k
                        if sweep == 0:
                            count[b + 1] += 1
                        else:
                            out[fill[b]] = c
                            fill[b] += 1
    return count, out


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


# --------------------------------------------------------------------------------------------- tests
@nb.njit(cache=True, inline="always")
def _edge_inside(pu: FloatArray, pv: FloatArray, qy: float, qz: float, direction: float) -> bool:
    """Half-open test of q against the directed edge of a CCW projected triangle (canonical u < v)."""
    d1 = pv[1] - pu[1]
    d2 = pv[2] - pu[2]
    e = d1 * (qz - pu[2]) - d2 * (qy - pu[1])
    val = direction * e
    if val > 0.0:
        return True
    if val < 0.0:
        return False
    # on the edge line: symbolic perturbation q + eps (1, delta) in (y, z)
    tb = -d2 if d2 != 0.0 else d1
    return direction * tb > 0.0


@nb.njit(cache=True)
def _ray_crosses(points: FloatArray, t0: int, t1: int, t2: int, q: FloatArray) -> bool:
    A = points[t0]
    B = points[t1]
    C = points[t2]
    # x-component of the normal (B - A) x (C - A) = projected doubled area in (y, z)
    by = B[1] - A[1]
    bz = B[2] - A[2]
    cy = C[1] - A[1]
    cz = C[2] - A[2]
    nx = by * cz - bz * cy
    if nx == 0.0:
        return False
    s = 1.0 if nx > 0.0 else -1.0
    # CCW traversal for nx > 0 is 0->1->2->0: canonical edges (0,1): +, (1,2): +, (0,2): -
    if not _edge_inside(A, B, q[1], q[2], s):
        return False
    if not _edge_inside(B, C, q[1], q[2], s):
        return False
    if not _edge_inside(A, C, q[1], q[2], -s):
        return False
    # is the crossing at t >= 0 ?  t = -((q - A) . n) / nx
    bx = B[0] - A[0]
    cx = C[0] - A[0]
    ny = bz * cx - bx * cz
    nz = bx * cy - by * cx
    dot = (q[0] - A[0]) * nx + (q[1] - A[1]) * ny + (q[2] - A[2]) * nz
    # strict: q is perturbed by +eps along x, so faces at the lower bounds count as inside
    return dot * s < 0.0


@nb.njit(cache=True)
def _in_cell(points: FloatArray, tri: IntArray, cell_tri_ptr: IntArray, cell_tri: IntArray, c: int,
             q: FloatArray) -> bool:
    n = 0
    for k in range(cell_tri_ptr[c], cell_tri_ptr[c + 1]):
        t = cell_tri[k]
        if _ray_crosses(points, tri[t, 0], tri[t, 1], tri[t, 2], q):
            n += 1
    return (n & 1) == 1


@nb.njit(cache=True, inline="always")
def _bin_of(q: FloatArray, origin: FloatArray, h: FloatArray, nbin: IntArray) -> int:
    b = 0
    for d in range(3):
        i = int(np.floor((q[d] - origin[d]) / h[d]))
        if i < 0 or i >= nbin[d]:
            # points exactly on the upper bound belong to the last bin
            if i == nbin[d] and q[d] <= origin[d] + h[d] * nbin[d]:
                i = nbin[d] - 1
            else:
                return -1
        b = b * nbin[d] + i
    return b


@nb.njit(cache=True, inline="always")
def _in_bbox(bb: FloatArray, c: int, q: FloatArray) -> bool:
    for d in range(3):
        if q[d] < bb[c, 0, d] or q[d] > bb[c, 1, d]:
            return False
    return True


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


@nb.njit(cache=True)
def _seg_tri_param(points: FloatArray, t0: int, t1: int, t2: int, a: FloatArray, d: FloatArray) -> float:
    """Parameter s in (0, 1) where a + s d meets the triangle (inclusive, tolerant), else -1."""
    A = points[t0]
    e1x = points[t1, 0] - A[0]
    e1y = points[t1, 1] - A[1]
    e1z = points[t1, 2] - A[2]
    e2x = points[t2, 0] - A[0]
    e2y = points[t2, 1] - A[1]
    e2z = points[t2, 2] - A[2]
    px = d[1] * e2z - d[2] * e2y
    py = d[2] * e2x - d[0] * e2z
    pz = d[0] * e2y - d[1] * e2x
    det = e1x * px + e1y * py + e1z * pz
    scale = (abs(e1x) + abs(e1y) + abs(e1z)) * (abs(e2x) + abs(e2y) + abs(e2z)) * (
        abs(d[0]) + abs(d[1]) + abs(d[2]))
    if abs(det) <= 1e-14 * scale:
        return -1.0
    inv = 1.0 / det
    tx = a[0] - A[0]
    ty = a[1] - A[1]
    tz = a[2] - A[2]
    u = (tx * px + ty * py + tz * pz) * inv
    tol = 1e-9
    if u < -tol or u > 1.0 + tol:
        return -1.0
    qx = ty * e1z - tz * e1y
    qy = tz * e1x - tx * e1z
    qz = tx * e1y - ty * e1x
    v = (d[0] * qx + d[1] * qy + d[2] * qz) * inv
    if v < -tol or u + v > 1.0 + tol:
        return -1.0
    s = (e2x * qx + e2y * qy + e2z * qz) * inv
    if s <= 0.0 or s >= 1.0:
        return -1.0
    return s


@nb.njit(cache=True)
def clip_segments(a: FloatArray, b: FloatArray, points: FloatArray, tri: IntArray, cell_tri_ptr: IntArray,
                  cell_tri: IntArray, bb: FloatArray, origin: FloatArray, h: FloatArray, nbin: IntArray,
                  bin_ptr: IntArray, bin_cells: IntArray) -> tuple[IntArray, IntArray, FloatArray]:
    """Exact split of segments among cells (see :meth:`CellLocator.clip`)."""
    m = a.shape[0]
    cap = 2 * m + 16
    o_seg = np.empty(cap, np.int64)
    o_cell = np.empty(cap, np.int64)
    o_frac = np.empty(cap)
    n_out = 0
    cand = np.empty(64, np.int64)
    svals = np.empty(256)
    d = np.empty(3)
    mid = np.empty(3)
    lo = np.empty(3, np.int64)
    hi = np.empty(3, np.int64)
    stamp = np.full(bb.shape[0], -1, np.int64)
    for g in range(m):
        for k in range(3):
            d[k] = b[g, k] - a[g, k]
        # fast path: a's cell, no crossing of its boundary, b inside it -> the whole segment
        ca = -1
        bi = _bin_of(a[g], origin, h, nbin)
        if bi >= 0:
            for k in range(bin_ptr[bi], bin_ptr[bi + 1]):
                c = bin_cells[k]
                if _in_bbox(bb, c, a[g]) and _in_cell(points, tri, cell_tri_ptr, cell_tri, c, a[g]):
                    ca = c
                    break
        if ca >= 0 and _in_bbox(bb, ca, b[g]):
            crossed = False
            for k in range(cell_tri_ptr[ca], cell_tri_ptr[ca + 1]):
                t = cell_tri[k]
                if _seg_tri_param(points, tri[t, 0], tri[t, 1], tri[t, 2], a[g], d) >= 0.0:
                    crossed = True
                    break
            if not crossed and _in_cell(points, tri, cell_tri_ptr, cell_tri, ca, b[g]):
                if n_out >= cap:
                    cap *= 2
                    o_seg = _grow_i(o_seg, cap)
                    o_cell = _grow_i(o_cell, cap)
                    o_frac = _grow_f(o_frac, cap)
                o_seg[n_out] = g
                o_cell[n_out] = ca
                o_frac[n_out] = 1.0
                n_out += 1
                continue
        # general path: candidate cells overlapping the segment's bounding box
        nc = 0
        for k in range(3):
            x0 = min(a[g, k], b[g, k])
            x1 = max(a[g, k], b[g, k])
            lo[k] = int(np.floor((x0 - origin[k]) / h[k]))
            hi[k] = int(np.floor((x1 - origin[k]) / h[k]))
            lo[k] = min(max(lo[k], 0), nbin[k] - 1)
            hi[k] = min(max(hi[k], 0), nbin[k] - 1)
        for i in range(lo[0], hi[0] + 1):
            for j in range(lo[1], hi[1] + 1):
                for kk in range(lo[2], hi[2] + 1):
                    bn = (i * nbin[1] + j) * nbin[2] + kk
                    for k in range(bin_ptr[bn], bin_ptr[bn + 1]):
                        c = bin_cells[k]
                        if stamp[c] == g:
                            continue
                        stamp[c] = g
                        # bbox overlap with the segment's bbox
                        ok = True
                        for q in range(3):
                            if max(a[g, q], b[g, q]) < bb[c, 0, q] or min(a[g, q], b[g, q]) > bb[c, 1, q]:
                                ok = False
                                break
                        if not ok:
                            continue
                        if nc >= cand.shape[0]:
                            cand = _grow_i(cand, 2 * cand.shape[0])
                        cand[nc] = c
                        nc += 1
        if nc == 0:
            continue
        ns = 0
        svals[ns] = 0.0
        ns += 1
        for ic in range(nc):
            c = cand[ic]
            for k in range(cell_tri_ptr[c], cell_tri_ptr[c + 1]):
                t = cell_tri[k]
                s = _seg_tri_param(points, tri[t, 0], tri[t, 1], tri[t, 2], a[g], d)
                if s > 0.0:
                    if ns >= svals.shape[0] - 1:
                        svals = _grow_f(svals, 2 * svals.shape[0])
                    svals[ns] = s
                    ns += 1
        svals[ns] = 1.0
        ns += 1
        sv = np.sort(svals[:ns])
        zero_len = d[0] == 0.0 and d[1] == 0.0 and d[2] == 0.0
        for k in range(ns - 1):
            ds = sv[k + 1] - sv[k]
            if ds <= 0.0 and not (zero_len and k == 0):
                continue
            sm = 0.5 * (sv[k] + sv[k + 1])
            for q in range(3):
                mid[q] = a[g, q] + sm * d[q]
            cell = -1
            for ic in range(nc):
                c = cand[ic]
                if (cell < 0 or c < cell) and _in_bbox(bb, c, mid) and _in_cell(
                        points, tri, cell_tri_ptr, cell_tri, c, mid):
                    cell = c
            if cell < 0:
                continue
            if n_out >= cap:
                cap *= 2
                o_seg = _grow_i(o_seg, cap)
                o_cell = _grow_i(o_cell, cap)
                o_frac = _grow_f(o_frac, cap)
            # merge with the previous piece of the same segment and cell
            if n_out > 0 and o_seg[n_out - 1] == g and o_cell[n_out - 1] == cell:
                o_frac[n_out - 1] += ds
            else:
                o_seg[n_out] = g
                o_cell[n_out] = cell
                o_frac[n_out] = 1.0 if zero_len else ds
                n_out += 1
    return o_seg[:n_out].copy(), o_cell[:n_out].copy(), o_frac[:n_out].copy()


@nb.njit(cache=True)
def _grow_i(x: IntArray, n: int) -> IntArray:
    y = np.empty(n, np.int64)
    y[: x.shape[0]] = x
    return y


@nb.njit(cache=True)
def _grow_f(x: FloatArray, n: int) -> FloatArray:
    y = np.empty(n)
    y[: x.shape[0]] = x
    return y


# --------------------------------------------------------------------------------------------- periodic
@nb.njit(cache=True)
def _split_periodic(a: FloatArray, b: FloatArray, lower: FloatArray, period: FloatArray,
                    periodic: NDArray[np.bool_]) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    m = a.shape[0]
    cap = m + 16
    o_seg = np.empty(cap, np.int64)
    o_a = np.empty((cap, 3))
    o_b = np.empty((cap, 3))
    o_w = np.empty(cap)
    n = 0
    svals = np.empty(64)
    for g in range(m):
        ns = 0
        svals[ns] = 0.0
        ns += 1
        for ax in range(3):
            if not periodic[ax] or period[ax] <= 0.0:
                continue
            x0 = a[g, ax]
            x1 = b[g, ax]
            dx = x1 - x0
            if dx == 0.0:
                continue
            k0 = int(np.ceil((min(x0, x1) - lower[ax]) / period[ax]))
            k1 = int(np.floor((max(x0, x1) - lower[ax]) / period[ax]))
            for kk in range(k0, k1 + 1):
                s = (lower[ax] + kk * period[ax] - x0) / dx
                if 0.0 < s < 1.0:
                    if ns >= svals.shape[0] - 1:
                        svals = _grow_f(svals, 2 * svals.shape[0])
                    svals[ns] = s
                    ns += 1
        svals[ns] = 1.0
        ns += 1
        sv = np.sort(svals[:ns])
        for k in range(ns - 1):
            ds = sv[k + 1] - sv[k]
            if ds <= 0.0 and not (ns == 2):
                continue
            if n >= cap:
                cap *= 2
                o_seg = _grow_i(o_seg, cap)
                o_w = _grow_f(o_w, cap)
                ta = np.empty((cap, 3))
                ta[:n] = o_a[:n]
                o_a = ta
                tb = np.empty((cap, 3))
                tb[:n] = o_b[:n]
                o_b = tb
            for ax in range(3):
                xa = a[g, ax] + sv[k] * (b[g, ax] - a[g, ax])
                xb = a[g, ax] + sv[k + 1] * (b[g, ax] - a[g, ax])
                shift = 0.0
                if periodic[ax] and period[ax] > 0.0:
                    xm = 0.5 * (xa + xb)
                    shift = np.floor((xm - lower[ax]) / period[ax]) * period[ax]
                o_a[n, ax] = xa - shift
                o_b[n, ax] = xb - shift
            o_seg[n] = g
            o_w[n] = ds if ns > 2 else 1.0
            n += 1
    return o_seg[:n].copy(), o_a[:n].copy(), o_b[:n].copy(), o_w[:n].copy()


def split_periodic(a: FloatArray, b: FloatArray, lower: FloatArray, period: FloatArray,
                   periodic: tuple[bool, bool, bool]) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """Split segments at the periodic faces and wrap each piece into the primary box.

    Returns ``(segment, a_piece, b_piece, weight)``: weight is the fraction of the segment's parameter
    range covered by the piece.
    """
    return _split_periodic(np.ascontiguousarray(a, np.float64).reshape(-1, 3),
                           np.ascontiguousarray(b, np.float64).reshape(-1, 3),
                           np.asarray(lower, np.float64), np.asarray(period, np.float64),
                           np.asarray(periodic, np.bool_))


def wrap_points(q: FloatArray, lower: FloatArray, period: FloatArray, periodic: tuple[bool, bool, bool]) -> FloatArray:
    """Wrap points into the primary periodic box ``[lower, lower + period)`` along periodic axes [m]."""
    out = np.array(q, dtype=np.float64, copy=True).reshape(-1, 3)
    for ax in range(3):
        if periodic[ax] and period[ax] > 0:
            x = lower[ax] + np.mod(out[:, ax] - lower[ax], period[ax])
            x[x >= lower[ax] + period[ax]] = lower[ax]  # np.mod can round up to the period
            out[:, ax] = x
    return out


# --------------------------------------------------------------------------------------------- deposit
CONTACT_MODES = ("line", "contact_point", "particles")


def _accumulate(n: int, index: IntArray, values: FloatArray) -> FloatArray:
    """Sum rows of ``values`` (M, ...) into ``n`` bins by ``index`` (entries < 0 are dropped)."""
    values = np.asarray(values, np.float64)
    trailing = values.shape[1:]
    keep = index >= 0
    idx = index[keep]
    width = int(np.prod(trailing)) if trailing else 1
    flat = values[keep].reshape(idx.shape[0], width)
    out = np.empty((n, flat.shape[1]))
    for k in range(flat.shape[1]):
        out[:, k] = np.bincount(idx, weights=flat[:, k], minlength=n)
    return out.reshape((n, *trailing))


def _particle_values(snap: Snapshot) -> dict[str, FloatArray]:
    """Per-particle quantities deposited at the particle centres (the keys are Sums names)."""
    p = snap.particles
    c = snap.contacts
    n = p.n
    z = (np.bincount(c.i, minlength=n) + np.bincount(c.j, minlength=n)).astype(np.float64)
    nrm = c.normal
    nn = np.einsum("ci,cj->cij", nrm, nrm)
    fabric = _accumulate(n, c.i, nn) + _accumulate(n, c.j, nn)
    mv = p.mass[:, None] * p.velocity
    out = {
        "mass": p.mass,
        "volume": p.volume,
        "number": np.ones(n),
        "diameter": p.diameter,
        "momentum": mv,
        "momentum_flux": np.einsum("pi,pj->pij", mv, p.velocity),
        "contact_number": z,
        "fabric": fabric,
    }
    if snap.atom_stress is not None:
        out["atom_stress"] = snap.atom_stress
    return out


def _contact_segments(snap: Snapshot) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray,
                                                FloatArray]:
    """Pair segments x_j -> x_j + b and wall segments p_w -> p_w + b_w, with their -f (x) b."""
    p = snap.particles
    c = snap.contacts
    w = snap.walls
    a_c = p.position[c.j]
    b_c = a_c + c.branch
    v_c = -np.einsum("ci,cj->cij", c.force, c.branch)
    a_w = w.point
    b_w = a_w + w.branch
    v_w = -np.einsum("ci,cj->cij", w.force, w.branch)
    return a_c, b_c, v_c, a_w, b_w, v_w


def check_contacts_mode(contacts: str) -> None:
    """Raise :class:`ParameterError` unless ``contacts`` is a known attribution."""
    if contacts not in CONTACT_MODES:
        raise ParameterError(f"contacts must be one of {', '.join(CONTACT_MODES)}, got {contacts!r}")


#: points outside every cell but within this fraction of a cell's size from it are snapped to it
SNAP_FRACTION = 0.05


def _locate_robust(loc: CellLocator, q: FloatArray) -> IntArray:
    """Locate points; points just outside the mesh are snapped to the nearest cell.

    Points on the mesh's outer boundary (outside by the half-open rule of the upper faces) and points
    slightly behind it (e.g. wall contact points, which lie on the wall or by the overlap behind it)
    go to the nearest cell (by bounding-box centre) whose bounding box, grown by ``SNAP_FRACTION`` of
    its diagonal, contains them; points farther out are dropped (-1).
    """
    cell = loc.locate(q)
    miss = np.flatnonzero(cell < 0)
    if miss.size == 0:
        return cell
    bb = loc.bboxes
    if loc._centre_tree is None:
        loc._centre_tree = cKDTree(0.5 * (bb[:, 0] + bb[:, 1]))
    k = min(8, loc.n_cells)
    _, near = loc._centre_tree.query(q[miss], k=k)
    near = np.asarray(near).reshape(miss.size, k)
    diag = np.linalg.norm(bb[:, 1] - bb[:, 0], axis=1)
    grow = (SNAP_FRACTION * diag)[near][..., None]
    qm = q[miss][:, None, :]
    ok = np.all((qm >= bb[near, 0] - grow) & (qm <= bb[near, 1] + grow), axis=2)
    has = ok.any(axis=1)
    first = np.argmax(ok, axis=1)
    cell[miss[has]] = near[has, first[has]]
    return cell


def deposit_heaviside(loc: CellLocator, volume: FloatArray, snap: Snapshot, contacts: str = "line") -> Sums:
    """Cell-binning (Heaviside) sums: each value is divided by the volume of the cell it falls in.

    Particles are assigned by their (periodically wrapped) centre, contacts per ``contacts``: ``"line"``
    splits the segment x_j -> x_i (walls: contact point -> centre) among the cells it crosses in
    proportion to the length inside each, wrapped at periodic faces; ``"contact_point"`` puts the whole
    contact in the contact point's cell; ``"particles"`` half at each particle's cell (walls: all at
    the particle). Anything outside the mesh is dropped.
    """
    check_contacts_mode(contacts)
    nc = loc.n_cells
    inv = 1.0 / np.asarray(volume, np.float64)
    lower, period, per = snap.lower, snap.period, snap.periodic
    out = Sums.zeros(nc)

    def wrap(q: FloatArray) -> FloatArray:
        return wrap_points(q, lower, period, per)

    pcell = _locate_robust(loc, wrap(snap.particles.position))
    for name, val in _particle_values(snap).items():
        getattr(out, name)[...] = _accumulate(nc, pcell, val)

    a_c, b_c, v_c, a_w, b_w, v_w = _contact_segments(snap)
    w = snap.walls
    if contacts == "line":
        for a, b, v, target in ((a_c, b_c, v_c, out.contact_stress), (a_w, b_w, v_w, out.wall_stress)):
            if a.shape[0] == 0:
                continue
            seg, pa, pb, wt = split_periodic(a, b, lower, period, per)
            piece, cell, frac = loc.clip(pa, pb)
            target += _accumulate(nc, cell, v[seg[piece]] * (wt[piece] * frac)[:, None, None])
    elif contacts == "contact_point":
        out.contact_stress += _accumulate(nc, _locate_robust(loc, wrap(snap.contacts.point)), v_c)
        out.wall_stress += _accumulate(nc, _locate_robust(loc, wrap(w.point)), v_w)
    else:
        c = snap.contacts
        out.contact_stress += _accumulate(nc, pcell[c.i], 0.5 * v_c) + _accumulate(nc, pcell[c.j], 0.5 * v_c)
        out.wall_stress += _accumulate(nc, pcell[w.i], v_w)
    out.wall_force += _accumulate(nc, _locate_robust(loc, wrap(w.point)), w.force)
    for name in SUM_NAMES:
        arr = getattr(out, name)
        arr *= inv.reshape((nc,) + (1,) * (arr.ndim - 1))
    return out


# --------------------------------------------------------------------------------------------- smooth
@nb.njit(cache=True)
def _bin_centres(centres: FloatArray, origin: FloatArray, h: FloatArray, nbin: IntArray) -> tuple[IntArray, IntArray]:
    n = centres.shape[0]
    ntot = nbin[0] * nbin[1] * nbin[2]
    ptr = np.zeros(ntot + 1, np.int64)
    which = np.empty(n, np.int64)
    for c in range(n):
        b = 0
        for d in range(3):
            i = int(np.floor((centres[c, d] - origin[d]) / h[d]))
            i = min(max(i, 0), nbin[d] - 1)
            b = b * nbin[d] + i
        which[c] = b
        ptr[b + 1] += 1
    for b in range(ntot):
        ptr[b + 1] += ptr[b]
    fill = ptr[:-1].copy()
    out = np.empty(n, np.int64)
    for c in range(n):
        out[fill[which[c]]] = c
        fill[which[c]] += 1
    return ptr, out


@nb.njit(cache=True)
def _smooth_deposit(a: FloatArray, b: FloatArray, vals: FloatArray, centres: FloatArray, origin: FloatArray,
                    h: FloatArray, nbin: IntArray, ptr: IntArray, cells: IntArray, params: FloatArray, dim: int,
                    scale: float, lines: bool, out: FloatArray) -> None:
    """out[c] += vals[m] * G(x_c - a_m) (points) or * int_0^1 G(x_c - a_m - s (b_m - a_m)) ds (lines)."""
    R = params[2]
    R2 = R * R * (1.0 + 1e-12)
    lo = np.empty(3, np.int64)
    hi = np.empty(3, np.int64)
    k = vals.shape[1]
    for m in range(a.shape[0]):
        ex = b[m, 0] - a[m, 0]
        ey = b[m, 1] - a[m, 1]
        ez = b[m, 2] - a[m, 2]
        L2 = ex * ex + ey * ey + ez * ez
        for d in range(3):
            x0 = min(a[m, d], b[m, d]) - R
            x1 = max(a[m, d], b[m, d]) + R
            lo[d] = max(int(np.floor((x0 - origin[d]) / h[d])), 0)
            hi[d] = min(int(np.floor((x1 - origin[d]) / h[d])), nbin[d] - 1)
        for i in range(lo[0], hi[0] + 1):
            for j in range(lo[1], hi[1] + 1):
                for kk in range(lo[2], hi[2] + 1):
                    bn = (i * nbin[1] + j) * nbin[2] + kk
                    for q in range(ptr[bn], ptr[bn + 1]):
                        c = cells[q]
                        dx = centres[c, 0] - a[m, 0]
                        dy = centres[c, 1] - a[m, 1]
                        dz = centres[c, 2] - a[m, 2]
                        if lines:
                            t = 0.0
                            if L2 > 0.0:
                                t = min(max((dx * ex + dy * ey + dz * ez) / L2, 0.0), 1.0)
                            qx = dx - t * ex
                            qy = dy - t * ey
                            qz = dz - t * ez
                            if qx * qx + qy * qy + qz * qz > R2:
                                continue
                            w = kf.line_weight_point(params, dx, dy, dz, ex, ey, ez, dim)
                        else:
                            r2 = dx * dx + dy * dy + dz * dz
                            if r2 > R2:
                                continue
                            w = kf.point_weight(params, r2, dim)
                        if w == 0.0:
                            continue
                        w *= scale
                        for z in range(k):
                            out[c, z] += w * vals[m, z]


def _compiled_params(kernel: Any, support: float) -> FloatArray | None:
    """The compiled parameter vector of a demcg point-mode kernel (fast path), else ``None``."""
    try:
        from ..kernels import Kernel
    except ImportError:  # pragma: no cover
        return None
    if not isinstance(kernel, Kernel) or getattr(kernel, "mode", "point") != "point":
        return None
    try:
        p = np.ascontiguousarray(kernel._params(), np.float64)
    except Exception:  # pragma: no cover - a kernel without compiled parameters
        return None
    if p.ndim != 1 or p.size < 11 or int(p[1]) != kf.MODE_POINT or not np.isclose(p[2], support):
        return None
    return p


class _Smooth:
    """Point-mode evaluation of a smooth kernel at fixed evaluation points.

    demcg's own kernels go through a compiled loop over a bin grid of the evaluation points (no pair
    arrays: memory O(C)); any other kernel object (``weight``, ``line_weight``, ``support``) through
    cKDTree pairs, in chunks.
    """

    def __init__(self, centres: FloatArray, snap: Snapshot, kernel: Any, chunk: int = 20000) -> None:
        if getattr(kernel, "mode", "point") == "cell":
            raise ParameterError(
                "cell-averaged kernels (mode='cell') need a UniformGrid; on unstructured meshes use mode='point'")
        support = float(kernel.support)
        if not np.isfinite(support) or support <= 0:
            raise ParameterError(f"kernel support must be a positive finite radius, got {support}")
        self.kernel = kernel
        self.support = support
        self.chunk = chunk
        self.snap = snap
        self.dim = 2 if snap.dim == 2 else 3
        self.axis = snap.empty_axis if self.dim == 2 else None
        self.scale = 1.0
        if self.dim == 2:
            th = snap.thickness
            if th is None or th <= 0:
                raise ParameterError("a 2-D snapshot needs a positive thickness along its empty axis")
            self.scale = 1.0 / th
        self.keep = [ax for ax in range(3) if ax != self.axis]
        self.centres = np.ascontiguousarray(self._project(np.asarray(centres, np.float64)))
        self.n = self.centres.shape[0]
        self.params = _compiled_params(kernel, support)
        if self.params is None:
            self.tree = cKDTree(self.centres)
        else:
            lo = self.centres.min(axis=0)
            ext = np.maximum(self.centres.max(axis=0) - lo, 1e-300)
            h = np.maximum(np.full(3, support), ext / 256.0)
            nbin = np.maximum(np.ceil(ext / h), 1).astype(np.int64)
            while int(np.prod(nbin)) > 8 * self.n + 64:
                h = h * 2.0
                nbin = np.maximum(np.ceil(ext / h), 1).astype(np.int64)
            self.origin, self.h, self.nbin = lo, h, nbin
            self.bin_ptr, self.bin_cells = _bin_centres(self.centres, lo, h, nbin)

    def _project(self, q: FloatArray) -> FloatArray:
        if self.axis is None:
            return q
        q = np.array(q, dtype=np.float64, copy=True)
        q[..., self.axis] = 0.0
        return q

    def _images(self, lo: FloatArray, hi: FloatArray) -> tuple[IntArray, FloatArray]:
        """Periodic image shifts of objects with bounding boxes lo..hi (M, 3) within support of a face."""
        s = self.snap
        R = self.support
        src = [np.arange(lo.shape[0])]
        shifts = [np.zeros((lo.shape[0], 3))]
        axes = [ax for ax in range(3) if s.periodic[ax] and s.period[ax] > 0 and ax != self.axis]
        for combo in itertools.product((-1, 0, 1), repeat=len(axes)):
            if not any(combo):
                continue
            mask = np.ones(lo.shape[0], bool)
            sh = np.zeros(3)
            for ax, k in zip(axes, combo, strict=True):
                if k == 1:
                    mask &= lo[:, ax] < s.lower[ax] + R
                elif k == -1:
                    mask &= hi[:, ax] > s.upper[ax] - R
                sh[ax] = k * s.period[ax]
            idx = np.flatnonzero(mask)
            src.append(idx)
            shifts.append(np.broadcast_to(sh, (idx.size, 3)))
        return np.concatenate(src), np.concatenate(shifts)

    def _pairs(self, q: FloatArray, radius: float) -> tuple[IntArray, IntArray]:
        t = cKDTree(q)
        m = t.sparse_distance_matrix(self.tree, radius, output_type="ndarray")
        return m["i"].astype(np.int64), m["j"].astype(np.int64)

    def points(self, q: FloatArray, values: list[FloatArray], outs: list[FloatArray]) -> None:
        """Add ``sum_k values[k] G(x_c - q_k)`` to ``outs`` (each (C, ...))."""
        if q.shape[0] == 0:
            return
        s = self.snap
        qw = wrap_points(q, s.lower, s.period, s.periodic)
        src, shift = self._images(qw, qw)
        qi = self._project(qw[src] + shift)
        self._deposit(qi, qi, src, values, outs, lines=False)

    def lines(self, a: FloatArray, b: FloatArray, values: list[FloatArray], outs: list[FloatArray]) -> None:
        """Add ``sum_k values[k] int_0^1 G(x_c - a_k - s (b_k - a_k)) ds`` to ``outs``."""
        if a.shape[0] == 0:
            return
        s = self.snap
        aw = wrap_points(a, s.lower, s.period, s.periodic)
        bw = aw + (b - a)
        src, shift = self._images(np.minimum(aw, bw), np.maximum(aw, bw))
        ai = self._project(aw[src] + shift)
        bi = self._project(bw[src] + shift)
        self._deposit(ai, bi, src, values, outs, lines=True)

    def _deposit(self, ai: FloatArray, bi: FloatArray, src: IntArray, values: list[FloatArray],
                 outs: list[FloatArray], lines: bool) -> None:
        m = len(np.asarray(values[0]))
        cols = [np.asarray(v, np.float64).reshape(m, -1) for v in values]
        widths = [c.shape[1] for c in cols]
        packed = np.ascontiguousarray(np.concatenate(cols, axis=1)[src])
        acc = np.zeros((self.n, packed.shape[1]))
        if self.params is not None:
            _smooth_deposit(np.ascontiguousarray(ai), np.ascontiguousarray(bi), packed, self.centres,
                            self.origin, self.h, self.nbin, self.bin_ptr, self.bin_cells, self.params, self.dim,
                            self.scale, lines, acc)
        else:
            self._generic(ai, bi, packed, acc, lines)
        k0 = 0
        for w, o in zip(widths, outs, strict=True):
            o += acc[:, k0:k0 + w].reshape(o.shape)
            k0 += w

    def _generic(self, ai: FloatArray, bi: FloatArray, packed: FloatArray, acc: FloatArray, lines: bool) -> None:
        """Any kernel object with ``weight``/``line_weight``: cKDTree pairs, in chunks."""
        k = self.keep
        mid = 0.5 * (ai + bi)
        half = 0.5 * np.linalg.norm(bi - ai, axis=1)
        for start in range(0, ai.shape[0], self.chunk):
            sl = slice(start, start + self.chunk)
            radius = self.support + (float(half[sl].max(initial=0.0)) if lines else 0.0)
            pi, cj = self._pairs(mid[sl], radius)
            if pi.size == 0:
                continue
            x = self.centres[cj][:, k]
            if lines:
                wgt = self.kernel.line_weight(x, ai[sl][pi][:, k], bi[sl][pi][:, k], dim=self.dim)
            else:
                wgt = self.kernel.weight(x - ai[sl][pi][:, k], dim=self.dim)
            wgt = np.asarray(wgt, np.float64) * self.scale
            acc += _accumulate(self.n, cj, packed[sl][pi] * wgt[:, None])


def deposit_smooth(centres: FloatArray, snap: Snapshot, kernel: Any, contacts: str = "line") -> Sums:
    """Sums of a smooth kernel (``kernel.weight``/``kernel.line_weight``) evaluated at ``centres``.

    Neighbours within ``kernel.support`` come from a cKDTree over the centres; particles and segments
    near periodic faces also contribute through their periodic images. For a 2-D snapshot the kernel is
    evaluated in 2-D (in-plane separations) and divided by the thickness, so all sums stay per volume.
    Cost and memory are O(number of (object, centre) pairs within the support), processed in chunks.
    """
    check_contacts_mode(contacts)
    sm = _Smooth(centres, snap, kernel)
    out = Sums.zeros(sm.n)
    pv = _particle_values(snap)
    names = list(pv)
    sm.points(snap.particles.position, [pv[k] for k in names], [getattr(out, k) for k in names])
    a_c, b_c, v_c, a_w, b_w, v_w = _contact_segments(snap)
    c = snap.contacts
    w = snap.walls
    if contacts == "line":
        sm.lines(a_c, b_c, [v_c], [out.contact_stress])
        sm.lines(a_w, b_w, [v_w], [out.wall_stress])
    elif contacts == "contact_point":
        sm.points(c.point, [v_c], [out.contact_stress])
        sm.points(w.point, [v_w], [out.wall_stress])
    else:
        pos = snap.particles.position
        sm.points(np.concatenate([pos[c.i], pos[c.j]]), [np.concatenate([0.5 * v_c, 0.5 * v_c])],
                  [out.contact_stress])
        sm.points(pos[w.i], [v_w], [out.wall_stress])
    sm.points(w.point, [w.force], [out.wall_force])
    return out
