"""Race-free parallel scheduling of the uniform-grid loops (numpy, no compilation).

Periodic directions are handled by explicit images: every item (a point, or a segment given by its bounding
box) is expanded into the images (shifts -L, 0, +L along each periodic resolved axis) whose footprint meets
the grid (:func:`images`).

Parallelism without races: the images are sorted into blocks of ``slab_w`` cells along the grid axis with
the most cells and ``w2`` cells along the next one, both wider than any footprint; the blocks are coloured
by the parities of their two indices and the four colours are processed one after the other, the blocks
of a colour in parallel, one list of blocks per thread balanced by image count (:func:`run`): two blocks of
the same colour never write the same cell, so a single accumulator suffices (no per-thread copies of the
grid), and every cell receives its terms in the same order whatever the number of threads.

The threads are Python threads running the compiled drivers, which release the GIL (``nogil=True``); their
number is numba's (``numba.get_num_threads()``, so ``numba.set_num_threads`` and ``NUMBA_NUM_THREADS``
apply).
"""

from __future__ import annotations

import itertools
import math
import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from .records import Grid, Images

__all__ = ["images", "run", "slab_axis"]

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]


def slab_axis(g: Grid) -> int:
    """The blocking axis: the resolved axis with the most cells (0 if none is resolved)."""
    cands = [k for k in range(3) if g.res[k]]
    return max(cands, key=lambda k: int(g.n[k])) if cands else 0


def _second_axis(g: Grid, sa: int, span: float) -> tuple[int, int]:
    """Second blocking axis (resolved, more than one cell, most cells, not ``sa``; -1 if none) and its block
    width in cells, wider than ``span`` [m] (any footprint's extent)."""
    ax2 = -1
    for k in range(3):
        if k != sa and g.res[k] and g.n[k] > 1 and (ax2 < 0 or g.n[k] > g.n[ax2]):
            ax2 = k
    if ax2 < 0:
        return -1, 1
    return ax2, int(math.ceil(span / g.h[ax2])) + 2


def _cell_index(x: FloatArray, lo: float, h: float, n: int) -> IntArray:
    """``floor((x - lo) / h)`` clipped to the cells [0, n - 1]."""
    return np.clip(np.floor((x - lo) / h), 0, n - 1).astype(np.int64)


def images(cmin: FloatArray, cmax: FloatArray, reach: float, span: float, g: Grid, periodic: NDArray[np.bool_],
           period: FloatArray, sa: int, slab_w: int) -> tuple[Images, int, int, int]:
    """The periodic images of items with bounding boxes cmin..cmax (M, 3) that meet the grid, in blocks.

    ``reach`` [m] is the kernel's reach beyond a box, ``span`` [m] bounds a footprint's extent; blocks are
    ``slab_w`` cells wide along ``sa``. Returns the images (sorted by block, then by their box's lower
    cell), the block counts along the two blocking axes and ``maxc``, the most cells a footprint spans
    along any axis (+ a margin).
    """
    ax2, w2 = _second_axis(g, sa, span)
    lo, h, n, res = g.lo, g.h, g.n, g.res
    hi = lo + n * h
    nb1 = int(n[sa]) // slab_w + 1
    nb2 = int(n[ax2]) // w2 + 1 if ax2 >= 0 else 1
    ncell = int(n[0] * n[1] * n[2])
    axes = [(k, period[k]) if res[k] and periodic[k] else (k, None) for k in range(3)]
    items: list[IntArray] = []
    shifts: list[FloatArray] = []
    keys: list[IntArray] = []
    for combo in itertools.product(*[(-1.0, 0.0, 1.0) if L is not None else (0.0,) for _, L in axes]):
        sh = np.array([c * L if L is not None else 0.0 for c, (_, L) in zip(combo, axes, strict=True)])
        ok = np.ones(cmin.shape[0], dtype=bool)
        for k in range(3):
            if res[k]:
                ok &= ~((cmax[:, k] + sh[k] + reach < lo[k]) | (cmin[:, k] + sh[k] - reach > hi[k]))
        idx = np.flatnonzero(ok)
        x = cmin[idx] + sh
        flat = np.zeros(idx.size, np.int64)
        for k in range(3):
            flat *= int(n[k])
            if res[k]:
                flat += _cell_index(x[:, k], lo[k], h[k], int(n[k]))
        blk = (_cell_index(x[:, sa] - reach, lo[sa], h[sa], int(n[sa])) if res[sa] else 0) // slab_w
        if ax2 >= 0:
            blk = blk * nb2 + _cell_index(x[:, ax2] - reach, lo[ax2], h[ax2], int(n[ax2])) // w2
        items.append(idx)
        shifts.append(np.broadcast_to(sh, (idx.size, 3)))
        keys.append(blk * ncell + flat)
    key = np.concatenate(keys)
    order = np.argsort(key, kind="stable")
    start = np.searchsorted(key[order], np.arange(nb1 * nb2 + 1, dtype=np.int64) * ncell).astype(np.int64)
    im = Images(np.ascontiguousarray(np.concatenate(items)[order]),
                np.ascontiguousarray(np.concatenate(shifts)[order]), start)
    maxc = max(1, max(int(math.ceil(span / h[k])) + 3 for k in range(3)))
    return im, nb1, nb2, maxc


def _colour_lists(start: IntArray, nb1: int, nb2: int, colour: int, nbins: int) -> list[IntArray]:
    """The non-empty blocks of one colour split into at most ``nbins`` lists of about equal image counts
    (greedy, largest first; beyond 4096 blocks in a snake order of the sorted counts)."""
    c1, c2 = colour // 2, colour % 2
    n1 = (nb1 - c1 + 1) // 2
    n2 = (nb2 - c2 + 1) // 2
    t = np.arange(n1 * n2, dtype=np.int64)
    ids = (2 * (t // n2) + c1) * nb2 + 2 * (t % n2) + c2
    cnt = start[ids + 1] - start[ids]
    ids, cnt = ids[cnt > 0], cnt[cnt > 0]
    if ids.size == 0:
        return []
    if nbins <= 1 or ids.size == 1:
        return [ids]
    nbins = min(nbins, int(ids.size))
    order = np.argsort(-cnt, kind="stable")
    owner = np.empty(ids.size, np.int64)
    if ids.size <= 4096:
        load = [0] * nbins
        for q in order.tolist():
            b = load.index(min(load))
            owner[q] = b
            load[b] += int(cnt[q]) + 1
    else:
        r = np.arange(ids.size) % (2 * nbins)
        owner[order] = np.where(r < nbins, r, 2 * nbins - 1 - r)
    return [ids[owner == b] for b in range(nbins) if np.any(owner == b)]


_pool: ThreadPoolExecutor | None = None
_pool_key: tuple[int, int] = (0, 0)
_pool_lock = threading.Lock()


def _executor(workers: int) -> ThreadPoolExecutor:
    """A pool of at least ``workers`` threads for this process (made again after a fork)."""
    global _pool, _pool_key
    with _pool_lock:
        if _pool is None or _pool_key[0] != os.getpid() or _pool_key[1] < workers:
            _pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="demcg-engine")
            _pool_key = (os.getpid(), workers)
        return _pool


def run(driver: Callable[..., None], lead: Sequence[Any], im: Images, scratch: Callable[[], Any],
        trail: Sequence[Any], nb1: int, nb2: int) -> None:
    """Run ``driver(*lead, im, blocks, scratch(), *trail)`` over the four colours, each colour's block lists in
    parallel (one scratch per list).

    The first call of a driver in this process runs in the calling thread (so that a compilation, or the
    load from numba's cache, happens there).
    """
    nthreads = numba.get_num_threads()
    serial = nthreads <= 1 or not getattr(driver, "signatures", True)
    for colour in range(4):
        lists = _colour_lists(im.start, nb1, nb2, colour, 1 if serial else nthreads)
        if not lists:
            continue
        if len(lists) == 1:
            driver(*lead, im, lists[0], scratch(), *trail)
        else:
            pool = _executor(nthreads - 1)
            futs: list[Future[None]] = [pool.submit(driver, *lead, im, b, scratch(), *trail) for b in lists[1:]]
            try:
                driver(*lead, im, lists[0], scratch(), *trail)
            finally:
                for f in futs:
                    f.result()
        serial = nthreads <= 1
