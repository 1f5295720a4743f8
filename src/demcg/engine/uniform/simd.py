"""Hand-vectorised building blocks of the uniform-grid loops: LLVM intrinsics and branch-free polynomials.

* :data:`_fma9`, :data:`_fma20`: ``arr[base:base + n] += wgt * v[:n]`` as four-wide fused multiply-adds;
  :func:`_fman` the same for a run-time n (:data:`_fma4at` four values at an offset); :data:`_fma_run20`,
  :data:`_fma_run13` the same along a run of rows with per-row weights, ``v`` held in registers;
* :data:`_dot4`, :data:`_dot8`, :func:`_dot4n`: short dot products as four-wide fused multiply-adds;
* :func:`_erf_poly`, :func:`_exp_poly`: erf and exp by polynomials (straight-line code, so that a loop of
  them vectorises), with :func:`erf_poly_coeffs` the erf coefficients for a given range.

numba leaves LLVM's SLP vectoriser off, so these spell the vector code out; they are ``inline="always"``
or intrinsics: no separate compilation of their own.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["ERF_POLY_DEG", "ERF_POLY_XMAX", "POLY_MIN_L", "erf_poly_coeffs"]

_F64 = ir.DoubleType()
_V4 = ir.VectorType(_F64, 4)
_I64 = ir.IntType(64)
_I32 = ir.IntType(32)


def _elem_ptr(context, builder, aty, arr, idx):  # type: ignore[no-untyped-def]
    """LLVM pointer to ``arr[idx]`` of a 1-D numba array (no wrap-around, no bounds check)."""
    a = context.make_array(aty)(context, builder, arr)
    return cgutils.get_item_pointer(context, builder, aty, a, [idx], wraparound=False, boundscheck=False)


def _load4(builder, ptr, off):  # type: ignore[no-untyped-def]
    """The four doubles at ``ptr + off`` as one vector (unaligned)."""
    return builder.load(builder.bitcast(builder.gep(ptr, [_I64(off)]), _V4.as_pointer()), align=8)


def _fmuladd(builder, ty):  # type: ignore[no-untyped-def]
    """LLVM's ``llvm.fmuladd`` for ``ty`` (a double or a vector of four)."""
    name = "llvm.fmuladd.v4f64" if ty == _V4 else "llvm.fmuladd.f64"
    return cgutils.get_or_insert_function(builder.module, ir.FunctionType(ty, [ty, ty, ty]), name)


def _fma_intrinsic(n: int):  # type: ignore[no-untyped-def]
    """An intrinsic ``f(arr, base, wgt, v)``: ``arr[base:base + n] += wgt * v[:n]`` as n // 4 four-wide fused
    multiply-adds and n % 4 scalar ones (numba leaves LLVM's SLP vectoriser off, so n scalar updates are
    not combined by themselves, and a loop vectoriser's version checks for aliasing at every call).
    Unchecked: ``base + n <= arr.size`` and ``v.size >= n`` are the caller's (both C-contiguous float64)."""

    def fma(typingctx, arr, base, wgt, v):  # type: ignore[no-untyped-def]
        sig = types.void(arr, base, wgt, v)

        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            aty, _, _, vty = signature.args
            ap = _elem_ptr(context, builder, aty, args[0], args[1])
            vp = _elem_ptr(context, builder, vty, args[3], _I64(0))
            w = args[2]
            wv = builder.insert_element(ir.Constant(_V4, None), w, _I32(0))
            wv = builder.shuffle_vector(wv, ir.Constant(_V4, None), ir.Constant(ir.VectorType(_I32, 4), [0] * 4))
            fma4 = _fmuladd(builder, _V4)
            fma1 = _fmuladd(builder, _F64)
            for off in range(0, n - n % 4, 4):
                pa = builder.bitcast(builder.gep(ap, [_I64(off)]), _V4.as_pointer())
                builder.store(builder.call(fma4, [wv, _load4(builder, vp, off), builder.load(pa, align=8)]), pa,
                              align=8)
            for off in range(n - n % 4, n):
                pa = builder.gep(ap, [_I64(off)])
                pv = builder.gep(vp, [_I64(off)])
                builder.store(builder.call(fma1, [w, builder.load(pv), builder.load(pa)]), pa)
            return context.get_dummy_value()

        return sig, codegen

    fma.__name__ = fma.__qualname__ = f"_fma{n}"
    return intrinsic(fma)


_fma9 = _fma_intrinsic(9)  # a contact's nine stress values
_fma20 = _fma_intrinsic(20)  # a particle's 20 values (N_PARTICLE_CHANNELS)


def _fma_run_intrinsic(n: int):  # type: ignore[no-untyped-def]
    """An intrinsic ``f(arr, base, stride, cnt, fa, g, goff, v)``: for t < cnt,
    ``arr[base + t stride:base + t stride + n] += (fa * g[goff + t]) * v[:n]``, the n values of ``v`` loaded
    once into registers (n // 4 four-wide fused multiply-adds and n % 4 scalar ones per row, as :data:`_fma20`
    row by row: the same numbers). Unchecked: bounds are the caller's (C-contiguous float64 arrays,
    unsigned base, stride, cnt and goff)."""

    def run(typingctx, arr, base, stride, cnt, fa, g, goff, v):  # type: ignore[no-untyped-def]
        sig = types.void(arr, base, stride, cnt, fa, g, goff, v)

        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            aty, _, _, _, _, gty, _, vty = signature.args
            arr_, base_, stride_, cnt_, fa_, g_, goff_, v_ = args
            vp = _elem_ptr(context, builder, vty, v_, _I64(0))
            n4 = n - n % 4
            vregs = [_load4(builder, vp, off) for off in range(0, n4, 4)]
            vtail = [builder.load(builder.gep(vp, [_I64(off)])) for off in range(n4, n)]
            fma4 = _fmuladd(builder, _V4)
            fma1 = _fmuladd(builder, _F64)
            with cgutils.for_range(builder, cnt_) as loop:
                t = loop.index
                w = builder.fmul(fa_, builder.load(_elem_ptr(context, builder, gty, g_, builder.add(goff_, t))))
                wv = builder.insert_element(ir.Constant(_V4, None), w, _I32(0))
                wv = builder.shuffle_vector(wv, ir.Constant(_V4, None), ir.Constant(ir.VectorType(_I32, 4), [0] * 4))
                ap = _elem_ptr(context, builder, aty, arr_, builder.add(base_, builder.mul(t, stride_)))
                for q, off in enumerate(range(0, n4, 4)):
                    pa = builder.bitcast(builder.gep(ap, [_I64(off)]), _V4.as_pointer())
                    builder.store(builder.call(fma4, [wv, vregs[q], builder.load(pa, align=8)]), pa, align=8)
                for q, off in enumerate(range(n4, n)):
                    pa = builder.gep(ap, [_I64(off)])
                    builder.store(builder.call(fma1, [w, vtail[q], builder.load(pa)]), pa)
            return context.get_dummy_value()

        return sig, codegen

    run.__name__ = run.__qualname__ = f"_fma_run{n}"
    return intrinsic(run)


_fma_run20 = _fma_run_intrinsic(20)  # a particle's 20 values along a run of cells
_fma_run13 = _fma_run_intrinsic(13)  # MercuryCG's 13 (validation.mercurycg.MERCURY_SUMS)


@intrinsic
def _fma4at(typingctx, arr, base, wgt, v, off):  # type: ignore[no-untyped-def]
    """``arr[base + off:base + off + 4] += wgt * v[off:off + 4]`` as one four-wide fused multiply-add
    (bounds unchecked, the caller's; both C-contiguous float64)."""
    sig = types.void(arr, base, wgt, v, off)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        aty, bty, _, vty, oty = signature.args
        o = context.cast(builder, args[4], oty, types.uint64)
        b = builder.add(context.cast(builder, args[1], bty, types.uint64), o)
        pa = builder.bitcast(_elem_ptr(context, builder, aty, args[0], b), _V4.as_pointer())
        pv = _elem_ptr(context, builder, vty, args[3], o)
        wv = builder.insert_element(ir.Constant(_V4, None), args[2], _I32(0))
        wv = builder.shuffle_vector(wv, ir.Constant(_V4, None), ir.Constant(ir.VectorType(_I32, 4), [0] * 4))
        r = builder.call(_fmuladd(builder, _V4), [wv, _load4(builder, pv, 0), builder.load(pa, align=8)])
        builder.store(r, pa, align=8)
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, inline="always", fastmath=True)
def _fman(arr: np.ndarray, base: np.uint64, wgt: float, v: np.ndarray, n: int) -> None:
    """``arr[base:base + n] += wgt * v[:n]`` for any n: four-wide fused multiply-adds, then one at a time (a
    plain loop over a short run-time n pays the loop vectoriser's alias checks and epilogue at every call)."""
    off = np.uint64(0)
    n4 = np.uint64(n - n % 4)
    while off < n4:
        _fma4at(arr, base, wgt, v, off)  # type: ignore[call-arg]
        off += np.uint64(4)
    while off < np.uint64(n):
        arr[base + off] += wgt * v[off]
        off += np.uint64(1)


def _dot_intrinsic(n: int):  # type: ignore[no-untyped-def]
    """An intrinsic ``f(x, ix, y, iy) = sum_k x[ix + k] y[iy + k]`` over k < n (n a multiple of 4) by
    four-wide fused multiply-adds into one accumulator and a final horizontal sum (1-D C-contiguous float64
    arrays; bounds unchecked, the caller's)."""

    def dot(typingctx, x, ix, y, iy):  # type: ignore[no-untyped-def]
        sig = types.float64(x, ix, y, iy)

        def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
            xty, _, yty, _ = signature.args
            xp = _elem_ptr(context, builder, xty, args[0], args[1])
            yp = _elem_ptr(context, builder, yty, args[2], args[3])
            fma4 = _fmuladd(builder, _V4)
            acc = None
            for off in range(0, n, 4):
                lx = _load4(builder, xp, off)
                ly = _load4(builder, yp, off)
                acc = builder.fmul(lx, ly) if acc is None else builder.call(fma4, [lx, ly, acc])
            lo = builder.shuffle_vector(acc, acc, ir.Constant(ir.VectorType(_I32, 2), [0, 1]))
            hi = builder.shuffle_vector(acc, acc, ir.Constant(ir.VectorType(_I32, 2), [2, 3]))
            s2 = builder.fadd(lo, hi)
            return builder.fadd(builder.extract_element(s2, _I32(0)), builder.extract_element(s2, _I32(1)))

        return sig, codegen

    dot.__name__ = dot.__qualname__ = f"_dot{n}"
    return intrinsic(dot)


_dot4 = _dot_intrinsic(4)
_dot8 = _dot_intrinsic(8)


@njit(cache=True, inline="always")
def _dot4n(n4: int, x: np.ndarray, ix: int | np.uint64, y: np.ndarray, iy: int | np.uint64) -> float:
    """``sum_k x[ix + k] y[iy + k]`` over k < n4, n4 in 8, 12, .., 32: one eight-wide dot product and one
    four-wide one per further four terms."""
    s: float = _dot8(x, ix, y, iy)
    for off in range(8, n4, 4):
        s += _dot4(x, ix + off, y, iy + off)
    return s


_IF = tuple(1.0 / math.factorial(k) for k in range(14))  # 1 / k!
ERF_POLY_DEG = 18
#: :func:`_seg_gauss_point3` for cutoffs up to ``ERF_POLY_XMAX sqrt(2) w`` (3.53 w; |error| of the erf
#: polynomial < 4e-15 up to there) and segments of at least ``POLY_MIN_L w`` (below, the difference of two
#: erf loses digits: :func:`_seg_gauss_point3_tab` integrates those by quadrature)
ERF_POLY_XMAX = 2.5
POLY_MIN_L = 0.05


@njit(cache=True, inline="always", fastmath=True)
def _erf_poly(x: float, cf: np.ndarray, it2: float) -> float:
    """erf(x) for |x| <= xmax by ``x P(2 x^2 / xmax^2 - 1)`` (``cf`` monomial coefficients, it2 = 2 / xmax^2):
    straight-line code (no table, no branch), so a loop of them vectorises."""
    y = min(x * x * it2, 2.0) - 1.0
    # Estrin's scheme (degree 18): short dependency chains, so consecutive cells overlap in the pipeline
    y2 = y * y
    y4 = y2 * y2
    y8 = y4 * y4
    q0 = (cf[0] + cf[1] * y) + (cf[2] + cf[3] * y) * y2
    q1 = (cf[4] + cf[5] * y) + (cf[6] + cf[7] * y) * y2
    q2 = (cf[8] + cf[9] * y) + (cf[10] + cf[11] * y) * y2
    q3 = (cf[12] + cf[13] * y) + (cf[14] + cf[15] * y) * y2
    q4 = (cf[16] + cf[17] * y) + cf[18] * y2
    return x * (((q0 + q1 * y4) + (q2 + q3 * y4) * y8) + q4 * (y8 * y8))


@njit(cache=True, inline="always", fastmath=True)
def _exp_poly(y: float) -> float:
    """exp(y) for -6.25 <= y <= 0 (relative error < 6e-15): Taylor polynomial of degree 13 of exp(y / 16)
    by Estrin's scheme, squared four times. Straight-line code, so a loop of them vectorises."""
    z = y * 0.0625
    z2 = z * z
    z4 = z2 * z2
    z8 = z4 * z4
    p0 = (1.0 + z) + (_IF[2] + _IF[3] * z) * z2
    p1 = (_IF[4] + _IF[5] * z) + (_IF[6] + _IF[7] * z) * z2
    p2 = (_IF[8] + _IF[9] * z) + (_IF[10] + _IF[11] * z) * z2
    p3 = _IF[12] + _IF[13] * z
    r = (p0 + p1 * z4) + (p2 + p3 * z4) * z8
    r *= r
    r *= r
    r *= r
    return r * r



@functools.lru_cache(maxsize=16)
def erf_poly_coeffs(xmax: float) -> np.ndarray:
    """Monomial coefficients (ERF_POLY_DEG + 1,) of P with erf(x) = x P(2 x^2 / xmax^2 - 1), |x| <= xmax:
    Chebyshev interpolation of erf(sqrt(t)) / sqrt(t) in t = x^2 at 64 nodes (|error| < 4e-15 for
    xmax <= ERF_POLY_XMAX; measured in the tests)."""
    nodes = np.cos(np.pi * (np.arange(64) + 0.5) / 64)
    t = (nodes + 1.0) * 0.5 * xmax * xmax
    r = np.sqrt(t)
    f = np.array([math.erf(x) / x for x in r])
    cheb = np.polynomial.chebyshev.chebfit(nodes, f, ERF_POLY_DEG)
    out = np.ascontiguousarray(np.polynomial.chebyshev.cheb2poly(cheb), dtype=np.float64)
    out.setflags(write=False)
    return out

