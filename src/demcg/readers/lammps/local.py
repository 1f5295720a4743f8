"""The contact files of a run (pair and wall contacts) and their blocks by time step.

Given with the ``contacts=`` / ``walls=`` options (a path, a glob or a list), else found in the particle
dump's folder: ``dump local`` files told apart by their computes (:func:`~demcg.readers.lammps.columns.classify`),
and per-atom wall dumps (a ``dump custom`` of ``id f_ID[1..8]`` of ``fix wall/gran ... contacts``, no positions:
:func:`~demcg.readers.lammps.dump.is_wall_dump`) when they form one series of names. Files are indexed lazily:
the one named after the wanted step first, the others only when it is not there.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

from ...errors import InputError
from ..script import Script
from .columns import classify
from .dump import DumpBlock, first_header, is_dump, is_wall_dump, read_blocks
from .series import expand, name_pattern, sort_key, step_from_name

__all__ = ["LocalIndex"]


class LocalIndex:
    """Finds the pair and wall ``dump local`` blocks of a time step."""

    def __init__(self, particle_file: Path, opts: dict[str, Any], script: Script) -> None:
        self.script = script
        self.opts = opts
        self.files: dict[str, list[Path]] = {"pair": [], "wall": []}
        self.index: dict[str, dict[int, tuple[Path, int]]] = {"pair": {}, "wall": {}}
        self.scanned: set[Path] = set()
        self.unread: list[Path] = []  # dump local files found but not understood
        for kind, key in (("pair", "contacts"), ("wall", "walls")):
            spec = opts.get(key)
            if spec is False:
                continue
            if spec is not None:
                files = expand(spec)
                for f in files:
                    if not f.is_file():
                        raise InputError(f, f"{key} file not found")
                self.files[kind] = files
        auto = [k for k, key in (("pair", "contacts"), ("wall", "walls")) if opts.get(key) is None]
        if auto:
            self._find_files(particle_file, auto)

    def _find_files(self, particle_file: Path, auto: list[str]) -> None:
        """The ``dump local`` files (and per-atom wall dumps) next to the particle dump, sorted into the ``auto``
        kinds."""
        per_atom: dict[str, list[Path]] = {}
        for f in sorted(particle_file.parent.iterdir(), key=sort_key):
            if f == particle_file:
                continue
            if "wall" in auto and is_wall_dump(f):
                per_atom.setdefault(name_pattern(f), []).append(f)
                continue
            if is_dump(f) != "ENTRIES":
                continue
            b = first_header(f)
            if b is None:
                continue
            lkind = classify(b, self.script)
            if lkind is not None and lkind in auto:
                self.files[lkind].append(f)
            elif lkind is None:
                self.unread.append(f)
        if len(per_atom) == 1 and not self.files["wall"]:
            self.files["wall"] = next(iter(per_atom.values()))
        elif per_atom:  # ambiguous: several series, or beside wall dump local files
            names = sorted(per_atom) + (["a wall dump local"] if self.files["wall"] else [])
            warnings.warn(f"{particle_file.parent}: per-atom wall dumps ignored: several wall files ("
                          f"{', '.join(names)}) could hold this run's walls; give walls=", stacklevel=4)
        if self.unread:  # never ignored without a word
            f = self.unread[0]
            more = f" (and {len(self.unread) - 1} more)" if len(self.unread) > 1 else ""
            why = ("the log/input defines none of its computes" if self.script.files else
                   "no log or input script next to the dumps or one folder up defines its computes")
            warnings.warn(f"{f}{more}: dump local file ignored: its c_ID[k] columns cannot be told apart ({why}); "
                          "put the log or input next to the dumps or one folder up, or give input= or contact_columns=", stacklevel=4)

    def find(self, kind: str, step: int) -> DumpBlock | None:
        """The parsed block of ``kind`` (``"pair"`` or ``"wall"``) at time step ``step``, None if absent."""
        idx = self.index[kind]
        got: DumpBlock | None = None
        if step not in idx:
            files = self.files[kind]
            byname = [f for f in files if step_from_name(f) == step]
            for f in byname + [f for f in files if f not in byname]:
                if f in self.scanned:
                    continue
                self.scanned.add(f)
                for k, b in enumerate(read_blocks(f, want={step})):  # indexed, and the wanted block parsed, at once
                    if b.kind != "ENTRIES" and not (kind == "wall" and is_wall_dump(f)):
                        raise InputError(f, "not a dump local file (no 'ITEM: ENTRIES' header)" if kind == "pair" else
                                         "neither a dump local file (ITEM: ENTRIES) nor a per-atom wall dump "
                                         "(ITEM: ATOMS id f_ID[1..8] of a fix wall/gran ... contacts)", b.line - 1)
                    if idx.setdefault(b.timestep, (f, k)) == (f, k) and b.timestep == step:
                        got = b
                if step in idx:
                    break
        if step not in idx:
            return None
        if got is not None:
            return got
        f, k = idx[step]
        return next(b for i, b in enumerate(read_blocks(f, want={step})) if i == k)
