"""What the columns of LAMMPS/LIGGGHTS dumps mean: our names, and the ``c_ID[k]`` of ``dump local`` files.

A ``c_ID[k]`` column is named from the compute ``ID``'s definition in the log / input script
(:func:`schema`), else from the layouts of the documented chute runs (:func:`fallback_schema`);
:func:`classify` tells pair from wall contact files; :func:`wall_fix_columns` finds LAMMPS's per-atom
``fix wall/gran ... contacts`` columns in a particle dump.
"""

from __future__ import annotations

import re
from typing import Any

from ...errors import InputError, ParameterError
from ..script import Script
from .dump import DumpBlock

__all__ = ["PARTICLE_NAMES", "PAIR_NAMES", "WALL_NAMES", "schema", "fallback_schema", "classify",
           "wall_fix_columns"]

_LIGGGHTS_ORDER: tuple[tuple[str, int], ...] = (
    ("pos", 6), ("vel", 6), ("id", 3), ("force", 3), ("force_normal", 3), ("force_tangential", 3),
    ("torque", 3), ("history", 3), ("contactArea", 1), ("delta", 1), ("heatFlux", 1), ("contactPoint", 3),
)
_LIGGGHTS_NAMES_PAIR: dict[str, list[str]] = {
    "pos": ["x1", "y1", "z1", "x2", "y2", "z2"], "vel": ["v1x", "v1y", "v1z", "v2x", "v2y", "v2z"],
    "id": ["id1", "id2", "per"], "force": ["fx", "fy", "fz"], "force_normal": ["fnx", "fny", "fnz"],
    "force_tangential": ["ftx", "fty", "ftz"], "torque": ["tqx", "tqy", "tqz"],
    "history": ["h1", "h2", "h3"], "contactArea": ["area"], "delta": ["delta"], "heatFlux": ["heatflux"],
    "contactPoint": ["cx", "cy", "cz"],
}
_LIGGGHTS_NAMES_WALL: dict[str, list[str]] = dict(
    _LIGGGHTS_NAMES_PAIR, pos=["px", "py", "pz", "x", "y", "z"], id=["mesh", "tri", "id"]
)

#: our names for the particle-dump quantities (keys of ``columns=``)
PARTICLE_NAMES = ("id", "type", "x", "y", "z", "xu", "yu", "zu", "xs", "ys", "zs", "xsu", "ysu", "zsu",
                  "vx", "vy", "vz", "omegax", "omegay", "omegaz", "angmomx", "angmomy", "angmomz",
                  "radius", "diameter", "mass", "density")
#: our names for pair-contact columns (keys of ``contact_columns=``): ids, total force on 1 (fx..) or
#: normal (fnx..) + tangential (ftx..) parts, branch x1 - x2 (bx..) or positions, contact point, overlap
PAIR_NAMES = ("id1", "id2", "fx", "fy", "fz", "fnx", "fny", "fnz", "ftx", "fty", "ftz", "bx", "by", "bz",
              "x1", "y1", "z1", "x2", "y2", "z2", "cx", "cy", "cz", "delta", "dist", "per")
#: our names for wall-contact columns (keys of ``wall_columns=``)
WALL_NAMES = ("id", "fx", "fy", "fz", "px", "py", "pz", "mesh", "delta")

_CREF = re.compile(r"^c_([^\[\]]+)(?:\[(\d+)\])?$")


def _compute_names(args: list[str], pair_style: str | None) -> list[str] | None:
    """Our names for the vector columns 1..k of a compute defined by ``args`` (None if the style is unknown)."""
    style = args[1] if len(args) > 1 else ""
    kw = args[2:]
    if style in ("pair/gran/local", "wall/gran/local"):
        table = _LIGGGHTS_NAMES_PAIR if style.startswith("pair") else _LIGGGHTS_NAMES_WALL
        keys = [k for k in kw if k in table] or ["pos", "vel", "id", "force", "torque"]
        names: list[str] = []
        for k, _nv in _LIGGGHTS_ORDER:
            if k in keys:
                names += table[k]
        return names
    if style == "property/local":
        out = []
        for k in kw:
            if k == "cutoff":
                break
            out.append({"patom1": "id1", "patom2": "id2", "batom1": "id1", "batom2": "id2"}.get(k, k))
        return out
    if style == "pair/local":
        return _pair_local_names(kw, pair_style)
    return None


def _pair_local_names(kw: list[str], pair_style: str | None) -> list[str]:
    """``compute pair/local`` keywords: ``fx..`` normal force, ``p1..p3`` tangential, ``p10..p12`` branch."""
    out = []
    gran = pair_style in ("granular",) or pair_style is None
    for k in kw:
        if k == "cutoff":
            break
        if k in ("fx", "fy", "fz"):
            out.append("fn" + k[1])
        elif k == "force":
            out.append("fscalar")
        elif re.fullmatch(r"p\d+", k):
            p = int(k[1:])
            if p in (1, 2, 3) and (gran or (pair_style or "").startswith("gran")):
                out.append("ft" + "xyz"[p - 1])
            elif p in (10, 11, 12) and gran:
                out.append("b" + "xyz"[p - 10])
            else:
                out.append(k)
        else:
            out.append(k)
    return out


def schema(block: DumpBlock, script: Script, user: dict[str, Any] | None) -> dict[str, int]:
    """Map our column names to column indices of a ``dump local`` block."""
    cols = block.columns
    out: dict[str, int] = {}
    if user:
        for ours, theirs in user.items():
            if isinstance(theirs, int):
                if not 0 <= theirs < len(cols):
                    raise ParameterError(f"column index {theirs} for {ours!r} outside 0..{len(cols) - 1}")
                out[ours] = theirs
            elif theirs in cols:
                out[ours] = cols.index(theirs)
            else:
                raise InputError(block.path, f"column {theirs!r} (given for {ours!r}) is not in the header "
                                             f"({' '.join(cols)})", block.line - 1)
        return out
    for k, c in enumerate(cols):
        m = _CREF.match(c)
        if not m or m.group(1) not in script.computes:
            continue
        names = _compute_names(script.computes[m.group(1)], script.pair_style)
        if names is None:
            continue
        idx = int(m.group(2) or 1) - 1
        if idx < len(names):
            out.setdefault(names[idx], k)
    return out


def fallback_schema(block: DumpBlock) -> tuple[str, dict[str, int]] | None:
    """Layouts of the documented chute runs, used when no input script says what c_ID[k] means."""
    cols = block.columns
    refs = [_CREF.match(c) for c in cols]
    if not all(refs):
        return None
    ids = [m.group(1) for m in refs if m]
    name = block.path.name.lower()
    if len(cols) == 16 and len(set(ids)) == 1:
        kind = "wall" if ("pw" in name or "wall" in name) else "pair"
        table = _LIGGGHTS_NAMES_WALL if kind == "wall" else _LIGGGHTS_NAMES_PAIR
        names = sum((table[k] for k in ("pos", "id", "force", "delta", "contactPoint")), [])
        return kind, {n: k for k, n in enumerate(names)}
    if len(cols) == 13 and len(set(ids[:2])) == 1 and len(set(ids[2:])) == 1 and ids[0] != ids[2]:
        names = ["id1", "id2", "dist", "fnx", "fny", "fnz", "ftx", "fty", "ftz", "ftmag", "bx", "by", "bz"]
        return "pair", {n: k for k, n in enumerate(names)}
    return None


def local_schema(block: DumpBlock, script: Script, user: dict[str, Any] | None) -> dict[str, int]:
    """:func:`schema`, else (no script, no ``user`` map) :func:`fallback_schema`'s columns, else ``{}``."""
    cols = schema(block, script, user)
    if not cols and not user:
        fb = fallback_schema(block)
        cols = fb[1] if fb else {}
    return cols


def classify(block: DumpBlock, script: Script) -> str | None:
    """``"pair"`` or ``"wall"`` for a dump local block, from the compute styles."""
    for c in block.columns:
        m = _CREF.match(c)
        if m and m.group(1) in script.computes:
            style = script.computes[m.group(1)][1] if len(script.computes[m.group(1)]) > 1 else ""
            if style == "wall/gran/local":
                return "wall"
            if style in ("pair/gran/local", "pair/local"):
                return "pair"
    fb = fallback_schema(block)
    return fb[0] if fb else None


def wall_fix_columns(columns: list[str], script: Script) -> dict[str, list[int]]:
    """Column indices of f_ID[1..8] for each ``fix wall/gran ... contacts`` found in the header, in its order."""
    out: dict[str, list[int]] = {}
    cands = {fid for fid, a in script.fixes.items() if len(a) > 1 and a[1].startswith("wall/gran")
             and "contacts" in a}
    if not script.fixes:  # no script: any f_ID with exactly 8 components
        for c in columns:
            m = re.match(r"^f_([^\[\]]+)\[8\]$", c)
            if m and f"f_{m.group(1)}[9]" not in columns:
                cands.add(m.group(1))
    for fid in cands:
        names = [f"f_{fid}[{k}]" for k in range(1, 9)]
        if all(nm in columns for nm in names):
            out[fid] = [columns.index(nm) for nm in names]
    return dict(sorted(out.items(), key=lambda kv: kv[1][0]))  # in header order (not the set's hash order)
