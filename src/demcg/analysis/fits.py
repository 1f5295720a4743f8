"""Fits of the laws used to validate coarse-grained fields (paper sections 3.2-3.3).

* :func:`fit_bagnold`: the Bagnold velocity profile of a chute flow,
  ``u(y') = A (h^1.5 - (h - y')^1.5) + U_min`` with ``y' = y - base`` the height above the base of the
  flowing layer and ``h`` the flowing height (paper, Fig. 3b; Bhateja & Khakhar 2020).
* :func:`fit_hydrostatic`: ``p = rho_b g (y_s - y)`` over the upper part of a bed, with the free-surface
  position ``y_s`` fitted.
* :func:`fit_janssen`: ``p = rho_b g lambda (1 - exp(-(y_s - y) / lambda))`` over the whole depth
  (paper eq. 21), ``lambda = W / (2 mu_w K)``.
* :func:`fit_mui`: ``mu(I) = mu_s + (mu_2 - mu_s) / (I0 / I + 1)``; :func:`fit_phi_i`: ``phi(I)``.

Every fit returns a frozen dataclass with the parameters, their standard errors (square roots of
the diagonal of the covariance, scaled by the residual variance), ``r2`` (coefficient of
determination), ``rms`` (root-mean-square residual, in the units of the fitted quantity), ``n``
(points used) and the coordinate range used; ``to_dict()`` gives a JSON-ready dict.
Coordinates ``y`` are heights (m, increasing upwards: the silo's y, the chute's depth direction).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import OptimizeWarning, brentq, curve_fit

from ..errors import DemcgError, ParameterError
from .profiles import bed_limits, bulk_value

FloatArray = NDArray[np.float64]

__all__ = [
    "BagnoldFit",
    "HydrostaticFit",
    "JanssenFit",
    "MuIFit",
    "PhiIFit",
    "fit_bagnold",
    "fit_hydrostatic",
    "fit_janssen",
    "fit_mui",
    "fit_phi_i",
    "bagnold",
    "janssen",
    "mu_of_i",
    "janssen_part_ratio",
    "point_mask",
]

_TOL = {"xtol": 1e-15, "ftol": 1e-15, "gtol": 1e-15}


# ----------------------------------------------------------------------------------------- helpers
def _arr(a: ArrayLike, name: str) -> FloatArray:
    x = np.asarray(a, dtype=np.float64)
    if x.ndim != 1:
        raise ParameterError(f"{name} must be a 1-D array, got shape {x.shape}")
    return x


def _pair(x: ArrayLike, y: ArrayLike, nx: str, ny: str) -> tuple[FloatArray, FloatArray]:
    a, b = _arr(x, nx), _arr(y, ny)
    if a.shape != b.shape:
        raise ParameterError(f"{nx} and {ny} differ in length ({a.size} vs {b.size})")
    return a, b


def _stats(y: FloatArray, model: FloatArray) -> tuple[float, float]:
    res = y - model
    ss_res = float(np.sum(res**2))
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else (1.0 if ss_res == 0 else float("nan"))
    return r2, float(np.sqrt(ss_res / y.size))


def _need(n: int, k: int, what: str) -> None:
    if n < k + 1:
        raise ParameterError(f"{what}: too few points ({n}) for {k} parameters; need at least {k + 1}")


def _linear_lsq(x_cols: Sequence[FloatArray], y: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Ordinary least squares ``y ~ X c``; returns ``c`` and its covariance (residual-scaled)."""
    X = np.column_stack(x_cols)
    c, *_ = np.linalg.lstsq(X, y, rcond=None)
    dof = y.size - X.shape[1]
    s2 = float(np.sum((y - X @ c) ** 2)) / dof if dof > 0 else float("nan")
    try:
        cov = np.linalg.inv(X.T @ X) * s2
    except np.linalg.LinAlgError:
        cov = np.full((X.shape[1], X.shape[1]), np.nan)
    return np.asarray(c, dtype=np.float64), np.asarray(cov, dtype=np.float64)


def _nonlinear(
    f: Callable[..., FloatArray],
    x: FloatArray,
    y: FloatArray,
    p0s: Sequence[Sequence[float]],
    bounds: tuple[Sequence[float], Sequence[float]],
    what: str,
    sigma: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """curve_fit from several starting points, keeping the lowest residual; DemcgError if none converge."""
    best: tuple[float, FloatArray, FloatArray] | None = None
    last = "no starting point"
    for p0 in p0s:
        lo, hi = np.asarray(bounds[0], float), np.asarray(bounds[1], float)
        eps_lo = np.where(np.isfinite(lo), 1e-9 * (np.abs(lo) + 1e-12), 0.0)
        eps_hi = np.where(np.isfinite(hi), 1e-9 * (np.abs(hi) + 1e-12), 0.0)
        start = np.clip(np.asarray(p0, float), lo + eps_lo, hi - eps_hi)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", OptimizeWarning)
                warnings.simplefilter("ignore", RuntimeWarning)
                popt, pcov = curve_fit(
                    f, x, y, p0=start, bounds=bounds, method="trf", sigma=sigma, maxfev=20000, **_TOL
                )
        except (RuntimeError, ValueError, np.linalg.LinAlgError) as exc:
            last = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            continue
        model = f(x, *popt)
        if not np.all(np.isfinite(model)):
            continue
        w = 1.0 if sigma is None else 1.0 / sigma**2
        cost = float(np.sum(w * (y - model) ** 2))
        if best is None or cost < best[0]:
            best = (cost, np.asarray(popt, float), np.asarray(pcov, float))
    if best is None:
        raise DemcgError(f"{what} fit did not converge ({last})")
    return best[1], best[2]


def _se(cov: FloatArray, k: int) -> float:
    v = float(cov[k, k])
    return math.sqrt(v) if np.isfinite(v) and v >= 0 else float("nan")


def _clean(d: dict[str, Any]) -> dict[str, Any]:
    """JSON-ready: NaN/inf to None, tuples to lists, nested dataclass dicts cleaned too."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out[k] = _clean(v)
        elif isinstance(v, tuple | list):
            out[k] = [None if isinstance(t, float) and not math.isfinite(t) else t for t in v]
        elif isinstance(v, float) and not math.isfinite(v):
            out[k] = None
        elif isinstance(v, np.floating | np.integer):
            out[k] = v.item()
        else:
            out[k] = v
    return out


def point_mask(
    n: int,
    *,
    phi: ArrayLike | None = None,
    phi_min: float | None = None,
    rho: ArrayLike | None = None,
    rho_min: float | None = None,
    wall_distance: ArrayLike | None = None,
    min_wall_distance: float | None = None,
) -> NDArray[np.bool_]:
    """Points to keep: ``phi >= phi_min``, ``rho >= rho_min``, ``wall_distance >= min_wall_distance``.

    Each criterion applies only when both its array and its threshold are given.
    """
    keep = np.ones(n, dtype=bool)
    for arr, thr, name in ((phi, phi_min, "phi"), (rho, rho_min, "rho"), (wall_distance, min_wall_distance, "wall_distance")):
        if arr is None or thr is None:
            continue
        a = _arr(arr, name)
        if a.size != n:
            raise ParameterError(f"{name} has {a.size} values, expected {n}")
        keep &= np.isfinite(a) & (a >= thr)
    return keep


# ----------------------------------------------------------------------------------------- Bagnold
def bagnold(yb: ArrayLike, A: float, h: float, U_min: float) -> FloatArray:
    """Bagnold profile ``A (h^1.5 - (h - y')^1.5) + U_min`` at heights ``y'`` above the base (m).

    ``y'`` is clipped to ``[0, h]`` (the velocity is ``U_min`` below the base and constant above ``h``).
    """
    z = np.clip(np.asarray(yb, dtype=np.float64), 0.0, max(h, 0.0))
    return np.asarray(A * (h**1.5 - (h - z) ** 1.5) + U_min, dtype=np.float64)


@dataclass(frozen=True)
class BagnoldFit:
    """Result of :func:`fit_bagnold`.

    Attributes
    ----------
    A:
        Prefactor, m^-0.5 s^-1 (velocity / length^1.5).
    h:
        Flowing height above the base, m.
    U_min:
        Velocity at the base (slip velocity), m/s.
    base:
        Coordinate of the base of the flowing layer, m (heights are ``y' = y - base``).
    h_source:
        ``"given"``, ``"density"`` (half-bulk-density rule) or ``"fitted"``.
    r2, rms:
        Coefficient of determination; RMS residual (m/s).
    n, y_range:
        Points used and their coordinate range (absolute ``y``, m).
    """

    A: float
    A_se: float
    h: float
    h_se: float
    U_min: float
    U_min_se: float
    base: float
    h_source: str
    r2: float
    rms: float
    n: int
    y_range: tuple[float, float]
    column: str = "u_x"

    def predict(self, y: ArrayLike) -> FloatArray:
        """The fitted velocity (m/s) at absolute coordinates ``y`` (m)."""
        return bagnold(np.asarray(y, dtype=np.float64) - self.base, self.A, self.h, self.U_min)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (NaN standard errors as ``None``)."""
        return _clean(asdict(self))


def fit_bagnold(
    y: ArrayLike,
    u: ArrayLike,
    h: float | None = None,
    rho: ArrayLike | None = None,
    *,
    base: float | None = None,
    fit_h: bool = False,
    fit_range: tuple[float, float] | None = None,
    fraction: float = 0.5,
    rho_y: ArrayLike | None = None,
    column: str = "u_x",
) -> BagnoldFit:
    """Fit ``u(y') = A (h^1.5 - (h - y')^1.5) + U_min`` with ``y' = y - base`` in ``[0, h]``.

    Parameters
    ----------
    y:
        Coordinates of the velocity samples (m), in the depth direction (increasing away from the base).
    u:
        Velocity along the flow (m/s).
    h:
        Flowing height above the base (m). If ``None``: ``surface - base`` with the surface from the
        density profile (the highest crossing of half the bulk density, see
        :func:`demcg.analysis.profiles.bed_limits`), or fitted if no density is given.
    rho:
        Density profile used to find the surface (and the default base); at ``rho_y`` if given, else at ``y``.
    base:
        Coordinate of the bottom of the flowing layer (m), e.g. the top of a corrugated base. Default: the
        bottom of the bed from the density (lowest half-bulk crossing), else ``min(y)``.
    fit_h:
        Fit ``h`` too (starting from the value above); otherwise ``h`` is fixed and the fit is linear.
    fit_range:
        Only use heights ``y'`` in this range (m above the base), within ``[0, h]``.
    fraction:
        Density threshold as a fraction of the bulk density for the surface rule.
    rho_y:
        Coordinates of ``rho`` when they differ from ``y`` (e.g. raw binned velocities).
    column:
        Name of the velocity column (reported only).

    Raises
    ------
    ParameterError
        Too few points, bad shapes, negative ``h``.
    DemcgError
        No convergence of the nonlinear fit.
    """
    yy, uu = _pair(y, u, "y", column)
    ok = np.isfinite(yy) & np.isfinite(uu)
    yy, uu = yy[ok], uu[ok]
    bottom, surface = _bed_from_density(yy, ok, rho, rho_y, fraction)
    if base is None:
        base = bottom if bottom is not None else (float(np.min(yy)) if yy.size else 0.0)
    base = float(base)
    h_source = "given"
    if h is None:
        if surface is not None:
            h = surface - base
            h_source = "density"
        else:
            h = float(np.max(yy)) - base if yy.size else 0.0
            fit_h = True
    if fit_h:
        h_source = "fitted"
    h = float(h)
    if not h > 0:
        raise ParameterError(f"flowing height h must be positive, got {h:g} m (base {base:g} m)")
    z = yy - base
    lo, hi = 0.0, h
    if fit_range is not None:
        lo, hi = max(lo, float(fit_range[0])), min(hi, float(fit_range[1]))
    sel = (z >= lo - 1e-12 * h) & (z <= hi + 1e-12 * h)
    z, uu, ysel = z[sel], uu[sel], yy[sel]
    _need(z.size, 3 if fit_h else 2, "Bagnold")
    (A, A_se), (h, h_se), (U_min, U_se) = _bagnold_parameters(z, uu, h, fit_h)
    r2, rms = _stats(uu, bagnold(z, A, h, U_min))
    return BagnoldFit(
        A=A, A_se=A_se, h=h, h_se=h_se, U_min=U_min, U_min_se=U_se, base=base, h_source=h_source,
        r2=r2, rms=rms, n=int(z.size), y_range=(float(ysel.min()), float(ysel.max())), column=column,
    )


def _bed_from_density(yy: FloatArray, ok: NDArray[np.bool_], rho: ArrayLike | None, rho_y: ArrayLike | None,
                      fraction: float) -> tuple[float | None, float | None]:
    """(bottom, surface) of the bed from the density profile (``None, None`` without one).

    ``ok`` is the mask of finite velocity samples; ``rho`` is at those samples' ``y`` unless ``rho_y`` is given.
    """
    if rho is None:
        return None, None
    ry = yy if rho_y is None else _arr(rho_y, "rho_y")
    rr = _arr(rho, "rho")
    if rho_y is None and rr.size != ok.size:
        raise ParameterError(f"rho has {rr.size} values, y has {ok.size}")
    if rho_y is None:
        rr = rr[ok]
    return bed_limits(ry, rr, fraction)


def _bagnold_parameters(z: FloatArray, u: FloatArray, h: float, fit_h: bool
                        ) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
    """((A, se), (h, se), (U_min, se)) at heights ``z`` above the base: linear for a fixed ``h`` (its se NaN),
    else the nonlinear fit started from the linear one."""
    # linear solve for fixed h (exact), also the start of the nonlinear fit
    c, cov = _linear_lsq([h**1.5 - (h - np.clip(z, 0, h)) ** 1.5, np.ones_like(z)], u)
    A, U_min = float(c[0]), float(c[1])
    A_se, U_se, h_se = _se(cov, 0), _se(cov, 1), float("nan")
    if fit_h:
        zmax = float(np.max(z))
        p0s = [(A, h, U_min), (A, max(h, zmax) * 1.1, U_min), (A, max(h, zmax) * 1.5, U_min)]
        popt, pcov = _nonlinear(
            lambda zz, a, hh, um: bagnold(zz, a, hh, um), z, u, p0s,
            ([-np.inf, zmax, -np.inf], [np.inf, np.inf, np.inf]), "Bagnold",
        )
        A, h, U_min = (float(v) for v in popt)
        A_se, h_se, U_se = _se(pcov, 0), _se(pcov, 1), _se(pcov, 2)
    return (A, A_se), (h, h_se), (U_min, U_se)


# -------------------------------------------------------------------------- hydrostatic / Janssen
def janssen(depth: ArrayLike, rho_b_g: float, lam: float) -> FloatArray:
    """Janssen pressure ``rho_b g lambda (1 - exp(-depth / lambda))`` (Pa); zero above the surface."""
    z = np.maximum(np.asarray(depth, dtype=np.float64), 0.0)
    return np.asarray(rho_b_g * lam * -np.expm1(-z / lam), dtype=np.float64)


def janssen_part_ratio(tol: float = 0.05) -> float:
    """``x* = z*/lambda`` where the Janssen law falls ``tol`` below the hydrostatic one.

    Solves ``(1 - exp(-x)) / x = 1 - tol``; ``x* = 0.1036`` for ``tol = 0.05``.
    """
    if not 0.0 < tol < 1.0:
        raise ParameterError(f"tol must be in (0, 1), got {tol}")
    return float(brentq(lambda x: -np.expm1(-x) / x - (1.0 - tol), 1e-12, 1e3, xtol=1e-15))


@dataclass(frozen=True)
class HydrostaticFit:
    """Result of :func:`fit_hydrostatic`: ``p = rho_b_g (y_s - y)``.

    Attributes
    ----------
    rho_b_g:
        Slope = bulk density times gravity (Pa/m; N/m^2 per m in 2-D units of the input).
    y_s:
        Fitted free-surface coordinate, m.
    r2, rms:
        Over the points used (``rms`` in Pa).
    n, y_range:
        Points used and their coordinate range, m.
    """

    rho_b_g: float
    rho_b_g_se: float
    y_s: float
    y_s_se: float
    r2: float
    rms: float
    n: int
    y_range: tuple[float, float]

    def predict(self, y: ArrayLike) -> FloatArray:
        """Hydrostatic pressure (Pa) at coordinates ``y`` (m); zero above ``y_s``."""
        return np.asarray(self.rho_b_g * np.maximum(self.y_s - np.asarray(y, float), 0.0), dtype=np.float64)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return _clean(asdict(self))


def _surface_guess(y: FloatArray, p: FloatArray, rho: FloatArray | None, fraction: float) -> float:
    if rho is not None:
        return bed_limits(y, rho, fraction)[1]
    pos = np.nonzero(p >= 0.05 * np.max(p))[0]
    if pos.size == 0:
        raise ParameterError("pressure profile has no positive values")
    return float(y[pos[-1]])


def fit_hydrostatic(
    y: ArrayLike,
    p: ArrayLike,
    *,
    rho: ArrayLike | None = None,
    max_depth: float | None = None,
    fraction: float = 0.25,
    min_depth: float = 0.0,
    surface: float | None = None,
    density_fraction: float = 0.5,
) -> HydrostaticFit:
    """Fit ``p = rho_b_g (y_s - y)`` over the upper part of a bed (linear least squares).

    The points used have a depth ``surface - y`` in ``[min_depth, max_depth]``, with ``surface`` a first
    estimate of the free surface (given, else the half-bulk-density crossing of ``rho``, else the
    highest bin where ``p >= 5 % max(p)``). Without ``max_depth`` it is ``fraction`` times the bed depth
    (``surface`` minus the lowest bin with positive pressure). The selection is redone once around the
    fitted ``y_s``.

    Parameters
    ----------
    y:
        Heights (m, increasing upwards).
    p:
        Pressure (Pa, compression-positive).
    rho:
        Optional density profile at ``y`` for the surface estimate.
    max_depth, fraction, min_depth:
        Depth range of the fit (m), see above. ``min_depth`` skips the top, smoothed by the kernel.
    surface:
        First estimate of the surface coordinate (m).
    density_fraction:
        Threshold of the density rule.
    """
    yy, pp = _pair(y, p, "y", "p")
    rr = None if rho is None else _arr(rho, "rho")
    if rr is not None and rr.size != yy.size:
        raise ParameterError(f"rho has {rr.size} values, y has {yy.size}")
    ok = np.isfinite(yy) & np.isfinite(pp)
    yy, pp = yy[ok], pp[ok]
    rr = None if rr is None else rr[ok]
    _need(yy.size, 2, "hydrostatic")
    order = np.argsort(yy)
    yy, pp = yy[order], pp[order]
    rr = None if rr is None else rr[order]
    ys0 = float(surface) if surface is not None else _surface_guess(yy, pp, rr, density_fraction)
    if max_depth is None:
        if not 0.0 < fraction <= 1.0:
            raise ParameterError(f"fraction must be in (0, 1], got {fraction}")
        positive = yy[pp > 0]
        bed = ys0 - (float(positive.min()) if positive.size else float(yy.min()))
        max_depth = fraction * bed
    if not max_depth > min_depth:
        raise ParameterError(f"empty depth range [{min_depth:g}, {max_depth:g}] m for the hydrostatic fit")
    fit: HydrostaticFit | None = None
    for _ in range(2):
        d = ys0 - yy
        sel = (d >= min_depth) & (d <= max_depth)
        _need(int(sel.sum()), 2, "hydrostatic")
        c, cov = _linear_lsq([np.ones(int(sel.sum())), yy[sel]], pp[sel])
        a = -float(c[1])
        if a == 0:
            raise DemcgError("hydrostatic fit: the pressure does not vary with height")
        ys = float(c[0]) / a
        # delta method for y_s = c0 / (-c1)
        J = np.array([1.0 / a, float(c[0]) / a**2])
        ys_se = float(np.sqrt(max(J @ cov @ J, 0.0))) if np.all(np.isfinite(cov)) else float("nan")
        r2, rms = _stats(pp[sel], a * (ys - yy[sel]))
        fit = HydrostaticFit(
            rho_b_g=a, rho_b_g_se=_se(cov, 1), y_s=ys, y_s_se=ys_se, r2=r2, rms=rms, n=int(sel.sum()),
            y_range=(float(yy[sel].min()), float(yy[sel].max())),
        )
        if surface is not None or abs(ys - ys0) < 1e-12 * max(abs(ys), 1.0):
            break
        ys0 = ys
    assert fit is not None
    return fit


@dataclass(frozen=True)
class JanssenFit:
    """Result of :func:`fit_janssen`: ``p = rho_b_g lam (1 - exp(-(y_s - y) / lam))``.

    Attributes
    ----------
    rho_b_g, rho_b_g_source:
        Bulk density times g (Pa/m) and where it came from: ``"hydrostatic"`` (slope of the
        hydrostatic fit), ``"measured"`` (bulk of the density profile times g), ``"given"``, ``"free"``.
        ``rho_b_g_se`` is that of the source (of the fit when free; None when given).
    y_s:
        Fitted free-surface coordinate, m.
    lam, lam_se:
        Janssen length lambda, m, and its standard error.
    width:
        Silo width W (m) or None; ``mu_w_K = W / (2 lambda)`` and its standard error.
    r2, rms:
        Of the Janssen fit over its points (``rms`` in Pa); ``r2_janssen`` is the same ``r2``.
    r2_hydrostatic:
        R^2 of the hydrostatic law (from :attr:`hydrostatic`) over the same points.
    depth_part:
        Depth below the Janssen ``y_s`` (m) where the two fitted laws part: starting from the depth where
        they agree best (within the data's depth range ``[0, max_depth]``), the first deeper depth where
        ``|p_hydrostatic - p_Janssen| > part_tol * p_Janssen`` (``part_tol`` = 5 %); NaN if they never
        agree within ``part_tol`` or never part within the data.
    depth_part_janssen:
        The same for the hydrostatic law of the Janssen fit's own ``rho_b_g`` and ``y_s``, analytic:
        ``x* lambda`` with ``(1 - e^-x*)/x* = 1 - part_tol`` (x* = 0.1035); ``_se`` propagates ``lam_se``.
    hydrostatic:
        The hydrostatic fit of the upper part of the bed.
    """

    rho_b_g: float
    rho_b_g_se: float
    rho_b_g_source: str
    y_s: float
    y_s_se: float
    lam: float
    lam_se: float
    width: float | None
    mu_w_K: float | None
    mu_w_K_se: float | None
    r2: float
    rms: float
    r2_hydrostatic: float
    depth_part: float
    depth_part_janssen: float
    depth_part_janssen_se: float
    part_tol: float
    max_depth: float
    n: int
    y_range: tuple[float, float]
    hydrostatic: HydrostaticFit = field(repr=False)

    @property
    def r2_janssen(self) -> float:
        """Alias of :attr:`r2`."""
        return self.r2

    def predict(self, y: ArrayLike) -> FloatArray:
        """Janssen pressure (Pa) at coordinates ``y`` (m)."""
        return janssen(self.y_s - np.asarray(y, float), self.rho_b_g, self.lam)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict with the keys ``lambda``, ``lambda_se``, ``r2_janssen`` too."""
        d = _clean(asdict(self))
        d["lambda"] = d.pop("lam")
        d["lambda_se"] = d.pop("lam_se")
        d["r2_janssen"] = d["r2"]
        return d


def fit_janssen(
    y: ArrayLike,
    p: ArrayLike,
    *,
    rho: ArrayLike | None = None,
    g: float = 9.81,
    width: float | None = None,
    rho_b_g: str | float = "auto",
    hydrostatic: HydrostaticFit | None = None,
    min_depth: float = 0.0,
    y_min: float | None = None,
    part_tol: float = 0.05,
    **hydrostatic_options: Any,
) -> JanssenFit:
    """Fit Janssen's law ``p = rho_b_g lam (1 - exp(-(y_s - y) / lam))`` over the whole depth.

    The points used are those with ``y >= y_min`` (default: all) and depth ``y_s - y >= min_depth``
    below the surface ``y_s`` of the hydrostatic fit (points above the surface are left out).

    Parameters
    ----------
    y, p:
        Heights (m, upwards) and pressure (Pa).
    rho:
        Density profile at ``y`` (for the surface estimate and ``rho_b_g="measured"``).
    g:
        Gravity magnitude along -y (m/s^2), for ``"measured"`` and the reported ``rho_b``.
    width:
        Silo width W (m): reports ``mu_w_K = W / (2 lambda)``.
    rho_b_g:
        ``"hydrostatic"`` (the slope of the hydrostatic fit, fixed), ``"measured"`` (bulk of ``rho``
        times ``g``, fixed), ``"free"`` (fitted), or a number (Pa/m, fixed). ``"auto"`` (default) is
        ``"measured"`` when ``rho`` is given, else ``"free"``. The hydrostatic slope is biased low when
        the upper part already feels the walls (depths not << lambda), so it is not the default.
    hydrostatic:
        A hydrostatic fit to reuse; else :func:`fit_hydrostatic` is called with ``hydrostatic_options``.
    min_depth, y_min:
        Exclude the top ``min_depth`` (m) and the points below ``y_min`` (m, e.g. near the bottom wall).
    part_tol:
        Relative difference that defines :attr:`JanssenFit.depth_part`.
    """
    yy, pp = _pair(y, p, "y", "p")
    rr = None if rho is None else _arr(rho, "rho")
    if rr is not None and rr.size != yy.size:
        raise ParameterError(f"rho has {rr.size} values, y has {yy.size}")
    if width is not None and not width > 0:
        raise ParameterError(f"width must be positive, got {width}")
    if hydrostatic is None:
        hydrostatic_options.setdefault("min_depth", min_depth)
        hydrostatic = fit_hydrostatic(yy, pp, rho=rr, **hydrostatic_options)
    ok = np.isfinite(yy) & np.isfinite(pp)
    d = hydrostatic.y_s - yy
    sel = ok & (d >= min_depth)
    if y_min is not None:
        sel &= yy >= y_min
    ys_, ps_ = yy[sel], pp[sel]
    source, fixed, rbg_se = _janssen_slope(rho_b_g, rr, g, hydrostatic)
    _need(int(ys_.size), 2 if fixed is not None else 3, "Janssen")
    (a, a_se), (lam, lam_se), (ys, ys_se) = _janssen_parameters(ys_, ps_, fixed, hydrostatic)
    if fixed is None:
        rbg_se = a_se
    r2, rms = _stats(ps_, janssen(ys - ys_, a, lam))
    r2_h, _ = _stats(ps_, hydrostatic.predict(ys_))
    x_star = janssen_part_ratio(part_tol)
    dmax_data = float(np.max(ys - ys_))
    dp = _part_depth(hydrostatic, a, lam, ys, dmax_data, part_tol)
    mu_w_K = mu_w_K_se = None
    if width is not None:
        mu_w_K = width / (2.0 * lam)
        mu_w_K_se = width / (2.0 * lam**2) * lam_se
    return JanssenFit(
        rho_b_g=a, rho_b_g_se=rbg_se, rho_b_g_source=source, y_s=ys, y_s_se=ys_se, lam=lam, lam_se=lam_se,
        width=width, mu_w_K=mu_w_K, mu_w_K_se=mu_w_K_se, r2=r2, rms=rms, r2_hydrostatic=r2_h,
        depth_part=dp, depth_part_janssen=x_star * lam, depth_part_janssen_se=x_star * lam_se,
        part_tol=part_tol, max_depth=dmax_data, n=int(ys_.size),
        y_range=(float(ys_.min()), float(ys_.max())), hydrostatic=hydrostatic,
    )


def _janssen_slope(rho_b_g: str | float, rr: FloatArray | None, g: float,
                   hydrostatic: HydrostaticFit) -> tuple[str, float | None, float]:
    """(source, fixed rho_b_g [Pa/m] or None when fitted, its standard error) of the ``rho_b_g=`` choice."""
    rbg_se = float("nan")
    fixed: float | None
    if rho_b_g == "auto":
        rho_b_g = "measured" if rr is not None else "free"
    if isinstance(rho_b_g, str):
        source = rho_b_g
        if rho_b_g == "hydrostatic":
            fixed, rbg_se = hydrostatic.rho_b_g, hydrostatic.rho_b_g_se
        elif rho_b_g == "measured":
            if rr is None:
                raise ParameterError("rho_b_g='measured' needs the density profile (rho column)")
            fixed = bulk_value(rr) * g
        elif rho_b_g == "free":
            fixed = None
        else:
            raise ParameterError(f"rho_b_g must be 'hydrostatic', 'measured', 'free' or a number, got {rho_b_g!r}")
    else:
        source, fixed = "given", float(rho_b_g)
        if not fixed > 0:
            raise ParameterError(f"rho_b_g must be positive, got {fixed}")
    return source, fixed, rbg_se


def _janssen_parameters(ys_: FloatArray, ps_: FloatArray, fixed: float | None, hydrostatic: HydrostaticFit
                        ) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
    """((rho_b_g, se), (lambda, se), (y_s, se)) of the nonlinear fit, started from the hydrostatic fit and
    lambda = 0.3, 1, 3, 10 times the data's depth; with ``fixed`` rho_b_g (its se NaN) only lambda and y_s."""
    dmax = float(np.max(hydrostatic.y_s - ys_))
    ys0, a0 = hydrostatic.y_s, hydrostatic.rho_b_g
    lam0s = [f * max(dmax, 1e-12) for f in (0.3, 1.0, 3.0, 10.0)]
    if fixed is not None:
        a_fix = fixed

        def model2(yv: FloatArray, lam: float, ys: float) -> FloatArray:
            return janssen(ys - yv, a_fix, lam)

        popt, pcov = _nonlinear(
            model2, ys_, ps_, [(lam, ys0) for lam in lam0s], ([1e-12, -np.inf], [np.inf, np.inf]), "Janssen"
        )
        return (a_fix, float("nan")), (float(popt[0]), _se(pcov, 0)), (float(popt[1]), _se(pcov, 1))

    def model3(yv: FloatArray, aa: float, lam: float, ys: float) -> FloatArray:
        return janssen(ys - yv, aa, lam)

    popt, pcov = _nonlinear(
        model3, ys_, ps_, [(a0, lam, ys0) for lam in lam0s],
        ([0.0, 1e-12, -np.inf], [np.inf, np.inf, np.inf]), "Janssen",
    )
    a, lam, ys = (float(v) for v in popt)
    return (a, _se(pcov, 0)), (lam, _se(pcov, 1)), (ys, _se(pcov, 2))


def _part_depth(h: HydrostaticFit, a: float, lam: float, ys: float, dmax: float, tol: float) -> float:
    """Depth below ``ys`` where the hydrostatic fit and the Janssen law part (see :class:`JanssenFit`)."""
    z = np.linspace(0.0, dmax, 4001)[1:]
    pj = janssen(z, a, lam)
    ph = h.predict(ys - z)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.abs(ph - pj) / pj
    rel = np.where(np.isfinite(rel), rel, np.inf)
    k0 = int(np.argmin(rel))
    if rel[k0] > tol:
        return float("nan")
    beyond = np.nonzero(rel[k0:] > tol)[0]
    if beyond.size == 0:
        return float("nan")
    k = k0 + int(beyond[0])
    # linear interpolation of the crossing of rel = tol between z[k-1] and z[k]
    return float(np.interp(tol, [rel[k - 1], rel[k]], [z[k - 1], z[k]]))


# ------------------------------------------------------------------------------------ mu(I), phi(I)
def mu_of_i(I: ArrayLike, mu_s: float, mu_2: float, I0: float) -> FloatArray:  # noqa: E741
    """The mu(I) law ``mu_s + (mu_2 - mu_s) / (I0 / I + 1)`` (Jop, Forterre & Pouliquen 2006)."""
    ii = np.asarray(I, dtype=np.float64)
    return np.asarray(mu_s + (mu_2 - mu_s) * ii / (I0 + ii), dtype=np.float64)


@dataclass(frozen=True)
class MuIFit:
    """Result of :func:`fit_mui` (dimensionless parameters); ``rms`` is in units of mu."""

    mu_s: float
    mu_s_se: float
    mu_2: float
    mu_2_se: float
    I0: float
    I0_se: float
    r2: float
    rms: float
    n: int
    I_range: tuple[float, float]

    def predict(self, I: ArrayLike) -> FloatArray:  # noqa: E741
        """mu at inertial numbers ``I``."""
        return mu_of_i(I, self.mu_s, self.mu_2, self.I0)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return _clean(asdict(self))


def _mask_points(
    x: FloatArray, y: FloatArray, mask: ArrayLike | None, opts: dict[str, Any]
) -> tuple[FloatArray, FloatArray]:
    keep = np.isfinite(x) & np.isfinite(y) & point_mask(x.size, **opts)
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if m.shape != x.shape:
            raise ParameterError(f"mask has shape {m.shape}, expected {x.shape}")
        keep &= m
    return x[keep], y[keep]


def fit_mui(
    I: ArrayLike,  # noqa: E741
    mu: ArrayLike,
    *,
    mask: ArrayLike | None = None,
    p0: tuple[float, float, float] | None = None,
    **exclude: Any,
) -> MuIFit:
    """Fit ``mu(I) = mu_s + (mu_2 - mu_s) / (I0 / I + 1)`` (bounded: ``I0 > 0``).

    Parameters
    ----------
    I, mu:
        Inertial numbers (> 0) and friction coefficients ``tau / p``.
    mask:
        Extra boolean selection.
    p0:
        Starting ``(mu_s, mu_2, I0)``; default several starts from the data.
    exclude:
        Keywords of :func:`point_mask` (``phi=..., phi_min=...``, ``rho=..., rho_min=...``,
        ``wall_distance=..., min_wall_distance=...``).
    """
    ii, mm = _pair(I, mu, "I", "mu")
    ii, mm = _mask_points(ii, mm, mask, exclude)
    keep = ii > 0
    ii, mm = ii[keep], mm[keep]
    _need(ii.size, 3, "mu(I)")
    if np.ptp(ii) == 0:
        raise ParameterError("mu(I): all points have the same I")
    lo, hi = float(mm.min()), float(mm.max())
    span = max(hi - lo, 1e-3)
    p0s: list[tuple[float, float, float]] = [] if p0 is None else [p0]
    for i0 in np.geomspace(max(float(ii.min()), 1e-9), float(ii.max()), 4):
        p0s.append((lo - 0.1 * span, hi + 0.5 * span, float(i0)))
    popt, pcov = _nonlinear(
        mu_of_i, ii, mm, p0s, ([-np.inf, -np.inf, 1e-15], [np.inf, np.inf, np.inf]), "mu(I)"
    )
    r2, rms = _stats(mm, mu_of_i(ii, *popt))
    return MuIFit(
        mu_s=float(popt[0]), mu_s_se=_se(pcov, 0), mu_2=float(popt[1]), mu_2_se=_se(pcov, 1),
        I0=float(popt[2]), I0_se=_se(pcov, 2), r2=r2, rms=rms, n=int(ii.size),
        I_range=(float(ii.min()), float(ii.max())),
    )


@dataclass(frozen=True)
class PhiIFit:
    """Result of :func:`fit_phi_i`: the form name, parameters and standard errors by name."""

    form: str
    params: dict[str, float]
    se: dict[str, float]
    r2: float
    rms: float
    n: int
    I_range: tuple[float, float]
    func: Callable[..., FloatArray] = field(repr=False, compare=False)

    def predict(self, I: ArrayLike) -> FloatArray:  # noqa: E741
        """phi at inertial numbers ``I``."""
        return np.asarray(self.func(np.asarray(I, float), *self.params.values()), dtype=np.float64)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: ``form``, each parameter and ``<name>_se``, ``r2``, ``rms``, ``n``, ``I_range``."""
        d: dict[str, Any] = {"form": self.form}
        for k, v in self.params.items():
            d[k] = v
            d[f"{k}_se"] = self.se[k]
        d.update(r2=self.r2, rms=self.rms, n=self.n, I_range=self.I_range)
        return _clean(d)


def _phi_linear(I: FloatArray, phi_max: float, phi_min: float) -> FloatArray:  # noqa: E741
    return np.asarray(phi_max - (phi_max - phi_min) * I, dtype=np.float64)


def fit_phi_i(
    I: ArrayLike,  # noqa: E741
    phi: ArrayLike,
    form: str | Callable[..., FloatArray] = "linear",
    *,
    param_names: Sequence[str] | None = None,
    p0: Sequence[float] | None = None,
    mask: ArrayLike | None = None,
    **exclude: Any,
) -> PhiIFit:
    """Fit the packing fraction against the inertial number.

    Parameters
    ----------
    I, phi:
        Inertial numbers and packing fractions.
    form:
        ``"linear"``: ``phi = phi_max - (phi_max - phi_min) I`` (``phi_min`` is phi at ``I = 1``; exact
        linear least squares), or a callable ``f(I, *params)`` (then ``param_names`` and ``p0`` are
        required; fitted with curve_fit).
    mask, exclude:
        As in :func:`fit_mui`; ``phi_min`` applies to ``phi`` itself.
    """
    ii, pp = _pair(I, phi, "I", "phi")
    if exclude.get("phi_min") is not None:  # the threshold applies to the fitted phi itself
        exclude["phi"] = pp
    ii, pp = _mask_points(ii, pp, mask, exclude)
    rng = (float(ii.min()), float(ii.max())) if ii.size else (float("nan"), float("nan"))
    if form == "linear":
        _need(ii.size, 2, "phi(I)")
        c, cov = _linear_lsq([np.ones_like(ii), ii], pp)
        # phi = c0 + c1 I: phi_max = c0, phi_min = c0 + c1
        J = np.array([[1.0, 0.0], [1.0, 1.0]])
        cv = J @ cov @ J.T
        params = {"phi_max": float(c[0]), "phi_min": float(c[0] + c[1])}
        se = {"phi_max": _se(cv, 0), "phi_min": _se(cv, 1)}
        func: Callable[..., FloatArray] = _phi_linear
        name = "linear"
    elif callable(form):
        if param_names is None or p0 is None or len(param_names) != len(p0):
            raise ParameterError("a callable phi(I) form needs param_names and p0 of the same length")
        _need(ii.size, len(p0), "phi(I)")
        k = len(p0)
        popt, pcov = _nonlinear(form, ii, pp, [tuple(p0)], ([-np.inf] * k, [np.inf] * k), "phi(I)")
        params = {n: float(v) for n, v in zip(param_names, popt, strict=True)}
        se = {n: _se(pcov, j) for j, n in enumerate(param_names)}
        func = form
        name = getattr(form, "__name__", "custom")
    else:
        raise ParameterError(f"unknown phi(I) form {form!r} (use 'linear' or a callable)")
    r2, rms = _stats(pp, np.asarray(func(ii, *params.values()), float))
    return PhiIFit(form=name, params=params, se=se, r2=r2, rms=rms, n=int(ii.size), I_range=rng, func=func)
