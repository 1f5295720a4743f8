"""Kernel-gradient sums on uniform grids (numba): ``sum m G``, ``sum m grad G`` and ``sum m v (x) grad G``
at the cell centres, for :func:`demcg.analysis.rheology.gradient_sums` (rule ``grid`` of
:mod:`demcg.engine.dispatch`)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["grid_gradient_sums"]


@njit(cache=True)
def grid_gradient_sums(q: NDArray[np.float64], src: NDArray[np.int64], mass: NDArray[np.float64],
                        mv: NDArray[np.float64], glo: NDArray[np.float64], gh: NDArray[np.float64],
                        gn: NDArray[np.int64], res: NDArray[np.bool_], kind: int, A: float, c: float, w: float,
                        rho: NDArray[np.float64], grho: NDArray[np.float64], gmom: NDArray[np.float64]) -> None:
    """Compiled deposit of m G, m grad G and m v (x) grad G on the cell centres of a uniform grid.

    ``q`` (K, 3) particle images (zero along averaged axes), ``src`` their particle rows; outputs are
    (nx, ny, nz), (nx, ny, nz, 3) and (nx, ny, nz, 3, 3) arrays (serial loop: no write races).
    """
    c2 = c * c
    lo = np.zeros(3, np.int64)
    hi = np.zeros(3, np.int64)
    r = np.zeros(3)
    for t in range(q.shape[0]):
        ok = True
        for k in range(3):
            if res[k]:
                a = int(math.ceil((q[t, k] - c - glo[k]) / gh[k] - 0.5))
                b = int(math.floor((q[t, k] + c - glo[k]) / gh[k] - 0.5))
                lo[k] = max(a, 0)
                hi[k] = min(b, gn[k] - 1)
                if hi[k] < lo[k]:
                    ok = False
            else:
                lo[k] = 0
                hi[k] = 0
        if not ok:
            continue
        p = src[t]
        m = mass[p]
        for i in range(lo[0], hi[0] + 1):
            r[0] = glo[0] + (i + 0.5) * gh[0] - q[t, 0] if res[0] else 0.0
            for j in range(lo[1], hi[1] + 1):
                r[1] = glo[1] + (j + 0.5) * gh[1] - q[t, 1] if res[1] else 0.0
                for kk in range(lo[2], hi[2] + 1):
                    r[2] = glo[2] + (kk + 0.5) * gh[2] - q[t, 2] if res[2] else 0.0
                    r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
                    if r2 >= c2:
                        continue
                    if kind == 0:
                        g = A * math.exp(-0.5 * r2 / (w * w))
                        fac = -g / (w * w)
                    else:
                        rr = math.sqrt(r2)
                        x = rr / c
                        om = 1.0 - x
                        if kind == 1:
                            g = A * (1.0 + 3.0 * x) * om * om * om
                            fac = -12.0 * A * om * om / c2
                        else:
                            g = A * om
                            fac = -A / (c * rr) if rr > 0.0 else 0.0
                    rho[i, j, kk] += m * g
                    for b_ in range(3):
                        if not res[b_]:
                            continue
                        dgb = fac * r[b_]
                        grho[i, j, kk, b_] += m * dgb
                        for a_ in range(3):
                            gmom[i, j, kk, a_, b_] += mv[p, a_] * dgb
