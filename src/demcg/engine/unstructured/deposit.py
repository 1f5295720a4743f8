"""Deposits on unstructured meshes: exact cell binning (:func:`deposit_heaviside`) and smooth kernels at the
cell centres (:func:`deposit_smooth`, a compiled loop over a bin grid for demcg's own kernels)."""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING, Any

import numba as nb
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ...errors import ParameterError
from .. import kfuncs as kf
from ..sums import SUM_NAMES, Sums
from .clip import split_periodic, wrap_points
from .locate import CellLocator

if TYPE_CHECKING:
    from ...snapshot import Snapshot

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["deposit_heaviside", "deposit_smooth", "CONTACT_MODES", "check_contacts_mode"]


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
        from ...kernels import Kernel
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
