"""Ctrl-C that cannot be lost: a SIGINT handler that also remembers the signal.

Python delivers SIGINT as a ``KeyboardInterrupt`` raised in whatever Python code runs at that moment. When
that code is a finaliser (``__del__``, e.g. llvmlite disposing of a module while numba compiles), the
interpreter prints "Exception ignored in ..." and carries on, so a plain handler can lose the interrupt and
an interrupted run would finish and overwrite its outputs. With :func:`handling_sigint` active the signal is
also recorded: :func:`check` raises ``KeyboardInterrupt`` again at the next safe point (each snapshot of a
series, and just before an atomic write replaces its target), so no output is committed after a Ctrl-C.
Without the handler installed (library use) :func:`check` does nothing.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

__all__ = ["check", "handling_sigint", "pending"]

_pending = threading.Event()


def _handler(signum: int, frame: FrameType | None) -> None:
    _pending.set()
    raise KeyboardInterrupt


def pending() -> bool:
    """True once SIGINT arrived while :func:`handling_sigint` was active."""
    return _pending.is_set()


def check() -> None:
    """Raise ``KeyboardInterrupt`` if a SIGINT arrived (even one a finaliser swallowed)."""
    if _pending.is_set():
        raise KeyboardInterrupt


@contextlib.contextmanager
def handling_sigint() -> Iterator[None]:
    """Install the recording SIGINT handler for the block (main thread only; elsewhere a no-op). The record
    lasts as long as the block: read :func:`pending` inside it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _pending.clear()
    previous = signal.signal(signal.SIGINT, _handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        _pending.clear()  # later library calls in this process are not interrupted by this block's Ctrl-C
