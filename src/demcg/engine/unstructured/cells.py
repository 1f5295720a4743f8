"""The cells of an unstructured mesh as triangulated boundaries: construction and exact membership (numba).

A mesh is represented by its points, a table of triangles (each face of each cell triangulated once, a
fan from the face's lowest point id, every triangle's vertices sorted by point id) and, per cell, the
list of its triangles (CSR: ``cell_tri_ptr``, ``cell_tri``). Cells sharing a face share its triangles,
so the membership test :func:`_in_cell` tiles space exactly: a point lies in exactly one cell of a
conforming mesh that covers it, also on shared faces, edges and vertices, deterministically.

Membership is decided by the parity of crossings of the ray ``q + t e_x`` (t >= 0) with the cell's
triangles, with a symbolic perturbation of ``q`` (``+eps`` along x, ``(eps, eps^2)`` in (y, z))
implemented as half-open tie rules that are evaluated from the canonical (sorted) vertex order, so
that two cells sharing a triangle or an edge see bit-identical numbers. Parity of crossings equals the
winding number modulo 2, so non-convex cells and non-convex (or non-planar) faces are handled.

Candidate cells come from a uniform bin grid over the cells' bounding boxes (:func:`_build_bins`).
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["triangulate_faces"]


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
