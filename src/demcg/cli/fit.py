"""CLI commands: ``demcg fit bagnold | janssen | mui`` on profile CSV files.

Each prints a table (or one JSON object with ``--json``) and writes a PNG beside the CSV unless
``--no-plot``. The physics lives in :mod:`demcg.analysis.fits`; this module only parses options.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from ..errors import InputError, ParameterError
from .options import json_option, writes_outputs

if TYPE_CHECKING:
    import numpy as np

fit_app = typer.Typer(
    name="fit",
    help="Fit validation laws to profiles: Bagnold (chute), hydrostatic/Janssen (silo), mu(I).",
    no_args_is_help=True,
    add_completion=False,
)


def register(app: typer.Typer) -> None:
    """Add the ``fit`` sub-app to the app."""
    app.add_typer(fit_app, name="fit")


# ---------------------------------------------------------------------------------------- output
def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return "nan" if not math.isfinite(v) else f"{v:.6g}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_fmt(t) for t in v) + "]"
    return str(v)


def _emit(result: dict[str, Any], as_json: bool, title: str, rows: list[tuple[str, str, str | None]]) -> None:
    """Print ``result`` as JSON, or ``rows`` (label, key, se-key) as a rich table."""
    if as_json:
        typer.echo(json.dumps(result, indent=2, allow_nan=False))
        return
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=escape(title))
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_column("std. error", justify="right")
    for label, key, se_key in rows:
        if key not in result:
            continue
        table.add_row(escape(label), escape(_fmt(result[key])), escape(_fmt(result.get(se_key))) if se_key else "")
    Console().print(table)
    if result.get("plot"):
        Console().print(escape(f"plot: {result['plot']}"))


def _load(path: Path) -> Any:
    from ..analysis.profiles import read_profile

    prof = read_profile(path)
    return prof, prof.mean_over_times()


def _finite_json(d: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, float) and not math.isfinite(v):
            out[k] = None
        elif isinstance(v, dict):
            out[k] = _finite_json(v)
        else:
            out[k] = v
    return out


def _check_plot_options(plot: Path | None, no_plot: bool) -> None:
    if plot is not None and no_plot:
        raise ParameterError("--plot PNG and --no-plot contradict each other: give one")


# --------------------------------------------------------------------------------------- bagnold
@fit_app.command("bagnold")
@writes_outputs
def bagnold_cmd(
    profile: Path = typer.Argument(..., help="Profile CSV (coarse-grained) along the depth direction."),
    h: float | None = typer.Option(None, "--h", help="Flowing height above the base [m] (default: from rho)."),
    base: float | None = typer.Option(None, "--base", help="Base of the flowing layer [m] (default: bed bottom)."),
    column: str = typer.Option("u_x", "--column", help="Velocity column."),
    raw: Path | None = typer.Option(None, "--raw", help="CSV of raw particle velocities binned by depth (y, u_x)."),
    fit_h: bool = typer.Option(False, "--fit-h", help="Fit h as a free parameter too."),
    y_min: float | None = typer.Option(None, "--from", help="Fit only heights above the base >= this [m]."),
    y_max: float | None = typer.Option(None, "--to", help="Fit only heights above the base <= this [m]."),
    as_json: bool = json_option(),
    plot: Path | None = typer.Option(None, "--plot", help="The plot's PNG (default: <csv stem>_bagnold.png beside "
                                     "the CSV)."),
    no_plot: bool = typer.Option(False, "--no-plot", help="Write no plot."),
) -> None:
    """Fit u(y) = A (h^1.5 - (h - y)^1.5) + U_min, y measured from the base (paper Fig. 3b)."""
    _check_plot_options(plot, no_plot)
    from ..analysis.fits import fit_bagnold

    _, prof = _load(profile)
    u = prof.column(column)
    rho = prof.get("rho")
    if h is None and rho is None and not fit_h:
        fit_h = True
    rng = None if (y_min is None and y_max is None) else (y_min or 0.0, math.inf if y_max is None else y_max)
    fit = fit_bagnold(prof.coord, u, h=h, rho=rho, base=base, fit_h=fit_h, fit_range=rng, column=column)
    res: dict[str, Any] = fit.to_dict()
    raw_prof = raw_fit = None
    if raw is not None:
        _, raw_prof = _load(raw)
        raw_fit = fit_bagnold(
            raw_prof.coord, raw_prof.column(column), h=None if fit_h else fit.h, base=fit.base,
            fit_h=fit_h, fit_range=rng, column=column,
        )
        res["raw"] = raw_fit.to_dict()
    if not no_plot:
        from ..plots import plot_bagnold

        png = plot or profile.with_name(f"{profile.stem}_bagnold.png")
        plot_bagnold(
            png, prof.coord, u, fit, u_se=prof.se(column),
            raw_y=None if raw_prof is None else raw_prof.coord,
            raw_u=None if raw_prof is None else raw_prof.column(column), raw_fit=raw_fit, column=column,
        )
        res["plot"] = str(png)
    rows = [("A [m^-0.5 s^-1]", "A", "A_se"), ("h [m]", "h", "h_se"), ("U_min [m/s]", "U_min", "U_min_se"),
            ("base [m]", "base", None), ("h from", "h_source", None), ("R^2", "r2", None),
            ("RMS [m/s]", "rms", None), ("points", "n", None), ("y range [m]", "y_range", None)]
    _emit(res, as_json, f"Bagnold fit of {column}: {profile.name}", rows)
    if raw_fit is not None and not as_json:
        _emit(res["raw"], False, f"Bagnold fit of the raw binned velocities: {raw.name if raw else ''}", rows)


# --------------------------------------------------------------------------------------- janssen
def _pressure(prof: Any) -> np.ndarray:
    import numpy as np
    p = prof.get("p")
    if p is not None:
        return np.asarray(p, float)
    dim = prof.dim or 3
    comps = ["sigma_xx", "sigma_yy"] + (["sigma_zz"] if dim == 3 else [])
    if all(c in prof for c in comps):
        sign = 1.0 if "compression" in prof.meta.get("sign", "").lower() else -1.0
        return np.asarray(sign * sum(prof.column(c) for c in comps) / dim, float)
    return np.asarray(prof.column("p"), float)  # raises the missing-column error


@fit_app.command("janssen")
@writes_outputs
def janssen_cmd(
    profile: Path = typer.Argument(..., help="Profile CSV along the vertical (y up) with p (and rho)."),
    width: float | None = typer.Option(None, "--silo-width", help="Silo width W [m] (reports mu_w K = W / 2 "
                                       "lambda)."),
    g: float = typer.Option(9.81, "--g", help="Gravity [m/s^2]."),
    rho_b_g: str = typer.Option(
        "auto", "--rho-g", help="rho_b g: auto | measured | hydrostatic | free | a number [Pa/m]."
    ),
    max_depth: float | None = typer.Option(None, "--max-depth", help="Depth range of the hydrostatic fit [m]."),
    fraction: float = typer.Option(0.25, "--fraction", help="...or this fraction of the bed depth."),
    min_depth: float = typer.Option(0.0, "--min-depth", help="Skip this depth below the surface [m]."),
    y_min: float | None = typer.Option(None, "--y-min", help="Ignore bins below this height [m]."),
    part_tol: float = typer.Option(0.05, "--part-tol", help="Relative gap that defines depth_part."),
    units: str | None = typer.Option(None, "--units", help="Pressure units on the plot (default: the CSV's units line, else Pa)."),
    as_json: bool = json_option(),
    plot: Path | None = typer.Option(None, "--plot", help="The plot's PNG (default: <csv stem>_janssen.png beside "
                                     "the CSV)."),
    no_plot: bool = typer.Option(False, "--no-plot", help="Write no plot."),
) -> None:
    """Fit the hydrostatic law (upper part) and Janssen's law (whole depth) to p(y) (paper Fig. 4b)."""
    _check_plot_options(plot, no_plot)
    from ..analysis.fits import fit_janssen

    full, prof = _load(profile)
    p = _pressure(prof)
    mode: str | float = rho_b_g
    if rho_b_g not in ("auto", "measured", "hydrostatic", "free"):
        try:
            mode = float(rho_b_g)
        except ValueError:
            raise ParameterError(f"--rho-g must be auto, measured, hydrostatic, free or a number, got {rho_b_g!r}") from None
    fit = fit_janssen(
        prof.coord, p, rho=prof.get("rho"), g=g, width=width, rho_b_g=mode, min_depth=min_depth, y_min=y_min,
        part_tol=part_tol, max_depth=max_depth, fraction=fraction,
    )
    d = fit.to_dict()
    hyd = d.pop("hydrostatic")
    res: dict[str, Any] = {
        "rho_b_g": d["rho_b_g"], "rho_b_g_se": d["rho_b_g_se"], "rho_b_g_source": d["rho_b_g_source"],
        "rho_b": fit.rho_b_g / g, "y_s": d["y_s"], "y_s_se": d["y_s_se"], "lambda": d["lambda"],
        "lambda_se": d["lambda_se"], "width": d["width"], "mu_w_K": d["mu_w_K"], "mu_w_K_se": d["mu_w_K_se"],
        "r2_hydrostatic": d["r2_hydrostatic"], "r2_janssen": d["r2_janssen"], "depth_part": d["depth_part"],
        "depth_part_janssen": d["depth_part_janssen"], "depth_part_janssen_se": d["depth_part_janssen_se"], "r2": d["r2"], "rms": d["rms"], "n": d["n"],
        "y_range": d["y_range"], "hydrostatic": hyd,
    }
    if not no_plot:
        from ..plots import plot_pressure

        scatter = []
        if full.time_column is not None and len(full.times()) > 1:
            scatter = [(pt.coord, _pressure(pt)) for _, pt in full.per_time()]
        units = units or prof.units().get("p") or "Pa"
        png = plot or profile.with_name(f"{profile.stem}_janssen.png")
        plot_pressure(png, prof.coord, p, fit, p_se=prof.se("p"), scatter=scatter, units=units)
        res["plot"] = str(png)
    res = _finite_json(res)
    rows = [("rho_b g [Pa/m]", "rho_b_g", "rho_b_g_se"), ("rho_b g from", "rho_b_g_source", None),
            ("surface y_s [m]", "y_s", "y_s_se"), ("lambda [m]", "lambda", "lambda_se"),
            ("mu_w K", "mu_w_K", "mu_w_K_se"), ("R^2 hydrostatic", "r2_hydrostatic", None),
            ("R^2 Janssen", "r2_janssen", None), ("RMS Janssen [Pa]", "rms", None),
            ("depth where the fits part [m]", "depth_part", None),
            ("depth of a part-tol Janssen deficit [m]", "depth_part_janssen", "depth_part_janssen_se"), ("points", "n", None)]
    _emit(res, as_json, f"Hydrostatic and Janssen fits: {profile.name}", rows)


# ------------------------------------------------------------------------------------------- mui
def _mui_points(prof: Any, d: float | None, rho_p: float | None, column: str) -> dict[str, np.ndarray]:
    """(I, mu[, phi], coordinate) from a pairs CSV or from a chute profile.

    From a profile: ``gamma_dot = d u / d axis`` (finite differences), ``I = |gamma_dot| d / sqrt(p / rho_p)``,
    ``mu = |sigma_{flow,axis}| / p`` (``tau / p`` if that shear component is absent); bins with p <= 0 drop.
    """
    import numpy as np
    if "I" in prof and "mu" in prof:
        out = {"I": prof.column("I"), "mu": prof.column("mu"), "coord": prof.coord}
        if "phi" in prof:
            out["phi"] = prof.column("phi")
        return out
    d = d if d is not None else prof.meta_float("d")
    rho_p = rho_p if rho_p is not None else prof.meta_float("rho_p")
    if d is None or rho_p is None:
        raise ParameterError(
            f"{prof.path}: no I and mu columns; computing them from the profile needs --d and --rho-p"
        )
    if not (d > 0 and rho_p > 0):
        raise ParameterError("--d and --rho-p must be positive")
    y = prof.coord
    u = prof.column(column)
    comp = column.split("_")[-1]
    a, b = sorted((comp, prof.axis))
    shear_name = f"sigma_{a}{b}"
    shear = prof.column(shear_name if shear_name in prof or "tau" not in prof else "tau")
    p = np.asarray(prof.column("p"), float)
    gamma = np.gradient(u, y)
    with np.errstate(divide="ignore", invalid="ignore"):
        I = np.abs(gamma) * d / np.sqrt(p / rho_p)  # noqa: E741
        mu = np.abs(shear) / p
    ok = p > 0
    I = np.where(ok, I, np.nan)  # noqa: E741
    mu = np.where(ok, mu, np.nan)
    out = {"I": I, "mu": mu, "coord": y}
    if "phi" in prof:
        out["phi"] = prof.column("phi")
    return out


@fit_app.command("mui")
@writes_outputs
def mui_cmd(
    table: Path = typer.Argument(..., help="CSV with columns I, mu (pairs) or a chute profile CSV."),
    d: float | None = typer.Option(None, "--d", help="Particle diameter [m] (profile input)."),
    rho_p: float | None = typer.Option(None, "--rho-p", help="Particle density [kg/m^3] (profile input)."),
    column: str = typer.Option("u_x", "--column", help="Flow velocity column (profile input)."),
    phi_min: float | None = typer.Option(None, "--phi-min", help="Drop points with phi below this."),
    margin: float | None = typer.Option(
        None, "--margin", help="Drop points closer than this to the bed bottom or surface [m]."
    ),
    as_json: bool = json_option(),
    plot: Path | None = typer.Option(None, "--plot", help="The plot's PNG (default: <csv stem>_mui.png beside "
                                     "the CSV)."),
    no_plot: bool = typer.Option(False, "--no-plot", help="Write no plot."),
) -> None:
    """Fit mu(I) = mu_s + (mu_2 - mu_s) / (I0/I + 1) (and phi(I) if phi is given)."""
    _check_plot_options(plot, no_plot)
    import numpy as np

    from ..analysis.fits import fit_mui, fit_phi_i
    from ..analysis.profiles import bed_limits

    _, prof = _load(table)
    pts = _mui_points(prof, d, rho_p, column)
    wall_distance = None
    if margin is not None:
        y = pts["coord"]
        rho = prof.get("rho")
        lo, hi = bed_limits(y, rho) if rho is not None else (float(np.min(y)), float(np.max(y)))
        wall_distance = np.minimum(y - lo, hi - y)
    excl: dict[str, Any] = dict(
        phi=pts.get("phi"), phi_min=phi_min, wall_distance=wall_distance, min_wall_distance=margin
    )
    if phi_min is not None and "phi" not in pts:
        raise InputError(table, "--phi-min needs a phi column")
    fit = fit_mui(pts["I"], pts["mu"], **excl)
    res: dict[str, Any] = fit.to_dict()
    phi_fit = None
    if "phi" in pts:
        phi_fit = fit_phi_i(pts["I"], pts["phi"], **{k: v for k, v in excl.items() if k != "phi"})
        res["phi"] = phi_fit.to_dict()
    if not no_plot:
        from ..analysis.fits import point_mask
        from ..plots import plot_mui

        keep = point_mask(pts["I"].size, **excl)
        png = plot or table.with_name(f"{table.stem}_mui.png")
        plot_mui(png, pts["I"][keep], pts["mu"][keep], fit,
                 phi=None if phi_fit is None else pts["phi"][keep], phi_fit=phi_fit)
        res["plot"] = str(png)
    rows = [("mu_s", "mu_s", "mu_s_se"), ("mu_2", "mu_2", "mu_2_se"), ("I0", "I0", "I0_se"),
            ("R^2", "r2", None), ("RMS", "rms", None), ("points", "n", None), ("I range", "I_range", None)]
    _emit(res, as_json, f"mu(I) fit: {table.name}", rows)
