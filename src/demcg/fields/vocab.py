"""The field vocabulary: names, units, kinds, components and sign conventions of every derived field.

A leaf module (it imports nothing of demcg but :mod:`demcg.errors`): the writers, the analysis and
:class:`~demcg.fields.Fields` all take their names from here, so that one name means one quantity everywhere.

Derived fields (the same names in the API, xarray variables, VTK arrays and CSV columns)
-----------------------------------------------------------------------------------------
================  ======  ========================================================================
name              unit    definition (``G`` the kernel, sums of :mod:`demcg.engine.sums`)
================  ======  ========================================================================
``rho``           kg/m^3  ``mass`` = sum m G (eq. 6)
``phi``           1       ``volume`` = sum V G, V = pi d^3/6 the *sphere* volume (see 2-D below)
``n``             1/m^3   ``number`` = sum G, number density
``d_mean``        m       ``diameter / number``, number-weighted mean diameter (0 where n = 0)
``momentum``      kg/m^2s sum m v G (eq. 7)
``u``             m/s     ``momentum / rho``; **0** where ``rho == 0`` (never NaN), see ``occupied``
``occupied``      1       ``rho > 0`` (bool): where the velocity-type fields are meaningful
``sigma_k``       Pa      ``-(momentum_flux - rho u (x) u)`` = -sum m v' (x) v' G (eq. 17 = eq. 11),
                          v' the fluctuation about the coarse-grained velocity; negative-definite
``sigma_c``       Pa      ``contact_stress`` (pair contacts, eq. 18), tension-positive
``sigma_w``       Pa      ``wall_stress`` (wall contacts, Weinhart 2012's third term)
``sigma``         Pa      ``sigma_k + sigma_c + sigma_w``
``wall_force``    N/m^3   Weinhart 2012's boundary interaction force density sum f_w G(x - p_w)
``p``             Pa      ``-tr(sigma)/dim``, always compression-positive; ``p_k``, ``p_c``, ``p_w``
                          the partial pressures of sigma_k, sigma_c, sigma_w (``p = p_k + p_c + p_w``)
``tau``           Pa      ``sqrt(s:s/2)``, s the deviator of the symmetric part of sigma (dim-consistent)
``T``             m^2/s^2 granular temperature ``tr(momentum_flux - rho u u) / (dim rho)`` = <|v'|^2>/dim
                          (0 where ``rho == 0``)
``coordination``  1       ``contact_number / number`` (pair contacts per particle; 0 where n = 0)
``fabric``        1       ``fabric / number`` = per-particle mean of sum n (x) n (trace = coordination)
``sigma_atom``    Pa      ``atom_stress`` = sum_p S_p G: the program's own per-particle virial (LAMMPS/
                          LIGGGHTS ``compute stress/atom``, ``Snapshot.atom_stress``) at the particle
                          centres, tension-positive. Written only when asked for (``fields=``), for
                          snapshots that carry it; see "Per-particle stress" below
================  ======  ========================================================================

Per-particle stress (``sigma_atom``)
------------------------------------
A second route to the contact stress that needs no contact file: each particle's virial
``S_p = -1/2 sum_c b_c (x) f_c`` (half of each of its contacts, as the program computed it from the forces it
integrated) is deposited at the particle centre, like ``contacts="particles"`` deposits the contact file.
Its volume integral equals that of ``sigma_c``; locally it differs from the line-integral ``sigma_c`` by the
attribution (O(d) smoothing near walls, free surfaces and sharp gradients). It is symmetric: LAMMPS writes
six components, the off-diagonal ``xy`` being ``-1/2 sum b_x f_y``, i.e. ``sigma_c[y, x]``.

Sign convention
---------------
``sign="tension"`` (default): Cauchy stress, tension-positive (a contact adds ``-f (x) b``);
``sign="compression"`` (MercuryCG's): ``sigma_k``, ``sigma_c``, ``sigma_w``, ``sigma`` and ``sigma_atom`` are
negated.
``p`` (and ``p_k``, ``p_c``, ``p_w``), ``tau``, ``T`` and ``wall_force`` do not depend on it: ``p`` is always
positive in compression. The convention is written into the metadata of every output
(``attrs["sign"]``, the CSV line ``# sign: ...``, the VTK field data ``sign``).

2-D snapshots
-------------
For a 2-D simulation (``Snapshot.dim == 2``, one cell thick, axis ``empty_axis`` not solved) the traces
and deviators use the two in-plane axes only: ``p = -(sigma_aa + sigma_bb)/2``, ``T = (v'_a^2 + v'_b^2)/2``,
``tau = sqrt(s:s/2)`` with s the 2x2 in-plane deviator (the maximum in-plane shear stress). The tensors
themselves keep their 3x3 layout. ``phi`` is still the sum of sphere volumes per unit volume of the
slab, i.e. the solid fraction of the simulated layer, not the area fraction of discs.

Time averages
-------------
A time-averaged :class:`Fields` (see :func:`demcg.coarse_grain` and :mod:`demcg.series.averaging`) derives its
fields from the *averaged* sums (as MercuryCG's ``-timeaverage``), and carries ``<name>_se``: the
standard error across snapshots of the per-snapshot derived field, ``std(ddof=1)/sqrt(n)``; with one
snapshot the standard errors are NaN (undefined).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from ..errors import ParameterError

__all__ = [
    "FIELD_KIND", "FIELD_NAMES", "UNITS", "DIMENSIONS", "UNIT_SYSTEMS", "DESCRIPTION", "SIGNS", "STRESSES", "AXES",
    "OPTIONAL", "VTK_SYM_ORDER", "CSV_SYM_ORDER", "check_sign", "sign_label", "check_names", "in_plane_axes", "components",
    "unit_label", "units_of",
]

#: kind of each derived field: "scalar", "vector", "sym" (symmetric tensor, 6 components) or "tensor" (9)
FIELD_KIND: dict[str, str] = {
    "rho": "scalar", "phi": "scalar", "n": "scalar", "d_mean": "scalar", "momentum": "vector",
    "u": "vector", "occupied": "scalar", "sigma_k": "sym", "sigma_c": "tensor", "sigma_w": "tensor",
    "sigma": "tensor", "wall_force": "vector", "p": "scalar", "p_k": "scalar", "p_c": "scalar",
    "p_w": "scalar", "tau": "scalar", "T": "scalar", "coordination": "scalar", "fabric": "sym",
    "sigma_atom": "sym",
}
#: every derived field, in output order
FIELD_NAMES: tuple[str, ...] = tuple(FIELD_KIND)

#: SI unit of each derived field
UNITS: dict[str, str] = {
    "rho": "kg/m^3", "phi": "1", "n": "1/m^3", "d_mean": "m", "momentum": "kg/(m^2 s)", "u": "m/s",
    "occupied": "1", "sigma_k": "Pa", "sigma_c": "Pa", "sigma_w": "Pa", "sigma": "Pa",
    "wall_force": "N/m^3", "p": "Pa", "p_k": "Pa", "p_c": "Pa", "p_w": "Pa", "tau": "Pa",
    "T": "m^2/s^2", "coordination": "1", "fabric": "1", "sigma_atom": "Pa",
}

DESCRIPTION: dict[str, str] = {
    "rho": "density", "phi": "solid volume fraction (sphere volumes)", "n": "number density",
    "d_mean": "number-weighted mean diameter", "momentum": "momentum density",
    "u": "coarse-grained velocity (0 where rho = 0)", "occupied": "rho > 0",
    "sigma_k": "kinetic stress", "sigma_c": "contact stress (pair contacts)",
    "sigma_w": "wall contact stress", "sigma": "total stress sigma_k + sigma_c + sigma_w",
    "wall_force": "boundary interaction force density", "p": "pressure -tr(sigma)/dim",
    "p_k": "kinetic pressure", "p_c": "contact pressure", "p_w": "wall contact pressure",
    "tau": "shear stress sqrt(s:s/2)", "T": "granular temperature", "coordination": "coordination number",
    "fabric": "fabric tensor (per particle)",
    "sigma_atom": "per-particle virial stress (the program's compute stress/atom at the particle centres)",
}

#: dimension exponents (mass, length, time) of each derived field
DIMENSIONS: dict[str, tuple[int, int, int]] = {
    "rho": (1, -3, 0), "phi": (0, 0, 0), "n": (0, -3, 0), "d_mean": (0, 1, 0), "momentum": (1, -2, -1),
    "u": (0, 1, -1), "occupied": (0, 0, 0), "sigma_k": (1, -1, -2), "sigma_c": (1, -1, -2),
    "sigma_w": (1, -1, -2), "sigma": (1, -1, -2), "wall_force": (1, -2, -2), "p": (1, -1, -2),
    "p_k": (1, -1, -2), "p_c": (1, -1, -2), "p_w": (1, -1, -2), "tau": (1, -1, -2), "T": (0, 2, -2),
    "coordination": (0, 0, 0), "fabric": (0, 0, 0), "sigma_atom": (1, -1, -2),
}

#: unit systems of the runs demcg reads (``Snapshot.metadata["unit_system"]``) and their base units of mass,
#: length and time where these make a consistent mechanical system (None: the run's own, unnamed units)
UNIT_SYSTEMS: dict[str, tuple[str, str, str] | None] = {
    "si": ("kg", "m", "s"), "cgs": ("g", "cm", "s"), "micro": ("pg", "um", "us"), "nano": ("ag", "nm", "ns"),
    "lj": None, "real": None, "metal": None, "electron": None, "dimensionless": None,
}


def unit_label(dimensions: tuple[int, int, int], system: str = "si") -> str:
    """The unit of a quantity of ``dimensions`` (mass, length, time exponents) in ``system``.

    SI gives the names demcg uses everywhere (``kg/m^3``, ``Pa``, ``m/s``); cgs, micro and nano their base
    units with exponents (``g cm^-3``); systems without named mechanical units (LAMMPS lj, real, metal;
    MercuryDPM runs written without units) the dimensions in the run's own units (``M L^-3 (lj units)``).
    """
    if system not in UNIT_SYSTEMS:
        raise ParameterError(f"unknown unit system {system!r}; known: {', '.join(UNIT_SYSTEMS)}")
    if system == "si":
        for name, dims in DIMENSIONS.items():
            if dims == tuple(dimensions):
                return UNITS[name]
    base = UNIT_SYSTEMS[system] or ("M", "L", "T")
    parts = [b if e == 1 else f"{b}^{e}" for b, e in zip(base, dimensions, strict=True) if e]
    if not parts:
        return "1"
    text = " ".join(parts)
    return text if UNIT_SYSTEMS[system] else f"{text} ({system} units)"


def units_of(name: str, system: str = "si") -> str:
    """The unit of derived field ``name`` in ``system`` (:func:`unit_label` of its :data:`DIMENSIONS`)."""
    return UNITS[name] if system == "si" else unit_label(DIMENSIONS[name], system)


#: accepted ``sign`` values and the label written into metadata
SIGNS: dict[str, str] = {
    "tension": "tension-positive (Cauchy)",
    "compression": "compression-positive (MercuryCG)",
}

#: the stress fields (their sign follows ``sign``)
STRESSES: tuple[str, ...] = ("sigma_k", "sigma_c", "sigma_w", "sigma", "sigma_atom")
#: fields written only when asked for, and only for snapshots carrying their data (the Fields metadata key)
OPTIONAL: dict[str, str] = {"sigma_atom": "atom_stress"}


def check_sign(sign: str) -> str:
    """Validate a ``sign`` option ("tension" or "compression") and return it."""
    if sign not in SIGNS:
        raise ParameterError(f"sign must be 'tension' or 'compression', got {sign!r}")
    return sign


def sign_label(sign: str) -> str:
    """The metadata text of a sign convention, e.g. ``"tension-positive (Cauchy)"``."""
    return SIGNS[check_sign(sign)]


def check_names(names: str | Iterable[str] | None) -> tuple[str, ...]:
    """Validate a ``fields=`` selection; ``None`` means every field but the :data:`OPTIONAL` ones (which are
    written only when asked for). Returns the names in output order."""
    if names is None:
        return tuple(n for n in FIELD_NAMES if n not in OPTIONAL)
    sel = [names] if isinstance(names, str) else list(names)
    sel = [s.strip() for item in sel for s in str(item).split(",") if s.strip()]
    bad = [s for s in sel if s not in FIELD_KIND]
    if bad:
        raise ParameterError(f"unknown field(s) {', '.join(bad)}; known: {', '.join(FIELD_NAMES)}")
    if not sel:
        raise ParameterError("the field selection is empty")
    return tuple(n for n in FIELD_NAMES if n in sel)


def in_plane_axes(dim: int, empty_axis: int | None) -> tuple[int, ...]:
    """Axes over which traces are taken: all three in 3-D, the two other than ``empty_axis`` in 2-D."""
    if dim == 3:
        return (0, 1, 2)
    if dim == 2:
        e = 2 if empty_axis is None else int(empty_axis)
        return tuple(a for a in range(3) if a != e)
    raise ParameterError(f"dim must be 2 or 3, got {dim}")


#: VTK's order of the 6 components of a symmetric tensor (vtkMath::TensorFromSymmetricTensor)
VTK_SYM_ORDER: tuple[tuple[int, int], ...] = ((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2))
#: demcg's CSV / component-name order of a symmetric tensor
CSV_SYM_ORDER: tuple[tuple[int, int], ...] = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
AXES = ("x", "y", "z")


def components(name: str, sym_order: Sequence[tuple[int, int]] = CSV_SYM_ORDER) -> list[tuple[str, Any]]:
    """Component suffixes and indices of a field: ``[("", ()), ...]``, ``[("x", 0), ...]``, ``[("xy", (0, 1))]``."""
    kind = FIELD_KIND[name]
    if kind == "scalar":
        return [("", ())]
    if kind == "vector":
        return [(AXES[i], i) for i in range(3)]
    if kind == "sym":
        return [(AXES[i] + AXES[j], (i, j)) for i, j in sym_order]
    return [(AXES[i] + AXES[j], (i, j)) for i in range(3) for j in range(3)]
