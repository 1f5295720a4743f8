"""Uniform (regular, axis-aligned) grids with optional averaged axes.

``UniformGrid(lower, upper, shape, average=("x", "z"))`` divides the box ``[lower, upper]`` into cells of
equal size; the evaluation points are the cell centres. Axes named in ``average`` are integrated out
(MercuryCG's X, Z, XZ, O stat types): the grid has one cell along them, they are left out of ``dims``,
and the kernel is the lower-dimensional kernel of the remaining axes divided by the extent of the
averaged axes, so every field stays per unit volume. Particles count whatever their position along an
averaged axis (MercuryCG's default ``-averagebeyonddomain 1``). ``cell_volume`` includes the full
extent of the averaged axes.

Flat cell order (the order of :class:`~demcg.engine.sums.Sums`): C order over ``(nx, ny, nz)`` (z
fastest), with ``nx = 1`` etc. along averaged axes, i.e. ``values.reshape(grid.shape)`` gives the array
along ``grid.dims``. VTK's ``ImageData`` numbers cells x fastest; :meth:`UniformGrid.to_vtk_order`
converts, and :meth:`UniformGrid.to_pyvista` does it for the arrays it is given.

Periodic axes of the snapshot wrap the kernel (images), also for contacts whose branch crosses the
periodic face. A 2-D snapshot (``snap.dim == 2``) is always averaged along its empty axis: the grid must
have one cell there spanning the domain thickness, and fields are per volume using that thickness.

Validation (:class:`~demcg.errors.ParameterError`): cell counts < 1, ``upper <= lower``, a kernel whose
support exceeds half a periodic length (``2 c > L``), a grid that does not overlap the particles, a grid
none of whose cell centres sees a particle or contact (:mod:`demcg.meshes.reach`: every field would be zero).

Cost: O(items x cells inside the kernel support), memory O(items + grid): one accumulator per channel group that is written (20 float64 per cell
for the particles, 9 for pair contacts, 12 for walls; fewer for a selection of sums, ``deposit(..., sums=)``); measured
timings and the point-mode conservation error are in ``benchmarks/README.md``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..boundary import grid_walls, mirror_items
from ..engine import dispatch
from ..engine.items import (
    FULL,
    Layout,
    channel_layout,
    effective_contact_mode,
    prepare_items,
    sums_from_groups,
)
from ..engine.sums import Sums
from ..engine.uniform.records import Grid, Out
from ..errors import ParameterError
from ..snapshot import Snapshot
from .base import MeshBase
from .reach import check_mesh_reach

FloatArray = NDArray[np.float64]
AXES = ("x", "y", "z")

__all__ = ["UniformGrid", "GridAccumulator"]


class GridAccumulator:
    """A running sum of :meth:`UniformGrid.deposit` results: one array per channel group, made on first write.

    ``groups`` maps the first channel of a group of ``layout`` (:class:`~demcg.engine.items.Layout`: the sums
    deposited, default all) to its ``(nx, ny, nz, width)`` array; :meth:`sums` gives the total as a :class:`Sums`.
    """

    def __init__(self, shape3: tuple[int, int, int], layout: Layout = FULL) -> None:
        self.shape3 = shape3
        self.layout = layout
        self.groups: dict[int, np.ndarray] = {}

    @property
    def n_channels(self) -> int:
        """Channels allocated per cell (those of the groups written so far)."""
        return sum(int(a.shape[-1]) for a in self.groups.values())

    def sums(self) -> Sums:
        n = int(np.prod(self.shape3))
        return sums_from_groups({g0: a.reshape(n, -1) for g0, a in self.groups.items()}, n, self.layout)


def _axis_set(average: Sequence[str] | str) -> tuple[bool, bool, bool]:
    if isinstance(average, str):
        average = tuple(average) if average not in AXES else (average,)
    out = [False, False, False]
    for a in average:
        key = str(a).lower()
        if key not in AXES:
            raise ParameterError(f"average must name axes among x, y, z, got {a!r}")
        out[AXES.index(key)] = True
    return out[0], out[1], out[2]


class UniformGrid(MeshBase):
    """A box ``[lower, upper]`` split into ``shape`` equal cells; fields at the cell centres.

    Parameters
    ----------
    lower, upper:
        (3,) corners of the box [m].
    shape:
        number of cells per axis: three integers (1 along averaged axes) or one integer per resolved
        axis (in x, y, z order).
    average:
        axes integrated out, e.g. ``("x", "z")`` for a depth profile along y, ``("z",)`` for an x-y map.
    """

    def __init__(self, lower: ArrayLike, upper: ArrayLike, shape: Sequence[int] | int,
                 average: Sequence[str] | str = ()) -> None:
        lo = np.asarray(lower, dtype=np.float64).reshape(-1)
        hi = np.asarray(upper, dtype=np.float64).reshape(-1)
        if lo.shape != (3,) or hi.shape != (3,):
            raise ParameterError(f"grid lower and upper must have 3 components, got {lo.size} and {hi.size}")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ParameterError("grid bounds must be finite")
        if np.any(hi <= lo):
            bad = [AXES[k] for k in range(3) if hi[k] <= lo[k]]
            raise ParameterError(f"grid upper must exceed lower along every axis (not along {', '.join(bad)})")
        avg = _axis_set(average)
        n_res = 3 - sum(avg)
        shp = [shape] if isinstance(shape, int | np.integer) else list(shape)
        try:
            ints = [int(s) for s in shp]
        except (TypeError, ValueError):
            raise ParameterError(f"grid shape must be integers, got {shape!r}") from None
        if any(i != s for i, s in zip(ints, shp, strict=True)):
            raise ParameterError(f"grid shape must be integers, got {shape!r}")
        if len(ints) == 3:
            full = ints
            for k in range(3):
                if avg[k] and full[k] != 1:
                    raise ParameterError(f"axis {AXES[k]} is averaged, so its cell count must be 1, got {full[k]}")
        elif len(ints) == n_res:
            it = iter(ints)
            full = [1 if avg[k] else next(it) for k in range(3)]
        else:
            raise ParameterError(f"grid shape needs 3 counts or one per resolved axis ({n_res}), got {len(ints)}")
        if any(s < 1 for s in full):
            raise ParameterError(f"grid cell counts must be at least 1, got {tuple(full)}")
        self.lower = lo
        self.upper = hi
        self.shape3: tuple[int, int, int] = (full[0], full[1], full[2])
        self.averaged: tuple[bool, bool, bool] = avg
        self.dims = tuple(AXES[k] for k in range(3) if not avg[k])
        self.spacing = (hi - lo) / np.asarray(full, dtype=np.float64)

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def from_snapshot(cls, snap: Snapshot, spacing: float | Sequence[float] | None = None,
                      shape: Sequence[int] | None = None, average: Sequence[str] | str = (),
                      lower: ArrayLike | None = None, upper: ArrayLike | None = None) -> UniformGrid:
        """A grid on the snapshot's domain (or ``[lower, upper]``) with the given spacing or shape.

        With ``spacing`` the count is ``ceil(length / spacing)`` (MercuryCG's ``-h``) and the box is
        kept. The empty axis of a 2-D snapshot is always averaged.
        """
        lo = snap.lower.copy() if lower is None else np.asarray(lower, dtype=np.float64)
        hi = snap.upper.copy() if upper is None else np.asarray(upper, dtype=np.float64)
        avg = list(_axis_set(average))
        if snap.dim == 2 and snap.empty_axis is not None:
            avg[snap.empty_axis] = True
            lo[snap.empty_axis] = snap.lower[snap.empty_axis]
            hi[snap.empty_axis] = snap.upper[snap.empty_axis]
        names = tuple(AXES[k] for k in range(3) if avg[k])
        if shape is None:
            if spacing is None:
                raise ParameterError("give spacing or shape")
            h = np.broadcast_to(np.asarray(spacing, dtype=np.float64), (3,))
            if np.any(h <= 0):
                raise ParameterError(f"grid spacing must be positive, got {spacing!r}")
            full = [1 if avg[k] else max(1, math.ceil((hi[k] - lo[k]) / h[k] - 1e-9)) for k in range(3)]
            return cls(lo, hi, full, average=names)
        return cls(lo, hi, shape, average=names)

    # ------------------------------------------------------------------ MeshBase
    @property
    def n_cells(self) -> int:
        return int(np.prod(self.shape3))

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self.shape3[k] for k in range(3) if not self.averaged[k])

    def axis_centers(self, axis: int) -> FloatArray:
        """Cell-centre coordinates along ``axis`` (0, 1, 2) [m]."""
        return self.lower[axis] + (np.arange(self.shape3[axis]) + 0.5) * self.spacing[axis]

    def centers(self) -> FloatArray:
        g = np.meshgrid(*(self.axis_centers(k) for k in range(3)), indexing="ij")
        return np.stack([a.reshape(-1) for a in g], axis=1)

    def cell_volume(self) -> FloatArray:
        return np.full(self.n_cells, float(np.prod(self.spacing)))

    def coords(self) -> dict[str, Any]:
        return {AXES[k]: self.axis_centers(k) for k in range(3) if not self.averaged[k]}

    def to_vtk_order(self, values: ArrayLike) -> FloatArray:
        """Reorder (C, ...) values from the flat C order to VTK's x-fastest cell order."""
        v = np.asarray(values)
        tail = v.shape[1:]
        arr = v.reshape(*self.shape3, *tail)
        return np.ascontiguousarray(np.moveaxis(arr, (0, 1, 2), (2, 1, 0)).reshape(self.n_cells, *tail))

    def to_pyvista(self, fields: Mapping[str, ArrayLike] | None = None) -> Any:
        """A ``pyvista.ImageData`` with one cell per grid cell (averaged axes: one cell spanning them).

        ``fields`` (flat C-order arrays, (C,) or (C, k) or (C, 3, 3)) are attached as cell data in VTK
        order (see :meth:`to_vtk_order`); tensors are flattened to 9 components.
        """
        import pyvista as pv

        img = pv.ImageData(dimensions=tuple(s + 1 for s in self.shape3), spacing=tuple(self.spacing),
                           origin=tuple(self.lower))
        for name, val in (fields or {}).items():
            a = self.to_vtk_order(val)
            img.cell_data[name] = a.reshape(self.n_cells, -1) if a.ndim > 2 else a
        return img

    # ------------------------------------------------------------------ deposit
    def _check(self, snap: Snapshot, kernel: Any) -> tuple[bool, bool, bool]:
        if not hasattr(kernel, "_params"):
            raise ParameterError(f"kernel must be a demcg kernel (Heaviside, Gaussian, Lucy, Linear), got {kernel!r}")
        avg = list(self.averaged)
        if snap.dim == 2 and snap.empty_axis is not None:
            ax = snap.empty_axis
            if not avg[ax] and self.shape3[ax] != 1:
                raise ParameterError(f"2-D snapshot: the grid must average its empty axis {AXES[ax]} "
                                     f"(one cell), got {self.shape3[ax]} cells")
            ext = self.upper[ax] - self.lower[ax]
            th = float(snap.period[ax])
            if th > 0 and abs(ext - th) > 1e-6 * th:
                raise ParameterError(f"2-D snapshot: the grid extent along {AXES[ax]} ({ext:g} m) must equal "
                                     f"the domain thickness ({th:g} m); use UniformGrid.from_snapshot")
            avg[ax] = True
        c = float(kernel.support)
        for k in range(3):
            if snap.periodic[k] and not avg[k] and 2.0 * c > snap.period[k]:
                raise ParameterError(f"kernel support {c:g} m is wider than half the periodic length along "
                                     f"{AXES[k]} ({snap.period[k] / 2:g} m of {snap.period[k]:g} m)")
        check_mesh_reach(self, snap, kernel)  # the box overlaps the items, the cell centres see one
        return avg[0], avg[1], avg[2]

    def accumulator(self, sums: Iterable[str] | None = None) -> GridAccumulator:
        """An empty running sum of the sums ``sums`` (default all) for :meth:`deposit` ``(..., out=acc)`` (no
        memory until written)."""
        return GridAccumulator(self.shape3, channel_layout(sums))

    def deposit(self, snapshot: Snapshot, kernel: Any, contacts: str = "line",
                exclude_fixed: bool = False, out: GridAccumulator | None = None,
                sums: Iterable[str] | None = None) -> Sums:
        """Kernel-weighted sums of ``snapshot`` on the cell centres (see :mod:`demcg.engine.sums`).

        Parameters
        ----------
        snapshot:
            the snapshot.
        kernel:
            a :mod:`demcg.kernels` kernel.
        contacts:
            "line" (branch segments; default), "contact_point" or "particles".
        exclude_fixed:
            leave fixed particles out and treat their contacts as boundary contacts (see
            :func:`demcg.engine.items.prepare_items`).
        out:
            a running sum from :meth:`accumulator`: this snapshot's sums are *added* to it (no new
            accumulator to allocate and zero per snapshot; used for time averages) and the returned
            :class:`Sums` views its total.
        sums:
            deposit only these sums (names of :data:`~demcg.engine.sums.SUM_NAMES`, e.g. ``{"mass"}``: one
            channel; default all, or those of ``out``); the others are zeros, absent from
            :attr:`Sums.present <demcg.engine.sums.Sums.present>`.
        """
        return self._deposit(snapshot, kernel, contacts, exclude_fixed, out, sums=sums)

    def _deposit(self, snapshot: Snapshot, kernel: Any, contacts: str = "line", exclude_fixed: bool = False,
                 out: GridAccumulator | None = None, visit: str = dispatch.VISIT_KERNEL,
                 sums: Iterable[str] | None = None) -> Sums:
        """:meth:`deposit` with a visiting rule of :mod:`demcg.engine.dispatch` (``VISIT_MERCURYCG``: only
        MercuryCG's cells for each contact, used by :func:`demcg.validation.mercurycg.mercurycg_sums`)."""
        return self._accumulate(snapshot, kernel, contacts, exclude_fixed, out, visit, sums).sums()

    def _accumulate(self, snapshot: Snapshot, kernel: Any, contacts: str = "line", exclude_fixed: bool = False,
                    out: GridAccumulator | None = None, visit: str = dispatch.VISIT_KERNEL,
                    sums: Iterable[str] | None = None) -> GridAccumulator:
        """:meth:`_deposit` returning the accumulator itself (``out``, or a new one) instead of its :class:`Sums`:
        for running sums over a series, which do not need the per-snapshot :class:`Sums` (its symmetric tensors
        are mirrored into (C, 3, 3) copies: ~15 MB a tensor per snapshot on a 2e5-cell grid)."""
        avg = self._check(snapshot, kernel)
        mode = effective_contact_mode(kernel, contacts)
        layout = out.layout if out is not None and sums is None else channel_layout(sums)
        if out is not None and out.layout != layout:
            raise ParameterError("the accumulator holds other sums than those asked for")
        items = prepare_items(snapshot, mode, exclude_fixed, layout)
        if getattr(kernel, "boundary", "none") == "mirror":  # images through the walls (demcg.boundary)
            walls = grid_walls(kernel, snapshot, self.lower, self.upper, avg)
            items = mirror_items(items, walls, float(kernel.support) * (math.sqrt(2.0) if getattr(
                kernel, "mercury_compatible", False) else 1.0))
        p = kernel._params()
        res = np.array([not a for a in avg], dtype=np.bool_)
        inv_vavg = 1.0
        for k in range(3):
            if avg[k]:
                inv_vavg /= float(self.upper[k] - self.lower[k])
        g = Grid(np.ascontiguousarray(self.lower, dtype=np.float64), np.ascontiguousarray(self.spacing,
                 dtype=np.float64), np.asarray(self.shape3, dtype=np.int64), res, int(res.sum()), inv_vavg)
        # one accumulator per channel group (particles, pair contacts, walls), allocated only when an item
        # writes into it: contiguous cells of the group's own channels (less memory, better cache use)
        if out is not None and out.shape3 != self.shape3:
            raise ParameterError(f"the accumulator is for a grid of shape {out.shape3}, not {self.shape3}")
        total = out if out is not None else GridAccumulator(self.shape3, layout)
        accs = total.groups

        def group_out(ch0: int) -> Out:
            g0, g1 = layout.group(ch0)
            if g0 not in accs:
                accs[g0] = np.zeros((*self.shape3, g1 - g0))
            return Out(accs[g0].reshape(-1), g1 - g0, ch0 - g0)

        dispatch.deposit_uniform(g, items, p, np.asarray(snapshot.periodic, dtype=np.bool_),
                                 np.ascontiguousarray(snapshot.period, dtype=np.float64), group_out, visit)
        return total

    def __repr__(self) -> str:
        avg = "".join(AXES[k] for k in range(3) if self.averaged[k])
        return (f"UniformGrid(lower={self.lower.tolist()}, upper={self.upper.tolist()}, shape={self.shape3}"
                + (f", average={avg!r})" if avg else ")"))
