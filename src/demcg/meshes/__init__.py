"""Evaluation targets of the coarse-graining: uniform grids, any pyvista mesh, an OpenFOAM case's mesh.

Every mesh derives from :class:`~demcg.meshes.base.MeshBase` and provides its evaluation points (cell
centres or grid nodes), their volumes, labelled coordinates for xarray, a pyvista dataset for VTK output,
and ``deposit(snapshot, kernel, contacts=...)``, which returns the :class:`~demcg.engine.sums.Sums` on its
points.

* :class:`UniformGrid` (:mod:`demcg.meshes.uniform`): regular axis-aligned grids in 1-D, 2-D or 3-D, with
  averaged axes for profiles;
* :class:`Mesh` (:mod:`demcg.meshes.vtk`): any pyvista/VTK dataset with 3-D cells;
* :class:`OpenFOAMMesh` (:mod:`demcg.meshes.openfoam`): an OpenFOAM case's own ``constant/polyMesh``.

The VTK-based meshes import pyvista; they are loaded on first use, so ``import demcg.meshes`` stays light.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from .base import MeshBase
from .uniform import GridAccumulator, UniformGrid

if TYPE_CHECKING:
    from .openfoam import OpenFOAMMesh
    from .vtk import Mesh

__all__ = ["MeshBase", "UniformGrid", "GridAccumulator", "Mesh", "OpenFOAMMesh"]

_LAZY = {"Mesh": ".vtk", "OpenFOAMMesh": ".openfoam"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
