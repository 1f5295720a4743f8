"""The interface of every evaluation mesh (:class:`MeshBase`).

Every mesh derives from :class:`MeshBase` and provides its evaluation points (cell centres or grid
nodes), their volumes, labelled coordinates for xarray, a pyvista dataset for VTK output, and
``deposit(snapshot, kernel, contacts=...)`` which returns the :class:`~demcg.engine.sums.Sums` on its
points.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from ..engine.sums import Sums
    from ..snapshot import Snapshot

FloatArray = NDArray[np.float64]


class MeshBase(ABC):
    """Interface of every evaluation mesh."""

    #: xarray dimension names of the evaluation points, e.g. ("x", "y", "z"), ("y",) or ("cell",)
    dims: tuple[str, ...]

    @property
    @abstractmethod
    def n_cells(self) -> int:
        """Number of evaluation points (cells)."""

    @property
    @abstractmethod
    def shape(self) -> tuple[int, ...]:
        """Shape of the field arrays along ``dims`` (``(n_cells,)`` for unstructured meshes)."""

    @abstractmethod
    def centers(self) -> FloatArray:
        """(C, 3) evaluation points [m], in the flat (C-order) cell order used by :class:`Sums`."""

    @abstractmethod
    def cell_volume(self) -> FloatArray:
        """(C,) volume of each cell [m^3] (for averaged axes, including their full extent)."""

    @abstractmethod
    def coords(self) -> dict[str, Any]:
        """Coordinates for xarray: ``{name: (dims, values)}`` or ``{name: values}``."""

    @abstractmethod
    def to_pyvista(self) -> Any:
        """A pyvista dataset whose cells (or points) carry the fields in flat order."""

    @abstractmethod
    def deposit(self, snapshot: Snapshot, kernel: Any, contacts: str = "line") -> Sums:
        """Kernel-weighted sums of ``snapshot`` on this mesh (see :mod:`demcg.engine.sums`)."""

