"""The in-memory snapshot model shared by every reader and by the engine.

A :class:`Snapshot` is one instant of a DEM simulation: the particles, the pair contacts, the wall
contacts, the time, the domain and its periodicity. All arrays are numpy ``float64`` (or ``int64`` for
indices), all quantities are SI: metres, seconds, kilograms, newtons.

Conventions
-----------
* ``contacts.force[c]`` is the force **on particle i by particle j** of contact ``c``.
* ``contacts.branch[c]`` is ``x_i - x_j`` with the minimum image across periodic directions.
* ``walls.force[k]`` is the force **on the particle** by the wall; ``walls.branch[k]`` is
  ``x_i - point``, from the contact point to the particle centre.
* The stress is the Cauchy stress, tension-positive: a contact contributes ``-f (x) b``.

Validation of shapes and finiteness happens here, in one place (:meth:`Snapshot.validate`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InputError, ParameterError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

__all__ = ["Particles", "Contacts", "Walls", "Snapshot", "minimum_image"]


def _f64(a: ArrayLike, shape: tuple[int, ...] | None = None) -> FloatArray:
    arr = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
    if shape is not None:
        arr = arr.reshape(shape)
    return arr


def _i64(a: ArrayLike) -> IntArray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.int64)).reshape(-1)


def minimum_image(delta: ArrayLike, period: ArrayLike, periodic: ArrayLike) -> FloatArray:
    """Wrap separation vectors into the minimum image.

    Parameters
    ----------
    delta:
        (M, 3) separations [m].
    period:
        (3,) domain lengths [m].
    periodic:
        (3,) bools, which axes are periodic.
    """
    d = np.array(delta, dtype=np.float64, copy=True)
    L = np.asarray(period, dtype=np.float64)
    for ax in range(3):
        if bool(np.asarray(periodic)[ax]) and L[ax] > 0:
            d[..., ax] -= L[ax] * np.round(d[..., ax] / L[ax])
    return d


@dataclass(frozen=True, eq=False)
class Particles:
    """Particle state, one row per particle (N rows).

    Attributes
    ----------
    id: (N,) int64, the program's own particle identifier.
    position: (N, 3) centre positions [m].
    velocity: (N, 3) translational velocities [m/s].
    angular_velocity: (N, 3) angular velocities [rad/s].
    diameter: (N,) diameters [m].
    mass: (N,) masses [kg].
    density: (N,) material densities [kg/m^3].
    fixed: (N,) True for particles that are part of a boundary (e.g. MercuryDPM's fixed base).
    """

    id: IntArray
    position: FloatArray
    velocity: FloatArray
    angular_velocity: FloatArray
    diameter: FloatArray
    mass: FloatArray
    density: FloatArray
    fixed: BoolArray

    @property
    def n(self) -> int:
        """Number of particles."""
        return int(self.position.shape[0])

    def __len__(self) -> int:
        return self.n

    @property
    def radius(self) -> FloatArray:
        """(N,) radii [m]."""
        return 0.5 * self.diameter

    @property
    def volume(self) -> FloatArray:
        """(N,) sphere volumes pi d^3 / 6 [m^3]."""
        return np.pi / 6.0 * self.diameter**3

    @classmethod
    def empty(cls) -> Particles:
        z3 = np.zeros((0, 3))
        z = np.zeros(0)
        return cls(np.zeros(0, np.int64), z3, z3.copy(), z3.copy(), z, z.copy(), z.copy(), np.zeros(0, bool))


@dataclass(frozen=True, eq=False)
class Contacts:
    """Pair contacts, one row per contact (M rows), each pair once.

    Attributes
    ----------
    i, j: (M,) int64 row indices into :class:`Particles` (not ids).
    force: (M, 3) force on i by j [N].
    branch: (M, 3) x_i - x_j, minimum image across periodic directions [m].
    point: (M, 3) contact point [m].
    """

    i: IntArray
    j: IntArray
    force: FloatArray
    branch: FloatArray
    point: FloatArray

    @property
    def n(self) -> int:
        """Number of contacts."""
        return int(self.i.shape[0])

    def __len__(self) -> int:
        return self.n

    @property
    def normal(self) -> FloatArray:
        """(M, 3) unit vectors from j to i."""
        nrm = np.linalg.norm(self.branch, axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(nrm > 0, self.branch / nrm, 0.0)

    @property
    def normal_force(self) -> FloatArray:
        """(M, 3) component of the force along the branch vector [N]."""
        n = self.normal
        return np.sum(self.force * n, axis=1, keepdims=True) * n

    @classmethod
    def empty(cls) -> Contacts:
        z = np.zeros((0, 3))
        e = np.zeros(0, np.int64)
        return cls(e, e.copy(), z, z.copy(), z.copy())


@dataclass(frozen=True, eq=False)
class Walls:
    """Particle-wall contacts, one row per contact (K rows).

    Attributes
    ----------
    i: (K,) int64 row index of the particle.
    force: (K, 3) force on the particle by the wall [N].
    point: (K, 3) contact point on the wall [m].
    branch: (K, 3) x_i - point, from the contact point to the particle centre [m].
    wall: (K,) int64 wall (patch) index, -1 where unknown; names in ``Snapshot.wall_names``.
    """

    i: IntArray
    force: FloatArray
    point: FloatArray
    branch: FloatArray
    wall: IntArray

    @property
    def n(self) -> int:
        """Number of wall contacts."""
        return int(self.i.shape[0])

    def __len__(self) -> int:
        return self.n

    @classmethod
    def empty(cls) -> Walls:
        z = np.zeros((0, 3))
        e = np.zeros(0, np.int64)
        return cls(e, z, z.copy(), z.copy(), e.copy())


@dataclass(eq=False)
class Snapshot:
    """One instant of a DEM simulation.

    Attributes
    ----------
    time: simulation time [s].
    particles, contacts, walls: the data, see the classes.
    bounds: (2, 3) lower and upper corners of the domain [m].
    periodic: three bools, periodicity per axis.
    dim: 2 for a 2-D simulation (one cell thick, one axis not solved), else 3.
    empty_axis: the axis not solved in 2-D (``None`` in 3-D).
    gravity: (3,) gravitational acceleration [m/s^2] where the input says it, else ``None``.
    source: the path it was read from, if any.
    format: the input format name ("openfoam", "lammps", "liggghts", "mercury", "arrays", ...).
    wall_names: names of the walls indexed by ``walls.wall``.
    metadata: anything else a reader wants to keep (sub-step, contact model, ...).
    atom_stress: (N, 3, 3) the program's own per-particle virial ``-1/2 sum_j b_ij (x) F_ij`` [Pa m^3]
        (stress x volume, tension-positive; LAMMPS/LIGGGHTS ``compute stress/atom``), or ``None``. The
        ``sigma_atom`` field coarse-grains it (the per-particle attribution of the contact stress).
    """

    time: float
    particles: Particles
    contacts: Contacts = field(default_factory=Contacts.empty)
    walls: Walls = field(default_factory=Walls.empty)
    bounds: FloatArray = field(default_factory=lambda: np.zeros((2, 3)))
    periodic: tuple[bool, bool, bool] = (False, False, False)
    dim: int = 3
    empty_axis: int | None = None
    gravity: FloatArray | None = None
    source: str | None = None
    format: str = "arrays"
    wall_names: tuple[str, ...] = ()
    metadata: dict[str, Any] = field(default_factory=dict)
    atom_stress: FloatArray | None = None

    def __post_init__(self) -> None:
        self.bounds = _f64(self.bounds, (2, 3))
        self.periodic = tuple(bool(p) for p in self.periodic)  # type: ignore[assignment]
        if self.dim == 2 and self.empty_axis is None:
            self.empty_axis = 2

    # ------------------------------------------------------------------ derived
    @property
    def lower(self) -> FloatArray:
        """(3,) lower corner of the domain [m]."""
        return self.bounds[0]

    @property
    def upper(self) -> FloatArray:
        """(3,) upper corner of the domain [m]."""
        return self.bounds[1]

    @property
    def period(self) -> FloatArray:
        """(3,) domain lengths upper - lower [m]."""
        return self.bounds[1] - self.bounds[0]

    @property
    def thickness(self) -> float | None:
        """Thickness of a 2-D domain along its empty axis [m] (``None`` in 3-D)."""
        if self.dim != 2 or self.empty_axis is None:
            return None
        return float(self.period[self.empty_axis])

    def contact_virial(self, walls: bool = True) -> FloatArray:
        """(3, 3) sum over contacts of ``-f (x) b`` [N m]: the volume integral of the contact stress.

        With ``walls=True`` the wall contacts are included (branch from contact point to centre).
        """
        v = -np.einsum("ci,cj->ij", self.contacts.force, self.contacts.branch)
        if walls and self.walls.n:
            v = v - np.einsum("ci,cj->ij", self.walls.force, self.walls.branch)
        return v

    # ------------------------------------------------------------------ checks
    def _fail(self, reason: str) -> None:
        if self.source:
            raise InputError(self.source, reason)
        raise ParameterError(reason)

    def validate(self) -> Snapshot:
        """Check shapes, index ranges and finiteness; raise a one-line error if anything is wrong.

        Returns the snapshot itself so that readers can ``return snap.validate()``.
        """
        p = self.particles
        n = p.position.shape[0] if p.position.ndim == 2 else -1
        if p.position.ndim != 2 or p.position.shape[1] != 3:
            self._fail(f"particle positions must be (N, 3), got {p.position.shape}")
        for name in ("velocity", "angular_velocity"):
            a = getattr(p, name)
            if a.shape != (n, 3):
                self._fail(f"particle {name} has shape {a.shape}, expected ({n}, 3)")
        for name in ("diameter", "mass", "density", "id", "fixed"):
            a = getattr(p, name)
            if a.shape != (n,):
                self._fail(f"particle {name} has {a.shape[0] if a.ndim else 0} entries, expected {n}")
        for name in ("position", "velocity", "angular_velocity", "diameter", "mass", "density"):
            a = getattr(p, name)
            if not np.all(np.isfinite(a)):
                bad = int(np.argwhere(~np.isfinite(a.reshape(n, -1)).all(axis=1) if a.ndim > 1
                                      else ~np.isfinite(a))[0][0])
                self._fail(f"particle {name} is not finite (NaN or inf) at particle {bad}")
        if n and (np.any(p.diameter <= 0) or np.any(p.mass <= 0)):
            self._fail("particle diameters and masses must be positive")
        c = self.contacts
        m = c.i.shape[0]
        for name in ("j",):
            if getattr(c, name).shape != (m,):
                self._fail(f"contacts.{name} has {getattr(c, name).shape[0]} entries, expected {m}")
        for name in ("force", "branch", "point"):
            a = getattr(c, name)
            if a.shape != (m, 3):
                self._fail(f"contacts.{name} has shape {a.shape}, expected ({m}, 3)")
            if not np.all(np.isfinite(a)):
                self._fail(f"contacts.{name} is not finite (NaN or inf)")
        if m and (c.i.min() < 0 or c.j.min() < 0 or c.i.max() >= n or c.j.max() >= n):
            self._fail(f"a contact names a particle index outside 0..{n - 1}")
        w = self.walls
        k = w.i.shape[0]
        for name in ("force", "point", "branch"):
            a = getattr(w, name)
            if a.shape != (k, 3):
                self._fail(f"walls.{name} has shape {a.shape}, expected ({k}, 3)")
            if not np.all(np.isfinite(a)):
                self._fail(f"walls.{name} is not finite (NaN or inf)")
        if w.wall.shape != (k,):
            self._fail(f"walls.wall has {w.wall.shape[0]} entries, expected {k}")
        if k and (w.i.min() < 0 or w.i.max() >= n):
            self._fail(f"a wall contact names a particle index outside 0..{n - 1}")
        if self.atom_stress is not None:
            if self.atom_stress.shape != (n, 3, 3):
                self._fail(f"atom_stress has shape {self.atom_stress.shape}, expected ({n}, 3, 3)")
            if not np.all(np.isfinite(self.atom_stress)):
                self._fail("atom_stress is not finite (NaN or inf)")
        if not np.all(np.isfinite(self.bounds)) or np.any(self.bounds[1] < self.bounds[0]):
            self._fail(f"domain bounds are invalid: {self.bounds.tolist()}")
        if self.dim not in (2, 3):
            self._fail(f"dim must be 2 or 3, got {self.dim}")
        return self

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_arrays(
        cls,
        position: ArrayLike,
        diameter: ArrayLike,
        *,
        velocity: ArrayLike | None = None,
        angular_velocity: ArrayLike | None = None,
        mass: ArrayLike | None = None,
        density: ArrayLike | float | None = None,
        id: ArrayLike | None = None,
        fixed: ArrayLike | None = None,
        contact_i: ArrayLike | None = None,
        contact_j: ArrayLike | None = None,
        contact_force: ArrayLike | None = None,
        contact_point: ArrayLike | None = None,
        wall_i: ArrayLike | None = None,
        wall_force: ArrayLike | None = None,
        wall_point: ArrayLike | None = None,
        time: float = 0.0,
        bounds: ArrayLike | None = None,
        periodic: tuple[bool, bool, bool] | ArrayLike = (False, False, False),
        dim: int = 3,
        empty_axis: int | None = None,
        gravity: ArrayLike | None = None,
        metadata: Mapping[str, Any] | None = None,
    ) -> Snapshot:
        """Build a snapshot from plain arrays (SI units).

        Give ``mass`` or ``density`` (then ``mass = density * pi d^3 / 6``); a scalar diameter or density is
        broadcast. Contacts are given by particle row indices ``contact_i``, ``contact_j`` and the force on
        i by j; the branch vector is computed as ``x_i - x_j`` with the minimum image, and the contact
        point, if not given, is placed on the segment at ``r_i`` from i's centre (``x_i - r_i n``).
        Wall contacts: ``wall_i``, ``wall_force`` (on the particle) and ``wall_point``.
        ``bounds`` defaults to the particles' bounding box (widened by one radius).

        Examples
        --------
        >>> import numpy as np, demcg
        >>> s = demcg.Snapshot.from_arrays([[0, 0, 0], [0.01, 0, 0]], 0.01, density=2500.0,
        ...                                contact_i=[0], contact_j=[1], contact_force=[[-1.0, 0, 0]])
        >>> s.contacts.branch.tolist(), float(s.contact_virial()[0, 0])
        ([[-0.01, 0.0, 0.0]], -0.01)
        """
        particles = _particles(position, diameter, velocity, angular_velocity, mass, density, id, fixed)
        pos = particles.position
        if bounds is None:
            r = (0.5 * particles.diameter.max()) if particles.n else 0.0
            b = np.array([pos.min(axis=0) - r, pos.max(axis=0) + r]) if particles.n else np.zeros((2, 3))
        else:
            b = _f64(bounds, (2, 3))
        per = tuple(bool(x) for x in np.asarray(periodic).reshape(3))
        contacts = Contacts.empty() if contact_i is None else _contacts(
            particles, contact_i, contact_j, contact_force, contact_point, b[1] - b[0], per)
        walls = Walls.empty() if wall_i is None else _walls(particles, wall_i, wall_force, wall_point,
                                                            b[1] - b[0], per)
        snap = cls(
            time=float(time),
            particles=particles,
            contacts=contacts,
            walls=walls,
            bounds=b,
            periodic=per,  # type: ignore[arg-type]
            dim=dim,
            empty_axis=empty_axis,
            gravity=None if gravity is None else _f64(gravity, (3,)),
            format="arrays",
            metadata=dict(metadata or {}),
        )
        return snap.validate()

    def summary(self) -> dict[str, Any]:
        """A dict of counts, ranges and domain facts (what ``demcg info`` prints)."""
        p = self.particles
        return {
            "format": self.format,
            "source": self.source,
            "time": self.time,
            "particles": p.n,
            "pair_contacts": self.contacts.n,
            "wall_contacts": self.walls.n,
            "diameter_min": float(p.diameter.min()) if p.n else None,
            "diameter_max": float(p.diameter.max()) if p.n else None,
            "bounds": self.bounds.tolist(),
            "periodic": list(self.periodic),
            "dim": self.dim,
        }


def _particles(position: ArrayLike, diameter: ArrayLike, velocity: ArrayLike | None,
               angular_velocity: ArrayLike | None, mass: ArrayLike | None, density: ArrayLike | float | None,
               id: ArrayLike | None, fixed: ArrayLike | None) -> Particles:
    """The particles of :meth:`Snapshot.from_arrays` (scalars broadcast; mass from density or vice versa)."""
    pos = _f64(position)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ParameterError(f"position must be (N, 3), got {pos.shape}")
    n = pos.shape[0]
    d = np.broadcast_to(_f64(diameter), (n,)).copy()
    vel = np.zeros((n, 3)) if velocity is None else _f64(velocity, (n, 3))
    om = np.zeros((n, 3)) if angular_velocity is None else _f64(angular_velocity, (n, 3))
    vol = np.pi / 6.0 * d**3
    if mass is not None:
        m = np.broadcast_to(_f64(mass), (n,)).copy()
        rho = m / vol if density is None else np.broadcast_to(_f64(density), (n,)).copy()
    elif density is not None:
        rho = np.broadcast_to(_f64(density), (n,)).copy()
        m = rho * vol
    else:
        raise ParameterError("give mass or density")
    ids = np.arange(n, dtype=np.int64) if id is None else _i64(id)
    fx = np.zeros(n, bool) if fixed is None else np.asarray(fixed, bool).reshape(n)
    return Particles(ids, pos, vel, om, d, m, rho, fx)


def _contacts(p: Particles, contact_i: ArrayLike, contact_j: ArrayLike | None, contact_force: ArrayLike | None,
              contact_point: ArrayLike | None, period: FloatArray, per: tuple[bool, ...]) -> Contacts:
    """Pair contacts of :meth:`Snapshot.from_arrays`: branch ``x_i - x_j`` (minimum image), point at ``r_i`` from i."""
    n, pos, d = p.n, p.position, p.diameter
    ci, cj = _i64(contact_i), _i64(contact_j if contact_j is not None else [])
    if ci.shape != cj.shape:
        raise ParameterError("contact_i and contact_j differ in length")
    if ci.size and (min(ci.min(), cj.min()) < 0 or max(ci.max(), cj.max()) >= n):
        raise ParameterError(f"a contact names a particle index outside 0..{n - 1}")
    cf = _f64(contact_force, (ci.size, 3)) if contact_force is not None else np.zeros((ci.size, 3))
    br = minimum_image(pos[ci] - pos[cj], period, per)
    if contact_point is None:
        nrm = np.linalg.norm(br, axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = np.where(nrm > 0, br / nrm, 0.0)
        cp = pos[ci] - 0.5 * d[ci, None] * unit
    else:
        cp = _f64(contact_point, (ci.size, 3))
    return Contacts(ci, cj, cf, br, cp)


def _walls(p: Particles, wall_i: ArrayLike, wall_force: ArrayLike | None, wall_point: ArrayLike | None,
           period: FloatArray, per: tuple[bool, ...]) -> Walls:
    """Wall contacts of :meth:`Snapshot.from_arrays`: branch ``x_i - point`` (minimum image), wall index -1."""
    wi = _i64(wall_i)
    if wall_force is None or wall_point is None:
        raise ParameterError("wall contacts need wall_force and wall_point")
    wf = _f64(wall_force, (wi.size, 3))
    wp = _f64(wall_point, (wi.size, 3))
    if wi.size and (wi.min() < 0 or wi.max() >= p.n):
        raise ParameterError(f"a wall contact names a particle index outside 0..{p.n - 1}")
    wb = minimum_image(p.position[wi] - wp, period, per)
    return Walls(wi, wf, wp, wb, -np.ones(wi.size, np.int64))


def as_path(path: str | Path) -> Path:
    """Return ``path`` as a :class:`Path` (helper for readers)."""
    return Path(path)
