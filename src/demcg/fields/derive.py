"""Every derived field from kernel-weighted sums (paper section 2.2, eqs. 6-20; Weinhart et al. 2012).

The definitions and units are tabulated in :mod:`demcg.fields.vocab`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .vocab import check_sign, in_plane_axes

if TYPE_CHECKING:
    from ..engine.sums import Sums

FloatArray = NDArray[np.float64]

__all__ = ["derive"]


def _safe_div(num: FloatArray, den: FloatArray) -> FloatArray:
    """num / den broadcast over trailing axes, 0 where den == 0."""
    ok = den > 0
    d = np.where(ok, den, 1.0).reshape(den.shape + (1,) * (num.ndim - den.ndim))
    mask = ok.reshape(d.shape)
    return np.where(mask, num / d, 0.0)


def derive(
    sums: Sums, dim: int = 3, empty_axis: int | None = None, sign: str = "tension"
) -> dict[str, NDArray[Any]]:
    """Every derived field of ``sums`` (flat arrays, (C,), (C, 3) or (C, 3, 3)); see the module doc.

    Parameters
    ----------
    sums:
        Kernel-weighted sums (one snapshot or averaged).
    dim:
        2 or 3, the dimension of the simulation (traces over the in-plane axes in 2-D).
    empty_axis:
        The unsolved axis of a 2-D simulation (default 2).
    sign:
        "tension" (Cauchy, default) or "compression" (MercuryCG); flips the stresses only.
    """
    check_sign(sign)
    axes = list(in_plane_axes(dim, empty_axis))
    rho = np.asarray(sums.mass, dtype=np.float64)
    number = np.asarray(sums.number, dtype=np.float64)
    occupied = rho > 0
    u = _safe_div(sums.momentum, rho)
    # sum m v' v' G = momentum_flux - rho u u = momentum_flux - momentum (x) u
    fluct = sums.momentum_flux - np.einsum("ci,cj->cij", sums.momentum, u)
    fluct = 0.5 * (fluct + np.swapaxes(fluct, 1, 2))
    sig_k = -fluct
    sig_c = np.array(sums.contact_stress, dtype=np.float64)
    sig_w = np.array(sums.wall_stress, dtype=np.float64)
    sig = sig_k + sig_c + sig_w

    def trace(t: FloatArray) -> FloatArray:
        return np.asarray(t[:, axes, axes].sum(axis=1))

    p_k, p_c, p_w = (-trace(t) / dim for t in (sig_k, sig_c, sig_w))
    p = -trace(sig) / dim
    sub = sig[:, axes][:, :, axes]
    sub = 0.5 * (sub + np.swapaxes(sub, 1, 2))
    dev = sub + p[:, None, None] * np.eye(len(axes))[None]
    tau = np.sqrt(0.5 * np.einsum("cij,cij->c", dev, dev))
    T = _safe_div(trace(fluct), rho) / dim
    flip = -1.0 if sign == "compression" else 1.0
    out: dict[str, NDArray[Any]] = {
        "rho": rho.copy(),
        "phi": np.array(sums.volume, dtype=np.float64),
        "n": number.copy(),
        "d_mean": _safe_div(sums.diameter, number),
        "momentum": np.array(sums.momentum, dtype=np.float64),
        "u": u,
        "occupied": occupied,
        "sigma_k": flip * sig_k,
        "sigma_c": flip * sig_c,
        "sigma_w": flip * sig_w,
        "sigma": flip * sig,
        "wall_force": np.array(sums.wall_force, dtype=np.float64),
        "p": p, "p_k": p_k, "p_c": p_c, "p_w": p_w,
        "tau": tau,
        "T": T,
        "coordination": _safe_div(sums.contact_number, number),
        "fabric": _safe_div(sums.fabric, number),
        "sigma_atom": flip * np.array(sums.atom_stress, dtype=np.float64),
    }
    return out
