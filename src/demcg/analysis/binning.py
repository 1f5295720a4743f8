"""Raw particle averages in bins (no kernel): the "DEM" curves that coarse-grained profiles are compared to."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from ..snapshot import Snapshot

FloatArray = NDArray[np.float64]


def binned_particle_mean(snapshots: Iterable[Snapshot], lower: float, upper: float, bins: int,
                         axis: int = 1) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Particle velocities averaged in slabs along ``axis``, pooled over the snapshots.

    Parameters
    ----------
    snapshots:
        One or many snapshots (e.g. ``demcg.read_series(case)``); all particles of all of them are pooled.
    lower, upper:
        Range of the slabs along ``axis`` [m].
    bins:
        Number of slabs.
    axis:
        0, 1 or 2 (x, y, z).

    Returns
    -------
    centres, mean_velocity, count
        (bins,) slab centres [m], (bins, 3) number-averaged particle velocity [m/s] (NaN in empty
        slabs), (bins,) number of particle samples per slab.
    """
    if bins < 1:
        raise ParameterError(f"bins must be at least 1, got {bins}")
    if not upper > lower:
        raise ParameterError(f"the bin range must have upper > lower, got [{lower}, {upper}]")
    if axis not in (0, 1, 2):
        raise ParameterError(f"axis must be 0, 1 or 2, got {axis}")
    edges = np.linspace(lower, upper, bins + 1)
    total = np.zeros((bins, 3))
    count = np.zeros(bins)
    for snap in snapshots:
        y = snap.particles.position[:, axis]
        inside = (y >= lower) & (y < upper)
        k = np.clip(np.searchsorted(edges, y[inside], side="right") - 1, 0, bins - 1)
        np.add.at(total, k, snap.particles.velocity[inside])
        np.add.at(count, k, 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count[:, None] > 0, total / np.maximum(count, 1.0)[:, None], np.nan)
    return 0.5 * (edges[1:] + edges[:-1]), mean, count
