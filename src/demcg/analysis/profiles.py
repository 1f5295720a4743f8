"""Reading 1-D profile CSV files and locating the granular bed in them.

A profile CSV (written by ``demcg profile``) looks like::

    # axis: y
    # sign: tension-positive (Cauchy)
    # dim: 2
    y,rho,phi,u_x,u_y,u_z,sigma_xx,sigma_xy,...,p,tau,T,p_se,...
    0.0025,1480.2,0.59,...

Leading ``# key: value`` lines are metadata; the first other line is the header; then one row per bin.
The first column is the coordinate (named after the axis, metres); the other columns are fields in SI
units. Time-averaged profiles add ``<col>_se`` standard-error columns. Unknown columns are kept. A
column named ``t`` or ``time`` marks a long-format file with one profile per time (see
:meth:`Profile.times`).

Bed location rule (:func:`bed_limits`)
--------------------------------------
The bulk density ``rho_bulk`` is the median of ``rho`` over the bins where ``rho >= 0.5 max(rho)``.
The bed surface is the **highest** coordinate where ``rho`` crosses ``fraction * rho_bulk``
(default ``fraction = 0.5``), found by linear interpolation between the two bins that bracket the
crossing; the bed bottom is the lowest such crossing (or the first bin when the bed fills it). With a
symmetric coarse-graining kernel a sharp free surface of a uniform bed is smoothed symmetrically,
so the half-bulk crossing sits at the surface itself.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError, ParameterError

FloatArray = NDArray[np.float64]

__all__ = [
    "Profile",
    "read_profile",
    "bulk_value",
    "bed_limits",
    "surface_height",
    "depth_below",
    "height_above",
    "flow_base",
]

_TIME_NAMES = ("t", "time")


@dataclass(frozen=True)
class Profile:
    """A 1-D profile: a coordinate column and named field columns (SI units).

    Attributes
    ----------
    axis:
        Name of the coordinate column (``"y"``, ...).
    coord:
        Bin coordinates, metres.
    columns:
        Every column of the file by name (the coordinate column included), float64 arrays.
    meta:
        The ``# key: value`` metadata lines.
    path:
        The file it was read from (``None`` for in-memory profiles).
    """

    axis: str
    coord: FloatArray
    columns: dict[str, FloatArray]
    meta: dict[str, str] = field(default_factory=dict)
    path: Path | None = None

    def __contains__(self, name: object) -> bool:
        return name in self.columns

    @property
    def names(self) -> list[str]:
        """Column names in file order."""
        return list(self.columns)

    def __len__(self) -> int:
        return int(self.coord.size)

    def column(self, name: str) -> FloatArray:
        """The column ``name``; :class:`InputError` naming the file if it is absent."""
        if name not in self.columns:
            have = ", ".join(self.names)
            raise InputError(self.path or "<profile>", f"no column {name!r} (columns: {have})")
        return self.columns[name]

    def get(self, name: str) -> FloatArray | None:
        """The column ``name`` or ``None``."""
        return self.columns.get(name)

    def se(self, name: str) -> FloatArray | None:
        """The standard-error column ``<name>_se`` or ``None``."""
        return self.columns.get(f"{name}_se")

    @property
    def time_column(self) -> str | None:
        """Name of the time column of a long-format file, or ``None``."""
        for n in _TIME_NAMES:
            if n in self.columns:
                return n
        return None

    def times(self) -> list[float]:
        """Distinct times of a long-format file (empty if there is no time column)."""
        tc = self.time_column
        if tc is None:
            return []
        return [float(t) for t in np.unique(self.columns[tc][np.isfinite(self.columns[tc])])]

    def at_time(self, t: float) -> Profile:
        """The rows of time ``t`` of a long-format file, as a profile."""
        tc = self.time_column
        if tc is None:
            return self
        sel = np.isclose(self.columns[tc], t, rtol=1e-12, atol=1e-12)
        return self._subset(sel)

    def per_time(self) -> Iterator[tuple[float, Profile]]:
        """Iterate over ``(t, profile)`` of a long-format file."""
        for t in self.times():
            yield t, self.at_time(t)

    def mean_over_times(self) -> Profile:
        """Average a long-format file over its times bin by bin, with ``<col>_se`` columns.

        Returns the profile unchanged when it has no time column or a single time.
        """
        tc = self.time_column
        ts = self.times()
        if tc is None or len(ts) < 2:
            return self
        coords = np.unique(self.coord[np.isfinite(self.coord)])
        out: dict[str, FloatArray] = {}
        names = [n for n in self.names if n not in (tc, self.axis) and not n.endswith("_se")]
        for n in names:
            mean = np.full(coords.size, np.nan)
            se = np.full(coords.size, np.nan)
            for k, c in enumerate(coords):
                v = self.columns[n][np.isclose(self.coord, c, rtol=1e-12, atol=1e-15)]
                v = v[np.isfinite(v)]
                if v.size:
                    mean[k] = v.mean()
                    se[k] = v.std(ddof=1) / np.sqrt(v.size) if v.size > 1 else np.nan
            out[n] = mean
            out[f"{n}_se"] = se
        cols = {self.axis: coords, **out}
        return Profile(self.axis, coords, cols, dict(self.meta), self.path)

    def _subset(self, sel: NDArray[np.bool_]) -> Profile:
        cols = {k: v[sel] for k, v in self.columns.items()}
        return Profile(self.axis, cols[self.axis], cols, dict(self.meta), self.path)

    @property
    def dim(self) -> int | None:
        """The ``# dim:`` metadata as an int, if present."""
        try:
            return int(self.meta["dim"])
        except (KeyError, ValueError):
            return None

    def units(self) -> dict[str, str]:
        """Column units from the ``# units: y=m, rho=kg/m^3, ...`` metadata line (empty if absent)."""
        out: dict[str, str] = {}
        for item in self.meta.get("units", "").split(","):
            k, sep, v = item.partition("=")
            if sep:
                out[k.strip()] = v.strip()
        return out

    def meta_float(self, key: str) -> float | None:
        """A metadata value parsed as a float (the first token), or ``None``."""
        v = self.meta.get(key)
        if v is None:
            return None
        try:
            return float(v.split()[0])
        except (ValueError, IndexError):
            return None


def _parse_float(tok: str) -> float:
    t = tok.strip()
    if t == "" or t.lower() in ("nan", "na", "null", "none"):
        return float("nan")
    return float(t)


def read_profile(path: str | Path) -> Profile:
    """Read a profile CSV (see the module docstring for the format).

    Parameters
    ----------
    path:
        The CSV file.

    Returns
    -------
    Profile
        Rows sorted by the coordinate (then by time in long-format files).

    Raises
    ------
    InputError
        Missing file, no header, no rows, non-numeric values or rows of the wrong length.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(p, "no such file")
    try:
        text = p.read_text(encoding="utf-8", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(p, f"cannot read: {exc}") from None
    meta: dict[str, str] = {}
    header: list[str] | None = None
    rows: list[list[float]] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            body = line.lstrip("#").strip()
            if ":" in body:
                k, v = body.split(":", 1)
                meta.setdefault(k.strip(), v.strip())
            continue
        toks = [t.strip() for t in line.split(",")]
        if header is None:
            header = toks
            if any(not t for t in header):
                raise InputError(p, "empty column name in the header", lineno)
            if len(set(header)) != len(header):
                raise InputError(p, "duplicate column names in the header", lineno)
            try:  # a header of numbers means it is missing
                [float(t) for t in header]
            except ValueError:
                pass
            else:
                raise InputError(p, "the header row is missing (first row is numeric)", lineno)
            continue
        if len(toks) != len(header):
            raise InputError(p, f"row has {len(toks)} fields, the header has {len(header)}", lineno)
        try:
            rows.append([_parse_float(t) for t in toks])
        except ValueError:
            raise InputError(p, "non-numeric value in a data row", lineno) from None
    if header is None:
        raise InputError(p, "no header row (not a profile CSV)")
    if not rows:
        raise InputError(p, "no data rows")
    data = np.asarray(rows, dtype=np.float64)
    axis = meta.get("axis", "").strip()
    if axis not in header:
        axis = header[0]
    cols = {name: np.ascontiguousarray(data[:, k]) for k, name in enumerate(header)}
    tname = next((n for n in _TIME_NAMES if n in cols and n != axis), None)
    order = np.lexsort((cols[axis], cols[tname])) if tname else np.argsort(cols[axis], kind="stable")
    cols = {k: v[order] for k, v in cols.items()}
    if not np.isfinite(cols[axis]).all():
        raise InputError(p, f"coordinate column {axis!r} has non-finite values")
    return Profile(axis, cols[axis], cols, meta, p)


def bulk_value(rho: ArrayLike) -> float:
    """Bulk value of a density profile: the median over the bins with ``rho >= 0.5 max(rho)``.

    Parameters
    ----------
    rho:
        Density per bin (kg/m^3, or kg/m^2 in 2-D); NaNs are ignored.
    """
    r = np.asarray(rho, dtype=np.float64)
    r = r[np.isfinite(r)]
    if r.size == 0 or np.max(r) <= 0:
        raise ParameterError("density profile is empty or not positive")
    return float(np.median(r[r >= 0.5 * np.max(r)]))


def bed_limits(y: ArrayLike, rho: ArrayLike, fraction: float = 0.5) -> tuple[float, float]:
    """Bottom and surface of the granular bed from a density profile (see the module docstring).

    Parameters
    ----------
    y:
        Bin coordinates (m), increasing.
    rho:
        Density per bin.
    fraction:
        The threshold as a fraction of the bulk density (default 0.5).

    Returns
    -------
    (bottom, surface): coordinates in m.

    Raises
    ------
    ParameterError
        When the density is still above the threshold at the last bin (surface not in the profile).
    """
    if not 0.0 < fraction < 1.0:
        raise ParameterError(f"fraction must be in (0, 1), got {fraction}")
    yy = np.asarray(y, dtype=np.float64)
    r = np.asarray(rho, dtype=np.float64)
    if yy.shape != r.shape or yy.ndim != 1:
        raise ParameterError("y and rho must be 1-D arrays of the same length")
    ok = np.isfinite(r) & np.isfinite(yy)
    yy, r = yy[ok], r[ok]
    order = np.argsort(yy)
    yy, r = yy[order], r[order]
    thr = fraction * bulk_value(r)
    above = np.nonzero(r >= thr)[0]
    top, bot = int(above[-1]), int(above[0])
    if top == yy.size - 1:
        raise ParameterError(
            "bed surface not inside the profile: the density is above half its bulk value at the last bin"
        )
    surface = float(np.interp(thr, [r[top + 1], r[top]], [yy[top + 1], yy[top]]))
    if bot == 0:
        bottom = float(yy[0])
    else:
        bottom = float(np.interp(thr, [r[bot - 1], r[bot]], [yy[bot - 1], yy[bot]]))
    return bottom, surface


def surface_height(y: ArrayLike, rho: ArrayLike, fraction: float = 0.5) -> float:
    """The bed surface coordinate (m): the highest ``fraction * rho_bulk`` crossing."""
    return bed_limits(y, rho, fraction)[1]


def depth_below(y: ArrayLike, surface: float) -> FloatArray:
    """Depth below a surface at ``surface`` (m): ``surface - y`` (positive inside the bed)."""
    return float(surface) - np.asarray(y, dtype=np.float64)


def height_above(y: ArrayLike, base: float) -> FloatArray:
    """Height above a base at ``base`` (m): ``y - base``."""
    return np.asarray(y, dtype=np.float64) - float(base)


def flow_base(y: ArrayLike, u: ArrayLike, bottom: float, surface: float) -> float:
    """The base of the flowing layer on a base that the run does not mark: the height of the largest shear rate
    ``|du/dy|`` in the lower half of the bed (``bottom`` to ``surface``, m).

    Below it the velocity profile is convex: a creeping layer over the base's static grains (and the kernel's
    smoothing across the base); above it a chute's profile is concave, Bagnold's ``du/dy ~ (h - y)^0.5`` has its
    largest shear at its base. On a flat or slipping base the largest shear is at the bottom itself.
    """
    yy = np.asarray(y, dtype=np.float64)
    uu = np.asarray(u, dtype=np.float64)
    ok = np.isfinite(yy) & np.isfinite(uu)
    yy, uu = yy[ok], uu[ok]
    order = np.argsort(yy)
    yy, uu = yy[order], uu[order]
    inside = (yy >= bottom) & (yy <= bottom + 0.5 * (surface - bottom))
    if np.count_nonzero(inside) < 3:
        return float(bottom)
    shear = np.abs(np.gradient(uu, yy))[inside]
    return float(yy[inside][int(np.argmax(shear))])
