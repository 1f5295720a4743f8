"""Continuum fields derived from the engine's kernel-weighted sums.

:class:`Fields` holds one :class:`~demcg.engine.sums.Sums` (one snapshot, or the time average of several)
on a mesh, derives every field from it (paper section 2.2, eqs. 6-20; Weinhart et al. 2012) and writes
them out (:meth:`Fields.to_xarray`, :meth:`Fields.to_vtk`, :meth:`Fields.to_csv`).

Derived fields (the same names in the API, xarray variables, VTK arrays and CSV columns)
-----------------------------------------------------------------------------------------
================  ======  ========================================================================
name              unit    definition (``G`` the kernel, sums of :mod:`demcg.engine.sums`)
================  ======  ========================================================================
``rho``           kg/m^3  ``mass`` = sum m G (eq. 6)
``phi``           1       ``volume`` = sum V G, V = pi d^3/6 the *sphere* volume (see 2-D below)
``n``             1/m^3   ``number`` = sum G, number density
``d_mean``        m       ``diameter / number``, number-weighted mean diameter (0 where n = 0)
``momentum``      kg/m^2s sum m v G (eq. 7)
``u``             m/s     ``momentum / rho``; **0** where ``rho == 0`` (never NaN), see ``occupied``
``occupied``      1       ``rho > 0`` (bool): where the velocity-type fields are meaningful
``sigma_k``       Pa      ``-(momentum_flux - rho u (x) u)`` = -sum m v' (x) v' G (eq. 17 = eq. 11),
                          v' the fluctuation about the coarse-grained velocity; negative-definite
``sigma_c``       Pa      ``contact_stress`` (pair contacts, eq. 18), tension-positive
``sigma_w``       Pa      ``wall_stress`` (wall contacts, Weinhart 2012's third term)
``sigma``         Pa      ``sigma_k + sigma_c + sigma_w``
``wall_force``    N/m^3   Weinhart 2012's boundary interaction force density sum f_w G(x - p_w)
``p``             Pa      ``-tr(sigma)/dim``, always compression-positive; ``p_k``, ``p_c``, ``p_w``
                          the partial pressures of sigma_k, sigma_c, sigma_w (``p = p_k + p_c + p_w``)
``tau``           Pa      ``sqrt(s:s/2)``, s the deviator of the symmetric part of sigma (dim-consistent)
``T``             m^2/s^2 granular temperature ``tr(momentum_flux - rho u u) / (dim rho)`` = <|v'|^2>/dim
                          (0 where ``rho == 0``)
``coordination``  1       ``contact_number / number`` (pair contacts per particle; 0 where n = 0)
``fabric``        1       ``fabric / number`` = per-particle mean of sum n (x) n (trace = coordination)
================  ======  ========================================================================

Sign convention
---------------
``sign="tension"`` (default): Cauchy stress, tension-positive (a contact adds ``-f (x) b``);
``sign="compression"`` (MercuryCG's): ``sigma_k``, ``sigma_c``, ``sigma_w`` and ``sigma`` are negated.
``p`` (and ``p_k``, ``p_c``, ``p_w``), ``tau``, ``T`` and ``wall_force`` do not depend on it: ``p`` is always
positive in compression. The convention is written into the metadata of every output
(``attrs["sign"]``, the CSV line ``# sign: ...``, the VTK field data ``sign``).

2-D snapshots
-------------
For a 2-D simulation (``Snapshot.dim == 2``, one cell thick, axis ``empty_axis`` not solved) the traces
and deviators use the two in-plane axes only: ``p = -(sigma_aa + sigma_bb)/2``, ``T = (v'_a^2 + v'_b^2)/2``,
``tau = sqrt(s:s/2)`` with s the 2x2 in-plane deviator (the maximum in-plane shear stress). The tensors
themselves keep their 3x3 layout. ``phi`` is still the sum of sphere volumes per unit volume of the
slab, i.e. the solid fraction of the simulated layer, not the area fraction of discs.

Time averages
-------------
A time-averaged :class:`Fields` (see :func:`demcg.coarse_grain` and :mod:`demcg.averaging`) derives its
fields from the *averaged* sums (as MercuryCG's ``-timeaverage``), and carries ``<name>_se``: the
standard error across snapshots of the per-snapshot derived field, ``std(ddof=1)/sqrt(n)``; with one
snapshot the standard errors are NaN (undefined).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .engine.sums import Sums
from .errors import ParameterError

if TYPE_CHECKING:
    import xarray

    from .meshes import MeshBase

FloatArray = NDArray[np.float64]

__all__ = [
    "Fields", "FIELD_NAMES", "FIELD_KIND", "UNITS", "SIGNS", "derive", "check_names", "check_sign",
    "kernel_metadata", "sign_label",
]

#: kind of each derived field: "scalar", "vector", "sym" (symmetric tensor, 6 components) or "tensor" (9)
FIELD_KIND: dict[str, str] = {
    "rho": "scalar", "phi": "scalar", "n": "scalar", "d_mean": "scalar", "momentum": "vector",
    "u": "vector", "occupied": "scalar", "sigma_k": "sym", "sigma_c": "tensor", "sigma_w": "tensor",
    "sigma": "tensor", "wall_force": "vector", "p": "scalar", "p_k": "scalar", "p_c": "scalar",
    "p_w": "scalar", "tau": "scalar", "T": "scalar", "coordination": "scalar", "fabric": "sym",
}
#: every derived field, in output order
FIELD_NAMES: tuple[str, ...] = tuple(FIELD_KIND)

#: SI unit of each derived field
UNITS: dict[str, str] = {
    "rho": "kg/m^3", "phi": "1", "n": "1/m^3", "d_mean": "m", "momentum": "kg/(m^2 s)", "u": "m/s",
    "occupied": "1", "sigma_k": "Pa", "sigma_c": "Pa", "sigma_w": "Pa", "sigma": "Pa",
    "wall_force": "N/m^3", "p": "Pa", "p_k": "Pa", "p_c": "Pa", "p_w": "Pa", "tau": "Pa",
    "T": "m^2/s^2", "coordination": "1", "fabric": "1",
}

DESCRIPTION: dict[str, str] = {
    "rho": "density", "phi": "solid volume fraction (sphere volumes)", "n": "number density",
    "d_mean": "number-weighted mean diameter", "momentum": "momentum density",
    "u": "coarse-grained velocity (0 where rho = 0)", "occupied": "rho > 0",
    "sigma_k": "kinetic stress", "sigma_c": "contact stress (pair contacts)",
    "sigma_w": "wall contact stress", "sigma": "total stress sigma_k + sigma_c + sigma_w",
    "wall_force": "boundary interaction force density", "p": "pressure -tr(sigma)/dim",
    "p_k": "kinetic pressure", "p_c": "contact pressure", "p_w": "wall contact pressure",
    "tau": "shear stress sqrt(s:s/2)", "T": "granular temperature", "coordination": "coordination number",
    "fabric": "fabric tensor (per particle)",
}

#: accepted ``sign`` values and the label written into metadata
SIGNS: dict[str, str] = {
    "tension": "tension-positive (Cauchy)",
    "compression": "compression-positive (MercuryCG)",
}

_STRESSES = ("sigma_k", "sigma_c", "sigma_w", "sigma")


def check_sign(sign: str) -> str:
    """Validate a ``sign`` option ("tension" or "compression") and return it."""
    if sign not in SIGNS:
        raise ParameterError(f"sign must be 'tension' or 'compression', got {sign!r}")
    return sign


def sign_label(sign: str) -> str:
    """The metadata text of a sign convention, e.g. ``"tension-positive (Cauchy)"``."""
    return SIGNS[check_sign(sign)]


def check_names(names: str | Iterable[str] | None) -> tuple[str, ...]:
    """Validate a ``fields=`` selection; ``None`` means every field. Returns the names in output order."""
    if names is None:
        return FIELD_NAMES
    sel = [names] if isinstance(names, str) else list(names)
    sel = [s.strip() for item in sel for s in str(item).split(",") if s.strip()]
    bad = [s for s in sel if s not in FIELD_KIND]
    if bad:
        raise ParameterError(f"unknown field(s) {', '.join(bad)}; known: {', '.join(FIELD_NAMES)}")
    if not sel:
        raise ParameterError("the field selection is empty")
    return tuple(n for n in FIELD_NAMES if n in sel)


def in_plane_axes(dim: int, empty_axis: int | None) -> tuple[int, ...]:
    """Axes over which traces are taken: all three in 3-D, the two other than ``empty_axis`` in 2-D."""
    if dim == 3:
        return (0, 1, 2)
    if dim == 2:
        e = 2 if empty_axis is None else int(empty_axis)
        return tuple(a for a in range(3) if a != e)
    raise ParameterError(f"dim must be 2 or 3, got {dim}")


def _safe_div(num: FloatArray, den: FloatArray) -> FloatArray:
    """num / den broadcast over trailing axes, 0 where den == 0."""
    ok = den > 0
    d = np.where(ok, den, 1.0).reshape(den.shape + (1,) * (num.ndim - den.ndim))
    mask = ok.reshape(d.shape)
    return np.where(mask, num / d, 0.0)


def derive(
    sums: Sums, dim: int = 3, empty_axis: int | None = None, sign: str = "tension"
) -> dict[str, NDArray[Any]]:
    """Every derived field of ``sums`` (flat arrays, (C,), (C, 3) or (C, 3, 3)); see the module doc.

    Parameters
    ----------
    sums:
        Kernel-weighted sums (one snapshot or averaged).
    dim:
        2 or 3, the dimension of the simulation (traces over the in-plane axes in 2-D).
    empty_axis:
        The unsolved axis of a 2-D simulation (default 2).
    sign:
        "tension" (Cauchy, default) or "compression" (MercuryCG); flips the stresses only.
    """
    check_sign(sign)
    axes = list(in_plane_axes(dim, empty_axis))
    rho = np.asarray(sums.mass, dtype=np.float64)
    number = np.asarray(sums.number, dtype=np.float64)
    occupied = rho > 0
    u = _safe_div(sums.momentum, rho)
    # sum m v' v' G = momentum_flux - rho u u = momentum_flux - momentum (x) u
    fluct = sums.momentum_flux - np.einsum("ci,cj->cij", sums.momentum, u)
    fluct = 0.5 * (fluct + np.swapaxes(fluct, 1, 2))
    sig_k = -fluct
    sig_c = np.array(sums.contact_stress, dtype=np.float64)
    sig_w = np.array(sums.wall_stress, dtype=np.float64)
    sig = sig_k + sig_c + sig_w

    def trace(t: FloatArray) -> FloatArray:
        return np.asarray(t[:, axes, axes].sum(axis=1))

    p_k, p_c, p_w = (-trace(t) / dim for t in (sig_k, sig_c, sig_w))
    p = -trace(sig) / dim
    sub = sig[:, axes][:, :, axes]
    sub = 0.5 * (sub + np.swapaxes(sub, 1, 2))
    dev = sub + p[:, None, None] * np.eye(len(axes))[None]
    tau = np.sqrt(0.5 * np.einsum("cij,cij->c", dev, dev))
    T = _safe_div(trace(fluct), rho) / dim
    flip = -1.0 if sign == "compression" else 1.0
    out: dict[str, NDArray[Any]] = {
        "rho": rho.copy(),
        "phi": np.array(sums.volume, dtype=np.float64),
        "n": number.copy(),
        "d_mean": _safe_div(sums.diameter, number),
        "momentum": np.array(sums.momentum, dtype=np.float64),
        "u": u,
        "occupied": occupied,
        "sigma_k": flip * sig_k,
        "sigma_c": flip * sig_c,
        "sigma_w": flip * sig_w,
        "sigma": flip * sig,
        "wall_force": np.array(sums.wall_force, dtype=np.float64),
        "p": p, "p_k": p_k, "p_c": p_c, "p_w": p_w,
        "tau": tau,
        "T": T,
        "coordination": _safe_div(sums.contact_number, number),
        "fabric": _safe_div(sums.fabric, number),
    }
    return out


def kernel_metadata(kernel: Any) -> dict[str, Any]:
    """Describe a kernel object for metadata: ``{"kernel": name, "width": .., "cutoff": .., "mode": ..}``.

    Uses ``kernel.describe()`` (a dict) when the kernel has it, else its public attributes.
    """
    if kernel is None:
        return {"kernel": "none"}
    if isinstance(kernel, Mapping):
        return {str(k): v for k, v in kernel.items()}
    desc = getattr(kernel, "describe", None)
    if callable(desc):
        try:
            d = desc()
            if isinstance(d, Mapping):
                out = {str(k): v for k, v in d.items()}
                out.setdefault("kernel", type(kernel).__name__)
                return out
        except Exception:  # pragma: no cover - a broken describe() must not break writing
            pass
    meta: dict[str, Any] = {"kernel": str(getattr(kernel, "name", type(kernel).__name__))}
    for key in ("width", "radius", "cutoff", "mode"):
        v = getattr(kernel, key, None)
        if isinstance(v, int | float | np.floating | np.integer) and not isinstance(v, bool):
            meta[key] = float(v)
        elif isinstance(v, str):
            meta[key] = v
    return meta


def _version() -> str:
    try:
        from . import __version__

        return str(__version__)
    except Exception:  # pragma: no cover
        return "unknown"


#: VTK's order of the 6 components of a symmetric tensor (vtkMath::TensorFromSymmetricTensor)
VTK_SYM_ORDER: tuple[tuple[int, int], ...] = ((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2))
#: demcg's CSV / component-name order of a symmetric tensor
CSV_SYM_ORDER: tuple[tuple[int, int], ...] = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
AXES = ("x", "y", "z")


def components(name: str, sym_order: Sequence[tuple[int, int]] = CSV_SYM_ORDER) -> list[tuple[str, Any]]:
    """Component suffixes and indices of a field: ``[("", ()), ...]``, ``[("x", 0), ...]``, ``[("xy", (0, 1))]``."""
    kind = FIELD_KIND[name]
    if kind == "scalar":
        return [("", ())]
    if kind == "vector":
        return [(AXES[i], i) for i in range(3)]
    if kind == "sym":
        return [(AXES[i] + AXES[j], (i, j)) for i, j in sym_order]
    return [(AXES[i] + AXES[j], (i, j)) for i in range(3) for j in range(3)]


class Fields:
    """Coarse-grained fields on a mesh, derived from kernel-weighted sums.

    Parameters
    ----------
    sums:
        The sums (of one snapshot, or the average over snapshots).
    mesh:
        The mesh they live on (:class:`~demcg.meshes.MeshBase`).
    kernel:
        The kernel used (any object; described in the metadata by :func:`kernel_metadata`).
    times:
        The snapshot time(s) [s].
    sign:
        "tension" (default, Cauchy) or "compression" (MercuryCG).
    dim, empty_axis:
        Dimension of the simulation (2 or 3) and its unsolved axis in 2-D.
    contacts:
        Contact attribution used by the engine ("line", "contact_point", "particles").
    n_snapshots:
        How many snapshots ``sums`` averages.
    se:
        Standard errors ``{name: array}`` of a time average (flat arrays, same shapes as the fields).
    variables:
        The fields to output (default all); see :data:`FIELD_NAMES`.
    metadata:
        Extra metadata (source, format, ...), copied into ``attrs``.

    Access a field as ``fields["p"]`` or ``fields.p`` (flat (C, ...) arrays in the mesh's cell order),
    ``fields.grid("p")`` (shaped like the mesh) or ``fields.se["p"]``.
    """

    def __init__(
        self,
        sums: Sums,
        mesh: MeshBase,
        *,
        kernel: Any = None,
        times: Sequence[float] = (),
        sign: str = "tension",
        dim: int = 3,
        empty_axis: int | None = None,
        contacts: str = "line",
        n_snapshots: int = 1,
        se: Mapping[str, NDArray[Any]] | None = None,
        variables: Iterable[str] | None = None,
        metadata: Mapping[str, Any] | None = None,
    ) -> None:
        if sums.n_cells != mesh.n_cells:
            raise ParameterError(f"sums have {sums.n_cells} cells but the mesh has {mesh.n_cells}")
        self.sums = sums
        self.mesh = mesh
        self.kernel = kernel
        self.times = tuple(float(t) for t in times)
        self.sign = check_sign(sign)
        self.dim = int(dim)
        self.empty_axis = empty_axis if dim == 2 else None
        self.contacts = contacts
        self.n_snapshots = int(n_snapshots)
        self.variables = check_names(variables)
        self.metadata = dict(metadata or {})
        self._data = derive(sums, self.dim, self.empty_axis, self.sign)
        self.se: dict[str, NDArray[Any]] = {k: np.asarray(v) for k, v in (se or {}).items()
                                             if k in self.variables}
        #: kernel-gradient sums (:class:`demcg.analysis.rheology.GradientSums`) when computed, else None
        self.gradients: Any = None
        #: standard errors across snapshots of gamma_dot, I, mu (set by ``coarse_grain_rheology``)
        self.rheology_se: dict[str, NDArray[Any]] = {}

    # ------------------------------------------------------------------ access
    @property
    def time_averaged(self) -> bool:
        """Whether these fields average several snapshots (then they carry standard errors)."""
        return bool(self.se) or self.n_snapshots > 1

    def __getitem__(self, name: str) -> NDArray[Any]:
        if name.endswith("_se") and name[:-3] in self.se:
            return self.se[name[:-3]]
        if name not in self._data:
            raise KeyError(f"no field {name!r}; fields: {', '.join(FIELD_NAMES)}")
        return self._data[name]

    def __getattr__(self, name: str) -> NDArray[Any]:
        if name.startswith("_"):
            raise AttributeError(name)
        data = self.__dict__.get("_data", {})
        if name in data:
            return data[name]  # type: ignore[no-any-return]
        raise AttributeError(f"{type(self).__name__!s} has no attribute or field {name!r}")

    def __contains__(self, name: object) -> bool:
        return name in self._data

    def __repr__(self) -> str:
        avg = f", {self.n_snapshots} snapshots averaged" if self.time_averaged else ""
        return (f"<Fields {len(self.variables)} variables on {type(self.mesh).__name__} "
                f"{self.mesh.shape}{avg}, sign={self.sign}>")

    def grid(self, name: str) -> NDArray[Any]:
        """Field ``name`` (or ``name_se``) reshaped to the mesh: ``mesh.shape + (3,)`` etc."""
        a = self[name]
        return a.reshape(tuple(self.mesh.shape) + a.shape[1:])

    @property
    def attrs(self) -> dict[str, Any]:
        """Metadata written into every output (kernel, sign convention, times, version, ...)."""
        attrs: dict[str, Any] = {}
        attrs.update(kernel_metadata(self.kernel))
        attrs["sign"] = sign_label(self.sign)
        attrs["sign_convention"] = self.sign
        attrs["pressure"] = "p = -tr(sigma)/dim, compression-positive"
        attrs["contacts"] = self.contacts
        attrs["dim"] = self.dim
        if self.empty_axis is not None:
            attrs["empty_axis"] = AXES[self.empty_axis]
        attrs["time_averaged"] = int(self.time_averaged)
        attrs["n_snapshots"] = self.n_snapshots
        attrs["times"] = list(self.times)
        attrs["mesh"] = type(self.mesh).__name__
        attrs["demcg_version"] = _version()
        for k, v in self.metadata.items():
            if v is not None and k not in attrs:
                attrs[k] = v
        return attrs

    def output_names(self, with_se: bool = True) -> list[str]:
        """The variables written out, then their ``_se`` companions for time averages."""
        names = list(self.variables)
        if with_se:
            names += [f"{n}_se" for n in self.variables if n in self.se]
        return names

    def rheology(self, **kwargs: Any) -> xarray.Dataset:
        """Velocity gradient, strain rate, shear rate, inertial number I and friction mu as xarray.

        See :func:`demcg.analysis.rheology.rheology` (keywords ``d``, ``rho_p``, ``shear``, ``gradients``).
        """
        from .analysis.rheology import rheology

        return rheology(self, **kwargs)

    # ------------------------------------------------------------------ outputs
    def to_xarray(self) -> xarray.Dataset:
        """An :class:`xarray.Dataset` with one variable per field (and ``_se``), plus ``cell_volume``.

        Dimensions are the mesh's ``dims``; vectors add a trailing ``i`` (x, y, z), tensors ``i``, ``j``.
        Each variable has ``attrs["units"]``; the dataset's attrs hold the metadata (:attr:`attrs`).
        """
        import xarray as xr

        dims = tuple(self.mesh.dims)
        shape = tuple(self.mesh.shape)
        data_vars: dict[str, Any] = {}
        for name in self.output_names():
            base = name[:-3] if name.endswith("_se") else name
            a = self[name]
            trailing: tuple[str, ...] = ("i",) if a.ndim == 2 else ("i", "j") if a.ndim == 3 else ()
            attrs = {"units": UNITS[base], "long_name": DESCRIPTION[base] + (" (standard error)"
                                                                             if name != base else "")}
            if base in _STRESSES:
                attrs["sign"] = sign_label(self.sign)
            data_vars[name] = (dims + trailing, a.reshape(shape + a.shape[1:]), attrs)
        data_vars["cell_volume"] = (dims, np.asarray(self.mesh.cell_volume()).reshape(shape),
                                    {"units": "m^3", "long_name": "cell volume"})
        coords: dict[str, Any] = dict(self.mesh.coords())
        coords["i"] = list(AXES)
        coords["j"] = list(AXES)
        ds_attrs: dict[str, Any] = {k: (int(v) if isinstance(v, bool) else v) for k, v in self.attrs.items()}
        ds_attrs["units"] = "; ".join(f"{n}: {UNITS[n]}" for n in self.variables)
        ds = xr.Dataset(data_vars=data_vars, coords=coords, attrs=ds_attrs)
        return ds

    def to_netcdf(self, path: str | Path) -> Path:
        """Write :meth:`to_xarray` as netCDF (atomically; netCDF4 engine if installed, else scipy's netCDF3).

        With the scipy engine the global attribute ``mode`` is written as ``kernel_mode`` (scipy's
        netCDF3 writer breaks on a global attribute named ``mode``); see :mod:`demcg.writers.netcdf`.
        """
        from .writers.netcdf import write_dataset

        return write_dataset(self.to_xarray(), path)

    def to_vtk(self, path: str | Path) -> Path:
        """Write the fields as VTK XML (.vti for uniform grids, .vtu for unstructured meshes).

        See :func:`demcg.writers.vtk.write_fields` for the array layout; returns the path written.
        """
        from .writers.vtk import write_fields

        return write_fields(self, path)

    def to_csv(self, path: str | Path, precision: int = 15) -> Path:
        """Write one row per cell (the coordinate column(s) first) with ``# key: value`` metadata lines.

        See :func:`demcg.writers.csv.write_fields`; returns the path written.
        """
        from .writers.csv import write_fields

        return write_fields(self, path, precision=precision)
