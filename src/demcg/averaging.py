"""Streaming time (or ensemble) averages of coarse-grained fields, with standard errors.

:class:`TimeAverager` takes one :class:`~demcg.engine.sums.Sums` per snapshot and holds only

* the running total of the sums (the mean fields are derived from the averaged sums, as MercuryCG's
  ``-timeaverage`` does: velocity and kinetic stress from the averaged density, momentum and momentum
  flux), and
* Welford's running mean and sum of squared deviations of each requested *derived* field, for its
  standard error across snapshots ``std(ddof=1) / sqrt(n)``.

Memory is bounded: a few arrays of the mesh size, whatever the number of snapshots. With ``n = 1``
the standard errors are NaN (undefined), never 0.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from .engine.sums import Sums
from .errors import ParameterError
from .fields import check_names, check_sign, derive

FloatArray = NDArray[np.float64]

__all__ = ["TimeAverager"]


@njit(cache=True)
def _welford(x: FloatArray, mean: FloatArray, m2: FloatArray, n: float) -> None:
    """Welford's update with one more sample ``x`` (the n-th), in one pass and in place (no fastmath:
    the same IEEE operations as ``d = x - mean; mean += d / n; m2 += d * (x - mean)`` in numpy)."""
    for k in range(x.shape[0]):
        d = x[k] - mean[k]
        mean[k] += d / n
        m2[k] += d * (x[k] - mean[k])


#: fields without a standard error (booleans)
_NO_SE = frozenset({"occupied"})


class TimeAverager:
    """Accumulate per-snapshot sums; give the averaged sums and the standard errors of derived fields.

    Parameters
    ----------
    n_cells:
        Number of evaluation points of the mesh.
    dim, empty_axis:
        Dimension of the simulation and its unsolved axis (2-D), for the derived fields.
    sign:
        "tension" or "compression" (the standard errors do not depend on it).
    names:
        Derived fields whose standard errors to keep (default all; an empty selection keeps none, and the
        per-snapshot fields are then never derived: only the sums are accumulated).
    """

    def __init__(
        self,
        n_cells: int,
        *,
        dim: int = 3,
        empty_axis: int | None = None,
        sign: str = "tension",
        names: Iterable[str] | None = None,
    ) -> None:
        self.n_cells = int(n_cells)
        self.dim = int(dim)
        self.empty_axis = empty_axis if dim == 2 else None
        self.sign = check_sign(sign)
        sel = None if names is None else ((names,) if isinstance(names, str) else tuple(names))
        self.names = () if sel == () else tuple(n for n in check_names(sel) if n not in _NO_SE)
        self.n = 0
        self.times: list[float] = []
        self._total = Sums.zeros(self.n_cells)
        self._mean: dict[str, FloatArray] = {}
        self._m2: dict[str, FloatArray] = {}

    def add(self, sums: Sums, time: float | None = None, dim: int | None = None) -> None:
        """Add one snapshot's sums (``dim``, when given, must match the first snapshot's)."""
        if sums.n_cells != self.n_cells:
            raise ParameterError(f"sums have {sums.n_cells} cells, the average has {self.n_cells}")
        if dim is not None and int(dim) != self.dim:
            raise ParameterError(f"cannot average a {dim}-D snapshot with {self.dim}-D ones")
        self._total += sums
        self.n += 1
        derived = derive(sums, self.dim, self.empty_axis, self.sign) if self.names else {}
        for name in self.names:
            x = np.ascontiguousarray(derived[name], dtype=np.float64)
            if self.n == 1:
                self._mean[name] = x.copy()  # C-contiguous, so the flat views below write through
                self._m2[name] = np.zeros(x.shape)
                continue
            _welford(x.reshape(-1), self._mean[name].reshape(-1), self._m2[name].reshape(-1), float(self.n))
        if time is not None:
            self.times.append(float(time))

    def add_total(self, sums: Sums, times: Sequence[float | None]) -> None:
        """Add the *sum* of the sums of ``len(times)`` snapshots at once (no standard errors kept only).

        For callers that accumulate the snapshots themselves (e.g. ``UniformGrid.deposit(..., out=)``);
        refused when standard errors are kept, which need each snapshot's fields.
        """
        if self.names:
            raise ParameterError("add_total needs an average without standard errors (names=())")
        if sums.n_cells != self.n_cells:
            raise ParameterError(f"sums have {sums.n_cells} cells, the average has {self.n_cells}")
        self._total += sums
        self.n += len(times)
        self.times.extend(float(t) for t in times if t is not None)

    def merge(self, other: TimeAverager) -> None:
        """Append the snapshots of ``other`` (taken after this one's) to this average.

        Chan, Golub & LeVeque's pairwise update of the running means and squared deviations; equal to
        adding ``other``'s snapshots one by one (:meth:`add`) to rounding. Used to combine the partial
        averages of Dask tasks (:mod:`demcg.parallel`).
        """
        if other.n == 0:
            return
        if (other.n_cells, other.dim, other.names) != (self.n_cells, self.dim, self.names):
            raise ParameterError("cannot merge averages of different meshes, dimensions or field selections")
        n = self.n + other.n
        self._total += other._total
        for name in self.names:
            x = other._mean[name]
            if self.n == 0:
                self._mean[name] = x.copy()
                self._m2[name] = other._m2[name].copy()
                continue
            delta = x - self._mean[name]
            if other.n == 1:  # exactly the update of add(): merging one-snapshot averages is bit for bit serial
                self._mean[name] += delta / n
                self._m2[name] += delta * (x - self._mean[name])
                continue
            self._mean[name] += delta * (other.n / n)
            self._m2[name] += other._m2[name] + delta * delta * (self.n * other.n / n)
        self.n = n
        self.times.extend(other.times)

    def mean_sums(self) -> Sums:
        """The averaged sums (total / n)."""
        if self.n == 0:
            raise ParameterError("no snapshots to average")
        return self._total.scaled(1.0 / self.n)

    def mean_of_derived(self) -> dict[str, FloatArray]:
        """Arithmetic mean across snapshots of each per-snapshot derived field (not the reported mean)."""
        return {k: v.copy() for k, v in self._mean.items()}

    def standard_errors(self) -> dict[str, FloatArray]:
        """``std(ddof=1)/sqrt(n)`` of each per-snapshot derived field; NaN when ``n < 2``."""
        if self.n < 2:
            return {k: np.full_like(v, np.nan) for k, v in self._mean.items()}
        return {k: np.sqrt(np.maximum(m2, 0.0) / (self.n - 1) / self.n) for k, m2 in self._m2.items()}

    def state(self) -> dict[str, Any]:
        """A summary (number of snapshots and times) for metadata."""
        return {"n_snapshots": self.n, "times": list(self.times)}
