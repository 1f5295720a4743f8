"""One :class:`~demcg.snapshot.Snapshot` from a particle block and the contact blocks of its time step.

The steps of :func:`build`, each a function here: the particle columns by our names (:class:`_Columns`),
ids, positions (wrapped into periodic boxes), size and mass, velocities, types and fixed flags, rows
sorted by id; then the per-atom extras and stresses kept in the metadata, the pair contacts, the wall
contacts (``dump local`` or LAMMPS's per-atom ``fix wall/gran ... contacts`` columns), the snapshot.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...errors import InputError, ParameterError
from ...fields.vocab import UNIT_SYSTEMS
from ...snapshot import Contacts, Particles, Snapshot, Walls, minimum_image
from ..fixed import fixed_mask
from ..script import Script
from .balance import BalanceWarnings, check_balance, missing_walls, zero_force_rows
from .columns import PARTICLE_NAMES, local_schema, wall_fix_columns
from .dump import DumpBlock
from .local import LocalIndex
from .series import DumpSeries

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Periodic = tuple[bool, bool, bool]

__all__ = ["build"]


def build(block: DumpBlock, ser: DumpSeries, loc: LocalIndex, opts: dict[str, Any], time: float,
          said: BalanceWarnings | None = None) -> Snapshot:
    """The snapshot of particle ``block`` at ``time`` [s] (options: see the package docstring); its force-balance
    warning collected in ``said`` (see :class:`~demcg.readers.lammps.balance.BalanceWarnings`), else said at once."""
    assert block.data is not None
    c = _Columns(block, dict(opts.get("columns") or {}))
    notes: list[str] = []
    ids = _ids(c)
    pos = _positions(c)
    diam, mass, rho = _size_and_mass(c, opts)
    vel, om = _motion(c, mass, diam, notes)
    types, fixed, fixed_by = _types_and_fixed(c, ids, vel, ser, opts)
    # sort rows by id so that indices are stable across snapshots
    order = _id_order(ids, block)
    rows = _IdRows(ids[order], block)
    particles = Particles(rows.ids, pos[order], vel[order], om[order], diam[order], mass[order], rho[order],
                          fixed[order])
    meta = _time_meta(block, ser, types[order], notes)
    if fixed_by is not None:
        meta["fixed_by"] = fixed_by
    per_atom_walls = _per_atom_meta(c, order, ser.script, meta)
    lo, hi, periodic = block.lo, block.hi, block.periodic

    contacts = Contacts.empty()
    cblock = None if loc.opts.get("contacts") is False else loc.find("pair", block.timestep)
    overlap = None
    if cblock is not None:
        contacts, overlap = _pairs(cblock, loc, particles, rows, lo, hi, periodic)
        meta["contact_file"] = str(cblock.path)
    elif loc.files["pair"]:
        notes.append(f"no pair contact block for step {block.timestep}")
    zeroed = 0
    if overlap is not None:
        meta["contact_overlap"] = overlap
        dead = zero_force_rows(contacts.force, overlap)
        zeroed = int(np.count_nonzero(dead))
        if zeroed:  # flagged, never silently used as zero forces: see balance.check_balance's warning
            meta["contact_zero_force"] = zeroed
            meta["contact_untrusted"] = np.nonzero(dead)[0]

    walls, wall_names, wblock = _walls(block, loc, per_atom_walls, c.data[order], particles, rows, meta, notes)
    if notes:
        meta["notes"] = notes
    program, meta["program_from"] = _program(block, cblock, ser)
    meta["unit_system"], meta["units"] = _unit_system(block, ser, opts)
    gravity = opts.get("gravity")
    g = np.asarray(gravity, float).reshape(3) if gravity is not None else ser.script.gravity
    absent = None if loc.opts.get("walls") is False else missing_walls(
        ser.script.fixes, set(wall_names) if wblock is None or wblock.kind == "ATOMS" else set(),
        wblock is not None and wblock.kind == "ENTRIES")
    if absent:
        meta["walls_missing"] = absent
    per_atom = meta["per_atom"]
    total = np.column_stack([per_atom[k] for k in ("fx", "fy", "fz")]) if all(
        k in per_atom for k in ("fx", "fy", "fz")) else None
    meta.update(check_balance(particles, contacts, walls, g, total, zeroed, absent, str(block.path), time, said))
    snap = Snapshot(time=float(time), particles=particles, contacts=contacts, walls=walls,
                    bounds=np.array([lo, hi]), periodic=periodic, dim=3, gravity=g, source=str(block.path),
                    format=program, wall_names=tuple(wall_names), metadata=meta,
                    atom_stress=_atom_stress(meta, ser.script))
    return snap.validate()


def _program(block: DumpBlock, cblock: DumpBlock | None, ser: DumpSeries) -> tuple[str, str]:
    """Which program wrote the dump ("lammps" or "liggghts") and how that is known, in words."""
    sc = ser.script
    if sc.program is not None and sc.files:
        return sc.program, f"the log / input script {sc.files[0].name}"
    if cblock is not None and len(cblock.columns) == 16:
        return "liggghts", "the 16 columns of a compute pair/gran/local dump"
    if block.units is not None:
        return "lammps", "the dump's ITEM: UNITS (LIGGGHTS does not write it)"
    if block.full_precision_box:
        return "lammps", "the dump's box bounds written as %-1.16e (LAMMPS; LIGGGHTS writes %g)"
    return "liggghts", "the dump's box bounds written as %g (LIGGGHTS; current LAMMPS writes %-1.16e)"


def _unit_system(block: DumpBlock, ser: DumpSeries, opts: dict[str, Any]) -> tuple[str, str]:
    """The run's unit system (LAMMPS ``units`` style: si, cgs, lj, real, metal, micro, nano, electron) and
    where it comes from: ``unit_system=``, the dump's ITEM: UNITS, the log's / input's ``units`` command (a
    log without one: LAMMPS's default lj), else SI assumed (said so)."""
    given = opts.get("unit_system")
    system, how = None, ""
    if given is not None:
        system, how = str(given).lower(), "given (unit_system=)"
    elif block.units is not None:
        system, how = block.units, "the dump's ITEM: UNITS"
    elif ser.script.units is not None:
        system, how = ser.script.units, str(ser.script.units_from)
    if system is None:
        return "si", "si assumed: no log or input script with a units command next to the dumps (unit_system= says)"
    if (system not in UNIT_SYSTEMS or system == "dimensionless") and given is None:
        culprit = block.path if block.units is not None else (ser.script.units_file or block.path)
        raise InputError(culprit, f"unknown LAMMPS unit system {system!r} ({how}); known: "
                                     f"{', '.join(k for k in UNIT_SYSTEMS if k != 'dimensionless')}")
    if system not in UNIT_SYSTEMS or system == "dimensionless":
        raise ParameterError(f"unknown LAMMPS unit system {system!r} ({how}); known: "
                             f"{', '.join(k for k in UNIT_SYSTEMS if k != 'dimensionless')}")
    return system, f"{system} ({how})"


# ----------------------------------------------------------------------------------------- particles
class _Columns:
    """The columns of a particle block by our names (``columns=`` maps ours to the file's), noting the used ones."""

    def __init__(self, block: DumpBlock, user: dict[str, Any]) -> None:
        assert block.data is not None
        self.block = block
        self.data: FloatArray = block.data
        self.colidx = {c: k for k, c in enumerate(block.columns)}
        for ours, theirs in user.items():
            if theirs not in self.colidx:
                raise InputError(block.path, f"column {theirs!r} (given for {ours!r}) is not in the header",
                                 block.line - 1)
        self.cmap: dict[str, int] = {n: self.colidx[n] for n in PARTICLE_NAMES if n in self.colidx}
        self.cmap.update({ours: self.colidx[theirs] for ours, theirs in user.items()})
        self.used: set[int] = set()

    def __contains__(self, name: str) -> bool:
        return name in self.cmap

    def col(self, name: str) -> FloatArray:
        """The column of our ``name`` (marked used)."""
        self.used.add(self.cmap[name])
        return self.data[:, self.cmap[name]]

    def missing(self, what: str) -> InputError:
        return InputError(self.block.path, f"missing column(s) for {what} in 'ITEM: ATOMS "
                                           f"{' '.join(self.block.columns)}'", self.block.line - 1)


#: ids are parsed with the other columns as float64, exact only below 2**53: a larger id (LAMMPS built with
#: -DLAMMPS_BIGBIG) could be read as its neighbour, so it is refused (:func:`_exact_ids`), never rounded
ID_LIMIT = 2**53


def _exact_ids(ids_f: FloatArray, blk: DumpBlock, what: str) -> IntArray:
    """``ids_f`` (a column of ``blk``) as integers; a non-integer value, or one of 2**53 or more (not exactly a
    float64: 9007199254740993 parses as ...992), is an error naming its line."""
    whole = ids_f == np.floor(ids_f)
    small = np.abs(ids_f) < ID_LIMIT
    if not np.all(whole & small):
        k = int(np.nonzero(~(whole & small))[0][0])
        if not whole[k]:
            raise InputError(blk.path, f"{what} {ids_f[k]!r} is not an integer", blk.line + k)
        raise InputError(blk.path, f"{what} {ids_f[k]:.0f} is 2^53 or more: ids are read as float64, exact only up "
                                   f"to {ID_LIMIT - 1}", blk.line + k)
    return ids_f.astype(np.int64)


def _ids(c: _Columns) -> IntArray:
    """Atom ids, which must be integers (below 2**53)."""
    if "id" not in c:
        raise c.missing("the atom id (id)")
    return _exact_ids(c.col("id"), c.block, "atom id")


def _positions(c: _Columns) -> FloatArray:
    """(N, 3) positions [m] from wrapped, unwrapped or scaled columns, wrapped into the box along periodic axes."""
    lo, hi = c.block.lo, c.block.hi
    L = hi - lo
    periodic = c.block.periodic
    pos = np.zeros((c.block.n, 3))
    for ax, a in enumerate("xyz"):
        if a in c:
            pos[:, ax] = c.col(a)
        elif a + "u" in c:
            pos[:, ax] = c.col(a + "u")
        elif a + "s" in c:
            pos[:, ax] = lo[ax] + c.col(a + "s") * L[ax]
        elif a + "su" in c:
            pos[:, ax] = lo[ax] + c.col(a + "su") * L[ax]
        else:
            raise c.missing(f"the {a} position ({a}, {a}u, {a}s or {a}su)")
        if "i" + a in c.colidx:  # image flags: not needed once the positions are wrapped
            c.used.add(c.colidx["i" + a])
        if periodic[ax] and L[ax] > 0:
            pos[:, ax] = lo[ax] + np.mod(pos[:, ax] - lo[ax], L[ax])
    return pos


def _size_and_mass(c: _Columns, opts: dict[str, Any]) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Diameters [m], masses [kg] and densities [kg/m^3] (from the columns, else ``diameter=``/``density=``)."""
    n = c.block.n
    if "radius" in c:
        diam = 2.0 * c.col("radius")
    elif "diameter" in c:
        diam = c.col("diameter").copy()
    elif opts.get("diameter") is not None:
        diam = np.full(n, float(opts["diameter"]))
    else:
        raise c.missing("the size (radius or diameter; or give diameter=)")
    vol = np.pi / 6.0 * diam**3
    if "mass" in c:
        mass = c.col("mass").copy()
        with np.errstate(divide="ignore", invalid="ignore"):
            rho = mass / vol
    elif "density" in c:
        rho = c.col("density").copy()
        mass = rho * vol
    elif opts.get("density") is not None:
        rho = np.full(n, float(opts["density"]))
        mass = rho * vol
    else:
        raise c.missing("the mass (mass or density; or give density=)")
    return diam, mass, rho


def _motion(c: _Columns, mass: FloatArray, diam: FloatArray, notes: list[str]) -> tuple[FloatArray, FloatArray]:
    """Velocities [m/s] and angular velocities [rad/s] (``omega = L / (0.4 m r^2)`` from ``angmom``); 0 if absent."""
    n = c.block.n
    vel = np.zeros((n, 3))
    if all(a in c for a in ("vx", "vy", "vz")):
        vel = np.column_stack([c.col("vx"), c.col("vy"), c.col("vz")])
    else:
        notes.append("no velocity columns: v = 0")
    om = np.zeros((n, 3))
    if all(a in c for a in ("omegax", "omegay", "omegaz")):
        om = np.column_stack([c.col("omegax"), c.col("omegay"), c.col("omegaz")])
    elif all(a in c for a in ("angmomx", "angmomy", "angmomz")):
        inertia = 0.1 * mass * diam**2
        am = np.column_stack([c.col("angmomx"), c.col("angmomy"), c.col("angmomz")])
        with np.errstate(divide="ignore", invalid="ignore"):
            om = np.where(inertia[:, None] > 0, am / inertia[:, None], 0.0)
    else:
        notes.append("no angular velocity columns: omega = 0")
    return vel, om


def _types_and_fixed(c: _Columns, ids: IntArray, vel: FloatArray, ser: DumpSeries, opts: dict[str, Any]
                     ) -> tuple[IntArray, NDArray[np.bool_], str | None]:
    """Atom types (1 if absent), the fixed flags of ``fixed_types=`` / ``fixed_group=`` / ``fixed_max_speed=``
    and how they were found (see :mod:`demcg.readers.fixed`)."""
    n = c.block.n
    types = c.col("type").astype(np.int64) if "type" in c else np.ones(n, np.int64)
    has_v = all(a in c for a in ("vx", "vy", "vz"))
    fixed, how = fixed_mask(opts, n, types=types if "type" in c else None, ids=ids, velocity=vel if has_v else None,
                            groups=ser.script.groups)
    return types, fixed, how


def _id_order(ids: IntArray, block: DumpBlock) -> IntArray:
    """The rows in id order; a repeated id is an error naming its line."""
    order = np.argsort(ids, kind="stable")
    if np.any(np.diff(ids[order]) == 0):
        k = int(order[np.nonzero(np.diff(ids[order]) == 0)[0][0]])
        raise InputError(block.path, f"atom id {ids[k]} appears twice", block.line + k)
    return order


class _IdRows:
    """Rows (of the id-sorted particles) of the atom ids named by a contact block."""

    def __init__(self, ids_sorted: IntArray, block: DumpBlock) -> None:
        self.ids = ids_sorted
        self.block = block
        n = ids_sorted.shape[0]
        self.table: IntArray | None = None  # row of each id when the ids are dense (a gather, ~5x searchsorted)
        if n and 0 <= ids_sorted[0] and ids_sorted[-1] < 4 * n + 1024:
            self.table = np.full(int(ids_sorted[-1]) + 1, -1, np.int64)
            self.table[ids_sorted] = np.arange(n)

    def __call__(self, qids: FloatArray, blk: DumpBlock, what: str) -> IntArray:
        q = _exact_ids(qids, blk, what)
        n = self.ids.shape[0]
        if self.table is not None:
            inside = (q >= 0) & (q < self.table.shape[0])
            pos_c = np.where(inside, self.table[np.where(inside, q, 0)], -1)
            ok = pos_c >= 0
        else:
            pos_ = np.searchsorted(self.ids, q)
            pos_c = np.minimum(pos_, n - 1)
            ok = (pos_ < n) & (self.ids[pos_c] == q) if n else np.zeros(q.shape, bool)
        if not np.all(ok):
            bad = int(np.nonzero(~ok)[0][0])
            raise InputError(blk.path, f"{what} {q[bad]} is not in the particle dump {self.block.path.name} "
                                       f"(step {self.block.timestep})", blk.line + bad)
        return pos_c.astype(np.int64)


# ----------------------------------------------------------------------------------------- metadata
def _time_meta(block: DumpBlock, ser: DumpSeries, types: IntArray, notes: list[str]) -> dict[str, Any]:
    """The step, the types, and where the time comes from (dt, the dump's own time, or the step number)."""
    meta: dict[str, Any] = {"timestep": block.timestep, "types": types}
    if ser.dt is None and block.time is None:
        meta["time_unit"] = "timestep"
        notes.append("dt unknown (no log/input with 'timestep', no dt= option): time = step number")
    elif ser.dt is not None:
        meta["dt"] = ser.dt
    if block.time is not None:
        meta["dump_time"] = block.time
    return meta


def _per_atom_meta(c: _Columns, order: IntArray, script: Script,
                   meta: dict[str, Any]) -> list[tuple[str, list[int]]]:
    """Keep the unused columns (``per_atom``) and the per-atom stresses (``atom_stress``) in ``meta``.

    Returns the per-atom wall contact columns of LAMMPS's ``fix wall/gran ... contacts`` (``f_ID[1..8]``).
    """
    per_atom_walls = list(wall_fix_columns(c.block.columns, script).items())
    for _fid, ks in per_atom_walls:
        c.used.update(ks)
    data = c.data
    meta["per_atom"] = {col: data[order, k] for k, col in enumerate(c.block.columns) if k not in c.used}
    for cid, args in script.computes.items():
        if len(args) > 1 and args[1] == "stress/atom":
            names = [f"c_{cid}[{k}]" for k in range(1, 7)]
            if all(nm in c.colidx for nm in names):
                s6 = np.column_stack([data[order, c.colidx[nm]] for nm in names])
                meta.setdefault("atom_stress", {})[cid] = _sym(s6)
    return per_atom_walls


def _atom_stress(meta: dict[str, Any], script: Script) -> FloatArray | None:
    """``Snapshot.atom_stress``: the first ``compute stress/atom`` of the dump (its terms, e.g. ``c_sa: compute
    stress/atom NULL pair``, in ``meta["atom_stress_terms"]``; without virial keywords it includes the
    kinetic term), None without one."""
    found = meta.get("atom_stress") or {}
    if not found:
        return None
    cid = next(iter(found))
    meta["atom_stress_terms"] = f"c_{cid}: compute {' '.join(script.computes[cid][1:])}"
    return np.asarray(found[cid], dtype=np.float64)


def _sym(s6: FloatArray) -> FloatArray:
    """(N, 6) xx yy zz xy xz yz -> (N, 3, 3)."""
    t = np.empty((s6.shape[0], 3, 3))
    for k, (a, b) in enumerate(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))):
        t[:, a, b] = s6[:, k]
        t[:, b, a] = s6[:, k]
    return t


# ----------------------------------------------------------------------------------------- contacts
def _pairs(cb: DumpBlock, loc: LocalIndex, p: Particles, rows_of: _IdRows, lo: FloatArray, hi: FloatArray,
           periodic: Periodic) -> tuple[Contacts, FloatArray | None]:
    """Pair contacts of a ``dump local`` block, and the overlaps [m] (given, else from the branch)."""
    assert cb.data is not None
    cols = local_schema(cb, loc.script, loc.opts.get("contact_columns"))
    need = ("id1", "id2")
    if not all(k in cols for k in need):
        raise InputError(cb.path, "cannot tell which columns hold the two atom ids; give contact_columns="
                                  "{'id1': ..., 'id2': ..., ...}", cb.line - 1)
    d = cb.data

    def vec(*names: str) -> FloatArray | None:
        if all(nm in cols for nm in names):
            return np.column_stack([d[:, cols[nm]] for nm in names])
        return None

    i = rows_of(d[:, cols["id1"]], cb, "atom id1")
    j = rows_of(d[:, cols["id2"]], cb, "atom id2")
    f_tot = vec("fx", "fy", "fz")
    if f_tot is None:
        fn = vec("fnx", "fny", "fnz")
        if fn is None:
            raise InputError(cb.path, "cannot tell which columns hold the contact force; give contact_columns=",
                             cb.line - 1)
        ft = vec("ftx", "fty", "ftz")
        f_tot = fn if ft is None else fn + ft
    L = hi - lo
    b = vec("bx", "by", "bz")
    if b is None:
        x1, x2 = vec("x1", "y1", "z1"), vec("x2", "y2", "z2")
        b = x1 - x2 if (x1 is not None and x2 is not None) else p.position[i] - p.position[j]
    else:  # rows LAMMPS's pair/local zeroed whole (force and branch): the branch from the positions
        dead = np.all(b == 0.0, axis=1) & np.all(f_tot == 0.0, axis=1)
        b[dead] = p.position[i[dead]] - p.position[j[dead]]
    b = minimum_image(b, L, periodic)
    r1, r2 = p.radius[i], p.radius[j]
    cp = vec("cx", "cy", "cz")
    xi = p.position[i]
    if cp is None:
        cp = xi - (r1 / (r1 + r2))[:, None] * b
    else:
        cp = xi - minimum_image(xi - cp, L, periodic)
    if "delta" in cols:
        ov = d[:, cols["delta"]].copy()
    elif "dist" in cols:
        ov = r1 + r2 - d[:, cols["dist"]]
    else:
        ov = r1 + r2 - np.linalg.norm(b, axis=1)
    return Contacts(i, j, f_tot, b, cp), ov


def _walls(block: DumpBlock, loc: LocalIndex, per_atom_walls: list[tuple[str, list[int]]], data: FloatArray,
           p: Particles, rows: _IdRows, meta: dict[str, Any], notes: list[str]
           ) -> tuple[Walls, list[str], DumpBlock | None]:
    """The wall contacts of a snapshot and their walls' names, from (in this order) a wall file given as ``walls=``,
    the particle dump's own ``f_ID[1..8]`` columns, a wall file found by name; the wall block read (or None)."""
    if loc.opts.get("walls") is False:
        return Walls.empty(), [], None
    lo, hi, periodic = block.lo, block.hi, block.periodic
    given = loc.opts.get("walls") is not None
    wblock = None if (per_atom_walls and not given) else loc.find("wall", block.timestep)
    if wblock is not None and wblock.kind == "ATOMS":  # a dump custom of id f_ID[1..8] (no positions)
        assert wblock.data is not None
        fixes = list(wall_fix_columns(wblock.columns, loc.script).items())
        if "id" not in wblock.columns or not fixes:
            raise InputError(wblock.path, "per-atom wall dump without an id column or f_ID[1..8] columns of a "
                                          "fix wall/gran ... contacts", wblock.line - 1)
        at = rows(wblock.col("id"), wblock, "atom id")
        walls, names = _walls_per_atom(fixes, wblock.data, p, lo, hi, periodic, at)
        meta["wall_file"] = str(wblock.path)
        if per_atom_walls:
            notes.append(f"wall columns of the particle dump ignored: the walls are read from {wblock.path.name}")
        return walls, names, wblock
    if wblock is not None:
        walls, names = _walls_local(wblock, loc, p, rows, lo, hi, periodic)
        meta["wall_file"] = str(wblock.path)
        return walls, names, wblock
    if per_atom_walls:
        walls, names = _walls_per_atom(per_atom_walls, data, p, lo, hi, periodic)
        return walls, names, None
    if loc.files["wall"]:
        notes.append(f"no wall contact block for step {block.timestep}")
    return Walls.empty(), [], None


def _walls_local(wb: DumpBlock, loc: LocalIndex, p: Particles, rows_of: _IdRows, lo: FloatArray, hi: FloatArray,
                 periodic: Periodic) -> tuple[Walls, list[str]]:
    """Wall contacts of a ``dump local`` block (LIGGGHTS ``compute wall/gran/local``), walls named ``meshK``."""
    assert wb.data is not None
    cols = local_schema(wb, loc.script, loc.opts.get("wall_columns"))
    if not all(k in cols for k in ("id", "fx", "fy", "fz", "px", "py", "pz")):
        raise InputError(wb.path, "cannot tell which columns hold the wall contact id, force and point; give "
                                  "wall_columns={'id': ..., 'fx': ..., 'px': ...}", wb.line - 1)
    d = wb.data
    i = rows_of(d[:, cols["id"]], wb, "atom id")
    f = np.column_stack([d[:, cols[k]] for k in ("fx", "fy", "fz")])
    pt = np.column_stack([d[:, cols[k]] for k in ("px", "py", "pz")])
    L = hi - lo
    br = minimum_image(p.position[i] - pt, L, periodic)
    pt = p.position[i] - br
    mesh = d[:, cols["mesh"]].astype(np.int64) if "mesh" in cols else np.zeros(len(i), np.int64)
    names = [f"mesh{k}" for k in range(int(mesh.max()) + 1)] if len(mesh) else []
    return Walls(i, f, pt, br, mesh), names


def _walls_per_atom(fixes: list[tuple[str, list[int]]], data: FloatArray, p: Particles, lo: FloatArray,
                    hi: FloatArray, periodic: Periodic, at: IntArray | None = None) -> tuple[Walls, list[str]]:
    """Wall contacts from the ``f_ID[1..8]`` columns (flag, force, point, ...) of ``data``: the id-sorted particle
    rows, or (``at``: the particle of each row) the rows of a per-atom wall dump."""
    ii, ff, pp, ww = [], [], [], []
    names: list[str] = []
    for w, (fid, ks) in enumerate(fixes):
        names.append(fid)
        flag = data[:, ks[0]]
        sel = np.nonzero(flag > 0.5)[0]
        if at is not None:  # in particle (id) order, as from the particle dump's own columns
            sel = sel[np.argsort(at[sel], kind="stable")]
        ii.append(sel if at is None else at[sel])
        ff.append(data[sel][:, ks[1:4]])
        pp.append(data[sel][:, ks[4:7]])
        ww.append(np.full(sel.size, w, np.int64))
    i = np.concatenate(ii).astype(np.int64)
    pt = np.concatenate(pp)
    br = minimum_image(p.position[i] - pt, hi - lo, periodic)
    return Walls(i, np.concatenate(ff), p.position[i] - br, br, np.concatenate(ww)), names
