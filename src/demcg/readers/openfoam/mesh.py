"""The polyMesh pieces the reader needs: points, faces, owner/neighbour, boundary patches, face and
cell centres and cell volumes computed exactly as OpenFOAM does (``primitiveMeshFaceCentresAndAreas.C``,
``primitiveMeshCellCentresAndVols.C``), the face base points of ``polyMeshTetDecomposition`` and
the barycentric -> Cartesian conversion of the ``coordinates`` cloud file.

Every file may be ASCII or binary (``faceCompactList`` faces, any ``arch``) and may be gzipped (``NAME.gz``);
:class:`~demcg.meshes.openfoam.OpenFOAMMesh` is built on the same :class:`PolyMesh`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...errors import InputError
from .lists import as_labels, exists, find, read_field_field, read_list

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

ROOTVSMALL = 1.0e-150
VSMALL = 1.0e-300
MIN_TET_QUALITY = 1.0e-15  # polyMeshTetDecomposition::minTetQuality


@dataclass
class Patch:
    """One boundary patch of ``constant/polyMesh/boundary``."""

    name: str
    type: str
    start: int
    size: int
    neighbour: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def read_boundary(path: Path) -> list[Patch]:
    """Patches of a ``polyMesh/boundary`` file (or its ``.gz``; parsed with foamlib)."""
    from foamlib import FoamFile

    found = find(path)
    if found is None:
        raise InputError(path, "file is missing (mesh boundary)")
    path = found
    try:
        entries: Any = FoamFile(path)[None]
    except Exception as exc:  # foamlib raises various parse errors
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(path, f"cannot parse the boundary list: {first}") from None
    out: list[Patch] = []
    try:
        for name, d in entries:
            dd = dict(d)
            start, size = int(dd.get("startFace", 0)), int(dd.get("nFaces", 0))
            if start < 0 or size < 0:
                raise ValueError
            out.append(Patch(str(name), str(dd.get("type", "patch")), start, size,
                             str(dd["neighbourPatch"]) if "neighbourPatch" in dd else None, dd))
    except (TypeError, ValueError):
        raise InputError(path, "malformed boundary list (each patch needs a type, nFaces >= 0 and "
                               "startFace >= 0)") from None
    return out


class PolyMesh:
    """A polyMesh directory (``constant/polyMesh`` or ``processorN/constant/polyMesh``), read lazily."""

    def __init__(self, directory: Path) -> None:
        self.dir = directory
        if not exists(directory / "points"):
            raise InputError(directory / "points", "file is missing (mesh points)")

    @cached_property
    def points(self) -> FloatArray:
        return read_list(self.dir / "points", 3)

    @cached_property
    def boundary(self) -> list[Patch]:
        return read_boundary(self.dir / "boundary")

    @cached_property
    def _faces(self) -> tuple[IntArray, IntArray]:
        f = self.dir / "faces"
        counts, vals = read_field_field(f, 1)
        fp = as_labels(vals[:, 0], f, "point label")
        npts = self.points.shape[0]
        if fp.size and fp.max() >= npts:
            k = int(np.argmax(fp >= npts))
            face = int(np.searchsorted(np.cumsum(counts), k, side="right"))
            raise InputError(f, f"face {face} names point {fp[k]}, but the mesh has {npts} points")
        if counts.size and counts.min() < 3:
            raise InputError(f, f"face {int(np.argmin(counts))} has {int(counts.min())} points (at least 3 needed)")
        return counts, fp

    @property
    def face_sizes(self) -> IntArray:
        return self._faces[0]

    @cached_property
    def face_offsets(self) -> IntArray:
        return np.concatenate([[0], np.cumsum(self.face_sizes)]).astype(np.int64)

    @property
    def face_points(self) -> IntArray:
        return self._faces[1]

    @cached_property
    def owner(self) -> IntArray:
        f = self.dir / "owner"
        own = as_labels(read_list(f, 1)[:, 0], f, "cell label")
        if own.size != self.n_faces:
            raise InputError(f, f"has {own.size} entries but the mesh has {self.n_faces} faces")
        return own

    @cached_property
    def neighbour(self) -> IntArray:
        f = self.dir / "neighbour"
        nei = as_labels(read_list(f, 1)[:, 0], f, "cell label")
        if nei.size > self.n_faces:
            raise InputError(f, f"has {nei.size} entries but the mesh has only {self.n_faces} faces")
        return nei

    @property
    def n_faces(self) -> int:
        return int(self.face_sizes.size)

    @cached_property
    def n_cells(self) -> int:
        return int(max(self.owner.max(initial=-1), self.neighbour.max(initial=-1)) + 1)

    def face(self, f: int) -> IntArray:
        o = self.face_offsets
        return self.face_points[o[f] : o[f + 1]]

    # ---------------------------------------------------------------- geometry as OpenFOAM
    @cached_property
    def face_centres_areas(self) -> tuple[FloatArray, FloatArray]:
        """Face centres and area vectors as ``primitiveMesh::makeFaceCentresAndAreas`` (v1912)."""
        p = self.points
        sizes, off, fp = self.face_sizes, self.face_offsets, self.face_points
        nf = sizes.size
        fid = np.repeat(np.arange(nf), sizes)
        local = np.arange(fp.size) - off[fid]
        step = (local + 1) % sizes[fid]  # a name of its own: mypy types the inline sum as float64
        nxt = fp[off[fid] + step]
        pts = p[fp]
        fcentre = np.zeros((nf, 3))
        np.add.at(fcentre, fid, pts)
        fcentre /= sizes[:, None]
        fc = fcentre[fid]
        pn = p[nxt]
        c = pts + pn + fc
        n = np.cross(pn - pts, fc - pts)
        a = np.linalg.norm(n, axis=1)
        sum_n = np.zeros((nf, 3))
        sum_a = np.zeros(nf)
        sum_ac = np.zeros((nf, 3))
        np.add.at(sum_n, fid, n)
        np.add.at(sum_a, fid, a)
        np.add.at(sum_ac, fid, a[:, None] * c)
        small = sum_a < ROOTVSMALL
        with np.errstate(invalid="ignore", divide="ignore"):
            ctrs = np.where(small[:, None], fcentre, (1.0 / 3.0) * sum_ac / sum_a[:, None])
        areas = np.where(small[:, None], 0.0, 0.5 * sum_n)
        tri = sizes == 3  # triangles: exact formulas
        if np.any(tri):
            t = np.nonzero(tri)[0]
            a0, a1, a2 = p[fp[off[t]]], p[fp[off[t] + 1]], p[fp[off[t] + 2]]
            ctrs[t] = (1.0 / 3.0) * (a0 + a1 + a2)
            areas[t] = 0.5 * np.cross(a1 - a0, a2 - a0)
        return ctrs, areas

    @property
    def cell_centres(self) -> FloatArray:
        """(C, 3) cell centres [m] as ``primitiveMesh::makeCellCentresAndVols`` (face-pyramid weighting)."""
        return self._cell_centres_volumes[0]

    @property
    def cell_volumes(self) -> FloatArray:
        """(C,) cell volumes [m^3] as ``primitiveMesh::makeCellCentresAndVols`` (OpenFOAM's ``V``)."""
        return self._cell_centres_volumes[1]

    @cached_property
    def _cell_centres_volumes(self) -> tuple[FloatArray, FloatArray]:
        """Cell centres and volumes as ``primitiveMesh::makeCellCentresAndVols`` (v1912)."""
        fctr, farea = self.face_centres_areas
        own, nei = self.owner, self.neighbour
        nc = self.n_cells
        cest = np.zeros((nc, 3))
        ncf = np.zeros(nc)
        np.add.at(cest, own, fctr[: own.size])
        np.add.at(ncf, own, 1.0)
        np.add.at(cest, nei, fctr[: nei.size])
        np.add.at(ncf, nei, 1.0)
        cest /= ncf[:, None]
        ctr = np.zeros((nc, 3))
        vol = np.zeros(nc)
        fo = fctr[: own.size]
        pyr = np.einsum("ij,ij->i", farea[: own.size], fo - cest[own])
        np.add.at(ctr, own, pyr[:, None] * (0.75 * fo + 0.25 * cest[own]))
        np.add.at(vol, own, pyr)
        fn = fctr[: nei.size]
        pyr = np.einsum("ij,ij->i", farea[: nei.size], cest[nei] - fn)
        np.add.at(ctr, nei, pyr[:, None] * (0.75 * fn + 0.25 * cest[nei]))
        np.add.at(vol, nei, pyr)
        ok = np.abs(vol) > VSMALL
        with np.errstate(invalid="ignore", divide="ignore"):
            centres = np.where(ok[:, None], ctr / vol[:, None], cest)
        return centres, vol * (1.0 / 3.0)

    # ---------------------------------------------------------------- tet decomposition
    @staticmethod
    def _tet_quality(a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray) -> FloatArray:
        """``tetrahedron::quality``: signed volume / volume of the regular tet of the circumradius."""
        vol = (1.0 / 6.0) * np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a)
        # circumradius (tetrahedronI.H)
        a_ = b - a
        b_ = c - a
        c_ = d - a
        lamb = np.einsum("ij,ij->i", a_, a_)
        mu = np.einsum("ij,ij->i", b_, b_)
        nu = np.einsum("ij,ij->i", c_, c_)
        num = (lamb[:, None] * np.cross(b_, c_) + mu[:, None] * np.cross(c_, a_)
               + nu[:, None] * np.cross(a_, b_))
        denom = np.einsum("ij,ij->i", np.cross(b_, c_), a_)
        with np.errstate(invalid="ignore", divide="ignore"):
            rc = np.where(np.abs(denom) < ROOTVSMALL, 1e300, np.linalg.norm(num, axis=1) / np.abs(2 * denom))
        rc = np.minimum(rc, 1e300)
        return vol / (8.0 / (9.0 * np.sqrt(3.0)) * rc**3 + ROOTVSMALL)

    @cached_property
    def tet_base_points(self) -> IntArray:
        """Per face the local base point index (``polyMeshTetDecomposition::findFaceBasePts``).

        The first face point whose fan of tets has quality > 1e-15 on the owner side (and the
        neighbour side for internal faces) is the base point; -1 if none.
        """
        p = self.points
        cc = self.cell_centres
        sizes, off, fp = self.face_sizes, self.face_offsets, self.face_points
        nf = sizes.size
        own, nei = self.owner, self.neighbour
        base = np.full(nf, -1, np.int64)
        todo = np.arange(nf)
        maxn = int(sizes.max(initial=0))
        for b in range(maxn):
            if todo.size == 0:
                break
            cand = todo[sizes[todo] > b]
            qmin = np.full(cand.size, np.inf)
            for t in range(1, maxn - 1):
                sel = sizes[cand] - 1 > t
                if not np.any(sel):
                    continue
                f = cand[sel]
                s = sizes[f]
                bp = p[fp[off[f] + b]]
                ia = fp[off[f] + (t + b) % s]
                ib = fp[off[f] + (t + 1 + b) % s]
                q = self._tet_quality(cc[own[f]], bp, p[ia], p[ib])
                internal = f < nei.size
                if np.any(internal):
                    fi = f[internal]
                    qn = self._tet_quality(cc[nei[fi]], bp[internal], p[ib[internal]], p[ia[internal]])
                    q[internal] = np.minimum(q[internal], qn)
                qmin[sel] = np.minimum(qmin[sel], q)
            good = qmin > MIN_TET_QUALITY
            base[cand[good]] = b
            todo = np.setdiff1d(todo, cand[good])
        return base

    def barycentric_to_points(self, bary: FloatArray, celli: IntArray, facei: IntArray,
                              tetpti: IntArray) -> FloatArray:
        """Cartesian positions of barycentric ``coordinates`` (``particle::position`` on a static mesh).

        tet = (cell centre, face base point, face point tetPti, next point), the last two swapped when
        the cell is not the face owner (``tetIndices::faceTriIs``).
        """
        p = self.points
        sizes, off, fp = self.face_sizes, self.face_offsets, self.face_points
        if celli.size and (celli.max() >= self.n_cells or facei.max() >= self.n_faces or celli.min() < 0
                           or facei.min() < 0 or tetpti.min() < 0):
            raise InputError(self.dir, "the coordinates file names cells or faces this mesh does not have")
        base = self.tet_base_points[facei]
        base = np.where(base < 0, 0, base)
        s = sizes[facei]
        i1 = (tetpti + base) % s
        i2 = (i1 + 1) % s
        swap = self.owner[facei] != celli
        i1, i2 = np.where(swap, i2, i1), np.where(swap, i1, i2)
        a = self.cell_centres[celli]
        b = p[fp[off[facei] + base]]
        c = p[fp[off[facei] + i1]]
        d = p[fp[off[facei] + i2]]
        w = bary
        return w[:, 0:1] * a + w[:, 1:2] * b + w[:, 2:3] * c + w[:, 3:4] * d
