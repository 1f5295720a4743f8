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
  ``fix wall/gran ... contacts`` columns ``f_ID[1..8]`` in the particle dump.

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
    Contact / wall ``dump local`` file(s): a path, a glob or a list; ``False`` to ignore them. Default:
    found by name in the particle dump's folder (same time step number).
fixed_types: iterable of int
    Atom types marked ``particles.fixed`` (e.g. ``[2]`` for a frozen base).
columns, contact_columns, wall_columns: dict
    Map our names to the file's column names (see ``PARTICLE_NAMES``, ``PAIR_NAMES``, ``WALL_NAMES``).
input: path
    Log file or input script to read compute definitions, dt and gravity from.
gravity: 3 floats
    Overrides the gravity found in the log/input [m/s^2].
density: float
    Material density [kg/m^3] when the dump has neither mass nor density.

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
from .build import build
from .columns import PAIR_NAMES, PARTICLE_NAMES, WALL_NAMES
from .dump import DumpBlock, read_blocks
from .local import LocalIndex
from .series import nearest, particle_files, scan

__all__ = ["guess_can_open", "detect", "list_times", "read", "read_series", "read_blocks", "DumpBlock",
           "PARTICLE_NAMES", "PAIR_NAMES", "WALL_NAMES"]


def guess_can_open(path: Path) -> bool:
    """True for a LAMMPS/LIGGGHTS particle dump, a glob of them, or a folder (or its ``post/``) holding them."""
    try:
        particle_files(Path(path))
    except InputError:
        return False
    return True


#: the former name of :func:`guess_can_open`
detect = guess_can_open


def list_times(path: Path, **options: Any) -> list[float]:
    """Snapshot times [s] (time step x dt; the bare step number when dt is unknown)."""
    return scan(Path(path), options).times


def read_series(path: Path, times: Sequence[float], **options: Any) -> Iterator[Snapshot]:
    """Yield one :class:`Snapshot` per requested time (see the module docstring for the options)."""
    ser = scan(Path(path), options)
    cache: LocalIndex | None = None
    for t in times:
        k = nearest(ser.times, t, Path(path))
        e = ser.entries[k]
        block = next(b for i, b in enumerate(read_blocks(e.file, want={e.timestep})) if i == e.ordinal)
        if cache is None:
            cache = LocalIndex(e.file, options, ser.script)
        yield build(block, ser, cache, options, ser.times[k])


def read(path: Path, time: float, **options: Any) -> Snapshot:
    """The snapshot at ``time`` [s], one of :func:`list_times` (see the module docstring for the options)."""
    return next(iter(read_series(path, [time], **options)))
