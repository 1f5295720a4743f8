"""Reproduce MercuryCG (MercuryDPM's coarse-graining program) and read its ``.stat`` files.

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
  :func:`mercurycg_sums` with ``images=False`` (its default) reproduces this artefact cell by cell
  (compiled: :func:`demcg.engine.uniform.mercury_segments.mercury_periodic_stress`);
  demcg's own default (``images=True``; plain ``UniformGrid.deposit``) wraps the kernel and the branch
  segments across periodic faces and is translation invariant (tests/validation/test_match_mercury.py). Z and O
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

``python tests/validation/report.py`` (in the repository) prints the deviation table for every reference
output of the shared data.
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

from ..engine.dispatch import mercurycg_visit
from ..engine.sums import Sums
from ..errors import InputError, ParameterError
from ..kernels import Gaussian, Heaviside, Kernel, Linear, Lucy
from ..meshes.uniform import GridAccumulator, UniformGrid
from ..snapshot import Contacts, Snapshot
from .deviation import Deviation, deviation, mean_sums

FloatArray = NDArray[np.float64]

__all__ = [
    "MercuryStat", "read_stat", "mercurycg_kernel", "mercurycg_grid", "mercurycg_setup", "mercurycg_sums",
    "mercurycg_columns", "mercurycg_blocks", "compare_mercurycg", "MERCURY_FIELDS", "MERCURY_SUMS",
    "mercurycg_mean_sums", "mean_sums",
]

AXES = "xyz"
#: MercuryCG's StandardFields compared by default
MERCURY_FIELDS: tuple[str, ...] = (
    "VolumeFraction", "Density", "Momentum", "MomentumFlux", "ContactStress", "InteractionForce",
)
#: the sums MercuryCG's StandardFields columns are made of (:func:`mercurycg_columns`): what
#: :func:`mercurycg_sums` deposits by default (13 particle channels of 20, no ``contact_number``, ``fabric``)
MERCURY_SUMS: frozenset[str] = frozenset({"volume", "mass", "momentum", "momentum_flux", "number", "diameter",
                                          "contact_stress", "wall_stress", "wall_force"})
_SYM6 = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))  # MercuryCG's MomentumFlux order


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


def mercurycg_sums(snapshot: Snapshot, grid: UniformGrid, kernel: Kernel, images: bool = False,
                   sums: Iterable[str] | None = MERCURY_SUMS, out: GridAccumulator | None = None) -> Sums:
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
    sums:
        the sums to deposit: default :data:`MERCURY_SUMS`, those MercuryCG's columns are made of
        (:func:`mercurycg_columns`; the others are zeros, absent from :attr:`Sums.present`); ``None``: all.
    out:
        a running sum (``grid.accumulator(sums)``) this snapshot's sums are added to (the returned
        :class:`Sums` views its total); see :func:`mercurycg_mean_sums`.
    """
    acc = out if out is not None else grid.accumulator(sums)
    return _mercurycg_accumulate(snapshot, grid, kernel, images, sums, acc).sums()


def _mercurycg_accumulate(snapshot: Snapshot, grid: UniformGrid, kernel: Kernel, images: bool,
                          sums: Iterable[str] | None, acc: GridAccumulator) -> GridAccumulator:
    """:func:`mercurycg_sums` of one snapshot added to ``acc`` (no :class:`Sums` made)."""
    if sums is not None and acc.layout.sums != frozenset(sums):
        raise ParameterError("mercurycg_sums: the accumulator holds other sums than those asked for")
    visit = mercurycg_visit(kernel)
    resolved_periodic = any(snapshot.periodic[k] and not grid.averaged[k] for k in range(3))
    if images or not resolved_periodic:
        return grid._accumulate(snapshot, kernel, exclude_fixed=True, visit=visit, sums=sums, out=acc)
    flat = dataclasses.replace(snapshot, periodic=(False, False, False))
    c, fx = snapshot.contacts, snapshot.particles.fixed
    per = _periodic_pairs(snapshot) & ~fx[c.i] & ~fx[c.j]
    keep = ~per
    flat_c = Contacts(c.i[keep], c.j[keep], c.force[keep], c.branch[keep], c.point[keep])
    flat = dataclasses.replace(flat, contacts=flat_c)
    grid._accumulate(flat, kernel, exclude_fixed=True, visit=visit, sums=sums, out=acc)
    if not per.any() or "contact_stress" not in acc.layout.channels:
        return acc
    m = np.flatnonzero(per)
    cs = _contact_stress_view(acc)
    if isinstance(kernel, Gaussian):
        _periodic_stress_compiled(snapshot, grid, kernel, m, cs)
    else:
        _periodic_stress_numpy(snapshot, grid, kernel, m, cs)
    return acc


def _contact_stress_view(acc: GridAccumulator) -> FloatArray:
    """The (C, 3, 3) contact stresses of ``acc``, a view of its pair-contact group (allocated if not yet
    written)."""
    ch0, width = acc.layout.channels["contact_stress"]
    g0, g1 = acc.layout.group(ch0)
    if (g0, g1) != (ch0, ch0 + width):  # the group is contact_stress alone: a contiguous view
        raise AssertionError("contact_stress does not fill its channel group")
    if g0 not in acc.groups:
        acc.groups[g0] = np.zeros((*acc.shape3, g1 - g0))
    return acc.groups[g0].reshape(-1, 3, 3)


def mercurycg_mean_sums(snapshots: Iterable[Snapshot], grid: UniformGrid, kernel: Kernel, images: bool = False,
                        sums: Iterable[str] | None = MERCURY_SUMS) -> Sums:
    """MercuryCG's ``-timeaverage``: the mean of :func:`mercurycg_sums` over ``snapshots``, deposited into one
    running accumulator (no per-snapshot arrays: the same sums as :func:`mean_sums` of the per-snapshot sums,
    to round-off). A lazy series (not a list or tuple, e.g. ``read_series(...)``) is read one snapshot ahead
    by a helper thread (:func:`demcg.series.runner.prefetched`) while this one is deposited."""
    from ..series.runner import prefetched

    acc = grid.accumulator(sums)
    n = 0
    for s in snapshots if isinstance(snapshots, Sequence) else prefetched(snapshots):
        _mercurycg_accumulate(s, grid, kernel, images, sums, acc)
        n += 1
    if n == 0:
        raise ParameterError("no snapshots to average")
    for a in acc.groups.values():  # in place: Sums.scaled would copy every sum, the absent ones' zeros too
        a *= 1.0 / n
    return acc.sums()


def _periodic_stress_compiled(snapshot: Snapshot, grid: UniformGrid, kernel: Gaussian, m: NDArray[np.int64],
                              cs: FloatArray) -> None:
    """Add MercuryCG's Gauss stress (C, 3, 3) of the periodic contacts ``m`` to ``cs`` (compiled:
    :func:`demcg.engine.uniform.mercury_segments.mercury_periodic_stress`)."""
    from ..engine.uniform.mercury_segments import mercury_periodic_stress

    c, x = snapshot.contacts, snapshot.particles.position
    b = c.branch[m]
    nrm = np.ascontiguousarray(b / np.linalg.norm(b, axis=1)[:, None])
    fb = np.ascontiguousarray(-(c.force[m][:, :, None] * b[:, None, :]).reshape(-1, 9))
    cx, cy, cz = (np.ascontiguousarray(grid.axis_centers(k), dtype=np.float64) for k in range(3))
    mercury_periodic_stress(np.ascontiguousarray(x[c.i[m]]), np.ascontiguousarray(x[c.j[m]]), nrm, fb, cx, cy, cz,
                            np.asarray(grid.lower, dtype=np.float64), np.asarray(grid.spacing, dtype=np.float64),
                            np.asarray(grid.averaged, dtype=np.bool_), float(kernel.support), float(kernel.width),
                            cs.reshape(-1))


def _periodic_stress_numpy(snapshot: Snapshot, grid: UniformGrid, kernel: Kernel, m: NDArray[np.int64],
                           cs: FloatArray) -> None:
    """The same for any point-mode kernel, one contact at a time in NumPy (the reference of the compiled
    loop, tests/unit/test_mercury_fast.py)."""
    c, x = snapshot.contacts, snapshot.particles.position
    centers = grid.centers()
    shp = grid.shape3
    for q in m:
        xp, xq, b = x[c.i[q]], x[c.j[q]], c.branch[q]
        n = b / np.linalg.norm(b)
        ix, iy, iz = _mercury_visited(grid, xp, xq, kernel.support)
        if not (ix.size and iy.size and iz.size):
            continue
        flat_idx = ((ix[:, None, None] * shp[1] + iy[None, :, None]) * shp[2] + iz[None, None, :]).reshape(-1)
        psi = _mercury_periodic_psi(kernel, xp, xq, n, centers[flat_idx])
        cs[flat_idx] += psi[:, None, None] * (-np.outer(c.force[q], b))[None]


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


def mercurycg_blocks(stat: MercuryStat, snapshots: Sequence[Snapshot], images: bool = False,
                     mercury_compatible: bool = True) -> list[dict[str, FloatArray]]:
    """demcg's columns for every block of ``stat`` (one per snapshot, or the time average).

    Per-snapshot files: each block is matched to the snapshot of the same time (to 1e-4 relative, the
    printed precision of the times). ``-timeaverage`` files: the mean sums over all ``snapshots``.
    """
    grid, kernel = mercurycg_setup(stat, mercury_compatible)
    if stat.time_averaged:
        return [mercurycg_columns(mercurycg_mean_sums(snapshots, grid, kernel, images))]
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

