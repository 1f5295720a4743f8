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


def _geometry(prof: Any) -> dict[str, Any]:
    """What ``demcg profile`` recorded about the run in the CSV: "up" along the axis (+1/-1), the flow axis,
    the top of the fixed base particles and the kernel's reach (0 when absent: older CSVs, cell binning)."""
    up = prof.meta_float("up")
    reach = prof.meta_float("kernel_reach")
    flow = prof.meta.get("flow_axis", "x").strip() or "x"
    return {"up": -1 if up is not None and up < 0 else 1, "flow": flow, "base": prof.meta_float("base_fixed_top"),
            "reach": reach if reach is not None and reach > 0 else 0.0}


def _relabel(rows: list[tuple[str, str, str | None]], prof: Any) -> list[tuple[str, str, str | None]]:
    """The table's unit labels in the CSV's units (``[m]`` -> its length unit, ``[m/s]`` -> its speed unit)."""
    units = prof.units()
    length = units.get(prof.axis)
    if not length or length == "m":
        return rows
    speed = next((v for k, v in units.items() if k.startswith("u_")), f"{length}/T")
    return [(label.replace("[m/s]", f"[{speed}]").replace("[m^-0.5 s^-1]", f"[{length}^0.5/T]")
             .replace("[m]", f"[{length}]"), key, se) for label, key, se in rows]


# --------------------------------------------------------------------------------------- bagnold
@fit_app.command("bagnold")
@writes_outputs
def bagnold_cmd(
    profile: Path = typer.Argument(..., help="Profile CSV (coarse-grained) along the depth direction."),
    h: float | None = typer.Option(None, "--h", help="Flowing height above the base [m] (default: from rho)."),
    base: float | None = typer.Option(None, "--base", help="Base of the flowing layer [m] (default: the top of the "
                                      "run's fixed base particles, else the bed bottom from rho)."),
    wall_zone: float | None = typer.Option(None, "--wall-zone", help="Leave out this layer [m] above the base and "
                                           "below the surface (default: the kernel's reach from the CSV; 0 keeps "
                                           "every bin)."),
    column: str | None = typer.Option(None, "--column", help="Velocity column (default: u_ along the flow axis the "
                                      "profile recorded, else u_x)."),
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
    geo = _geometry(prof)
    y = geo["up"] * prof.coord
    column = column or f"u_{geo['flow']}"
    u = prof.column(column)
    rho = prof.get("rho")
    if h is None and rho is None and not fit_h:
        fit_h = True
    rng = None if (y_min is None and y_max is None) else (y_min or 0.0, math.inf if y_max is None else y_max)
    base_source = None if base is None else "given"
    use: float | str | None = base
    if base is None and geo["base"] is not None:
        use, base_source = geo["up"] * geo["base"], "fixed particles"
    elif base is None and rho is not None:
        use = "flow"  # the top of the creeping layer: the largest shear rate
    if wall_zone is None:
        wall_zone = 0.0 if rng is not None else geo["reach"]
    if wall_zone < 0 or not math.isfinite(wall_zone):
        raise ParameterError(f"--wall-zone must be a non-negative length, got {wall_zone:g}")
    fit = fit_bagnold(y, u, h=h, rho=rho, base=use, fit_h=fit_h, fit_range=rng, column=column,
                      wall_zone=wall_zone, base_source=base_source)
    res: dict[str, Any] = fit.to_dict()
    res["axis"], res["up"] = prof.axis, geo["up"]
    raw_prof = raw_fit = None
    if raw is not None:
        _, raw_prof = _load(raw)
        raw_fit = fit_bagnold(
            geo["up"] * raw_prof.coord, raw_prof.column(column), h=None if fit_h else fit.h, base=fit.base,
            fit_h=fit_h, fit_range=rng, column=column, wall_zone=wall_zone, base_source=fit.base_source,
        )
        res["raw"] = raw_fit.to_dict()
    if not no_plot:
        from ..plots import plot_bagnold

        png = plot or profile.with_name(f"{profile.stem}_bagnold.png")
        units = prof.units()
        zones = [(fit.base, fit.base + fit.wall_zone), (fit.base + fit.h - fit.wall_zone, fit.base + fit.h)]
        plot_bagnold(
            png, y, u, fit, u_se=prof.se(column),
            raw_y=None if raw_prof is None else geo["up"] * raw_prof.coord,
            raw_u=None if raw_prof is None else raw_prof.column(column), raw_fit=raw_fit, column=column,
            axis=prof.axis if geo["up"] > 0 else f"-{prof.axis}", length_unit=units.get(prof.axis, "m"),
            speed_unit=units.get(column, "m/s"), excluded=zones if fit.wall_zone > 0 else [],
        )
        res["plot"] = str(png)
    rows = [("A [m^-0.5 s^-1]", "A", "A_se"), ("h [m]", "h", "h_se"), ("U_min [m/s]", "U_min", "U_min_se"),
            ("base [m]", "base", None), ("base from", "base_source", None), ("h from", "h_source", None),
            ("wall zone left out [m]", "wall_zone", None), ("fitted heights above the base [m]", "fit_range", None),
            ("R^2", "r2", None), ("RMS [m/s]", "rms", None), ("points", "n", None),
            (f"{prof.axis} range [m]", "y_range", None)]
    rows = _relabel(rows, prof)
    _emit(res, as_json, f"Bagnold fit of {column}: {profile.name}", rows)
    if fit.U_min < 0:
        typer.echo(f"warning: U_min = {fit.U_min:.3g} < 0 (backward slip at the base): the profile is not "
                   "Bagnold-shaped above the base (a thin or not yet developed flow, or a base set too low: --base)",
                   err=True)
    if raw_fit is not None and not as_json:
        _emit(res["raw"], False, f"Bagnold fit of the raw binned velocities: {raw.name if raw else ''}", rows)


# --------------------------------------------------------------------------------------- janssen
def _gravity(prof: Any, g: float | None) -> tuple[float, str]:
    """``(|g|, source)``: ``--g``, else the magnitude of the gravity the CSV recorded, else 9.81 m/s^2."""
    if g is not None:
        if not (math.isfinite(g) and g > 0):
            raise ParameterError(f"--g must be a positive acceleration, got {g:g}")
        return g, "given"
    text = prof.meta.get("gravity", "")
    try:
        vec = [float(t) for t in text.strip("[] ").replace(",", " ").split()]
    except ValueError:
        vec = []
    if len(vec) == 3 and math.hypot(*vec) > 0:
        return math.hypot(*vec), "run"
    return 9.81, "default 9.81"


def _floor(y: np.ndarray, rho: np.ndarray | None) -> float:
    """The floor under the bed: its lowest half-bulk-density crossing (the first bin when the bed fills it)."""
    import numpy as np

    from ..analysis.profiles import bed_limits

    if rho is None:
        return float(np.min(y))
    return bed_limits(y, rho)[0]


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
    g: float | None = typer.Option(None, "--g", help="Gravity [m/s^2] (default: |g| of the run the CSV recorded, "
                                   "else 9.81)."),
    rho_b_g: str = typer.Option(
        "auto", "--rho-g", help="rho_b g: auto | measured | hydrostatic | free | a number [Pa/m]."
    ),
    max_depth: float | None = typer.Option(None, "--max-depth", help="Depth range of the hydrostatic fit [m]."),
    fraction: float = typer.Option(0.25, "--fraction", help="...or this fraction of the bed depth."),
    min_depth: float | None = typer.Option(None, "--min-depth", help="Skip this depth below the surface [m] "
                                           "(default: the wall zone)."),
    y_min: float | None = typer.Option(None, "--y-min", help="Ignore bins below this height [m] (default: the floor "
                                       "plus the wall zone)."),
    wall_zone: float | None = typer.Option(None, "--wall-zone", help="The layer [m] above the floor and below the "
                                           "surface where the kernel is cut, left out (default: the kernel's reach "
                                           "from the CSV; 0 keeps every bin)."),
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
    geo = _geometry(prof)
    p = _pressure(prof)
    y = geo["up"] * prof.coord
    g, g_source = _gravity(prof, g)
    zone = geo["reach"] if wall_zone is None else wall_zone
    if zone < 0 or not math.isfinite(zone):
        raise ParameterError(f"--wall-zone must be a non-negative length, got {zone:g}")
    floor = _floor(y, prof.get("rho"))
    if y_min is None and zone > 0:
        y_min = floor + zone
    if min_depth is None:
        min_depth = zone
    mode: str | float = rho_b_g
    if rho_b_g not in ("auto", "measured", "hydrostatic", "free"):
        try:
            mode = float(rho_b_g)
        except ValueError:
            raise ParameterError(f"--rho-g must be auto, measured, hydrostatic, free or a number, got {rho_b_g!r}") from None
    fit = fit_janssen(
        y, p, rho=prof.get("rho"), g=g, width=width, rho_b_g=mode, min_depth=min_depth, y_min=y_min,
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
        "y_range": d["y_range"], "hydrostatic": hyd, "g": g, "g_source": g_source, "floor": floor,
        "wall_zone": zone, "y_min": y_min, "min_depth": min_depth, "axis": prof.axis, "up": geo["up"],
    }
    if not no_plot:
        from ..plots import plot_pressure

        scatter = []
        if full.time_column is not None and len(full.times()) > 1:
            scatter = [(pt.coord, _pressure(pt)) for _, pt in full.per_time()]
        units = units or prof.units().get("p") or "Pa"
        png = plot or profile.with_name(f"{profile.stem}_janssen.png")
        cut = [(floor, y_min)] if y_min is not None and y_min > floor else []
        if min_depth > 0:
            cut.append((fit.y_s - min_depth, fit.y_s))
        plot_pressure(png, y, p, fit, p_se=prof.se("p"), scatter=[(geo["up"] * sy, sp) for sy, sp in scatter],
                      units=units, length_unit=prof.units().get(prof.axis, "m"), excluded=cut)
        res["plot"] = str(png)
    res = _finite_json(res)
    rows = [("rho_b g [Pa/m]", "rho_b_g", "rho_b_g_se"), ("rho_b g from", "rho_b_g_source", None),
            ("surface y_s [m]", "y_s", "y_s_se"), ("lambda [m]", "lambda", "lambda_se"),
            ("mu_w K", "mu_w_K", "mu_w_K_se"), ("R^2 hydrostatic", "r2_hydrostatic", None),
            ("R^2 Janssen", "r2_janssen", None), ("RMS Janssen [Pa]", "rms", None),
            ("depth where the fits part [m]", "depth_part", None),
            ("depth of a part-tol Janssen deficit [m]", "depth_part_janssen", "depth_part_janssen_se"),
            ("g [m/s^2]", "g", None), ("g from", "g_source", None), ("floor [m]", "floor", None),
            ("wall zone left out [m]", "wall_zone", None), (f"{prof.axis} range [m]", "y_range", None),
            ("points", "n", None)]
    rows = _relabel(rows, prof)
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
    tables: list[Path] = typer.Argument(..., help="CSVs with columns I, mu (pairs) or chute profile CSVs; several "
                                        "runs (e.g. chutes at several angles) are fitted together."),
    d: float | None = typer.Option(None, "--d", help="Particle diameter [m] (profile input)."),
    rho_p: float | None = typer.Option(None, "--rho-p", help="Particle density [kg/m^3] (profile input)."),
    column: str | None = typer.Option(None, "--column", help="Flow velocity column (profile input; default: u_ "
                                      "along the flow axis the profile recorded, else u_x)."),
    phi_min: float | None = typer.Option(None, "--phi-min", help="Drop points with phi below this."),
    margin: float | None = typer.Option(
        None, "--margin", help="Drop points closer than this to the bed bottom or surface [m] (default: the "
        "kernel's reach the CSV recorded, where the kernel is cut; 0 keeps them)."
    ),
    fix_i0: float | None = typer.Option(None, "--fix-i0", help="Hold I0 at this value (e.g. 0.279)."),
    fix_mu2: float | None = typer.Option(None, "--fix-mu2", help="Hold mu_2 at this value."),
    mu_s_only: bool = typer.Option(False, "--mu-s-only", help="Fit mu = mu_s alone (a steady chute: mu = tan "
                                   "theta at every depth)."),
    as_json: bool = json_option(),
    plot: Path | None = typer.Option(None, "--plot", help="The plot's PNG (default: <csv stem>_mui.png beside "
                                     "the first CSV)."),
    no_plot: bool = typer.Option(False, "--no-plot", help="Write no plot."),
) -> None:
    """Fit mu(I) = mu_s + (mu_2 - mu_s) / (I0/I + 1), bounded, with the parameters the data leave free listed as
    "unconstrained" (and phi(I) if phi is given)."""
    _check_plot_options(plot, no_plot)
    import numpy as np

    from ..analysis.fits import fit_mui, fit_phi_i

    runs = [_mui_run(t, d, rho_p, column, phi_min, margin) for t in tables]
    I = np.concatenate([r["I"] for r in runs])  # noqa: E741
    mu = np.concatenate([r["mu"] for r in runs])
    keep = np.concatenate([r["keep"] for r in runs])
    fit = fit_mui(I, mu, mask=keep, fix_I0=fix_i0, fix_mu_2=fix_mu2, mu_s_only=mu_s_only)
    res: dict[str, Any] = fit.to_dict()
    res["runs"] = [{"file": str(r["path"]), "points": int(np.count_nonzero(r["keep"] & np.isfinite(r["I"])
                                                                             & np.isfinite(r["mu"]) & (r["I"] > 0))),
                    "margin": r["margin"], "range": r["range"]} for r in runs]
    phi_fit = None
    phi = None
    if all("phi" in r for r in runs):
        phi = np.concatenate([r["phi"] for r in runs])
        phi_fit = fit_phi_i(I, phi, mask=keep)
        res["phi"] = phi_fit.to_dict()
    if not no_plot:
        from ..plots import plot_mui

        png = plot or tables[0].with_name(f"{tables[0].stem}_mui.png")
        plot_mui(png, I[keep], mu[keep], fit, phi=None if phi is None else phi[keep], phi_fit=phi_fit)
        res["plot"] = str(png)
    res = _finite_json(res)
    rows = [("mu_s", "mu_s", "mu_s_se"), ("mu_2", "mu_2", "mu_2_se"), ("I0", "I0", "I0_se"),
            ("not determined by the data", "unconstrained", None), ("held fixed", "fixed", None),
            ("R^2", "r2", None), ("RMS", "rms", None), ("points", "n", None), ("I range", "I_range", None)]
    names = ", ".join(t.name for t in tables)
    _emit(res, as_json, f"mu(I) fit: {names}", rows)
    if fit.unconstrained and not as_json:
        typer.echo(f"note: the data do not determine {', '.join(fit.unconstrained)} (at a bound of the fit, a "
                   "standard error above the value, or no I-dependence beyond noise): do not quote "
                   f"{'them' if len(fit.unconstrained) > 1 else 'it'}; fix them (--fix-i0, --fix-mu2), fit "
                   "--mu-s-only, or fit several runs together", err=True)


def _mui_run(table: Path, d: float | None, rho_p: float | None, column: str | None, phi_min: float | None,
             margin: float | None) -> dict[str, Any]:
    """One CSV's (I, mu[, phi]) points and the mask of those kept: phi >= phi_min, and at least ``margin``
    (default: the kernel's reach the CSV recorded) from the bed's bottom and surface."""
    import numpy as np

    from ..analysis.fits import point_mask
    from ..analysis.profiles import bed_limits

    _, prof = _load(table)
    geo = _geometry(prof)
    pts = _mui_points(prof, d, rho_p, column or f"u_{geo['flow']}")
    mg = geo["reach"] if margin is None else margin
    if not (math.isfinite(mg) and mg >= 0):
        raise ParameterError(f"--margin must be a non-negative length, got {mg:g}")
    if phi_min is not None and "phi" not in pts:
        raise InputError(table, "--phi-min needs a phi column")
    y = geo["up"] * np.asarray(pts["coord"], float)
    rho = prof.get("rho")
    wall_distance = None
    rng: list[float] | None = None
    if mg > 0:
        lo, hi = bed_limits(y, rho) if rho is not None else (float(np.min(y)), float(np.max(y)))
        if geo["base"] is not None:
            lo = max(lo, geo["up"] * geo["base"])
        wall_distance = np.minimum(y - lo, hi - y)
        rng = [lo + mg, hi - mg]
    keep = point_mask(y.size, phi=pts.get("phi"), phi_min=phi_min, wall_distance=wall_distance,
                      min_wall_distance=mg if mg > 0 else None)
    if np.count_nonzero(keep & np.isfinite(pts["I"]) & np.isfinite(pts["mu"]) & (pts["I"] > 0)) == 0:
        raise InputError(table, f"no (I, mu) point left after leaving out {mg:g} at the bed's bottom and surface "
                         "(the kernel's reach; a shallower kernel or --margin 0)" if mg > 0 else
                         "no finite (I, mu) point with I > 0")
    return {**pts, "keep": keep, "path": table, "margin": mg, "range": rng}
