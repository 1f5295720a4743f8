"""How far demcg's values are from a reference program's (:func:`deviation`), and means of sums."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..engine.sums import Sums
from ..errors import ParameterError

FloatArray = NDArray[np.float64]

__all__ = ["Deviation", "deviation", "mean_sums"]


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

