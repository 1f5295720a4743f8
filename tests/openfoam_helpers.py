"""Shared helpers of the OpenFOAM tests: fixture paths, copying, splitting list files."""

from __future__ import annotations

import os
import re
import shutil
import stat
from pathlib import Path

import numpy as np

from shared_data import shared_root as _shared_root

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO / "tests" / "fixtures" / "openfoam"
SILO = FIXTURES / "silo"
COHESION = FIXTURES / "cohesion"
DEMO = REPO / "src" / "demcg" / "data" / "demo_chute"


def shared_root() -> Path | None:
    """``shared/data/openfoam`` where the shared data is present (see shared_data.py), else None."""
    root = _shared_root()
    return root / "data" / "openfoam" if root and (root / "data" / "openfoam").is_dir() else None


def copy_case(src: Path, dst: Path) -> Path:
    """Copy a case and make it writable."""
    shutil.copytree(src, dst)
    for root, dirs, files in os.walk(dst):
        for n in dirs + files:
            p = Path(root) / n
            p.chmod(p.stat().st_mode | stat.S_IWUSR)
    return dst


def split_list_file(src: Path, masks: list[np.ndarray], dsts: list[Path]) -> None:
    """Write the entries of an OpenFOAM list file selected by each mask to the destination files.

    The header and every entry line are copied verbatim (one entry per line, as OpenFOAM writes the
    cloud files); a uniform list ``N{v}`` becomes ``k{v}``.
    """
    text = src.read_text()
    hdr_end = text.index("}", text.index("FoamFile")) + 1
    m = re.match(r"(?:\s|//[^\n]*)*(\d+)(\{[^\n]*\})", text[hdr_end:])
    if m is not None:
        a, b = hdr_end + m.start(1), hdr_end + m.end()
        for mask, dst in zip(masks, dsts, strict=True):
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_text(text[:a] + f"{int(mask.sum())}{m.group(2)}" + text[b:])
        return
    m = re.search(r"^(\d+)\n\(\n", text[hdr_end:], re.M)
    assert m is not None, src
    start = hdr_end + m.start()
    body_start = hdr_end + m.end()
    end = text.rindex("\n)")
    lines = text[body_start:end].split("\n")
    n = int(m.group(1))
    assert len(lines) == n, (src, len(lines), n)
    for mask, dst in zip(masks, dsts, strict=True):
        dst.parent.mkdir(parents=True, exist_ok=True)
        sel = [ln for ln, k in zip(lines, mask, strict=True) if k]
        dst.write_text(text[:start] + f"{len(sel)}\n(\n" + "\n".join(sel) + text[end:])
