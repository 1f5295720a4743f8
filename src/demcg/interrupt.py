"""Ctrl-C that cannot be lost: a SIGINT handler that also remembers the signal.

Python delivers SIGINT as a ``KeyboardInterrupt`` raised in whatever Python code runs at that moment. When
that code is a finaliser (``__del__``, e.g. llvmlite disposing of a module while numba compiles), the
interpreter prints "Exception ignored in ..." and carries on, so a plain handler can lose the interrupt and
an interrupted run would finish and overwrite its outputs. With :func:`handling_sigint` active the signal is
also recorded: :func:`check` raises ``KeyboardInterrupt`` again at the next safe point (each snapshot of a
series, and just before an atomic write replaces its target), so no output is committed after a Ctrl-C.
A SIGINT that arrives while numba or llvmlite code is on the stack (compiling, or disposing of LLVM
objects) is only recorded, not raised there: an exception in the middle of LLVM's bookkeeping can crash the
process later (a segmentation fault seen in a test); the next :func:`check` raises it.
Inside the block, an interrupt that a finaliser swallows is not printed either (no "Exception ignored ...
Traceback" on the terminal): the unraisable-exception hook drops ``KeyboardInterrupt`` and passes every
other exception on. Without the handler installed (library use) :func:`check` does nothing.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from types import FrameType
from typing import Any

__all__ = ["check", "handling_sigint", "pending"]

_pending = threading.Event()


#: packages in which an asynchronous KeyboardInterrupt is not raised (numba compiling, llvmlite disposing of
#: LLVM objects): interrupting them half-way can leave LLVM in a state that crashes the process later
_DEFER_IN = frozenset({"numba", "llvmlite"})


def _in_deferred_code(frame: FrameType | None) -> bool:
    while frame is not None:
        if str(frame.f_globals.get("__name__", "")).partition(".")[0] in _DEFER_IN:
            return True
        frame = frame.f_back
    return False


def _handler(signum: int, frame: FrameType | None) -> None:
    _pending.set()
    if _in_deferred_code(frame):
        return  # numba/llvmlite on the stack: raised by the next check() instead
    raise KeyboardInterrupt


def pending() -> bool:
    """True once SIGINT arrived while :func:`handling_sigint` was active."""
    return _pending.is_set()


def check() -> None:
    """Raise ``KeyboardInterrupt`` if a SIGINT arrived (even one a finaliser swallowed)."""
    if _pending.is_set():
        raise KeyboardInterrupt


def _quiet_unraisable(previous: Callable[[Any], object]) -> Callable[[Any], None]:
    """An unraisable-exception hook that records a swallowed ``KeyboardInterrupt`` instead of printing it."""

    def hook(unraisable: Any) -> None:
        if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
            _pending.set()
            return
        previous(unraisable)

    return hook


@contextlib.contextmanager
def handling_sigint() -> Iterator[None]:
    """Install the recording SIGINT handler for the block (main thread only; elsewhere a no-op). The record
    lasts as long as the block: read :func:`pending` inside it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _pending.clear()
    previous = signal.signal(signal.SIGINT, _handler)
    hook = sys.unraisablehook
    sys.unraisablehook = _quiet_unraisable(hook)
    try:
        yield
    finally:
        sys.unraisablehook = hook
        signal.signal(signal.SIGINT, previous)
        _pending.clear()  # later library calls in this process are not interrupted by this block's Ctrl-C
