"""Reconcile the recovered contact forces with OpenFOAM's written per-parcel ``f`` and ``torque``.

With the default ``writePrecision 6`` the written positions carry errors of up to half a unit in their
sixth digit (5e-7 m at 0.3 m), while the contact overlaps are of order 1e-6 to 1e-5 m: the recovered
normal forces are then wrong by tens of percent. The written ``f`` and ``torque`` (sums over each parcel's
contacts, computed by OpenFOAM from the exact state) still hold six good digits, six numbers per parcel.

The reconciliation finds the smallest changes, each measured in units of its expected error from the
written precision, of

* the parcel positions ``x`` (expected error: the rounding of the written digits),
* every contact force, on top of the model value at the changed positions (expected error: what the
  rounding of the other written inputs, ``d``, ``xi``, ``U``, ``angularMomentum``, wall ``pRel``, does to it),
* the written ``f`` and ``torque`` themselves (their own rounding),

such that every parcel's sum of contact forces equals its (changed) ``f`` and the sum of moments its
(changed) ``torque`` exactly. It is a nonlinear weighted least-squares problem with equality constraints;
it is solved by Gauss-Newton steps (Levenberg-Marquardt damped), each a sparse symmetric positive definite
system in the 6 N multipliers (SuperLU, with iterative refinement), and a last solve at the final positions
so that the constraints hold to round-off. The result is refused (:class:`ReconcileError`) when the data
cannot be explained by the written precision: a parcel that needs its ``f``/``torque`` changed by more than
:data:`SLACK_MAX` units of their last written digit, or a position moved by more than :data:`SHIFT_MAX` units
of its last digit, or a contact force by more than :data:`FORCE_MAX` times its expected error.

The pair model used for the position derivatives is :func:`.forces.pair_force_jacobian` (OpenFOAM's, with
the sliding direction frozen). Wall forces do not depend on the parcel positions (OpenFOAM writes the
contact vector ``pRel`` itself); they change only by their own correction.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spl
from numpy.typing import NDArray

from ...errors import InputError
from .forces import ContactModel, PairState, pair_force_jacobian, skew

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

SLACK_MAX = 1000.0  #: largest accepted change of a written f / torque component [units of its last digit]
SHIFT_MAX = 20.0  #: largest accepted position change [units of the position's last written digit]
FORCE_MAX = 200.0  #: largest accepted contact-force correction [expected errors]
MAX_ITER = 15
RESID_MAX = 1e-12  #: largest accepted relative residual of the constraints
REG = 1e-13  # relative shift of the Jacobi-scaled normal equations
SQRT12 = float(np.sqrt(12.0))


class ReconcileError(InputError):
    """The written forces cannot be reconciled within the written precision."""


# ---------------------------------------------------------------------------- precision
def digits_needed(a: FloatArray, sample: int = 4000) -> int:
    """Significant digits needed to print every value of ``a`` exactly (1 ... 17), checked on an evenly
    spread sample of the non-zero values: the written precision when ``a`` was read from text."""
    v = np.abs(np.asarray(a, np.float64).ravel())
    v = v[np.isfinite(v) & (v > 0)]
    if v.size > sample:
        v = v[np.linspace(0, v.size - 1, sample).astype(np.int64)]
    for p in range(1, 17):
        if all(float(f"{x:.{p}g}") == x for x in v):
            return p
    return 17


def unit_in_last_digit(a: FloatArray, p: int) -> FloatArray:
    """One unit in the ``p``-th significant digit of each value (0 for 0), in the unit of ``a``."""
    v = np.abs(np.asarray(a, np.float64))
    with np.errstate(divide="ignore"):
        e = np.floor(np.log10(np.where(v > 0, v, 1.0)))
    return np.where(v > 0, 10.0 ** (e - p + 1), 0.0)


# ---------------------------------------------------------------------------- problem
@dataclass
class Problem:
    """The fixed data of one reconciliation: unique pairs, wall records, written sums and the weights."""

    n: int
    x0: FloatArray  # written positions, (3 N,) [m]
    a: IntArray  # unique pairs: F acts on a, -F on b
    b: IntArray
    shift: FloatArray  # periodic shift added to x_a - x_b [m]
    state: PairState
    coeffs: Any
    delta_floor: FloatArray  # (C,) [m]
    wall_owner: IntArray
    wall_force: FloatArray  # (K, 3) [N]
    wall_torque: FloatArray  # (K, 3) [N m]
    wall_lever: FloatArray  # (K, 3): torque = lever x F [m]
    g: FloatArray  # written (f, torque) per parcel, (6 N,)
    ulp_x: FloatArray  # (3 N,) last written digit of each position component [m]
    ulp_g: FloatArray  # (6 N,)
    sig_x: FloatArray  # (3 N,) expected errors
    sig_g: FloatArray  # (6 N,)
    sig_f: FloatArray  # (3 (C + K),) expected errors of the contact forces beyond the positions
    rows: NDArray[np.bool_]  # (6 N,) constraint rows: parcels with a contact, in-plane rows in 2-D
    active: NDArray[np.bool_]  # (N,) parcels with at least one contact

    @property
    def c(self) -> int:
        return int(self.a.size)

    @property
    def k(self) -> int:
        return int(self.wall_owner.size)


def _coo(rows0: IntArray, cols0: IntArray, blk: FloatArray, shape: tuple[int, int]) -> sp.coo_matrix:
    """Blocks ``blk[k]`` (p x q) placed at (rows0[k], cols0[k]) of a sparse matrix."""
    m, p, q = blk.shape
    r = np.broadcast_to(rows0[:, None, None] + np.arange(p)[None, :, None], (m, p, q))
    c = np.broadcast_to(cols0[:, None, None] + np.arange(q)[None, None, :], (m, p, q))
    return sp.coo_matrix((blk.ravel(), (r.ravel(), c.ravel())), shape=shape)


def _model(pb: Problem, x: FloatArray) -> tuple[FloatArray, FloatArray, sp.csr_matrix, sp.csr_matrix]:
    """Per-parcel sums h(x) (6 N,), the pair forces (C, 3), the Jacobian dh/dx (6 N x 3 N) and the matrix
    B that maps per-contact force corrections to the sums (6 N x 3 (C + K))."""
    a, b, n6 = pb.a, pb.b, 6 * pb.n
    xx = x.reshape(pb.n, 3)
    r_ab = xx[a] - xx[b] + pb.shift
    F, tA, tB, dF, dtA, dtB = pair_force_jacobian(r_ab, pb.state, pb.coeffs, pb.delta_floor)
    h = np.zeros((pb.n, 6))
    for own, fo, to in ((a, F, tA), (b, -F, tB), (pb.wall_owner, pb.wall_force, pb.wall_torque)):
        np.add.at(h[:, :3], own, fo)
        np.add.at(h[:, 3:], own, to)
    JA = np.concatenate([dF, dtA], axis=1)
    JB = np.concatenate([-dF, dtB], axis=1)
    shape = (n6, 3 * pb.n)
    J = (_coo(6 * a, 3 * a, JA, shape) + _coo(6 * a, 3 * b, -JA, shape) + _coo(6 * b, 3 * a, JB, shape)
         + _coo(6 * b, 3 * b, -JB, shape)).tocsr()
    n = r_ab / np.linalg.norm(r_ab, axis=1)[:, None]
    ncol = 3 * (pb.c + pb.k)
    cols = 3 * np.arange(pb.c)
    eye_c = np.broadcast_to(np.eye(3), (pb.c, 3, 3))
    eye_k = np.broadcast_to(np.eye(3), (pb.k, 3, 3))
    blk_a = np.concatenate([eye_c, skew(-0.5 * pb.state.dA[:, None] * n)], axis=1)
    blk_b = np.concatenate([-eye_c, skew(-0.5 * pb.state.dB[:, None] * n)], axis=1)
    blk_w = np.concatenate([eye_k, skew(pb.wall_lever)], axis=1)
    B = (_coo(6 * a, cols, blk_a, (n6, ncol)) + _coo(6 * b, cols, blk_b, (n6, ncol))
         + _coo(6 * pb.wall_owner, 3 * pb.c + 3 * np.arange(pb.k), blk_w, (n6, ncol))).tocsr()
    return h.ravel(), F, J, B


def _min_norm(blocks: list[sp.csr_matrix], r: FloatArray) -> tuple[list[FloatArray], float]:
    """The smallest ``u = (u_1, ...)`` with ``sum_i M_i u_i = r``: ``u_i = M_i^T y`` with
    ``(sum_i M_i M_i^T) y = r`` (SuperLU on the Jacobi-scaled system, then iterative refinement so that the
    constraints hold to round-off). Also returns the relative residual of the constraints."""
    G = blocks[0] @ blocks[0].T
    for m in blocks[1:]:
        G = G + m @ m.T
    G = G.tocsc()
    dg = G.diagonal()
    ds = 1.0 / np.sqrt(np.where(dg > 0, dg, 1.0))
    D = sp.diags(ds)
    # a tiny shift keeps the factor regular where the data constrain a combination far more tightly than
    # the model can reach (e.g. round-off-level components); the refinement then restores the rest
    try:
        lu = spl.splu((D @ G @ D + REG * sp.identity(G.shape[0])).tocsc())
    except RuntimeError:  # exactly singular
        return [np.zeros(m.shape[1]) for m in blocks], float("inf")
    y = ds * lu.solve(ds * r)
    for _ in range(6):
        y = y + ds * lu.solve(ds * (r - G @ y))
    u = [m.T @ y for m in blocks]
    mu = sum((m @ ui for m, ui in zip(blocks, u, strict=True)), np.zeros(r.size))
    scale = max(float(np.abs(r).max(initial=0.0)), 1e-300)
    return u, float(np.abs(mu - r).max(initial=0.0)) / scale


@dataclass
class _State:
    """An iterate: positions and, for them, the smallest force corrections and data slack."""

    x: FloatArray
    uF: FloatArray  # scaled contact-force corrections (3 (C + K),)
    ug: FloatArray  # scaled data slack on the kept rows
    phi: float  # objective: squared scaled changes
    h: FloatArray
    F: FloatArray
    J: sp.csr_matrix
    B: sp.csr_matrix
    residual: float = 0.0  # relative residual of the constraints at this iterate


def _inner(pb: Problem, x: FloatArray) -> _State:
    """At fixed positions ``x`` (3 N,): the smallest corrections that meet the constraints exactly."""
    h, F, J, B = _model(pb, x)
    rows = pb.rows
    M2 = (B[rows] @ sp.diags(pb.sig_f)).tocsr()
    M3 = sp.diags(-pb.sig_g[rows]).tocsr()
    (uF, ug), res = _min_norm([M2, M3], (pb.g - h)[rows])
    z = (x - pb.x0) / pb.sig_x
    phi = float(z @ z + uF @ uF + ug @ ug) if res < 1e-8 else float("inf")
    return _State(x, uF, ug, phi, h, F, J, B, res)


def _gauss_newton(pb: Problem, st: _State, max_iter: int = MAX_ITER) -> tuple[_State, int]:
    """Levenberg-Marquardt damped Gauss-Newton on the positions from ``st``; returns the final iterate and
    the number of accepted steps."""
    lam, steps = 1e-6, 0
    rows = pb.rows
    for _ in range(max_iter):
        z = (st.x - pb.x0) / pb.sig_x
        # minimise |z + dz|^2 + lam |dz|^2 + |uF|^2 + |ug|^2 subject to the linearised constraints: a
        # min-norm problem in v = dz + z / (1 + lam), scaled by sqrt(1 + lam)
        s = pb.sig_x / np.sqrt(1.0 + lam)
        M1 = (st.J[rows] @ sp.diags(s)).tocsr()
        M2 = (st.B[rows] @ sp.diags(pb.sig_f)).tocsr()
        M3 = sp.diags(-pb.sig_g[rows]).tocsr()
        rhs = (pb.g - st.h)[rows] + st.J[rows] @ (z * pb.sig_x / (1.0 + lam))
        v = _min_norm([M1, M2, M3], rhs)[0][0] / np.sqrt(1.0 + lam)
        znew = z + v - z / (1.0 + lam)
        cand = _inner(pb, pb.x0 + znew * pb.sig_x)
        change = float(np.abs(znew - z).max())
        if cand.phi < st.phi:
            gain = (st.phi - cand.phi) / max(st.phi, 1e-300)
            st, lam, steps = cand, max(lam / 10.0, 1e-12), steps + 1
            if change < 1e-9 or gain < 1e-12:
                break
        else:
            lam *= 10.0
            if lam > 1e10 or change < 1e-9:
                break
    return st, steps


def _continuation(pb: Problem) -> tuple[_State, int, Problem]:
    """Gauss-Newton with the data weights tightened in stages: at first the written sums may deviate by
    the contact-model error of their parcel (a well-conditioned, forgiving fit that finds the positions),
    then by 1e-2, 1e-4 of it and finally only by their own precision. Returns the last stage whose
    constraints hold to round-off (where the contact network leaves a combination of the sums out of the
    model's reach, e.g. along a straight chain, the tightest stages cannot meet it exactly), the number
    of accepted steps and that stage's problem."""
    B = _model(pb, pb.x0)[3]
    model_g = np.sqrt(np.asarray(B.multiply(B) @ (pb.sig_f**2)).ravel())  # per row: sum of contact errors
    steps = 0
    best: tuple[_State, Problem] | None = None
    x = pb.x0.copy()
    for soft in (1.0, 1e-2, 1e-4, 0.0):
        stage = replace(pb, sig_g=np.sqrt(pb.sig_g**2 + (soft * model_g) ** 2))
        st, k = _gauss_newton(stage, _inner(stage, x))
        steps += k
        x = st.x
        if st.residual <= RESID_MAX:
            best = (st, stage)
    if best is None:
        st = _inner(pb, x)
        return st, steps, pb
    return best[0], steps, best[1]


# ---------------------------------------------------------------------------- set-up
@dataclass
class Inputs:
    """What the reconciliation needs from one written time (arrays as read, per parcel or per record)."""

    x: FloatArray  # (N, 3) written positions [m]
    d: FloatArray
    mass: FloatArray
    U: FloatArray  # half-step velocities [m/s]
    omega: FloatArray  # half-step angular velocities [rad/s]
    f: FloatArray  # written f [N]
    torque: FloatArray  # written torque [N m]
    pair_owner: IntArray
    pair_other: IntArray
    pair_xi: FloatArray
    pair_shift: FloatArray  # minimum-image branch minus (x_owner - x_other) per record [m]
    pair_force: FloatArray  # plain recovered force per record [N]
    pair_overlap: FloatArray  # per record [m]
    wall_owner: IntArray
    wall_prel: FloatArray
    wall_force: FloatArray
    wall_torque: FloatArray
    wall_d: FloatArray  # effective diameter per wall record [m]
    n_particle: FloatArray


def unique_pairs(owner: IntArray, other: IntArray) -> tuple[IntArray, IntArray]:
    """Indices of the records kept as unique pairs (owner < other, or without a reverse record) and, per
    record, the unique pair it belongs to."""
    n = int(max(owner.max(initial=-1), other.max(initial=-1))) + 1
    fwd = owner * n + other
    rev = other * n + owner
    has_rev = np.isin(fwd, rev)
    keep = np.flatnonzero(((owner < other) | ~has_rev) & (owner != other))
    key_keep = fwd[keep]
    order = np.argsort(key_keep)
    pos = np.searchsorted(key_keep[order], np.where(owner < other, fwd, rev))
    pos = np.minimum(pos, max(keep.size - 1, 0))
    which = order[pos] if keep.size else np.zeros(owner.size, np.int64)
    return keep, which.astype(np.int64)


def _pair_state(inp: Inputs, keep: IntArray, model: ContactModel) -> PairState:
    a, b = inp.pair_owner[keep], inp.pair_other[keep]
    c = model.pair
    dA, dB = inp.d[a], inp.d[b]
    if c.use_equivalent_size:
        dA = dA * np.cbrt(inp.n_particle[a] * c.volume_factor)
        dB = dB * np.cbrt(inp.n_particle[b] * c.volume_factor)
    U_ab = inp.U[a] - inp.U[b]
    w = 0.5 * dA[:, None] * inp.omega[a] + 0.5 * dB[:, None] * inp.omega[b]
    r_ab = inp.x[a] - inp.x[b] + inp.pair_shift[keep]
    n = r_ab / np.linalg.norm(r_ab, axis=1)[:, None]
    uslip = U_ab - np.einsum("ij,ij->i", U_ab, n)[:, None] * n - np.cross(w, n)
    us = np.linalg.norm(uslip, axis=1)
    t_slide = np.where((us > 0)[:, None], uslip / np.where(us > 0, us, 1.0)[:, None], 0.0)
    return PairState(dA, dB, inp.mass[a], inp.mass[b], U_ab, w, inp.pair_xi[keep], t_slide)


def _sigmas(inp: Inputs, keep: IntArray, st: PairState, model: ContactModel, p: int
            ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Expected errors: position components (3 N,), contact forces beyond the positions (3 (C + K),),
    and the overlap floor of the pair model (C,) [m]."""
    eps = 2.0 * 10.0 ** (1 - p) / SQRT12
    ulp_x = unit_in_last_digit(inp.x, p)
    sig_x = np.maximum(ulp_x / SQRT12, 1e-300)
    a, b = inp.pair_owner[keep], inp.pair_other[keep]
    r_ab = inp.x[a] - inp.x[b] + inp.pair_shift[keep]
    n = r_ab / np.linalg.norm(r_ab, axis=1)[:, None]
    sd_pos = np.sqrt(np.sum(n**2 * (sig_x[a] ** 2 + sig_x[b] ** 2), axis=1))
    delta_floor = 0.1 * sd_pos
    F = inp.pair_force[keep]
    fm = np.linalg.norm(F, axis=1)
    de = np.maximum(inp.pair_overlap[keep], delta_floor)
    sd_d = np.sqrt(unit_in_last_digit(inp.d[a], p) ** 2 + unit_in_last_digit(inp.d[b], p) ** 2) / (2 * SQRT12)
    us = np.linalg.norm(st.U_ab - np.einsum("ij,ij->i", st.U_ab, n)[:, None] * n - np.cross(st.w, n), axis=1)
    slid = np.linalg.norm(st.xi, axis=1) == 0.0
    dir_err = np.minimum(1.0, (np.linalg.norm(st.U_ab, axis=1) + np.linalg.norm(st.w, axis=1))
                         * sd_pos / np.maximum(np.linalg.norm(r_ab, axis=1), 1e-300) / np.maximum(us, 1e-300))
    kN = (4.0 / 3.0) * np.sqrt(0.5 * st.dA * st.dB / (st.dA + st.dB)) * model.pair.Estar
    s_pair = np.sqrt((eps * fm) ** 2 + (model.pair.b * fm / de * sd_d) ** 2
                     + np.where(slid, model.pair.mu * fm * dir_err, 0.0) ** 2
                     + np.where(inp.pair_overlap[keep] < delta_floor, kN * delta_floor**model.pair.b, 0.0) ** 2)
    prel = inp.wall_prel
    pn = np.linalg.norm(prel, axis=1)
    wm = np.linalg.norm(inp.wall_force, axis=1)
    sd_w = np.sqrt(np.sum((prel / np.maximum(pn, 1e-300)[:, None] * unit_in_last_digit(prel, p)) ** 2, axis=1)
                   + (unit_in_last_digit(inp.wall_d, p) / 2) ** 2) / SQRT12
    dw = np.maximum(0.5 * inp.wall_d - pn, sd_w)
    s_wall = np.sqrt((eps * wm) ** 2 + (1.5 * wm / dw * sd_w) ** 2)
    scale = max(float(fm.max(initial=0.0)), float(wm.max(initial=0.0)), 1e-300)
    s_f = np.maximum(np.concatenate([s_pair, s_wall]), 1e-12 * scale)
    return sig_x.ravel(), np.repeat(s_f, 3), delta_floor


def build_problem(inp: Inputs, model: ContactModel, p: int, planar_axis: int | None = None
                  ) -> tuple[Problem, IntArray, IntArray]:
    """The reconciliation problem at write precision ``p``; also the kept records and the record -> pair map.

    In a 2-D case (``planar_axis``, OpenFOAM's empty direction) the out-of-plane position components stay
    as written and the out-of-plane force and in-plane torque components (round-off in OpenFOAM's own sums,
    not reproducible by any model) are left out of the constraints and the corrections."""
    keep, which = unique_pairs(inp.pair_owner, inp.pair_other)
    st = _pair_state(inp, keep, model)
    sig_x, sig_f, floor = _sigmas(inp, keep, st, model, p)
    n = inp.x.shape[0]
    g = np.concatenate([inp.f, inp.torque], axis=1).ravel()
    ulp_g = unit_in_last_digit(g, p)
    # a written 0 is exact; the floor (1e-6 of a unit in the last digit of the largest |f|, |torque|)
    # only keeps the system definite
    big = [float(np.abs(inp.f).max(initial=0.0)), float(np.abs(inp.torque).max(initial=0.0))]
    floor_g = np.tile(np.repeat([1e-6 * float(unit_in_last_digit(np.array(v or 1.0), p)) for v in big], 3), n)
    # OpenFOAM's f is a floating-point sum: its own round-off is ~ eps * sum |F_c| (this matters where
    # the true sum is ~0, e.g. the out-of-plane components of a 2-D case)
    absum = np.zeros((n, 6))
    for own, fo, lev in ((inp.pair_owner, inp.pair_force, 0.5 * inp.d[inp.pair_owner]),
                         (inp.wall_owner, inp.wall_force, 0.5 * inp.wall_d)):
        np.add.at(absum[:, :3], own, np.repeat(np.linalg.norm(fo, axis=1)[:, None], 3, 1))
        np.add.at(absum[:, 3:], own, np.repeat((lev * np.linalg.norm(fo, axis=1))[:, None], 3, 1))
    sig_g = np.maximum(np.maximum(ulp_g / SQRT12, floor_g), 8 * np.finfo(float).eps * absum.ravel())
    active = np.zeros(n, bool)
    active[inp.pair_owner] = True
    active[inp.pair_other] = True
    active[inp.wall_owner] = True
    rows = np.repeat(active, 6)
    if planar_axis is not None:
        ax = int(planar_axis)
        out = np.zeros(6, bool)
        out[ax] = True
        out[3 + np.array([k for k in range(3) if k != ax])] = True
        rows &= ~np.tile(out, n)
        sig_x = sig_x.reshape(n, 3).copy()
        sig_x[:, ax] = 1e-300
        sig_x = sig_x.ravel()
        sig_f = sig_f.reshape(-1, 3).copy()
        sig_f[:, ax] = 0.0
        sig_f = sig_f.ravel()
    lever = 0.5 * inp.wall_d[:, None] * inp.wall_prel / np.linalg.norm(inp.wall_prel, axis=1)[:, None]
    pb = Problem(n, inp.x.ravel().copy(), inp.pair_owner[keep], inp.pair_other[keep], inp.pair_shift[keep], st,
                 model.pair, floor, inp.wall_owner, inp.wall_force, inp.wall_torque, lever, g,
                 unit_in_last_digit(inp.x, p).ravel(), ulp_g, sig_x, sig_g, sig_f, rows, active)
    return pb, keep, which


# ---------------------------------------------------------------------------- solve
@dataclass
class Result:
    """Reconciled forces per record (same layout as the plain recovery) and the report."""

    pair_force: FloatArray
    pair_torque: FloatArray
    wall_force: FloatArray
    wall_torque: FloatArray
    report: dict[str, Any]


def _undetermined(pb: Problem, B: sp.csr_matrix) -> dict[str, int]:
    """How far the per-parcel sums determine the contact forces: equations, unknowns, rigid position
    modes (translations of a connected cluster, which change no force) and the number of contact-force
    combinations the sums leave free (at least unknowns - equations)."""
    active = pb.active
    n_act = int(active.sum())
    adj = sp.coo_matrix((np.ones(pb.c), (pb.a, pb.b)), shape=(pb.n, pb.n))
    ncomp, lab = csgraph.connected_components(adj, directed=False)
    clusters = int(np.unique(lab[active]).size) if n_act else 0
    n_unk = 3 * (pb.c + pb.k)
    return {"equations": 6 * n_act, "force_unknowns": n_unk, "position_unknowns": 3 * n_act,
            "rigid_position_modes": 3 * clusters, "undetermined_at_least": max(0, n_unk - 6 * n_act)}


def _refuse(where: Any, pb: Problem, what: str, k: int, value: float, limit: float, unit: str) -> ReconcileError:
    parcel = k // 6 if "sum" in what else k // 3
    return ReconcileError(where, f"cannot reconcile the recovered contact forces with the written f and torque: "
                                 f"parcel {parcel} needs its {what} changed by {value:.3g} {unit} (at most "
                                 f"{limit:g} expected if only the write precision were at fault); the contact "
                                 f"model, nSub or the collision records do not describe these data "
                                 f"(read with reconcile='off' to get the plain recovery)")


def solve(inp: Inputs, model: ContactModel, p: int, where: Any, planar_axis: int | None = None) -> Result:
    """Reconcile one written time at write precision ``p`` (significant digits); ``where`` names the data
    in errors. Raises :class:`ReconcileError` when the data cannot be reconciled within the precision."""
    pb, keep, which = build_problem(inp, model, p, planar_axis)
    idle = ~pb.active
    g6 = pb.g.reshape(-1, 6)
    if np.any(np.abs(g6[idle]) > 0):
        k = int(np.flatnonzero(np.any(np.abs(g6) > 0, axis=1) & idle)[0])
        raise ReconcileError(where, f"parcel {k} has a non-zero written f or torque but no contact record "
                                    f"(collision records missing? reconstructPar needs -lagrangianFields)")
    st, steps, pb = _continuation(pb)
    dF = st.uF * pb.sig_f
    dg = np.zeros(6 * pb.n)
    dg[pb.rows] = st.ug * pb.sig_g[pb.rows]
    F = st.F + dF[: 3 * pb.c].reshape(-1, 3)
    Fw = pb.wall_force + dF[3 * pb.c:].reshape(-1, 3)
    x = st.x.reshape(pb.n, 3)
    r_ab = x[pb.a] - x[pb.b] + pb.shift
    n = r_ab / np.linalg.norm(r_ab, axis=1)[:, None]
    nxF = np.cross(n, F)
    own_a = inp.pair_owner == pb.a[which]
    sign = np.where(own_a, 1.0, -1.0)[:, None]
    rad = np.where(own_a, pb.state.dA[which], pb.state.dB[which])
    rec_f = sign * F[which]
    rec_t = -0.5 * rad[:, None] * nxF[which]
    rec_wt = np.cross(pb.wall_lever, Fw)
    sums = np.zeros((pb.n, 6))
    for own, fo, to in ((inp.pair_owner, rec_f, rec_t), (inp.wall_owner, Fw, rec_wt)):
        np.add.at(sums[:, :3], own, fo)
        np.add.at(sums[:, 3:], own, to)
    target = (pb.g + dg).reshape(-1, 6)
    fs = max(float(np.abs(inp.f).max(initial=0.0)), 1e-300)
    ts = max(float(np.abs(inp.torque).max(initial=0.0)), 1e-300)
    shift = np.abs(st.x - pb.x0) / np.where(pb.ulp_x > 0, pb.ulp_x, np.inf)
    slack = np.abs(dg) / np.maximum(pb.ulp_g, SQRT12 * pb.sig_g)  # units of the last digit (or of round-off)
    model_corr = np.abs(st.uF)
    plain = np.concatenate([inp.pair_force[keep], inp.wall_force])
    final = np.concatenate([F, Fw])
    chg = np.linalg.norm(final - plain, axis=1)
    fscale = max(float(np.linalg.norm(plain, axis=1).max(initial=0.0)), 1e-300)
    report: dict[str, Any] = {
        "precision": p, "iterations": steps,
        "force_change_max": float(chg.max(initial=0.0)) / fscale,
        "force_change_rms": float(np.sqrt(np.mean(chg**2)) / max(np.sqrt(np.mean(np.sum(plain**2, 1))), 1e-300))
        if chg.size else 0.0,
        "position_shift_max_digits": float(shift.max(initial=0.0)),
        "model_correction_max": float(model_corr.max(initial=0.0)),
        "slack_max_digits": float(slack.max(initial=0.0)),
        "residual_force": float(np.abs(sums[:, :3] - target[:, :3]).max(initial=0.0)) / fs,
        "residual_torque": float(np.abs(sums[:, 3:] - target[:, 3:]).max(initial=0.0)) / ts,
        "check_force": float(np.abs(sums[:, :3] - inp.f).max(initial=0.0)) / fs,
        "check_torque": float(np.abs(sums[:, 3:] - inp.torque).max(initial=0.0)) / ts,
    }
    report.update(_undetermined(pb, st.B))
    for what, arr, limit, unit in (("sum (f, torque)", slack, SLACK_MAX, "units of its last written digit"),
                                   ("position", shift, SHIFT_MAX, "units of its last written digit"),
                                   ("contact force", model_corr, FORCE_MAX, "expected errors")):
        if arr.size and float(arr.max()) > limit:
            k = int(np.argmax(arr))
            if what == "contact force":
                k = int(np.r_[pb.a, pb.wall_owner][k // 3]) * 3
            raise _refuse(where, pb, what, k, float(arr.max()), limit, unit)
    if max(report["residual_force"], report["residual_torque"]) > RESID_MAX:
        raise ReconcileError(where, f"the reconciliation did not converge (residual "
                                    f"{max(report['residual_force'], report['residual_torque']):.2e})")
    return Result(rec_f, rec_t, Fw, rec_wt, report)
