"""``demcg demo``: the whole chain on the bundled demo chute (real OpenFOAM output)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from .options import json_option, output_option, quiet_option, writes_outputs


def register(app: typer.Typer) -> None:
    """Add the ``demo`` command."""
    app.command("demo")(writes_outputs(demo_cmd))


def demo_cmd(
    outdir: Path = output_option(Path("demcg-demo"), "Output folder (created)."),
    case: Path | None = typer.Option(None, "--case", help="Another OpenFOAM chute case (default: bundled)."),
    plots: bool = typer.Option(True, "--plots/--no-plots", help="Write the PNG figures."),
    as_json: bool = json_option(),
    quiet: bool = quiet_option(),
) -> None:
    """Read the bundled OpenFOAM chute, coarse-grain it, fit Bagnold's profile, write VTK, CSV and plots."""
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from ..demo import run_demo

    res = run_demo(outdir, case=case, progress=not (quiet or as_json), plots=plots)
    if as_json:
        typer.echo(json.dumps(res.summary(), default=str))
        return
    con = Console()
    con.print(f"[bold]demcg demo[/bold]: times {', '.join(f'{t:g}' for t in res.times)} s -> {res.outdir}/")
    for p in res.files:
        con.print(f"  wrote {p}", highlight=False)
    tab = Table(title="Bagnold fit u(y) = A (h^1.5 - (h - y)^1.5) + U_min  (y above the base)")
    for col in ("", "A [m^-0.5 s^-1]", "h [m]", "U_min [m/s]", "R^2", "RMS [m/s]"):
        tab.add_column(escape(col), justify="right")
    for name, fit in (("coarse-grained", res.fit), ("raw particles", res.raw_fit)):
        if fit is None:
            continue
        tab.add_row(name, f"{fit.A:.3f} ± {fit.A_se:.2g}", f"{fit.h:.4f}", f"{fit.U_min:.4f}",
                    f"{fit.r2:.4f}", f"{fit.rms:.4f}")
    con.print(tab)
