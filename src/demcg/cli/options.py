"""Options shared by several commands, so that one concept has one name and one meaning everywhere."""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import typer

from ..errors import ParameterError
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


# ------------------------------------------------------------------------------------------ the vocabulary
TIMES_HELP = "Output times: all, latest, T, T1,T2,... or T1:T2 (times in the run's own units, s for SI runs)."
KERNEL_HELP = "Kernel: heaviside (cell binning, or top-hat with --width), gaussian, lucy, linear."
WIDTH_HELP = ("Kernel width: the Gaussian standard deviation, or the Lucy/linear/top-hat radius, in metres or in "
              "mean particle diameters ('1d', '0.5d'); not used by heaviside cell binning.")
CUTOFF_HELP = ("Gaussian cutoff in standard deviations (3 keeps 98.9 % of a 3-D Gaussian's weight; analytic "
               "gradients, as in rheology, want 5).")
MODE_HELP = "Kernel mode: point (values at the cell centres) or cell (cell averages; uniform grids)."
SIGN_HELP = "Stress sign convention: tension (Cauchy, tension-positive) or compression (MercuryCG's)."
CONTACTS_HELP = "Contact attribution: line (branch-vector line integral), contact_point, particles."
QUIET_HELP = "No progress output (errors and warnings are still printed)."
JSON_HELP = "Print the result as one JSON object."


def times_option(default: str) -> Any:
    """``--times/-t``: which output times (``default``: "latest" for one-shot outputs, "all" for averages)."""
    return typer.Option(default, "--times", "-t", help=TIMES_HELP)


def output_option(default: Any, what: str) -> Any:
    """``--output/-o``: what the command writes (``what``, a phrase for the help)."""
    return typer.Option(default, "-o", "--output", help=what)


def kernel_option(default: str = "gaussian") -> Any:
    return typer.Option(default, "--kernel", "-k", help=KERNEL_HELP)


def width_option(default: str | None = None) -> Any:
    return typer.Option(default, "--width", "-w", help=WIDTH_HELP)


def cutoff_option(default: float = 3.0) -> Any:
    return typer.Option(default, "--cutoff", help=CUTOFF_HELP)


def mode_option() -> Any:
    return typer.Option(None, "--mode", help=MODE_HELP)


def sign_option() -> Any:
    return typer.Option("tension", "--sign", help=SIGN_HELP)


def contacts_option() -> Any:
    return typer.Option("line", "--contacts", help=CONTACTS_HELP)


def bins_option(default: int | None, what: str) -> Any:
    """``--bins/-n`` (``what``: the bins' meaning for this command)."""
    return typer.Option(default, "--bins", "-n", help=what)


def quiet_option() -> Any:
    return typer.Option(False, "--quiet", "-q", help=QUIET_HELP)


def json_option() -> Any:
    return typer.Option(False, "--json", help=JSON_HELP)


RECONCILE_HELP = ("OpenFOAM: reconcile the recovered contact forces with the written f and torque: auto "
                  "(default: when they fail the check), on, off.")


def reader_options(path: Path, reconcile: str | None) -> dict[str, Any]:
    """The reader options of ``--reconcile``: passed for OpenFOAM cases, refused for the other formats."""
    if reconcile is None:  # every reader's own default (OpenFOAM: auto); no need to look at the path
        return {}
    from ..readers import detect_format

    if detect_format(path) == "openfoam":
        from ..readers.openfoam.check import check_mode

        return {"reconcile": check_mode(reconcile)}
    if reconcile is not None:
        raise ParameterError("--reconcile applies to OpenFOAM cases only (the other formats write the forces)")
    return {}


def reconcile_option() -> Any:
    """``--reconcile auto|on|off`` (OpenFOAM cases; refused for the other formats by :func:`reader_options`)."""
    return typer.Option(None, "--reconcile", help=RECONCILE_HELP)
