"""Options shared by several commands, so that one concept has one name and one meaning everywhere."""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from typing import Any, TypeVar

import typer

from ..writers.atomic import allow_overwrite

F = TypeVar("F", bound=Callable[..., Any])

OVERWRITE_HELP = ("Replace existing files that demcg did not write (without it they are refused; outputs of an "
                  "earlier demcg run are always replaced).")


def writes_outputs(command: F) -> F:
    """Give a command that writes files the ``--overwrite`` option and run it under :func:`allow_overwrite`."""
    sig = inspect.signature(command, eval_str=True)
    extra = inspect.Parameter("overwrite", inspect.Parameter.KEYWORD_ONLY, annotation=bool,
                              default=typer.Option(False, "--overwrite", help=OVERWRITE_HELP))

    @functools.wraps(command)
    def wrapper(*args: Any, overwrite: bool = False, **kwargs: Any) -> Any:
        with allow_overwrite(overwrite):
            return command(*args, **kwargs)

    wrapper.__signature__ = sig.replace(parameters=[*sig.parameters.values(), extra])  # type: ignore[attr-defined]
    wrapper.__annotations__ = {**getattr(command, "__annotations__", {}), "overwrite": bool}
    return wrapper  # type: ignore[return-value]
