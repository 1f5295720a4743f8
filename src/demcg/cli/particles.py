"""``demcg particle-profile``: raw particle velocities averaged in slabs (no kernel), as CSV."""

from __future__ import annotations

from pathlib import Path

import typer

from ..errors import ParameterError
from .options import bins_option, output_option, quiet_option, times_option, writes_outputs

AXES = {"x": 0, "y": 1, "z": 2}


def register(app: typer.Typer) -> None:
    """Add the ``particle-profile`` command."""
    app.command("particle-profile")(writes_outputs(particle_profile_cmd))


def particle_profile_cmd(
    case: Path = typer.Argument(..., help="Case directory or dump file."),
    axis: str = typer.Option("y", "--axis", help="Slab normal: x, y or z."),
    bins: int = bins_option(100, "Number of slabs."),
    lo_hi: tuple[float, float] | None = typer.Option(None, "--range", help="LO HI of the slabs [m] (default: domain)."),
    times: str = times_option("all"),
    out: Path = output_option(Path("particles_profile.csv"), "CSV to write."),
    quiet: bool = quiet_option(),
) -> None:
    """Particle velocities averaged in slabs along AXIS, pooled over the times (the paper's DEM curve)."""
    from .. import readers
    from ..analysis.binning import binned_particle_mean
    from ..writers.csv import write_table

    if axis not in AXES:
        raise ParameterError(f"--axis must be x, y or z, got {axis!r}")
    k = AXES[axis]
    sel = readers.select_times(readers.list_times(case), times, case)
    if lo_hi is None:
        first = readers.read(case, time=sel[0])
        lo, hi = float(first.lower[k]), float(first.upper[k])
    else:
        lo, hi = lo_hi
    c, v, n = binned_particle_mean(readers.read_series(case, sel), lo, hi, bins, axis=k)
    path = write_table(out, [(axis, c, "m"), ("u_x", v[:, 0], "m/s"), ("u_y", v[:, 1], "m/s"),
                             ("u_z", v[:, 2], "m/s"), ("n", n, "1")],
                       {"source": str(case), "axis": axis, "times": ",".join(f"{t:g}" for t in sel),
                        "what": "particle velocities averaged in slabs (no kernel), pooled over the times"})
    if not quiet:
        typer.echo(f"wrote {path} ({bins} slab{'' if bins == 1 else 's'}, {len(sel)} time{'' if len(sel) == 1 else 's'})")
