"""Fixed particles: which particles a reader marks ``Particles.fixed`` (a boundary made of particles, e.g.
a frozen rough base), one documented way per format, and the check behind ``exclude_fixed``.

* LAMMPS / LIGGGHTS dumps: ``fixed_types=`` (atom types, e.g. ``[2]``), ``fixed_group=`` (a group of the log
  or input script, defined by ``group NAME type ...`` or ``group NAME id ...``), or ``fixed_max_speed=``
  (the particles whose speed is at most this, in the run's velocity unit; ``0`` marks the particles no
  fix integrates, such as a frozen base, whose velocity is exactly zero);
* particle VTK files: ``fixed_types=`` or ``fixed_max_speed=``;
* MercuryDPM: the particles of zero inverse mass (``invMass 0``) in the ``.restart`` file, or
  ``fixed_species=``;
* OpenFOAM kinematic clouds: none (the solver has no fixed parcels).

The CLI's ``--fixed-types``, ``--fixed-group`` and ``--fixed-max-speed`` pass these options on. A reader
records how it found them in ``snapshot.metadata["fixed_by"]``. ``exclude_fixed=True`` (``--exclude-fixed``)
on a snapshot without any fixed particle is an error saying how to identify them
(:func:`check_fixed_identified`): it would otherwise exclude nothing while its output says "excluded".
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from ..snapshot import Snapshot

__all__ = ["FIXED_OPTIONS", "HOW_TO_FIX", "fixed_mask", "as_type_list", "check_fixed_identified"]

#: the fixed-particle options of the LAMMPS/LIGGGHTS reader (the VTK reader takes the first and the last)
FIXED_OPTIONS = ("fixed_types", "fixed_group", "fixed_max_speed")

_LAMMPS_HOW = ("say which particles are fixed: fixed_types=[...] (atom types), fixed_group='NAME' (a group of the "
               "input script) or fixed_max_speed=V (CLI: --fixed-types, --fixed-group, --fixed-max-speed)")
#: per ``Snapshot.format``: how a user says which particles are fixed (``None``: the format has none)
HOW_TO_FIX: dict[str, str | None] = {
    "lammps": _LAMMPS_HOW,
    "liggghts": _LAMMPS_HOW,
    "vtk": "say which particles are fixed: fixed_types=[...] (atom types) or fixed_max_speed=V (CLI: "
           "--fixed-types, --fixed-max-speed)",
    "mercury": "MercuryDPM marks them with invMass 0 in the .restart file (none here, or no .restart next to the "
               ".data); or give fixed_species=[...] (CLI: --fixed-types)",
    "openfoam": None,
}

BoolArray = NDArray[np.bool_]


def as_type_list(value: Any, name: str) -> list[int]:
    """``value`` (an int or an iterable of ints) as a list of ints; a :class:`ParameterError` naming ``name``
    otherwise."""
    items = [value] if isinstance(value, int | np.integer) or isinstance(value, str) else value
    try:
        out = list(items)
    except TypeError:
        raise ParameterError(f"{name} must be an int or a list of ints, got {value!r}") from None
    for v in out:
        if isinstance(v, bool) or not isinstance(v, int | np.integer):
            raise ParameterError(f"{name} must be an int or a list of ints, got {value!r}")
    if not out:
        raise ParameterError(f"{name} is empty")
    return [int(v) for v in out]


def _group_mask(name: str, groups: Mapping[str, list[list[str]]], types: NDArray[np.int64] | None,
                ids: NDArray[np.int64]) -> tuple[BoolArray, str]:
    """The particles of group ``name`` of the input script (``group NAME type|id values``)."""
    if not isinstance(name, str):
        raise ParameterError(f"fixed_group must be a group name, got {name!r}")
    if name not in groups:
        known = ", ".join(sorted(groups)) or "none found in the log / input script"
        raise ParameterError(f"no group {name!r} in the log / input script (groups: {known})")
    mask = np.zeros(ids.shape[0], bool)
    what: list[str] = []
    for args in groups[name]:
        style, vals = args[0], args[1:]
        if style not in ("type", "id"):
            raise ParameterError(f"group {name} is defined with style {style!r}, which demcg cannot resolve: "
                                 "use fixed_types= or fixed_max_speed=")
        if style == "type" and types is None:
            raise ParameterError(f"group {name} is defined by atom type but the dump has no type column")
        col = types if style == "type" else ids
        assert col is not None
        mask |= _select(col, vals, name)
        what.append(f"atom {style}s {' '.join(vals)}")
    return mask, f"group {name} ({'; '.join(what)})"


def _select(col: NDArray[np.int64], vals: list[str], name: str) -> BoolArray:
    """``group ... type|id`` arguments: values, ranges ``a:b[:s]``, or a comparison ``< <= > >= == != <>``."""
    ops = {"<": np.less, "<=": np.less_equal, ">": np.greater, ">=": np.greater_equal, "==": np.equal,
           "!=": np.not_equal}
    try:
        if vals and vals[0] in ops:
            return np.asarray(ops[vals[0]](col, int(vals[1])), bool)
        if vals and vals[0] == "<>":
            return (col >= int(vals[1])) & (col <= int(vals[2]))
        mask = np.zeros(col.shape[0], bool)
        for v in vals:
            if ":" in v:
                parts = [int(x) for x in v.split(":")]
                step = parts[2] if len(parts) > 2 else 1
                mask |= (col >= parts[0]) & (col <= parts[1]) & ((col - parts[0]) % step == 0)
            else:
                mask |= col == int(v)
        return mask
    except (ValueError, IndexError, ZeroDivisionError):
        raise ParameterError(f"group {name}: cannot read {' '.join(vals)!r} (demcg reads values, ranges a:b "
                             "and comparisons)") from None


def fixed_mask(opts: Mapping[str, Any], n: int, *, types: NDArray[np.int64] | None = None,
               ids: NDArray[np.int64] | None = None, velocity: NDArray[np.float64] | None = None,
               groups: Mapping[str, list[list[str]]] | None = None,
               allowed: Iterable[str] = FIXED_OPTIONS) -> tuple[BoolArray, str | None]:
    """The fixed flags of ``n`` particles from the options ``fixed_types``, ``fixed_group``, ``fixed_max_speed``
    (at most one of those ``allowed``), and how they were found (``None``: no option given)."""
    given = [k for k in allowed if opts.get(k) is not None]
    if len(given) > 1:
        raise ParameterError(f"give one of {', '.join(allowed)} (not {' and '.join(given)})")
    if not given:
        return np.zeros(n, bool), None
    key = given[0]
    value = opts[key]
    if key == "fixed_types":
        ft = as_type_list(value, "fixed_types")
        if types is None:
            raise ParameterError("fixed_types given but the file has no atom type column/array")
        return np.isin(types, np.asarray(ft, np.int64)), f"atom types {', '.join(str(t) for t in ft)}"
    if key == "fixed_group":
        assert ids is not None
        return _group_mask(value, groups or {}, types, ids)
    try:
        vmax = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"fixed_max_speed must be a speed (a number >= 0), got {value!r}") from None
    if not (np.isfinite(vmax) and vmax >= 0):
        raise ParameterError(f"fixed_max_speed must be a finite speed >= 0, got {value!r}")
    if velocity is None:
        raise ParameterError("fixed_max_speed given but the file has no velocities")
    return np.linalg.norm(velocity, axis=1) <= vmax, f"speed <= {vmax:g}"


def check_fixed_identified(snap: Snapshot) -> None:
    """Raise :class:`ParameterError` if ``exclude_fixed`` is asked of a snapshot that has particles but no
    fixed one (it would exclude nothing), saying how the snapshot's format identifies them."""
    p = snap.particles
    if p.n == 0 or bool(np.any(p.fixed)):
        return
    how = HOW_TO_FIX.get(snap.format, "mark them in Particles.fixed (Snapshot.from_arrays(..., fixed=...))")
    if how is None:
        raise ParameterError("exclude_fixed (--exclude-fixed): OpenFOAM clouds have no fixed particles; run "
                             "without it")
    raise ParameterError(f"exclude_fixed (--exclude-fixed): no particle is marked fixed in this snapshot "
                         f"({snap.format}, t = {snap.time:.12g}); {how}")
