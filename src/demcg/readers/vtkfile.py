"""Reader placeholder: this format is not implemented yet (detect() is always False)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..snapshot import Snapshot


def detect(path: Path) -> bool:
    return False


def list_times(path: Path, **options: Any) -> list[float]:
    raise NotImplementedError


def read_series(path: Path, times: list[float], **options: Any) -> Iterator[Snapshot]:
    raise NotImplementedError
