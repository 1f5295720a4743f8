"""Race-free parallel scheduling of the uniform-grid loops.

Periodic directions are handled by explicit images: every item (a point, or a segment given by its bounding
box) is expanded into the images (shifts -L, 0, +L along each periodic resolved axis) whose footprint meets
the grid (:func:`images`: one small compiled loop, :func:`_expand`, shared by every path; sorting by numpy).

Parallelism without races: the images are sorted into blocks of ``slab_w`` cells along the grid axis with
the most cells and ``w2`` cells along the next one, both wider than any footprint; the blocks are coloured
by the parities of their two indices and the four colours are processed one after the other, the blocks
of a colour in parallel, one list of blocks per thread balanced by image count (:func:`run`): two blocks of
the same colour never write the same cell, so a single accumulator suffices (no per-thread copies of the
grid), and every cell receives its terms in the same order whatever the number of threads.

The threads are Python threads running the compiled drivers, which release the GIL (``nogil=True``); their
number is numba's (``numba.get_num_threads()``, so ``numba.set_num_threads`` and ``NUMBA_NUM_THREADS``
apply). The workers are daemon threads (:class:`_Pool`): after a Ctrl-C the caller stops at once (the
block lists no worker has started are cancelled, a pending interrupt is raised between colours) and the
process exits without waiting for a worker still inside its compiled loop.
"""

from __future__ import annotations

import itertools
import math
import os
import queue
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from typing import Any

import numba
import numpy as np
from numba import njit
from numpy.typing import NDArray

from ... import interrupt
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


@njit(cache=True, nogil=True)
def _expand(cmin: FloatArray, cmax: FloatArray, reach: float, g: Grid, shifts: FloatArray, blocking: IntArray,
            item: IntArray, sidx: IntArray, key: IntArray) -> int:
    """The images (item, shift) whose footprint meets the grid, item-major, with their sort keys
    ``block * cells + the cell of the box's lower corner``; ``blocking`` = (sa, slab_w, ax2, w2, nb2).

    Writes at most ``item.size`` images and returns how many there are (call again with larger outputs if
    that is more). Compiled once for every path (it allocates nothing).
    """
    sa, slab_w, ax2, w2, nb2 = blocking[0], blocking[1], blocking[2], blocking[3], blocking[4]
    lo, h, n, res = g.lo, g.h, g.n, g.res
    ncell = n[0] * n[1] * n[2]
    cap = item.shape[0]
    cnt = 0
    for i in range(cmin.shape[0]):
        for c in range(shifts.shape[0]):
            ok = True
            for k in range(3):
                if res[k]:
                    if (cmax[i, k] + shifts[c, k] + reach < lo[k]
                            or cmin[i, k] + shifts[c, k] - reach > lo[k] + n[k] * h[k]):
                        ok = False
            if not ok:
                continue
            if cnt < cap:
                flat = 0
                for k in range(3):
                    jk = 0
                    if res[k]:
                        jk = min(max(int(math.floor((cmin[i, k] + shifts[c, k] - lo[k]) / h[k])), 0), n[k] - 1)
                    flat = flat * n[k] + jk
                j0 = 0
                if res[sa]:
                    j0 = min(max(int(math.floor((cmin[i, sa] + shifts[c, sa] - reach - lo[sa]) / h[sa])), 0),
                             n[sa] - 1)
                blk = j0 // slab_w
                if ax2 >= 0:
                    j2 = min(max(int(math.floor((cmin[i, ax2] + shifts[c, ax2] - reach - lo[ax2]) / h[ax2])), 0),
                             n[ax2] - 1)
                    blk = blk * nb2 + j2 // w2
                item[cnt] = i
                sidx[cnt] = c
                key[cnt] = blk * ncell + flat
            cnt += 1
    return cnt


def images(cmin: FloatArray, cmax: FloatArray, reach: float, span: float, g: Grid, periodic: NDArray[np.bool_],
           period: FloatArray, sa: int, slab_w: int) -> tuple[Images, int, int, int]:
    """The periodic images of items with bounding boxes cmin..cmax (M, 3) that meet the grid, in blocks.

    ``reach`` [m] is the kernel's reach beyond a box, ``span`` [m] bounds a footprint's extent; blocks are
    ``slab_w`` cells wide along ``sa``. Returns the images (sorted by block, then by their box's lower
    cell), the block counts along the two blocking axes and ``maxc``, the most cells a footprint spans
    along any axis (+ a margin).
    """
    ax2, w2 = _second_axis(g, sa, span)
    n = g.n
    nb1 = int(n[sa]) // slab_w + 1
    nb2 = int(n[ax2]) // w2 + 1 if ax2 >= 0 else 1
    ncell = int(n[0] * n[1] * n[2])
    # the shifts -L, 0, +L along the periodic resolved axes (every combination)
    choices = [(-1.0, 0.0, 1.0) if g.res[k] and periodic[k] else (0.0,) for k in range(3)]
    shifts = np.ascontiguousarray(np.array(list(itertools.product(*choices))) * np.where(g.res & periodic, period, 0.0))
    blocking = np.array([sa, slab_w, ax2, w2, nb2], np.int64)
    cap = cmin.shape[0] * min(shifts.shape[0], 2) + 64
    while True:
        item = np.empty(cap, np.int64)
        sidx = np.empty(cap, np.int64)
        key = np.empty(cap, np.int64)
        cnt = _expand(cmin, cmax, reach, g, shifts, blocking, item, sidx, key)
        if cnt <= cap:
            break
        cap = cnt
    order = np.argsort(key[:cnt])  # introsort: deterministic for the same input
    start = np.searchsorted(key[:cnt][order], np.arange(nb1 * nb2 + 1, dtype=np.int64) * ncell).astype(np.int64)
    if shifts.shape[0] == 1 and cnt == cmin.shape[0]:
        # one image per item, item-major: item[:cnt] is 0..M-1, so the sorted items are the order itself, and
        # every shift is the one (zero) shift (np.zeros: untouched pages read as zeros, nothing to gather)
        im = Images(order.astype(np.int64, copy=False), np.zeros((cnt, 3)), start)
    else:
        im = Images(np.ascontiguousarray(item[:cnt][order]), np.ascontiguousarray(shifts[sidx[:cnt][order]]), start)
    maxc = max(1, max(int(math.ceil(span / g.h[k])) + 3 for k in range(3)))
    return im, nb1, nb2, maxc


def _colour_lists(counts: list[int], nb1: int, nb2: int, colour: int, nbins: int) -> list[IntArray]:
    """The non-empty blocks of one colour (``counts``: images per block) split into at most ``nbins`` lists
    of about equal image counts (greedy, largest first: Python lists, for the tens to thousands of blocks
    of a colour)."""
    c1, c2 = colour // 2, colour % 2
    ids = [s for b1 in range(c1, nb1, 2) for s in range(b1 * nb2 + c2, (b1 + 1) * nb2, 2) if counts[s] > 0]
    if not ids:
        return []
    if nbins <= 1 or len(ids) == 1:
        return [np.array(ids, np.int64)]
    nbins = min(nbins, len(ids))
    load = [0] * nbins
    owner = {}
    for s in sorted(ids, key=lambda s: -counts[s]):  # stable: equal counts keep their order
        b = load.index(min(load))
        owner[s] = b
        load[b] += counts[s] + 1
    return [np.array([s for s in ids if owner[s] == b], np.int64) for b in range(nbins)]


class _Pool:
    """Daemon worker threads (``demcg-engine-N``) taking ``(future, fn, args)`` from one queue.

    Daemon threads: a process that stops (a Ctrl-C, an error) never waits at exit for a worker still inside
    a compiled deposit whose result nobody will read (a ``ThreadPoolExecutor``'s workers are joined at
    exit). A task whose future was cancelled before a worker took it is skipped.
    """

    def __init__(self) -> None:
        self.tasks: queue.SimpleQueue[tuple[Future[None], Callable[..., None], tuple[Any, ...]]] = \
            queue.SimpleQueue()
        self.threads: list[threading.Thread] = []

    def grow(self, workers: int) -> None:
        while len(self.threads) < workers:
            t = threading.Thread(target=self._work, name=f"demcg-engine-{len(self.threads)}", daemon=True)
            t.start()
            self.threads.append(t)

    def _work(self) -> None:
        while True:
            fut, fn, args = self.tasks.get()
            if not fut.set_running_or_notify_cancel():
                continue
            try:
                fn(*args)
            except BaseException as exc:  # handed to the caller, which re-raises it
                fut.set_exception(exc)
            else:
                fut.set_result(None)
            del fut, fn, args  # no reference to the last task's arrays while waiting

    def submit(self, fn: Callable[..., None], *args: Any) -> Future[None]:
        fut: Future[None] = Future()
        self.tasks.put((fut, fn, args))
        return fut


_pool: _Pool | None = None
_pool_pid = 0
_pool_lock = threading.Lock()


def _executor(workers: int) -> _Pool:
    """The pool of at least ``workers`` daemon threads for this process (made again after a fork)."""
    global _pool, _pool_pid
    with _pool_lock:
        if _pool is None or _pool_pid != os.getpid():
            _pool, _pool_pid = _Pool(), os.getpid()
        _pool.grow(workers)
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
    counts = np.diff(im.start).tolist()
    for colour in range(4):
        interrupt.check()  # a Ctrl-C stops between colours (the compiled loops cannot be interrupted)
        lists = _colour_lists(counts, nb1, nb2, colour, 1 if serial else nthreads)
        if not lists:
            continue
        if len(lists) == 1:
            driver(*lead, im, lists[0], scratch(), *trail)
        else:
            pool = _executor(nthreads - 1)
            futs = [pool.submit(driver, *lead, im, b, scratch(), *trail) for b in lists[1:]]
            try:
                driver(*lead, im, lists[0], scratch(), *trail)
                for f in futs:
                    f.result()
            except BaseException:  # a Ctrl-C or an error: the lists no worker has taken yet are not run
                for f in futs:
                    f.cancel()
                raise
        serial = nthreads <= 1
