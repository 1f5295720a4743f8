"""One status line while numba compiles the engine for this machine (a first run: empty numba cache).

:func:`compile_status` (entered by the ``demcg`` command for every call) listens to numba's
``"numba:compile"`` event (:mod:`numba.core.event`), which fires only when a function is really compiled,
not when it is loaded from numba's cache: on a warm cache nothing is shown. While a compilation runs, a
rich spinner on stderr says so; if another live display (a progress bar) is on the terminal, the text is
printed once above it instead. Nothing is shown unless stderr is a terminal (pipes, files and CI logs
stay clean), whatever the command's ``-q``.

This module does not import numba: if numba is not imported yet when the block starts, the listener is
registered right after numba's own import (a one-shot import hook), so that commands which never compile
pay nothing.
"""

from __future__ import annotations

import contextlib
import importlib.abc
import importlib.machinery
import sys
from collections.abc import Callable, Iterator
from types import ModuleType
from typing import IO, Any

__all__ = ["STATUS_TEXT", "compile_status"]

#: the status line's text
STATUS_TEXT = "compiling demcg for this machine (first run only: later runs start at once)"


class _Announcer:
    """Shows the status while compilations are on the stack (they are serialised by numba's compiler lock)."""

    def __init__(self, stream: IO[str], force_terminal: bool | None) -> None:
        self.stream = stream
        self.force_terminal = force_terminal
        self.depth = 0
        self.live: Any = None
        self.printed = False

    def _console(self) -> Any:
        from rich.console import Console

        return Console(file=self.stream, force_terminal=self.force_terminal)

    def start(self) -> None:
        self.depth += 1
        if self.depth > 1 or self.live is not None:
            return
        try:
            from rich.file_proxy import FileProxy

            if isinstance(sys.stderr, FileProxy):  # a progress bar is live: one static line above it
                if not self.printed:
                    self._console().print(f"[dim]{STATUS_TEXT}[/dim]")
                    self.printed = True
                return
            from rich.live import Live
            from rich.spinner import Spinner

            self.live = Live(Spinner("dots", text=STATUS_TEXT), console=self._console(), transient=True,
                             refresh_per_second=8, redirect_stdout=False, redirect_stderr=False)
            self.live.start()
        except Exception:  # pragma: no cover - a status line must never break a run
            self.live = None

    def end(self) -> None:
        self.depth = max(self.depth - 1, 0)
        if self.depth == 0:
            self.close()

    def close(self) -> None:
        live, self.live = self.live, None
        if live is not None:
            with contextlib.suppress(Exception):
                live.stop()


def _listener(announcer: _Announcer) -> Any:
    """A ``numba.core.event.Listener`` that forwards compile events to ``announcer``."""
    from numba.core import event

    class CompileListener(event.Listener):  # type: ignore[misc]
        def on_start(self, ev: Any) -> None:
            announcer.start()

        def on_end(self, ev: Any) -> None:
            announcer.end()

    return CompileListener()


class _AfterImport(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """A one-shot import hook: runs ``callback`` right after the module ``name`` is executed."""

    def __init__(self, name: str, callback: Callable[[], None]) -> None:
        self.name = name
        self.callback = callback
        self.inner: Any = None

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> importlib.machinery.ModuleSpec | None:
        if fullname != self.name:
            return None
        with contextlib.suppress(ValueError):
            sys.meta_path.remove(self)
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        if spec is None or spec.loader is None:
            return spec
        self.inner = spec.loader
        spec.loader = self
        return spec

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType | None:
        return self.inner.create_module(spec)  # type: ignore[no-any-return]

    def exec_module(self, module: ModuleType) -> None:
        module.__loader__ = self.inner
        self.inner.exec_module(module)
        with contextlib.suppress(Exception):
            self.callback()


@contextlib.contextmanager
def compile_status(stream: IO[str] | None = None, force_terminal: bool | None = None) -> Iterator[None]:
    """Within the block, show :data:`STATUS_TEXT` on ``stream`` (stderr) while numba compiles.

    Only if ``stream`` is a terminal (or ``force_terminal``); otherwise the block runs untouched.
    """
    out = sys.stderr if stream is None else stream
    if not (force_terminal or (hasattr(out, "isatty") and out.isatty())):
        yield
        return
    announcer = _Announcer(out, force_terminal)
    registered: list[Any] = []

    def register() -> None:
        from numba.core import event

        lst = _listener(announcer)
        event.register("numba:compile", lst)
        registered.append(lst)

    hook = None
    if "numba" in sys.modules:
        register()
    else:
        hook = _AfterImport("numba", register)
        sys.meta_path.insert(0, hook)
    try:
        yield
    finally:
        if hook is not None:
            with contextlib.suppress(ValueError):
                sys.meta_path.remove(hook)
        announcer.close()
        if registered:
            from numba.core import event

            for lst in registered:
                with contextlib.suppress(Exception):
                    event.unregister("numba:compile", lst)
