"""Turn a snapshot into deposit items: weighted points and weighted segments (numpy, no mesh).

Channel layout shared by all meshes (:class:`Layout`): every sum of :class:`~demcg.engine.sums.Sums` that is
deposited occupies a contiguous range of channels, grouped by the items that write them (particles, pair
contacts, walls, the per-particle virials). :func:`channel_layout` lays out a selection of sums (only those
are deposited: a density alone is one channel, no contact item is built when no contact sum is asked for);
:data:`FULL` is the layout of every sum (:data:`CHANNELS`, :data:`CHANNEL_GROUPS`). The symmetric
per-particle tensors ``momentum_flux`` (m v (x) v) and ``fabric`` (n (x) n) take 6 channels (the upper
triangle, :data:`SYM6`), mirrored into (3, 3) by :func:`sums_from_groups`; the contact and wall stresses
``-f (x) b`` are not symmetric (tangential forces) and take 9, as does ``atom_stress`` (a snapshot's
per-particle virial is not checked for symmetry). :func:`sums_from_groups` turns per-group accumulators into a
:class:`Sums` and :func:`sums_from_acc` a single (C, N_CHANNELS) one.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from ..snapshot import Snapshot, minimum_image
from .sums import SUM_NAMES, Sums, check_sums
from .symmetric import SYM6, mirror_all

FloatArray = NDArray[np.float64]

#: channels each sum takes in an accumulator (6: a symmetric tensor's upper triangle, :data:`SYM6`)
SUM_WIDTH: dict[str, int] = {
    "mass": 1, "volume": 1, "number": 1, "diameter": 1, "momentum": 3, "momentum_flux": 6, "contact_number": 1,
    "fabric": 6, "contact_stress": 9, "wall_stress": 9, "wall_force": 3, "atom_stress": 9,
}
#: the channel groups, each written by one kind of item, and their sums in channel order: particles (at their
#: centres), pair contacts, walls (and boundary contacts), the per-particle virials of ``Snapshot.atom_stress``
GROUP_SUMS: tuple[tuple[str, ...], ...] = (
    ("mass", "volume", "number", "diameter", "momentum", "momentum_flux", "contact_number", "fabric"),
    ("contact_stress",), ("wall_stress", "wall_force"), ("atom_stress",),
)
CONTACT_MODES = ("line", "contact_point", "particles")


@dataclass(frozen=True)
class Layout:
    """Where each deposited sum lives: ``channels[name] = (first channel, width)`` over the selected sums,
    ``groups`` the channel groups [first, end) that hold at least one of them (one accumulator each)."""

    sums: frozenset[str]
    channels: Mapping[str, tuple[int, int]]
    groups: tuple[tuple[int, int], ...]

    @property
    def n_channels(self) -> int:
        """Channels deposited per cell."""
        return sum(g1 - g0 for g0, g1 in self.groups)

    def group(self, ch0: int) -> tuple[int, int]:
        """The channel group [first, end) that holds channel ``ch0``."""
        for g0, g1 in self.groups:
            if g0 <= ch0 < g1:
                return g0, g1
        raise ValueError(f"channel {ch0} is in no group")


@lru_cache(maxsize=64)
def _layout(sel: frozenset[str]) -> Layout:
    channels: dict[str, tuple[int, int]] = {}
    groups: list[tuple[int, int]] = []
    ch = 0
    for names in GROUP_SUMS:
        g0 = ch
        for name in names:
            if name in sel:
                channels[name] = (ch, SUM_WIDTH[name])
                ch += SUM_WIDTH[name]
        if ch > g0:
            groups.append((g0, ch))
    return Layout(sel, channels, tuple(groups))


def channel_layout(sums: Iterable[str] | None = None) -> Layout:
    """The channel layout of the sums ``sums`` (names of :data:`~demcg.engine.sums.SUM_NAMES`; default all)."""
    return _layout(check_sums(sums))


#: the layout of every sum
FULL: Layout = channel_layout()
#: (first channel, number of channels) of each sum in the full layout
CHANNELS: dict[str, tuple[int, int]] = dict(FULL.channels)
N_CHANNELS = FULL.n_channels
#: the full layout's channel groups [first, end): particles, pair contacts, walls, per-particle virials. A mesh
#: may keep one accumulator per group and allocate only those that are written (see :func:`sums_from_groups`).
CHANNEL_GROUPS: tuple[tuple[int, int], ...] = FULL.groups
N_PARTICLE_CHANNELS = CHANNEL_GROUPS[0][1]  # channels 0..19 come from particle items


def channel_group(ch0: int, layout: Layout = FULL) -> tuple[int, int]:
    """The channel group [first, end) of ``layout`` that holds channel ``ch0``."""
    return layout.group(ch0)


def sums_from_acc(acc: FloatArray, layout: Layout = FULL) -> Sums:
    """A :class:`Sums` of a (C, layout.n_channels) accumulator (views, but for the mirrored symmetric tensors)."""
    return sums_from_groups({g0: acc[:, g0:g1] for g0, g1 in layout.groups}, acc.shape[0], layout)


def sums_from_groups(accs: dict[int, FloatArray], n_cells: int, layout: Layout = FULL) -> Sums:
    """A :class:`Sums` of per-group accumulators ``{first channel: (C, group width)}`` laid out as ``layout``.

    Views (no copy), but for the symmetric tensors stored in 6 channels (mirrored into a (C, 3, 3) copy). Sums of
    groups without an accumulator, and sums outside the layout (absent from :attr:`Sums.present`), are zeros
    (``np.zeros``: pages never written are not resident).
    """
    out = {}
    sym: dict[str, FloatArray] = {}  # the 6-channel tensors, mirrored together (one pass over the cells)
    for name in SUM_NAMES:
        nc = SUM_WIDTH[name]
        shape = (n_cells, 3, 3) if nc in (6, 9) else (n_cells,) if nc == 1 else (n_cells, nc)
        if name not in layout.channels or layout.group(layout.channels[name][0])[0] not in accs:
            out[name] = np.zeros(shape)
            continue
        c0 = layout.channels[name][0]
        g0 = layout.group(c0)[0]
        v = accs[g0][:, c0 - g0:c0 - g0 + nc]
        if nc == 6:
            sym[name] = v
            continue
        out[name] = v[:, 0] if nc == 1 else v.reshape(shape)
    if sym:
        out.update(zip(sym, mirror_all(*sym.values()), strict=True))
    return Sums(**out, present=layout.sums)


@dataclass
class Items:
    """Weighted points and segments of one snapshot, ready to deposit.

    ``points`` is a list of (positions (M, 3), values (M, K), first channel); ``segments`` a list of
    (start points (M, 3), vectors (M, 3), values (M, K), first channel).
    """

    points: list[tuple[FloatArray, FloatArray, int]]
    segments: list[tuple[FloatArray, FloatArray, FloatArray, int]]


def _outer(f: FloatArray, b: FloatArray, scale: float = -1.0) -> FloatArray:
    """Rows ``scale * f (x) b`` flattened (M, 9), C order (each entry ``(scale f_a) b_c``)."""
    f = np.asarray(f, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return np.ascontiguousarray(((float(scale) * f)[:, :, None] * b[:, None, :]).reshape(-1, 9))


def _normals_t(branch: FloatArray) -> FloatArray:
    """(3, M) unit vectors from j to i, transposed: :attr:`Contacts.normal <demcg.snapshot.Contacts.normal>`
    ``.T`` bit for bit (the same squares summed in the same order, the same division; zero where the branch has
    no length), built from the branch's columns (no (M, 3) temporaries)."""
    bt = np.array(np.asarray(branch).T, dtype=np.float64, order="C", copy=True)  # divided in place below
    s = bt[0] * bt[0]
    s += bt[1] * bt[1]
    s += bt[2] * bt[2]
    nrm = np.sqrt(s)
    with np.errstate(invalid="ignore", divide="ignore"):
        np.divide(bt, nrm, out=bt)
    bad = ~(nrm > 0)
    if bad.any():
        bt[:, bad] = 0.0
    return bt


def _contact_counts(ci: NDArray[np.int64], cj: NDArray[np.int64], nt: FloatArray, n: int, z: FloatArray | None,
                    fab: FloatArray | None) -> None:
    """Per-particle contact number into ``z`` (n,) and the upper triangle (:data:`SYM6`) of the fabric sum
    n (x) n into the rows of ``fab`` (6, n), from the contacts' normals ``nt`` (3, M) (the sums over i and over j
    added last; each summed in contact order, as ``np.bincount`` adds its weights; either output may be None).
    n (x) n is symmetric bit for bit (n_a n_c == n_c n_a), so its 6 channels lose nothing."""
    if z is not None:
        np.add(np.bincount(ci, minlength=n), np.bincount(cj, minlength=n), out=z, casting="unsafe")
    if fab is not None:
        for q, (a, c) in enumerate(SYM6):
            w = nt[a] * nt[c]
            np.add(np.bincount(ci, weights=w, minlength=n), np.bincount(cj, weights=w, minlength=n), out=fab[q])


def wrap_positions(x: FloatArray, snap: Snapshot) -> FloatArray:
    """Positions wrapped into the domain along periodic axes."""
    y = np.array(x, dtype=np.float64, copy=True)
    lo, L = snap.lower, snap.period
    for k in range(3):
        if snap.periodic[k] and L[k] > 0:
            y[:, k] = lo[k] + np.mod(y[:, k] - lo[k], L[k])
    return y


def effective_contact_mode(kernel: object, contacts: str) -> str:
    """The attribution used: ``Heaviside(contacts="contact_point")`` turns "line" into "contact_point"."""
    if contacts not in CONTACT_MODES:
        raise ParameterError(f"contacts must be one of {', '.join(CONTACT_MODES)}, got {contacts!r}")
    if contacts == "line" and getattr(kernel, "contacts", "segment") == "contact_point" \
            and getattr(kernel, "is_binning", False):
        return "contact_point"
    return contacts


def _particle_channels(snap: Snapshot, layout: Layout = FULL) -> FloatArray:
    """The (N, width of the particle group) per-particle values of the particle sums of ``layout``, in its
    channel order: mass, volume, 1, diameter, momentum, the upper triangle of m v (x) v, contact number and
    fabric (from the pair contacts; counted only when asked for).

    Built channel by channel into a (width, N) array (contiguous rows: no strided column writes, no (N, k)
    temporaries) and returned as its transpose (a view, F order)."""
    p, c = snap.particles, snap.contacts
    n = p.n
    g0, g1 = layout.groups[0]  # the particle group comes first (the caller checked it is there)
    ch = layout.channels
    pt = np.empty((g1 - g0, n))

    def row(name: str) -> int:
        return ch[name][0] - g0

    if "contact_number" in ch or "fabric" in ch:
        _contact_counts(np.ascontiguousarray(c.i, dtype=np.int64), np.ascontiguousarray(c.j, dtype=np.int64),
                        _normals_t(c.branch) if "fabric" in ch else np.empty((3, 0)), n,
                        pt[row("contact_number")] if "contact_number" in ch else None,
                        pt[row("fabric"):row("fabric") + 6] if "fabric" in ch else None)
    for name in ("mass", "number", "diameter"):
        if name in ch:
            pt[row(name)] = 1.0 if name == "number" else getattr(p, name)
    if "volume" in ch:
        pt[row("volume")] = p.volume  # (the snapshot's own definition, not a copy of its formula)
    if "momentum" in ch or "momentum_flux" in ch:
        vt = np.ascontiguousarray(np.asarray(p.velocity, dtype=np.float64).T)
        mvt = pt[row("momentum"):row("momentum") + 3] if "momentum" in ch else np.empty((3, n))
        np.multiply(p.mass, vt, out=mvt)  # m v, as p.mass[:, None] * p.velocity
        if "momentum_flux" in ch:
            k0 = row("momentum_flux")
            for q, (a, b) in enumerate(SYM6):
                np.multiply(mvt[a], vt[b], out=pt[k0 + q])
    return pt.T


def prepare_items(snap: Snapshot, contacts: str = "line", exclude_fixed: bool = False,
                  layout: Layout = FULL) -> Items:
    """Build the deposit items of a snapshot (see :mod:`demcg.engine.sums` for the definitions).

    Parameters
    ----------
    snap:
        the snapshot.
    contacts:
        "line" (branch segments), "contact_point" or "particles" (half at each centre).
    exclude_fixed:
        leave fixed particles out of the particle sums; contacts between two fixed particles are
        dropped and contacts between a fixed and a free particle become boundary contacts (as
        MercuryCG): their stress is integrated from the contact point to the free particle and added to
        ``wall_stress``, and the force on the free particle is added to ``wall_force``; wall contacts
        of fixed particles are dropped. A snapshot with particles but no fixed one is refused
        (:func:`demcg.readers.fixed.check_fixed_identified`): it would exclude nothing.
    layout:
        the sums to deposit and their channels (:func:`channel_layout`; default all): only their items are
        built (particle values of the selected particle sums; no pair-contact item without
        ``contact_stress``, no wall item without ``wall_stress`` or ``wall_force``).
    """
    if exclude_fixed:
        from ..readers.fixed import check_fixed_identified

        check_fixed_identified(snap)
    p = snap.particles
    pos = wrap_positions(p.position, snap)
    keep = ~p.fixed if exclude_fixed else None

    def kept(x: FloatArray) -> FloatArray:  # the rows of the particles deposited (all: no copy when contiguous)
        return np.ascontiguousarray(x if keep is None else x[keep], dtype=np.float64)

    ch = layout.channels
    points: list[tuple[FloatArray, FloatArray, int]] = []
    if any(k in ch for k in GROUP_SUMS[0]):
        points.append((kept(pos), kept(_particle_channels(snap, layout)), layout.groups[0][0]))
    if snap.atom_stress is not None and "atom_stress" in ch:  # the program's per-particle virial, at the centres
        points.append((kept(pos), kept(snap.atom_stress.reshape(-1, 9)), ch["atom_stress"][0]))
    segments: list[tuple[FloatArray, FloatArray, FloatArray, int]] = []
    walls = "wall_stress" in ch or "wall_force" in ch
    if "contact_stress" in ch or walls:
        bnd = _pair_items(snap, pos, contacts, exclude_fixed, layout, points, segments)
        if walls:
            _wall_items(snap, pos, contacts, exclude_fixed, layout, bnd, points, segments)
    return Items(points, segments)


def _pair_items(snap: Snapshot, pos: FloatArray, contacts: str, exclude_fixed: bool, layout: Layout,
                points: list[tuple[FloatArray, FloatArray, int]],
                segments: list[tuple[FloatArray, FloatArray, FloatArray, int]]) -> tuple[FloatArray, ...]:
    """Add the pair contacts' items (when ``contact_stress`` is asked for); return the boundary contacts
    (``exclude_fixed``: a fixed partner) as (free particle position, force on it, contact point)."""
    p, c = snap.particles, snap.contacts
    ci, cj, f, br = c.i, c.j, c.force, c.branch
    bnd_p = np.zeros((0, 3))  # boundary contacts (fixed partner): free particle position, force on it, point
    bnd_f = np.zeros((0, 3))
    bnd_c = np.zeros((0, 3))
    if exclude_fixed and c.n:
        fi, fj = p.fixed[ci], p.fixed[cj]
        pair = ~fi & ~fj
        one = fi ^ fj
        free_is_i = one & ~fi
        sel_i = np.flatnonzero(free_is_i)
        sel_j = np.flatnonzero(one & fi)
        bnd_p = np.concatenate([pos[ci[sel_i]], pos[cj[sel_j]]])
        bnd_f = np.concatenate([f[sel_i], -f[sel_j]])
        bnd_c = np.concatenate([c.point[sel_i], c.point[sel_j]])
        ci, cj, f, br = ci[pair], cj[pair], f[pair], br[pair]
        cpoint = c.point[pair]
    else:
        cpoint = c.point
    if ci.size and "contact_stress" in layout.channels:
        cs0 = layout.channels["contact_stress"][0]
        vals = _outer(f, br)
        if contacts == "line":
            segments.append((np.ascontiguousarray(pos[cj]), np.ascontiguousarray(br), vals, cs0))
        elif contacts == "contact_point":
            points.append((wrap_positions(cpoint, snap), vals, cs0))
        else:
            half = 0.5 * vals
            points.append((np.ascontiguousarray(np.concatenate([pos[ci], pos[cj]])),
                           np.ascontiguousarray(np.concatenate([half, half])), cs0))
    return bnd_p, bnd_f, bnd_c


def _wall_items(snap: Snapshot, pos: FloatArray, contacts: str, exclude_fixed: bool, layout: Layout,
                bnd: tuple[FloatArray, ...], points: list[tuple[FloatArray, FloatArray, int]],
                segments: list[tuple[FloatArray, FloatArray, FloatArray, int]]) -> None:
    """Add the wall contacts' items (and the boundary contacts ``bnd`` with fixed particles): ``wall_stress``
    and ``wall_force``, those of them ``layout`` holds."""
    p, w = snap.particles, snap.walls
    bnd_p, bnd_f, bnd_c = bnd
    wi, wf, wb = w.i, w.force, w.branch
    if exclude_fixed and w.n:
        kw = ~p.fixed[wi]
        wi, wf, wb = wi[kw], wf[kw], wb[kw]
    wpos = pos[wi]
    if bnd_p.shape[0]:
        # branch from the contact point to the free particle, minimum image
        bb = minimum_image(bnd_p - bnd_c, snap.period, snap.periodic)
        wpos = np.concatenate([wpos, bnd_p])
        wf = np.concatenate([wf, bnd_f])
        wb = np.concatenate([wb, bb])
    if not wpos.shape[0]:
        return
    start = np.ascontiguousarray(wpos - wb)  # contact point, consistent with the wrapped centre
    if "wall_stress" in layout.channels:
        ws0 = layout.channels["wall_stress"][0]
        vals = _outer(wf, wb)
        if contacts == "line":
            segments.append((start, np.ascontiguousarray(wb), vals, ws0))
        elif contacts == "contact_point":
            points.append((start, vals, ws0))
        else:
            points.append((np.ascontiguousarray(wpos), vals, ws0))
    if "wall_force" in layout.channels:
        points.append((start, np.ascontiguousarray(wf), layout.channels["wall_force"][0]))
