"""netCDF output of fields (xarray), written atomically: one :class:`~demcg.fields.Fields`, or a series of
them on one mesh along a ``time`` dimension (e.g. the outputs of :func:`demcg.time_smooth`).

The engine is netCDF4 if installed, else h5netcdf, else scipy's netCDF3. With the scipy engine the global
attribute ``mode`` is written as ``kernel_mode`` (scipy's netCDF3 writer breaks on a global attribute named
``mode``) and its other reserved names get a ``demcg_`` prefix.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .atomic import atomic_path

if TYPE_CHECKING:
    import xarray

    from ..fields import Fields

__all__ = ["write_dataset", "series_dataset", "write_series"]

#: per-output metadata of a smoothed series: variables along ``time`` instead of global attributes
_PER_OUTPUT = ("times", "n_snapshots", "smoothing_times", "smoothing_weights")


def write_dataset(ds: xarray.Dataset, path: str | Path) -> Path:
    """Write ``ds`` to ``path`` atomically (see the module doc for the engine); returns the path."""
    ds = ds.copy()
    for key, val in list(ds.attrs.items()):
        if isinstance(val, list | tuple) and not val:  # netCDF attributes cannot be empty
            ds.attrs[key] = ""
    engine = "netcdf4" if importlib.util.find_spec("netCDF4") else \
        "h5netcdf" if importlib.util.find_spec("h5netcdf") else "scipy"
    if engine == "scipy":  # scipy's netcdf_file keeps global attributes as its own attributes
        for key in ("mode", "version", "filename", "fp", "use_mmap", "maskandscale"):
            if key in ds.attrs:
                ds.attrs[f"kernel_{key}" if key == "mode" else f"demcg_{key}"] = ds.attrs.pop(key)
    target = Path(path)
    with atomic_path(target) as tmp:
        ds.to_netcdf(tmp, engine=engine)  # type: ignore[call-overload]
    return target


def series_dataset(series: Sequence[Fields]) -> xarray.Dataset:
    """The fields of ``series`` (one mesh, the same variables) stacked along a leading ``time`` dimension [s].

    Global attributes are the first output's, less the per-output ones; ``n_snapshots`` becomes a variable
    along ``time``, and a smoothed series keeps each output's snapshot times and weights as the
    variables ``smoothing_times`` and ``smoothing_weights`` (``time`` x ``snapshot``, NaN-padded).
    """
    import xarray as xr

    if not series:
        raise ValueError("series_dataset needs at least one Fields")
    parts = [f.to_xarray() for f in series]
    names = set(parts[0].data_vars)
    if any(set(p.data_vars) != names for p in parts):
        raise ValueError("series_dataset needs fields with the same variables")
    times = [f.times[-1] for f in series]
    ds = xr.concat([p.drop_vars("cell_volume") for p in parts], dim="time", combine_attrs="drop")
    ds = ds.assign_coords(time=("time", times, {"units": "s", "long_name": "output time"}))
    ds["cell_volume"] = parts[0]["cell_volume"]
    ds.attrs = {k: v for k, v in parts[0].attrs.items() if k not in _PER_OUTPUT}
    ds["n_snapshots"] = ("time", [f.n_snapshots for f in series], {"long_name": "snapshots behind each output"})
    if all("smoothing_times" in f.metadata for f in series):
        width = max(len(f.metadata["smoothing_times"]) for f in series)
        st = np.full((len(series), width), np.nan)
        sw = np.full((len(series), width), np.nan)
        for k, f in enumerate(series):
            n = len(f.metadata["smoothing_times"])
            st[k, :n] = f.metadata["smoothing_times"]
            sw[k, :n] = f.metadata["smoothing_weights"]
        ds["smoothing_times"] = (("time", "snapshot"), st, {"units": "s", "long_name": "snapshot times used"})
        ds["smoothing_weights"] = (("time", "snapshot"), sw, {"long_name": "normalised Gaussian weights"})
    return ds


def write_series(series: Sequence[Fields], path: str | Path) -> Path:
    """Write :func:`series_dataset` of ``series`` as one netCDF file (atomically); returns the path."""
    return write_dataset(series_dataset(series), path)
