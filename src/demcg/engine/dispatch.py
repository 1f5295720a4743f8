"""The engine's choice of loop, in one place: mesh x kernel (kind, mode) x item x visiting rule -> loop.

Every deposit goes through :data:`LOOPS`, keyed by ``(mesh, item, rule)``:

========================  ==========  ===============================================================
mesh                      item        rules
========================  ==========  ===============================================================
``"uniform"``             points      ``bin`` (Heaviside binning), ``cell`` (cell-mode kernels),
                                      ``sphere`` (point mode), ``gauss3`` (point-mode Gaussian, 3-D)
``"uniform"``             segments    ``bin``, ``cell``, ``sphere`` (exact line integrals),
                                      ``mercury_gauss`` (MercuryCG's Gauss formula) and its 3-D fast
                                      path ``mercury_gauss3``, each of these three also ``@mercurycg``
                                      (at MercuryCG's cells only); ``gauss``
                                      (point-mode Gaussian, 1-D/2-D), ``gauss3`` and ``gauss3_tab`` (3-D)
``"uniform"``             gradients   ``grid`` (kernel-gradient sums for the rheology, compiled); any
                                      other mesh, or ``method="pairs"``: cKDTree pairs (numpy)
``"unstructured"``        snapshot    ``bin`` (exact cell membership), ``smooth`` (kernel at the centres)
========================  ==========  ===============================================================

:func:`point_rule`, :func:`segment_rules`, :func:`unstructured_rule` and :func:`gradient_rule` are the only
functions that choose; the loops themselves take no mode flag, so the first call of a rule compiles only
that rule's loop. The visiting rule (``visit``) is :data:`VISIT_KERNEL` (every cell within the kernel's
reach) except for the MercuryCG comparison (:data:`VISIT_MERCURYCG`, see :func:`mercurycg_visit`); it is
not part of the public ``deposit`` of any mesh.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from . import kfuncs as kf
from .items import Items
from .sums import Sums
from .uniform import Loop, gauss_segments, gradients, mercury_segments, points, segments
from .uniform import deposit_points as _run_points
from .uniform import deposit_segments as _run_segments
from .uniform.records import Grid, Out
from .uniform.simd import ERF_POLY_DEG, ERF_POLY_XMAX, POLY_MIN_L, erf_poly_coeffs
from .unstructured import deposit_heaviside, deposit_smooth

if TYPE_CHECKING:
    from ..snapshot import Snapshot
    from .unstructured import CellLocator

FloatArray = NDArray[np.float64]

__all__ = ["LOOPS", "VISIT_KERNEL", "VISIT_MERCURYCG", "point_rule", "segment_rules", "unstructured_rule",
           "gradient_rule", "deposit_uniform", "deposit_unstructured", "mercurycg_visit", "is_heaviside"]

#: every cell within the kernel's reach
VISIT_KERNEL = "kernel"
#: only the cells MercuryCG visits for a contact (centres within the cutoff of its end points' bounding box)
VISIT_MERCURYCG = "mercurycg"

#: (mesh, item, rule) -> loop: the compiled drivers of the uniform grid with their scratch factories
#: (:class:`~demcg.engine.uniform.Loop`) and the unstructured-mesh deposits
LOOPS: dict[tuple[str, str, str], Any] = {
    ("uniform", "points", "bin"): Loop(points.run_bin, points.point_scratch),
    ("uniform", "points", "cell"): Loop(points.run_cell, points.point_scratch),
    ("uniform", "points", "sphere"): Loop(points.run_sphere, points.point_scratch),
    ("uniform", "points", "gauss3"): Loop(points.run_gauss3, points.point_scratch),
    ("uniform", "segments", "bin"): Loop(segments.run_bin, segments.segment_scratch),
    ("uniform", "segments", "cell"): Loop(segments.run_cell, segments.segment_scratch),
    ("uniform", "segments", "sphere"): Loop(segments.run_sphere, segments.segment_scratch),
    ("uniform", "segments", "sphere@mercurycg"): Loop(segments.run_sphere, segments.segment_scratch),
    ("uniform", "segments", "mercury_gauss"): Loop(segments.run_mercury_gauss, segments.segment_scratch),
    ("uniform", "segments", "mercury_gauss@mercurycg"): Loop(segments.run_mercury_gauss, segments.segment_scratch),
    ("uniform", "segments", "mercury_gauss3"): Loop(mercury_segments.run_mercury_gauss3, gauss_segments.poly_scratch),
    ("uniform", "segments", "mercury_gauss3@mercurycg"): Loop(mercury_segments.run_mercury_gauss3,
                                                              gauss_segments.poly_scratch),
    ("uniform", "segments", "gauss"): Loop(gauss_segments.run_gauss, gauss_segments.tab_scratch),
    ("uniform", "segments", "gauss3"): Loop(gauss_segments.run_gauss3, gauss_segments.poly_scratch),
    ("uniform", "segments", "gauss3_tab"): Loop(gauss_segments.run_gauss3_tab, gauss_segments.tab_scratch),
    ("uniform", "gradients", "grid"): gradients.grid_gradient_sums,
    ("unstructured", "snapshot", "bin"): deposit_heaviside,
    ("unstructured", "snapshot", "smooth"): deposit_smooth,
}


def _family(p: FloatArray) -> str:
    """"bin" (Heaviside cell binning), "cell" (cell-mode kernels) or "point" (point-mode kernels)."""
    if int(p[kf.P_KIND]) == kf.KIND_BIN:
        return "bin"
    return "cell" if int(p[kf.P_MODE]) == kf.MODE_CELL else "point"


def _check_visit(p: FloatArray, visit: str) -> str:
    """The kernel's family, after checking that the visiting rule applies to it."""
    fam = _family(p)
    if visit == VISIT_MERCURYCG and fam != "point":
        raise ParameterError("MercuryCG's visiting rule needs a point-mode kernel (MercuryCG has no cell "
                             "binning or cell mode)")
    if visit not in (VISIT_KERNEL, VISIT_MERCURYCG):
        raise ParameterError(f"unknown visiting rule {visit!r}")
    return fam


def point_rule(p: FloatArray, dim: int) -> str:
    """The rule for point items of a kernel with parameters ``p`` on a uniform grid with ``dim`` resolved axes."""
    fam = _family(p)
    if fam != "point":
        return fam
    return "gauss3" if int(p[kf.P_KIND]) == kf.KIND_GAUSS and dim == 3 else "sphere"


def segment_rules(p: FloatArray, dim: int, e: FloatArray, n_values: int,
                  visit: str = VISIT_KERNEL) -> list[tuple[str, NDArray[np.int64] | None]]:
    """The rules for segments with vectors ``e`` (M, 3) and ``n_values`` values each on a uniform grid:
    ``(rule, rows)`` pairs, ``rows`` None for all of them.

    The point-mode Gaussian's fast paths take segments of 9 values (stresses) of non-zero length; on 3-D
    grids the polynomial path those of at least ``POLY_MIN_L`` widths when the cutoff is within the erf
    polynomial's range, the tabulated path the other ones; every other segment takes the general one.
    """
    fam = _check_visit(p, visit)
    if fam != "point":
        return [(fam, None)]
    at = "@mercurycg" if visit == VISIT_MERCURYCG else ""
    if int(p[kf.P_KIND]) == kf.KIND_GAUSS and p[kf.P_MERCURY] != 0.0:
        return _mercury_rules(p, dim, e, n_values, at)
    if at:
        return [("sphere" + at, None)]
    if not (int(p[kf.P_KIND]) == kf.KIND_GAUSS and p[kf.P_MERCURY] == 0.0 and dim > 0 and n_values == 9):
        return [("sphere", None)]
    c, w = float(p[kf.P_CUTOFF]), float(p[kf.P_WIDTH])
    l2 = e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] + e[:, 2] * e[:, 2]
    fast = l2 > 1e-24 * c * c
    groups: list[tuple[str, NDArray[np.bool_]]] = []
    if dim < 3:
        groups.append(("gauss", fast))
    else:
        xm = c / (math.sqrt(2.0) * w)
        poly = fast & (l2 >= (POLY_MIN_L * w) ** 2) if 0.0 < xm <= ERF_POLY_XMAX else np.zeros_like(fast)
        groups += [("gauss3", poly), ("gauss3_tab", fast & ~poly)]
    groups.append(("sphere", ~fast))
    found = [(rule, rows) for rule, rows in groups if rows.any()]
    if len(found) == 1:
        return [(found[0][0], None)]
    return [(rule, np.flatnonzero(rows)) for rule, rows in found]


def _mercury_rules(p: FloatArray, dim: int, e: FloatArray, n_values: int,
                   at: str) -> list[tuple[str, NDArray[np.int64] | None]]:
    """MercuryCG's Gauss formula: on 3-D grids the vectorised path (:mod:`.uniform.mercury_segments`) for the
    segments of 9 values, at least ``POLY_MIN_L`` widths long, whose erf arguments stay within
    ``MERCURY_ERF_XMAX`` (``(L + c) / (sqrt(2) w)``), when the cutoff is within exp's polynomial range; the
    scalar loop for the others."""
    c, w = float(p[kf.P_CUTOFF]), float(p[kf.P_WIDTH])
    if dim < 3 or n_values != 9 or not 0.0 < c / (math.sqrt(2.0) * w) <= ERF_POLY_XMAX:
        return [("mercury_gauss" + at, None)]
    L = np.sqrt(e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] + e[:, 2] * e[:, 2])
    fast = (L >= POLY_MIN_L * w) & ((L + c) <= mercury_segments.MERCURY_ERF_XMAX * math.sqrt(2.0) * w)
    if fast.all():
        return [("mercury_gauss3" + at, None)]
    if not fast.any():
        return [("mercury_gauss" + at, None)]
    return [("mercury_gauss3" + at, np.flatnonzero(fast)), ("mercury_gauss" + at, np.flatnonzero(~fast))]


def _extra(rule: str, p: FloatArray) -> tuple[Any, ...]:
    """The trailing arguments of a segment rule's driver."""
    if rule in ("gauss", "gauss3_tab"):
        return (kf.erf_table(float(p[kf.P_CUTOFF]) / (kf.SQRT2 * float(p[kf.P_WIDTH])) + 0.1),)
    if rule == "gauss3":
        cf = erf_poly_coeffs(float(p[kf.P_CUTOFF]) / (math.sqrt(2.0) * float(p[kf.P_WIDTH])))
        assert cf.shape[0] == ERF_POLY_DEG + 1
        return (cf,)
    if rule.startswith("mercury_gauss3"):
        return (mercury_segments.mercury_erf_coeffs(), rule.endswith("@mercurycg"))
    if rule.startswith(("sphere", "mercury_gauss")):
        return (rule.endswith("@mercurycg"),)
    return ()


def deposit_uniform(g: Grid, items: Items, p: FloatArray, periodic: NDArray[np.bool_], period: FloatArray,
                    out_for: Callable[[int], Out], visit: str = VISIT_KERNEL) -> None:
    """Deposit ``items`` on the uniform grid ``g`` with the kernel parameters ``p``: each batch goes to
    ``out_for(first channel)`` through the loop its rule names."""
    _check_visit(p, visit)
    for pos, vals, ch0 in items.points:
        if pos.shape[0] == 0:
            continue
        _run_points(LOOPS["uniform", "points", point_rule(p, g.dim)], (), pos, np.ascontiguousarray(vals), out_for(ch0), g, p, periodic, period)
    for a, e, vals, ch0 in items.segments:
        if a.shape[0] == 0:
            continue
        e = np.ascontiguousarray(e, dtype=np.float64) if g.res.all() else np.ascontiguousarray(e * g.res[None, :])
        a = np.ascontiguousarray(a)
        vals = np.ascontiguousarray(vals)
        out = out_for(ch0)
        for rule, rows in segment_rules(p, g.dim, e, vals.shape[1], visit):
            loop = LOOPS["uniform", "segments", rule]
            if rows is None:
                _run_segments(loop, _extra(rule, p), a, e, vals, out, g, p, periodic, period)
            else:
                _run_segments(loop, _extra(rule, p), np.ascontiguousarray(a[rows]), np.ascontiguousarray(e[rows]),
                              np.ascontiguousarray(vals[rows]), out, g, p, periodic, period)


def mercurycg_visit(kernel: Any) -> str:
    """The visiting rule that reproduces MercuryCG with ``kernel``: its own cells for point-mode kernels
    (where its Gauss formula reaches beyond the cutoff), every cell otherwise (binning and cell mode)."""
    return VISIT_MERCURYCG if not kernel.is_binning and kernel.mode == "point" else VISIT_KERNEL


def gradient_rule(uniform: bool, method: str = "auto") -> str:
    """How :func:`demcg.analysis.rheology.gradient_sums` sums kernel gradients: ``"grid"`` (the compiled loop
    over a uniform grid's cells) or ``"pairs"`` (cKDTree pairs, any mesh), for ``method`` auto, grid or pairs."""
    if method not in ("auto", "grid", "pairs"):
        raise ParameterError(f"method must be auto, grid or pairs, got {method!r}")
    if method == "grid" and not uniform:
        raise ParameterError("method='grid' needs a UniformGrid")
    return "grid" if uniform and method != "pairs" else "pairs"


def is_heaviside(kernel: Any) -> bool:
    """True for cell binning: ``None``, ``"heaviside"`` or a kernel with ``is_binning`` (``Heaviside()``).

    ``Heaviside(radius=c)`` (a spherical top-hat) is a smooth-kernel-like weight, not cell binning.
    """
    if kernel is None or isinstance(kernel, str) and kernel.lower() == "heaviside":
        return True
    return bool(getattr(kernel, "is_binning", False))


def unstructured_rule(kernel: Any) -> str:
    """"bin" (exact cell membership) for cell binning, else "smooth" (the kernel at the cell centres)."""
    return "bin" if is_heaviside(kernel) else "smooth"


def deposit_unstructured(locator: Callable[[], CellLocator], volume: FloatArray, centres: FloatArray,
                         snapshot: Snapshot, kernel: Any, contacts: str) -> Sums:
    """The sums of ``snapshot`` on an unstructured mesh (its cell locator, volumes and centres).

    ``locator`` returns the mesh's cell locator; it is called only by cell binning (the smooth kernels need
    the centres alone, so they never build the locator nor compile its loops)."""
    rule = unstructured_rule(kernel)
    loop = LOOPS["unstructured", "snapshot", rule]
    if rule == "bin":
        # Heaviside(contacts="contact_point") turns the default "line" into "contact_point"
        if contacts == "line" and getattr(kernel, "contacts", None) == "contact_point":
            contacts = "contact_point"
        return loop(locator(), volume, snapshot, contacts)  # type: ignore[no-any-return]
    return loop(centres, snapshot, kernel, contacts)  # type: ignore[no-any-return]
