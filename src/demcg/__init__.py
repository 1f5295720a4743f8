"""demcg: coarse-graining of DEM output into continuum fields.

The public API::

    snap = demcg.read("case", time="latest")          # one Snapshot
    for snap in demcg.read_series("case", times="all"): ...
    grid = demcg.UniformGrid(lower, upper, shape, average=("x", "z"))
    fields = demcg.coarse_grain(snap, grid, demcg.Gaussian(width=0.005))
    for f in demcg.time_smooth(demcg.read_series("case"), grid, kernel, width=0.05, every=0.01): ...
    ds = fields.to_xarray()

Units are SI throughout; stress is the Cauchy stress (tension-positive) unless ``sign="compression"``.
"""

from __future__ import annotations

from ._version import __version__
from .api import coarse_grain, time_smooth
from .errors import DemcgError, InputError, ParameterError
from .fields import Fields
from .kernels import Gaussian, Heaviside, Linear, Lucy
from .meshes import Mesh, OpenFOAMMesh
from .meshes.uniform import UniformGrid
from .readers import list_times, read, read_series
from .snapshot import Contacts, Particles, Snapshot, Walls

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
