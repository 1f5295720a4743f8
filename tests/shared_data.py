"""Where the real reference data of ../shared is, for the tests marked ``shared`` (None where it is absent)."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def shared_root() -> Path | None:
    """``../shared`` beside the repository (as CI lays it), else ``/work/shared``; None if neither exists."""
    for cand in (REPO.parent / "shared", Path("/work/shared")):
        if (cand / "data").is_dir():
            return cand
    return None
