"""LAMMPS/LIGGGHTS logs and input scripts: what they say about a run (computes, fixes, dt, gravity, ...).

Shared by the dump reader (:mod:`demcg.readers.lammps`: the meaning of ``c_ID[k]`` columns, dt, gravity)
and the particle VTK reader (:mod:`demcg.readers.vtkfile`: LIGGGHTS ``dump custom/vtk`` files next to a
log give dt and the periodicity). Only lines without ``${...}``/``$(...)`` substitutions are read, so a
log (which holds the substituted lines) is preferred to the input script.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["Script", "script_candidates", "parse_script"]


@dataclass
class Script:
    """What the log / input script says: computes, fixes, pair style, dt [s], gravity [m/s^2], program."""

    files: list[Path] = field(default_factory=list)
    computes: dict[str, list[str]] = field(default_factory=dict)
    fixes: dict[str, list[str]] = field(default_factory=dict)
    pair_style: str | None = None
    dt: float | None = None
    dt_values: list[float] = field(default_factory=list)
    gravity: FloatArray | None = None
    program: str | None = None
    boundary: tuple[str, str, str] | None = None
    #: the ``units`` command's style (lj, real, metal, si, cgs, electron, micro, nano); None if none was read
    units: str | None = None


def script_candidates(folder: Path) -> list[Path]:
    """Logs (``log.*``, ``*.log``) then input scripts (``in.*``, ``*.in``) of ``folder``, else of its parent
    (of the absolute path: ``Path('.').parent`` is ``'.'``, so ``cd post && demcg info .`` found no log)."""
    out: list[Path] = []
    folder = Path(folder).absolute()
    for d in (folder, folder.parent):
        try:
            names = sorted(d.iterdir())
        except OSError:
            continue
        logs = [p for p in names if p.is_file() and (p.name.startswith("log.") or p.name.endswith(".log")
                                                      or p.name == "log.lammps")]
        ins = [p for p in names if p.is_file() and (p.name.startswith("in.") or p.suffix == ".in")]
        out += logs + ins
        if out:
            break
    return out


def parse_script(files: Sequence[Path]) -> Script:
    """Parse LAMMPS/LIGGGHTS logs or input scripts (logs first: they hold the substituted lines)."""
    sc = Script(files=list(files))
    for f in files:
        try:
            text = f.read_text(encoding="utf-8", errors="replace")
        except OSError:
            continue
        if sc.program is None:
            first = text[:400]
            if "LIGGGHTS" in first:
                sc.program = "liggghts"
            elif first.startswith("LAMMPS"):
                sc.program = "lammps"
        text = re.sub(r"&\s*\n", " ", text)
        dts: list[float] = []
        for raw in text.splitlines():
            line = raw.split("#", 1)[0].strip()
            if not line or "${" in line or "$(" in line:
                continue
            try:
                _command(sc, line.split(), dts)
            except (ValueError, IndexError, ZeroDivisionError):
                continue
        if dts and sc.dt is None:
            sc.dt = dts[-1]
            sc.dt_values = dts
        if sc.computes or sc.fixes or sc.dt is not None:
            break  # the first useful file (a log, when there is one) is the whole story
    if sc.program is None and any(a[1:2] == ["pair/gran/local"] for a in sc.computes.values()):
        sc.program = "liggghts"
    return sc


def _command(sc: Script, w: list[str], dts: list[float]) -> None:
    """Record one command line (its words ``w``) in ``sc``; ``timestep`` values are appended to ``dts``."""
    if w[0] == "timestep" and len(w) >= 2:
        dts.append(float(w[1]))
    elif w[0] == "compute" and len(w) >= 4:
        sc.computes.setdefault(w[1], w[2:])
    elif w[0] == "fix" and len(w) >= 4:
        sc.fixes[w[1]] = w[2:]
        if w[3] == "gravity" and len(w) >= 6:
            g = _gravity(w[4:])
            if g is not None and np.all(np.isfinite(g)):
                sc.gravity = g
    elif w[0] == "units" and len(w) >= 2:
        sc.units = w[1].lower()
    elif w[0] == "boundary" and len(w) >= 4:
        sc.boundary = (w[1], w[2], w[3])
    elif w[0] == "pair_style" and len(w) >= 2 and sc.pair_style is None:
        sc.pair_style = w[1]
        if w[1] == "gran" and sc.program is None:
            sc.program = "liggghts"


def _gravity(w: list[str]) -> FloatArray | None:
    """The gravity vector [m/s^2] of ``fix ID group gravity MAG STYLE ARGS`` (``w`` from ``MAG`` on): the
    styles ``vector x y z``, ``spherical phi theta`` (polar angle theta from +z, degrees), ``chute angle``
    (x-z plane, -z tilted towards +x) and ``vertical`` (-z in 3-D); None for an unknown style."""
    mag, style, args = float(w[0]), w[1], [float(x) for x in w[2:5] if _is_number(x)]
    if style == "vector" and len(args) >= 3:
        vec = np.array(args[:3])
    elif style == "spherical" and len(args) >= 2:
        phi, theta = np.radians(args[0]), np.radians(args[1])
        vec = np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
    elif style == "chute" and len(args) >= 1:
        a = np.radians(args[0])
        vec = np.array([np.sin(a), 0.0, -np.cos(a)])
    elif style == "vertical":
        vec = np.array([0.0, 0.0, -1.0])
    else:
        return None
    norm = float(np.linalg.norm(vec))
    return mag * vec / norm if norm > 0 else None


def _is_number(x: str) -> bool:
    try:
        float(x)
    except ValueError:
        return False
    return True
