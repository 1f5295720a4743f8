"""demcg: coarse-graining of DEM output into continuum fields.

The public API::

    snap = demcg.read("case", time="latest")          # one Snapshot
    for snap in demcg.read_series("case", times="all"): ...
    grid = demcg.UniformGrid(lower, upper, shape, average=("x", "z"))
    fields = demcg.coarse_grain(snap, grid, demcg.Gaussian(width=0.005))
    for f in demcg.time_smooth(demcg.read_series("case"), grid, kernel, width=0.05, every=0.01): ...
    ds = fields.to_xarray()

Units are SI throughout; stress is the Cauchy stress (tension-positive) unless ``sign="compression"``.

The names are loaded on first use (PEP 562), so ``import demcg`` costs almost nothing and a command that
needs no mesh does not import pyvista, no engine does not import numba, and so on.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._version import __version__

if TYPE_CHECKING:
    from .api import coarse_grain, time_smooth
    from .errors import DemcgError, InputError, ParameterError
    from .fields import Fields
    from .kernels import Gaussian, Heaviside, Linear, Lucy
    from .meshes import Mesh, OpenFOAMMesh, UniformGrid
    from .readers import list_times, read, read_series
    from .snapshot import Contacts, Particles, Snapshot, Walls

#: public name -> the module that defines it
_SOURCES: dict[str, str] = {
    "DemcgError": ".errors", "InputError": ".errors", "ParameterError": ".errors",
    "Snapshot": ".snapshot", "Particles": ".snapshot", "Contacts": ".snapshot", "Walls": ".snapshot",
    "read": ".readers", "read_series": ".readers", "list_times": ".readers",
    "coarse_grain": ".api", "time_smooth": ".api",
    "Fields": ".fields",
    "UniformGrid": ".meshes", "Mesh": ".meshes", "OpenFOAMMesh": ".meshes",
    "Heaviside": ".kernels", "Gaussian": ".kernels", "Lucy": ".kernels", "Linear": ".kernels",
}

__all__ = [
    "DemcgError",
    "InputError",
    "ParameterError",
    "Snapshot",
    "Particles",
    "Contacts",
    "Walls",
    "read",
    "read_series",
    "list_times",
    "coarse_grain",
    "time_smooth",
    "Fields",
    "UniformGrid",
    "Mesh",
    "OpenFOAMMesh",
    "Heaviside",
    "Gaussian",
    "Lucy",
    "Linear",
    "__version__",
]


def __getattr__(name: str) -> Any:
    source = _SOURCES.get(name)
    if source is None:
        raise AttributeError(f"module 'demcg' has no attribute {name!r}")
    value = getattr(importlib.import_module(source, __name__), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
