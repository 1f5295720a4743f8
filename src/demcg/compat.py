"""Set up demcg runs equivalent to MercuryCG's and to LAMMPS's own profiles, and read their outputs.

This module lets demcg be checked field by field against the reference programs (tests/test_match_*.py):
it reads MercuryCG ``.stat`` files and LAMMPS ``fix ave/chunk`` / ``fix ave/time`` profile files into
arrays, builds the equivalent grid and kernel, runs the engine with the program's conventions and maps
:class:`~demcg.engine.sums.Sums` onto the program's column names.

MercuryCG (MercuryDPM's ``MercuryCG``; shared/docs/mercury-format.md)
----------------------------------------------------------------------
Differences between MercuryCG and demcg's defaults, and what reproduces MercuryCG:

* **Sign.** MercuryCG's ``ContactStress`` is compression-positive, ``sum F (x) b psi`` (first index the
  force); demcg's ``contact_stress`` is the Cauchy stress ``-sum f (x) b psi``. :func:`mercurycg_columns`
  negates it (``sign="compression"`` in :func:`demcg.api.coarse_grain` does the same for the fields).
* **Fixed particles are a boundary.** MercuryCG leaves fixed particles (``invMass 0`` in the restart; the
  rough base of a chute) out of every particle sum, integrates the stress of a contact between a flowing
  and a fixed particle only from the contact point to the flowing particle, and adds the force on the
  flowing particle at the contact point to ``InteractionForce``. demcg does this with
  ``deposit(..., exclude_fixed=True)``: those contacts go to ``wall_stress`` and ``wall_force``, so
  MercuryCG's ``ContactStress`` = -(``contact_stress`` + ``wall_stress``) and ``InteractionForce`` =
  ``wall_force``. demcg's default (``exclude_fixed=False``) treats fixed particles as particles.
* **Gauss line integral.** MercuryCG's Gauss stress weight is a renormalised erf formula, not the exact
  line integral of the truncated Gaussian (about 0.3 % apart for Z profiles, 2 % in 3-D);
  ``Gaussian(w, mercury_compatible=True)`` reproduces it (:func:`mercurycg_kernel` sets it). Lucy,
  Linear and Heaviside (MercuryCG's spherical top-hat ``Heaviside(radius=c)``) are exact in both.
* **Kernel width.** ``-w`` is the standard deviation for Gauss (cutoff 3W) and the cutoff radius for
  Lucy, Linear and Heaviside, as demcg's ``Gaussian(width)`` / ``Lucy(radius)`` etc.
* **Averaged axes.** A Z profile divides by the x-y extent of the CG domain and counts particles at any
  x, y (``-averagebeyonddomain 1``), as ``UniformGrid(..., average=("x", "y"))``.
* **No periodic images.** MercuryCG evaluates ``.data`` files without periodic images: in resolved (X, Y,
  XYZ) grids the kernel is cut at the box, and a contact across a periodic face is evaluated with the
  real, far-apart centres of its two particles and its short contact normal (projections of both centres
  on the normal bound the line integral; the tensor uses the short branch vector), which in practice
  drops most of it. Its fields within about a cutoff of a periodic face are therefore wrong: the density
  dips there (0.85 / 0.91 instead of ~1.05 in the first / last x column of the chute's XYZ Gauss file).
  :func:`mercurycg_sums` with ``images=False`` (its default) reproduces this artefact cell by cell;
  demcg's own default (``images=True``; plain ``UniformGrid.deposit``) wraps the kernel and the branch
  segments across periodic faces and is translation invariant (tests/test_match_mercury.py). Z and O
  profiles are not affected.
* **Visited grid points.** MercuryCG evaluates a contact only at the grid points whose centre lies within
  the cutoff of the bounding box of its two end points, per axis. Its 3-D Gauss stress weight (erf along
  the normal times a Gaussian across it) reaches up to ``sqrt(2)`` cutoffs from the segment ends, so the
  box clips it (about 0.3 % of the bulk XYZ stress). :func:`mercurycg_sums` applies the same clipping
  (the engine's ``"mercurycg"`` visiting rule, :mod:`demcg.engine.dispatch`); the exact kernels (and every
  Z profile) are not affected.
* **Time average.** ``-timeaverage`` is the arithmetic mean of the per-snapshot sums, as demcg's
  time-averaged sums; derived fields (velocity, kinetic stress) come from the averaged sums in both.
* **MomentumFlux** is the full ``sum m v v phi`` (not the kinetic stress), as demcg's ``momentum_flux``.
* **ParticleSize** ``sum a^k phi``: demcg has k = 0 (``number``) and k = 1 (``diameter / 2``) only.
* **Precision.** ``.stat`` values carry 6 significant digits; agreement is judged as relative 1e-5 where
  the value is not small and 1e-5 of the field's largest value where it is (:func:`deviation`).

Usage::

    stat = read_stat("chute.Z.Gauss_w0.5.stat")          # any MercuryCG StandardFields output
    snaps = list(demcg.read_series("chute.data", "all"))
    dev = compare_mercurycg(stat, snaps)                 # {"Density": Deviation(...), ...}
    grid, kernel = mercurycg_setup(stat)                 # or mercurycg_grid(...), mercurycg_kernel(...)
    cols = mercurycg_columns(mercurycg_sums(snaps[0], grid, kernel))   # MercuryCG's columns and sign

``python -m demcg.compat /work/shared/data`` prints the deviation table for every reference output.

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
import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import erf

from .engine.dispatch import mercurycg_visit
from .engine.sums import Sums
from .errors import InputError, ParameterError
from .grid import UniformGrid
from .kernels import Gaussian, Heaviside, Kernel, Linear, Lucy
from .snapshot import Contacts, Particles, Snapshot

FloatArray = NDArray[np.float64]

__all__ = [
    "MercuryStat", "read_stat", "mercurycg_kernel", "mercurycg_grid", "mercurycg_setup", "mercurycg_sums",
    "mercurycg_columns", "mean_sums", "MERCURY_FIELDS", "Deviation", "deviation",
    "LammpsProfile", "read_ave_chunk", "read_ave_time", "lammps_slab_grid", "lammps_chunk_columns",
    "lammps_atom_average_columns", "stress_cartesian_columns", "normal_only", "unit_masses",
    "bin_per_atom", "LAMMPS_SYM", "mercurycg_blocks", "compare_mercurycg",
]

AXES = "xyz"
#: MercuryCG's StandardFields compared by default
MERCURY_FIELDS: tuple[str, ...] = (
    "VolumeFraction", "Density", "Momentum", "MomentumFlux", "ContactStress", "InteractionForce",
)
_SYM6 = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))  # MercuryCG's MomentumFlux order
#: LAMMPS's order of the 6 per-atom tensor components (first index: branch / velocity)
LAMMPS_SYM: tuple[tuple[str, tuple[int, int]], ...] = (
    ("xx", (0, 0)), ("yy", (1, 1)), ("zz", (2, 2)), ("xy", (0, 1)), ("xz", (0, 2)), ("yz", (1, 2)),
)


# ============================================================================ MercuryCG .stat files
@dataclass
class MercuryStat:
    """One MercuryCG ``.stat`` file.

    Attributes
    ----------
    path: the file.
    stattype: resolved directions, e.g. ``"Z"``, ``"XYZ"``, ``"O"``.
    time_averaged: written with ``-timeaverage`` (one block).
    function: kernel name (``Gauss``, ``Lucy``, ``Linear``, ``Heaviside``).
    width: MercuryCG's ``-w`` (Gauss: standard deviation; others: cutoff radius) [length].
    cutoff: kernel support [length].
    lower, upper: (3,) CG domain [length].
    n: cells per axis.
    coord_names: the coordinate columns (``("z",)``, ``("x", "y", "z")``, ``()``).
    columns: field name -> (first, stop) column indices in a data row (0-based, Python slice).
    times: (B,) block times.
    coords: (P, len(coord_names)) evaluation points.
    data: (B, P, ncol) every value.
    """

    path: Path
    stattype: str
    time_averaged: bool
    function: str
    width: float
    cutoff: float
    lower: FloatArray
    upper: FloatArray
    n: tuple[int, int, int]
    coord_names: tuple[str, ...]
    columns: dict[str, tuple[int, int]]
    times: FloatArray
    coords: FloatArray
    data: FloatArray

    @property
    def n_points(self) -> int:
        """Evaluation points per block."""
        return int(self.coords.shape[0])

    def field(self, name: str) -> FloatArray:
        """(B, P, k) values of field ``name`` (a MercuryCG column group, e.g. ``"ContactStress"``)."""
        if name not in self.columns:
            raise ParameterError(f"{self.path.name} has no column {name!r}; it has {', '.join(self.columns)}")
        a, b = self.columns[name]
        return self.data[:, :, a:b]


def _floats_after(words: list[str], key: str, n: int, path: Path) -> list[float]:
    try:
        k = words.index(key)
        return [float(x) for x in words[k + 1:k + 1 + n]]
    except (ValueError, IndexError):
        raise InputError(path, f"header line 1 has no '{key}' followed by {n} number(s)", 1) from None


def read_stat(path: str | Path) -> MercuryStat:
    """Read a MercuryCG ``.stat`` file (StandardFields; any stat type; one or many blocks).

    Raises
    ------
    InputError
        if the header or the table is malformed (the message names the file and line).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise InputError(p, f"cannot open: {exc.strerror or exc}") from None
    lines = text.splitlines()
    if len(lines) < 3:
        raise InputError(p, "not a MercuryCG .stat file (fewer than 3 lines)")
    m = re.match(r"^\s*(TimeAveraged|TimeSmoothed)?CG<([A-Z]+)>\s", lines[0])
    if not m:
        raise InputError(p, "line 1 is not a MercuryCG header 'CG<..> min .. max .. n ..'", 1)
    words = lines[0].split()
    stattype = m.group(2)
    lower = np.array(_floats_after(words, "min", 3, p))
    upper = np.array(_floats_after(words, "max", 3, p))
    n3 = _floats_after(words, "n", 3, p)
    width = _floats_after(words, "width", 1, p)[0]
    kw = words.index("width")
    function = words[kw + 2] if kw + 2 < len(words) else ""
    rest = words[kw + 3:]
    cutoff = float(rest[rest.index("cutoff") + 1]) if "cutoff" in rest else width
    head = lines[1].split()
    if not head or head[0] != "time":
        raise InputError(p, "line 2 must start with 'time' (the column names)", 2)
    coord_names = tuple(h for h in head[1:] if h in ("x", "y", "z"))
    columns: dict[str, tuple[int, int]] = {}
    for h in head[1 + len(coord_names):]:
        mm = re.match(r"^(\d+)(?:-(\d+))?:(\w+)$", h)
        if not mm:
            raise InputError(p, f"unexpected column name {h!r}", 2)
        a = int(mm.group(1)) - 1
        b = int(mm.group(2) or mm.group(1))
        columns[mm.group(3)] = (a, b)
    ncol = max(b for _, b in columns.values()) if columns else 1 + len(coord_names)
    rows = [ln.split() for ln in lines[2:] if ln.strip()]
    for k, r in enumerate(rows):
        if len(r) != ncol:
            raise InputError(p, f"expected {ncol} values, found {len(r)}", k + 3)
    try:
        arr = np.array(rows, dtype=np.float64)
    except ValueError:
        raise InputError(p, "a table value is not a number") from None
    n = (int(n3[0]), int(n3[1]), int(n3[2]))
    npts = 1
    for k, ax in enumerate(AXES):
        if ax.upper() in stattype:
            npts *= n[k]
    if arr.shape[0] % npts:
        raise InputError(p, f"{arr.shape[0]} data rows are not a whole number of {npts}-point blocks")
    blocks = arr.reshape(arr.shape[0] // npts, npts, ncol)
    return MercuryStat(path=p, stattype=stattype, time_averaged=m.group(1) == "TimeAveraged",
                       function=function, width=width, cutoff=cutoff, lower=lower, upper=upper, n=n,
                       coord_names=coord_names, columns=columns, times=blocks[:, 0, 0].copy(),
                       coords=blocks[0, :, 1:1 + len(coord_names)].copy(), data=blocks)


# ============================================================================ MercuryCG set-up
def mercurycg_kernel(function: str, width: float, mercury_compatible: bool = True) -> Kernel:
    """The demcg kernel equal to MercuryCG's ``-function F -w W``.

    Parameters
    ----------
    function:
        ``Gauss``, ``Lucy``, ``Linear`` or ``Heaviside`` (MercuryCG's names, any case).
    width:
        ``-w``: the standard deviation for Gauss (cutoff 3W), the cutoff radius for the others [length].
    mercury_compatible:
        Gauss only: use MercuryCG's renormalised erf line integral (default) instead of the exact one.
    """
    key = function.strip().lower()
    if key == "gauss":
        return Gaussian(width=width, cutoff=3.0, mercury_compatible=mercury_compatible)
    if key == "lucy":
        return Lucy(radius=width)
    if key == "linear":
        return Linear(radius=width)
    if key == "heaviside":
        return Heaviside(radius=width)
    raise ParameterError(f"unknown MercuryCG function {function!r} (Gauss, Lucy, Linear, Heaviside)")


def mercurycg_grid(stattype: str, lower: ArrayLike, upper: ArrayLike,
                   n: Sequence[int] | int = 1) -> UniformGrid:
    """The grid of MercuryCG's ``-stattype C -x .. -y .. -z .. -nx .. -ny .. -nz ..``.

    Parameters
    ----------
    stattype:
        ``O``, ``X``, ``Y``, ``Z``, ``XY``, ``XZ``, ``YZ``, ``XYZ`` (a leading ``T`` is ignored).
    lower, upper:
        (3,) CG domain (MercuryCG's default is the simulation box) [length].
    n:
        cells per axis (3 values, or one used for every resolved axis; 1 along averaged axes).
    """
    st = stattype.upper().removeprefix("T")
    if not st or any(ch not in "OXYZ" for ch in st) or ("O" in st and st != "O"):
        raise ParameterError(f"unknown MercuryCG stattype {stattype!r}")
    res = [ax.upper() in st for ax in AXES]
    nn = [int(n)] * 3 if isinstance(n, int | np.integer) else [int(v) for v in n]
    if len(nn) != 3:
        raise ParameterError(f"n must be one count or three, got {n!r}")
    shape = [nn[k] if res[k] else 1 for k in range(3)]
    return UniformGrid(lower, upper, shape, average=tuple(AXES[k] for k in range(3) if not res[k]))


def mercurycg_setup(stat: MercuryStat, mercury_compatible: bool = True) -> tuple[UniformGrid, Kernel]:
    """Grid and kernel of the MercuryCG run that wrote ``stat``."""
    grid = mercurycg_grid(stat.stattype, stat.lower, stat.upper, stat.n)
    kernel = mercurycg_kernel(stat.function, stat.width, mercury_compatible)
    if not math.isclose(kernel.support, stat.cutoff, rel_tol=1e-6) and stat.stattype != "O":
        raise InputError(stat.path, f"kernel cutoff {stat.cutoff:g} does not match {stat.function} -w "
                                    f"{stat.width:g} (expected {kernel.support:g})", 1)
    return grid, kernel


def _periodic_pairs(snapshot: Snapshot) -> NDArray[np.bool_]:
    """Pair contacts whose raw centre difference is not their (minimum-image) branch vector."""
    c, x = snapshot.contacts, snapshot.particles.position
    raw = x[c.i] - x[c.j]
    tol = 1e-6 * max(float(np.max(snapshot.period)), 1e-300)
    return np.asarray(np.linalg.norm(raw - c.branch, axis=1) > tol)


def _mercury_visited(grid: UniformGrid, p: FloatArray, q: FloatArray,
                     cutoff: float) -> list[NDArray[np.int64]]:
    """Per axis, the cell indices MercuryCG visits for a contact between points p and q (CG.hcc's rule:
    cell centres within the cutoff of the bounding box of p and q, in index units)."""
    out = []
    for k in range(3):
        n = grid.shape3[k]
        if grid.averaged[k] or n == 1:
            out.append(np.arange(n, dtype=np.int64))
            continue
        inv = 1.0 / grid.spacing[k]
        pk = (p[k] - grid.lower[k]) * inv - 0.5
        qk = (q[k] - grid.lower[k]) * inv - 0.5
        ck = cutoff * inv
        lo = int(max(0.0, min(pk, qk) - ck + 1.0))
        hi = min(n, int(math.floor(max(pk, qk) + ck + 1.0)))
        out.append(np.arange(lo, max(lo, hi), dtype=np.int64))
    return out


def _mercury_periodic_psi(kernel: Kernel, xp: FloatArray, xq: FloatArray, n: FloatArray,
                          r: FloatArray) -> FloatArray:
    """MercuryCG's 3-D stress weight psi at points r (M, 3) of a contact evaluated without periodic images.

    ``xp`` is the real centre of particle P (the one the force acts on), ``xq`` the real centre of its
    partner I (across the periodic face, about a box length away) and ``n`` the short contact normal.
    As in MercuryCG (docs/mercury-format.md section 6), the projections of P and I on n bound the
    integral and the tangential distance is measured from P, so the weight is that of the segment from P
    to ``P - ((P - I).n) n``, with MercuryCG's cut-offs and, for Gauss, its prefactor for that signed
    length.
    """
    c = float(kernel.support)
    iN = (xq - r) @ n
    pN = (xp - r) @ n
    t2 = np.maximum(np.einsum("ij,ij->i", xp - r, xp - r) - pN * pN, 0.0)
    D = float((xp - xq) @ n)
    out = np.zeros(r.shape[0])
    ok = (iN <= c) & (pN >= -c) & (t2 <= c * c)
    if isinstance(kernel, Gaussian):
        w = kernel.width
        ws2 = math.sqrt(2.0) * w

        def g(u: float) -> float:
            return u * math.erf(u / ws2) + ws2 / math.sqrt(math.pi) * math.exp(-(u / ws2) ** 2)

        pref = 1.0 / (2.0 * math.pi * w * w * (1.0 - math.exp(-0.5 * (c / w) ** 2)))
        K = pref * 0.5 / (g(c + D) - g(-c))
        out[ok] = K * (erf(pN[ok] / ws2) - erf(iN[ok] / ws2)) * np.exp(-0.5 * t2[ok] / (w * w))
        return out
    ncs = c * c - t2
    ok &= (ncs > 0) & (iN * np.abs(iN) < ncs) & (pN * np.abs(pN) > -ncs)
    if ok.any():
        a = xp - D * n
        out[ok] = kernel.line_weight(r[ok], a, xp, dim=3)
    return out


def mercurycg_sums(snapshot: Snapshot, grid: UniformGrid, kernel: Kernel, images: bool = False) -> Sums:
    """The sums of one snapshot as MercuryCG computes them (fixed particles as a boundary).

    Parameters
    ----------
    snapshot:
        a snapshot with ``particles.fixed`` set (the MercuryDPM reader takes it from the restart file).
    grid, kernel:
        see :func:`mercurycg_setup`.
    images:
        ``False`` (default) reproduces MercuryCG: no periodic images; a contact across a periodic face is
        evaluated with its real, far-apart centres and its short normal (which in practice drops most of
        it); only the grid points within the cutoff of the centres' bounding box are visited. This is
        wrong within about a cutoff of a periodic face in X/Y/XYZ grids. ``True`` is demcg's own, correct
        treatment of periodic faces. Z and O profiles are the same either way.
    """
    resolved_periodic = any(snapshot.periodic[k] and not grid.averaged[k] for k in range(3))
    if images or not resolved_periodic:
        return grid._deposit(snapshot, kernel, exclude_fixed=True, visit=mercurycg_visit(kernel))
    flat = dataclasses.replace(snapshot, periodic=(False, False, False))
    c, fx = snapshot.contacts, snapshot.particles.fixed
    per = _periodic_pairs(snapshot) & ~fx[c.i] & ~fx[c.j]
    keep = ~per
    flat_c = Contacts(c.i[keep], c.j[keep], c.force[keep], c.branch[keep], c.point[keep])
    flat = dataclasses.replace(flat, contacts=flat_c)
    sums = grid._deposit(flat, kernel, exclude_fixed=True, visit=mercurycg_visit(kernel))
    if not per.any():
        return sums
    x = snapshot.particles.position
    centers = grid.centers()
    shp = grid.shape3
    cs = sums.contact_stress
    for m in np.flatnonzero(per):
        xp, xq, b = x[c.i[m]], x[c.j[m]], c.branch[m]
        n = b / np.linalg.norm(b)
        ix, iy, iz = _mercury_visited(grid, xp, xq, kernel.support)
        if not (ix.size and iy.size and iz.size):
            continue
        flat_idx = ((ix[:, None, None] * shp[1] + iy[None, :, None]) * shp[2] + iz[None, None, :]).reshape(-1)
        psi = _mercury_periodic_psi(kernel, xp, xq, n, centers[flat_idx])
        cs[flat_idx] += psi[:, None, None] * (-np.outer(c.force[m], b))[None]
    return sums


def mean_sums(sums: Iterable[Sums]) -> Sums:
    """Arithmetic mean of per-snapshot sums (MercuryCG's ``-timeaverage``, LAMMPS's ``fix ave/*``)."""
    total: Sums | None = None
    n = 0
    for s in sums:
        total = s.scaled(1.0) if total is None else total + s
        n += 1
    if total is None:
        raise ParameterError("no sums to average")
    return total.scaled(1.0 / n)


def mercurycg_columns(sums: Sums) -> dict[str, FloatArray]:
    """demcg sums as MercuryCG's StandardFields column groups, (C, k) each, MercuryCG's order and sign.

    ``ContactStress`` (XX XY XZ YX .. ZZ, first index the force) is compression-positive and includes the
    boundary (fixed-particle and wall) contacts; ``ParticleSize`` has only k = 0, 1.
    """
    C = sums.n_cells
    mf = sums.momentum_flux
    cs = -(sums.contact_stress + sums.wall_stress)
    return {
        "VolumeFraction": sums.volume.reshape(C, 1).copy(),
        "Density": sums.mass.reshape(C, 1).copy(),
        "Momentum": sums.momentum.copy(),
        "MomentumFlux": np.stack([mf[:, a, b] for a, b in _SYM6], axis=1),
        "ContactStress": cs.reshape(C, 9),
        "InteractionForce": sums.wall_force.copy(),
        "ParticleSize": np.stack([sums.number, 0.5 * sums.diameter], axis=1),
    }


# ============================================================================ comparisons
@dataclass(frozen=True)
class Deviation:
    """Deviation of demcg's values from a reference (one field, all components and points).

    Attributes
    ----------
    max_rel: largest ``|ours - ref| / |ref|`` over the entries that are not small (``|ref| >= small *
        scale``); 0 if there are none.
    max_abs: largest ``|ours - ref| / scale`` over all entries.
    scale: largest ``|ref|``.
    n: number of entries compared; n_large: how many are not small.
    """

    max_rel: float
    max_abs: float
    scale: float
    n: int
    n_large: int

    def ok(self, rtol: float = 1e-5, atol: float = 1e-5) -> bool:
        """Relative ``rtol`` where not small and ``atol`` of the largest value everywhere."""
        return self.max_rel <= rtol and self.max_abs <= atol


def deviation(ours: ArrayLike, ref: ArrayLike, small: float = 1e-3) -> Deviation:
    """Compare arrays of equal shape; entries with ``|ref| < small * max|ref|`` count as small."""
    a = np.asarray(ours, dtype=np.float64)
    b = np.asarray(ref, dtype=np.float64)
    if a.shape != b.shape:
        raise ParameterError(f"shapes differ: {a.shape} vs {b.shape}")
    scale = float(np.abs(b).max()) if b.size else 0.0
    d = np.abs(a - b)
    if scale == 0.0:
        return Deviation(0.0, float(d.max()) if d.size else 0.0, 0.0, int(b.size), 0)
    large = np.abs(b) >= small * scale
    rel = float((d[large] / np.abs(b[large])).max()) if large.any() else 0.0
    return Deviation(rel, float(d.max()) / scale, scale, int(b.size), int(large.sum()))


# ============================================================================ LAMMPS profiles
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


def mercurycg_blocks(stat: MercuryStat, snapshots: Sequence[Snapshot], images: bool = False,
                     mercury_compatible: bool = True) -> list[dict[str, FloatArray]]:
    """demcg's columns for every block of ``stat`` (one per snapshot, or the time average).

    Per-snapshot files: each block is matched to the snapshot of the same time (to 1e-4 relative, the
    printed precision of the times). ``-timeaverage`` files: the mean sums over all ``snapshots``.
    """
    grid, kernel = mercurycg_setup(stat, mercury_compatible)
    if stat.time_averaged:
        return [mercurycg_columns(mean_sums(mercurycg_sums(s, grid, kernel, images) for s in snapshots))]
    out = []
    for t in stat.times:
        match = [s for s in snapshots if math.isclose(s.time, float(t), rel_tol=1e-4, abs_tol=1e-12)]
        if not match:
            raise ParameterError(f"{stat.path.name}: no snapshot at t = {t:g}")
        out.append(mercurycg_columns(mercurycg_sums(match[0], grid, kernel, images)))
    return out


def compare_mercurycg(stat: MercuryStat, snapshots: Sequence[Snapshot],
                      fields: Sequence[str] = MERCURY_FIELDS, images: bool = False,
                      points: ArrayLike | None = None,
                      mercury_compatible: bool = True) -> dict[str, Deviation]:
    """Deviation of demcg from every block of a MercuryCG ``.stat`` file, per field.

    ``points`` (a boolean mask or indices over the evaluation points) restricts the comparison, e.g. to
    the cells of an XYZ grid farther than a cutoff from a periodic face.
    """
    ours = mercurycg_blocks(stat, snapshots, images, mercury_compatible)
    sel = np.arange(stat.n_points) if points is None else np.asarray(points)
    res = {}
    for name in fields:
        ref = stat.field(name)
        k = ref.shape[2]
        mine = np.stack([b[name][:, :k] for b in ours])
        if mine.shape[2] != k:
            ref = ref[:, :, :mine.shape[2]]
        res[name] = deviation(mine[:, sel], ref[:, sel])
    return res


# ============================================================================ report
def report(data: str | Path) -> list[tuple[str, str, float, float]]:
    """Compare demcg with every reference output in ``data`` (shared/data): rows of
    (run, field, max relative deviation where not small, max |deviation| / max |reference|).

    Run as ``python -m demcg.compat /work/shared/data``.
    """
    from .readers import lammps as lmp
    from .readers import mercury as merc

    root = Path(data)
    rows: list[tuple[str, str, float, float]] = []
    chute = root / "mercury" / "chute"
    if (chute / "chute.data").is_file():
        snaps = list(merc.read_series(chute / "chute.data", merc.list_times(chute / "chute.data")))
        for path in sorted(chute.glob("chute.*.stat")):
            stat = read_stat(path)
            for name, dev in compare_mercurycg(stat, snaps, MERCURY_FIELDS + ("ParticleSize",)).items():
                rows.append((f"mercury {path.name}", name, dev.max_rel, dev.max_abs))
    lchute = root / "lammps" / "chute"
    if (lchute / "profile_sums_per_volume.txt").is_file():
        pat = lchute / "post" / "particles_*.dump"
        snaps = list(lmp.read_series(pat, lmp.list_times(pat)))
        grid = lammps_slab_grid(snaps[0], 0.005, 60)
        ours = lammps_chunk_columns(mean_sums(grid.deposit(s, Heaviside(), contacts="particles")
                                              for s in snaps))
        ref = read_ave_chunk(lchute / "profile_sums_per_volume.txt")[-1]
        for name in ref.names[3:]:
            dev = deviation(ours[name], ref[name])
            rows.append(("lammps profile_sums_per_volume", name, dev.max_rel, dev.max_abs))
        unit = mean_sums(grid.deposit(unit_masses(s), Heaviside(), contacts="particles") for s in snaps)
        avg = lammps_atom_average_columns(unit, grid)
        ref = read_ave_chunk(lchute / "profile_atom_averages.txt")[-1]
        for name in ("vx", "vy", "vz", "density/number"):
            dev = deviation(avg[name], ref[name])
            rows.append(("lammps profile_atom_averages", name, dev.max_rel, dev.max_abs))
        g160 = lammps_slab_grid(snaps[0], 0.005, 160)
        for which in ("avg5", "per_snapshot"):
            blocks = read_ave_time(lchute / f"stress_cartesian_{which}.txt")
            if which == "avg5":
                pairs = [(blocks[-1], snaps)]
            else:
                pairs = [(b, [s]) for b, s in zip(blocks, snaps, strict=True)]
            for k in ("c_sc[6]", "c_sc[7]", "c_sc[8]"):
                devs = []
                for blk, ss in pairs:
                    sc = stress_cartesian_columns(mean_sums(g160.deposit(normal_only(s), Heaviside())
                                                            for s in ss))
                    devs.append(deviation(sc[k], blk[k]))
                rows.append((f"lammps stress_cartesian_{which}", k, max(d.max_rel for d in devs),
                             max(d.max_abs for d in devs)))
    gchute = root / "liggghts" / "chute"
    if (gchute / "post").is_dir():
        pat = gchute / "post" / "particles_*.dump"
        snaps = list(lmp.read_series(pat, lmp.list_times(pat)))
        ours6 = np.zeros(6)
        ref6 = np.zeros(6)
        for s in snaps:
            box = mercurycg_grid("O", s.lower, s.upper)
            col = lammps_chunk_columns(box.deposit(s, Heaviside(), contacts="particles"))
            ours6 += np.array([col["v_c" + n][0] for n, _ in LAMMPS_SYM]) * float(np.prod(s.period))
            t = s.metadata["atom_stress"]["sa"]
            ref6 += np.array([t[:, a, b].sum() for _, (a, b) in LAMMPS_SYM])
        for q, (n, _) in enumerate(LAMMPS_SYM):
            r = float(ours6[q] / ref6[q] - 1.0)
            rows.append(("liggghts whole-box virial vs c_sa (5 snapshots)", "sigma_" + n, r, abs(r)))
    return rows


def _main(argv: Sequence[str] | None = None) -> int:
    import sys

    args = list(sys.argv[1:] if argv is None else argv)
    data = Path(args[0]) if args else Path("/work/shared/data")
    rows = report(data)
    width = max((len(r[0]) for r in rows), default=10)
    print(f"{'run':<{width}}  {'field':<16}  {'max rel (not small)':>19}  {'max |d|/max|ref|':>16}")
    for run, name, rel, ab in rows:
        print(f"{run:<{width}}  {name:<16}  {rel:>19.2e}  {ab:>16.2e}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(_main())
