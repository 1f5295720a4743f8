"""Exceptions raised by demcg.

Every error a user can cause (bad files, bad options) is a :class:`DemcgError`; the CLI prints its
message on one line and exits non-zero, without a traceback (``--debug`` shows it).
"""

from __future__ import annotations

from pathlib import Path


class DemcgError(Exception):
    """Base class of the errors that users cause; the message is one line."""


class InputError(DemcgError):
    """A file cannot be read: it is missing, malformed or inconsistent.

    Parameters
    ----------
    path:
        The offending file (or directory).
    reason:
        What is wrong, as a short phrase.
    line:
        1-based line number (or entry index) where it applies.
    """

    def __init__(self, path: str | Path, reason: str, line: int | None = None) -> None:
        self.path = Path(path)
        self.reason = reason
        self.line = line
        where = f"{self.path}" + (f":{line}" if line is not None else "")
        super().__init__(f"{where}: {reason}")


class ParameterError(DemcgError, ValueError):
    """An option or argument has an invalid value (non-positive width, empty grid, ...)."""


class OutputError(DemcgError):
    """An output cannot be written: its folder is a file or not writable, the disk is full, or the target is
    a file demcg did not write (which it never replaces without ``--overwrite`` / ``overwrite=True``).

    Parameters
    ----------
    path:
        The output that could not be written.
    reason:
        What is wrong, as a short phrase (what was left as it was is part of it).
    """

    def __init__(self, path: str | Path, reason: str) -> None:
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")
