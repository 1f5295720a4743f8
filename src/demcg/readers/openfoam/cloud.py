"""One written time of a kinematicCloud -> :class:`~demcg.snapshot.Snapshot`, with the contact forces
recovered exactly (see :mod:`.forces`)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...errors import InputError, ParameterError
from ...snapshot import Contacts, Particles, Snapshot, Walls, minimum_image
from .case import FoamCase, TimeEntry
from .forces import ContactModel, contact_model, pair_force, wall_force
from .lists import (
    as_labels,
    exists,
    find,
    open_list,
    parse_cloud_body,
    parse_field_field_body,
    parse_list_body,
    read_field_field,
    read_list,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

ID_STRIDE = 2**31  # particle id = origProcId * 2^31 + origId (labels are 32-bit)
NSUB_MAX = 64
FIT_PARCELS = 2000  # parcels (largest |f|) used to fit nSub when no log covers a time

_PAIR_FILES = ("collisionRecordsPairOrigProcOfOther", "collisionRecordsPairOrigIdOfOther",
               "collisionRecordsPairData")
_WALL_FILES = ("collisionRecordsWallPRel", "collisionRecordsWallData")


@dataclass
class RawCloud:
    """The parcel data of one time, merged over processors, in file order.

    Pair and wall records are flattened: ``pair_owner[k]`` is the row of the parcel holding record k,
    ``pair_other[k]`` the row of its partner (found by origProcId, origId).
    """

    source: Path
    orig_id: IntArray
    orig_proc: IntArray
    x: FloatArray
    d: FloatArray
    rho: FloatArray
    n_particle: FloatArray
    U: FloatArray
    L: FloatArray
    f: FloatArray | None
    torque: FloatArray | None
    pair_owner: IntArray
    pair_other: IntArray
    pair_xi: FloatArray
    wall_owner: IntArray
    wall_prel: FloatArray
    wall_xi: FloatArray
    nbytes: int = 0

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    @property
    def ids(self) -> IntArray:
        return self.orig_proc * ID_STRIDE + self.orig_id

    @property
    def mass(self) -> FloatArray:
        return self.n_particle * self.rho * np.pi / 6.0 * self.d**3

    @property
    def inertia(self) -> FloatArray:
        return 0.1 * self.mass * self.d**2


def _per_parcel(cdir: Path, name: str, width: int, n: int | None, required: bool, counter: list[int],
                labels: bool = False) -> NDArray[Any] | None:
    p = cdir / name
    if not exists(p):
        if required:
            raise InputError(p, "file is missing")
        return None
    fl = open_list(p)
    p = fl.path
    counter[0] += fl.nbytes
    if n is not None and fl.uniform and fl.count != n:  # check before expanding N{v}
        raise InputError(p, f"has {fl.count} entries but the other cloud files have {n}")
    a = parse_list_body(fl, width, labels)
    if n is not None and a.shape[0] != n:
        raise InputError(p, f"has {a.shape[0]} entries but the other cloud files have {n}")
    return a


def _positive(a: FloatArray, path: Path, what: str) -> FloatArray:
    """``a`` unchanged if every entry is > 0, else an :class:`InputError` naming the entry."""
    if a.size and not np.all(a > 0):
        k = int(np.argmin(a > 0))
        raise InputError(path, f"entry {k}: {what} {float(a[k])!r} is not positive")
    return a


def _real(p: Path) -> Path:
    """The file read for ``p`` (``p`` or ``p.gz``), for messages; ``p`` itself if neither exists."""
    return find(p) or p


def _check_orig_id(oid: FloatArray, cdir: Path) -> None:
    """Refuse a cloud whose origIds were all reset to -1 (v1912's foamFormatConvert does that)."""
    if oid.size and np.all(oid == -1):
        records = exists(cdir / _PAIR_FILES[1])
        raise InputError(_real(cdir / "origId"),
                         f"origId is -1 for all {oid.size} parcels, as v1912's foamFormatConvert rewrites it: the "
                         "parcels cannot be identified" + (" and the collision records, which name their partners "
                                                           "by origId, cannot be matched" if records else "")
                         + "; read the solver's own output (demcg reads writeFormat binary and .gz files directly)")


def _read_dir(cdir: Path, case: FoamCase, time_dir: Path) -> dict[str, Any]:
    """Arrays of one cloud directory (one processor)."""
    counter = [0]
    if not any(f.is_file() for f in cdir.iterdir()):  # OpenFOAM leaves the directory empty for 0 parcels
        z3 = np.zeros((0, 3))
        zi = np.zeros(0, np.int64)
        return {"x": z3, "n": 0, "orig_id": zi, "orig_proc": zi, "d": np.zeros(0), "rho": np.zeros(0),
                "n_particle": np.zeros(0), "U": z3, "L": z3, "f": z3, "torque": z3, "pair_counts": zi,
                "pair_proc": zi, "pair_id": zi, "pair_xi": z3, "wall_counts": zi, "wall_prel": z3,
                "wall_xi": z3, "nbytes": 0}
    if exists(cdir / "positions"):
        x, _ = _cloud_file(cdir / "positions", 4, counter)
    elif exists(cdir / "coordinates"):
        bary, labels = _cloud_file(cdir / "coordinates", 7, counter)
        x = _coordinates_to_positions(case, time_dir, _real(cdir / "coordinates"), bary, labels)
    else:
        raise InputError(cdir / "positions", "file is missing (and no coordinates file either)")
    n = x.shape[0]

    def get(name: str, width: int = 1, required: bool = True, labels: bool = False) -> NDArray[Any] | None:
        return _per_parcel(cdir, name, width, n, required, counter, labels)

    out: dict[str, Any] = {"x": x, "n": n}
    oid = get("origId", labels=True)
    assert oid is not None
    _check_orig_id(oid[:, 0], cdir)
    out["orig_id"] = as_labels(oid[:, 0], _real(cdir / "origId"), "origId")
    op = get("origProcId", required=False, labels=True)
    out["orig_proc"] = np.zeros(n, np.int64) if op is None else as_labels(op[:, 0], _real(cdir / "origProcId"),
                                                                           "origProcId")
    d = get("d")
    assert d is not None
    out["d"] = _positive(d[:, 0], _real(cdir / "d"), "diameter")
    rho = get("rho", required=False)
    if rho is None:
        rho0 = case.cloud_properties.get("constantProperties", {}).get("rho0")
        if rho0 is None:
            raise InputError(cdir / "rho", "file is missing and constantProperties has no rho0")
        try:
            out["rho"] = _positive(np.full(n, float(rho0)), case.root / "constant" / f"{case.cloud}Properties",
                                   "rho0")
        except (TypeError, ValueError):
            raise InputError(case.root / "constant" / f"{case.cloud}Properties",
                             f"constantProperties rho0 {rho0!r} is not a number") from None
    else:
        out["rho"] = _positive(rho[:, 0], _real(cdir / "rho"), "density")
    npart = get("nParticle", required=False)
    out["n_particle"] = np.ones(n) if npart is None else _positive(npart[:, 0], _real(cdir / "nParticle"),
                                                                   "nParticle")
    out["U"] = get("U", 3)
    L = get("angularMomentum", 3, required=False)
    out["L"] = np.zeros((n, 3)) if L is None else L
    out["f"] = get("f", 3, required=False)
    out["torque"] = get("torque", 3, required=False)

    def ff(name: str, width: int) -> tuple[IntArray, NDArray[Any]] | None:
        p = cdir / name
        if not exists(p):
            return None
        fl = open_list(p)
        p = fl.path
        counter[0] += fl.nbytes
        c, v = parse_field_field_body(fl, width, labels=width == 1)
        if c.size != n:
            raise InputError(p, f"has {c.size} entries but the other cloud files have {n}")
        return c, v

    pairs = [ff(nm, 1 if "Data" not in nm else 3) for nm in _PAIR_FILES]
    if any(p is not None for p in pairs):
        missing = [nm for nm, p in zip(_PAIR_FILES, pairs, strict=True) if p is None]
        if missing:
            raise InputError(cdir / missing[0], "file is missing (the other pair collision records exist)")
        c0 = pairs[0][0]  # type: ignore[index]
        for nm, p in zip(_PAIR_FILES[1:], pairs[1:], strict=True):
            if not np.array_equal(p[0], c0):  # type: ignore[index]
                raise InputError(_real(cdir / nm), f"record counts per parcel disagree with {_PAIR_FILES[0]}")
        out["pair_counts"] = c0
        out["pair_proc"] = as_labels(pairs[0][1][:, 0], _real(cdir / _PAIR_FILES[0]), "origProcId")  # type: ignore[index]
        out["pair_id"] = as_labels(pairs[1][1][:, 0], _real(cdir / _PAIR_FILES[1]), "origId")  # type: ignore[index]
        out["pair_xi"] = pairs[2][1]  # type: ignore[index]
    else:
        out["pair_counts"] = np.zeros(n, np.int64)
        out["pair_proc"] = np.zeros(0, np.int64)
        out["pair_id"] = np.zeros(0, np.int64)
        out["pair_xi"] = np.zeros((0, 3))
    walls = [ff(nm, 3) for nm in _WALL_FILES]
    if any(w is not None for w in walls):
        missing = [nm for nm, w in zip(_WALL_FILES, walls, strict=True) if w is None]
        if missing:
            raise InputError(cdir / missing[0], "file is missing (the other wall collision records exist)")
        if not np.array_equal(walls[0][0], walls[1][0]):  # type: ignore[index]
            raise InputError(_real(cdir / _WALL_FILES[1]), f"record counts per parcel disagree with {_WALL_FILES[0]}")
        out["wall_counts"] = walls[0][0]  # type: ignore[index]
        out["wall_prel"] = walls[0][1]  # type: ignore[index]
        out["wall_xi"] = walls[1][1]  # type: ignore[index]
    else:
        out["wall_counts"] = np.zeros(n, np.int64)
        out["wall_prel"] = np.zeros((0, 3))
        out["wall_xi"] = np.zeros((0, 3))
    out["nbytes"] = counter[0]
    return out


def _cloud_file(p: Path, width: int, counter: list[int]) -> tuple[FloatArray, NDArray[Any]]:
    """Scalars and labels of a ``positions`` / ``coordinates`` file (see :func:`.lists.parse_cloud_body`)."""
    fl = open_list(p)
    counter[0] += fl.nbytes
    return parse_cloud_body(fl, width)


def _coordinates_to_positions(case: FoamCase, time_dir: Path, path: Path, bary: FloatArray, labels: NDArray[Any]
                              ) -> FloatArray:
    """Cartesian positions from barycentric coordinates via the mesh's tet decomposition."""
    hint = ("set InfoSwitches { writeLagrangianPositions 1; } in system/controlDict and rerun "
            "(or write positions with the OpenFOAM tools)")
    try:
        mesh = case.processor_mesh(time_dir)
        if exists(time_dir / "polyMesh" / "points"):  # moving / changing mesh
            raise InputError(path, f"the mesh changes with time; cannot convert coordinates: {hint}")
        if np.any(mesh.tet_base_points < 0):
            raise InputError(path, f"mesh has faces without a valid tet base point; cannot convert coordinates: {hint}")
        lab = labels.astype(np.int64)
        return mesh.barycentric_to_points(bary, lab[:, 0], lab[:, 1], lab[:, 2])
    except InputError as exc:
        if "writeLagrangianPositions" in str(exc):
            raise
        raise InputError(path, f"no positions file and the coordinates cannot be converted ({exc}): {hint}") from None


def _match_partners(proc: IntArray, oid: IntArray, pproc: IntArray, pid: IntArray
                    ) -> tuple[IntArray, NDArray[np.bool_], tuple[int, int] | None]:
    """Row of every record's partner (by origProcId, origId), the mask of records whose partner does not
    exist, and the first duplicated (origProcId, origId) or None.

    Dense ids (every case OpenFOAM writes: origId counts from 0 per processor) use a lookup table, O(N);
    others a sort.
    """
    n = proc.size
    if n == 0:
        return np.zeros(pproc.size, np.int64), np.ones(pproc.size, bool), None
    span = int(oid.max()) + 1
    size = (int(proc.max()) + 1) * span
    if size <= 4 * n + 1024:
        table = np.full(size, -1, np.int64)
        keys = proc * span + oid
        table[keys] = np.arange(n)
        if np.count_nonzero(table >= 0) != n:  # a key was written twice
            seen = np.zeros(size, np.int64)
            np.add.at(seen, keys, 1)
            k = int(np.argmax(seen > 1))
            return np.zeros(0, np.int64), np.zeros(0, bool), (k // span, k % span)
        ok = (pproc <= proc.max()) & (pid < span)
        rows = table[np.where(ok, pproc * span + pid, 0)]
        return np.maximum(rows, 0), ~ok | (rows < 0), None
    keys = proc * ID_STRIDE + oid
    order = np.argsort(keys, kind="stable")
    sk = keys[order]
    if np.any(sk[1:] == sk[:-1]):
        k = int(sk[1:][sk[1:] == sk[:-1]][0])
        return np.zeros(0, np.int64), np.zeros(0, bool), (k // ID_STRIDE, k % ID_STRIDE)
    pkeys = pproc * ID_STRIDE + pid
    pos = np.minimum(np.searchsorted(sk, pkeys), n - 1)
    return order[pos].astype(np.int64), sk[pos] != pkeys, None


def read_raw(case: FoamCase, e: TimeEntry) -> RawCloud:
    """Read and merge the cloud files of one output time."""
    if case.decomposed:  # every processor writes every time; a missing one is still being written
        for proc in case.processors:
            if not (proc / e.name).is_dir():
                raise InputError(proc / e.name, "time directory is missing on this processor while the others "
                                                "have it (still being written?)")
    parts = []
    for tdir in e.dirs:
        cdir = tdir / "lagrangian" / case.cloud
        if not cdir.is_dir():
            continue
        parts.append((cdir, _read_dir(cdir, case, tdir)))
    if not parts:
        raise InputError(e.dirs[0] / "lagrangian" / case.cloud, "cloud directory is missing")
    source = parts[0][0] if len(parts) == 1 else case.root / e.name

    def cat(key: str) -> Any:
        return parts[0][1][key] if len(parts) == 1 else np.concatenate([p[key] for _, p in parts])

    x = cat("x")
    n = x.shape[0]
    f_parts = [p["f"] for _, p in parts]
    t_parts = [p["torque"] for _, p in parts]
    f = cat("f") if all(a is not None for a in f_parts) else None
    tq = cat("torque") if all(a is not None for a in t_parts) else None
    orig_id, orig_proc = cat("orig_id"), cat("orig_proc")
    pair_counts = cat("pair_counts")
    pair_owner = np.repeat(np.arange(n), pair_counts)
    pair_proc, pair_id = cat("pair_proc"), cat("pair_id")
    pair_other, bad, dup = _match_partners(orig_proc, orig_id, pair_proc, pair_id)
    if dup is not None:
        where = _real(parts[0][0] / "origId") if len(parts) == 1 else source
        raise InputError(where, f"two parcels have the same (origProcId, origId) = ({dup[0]}, {dup[1]})")
    if np.any(bad):
        k = int(np.argmax(bad))
        owner = int(pair_owner[k])
        pdir = parts[0][0]
        raise InputError(_real(pdir / "collisionRecordsPairOrigIdOfOther"),
                         f"parcel (origProcId {orig_proc[owner]}, origId {orig_id[owner]}) has a contact record with "
                         f"(origProcId {pair_proc[k]}, origId {pair_id[k]}), which does not exist")
    nbytes = sum(int(p["nbytes"]) for _, p in parts)
    return RawCloud(source, orig_id, orig_proc, x, cat("d"), cat("rho"), cat("n_particle"), cat("U"), cat("L"),
                    f, tq, pair_owner.astype(np.int64), pair_other, cat("pair_xi"),
                    np.repeat(np.arange(n), cat("wall_counts")).astype(np.int64), cat("wall_prel"),
                    cat("wall_xi"), nbytes)


# ---------------------------------------------------------------------------- walls
def assign_walls(case: FoamCase, sites: FloatArray, faces: bool = False) -> IntArray:
    """Index into ``case.wall_patches`` of the wall each contact site lies on.

    With ``faces=True`` return the mesh face index (the nearest wall face) instead.
    """
    names = case.wall_patches
    k = sites.shape[0]
    if (len(names) <= 1 and not faces) or k == 0 or not names:
        return np.zeros(k, np.int64) if names else -np.ones(k, np.int64)
    mesh = case.mesh
    p = mesh.points
    fctr, _ = mesh.face_centres_areas
    tri_a, tri_b, tri_c, tri_w, tri_f = [], [], [], [], []
    for wi, name in enumerate(names):
        patch = next(pp for pp in case.patches if pp.name == name)
        for fidx in range(patch.start, patch.start + patch.size):
            fp = mesh.face(fidx)
            for q in range(fp.size):
                tri_a.append(fctr[fidx])
                tri_b.append(p[fp[q]])
                tri_c.append(p[fp[(q + 1) % fp.size]])
                tri_w.append(wi)
                tri_f.append(fidx)
    if not tri_a:
        raise InputError(case.mesh.dir / "boundary", f"the cloud has wall contacts but the wall patches "
                                                     f"({', '.join(names)}) have no faces")
    A, B, C = np.array(tri_a), np.array(tri_b), np.array(tri_c)
    W = np.array(tri_f if faces else tri_w, np.int64)
    out = np.empty(k, np.int64)
    for s0 in range(0, k, 256):
        s = sites[s0 : s0 + 256]
        out[s0 : s0 + 256] = W[np.argmin(_point_triangle_dist2(s, A, B, C), axis=1)]
    return out


def flat_sites(case: FoamCase, raw: RawCloud) -> NDArray[np.bool_]:
    """True for wall records whose contact vector is along the normal of the nearest wall face ("flat"
    sites of ``PairCollision::wallInteraction``; edges and corners are "sharp", without cohesion)."""
    sites = raw.x[raw.wall_owner] + raw.wall_prel
    fidx = assign_walls(case, sites, faces=True)
    _, areas = case.mesh.face_centres_areas
    nf = areas[fidx] / np.linalg.norm(areas[fidx], axis=1, keepdims=True)
    pr = raw.wall_prel / np.linalg.norm(raw.wall_prel, axis=1, keepdims=True)
    return np.abs(np.einsum("ij,ij->i", nf, pr)) > 1.0 - 1e-8


def _point_triangle_dist2(P: FloatArray, A: FloatArray, B: FloatArray, C: FloatArray) -> FloatArray:
    """Squared distances (S, T) from points to triangles (projection clamped to the triangle)."""
    p = P[:, None, :]
    e0, e1 = (B - A)[None], (C - A)[None]
    v = p - A[None]
    d00 = np.sum(e0 * e0, -1)
    d01 = np.sum(e0 * e1, -1)
    d11 = np.sum(e1 * e1, -1)
    d20 = np.sum(v * e0, -1)
    d21 = np.sum(v * e1, -1)
    den = d00 * d11 - d01 * d01
    with np.errstate(invalid="ignore", divide="ignore"):
        bv = np.clip((d11 * d20 - d01 * d21) / den, 0, 1)
        bw = np.clip((d00 * d21 - d01 * d20) / den, 0, 1)
    s = bv + bw
    over = s > 1
    bv = np.where(over, bv / np.where(over, s, 1), bv)
    bw = np.where(over, bw / np.where(over, s, 1), bw)
    q = A[None] + bv[..., None] * e0 + bw[..., None] * e1
    d2 = np.sum((p - q) ** 2, -1)
    return np.where(np.isfinite(d2), d2, np.inf)


# ---------------------------------------------------------------------------- forces
@dataclass
class Recovered:
    """Per-record contact forces of one time (on the record's owner parcel)."""

    pair_force: FloatArray
    pair_torque: FloatArray
    pair_branch: FloatArray
    pair_overlap: FloatArray
    wall_force: FloatArray
    wall_torque: FloatArray
    wall_index: IntArray

    def per_parcel(self, raw: RawCloud) -> tuple[FloatArray, FloatArray]:
        """Summed force and torque per parcel (pair + wall) [N], [N m]."""
        f = np.zeros((raw.n, 3))
        t = np.zeros((raw.n, 3))
        np.add.at(f, raw.pair_owner, self.pair_force)
        np.add.at(t, raw.pair_owner, self.pair_torque)
        np.add.at(f, raw.wall_owner, self.wall_force)
        np.add.at(t, raw.wall_owner, self.wall_torque)
        return f, t


def recover(raw: RawCloud, case: FoamCase, model: ContactModel, dt_s: float, half_kick: bool = True,
            wall_index: IntArray | None = None) -> Recovered:
    """Recompute every pair and wall record's force as OpenFOAM did in the last collision pass.

    ``dt_s`` is the collision sub-step [s]; ``half_kick=False`` uses the written velocities directly
    (wrong by half a kick; only for demonstrating that the correction matters).
    """
    m = raw.mass
    if raw.pair_owner.size + raw.wall_owner.size and (raw.f is None or raw.torque is None):
        missing = "f" if raw.f is None else "torque"
        raise InputError(raw.source / missing, "file is missing; the half-kick correction of U needs it")
    U, L = raw.U, raw.L
    if half_kick and raw.f is not None and raw.torque is not None:
        U = U - 0.5 * dt_s * raw.f / m[:, None]
        L = L - 0.5 * dt_s * raw.torque
    om = L / (0.1 * m * raw.d**2)[:, None]
    a, b = raw.pair_owner, raw.pair_other
    r_ab = minimum_image(raw.x[a] - raw.x[b], case.bounds[1] - case.bounds[0], case.periodic)
    pf, pt, pdelta = pair_force(r_ab, raw.d[a], raw.d[b], m[a], m[b], U[a], U[b], om[a], om[b], raw.pair_xi,
                                model.pair, raw.n_particle[a], raw.n_particle[b])
    w = raw.wall_owner
    widx = assign_walls(case, raw.x[w] + raw.wall_prel) if wall_index is None else wall_index
    names = case.wall_patches
    if w.size and not names:
        raise InputError(case.mesh.dir / "boundary", "wall contact records exist but the mesh has no wall patch")
    coeffs = [model.walls[nm] for nm in names]

    def per(attr: str) -> FloatArray:
        vals = np.array([getattr(c, attr) for c in coeffs] or [0.0])
        return vals[np.maximum(widx, 0)]

    uw_tab = np.array([case.wall_velocity[nm] for nm in names] or [np.zeros(3)])
    d_eff = None
    if model.wall_use_equivalent_size:
        d_eff = raw.d[w] * np.cbrt(raw.n_particle[w] * model.wall_volume_factor)
    coh = per("cohesion")
    if np.any(coh != 0.0):
        coh = np.where(flat_sites(case, raw), coh, 0.0)
    wf, wt, _ = wall_force(raw.wall_prel, raw.d[w], m[w], U[w], om[w], raw.wall_xi, uw_tab[np.maximum(widx, 0)],
                           per("Estar"), per("Gstar"), per("alpha"), per("b"), per("mu"), coh, d_eff)
    return Recovered(pf, pt, r_ab, pdelta, wf, wt, widx)


def _rel_err(s: FloatArray, f: FloatArray) -> float:
    scale = float(np.abs(f).max()) if f.size else 0.0
    if scale == 0.0:
        return 0.0 if not s.size or float(np.abs(s).max()) == 0.0 else float("inf")
    return float(np.abs(s - f).max() / scale)


def _subset(raw: RawCloud, m: int) -> tuple[RawCloud, NDArray[np.bool_]]:
    """The ``m`` parcels with the largest |f| (all if fewer) with all their records, and their mask.

    All parcel arrays are kept (partners need their own state and f for the half kick); only the record
    lists shrink to those of the selected parcels.
    """
    sel = np.ones(raw.n, bool)
    if raw.f is None or raw.n <= m:
        return raw, sel
    sel[:] = False
    sel[np.argsort(-np.linalg.norm(raw.f, axis=1))[:m]] = True
    pk = sel[raw.pair_owner]
    wk = sel[raw.wall_owner]
    sub = RawCloud(raw.source, raw.orig_id, raw.orig_proc, raw.x, raw.d, raw.rho, raw.n_particle, raw.U, raw.L,
                   raw.f, raw.torque, raw.pair_owner[pk], raw.pair_other[pk], raw.pair_xi[pk], raw.wall_owner[wk],
                   raw.wall_prel[wk], raw.wall_xi[wk], raw.nbytes)
    return sub, sel


def fit_nsub(case: FoamCase, e: TimeEntry, raw: RawCloud, model: ContactModel) -> tuple[int, float]:
    """The nSub (1 ... NSUB_MAX) whose recovered forces reproduce the stored ``f`` best, and that error."""
    assert raw.f is not None
    dt = case.delta_t(e)
    sub, sel = _subset(raw, FIT_PARCELS)
    widx = assign_walls(case, sub.x[sub.wall_owner] + sub.wall_prel)
    best, best_err = 1, float("inf")
    for k in range(1, NSUB_MAX + 1):
        s, _ = recover(sub, case, model, dt / k, wall_index=widx).per_parcel(sub)
        err = _rel_err(s[sel], raw.f[sel])
        if err < best_err:
            best, best_err = k, err
    return best, best_err


def resolve_nsub(case: FoamCase, e: TimeEntry, raw: RawCloud, model: ContactModel, nsub: int | None
                 ) -> tuple[int, str]:
    """nSub of the step that ended at ``e``: given, from the log, or fitted to OpenFOAM's ``f``."""
    if nsub is not None:
        if int(nsub) < 1:
            raise ParameterError(f"nsub must be >= 1, got {nsub}")
        return int(nsub), "given"
    n = case.nsub_from_log(e)
    if n is not None:
        return n, "log"
    if raw.f is None or raw.pair_owner.size + raw.wall_owner.size == 0:
        return 1, "default"
    best, best_err = fit_nsub(case, e, raw, model)
    warnings.warn(f"{case.root}: no solver log covers time {e.name}; nSub = {best} fitted to the stored f "
                  f"(max relative deviation {best_err:.1e})", stacklevel=3)
    return best, "fit"


def force_check(case: FoamCase, e: TimeEntry, nsub: int | None = None, half_kick: bool = True,
                reconcile: str | bool | None = "off") -> dict[str, Any]:
    """Recovered per-parcel force sums vs OpenFOAM's own ``f`` at one time.

    Returns a dict with ``sum`` (N, 3), ``f`` (N, 3), ``rel`` = max|sum - f| / max|f|, ``nsub``,
    ``nsub_source``, ``dt_s`` and ``meta`` (the ``force_*`` metadata of :mod:`.check`; with ``reconcile``
    auto/on it includes the reconciliation's report, and ``sum``/``torque_sum`` are then the reconciled
    sums).
    """
    from .check import check_and_reconcile, check_mode

    mode = check_mode(reconcile)
    raw = read_raw(case, e)
    model = contact_model(case.cloud_properties, case.wall_patches, case.root / "constant" / f"{case.cloud}Properties")
    n, src = resolve_nsub(case, e, raw, model, nsub)
    dt_s = case.delta_t(e) / n
    rec = recover(raw, case, model, dt_s, half_kick=half_kick)
    if raw.f is None:
        raise InputError(raw.source / "f", "file is missing; cannot check the forces")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the caller prints the check itself
        rec2, meta = check_and_reconcile(case, e, raw, rec, model, dt_s, (n, src), mode,
                                         lambda: fit_nsub(case, e, raw, model))
    s, tq = rec.per_parcel(raw)
    s2, tq2 = rec2.per_parcel(raw)
    return {"time": case.exact_time(e), "name": e.name, "sum": s2, "f": raw.f, "torque_sum": tq2,
            "torque": raw.torque, "rel": _rel_err(s, raw.f),
            "rel_torque": _rel_err(tq, raw.torque) if raw.torque is not None else None,
            "nsub": n, "nsub_source": src, "dt_s": dt_s, "n": raw.n, "meta": meta,
            "n_off_1e-8": int(np.sum(np.abs(s - raw.f).max(axis=1) > 1e-8 * np.abs(raw.f).max())),
            "n_off_1e-3": int(np.sum(np.abs(s - raw.f).max(axis=1) > 1e-3 * np.abs(raw.f).max()))}


def to_snapshot(case: FoamCase, e: TimeEntry, nsub: int | None = None, reconcile: str | bool | None = "auto"
                ) -> Snapshot:
    """Build the snapshot of one output time; ``reconcile`` (auto, on, off): see :mod:`.check`."""
    from .check import check_and_reconcile, check_mode

    mode = check_mode(reconcile)
    raw = read_raw(case, e)
    if raw.n and np.any(raw.n_particle != 1.0):
        raise InputError(raw.source / "nParticle",
                         "parcels with nParticle != 1 (coarse-grained parcels) are not supported")
    bounds = case.bounds
    period = bounds[1] - bounds[0]
    m = raw.mass
    meta: dict[str, Any] = {"cloud": case.cloud, "time_name": e.name, "decomposed": case.decomposed,
                            "deltaT": case.delta_t(e), "n_pair_records": int(raw.pair_owner.size)}
    npairs = raw.pair_owner.size + raw.wall_owner.size
    if npairs:
        model = contact_model(case.cloud_properties, case.wall_patches,
                              case.root / "constant" / f"{case.cloud}Properties")
        n, src = resolve_nsub(case, e, raw, model, nsub)
        dt_s = case.delta_t(e) / n
        rec = recover(raw, case, model, dt_s)
        rec, fmeta = check_and_reconcile(case, e, raw, rec, model, dt_s, (n, src), mode,
                                         lambda: fit_nsub(case, e, raw, model))
        meta.update(fmeta)
        meta.update(model.as_metadata())
        meta.update({"nSub": n, "nSub_source": src, "dt_s": dt_s})
        a, b = raw.pair_owner, raw.pair_other
        # each pair once: keep i<j, plus records whose reverse is missing
        fwd = a * max(raw.n, 1) + b
        rev = b * max(raw.n, 1) + a
        has_rev = np.isin(fwd, rev)
        keep = (a < b) | ~has_rev
        keep &= a != b
        ci, cj = a[keep], b[keep]
        br = rec.pair_branch[keep]
        nrm = np.linalg.norm(br, axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = np.where(nrm > 0, br / nrm, 0.0)
        contacts = Contacts(ci, cj, rec.pair_force[keep], br, raw.x[ci] - 0.5 * raw.d[ci, None] * unit)
        w = raw.wall_owner
        point = raw.x[w] + raw.wall_prel
        walls = Walls(w, rec.wall_force, point, -raw.wall_prel, rec.wall_index)
    else:
        contacts, walls = Contacts.empty(), Walls.empty()
        if raw.f is not None and np.any(raw.f != 0):
            from .check import no_records

            meta.update(no_records(case, e, raw, mode))
        if case.nsub_from_log(e) is not None:
            meta["nSub"] = case.nsub_from_log(e)
    om = raw.L / np.where(m > 0, 0.1 * m * raw.d**2, 1.0)[:, None]
    particles = Particles(raw.ids, raw.x, raw.U, om, raw.d, m, raw.rho, np.zeros(raw.n, bool))
    snap = Snapshot(time=case.exact_time(e), particles=particles, contacts=contacts, walls=walls,
                    bounds=bounds, periodic=case.periodic, dim=case.dim, empty_axis=case.empty_axis,
                    gravity=case.gravity, source=str(raw.source), format="openfoam",
                    wall_names=tuple(case.wall_patches), metadata=meta)
    del period
    return snap.validate()


__all__ = ["RawCloud", "read_raw", "recover", "force_check", "to_snapshot", "assign_walls", "read_list",
           "read_field_field"]
