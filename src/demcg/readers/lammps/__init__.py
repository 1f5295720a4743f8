"""Reader for LAMMPS and LIGGGHTS text dumps (``dump custom`` particles, ``dump local`` contacts).

What is read
------------
* Particle dumps (``ITEM: ATOMS ...``): plain or ``.gz``, one or many snapshots per file, any column
  order. Positions from ``x y z`` (wrapped; ``ix iy iz`` are then ignored), ``xu yu zu`` (unwrapped) or
  ``xs ys zs`` / ``xsu ysu zsu`` (scaled); they are wrapped into the box along periodic axes. Size from
  ``radius`` or ``diameter``; mass from ``mass`` or ``density``; ``vx vy vz``; ``omegax..`` or
  ``angmomx..`` (omega = L / (0.4 m r^2)). Unused columns (``fx``, ``c_sp[1]``, ...) are kept in
  ``snapshot.metadata["per_atom"]``; per-atom stress x volume computes (``compute stress/atom``) as
  (N, 3, 3) tensors [Pa m^3], tension-positive, in ``metadata["atom_stress"][compute_id]``.
* Pair contacts from ``dump local`` of LIGGGHTS ``compute pair/gran/local`` or LAMMPS
  ``compute property/local patom1 patom2`` + ``compute pair/local`` (normal ``fx fy fz`` plus the
  tangential ``p1 p2 p3`` and branch ``p10 p11 p12`` of ``pair_style granular``).
* Wall contacts from LIGGGHTS ``compute wall/gran/local`` or from LAMMPS's per-atom
  ``fix wall/gran ... contacts`` columns ``f_ID[1..8]``, in the particle dump or in a per-atom wall dump of
  their own (``dump custom ... id f_ID[*]``, no positions).

The meaning of ``c_ID[k]`` columns is taken from the input script / log found next to the dumps (the
dump's folder and its parent), else from the layouts of the documented chute runs; ``contact_columns=``
and ``wall_columns=`` (dicts from our names to file column names) override it.

Options
-------
dt: float
    Time step [s]; default: the last ``timestep`` command of the log/input; else the dump's own
    ``ITEM: TIME`` (``dump_modify time yes``); else time = step number (``metadata["time_unit"] ==
    "timestep"``, with a note in ``metadata["notes"]``).
contacts, walls:
    Contact / wall file(s): a path, a glob or a list; ``False`` to ignore them. Walls: a ``dump local`` of
    ``compute wall/gran/local`` or a per-atom wall dump. Default: found by name in the particle dump's folder
    (same time step number; a per-atom wall dump when it is the only series of them, and the particle dump
    lacks the columns).
fixed_types, fixed_group, fixed_max_speed:
    Which particles are fixed (``particles.fixed``, e.g. a frozen base; at most one of the three): atom types
    (``[2]``), a group of the log / input script (``"base"``, defined by ``group base type 2`` or by ids),
    or the particles whose speed is at most this (``0``: never integrated). See :mod:`demcg.readers.fixed`.
columns, contact_columns, wall_columns: dict
    Map our names to the file's column names (see ``PARTICLE_NAMES``, ``PAIR_NAMES``, ``WALL_NAMES``).
input: path
    Log file or input script to read compute definitions, dt and gravity from.
gravity: 3 floats
    Overrides the gravity found in the log/input [m/s^2].
density: float
    Material density [kg/m^3] when the dump has neither mass nor density.
diameter: float
    Particle diameter [m] when the dump has neither radius nor diameter.
unit_system: str
    The run's unit system (LAMMPS ``units`` style); default: the dump's ``ITEM: UNITS``, else the ``units``
    command of the log / input script (a log without one: LAMMPS's default ``lj``), else SI, assumed and said
    so in ``metadata["units"]``. Recorded in ``metadata["unit_system"]``: it labels every output.

The program that wrote the dumps (``Snapshot.format``, "lammps" or "liggghts") is the log's / input's banner
or commands, else told by the dump itself (LIGGGHTS ``pair/gran/local`` contact columns; LAMMPS's
``ITEM: UNITS`` and ``%-1.16e`` box bounds, which LIGGGHTS writes as ``%g``); ``metadata["program_from"]``
says which.

Any other option is refused (:data:`OPTIONS` lists them).

Layout
------
:mod:`.dump` (the blocks of a dump file), :mod:`.columns` (what the columns mean), :mod:`.series` (the
particle dumps of a run and their times), :mod:`.local` (the ``dump local`` contact files), :mod:`.build`
(one snapshot); the logs / input scripts are read by :mod:`demcg.readers.script`, the text files opened
by :mod:`demcg.readers.text`.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from ...errors import InputError
from ...snapshot import Snapshot
from ..contract import check_options
from .balance import BalanceWarnings
from .build import build
from .columns import PAIR_NAMES, PARTICLE_NAMES, WALL_NAMES
from .dump import DumpBlock, is_wall_dump, read_blocks
from .local import LocalIndex
from .series import nearest, particle_files, scan

__all__ = ["guess_can_open", "detect", "list_times", "read", "read_series", "read_blocks", "DumpBlock",
           "PARTICLE_NAMES", "PAIR_NAMES", "WALL_NAMES", "OPTIONS"]

#: the options this reader takes (see the module docstring); any other is refused
OPTIONS = ("dt", "contacts", "walls", "fixed_types", "fixed_group", "fixed_max_speed", "columns", "contact_columns",
           "wall_columns", "input", "gravity", "density", "diameter", "unit_system")


def guess_can_open(path: Path) -> bool:
    """True for a LAMMPS/LIGGGHTS particle dump, a glob of them, or a folder (or its ``post/``) holding them."""
    try:
        particle_files(Path(path))
    except InputError:
        return is_wall_dump(Path(path))  # refused by the reader, in its words (give the particle dump)
    return True


#: the former name of :func:`guess_can_open`
detect = guess_can_open


def list_times(path: Path, **options: Any) -> list[float]:
    """Snapshot times [s] (time step x dt; the bare step number when dt is unknown)."""
    check_options("LAMMPS/LIGGGHTS", options, OPTIONS)
    return scan(Path(path), options).times


def read_series(path: Path, times: Sequence[float], **options: Any) -> Iterator[Snapshot]:
    """Yield one :class:`Snapshot` per requested time (see the module docstring for the options)."""
    check_options("LAMMPS/LIGGGHTS", options, OPTIONS)
    ser = scan(Path(path), options)
    cache: LocalIndex | None = None
    said = BalanceWarnings()  # the force-balance warnings, said once: the worst snapshot and how many exceeded
    try:
        for n, t in enumerate(times):
            k = nearest(ser.times, t, Path(path))
            e = ser.entries[k]
            block = next(b for i, b in enumerate(read_blocks(e.file, want={e.timestep})) if i == e.ordinal)
            if cache is None:
                cache = LocalIndex(e.file, options, ser.script)
            snap = build(block, ser, cache, options, ser.times[k], said)
            if n == len(times) - 1:
                said.flush()  # before the last snapshot is handed out (its consumer may stop right after)
            yield snap
    finally:  # a reading stopped early says what it found so far
        said.flush()


def read(path: Path, time: float, **options: Any) -> Snapshot:
    """The snapshot at ``time`` [s], one of :func:`list_times` (see the module docstring for the options)."""
    return next(iter(read_series(path, [time], **options)))
