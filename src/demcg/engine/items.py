"""Turn a snapshot into deposit items: weighted points and weighted segments (numpy, no mesh).

Channel layout shared by all meshes (``CHANNELS``): every sum of :class:`~demcg.engine.sums.Sums`
occupies a contiguous range of channels, grouped by the items that write them (``CHANNEL_GROUPS``:
particles, pair contacts, walls). :func:`sums_from_groups` turns per-group accumulators into a
:class:`Sums` and :func:`sums_from_acc` a single (C, N_CHANNELS) one (views, no copy).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from ..snapshot import Snapshot, minimum_image
from .sums import Sums

FloatArray = NDArray[np.float64]

#: (first channel, number of channels) of each sum
CHANNELS: dict[str, tuple[int, int]] = {
    "mass": (0, 1), "volume": (1, 1), "number": (2, 1), "diameter": (3, 1), "momentum": (4, 3),
    "momentum_flux": (7, 9), "contact_number": (16, 1), "fabric": (17, 9), "contact_stress": (26, 9),
    "wall_stress": (35, 9), "wall_force": (44, 3), "atom_stress": (47, 9),
}
N_CHANNELS = 56
#: channel groups [first, end) written by one kind of item: particles, pair contacts, walls, the per-particle
#: virials of ``Snapshot.atom_stress``. A mesh may keep one accumulator per group and allocate only those that
#: are written (see :func:`sums_from_groups`).
CHANNEL_GROUPS: tuple[tuple[int, int], ...] = ((0, 26), (26, 35), (35, 47), (47, 56))
N_PARTICLE_CHANNELS = 26  # channels 0..25 come from particle items
CONTACT_MODES = ("line", "contact_point", "particles")


def channel_group(ch0: int) -> tuple[int, int]:
    """The channel group [first, end) of :data:`CHANNEL_GROUPS` that holds channel ``ch0``."""
    for g0, g1 in CHANNEL_GROUPS:
        if g0 <= ch0 < g1:
            return g0, g1
    raise ValueError(f"channel {ch0} is in no group")


def sums_from_acc(acc: FloatArray) -> Sums:
    """A :class:`Sums` viewing a (C, N_CHANNELS) accumulator (no copy)."""
    return sums_from_groups({g0: acc[:, g0:g1] for g0, g1 in CHANNEL_GROUPS}, acc.shape[0])


def sums_from_groups(accs: dict[int, FloatArray], n_cells: int) -> Sums:
    """A :class:`Sums` viewing per-group accumulators ``{first channel: (C, group width)}`` (no copy).

    Sums of groups without an accumulator are zeros (``np.zeros``: pages never written are not resident).
    """
    out = {}
    for name, (c0, nc) in CHANNELS.items():
        g0 = channel_group(c0)[0]
        if g0 in accs:
            v = accs[g0][:, c0 - g0:c0 - g0 + nc]
        else:
            v = np.zeros((n_cells, nc))
        if nc == 1:
            out[name] = v[:, 0]
        elif nc == 9:
            out[name] = v.reshape(n_cells, 3, 3)
        else:
            out[name] = v
    return Sums(**out)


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


def _contact_counts(ci: NDArray[np.int64], cj: NDArray[np.int64], nrm: FloatArray,
                    n: int) -> tuple[FloatArray, FloatArray]:
    """Per-particle contact number and fabric sum n (x) n (the sums over i and over j added last; each
    summed in contact order, as ``np.bincount`` adds its weights)."""
    z = (np.bincount(ci, minlength=n).astype(np.float64) + np.bincount(cj, minlength=n).astype(np.float64))
    nt = np.ascontiguousarray(nrm.T, dtype=np.float64)  # (3, M): contiguous weights for bincount
    fab = np.empty((n, 9))
    for a in range(3):
        for c in range(a, 3):  # n (x) n is symmetric, bit for bit (n_a n_c == n_c n_a)
            w = nt[a] * nt[c]
            fab[:, 3 * a + c] = np.bincount(ci, weights=w, minlength=n) + np.bincount(cj, weights=w, minlength=n)
            if c != a:
                fab[:, 3 * c + a] = fab[:, 3 * a + c]
    return z, fab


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


def _particle_channels(snap: Snapshot) -> FloatArray:
    """The (N, N_PARTICLE_CHANNELS) per-particle values: mass, volume, 1, diameter, momentum, m u (x) u,
    contact number and fabric (from the pair contacts)."""
    p, c = snap.particles, snap.contacts
    n = p.n
    z, fab = _contact_counts(np.ascontiguousarray(c.i, dtype=np.int64), np.ascontiguousarray(c.j, dtype=np.int64),
                             np.ascontiguousarray(c.normal, dtype=np.float64), n)
    mv = p.mass[:, None] * p.velocity
    pv = np.empty((n, N_PARTICLE_CHANNELS))
    pv[:, 0] = p.mass
    pv[:, 1] = p.volume
    pv[:, 2] = 1.0
    pv[:, 3] = p.diameter
    pv[:, 4:7] = mv
    pv[:, 7:16] = (mv[:, :, None] * p.velocity[:, None, :]).reshape(n, 9)
    pv[:, 16] = z
    pv[:, 17:26] = fab
    return pv


def prepare_items(snap: Snapshot, contacts: str = "line", exclude_fixed: bool = False) -> Items:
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
    """
    if exclude_fixed:
        from ..readers.fixed import check_fixed_identified

        check_fixed_identified(snap)
    p = snap.particles
    c = snap.contacts
    w = snap.walls
    pos = wrap_positions(p.position, snap)

    n = p.n
    keep = ~p.fixed if exclude_fixed else np.ones(n, bool)
    pv = _particle_channels(snap)
    points: list[tuple[FloatArray, FloatArray, int]] = [
        (np.ascontiguousarray(pos[keep]), np.ascontiguousarray(pv[keep]), 0)]
    if snap.atom_stress is not None:  # the program's per-particle virial, at the particle centres
        points.append((np.ascontiguousarray(pos[keep]),
                       np.ascontiguousarray(snap.atom_stress[keep].reshape(-1, 9)), CHANNELS["atom_stress"][0]))
    segments: list[tuple[FloatArray, FloatArray, FloatArray, int]] = []

    cs0 = CHANNELS["contact_stress"][0]
    ws0 = CHANNELS["wall_stress"][0]
    wf0 = CHANNELS["wall_force"][0]

    # pair contacts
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
    if ci.size:
        vals = _outer(f, br)
        if contacts == "line":
            segments.append((np.ascontiguousarray(pos[cj]), np.ascontiguousarray(br), vals, cs0))
        elif contacts == "contact_point":
            points.append((wrap_positions(cpoint, snap), vals, cs0))
        else:
            half = 0.5 * vals
            points.append((np.ascontiguousarray(np.concatenate([pos[ci], pos[cj]])),
                           np.ascontiguousarray(np.concatenate([half, half])), cs0))

    # wall contacts (and boundary contacts with fixed particles)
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
    if wpos.shape[0]:
        start = np.ascontiguousarray(wpos - wb)  # contact point, consistent with the wrapped centre
        vals = _outer(wf, wb)
        if contacts == "line":
            segments.append((start, np.ascontiguousarray(wb), vals, ws0))
        elif contacts == "contact_point":
            points.append((start, vals, ws0))
        else:
            points.append((np.ascontiguousarray(wpos), vals, ws0))
        points.append((start, np.ascontiguousarray(wf), wf0))
    return Items(points, segments)
