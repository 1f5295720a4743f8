"""The geometry of a run from its own data: the depth axis, the flow direction, the bed's extent.

A granular physicist reads these off the run before binning anything; the CLI's defaults do the same:

* :func:`depth_axis`: the coordinate axis most anti-parallel to gravity (the run's own gravity vector:
  OpenFOAM ``constant/g``, LAMMPS/LIGGGHTS ``fix gravity``, MercuryDPM's restart header). Profiles are
  taken along it, and "up" is against gravity.
* :func:`flow_axis`: of the two other axes, the one of the largest mean velocity of the moving
  particles (a chute's down-slope direction), else the one of the largest gravity component.
* :func:`particle_extent`: where the particles are along an axis (surfaces included, fixed base particles
  included), the default profile range instead of the domain box (a tall box wastes the bins; a header box
  can cut off a base below 0).
* :func:`fixed_top`: the top of the fixed (boundary) particles along the up direction, the base of a rough
  chute when the run marks them.
* :func:`default_bins`: enough bins for a spacing of at most half the kernel width.

Lengths are in the run's own length unit (m for SI runs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError

if TYPE_CHECKING:
    from ..snapshot import Snapshot

FloatArray = NDArray[np.float64]

__all__ = ["AXES", "ProfileLayout", "profile_layout", "mean_velocity", "depth_axis", "flow_axis", "shear_component", "particle_extent", "fixed_top", "boundary_particles",
           "default_bins", "MIN_BINS", "wall_zone"]

AXES = ("x", "y", "z")
#: the fewest bins a default profile gets
MIN_BINS = 50


def depth_axis(gravity: ArrayLike | None, empty_axis: int | None = None) -> tuple[int, int]:
    """``(axis, up)``: the axis most anti-parallel to gravity and the sign of "up" along it (+1 or -1).

    Parameters
    ----------
    gravity:
        The run's gravitational acceleration (3 components, m/s^2), or ``None`` when the input does not say.
    empty_axis:
        The unsolved axis of a 2-D run (never the depth axis).

    Raises
    ------
    ParameterError
        No gravity known (or zero): the depth axis must be given with ``--axis``.
    """
    if gravity is None:
        raise ParameterError("the run does not record its gravity, so the profile axis is unknown: give --axis x|y|z")
    g = np.asarray(gravity, dtype=np.float64).reshape(3).copy()
    if empty_axis is not None:
        g[empty_axis] = 0.0
    if not np.all(np.isfinite(g)) or not np.any(g != 0.0):
        raise ParameterError(f"the run's gravity {tuple(float(v) for v in np.asarray(gravity, float).ravel())} "
                             "gives no depth direction: give --axis x|y|z")
    k = int(np.argmax(np.abs(g)))
    return k, (1 if g[k] < 0 else -1)


def flow_axis(mean_velocity: ArrayLike | None, depth: int, gravity: ArrayLike | None = None,
              empty_axis: int | None = None) -> int:
    """The flow direction: of the axes other than ``depth`` (and the 2-D empty axis), the one of the largest
    ``|mean velocity|``; without motion, the one of the largest ``|gravity|`` component; else the first."""
    others = [k for k in range(3) if k != depth and k != empty_axis]
    for vec in (mean_velocity, gravity):
        if vec is None:
            continue
        v = np.abs(np.asarray(vec, dtype=np.float64).reshape(3))
        if np.all(np.isfinite(v)) and max(v[k] for k in others) > 0:
            return max(others, key=lambda k: v[k])
    return others[0]


def shear_component(flow: int, depth: int) -> str:
    """The shear stress component of a flow along ``flow`` sheared along ``depth``: ``"xz"`` for (x, z)."""
    a, b = sorted((flow, depth))
    return AXES[a] + AXES[b]


def particle_extent(snapshot: Snapshot, axis: int) -> tuple[float, float]:
    """``(lo, hi)``: the lowest and highest particle surface along ``axis`` (fixed particles included).

    Falls back on the domain box when there are no particles.
    """
    p = snapshot.particles
    if p.n == 0:
        return float(snapshot.lower[axis]), float(snapshot.upper[axis])
    x = p.position[:, axis]
    r = 0.5 * p.diameter
    return float(np.min(x - r)), float(np.max(x + r))


def boundary_particles(snapshot: Snapshot) -> NDArray[np.bool_]:
    """The particles that belong to a boundary: those the run marks as fixed, else those that do not move at
    all (velocity and angular velocity exactly zero: frozen, as LIGGGHTS/LAMMPS ``fix freeze`` leaves them) when
    some others do. Resting particles of a static bed are never exactly at rest, so they are not counted."""
    p = snapshot.particles
    if p.n == 0:
        return np.zeros(0, dtype=bool)
    if np.any(p.fixed):
        return np.asarray(p.fixed, dtype=bool)
    still = np.all(p.velocity == 0.0, axis=1) & np.all(p.angular_velocity == 0.0, axis=1)
    return still if np.any(~still) else np.zeros(p.n, dtype=bool)


def fixed_top(snapshot: Snapshot, axis: int, up: int = 1) -> float | None:
    """The top surface (along ``up * axis``) of the boundary particles beneath the flow: the base of a rough
    chute (``None`` without any).

    Boundary particles are :func:`boundary_particles`; only those whose centre lies below the lowest 5 % of the
    moving particles' centres count (the base, not a side wall made of frozen particles).
    """
    p = snapshot.particles
    fixed = boundary_particles(snapshot)
    if not np.any(fixed) or np.all(fixed):
        return None
    h = up * p.position[:, axis]
    below = fixed & (h < np.quantile(h[~fixed], 0.05))
    if not np.any(below):
        return None
    return float(up * np.max(h[below] + 0.5 * p.diameter[below]))


#: the fraction of the kernel's weight allowed outside a boundary before a field counts as diluted
DILUTION = 0.01


def wall_zone(kernel: Any) -> float:
    """How far from a boundary (base, floor, wall, free surface) the kernel still reaches across it, diluting the
    fields: the distance where the kernel's 1-D marginal keeps more than ``1 - DILUTION`` of its weight on one
    side. A Gaussian of standard deviation w: ``2.326 w`` (``P(X > r) = 1 %``), at most its cutoff; a compact
    kernel (Lucy, linear, top-hat): its radius; cell binning: 0 (length unit)."""
    from scipy.special import erfcinv

    support = float(getattr(kernel, "support", 0.0) or 0.0)
    width = getattr(kernel, "width", None)
    if type(kernel).__name__ == "Gaussian" and width is not None:
        return min(float(width) * math.sqrt(2.0) * float(erfcinv(2.0 * DILUTION)), support)
    return support


def default_bins(length: float, width: float | None, minimum: int = MIN_BINS) -> int:
    """Bins over ``length`` for a spacing of at most half the kernel ``width`` (at least ``minimum``)."""
    if width is None or not width > 0 or not length > 0:
        return minimum
    return max(minimum, int(math.ceil(length / (0.5 * width) - 1e-9)))


@dataclass(frozen=True)
class ProfileLayout:
    """Where a 1-D profile goes: its axis, "up" along it, its range and bins, and what was read off the data.

    Attributes
    ----------
    axis, up:
        Axis index and the sign of "up" (against gravity) along it.
    lo, hi, bins:
        The profile range (length unit) and the number of bins.
    axis_source, range_source, bins_source:
        ``"given"`` or where the default came from (``"gravity"``, ``"particles"``, ``"kernel width"``).
    flow:
        The flow axis (:func:`flow_axis`).
    base:
        Top of the fixed particles (``None`` without any).
    notes:
        Warnings for the user (bins much coarser than the kernel, ...), one line each.
    """

    axis: int
    up: int
    lo: float
    hi: float
    bins: int
    flow: int
    base: float | None
    axis_source: str
    range_source: str
    bins_source: str
    notes: tuple[str, ...] = ()

    @property
    def spacing(self) -> float:
        """Bin spacing (length unit)."""
        return (self.hi - self.lo) / self.bins

    def metadata(self, snapshot: Snapshot, kernel: Any) -> dict[str, Any]:
        """The ``# key: value`` lines a profile CSV carries so that the fits find the geometry again
        (``kernel_reach``: :func:`wall_zone` of ``kernel``)."""
        g = snapshot.gravity
        meta: dict[str, Any] = {"axis_source": self.axis_source, "up": self.up, "flow_axis": AXES[self.flow],
                                "shear": shear_component(self.flow, self.axis), "kernel_reach": wall_zone(kernel)}
        if g is not None:
            meta["gravity"] = [float(v) for v in np.asarray(g, float).ravel()]
        if self.base is not None:
            meta["base_fixed_top"] = self.base
        moving = ~boundary_particles(snapshot)
        if np.any(moving):
            meta["d_mean"] = float(np.mean(snapshot.particles.diameter[moving]))
        return meta


def mean_velocity(snapshot: Snapshot) -> FloatArray | None:
    """Mass-weighted mean velocity of the moving (not fixed) particles (``None`` without any)."""
    p = snapshot.particles
    moving = ~boundary_particles(snapshot)
    if not np.any(moving) or not np.sum(p.mass[moving]) > 0:
        return None
    return np.asarray(np.average(p.velocity[moving], axis=0, weights=p.mass[moving]), dtype=np.float64)


def profile_layout(snapshot: Snapshot, axis: int | None, range_: tuple[float, float] | None, bins: int | None,
                   width: float | None, support: float) -> ProfileLayout:
    """The layout of a depth profile of ``snapshot``: every ``None`` is read off the data.

    * axis: :func:`depth_axis` of the run's gravity (refused without one);
    * range: the particles' extent (:func:`particle_extent`), from the lowest particle surface (the base
      included) to the highest plus ``max(support, 5 %)`` so that the smoothed free surface is inside;
    * bins: :func:`default_bins` (spacing at most half the kernel ``width``); a given count whose spacing is
      more than the kernel ``width`` is kept with a note (the profile then under-resolves the kernel).
    """
    notes: list[str] = []
    if axis is None:
        ax, up = depth_axis(snapshot.gravity, snapshot.empty_axis)
        axis_source = "gravity"
    else:
        ax, axis_source = axis, "given"
        up = 1  # "up" is +axis unless this is the depth axis and gravity points along +axis
        try:
            dk, dup = depth_axis(snapshot.gravity, snapshot.empty_axis)
        except ParameterError:
            dk, dup = -1, 1
        if dk == ax:
            up = dup
    if range_ is None:
        lo, hi = particle_extent(snapshot, ax)
        pad = max(support, 0.05 * (hi - lo))  # above the free surface: "up" is +axis or -axis
        lo, hi = (lo, hi + pad) if up > 0 else (lo - pad, hi)
        range_source = "particles"
    else:
        (lo, hi), range_source = (float(range_[0]), float(range_[1])), "given"
    if bins is None:
        n, bins_source = default_bins(hi - lo, width), "kernel width"
    else:
        n, bins_source = bins, "given"
        if width is not None and (hi - lo) / n > width:
            notes.append(f"bins of {(hi - lo) / n:.3g} are wider than the kernel width {width:.3g}: the profile "
                         f"under-resolves the kernel (--bins {default_bins(hi - lo, width)} gives half its width)")
    return ProfileLayout(axis=ax, up=up, lo=lo, hi=hi, bins=n,
                         flow=flow_axis(mean_velocity(snapshot), ax, snapshot.gravity, snapshot.empty_axis),
                         base=fixed_top(snapshot, ax, up), axis_source=axis_source, range_source=range_source,
                         bins_source=bins_source, notes=tuple(notes))
