"""Reproduce LAMMPS's and LIGGGHTS' own profiles and read their ``fix ave/chunk`` / ``fix ave/time`` files.

LAMMPS (shared/docs/liggghts-lammps-dump-format.md, section 3)
-----------------------------------------------------------------
* ``fix ave/chunk`` over ``chunk/atom bin/1d z`` slabs is a Heaviside depth binning with the slab as the
  averaging volume: :func:`lammps_slab_grid` with :class:`~demcg.kernels.Heaviside` cell binning. Its
  per-atom virial (``compute stress/atom``) attributes half of ``-f (x) b`` of each contact to each
  particle's slab: ``contacts="particles"``. LAMMPS includes every atom (base particles too), so use
  the default ``exclude_fixed=False``. LAMMPS's ``c_xz`` is ``-sum b_x F_z`` (first index the branch),
  i.e. demcg's ``contact_stress[z, x]`` (:func:`lammps_chunk_columns` maps it). Tension-positive, like demcg.
* ``compute stress/cartesian`` (Irving-Kirkwood, straight contour) is demcg's Heaviside ``"line"``
  attribution (the length fraction of each branch segment in each slab) of the **normal** contact forces
  only (:func:`normal_only`), pressure-positive (:func:`stress_cartesian_columns` negates).
* ``profile_atom_averages``' ``vx vy vz`` are number averages (not mass-weighted): the momentum over the
  mass of a snapshot whose masses are all 1 (:func:`unit_masses`).

LIGGGHTS
--------
LIGGGHTS' ``compute stress/atom`` is the per-atom virial of the forces actually integrated, while the
contact dump re-evaluates the forces at output time; the contact-file virial is therefore 0.1-0.4 % off
in the diagonal and about 2.6 % high in xz (shared/data/liggghts/chute/check_liggghts_virial.txt).
:func:`bin_per_atom` bins such per-atom columns on a grid for comparison.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..engine.sums import Sums
from ..errors import InputError, ParameterError
from ..meshes.uniform import UniformGrid
from ..snapshot import Contacts, Particles, Snapshot

FloatArray = NDArray[np.float64]

__all__ = [
    "LammpsProfile", "read_ave_chunk", "read_ave_time", "lammps_slab_grid", "lammps_chunk_columns",
    "lammps_atom_average_columns", "stress_cartesian_columns", "normal_only", "unit_masses", "bin_per_atom",
    "LAMMPS_SYM",
]

AXES = "xyz"
#: LAMMPS's order of the 6 per-atom tensor components (first index: branch / velocity)
LAMMPS_SYM: tuple[tuple[str, tuple[int, int]], ...] = (
    ("xx", (0, 0)), ("yy", (1, 1)), ("zz", (2, 2)), ("xy", (0, 1)), ("xz", (0, 2)), ("yz", (1, 2)),
)



@dataclass
class LammpsProfile:
    """One block of a LAMMPS ``fix ave/chunk`` or ``fix ave/time ... mode vector`` file.

    Attributes
    ----------
    timestep: the step stamped on the block.
    names: column names (``Chunk Coord1 Ncount v_rho ...`` or ``Row c_sc[1] ...``).
    data: (rows, len(names)) values.
    """

    timestep: int
    names: tuple[str, ...]
    data: FloatArray

    def __getitem__(self, name: str) -> FloatArray:
        if name not in self.names:
            raise KeyError(f"no column {name!r}; columns: {' '.join(self.names)}")
        return self.data[:, self.names.index(name)]


def _read_blocks(path: Path) -> list[LammpsProfile]:
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as exc:
        raise InputError(path, f"cannot open: {exc.strerror or exc}") from None
    comments = [ln for ln in lines if ln.startswith("#")]
    if len(comments) < 3:
        raise InputError(path, "not a LAMMPS fix ave/chunk or ave/time file (needs 3 '#' header lines)")
    names = tuple(comments[2].lstrip("#").split())
    out: list[LammpsProfile] = []
    k = 0
    while k < len(lines):
        ln = lines[k]
        if not ln.strip() or ln.startswith("#"):
            k += 1
            continue
        w = ln.split()
        try:
            step, nrow = int(w[0]), int(w[1])
        except (ValueError, IndexError):
            raise InputError(path, "expected a block header 'timestep rows ...'", k + 1) from None
        rows = [r.split() for r in lines[k + 1:k + 1 + nrow]]
        if len(rows) != nrow or any(len(r) != len(names) for r in rows):
            raise InputError(path, f"block at step {step}: expected {nrow} rows of {len(names)} values",
                             k + 1)
        try:
            out.append(LammpsProfile(step, names, np.array(rows, dtype=np.float64)))
        except ValueError:
            raise InputError(path, f"block at step {step}: a value is not a number", k + 1) from None
        k += 1 + nrow
    if not out:
        raise InputError(path, "no data block")
    return out


def read_ave_chunk(path: str | Path) -> list[LammpsProfile]:
    """All blocks of a ``fix ave/chunk`` output file (columns ``Chunk Coord1 Ncount ...``)."""
    return _read_blocks(Path(path))


def read_ave_time(path: str | Path) -> list[LammpsProfile]:
    """All blocks of a ``fix ave/time ... mode vector`` output file (columns ``Row c_ID[1] ...``)."""
    return _read_blocks(Path(path))


def lammps_slab_grid(snapshot: Snapshot, dz: float, n: int, z0: float = 0.0) -> UniformGrid:
    """``n`` z-slabs ``[z0 + k dz, z0 + (k+1) dz)`` spanning the snapshot's x-y box (x, y averaged).

    The equivalent of ``compute chunk/atom bin/1d z z0 dz`` (and of ``stress/cartesian z dz``, whose bins
    start at the box's lower z) with Heaviside cell binning: every field per unit slab volume
    ``Lx Ly dz``.
    """
    if not (dz > 0 and n >= 1):
        raise ParameterError(f"dz must be positive and n at least 1, got dz={dz!r}, n={n!r}")
    lo = [snapshot.lower[0], snapshot.lower[1], z0]
    hi = [snapshot.upper[0], snapshot.upper[1], z0 + n * dz]
    return UniformGrid(lo, hi, int(n), average=("x", "y"))


def lammps_chunk_columns(sums: Sums) -> dict[str, FloatArray]:
    """demcg sums under the column names of the documented ``profile_sums_per_volume`` (norm none).

    ``v_rho`` mass, ``v_phi`` sphere volume, ``v_j*`` momentum, ``v_k**`` full-velocity momentum flux,
    ``v_c**`` contact (virial) stress, ``v_t** = v_c** - v_k**``; tension-positive, SI. LAMMPS's
    off-diagonal ``ab`` is ``-sum b_a F_b`` (branch first), i.e. demcg's ``contact_stress[b, a]``.
    """
    out: dict[str, FloatArray] = {"v_rho": sums.mass.copy(), "v_phi": sums.volume.copy()}
    for k, ax in enumerate(AXES):
        out["v_j" + ax] = sums.momentum[:, k].copy()
    for name, (a, b) in LAMMPS_SYM:
        out["v_k" + name] = sums.momentum_flux[:, a, b].copy()
        out["v_c" + name] = sums.contact_stress[:, b, a].copy()
        out["v_t" + name] = out["v_c" + name] - out["v_k" + name]
    return out


def lammps_atom_average_columns(sums_unit_mass: Sums, grid: UniformGrid) -> dict[str, FloatArray]:
    """``profile_atom_averages`` (norm all) columns from the sums of :func:`unit_masses` snapshots.

    ``vx vy vz`` number-averaged velocities, ``density/number`` [1/m^3], ``Ncount`` (atoms per slab).
    (``density/mass`` needs the real masses: ``v_rho`` of :func:`lammps_chunk_columns`.)
    """
    s = sums_unit_mass
    ok = s.number > 0
    mass = np.where(ok, s.mass, 1.0)
    out = {f"v{ax}": np.where(ok, s.momentum[:, k] / mass, 0.0) for k, ax in enumerate(AXES)}
    out["density/number"] = s.number.copy()
    out["Ncount"] = s.number * grid.cell_volume()
    return out


def stress_cartesian_columns(sums: Sums) -> dict[str, FloatArray]:
    """``compute stress/cartesian ... pair`` configurational pressures ``Pc_xx, Pc_yy, Pc_zz`` (c_sc[6..8]).

    Pressure-positive: ``-contact_stress`` diagonal. Use ``Heaviside()`` slabs, ``contacts="line"`` and the
    snapshot's normal forces only (:func:`normal_only`).
    """
    return {f"c_sc[{6 + k}]": -sums.contact_stress[:, k, k] for k in range(3)}


def normal_only(snapshot: Snapshot) -> Snapshot:
    """A copy whose pair contacts carry only their normal (central) force ``(f . n) n``."""
    c = snapshot.contacts
    contacts = Contacts(c.i, c.j, np.ascontiguousarray(c.normal_force), c.branch, c.point)
    return dataclasses.replace(snapshot, contacts=contacts)


def unit_masses(snapshot: Snapshot) -> Snapshot:
    """A copy with every mass 1 (mass-weighted sums become number-weighted: ``momentum / mass`` is the
    number-averaged velocity)."""
    p = snapshot.particles
    parts = Particles(p.id, p.position, p.velocity, p.angular_velocity, p.diameter, np.ones(p.n),
                      1.0 / p.volume, p.fixed)
    return dataclasses.replace(snapshot, particles=parts)


def bin_per_atom(grid: UniformGrid, snapshot: Snapshot, values: ArrayLike) -> FloatArray:
    """Sum per-particle ``values`` (N, ...) into the grid cell holding each centre, per unit cell volume.

    Particles outside the grid along resolved axes are dropped (LAMMPS's ``discard yes``); positions are
    wrapped along periodic axes. Returns (C, ...).
    """
    v = np.asarray(values, dtype=np.float64)
    x = snapshot.particles.position.copy()
    if v.shape[0] != x.shape[0]:
        raise ParameterError(f"values have {v.shape[0]} rows for {x.shape[0]} particles")
    lo, L = snapshot.lower, snapshot.period
    for k in range(3):
        if snapshot.periodic[k] and L[k] > 0:
            x[:, k] = lo[k] + np.mod(x[:, k] - lo[k], L[k])
    keep = np.ones(x.shape[0], bool)
    for k in range(3):
        if not grid.averaged[k]:
            i = np.floor((x[:, k] - grid.lower[k]) / grid.spacing[k])
            keep &= (i >= 0) & (i < grid.shape3[k])
    # C order (x slowest): rebuild the flat index over all three axes (1 along averaged axes)
    flat = np.zeros(x.shape[0], np.int64)
    for k in range(3):
        i = np.zeros(x.shape[0], np.int64) if grid.averaged[k] else np.clip(
            np.floor((x[:, k] - grid.lower[k]) / grid.spacing[k]).astype(np.int64), 0, grid.shape3[k] - 1)
        flat = flat * grid.shape3[k] + i
    out = np.zeros((grid.n_cells, *v.shape[1:]))
    np.add.at(out, flat[keep], v[keep])
    vol = grid.cell_volume().reshape((-1,) + (1,) * (v.ndim - 1))
    return out / vol

