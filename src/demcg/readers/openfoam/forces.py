"""Contact forces exactly as OpenFOAM v1912 computes them (``pairSpringSliderDashpot``,
``wallSpringSliderDashpot``, ``wallLocalSpringSliderDashpot``), recovered from one written time.

The written ``U`` and ``angularMomentum`` are half a kick late (``U += dt_s f/(2m)`` after the
collision pass), so the velocities that entered the force are ``U* = U - dt_s f/(2m)`` and
``omega* = (L - dt_s torque/2)/(0.1 m d^2)`` with the collision sub-step ``dt_s = deltaT/nSub``.
The stored tangential overlap ``xi`` is already the updated spring; ``xi == 0`` exactly means the
contact slid (or had no slip) in that sub-step. See ``shared/docs/openfoam-dem-format.md`` 5-6.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...errors import InputError
from .case import _float

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

VSMALL = 1.0e-300

PAIR_MODELS = ("pairSpringSliderDashpot",)
WALL_MODELS = ("wallSpringSliderDashpot", "wallLocalSpringSliderDashpot")


@dataclass(frozen=True)
class PairCoeffs:
    """Coefficients of ``pairSpringSliderDashpot`` (E [Pa], nu, alpha, b, mu, cohesion [J/m^3])."""

    E: float
    nu: float
    alpha: float
    b: float
    mu: float
    cohesion: float = 0.0
    use_equivalent_size: bool = False
    volume_factor: float = 1.0

    @property
    def Estar(self) -> float:
        return self.E / (2.0 * (1.0 - self.nu**2))

    @property
    def Gstar(self) -> float:
        G = self.E / (2.0 * (1.0 + self.nu))
        return G / (2.0 * (2.0 - self.nu))


@dataclass(frozen=True)
class WallCoeffs:
    """Coefficients of one wall (patch) for the wall models; E, nu of the particle and the wall."""

    E_p: float
    nu_p: float
    E_w: float
    nu_w: float
    alpha: float
    b: float
    mu: float
    cohesion: float = 0.0

    @property
    def Estar(self) -> float:
        return 1.0 / ((1.0 - self.nu_p**2) / self.E_p + (1.0 - self.nu_w**2) / self.E_w)

    @property
    def Gstar(self) -> float:
        return 1.0 / (2.0 * ((2.0 + self.nu_p - self.nu_p**2) / self.E_p
                             + (2.0 + self.nu_w - self.nu_w**2) / self.E_w))


@dataclass
class ContactModel:
    """The collision model of a cloud: pair coefficients and per-wall-patch coefficients."""

    pair_model: str
    wall_model: str
    pair: PairCoeffs
    walls: dict[str, WallCoeffs]
    wall_use_equivalent_size: bool = False
    wall_volume_factor: float = 1.0
    extra: dict[str, Any] = field(default_factory=dict)

    def as_metadata(self) -> dict[str, Any]:
        return {
            "pair_model": self.pair_model,
            "wall_model": self.wall_model,
            "pair_coeffs": dict(self.pair.__dict__),
            "wall_coeffs": {k: dict(v.__dict__) for k, v in self.walls.items()},
        }


def _get(d: dict[str, Any], key: str, path: Path, where: str, default: Any = None) -> Any:
    if key in d:
        return d[key]
    if default is not None:
        return default
    raise InputError(path, f"{where} has no entry {key}")


def _num(d: Any, key: str, path: Path, where: str, default: float | None = None) -> float:
    """``d[key]`` as a float; a missing entry (without default) or a non-number is an :class:`InputError`."""
    if not isinstance(d, dict):
        raise InputError(path, f"{where} is not a dictionary")
    if key not in d:
        if default is not None:
            return default
        raise InputError(path, f"{where} has no entry {key}")
    return _float(d, key, path, where)


def _flag(v: Any) -> bool:
    if isinstance(v, str):
        return v.lower() in ("yes", "on", "true", "y")
    return bool(v)


def contact_model(props: dict[str, Any], wall_patches: list[str], path: Path) -> ContactModel:
    """Parse the collision model of ``constant/<cloud>Properties`` (already as nested dicts)."""
    cp = _get(props, "constantProperties", path, "the file")
    E = _num(cp, "youngsModulus", path, "constantProperties")
    nu = _num(cp, "poissonsRatio", path, "constantProperties")
    sub = _get(props, "subModels", path, "the file")
    if not isinstance(sub, dict):
        raise InputError(path, "subModels is not a dictionary")
    cm = str(sub.get("collisionModel", "none"))
    if cm != "pairCollision":
        raise InputError(path, f"collisionModel {cm} is not supported (only pairCollision)")
    pcc = _get(sub, "pairCollisionCoeffs", path, "subModels")
    if not isinstance(pcc, dict):
        raise InputError(path, "pairCollisionCoeffs is not a dictionary")
    pm = str(_get(pcc, "pairModel", path, "pairCollisionCoeffs"))
    if pm not in PAIR_MODELS:
        raise InputError(path, f"pairModel {pm} is not supported ({', '.join(PAIR_MODELS)})")
    pd = _get(pcc, pm + "Coeffs", path, "pairCollisionCoeffs")
    where = pm + "Coeffs"
    if _num(pd, "forceRampTime", path, where, 0.0) > 0:
        raise InputError(path, "forceRampTime > 0 (v2312 force ramp) is not supported")
    pair = PairCoeffs(E, nu, _num(pd, "alpha", path, where), _num(pd, "b", path, where),
                      _num(pd, "mu", path, where), _num(pd, "cohesionEnergyDensity", path, where, 0.0),
                      _flag(pd.get("useEquivalentSize", False)), _num(pd, "volumeFactor", path, where, 1.0))
    wm = str(_get(pcc, "wallModel", path, "pairCollisionCoeffs"))
    if wm not in WALL_MODELS:
        raise InputError(path, f"wallModel {wm} is not supported ({', '.join(WALL_MODELS)})")
    wd = _get(pcc, wm + "Coeffs", path, "pairCollisionCoeffs")
    if not isinstance(wd, dict):
        raise InputError(path, f"{wm}Coeffs is not a dictionary")
    walls: dict[str, WallCoeffs] = {}
    for w in wall_patches:
        src = wd if wm == "wallSpringSliderDashpot" else wd.get(w)
        if not isinstance(src, dict):
            raise InputError(path, f"{wm}Coeffs has no sub-dictionary for wall patch {w}")
        ww = f"{wm}Coeffs" + ("" if src is wd else f" {w}")
        walls[w] = WallCoeffs(E, nu, _num(src, "youngsModulus", path, ww), _num(src, "poissonsRatio", path, ww),
                              _num(src, "alpha", path, ww), _num(src, "b", path, ww), _num(src, "mu", path, ww),
                              _num(src, "cohesionEnergyDensity", path, ww, 0.0))
    return ContactModel(pm, wm, pair, walls, _flag(wd.get("useEquivalentSize", False)),
                        _num(wd, "volumeFactor", path, f"{wm}Coeffs", 1.0))


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.einsum("ij,ij->i", a, b)


def _tangential(fN: FloatArray, xi: FloatArray, uslip: FloatArray, kT: FloatArray, etaN: FloatArray,
                mu: FloatArray | float) -> FloatArray:
    """Tangential force from the already-updated spring ``xi`` (zero = slid in this sub-step)."""
    fNmag = np.linalg.norm(fN, axis=1)
    xim = np.linalg.norm(xi, axis=1)
    usm = np.linalg.norm(uslip, axis=1)
    slid = xim == 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        f_slide = np.where((usm > 0)[:, None], -(mu * fNmag / np.where(usm > 0, usm, 1.0))[:, None] * uslip, 0.0)
    f_stick = -kT[:, None] * xi - etaN[:, None] * uslip
    f_stick = np.where((xim > VSMALL)[:, None], f_stick, 0.0)
    return np.where(slid[:, None], f_slide, f_stick)


def pair_force(r_ab: FloatArray, dA: FloatArray, dB: FloatArray, mA: FloatArray, mB: FloatArray,
               UA: FloatArray, UB: FloatArray, omA: FloatArray, omB: FloatArray, xi: FloatArray,
               c: PairCoeffs, nA: FloatArray | None = None, nB: FloatArray | None = None
               ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Force on A by B, torque on A, and normal overlap (all per record, (M, 3), (M, 3), (M,)).

    ``r_ab = x_A - x_B`` with the periodic image of B [m]; diameters [m], masses [kg], velocities at
    the half step [m/s], [rad/s]; ``xi`` the stored tangential overlap of A's record [m].
    """
    if c.use_equivalent_size:
        fa = np.cbrt((1.0 if nA is None else nA) * c.volume_factor)
        fb = np.cbrt((1.0 if nB is None else nB) * c.volume_factor)
        dAe, dBe = dA * fa, dB * fb
    else:
        dAe, dBe = dA, dB
    rmag = np.linalg.norm(r_ab, axis=1)
    delta = 0.5 * (dAe + dBe) - rmag
    with np.errstate(invalid="ignore", divide="ignore"):
        n = r_ab / rmag[:, None]
    U_ab = UA - UB
    R = 0.5 * dAe * dBe / (dAe + dBe)
    M = mA * mB / (mA + mB)
    kN = (4.0 / 3.0) * np.sqrt(R) * c.Estar
    dpos = np.maximum(delta, 0.0)
    etaN = c.alpha * np.sqrt(M * kN) * np.sqrt(np.sqrt(dpos))
    un = _dot(U_ab, n)
    fN = n * (kN * dpos**c.b - etaN * un)[:, None]
    if c.cohesion != 0.0:
        ra, rb = 0.5 * dAe, 0.5 * dBe
        area = (np.pi / 4.0 / rmag**2 * (-rmag + ra - rb) * (-rmag - ra + rb) * (-rmag + ra + rb)
                * (rmag + ra + rb))
        fN = fN - (c.cohesion * area)[:, None] * n
    rA = 0.5 * dAe  # lever arms use the effective radii, as the source does
    rB = 0.5 * dBe
    uslip = U_ab - un[:, None] * n - np.cross(rA[:, None] * omA + rB[:, None] * omB, n)
    kT = 8.0 * np.sqrt(R * dpos) * c.Gstar
    fT = _tangential(fN, xi, uslip, kT, etaN, c.mu)
    torque = np.cross(-rA[:, None] * n, fT)
    return fN + fT, torque, delta


def skew(v: FloatArray) -> FloatArray:
    """(M, 3, 3) matrices ``S`` with ``S @ F = v x F``."""
    S = np.zeros(v.shape[:1] + (3, 3))
    S[:, 0, 1], S[:, 0, 2] = -v[:, 2], v[:, 1]
    S[:, 1, 0], S[:, 1, 2] = v[:, 2], -v[:, 0]
    S[:, 2, 0], S[:, 2, 1] = -v[:, 1], v[:, 0]
    return S


@dataclass
class PairState:
    """Everything of a pair contact but the branch vector, for :func:`pair_force_jacobian`.

    Diameters are the effective ones [m]; ``U_ab`` [m/s] and ``w = r_A omega_A + r_B omega_B`` [m/s]
    are the half-step values; ``t_slide`` is the unit direction of the sliding force (records with
    ``xi == 0``), frozen at the written positions; ``xi`` the stored spring [m].
    """

    dA: FloatArray
    dB: FloatArray
    mA: FloatArray
    mB: FloatArray
    U_ab: FloatArray
    w: FloatArray
    xi: FloatArray
    t_slide: FloatArray


def pair_force_jacobian(r_ab: FloatArray, s: PairState, c: PairCoeffs, delta_floor: FloatArray
                        ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """OpenFOAM's pair force as a smooth function of the branch vector, with its derivatives.

    Returns ``F`` (force on A), ``tA``, ``tB`` (torques on A and B) and ``dF/dr``, ``dtA/dr``, ``dtB/dr``
    ((M, 3, 3)). Equal to :func:`pair_force` at the written state except that the direction of a sliding
    force is ``s.t_slide`` (it is ill-conditioned in the positions when the slip is small) and that below
    ``delta_floor`` [m] the normal force is continued linearly in the overlap (so that a contact whose
    written overlap came out <= 0 can still be switched on).
    """
    rho = np.linalg.norm(r_ab, axis=1)
    n = r_ab / rho[:, None]
    eye = np.broadcast_to(np.eye(3), (r_ab.shape[0], 3, 3))
    Pn = (eye - n[:, :, None] * n[:, None, :]) / rho[:, None, None]  # dn/dr
    R = 0.5 * s.dA * s.dB / (s.dA + s.dB)
    M = s.mA * s.mB / (s.mA + s.mB)
    kN = (4.0 / 3.0) * np.sqrt(R) * c.Estar
    delta = 0.5 * (s.dA + s.dB) - rho
    de = np.maximum(delta, delta_floor)
    un = np.einsum("ij,ij->i", s.U_ab, n)
    dun = np.einsum("ij,ijk->ik", s.U_ab, Pn)  # d(U.n)/dr
    eta = c.alpha * np.sqrt(M * kN) * de**0.25
    fn = kN * de**c.b - eta * un
    dfn_dd = c.b * kN * de ** (c.b - 1.0) - 0.25 * eta / de * un
    fn = fn + np.where(delta < delta_floor, dfn_dd * (delta - de), 0.0)
    if c.cohesion != 0.0:
        ra, rb = 0.5 * s.dA, 0.5 * s.dB

        def area(q: FloatArray) -> FloatArray:
            return np.pi / 4.0 / q**2 * (-q + ra - rb) * (-q - ra + rb) * (-q + ra + rb) * (q + ra + rb)

        h = 1e-6 * rho
        fn = fn - c.cohesion * area(rho)
        dfn_dd = dfn_dd + c.cohesion * (area(rho + h) - area(rho - h)) / (2 * h)  # d/d delta = -d/d rho
    dfn = -dfn_dd[:, None] * n - eta[:, None] * dun  # d fn / dr
    F = fn[:, None] * n
    dF = n[:, :, None] * dfn[:, None, :] + fn[:, None, None] * Pn
    xim = np.linalg.norm(s.xi, axis=1)
    slid = xim == 0.0
    stick = (xim > VSMALL) & ~slid
    # sticking: -kT xi - eta Uslip, Uslip = U_ab - un n - w x n
    kT = 8.0 * np.sqrt(R * de) * c.Gstar
    uslip = s.U_ab - un[:, None] * n - np.cross(s.w, n)
    duslip = -(n[:, :, None] * dun[:, None, :]) - un[:, None, None] * Pn - np.einsum("ijk,ikl->ijl", skew(s.w), Pn)
    ddn = -n  # d delta / dr
    FT_st = -kT[:, None] * s.xi - eta[:, None] * uslip
    dFT_st = (-(0.5 * kT / de)[:, None, None] * s.xi[:, :, None] * ddn[:, None, :]
              - (0.25 * eta / de)[:, None, None] * uslip[:, :, None] * ddn[:, None, :]
              - eta[:, None, None] * duslip)
    FT_sl = -(c.mu * np.abs(fn))[:, None] * s.t_slide
    dFT_sl = -(c.mu * np.sign(fn))[:, None, None] * s.t_slide[:, :, None] * dfn[:, None, :]
    FT = np.where(stick[:, None], FT_st, np.where(slid[:, None], FT_sl, 0.0))
    dFT = np.where(stick[:, None, None], dFT_st, np.where(slid[:, None, None], dFT_sl, 0.0))
    F = F + FT
    dF = dF + dFT
    Sn, SF = skew(n), skew(F)
    dcross = np.einsum("ijk,ikl->ijl", Sn, dF) - np.einsum("ijk,ikl->ijl", SF, Pn)  # d(n x F)/dr
    rA, rB = 0.5 * s.dA, 0.5 * s.dB
    nxF = np.cross(n, F)
    return (F, -rA[:, None] * nxF, -rB[:, None] * nxF, dF, -rA[:, None, None] * dcross,
            -rB[:, None, None] * dcross)


def wall_force(prel: FloatArray, d: FloatArray, m: FloatArray, U: FloatArray, om: FloatArray,
               xi: FloatArray, Uwall: FloatArray, Estar: FloatArray, Gstar: FloatArray, alpha: FloatArray,
               b: FloatArray, mu: FloatArray, cohesion: FloatArray, d_eff: FloatArray | None = None
               ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Force and torque on the particle and normal overlap per wall record (K rows).

    ``prel`` = contact site - particle centre [m]; per-record wall coefficients (arrays of K).
    """
    de = d if d_eff is None else d_eff
    r = 0.5 * de
    r_pw = -prel
    rmag = np.linalg.norm(r_pw, axis=1)
    delta = np.maximum(r - rmag, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = r_pw / rmag[:, None]
    U_pw = U - Uwall
    kN = (4.0 / 3.0) * np.sqrt(r) * Estar
    etaN = alpha * np.sqrt(m * kN) * np.sqrt(np.sqrt(delta))
    un = _dot(U_pw, n)
    fN = n * (kN * delta**b - etaN * un)[:, None]
    if np.any(cohesion != 0.0):  # flat sites only (cohesion = 0 passed for sharp sites)
        fN = fN - (cohesion * np.pi * (r**2 - rmag**2))[:, None] * n
    rp = r
    uslip = U_pw - un[:, None] * n + np.cross(om, -rp[:, None] * n)
    kT = 8.0 * np.sqrt(r * delta) * Gstar
    fT = _tangential(fN, xi, uslip, kT, etaN, mu)
    torque = np.cross(-rp[:, None] * n, fT)
    return fN + fT, torque, r - rmag
