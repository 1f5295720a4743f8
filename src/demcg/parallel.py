"""Parallel execution of :func:`demcg.api.coarse_grain`: Dask tasks, block-split snapshots, prefetching.

``coarse_grain(..., scheduler=...)`` accepts

* ``None`` / ``"serial"``: in this process (the engine's compiled loops still use all numba threads);
  reading the next snapshot of a lazy series overlaps the deposit of the current one (a one-slot
  prefetch thread, :func:`prefetched`);
* ``"threads"``: a temporary in-process ``dask.distributed`` cluster, one worker with one thread per
  core;
* ``"processes"``: a temporary local cluster of one single-threaded worker process per core
  (loopback only, no dashboard);
* ``"tcp://HOST:PORT"`` (any Dask scheduler address): an existing cluster;
* a ``distributed.Client``: used as it is (not closed).

Time series
    The series is cut into runs of consecutive snapshots (``chunk``; by default two runs per worker
    thread); each run is one task that reads (or receives) its snapshots one at a time, deposits them
    (``mesh.deposit``) and accumulates them in a :class:`~demcg.averaging.TimeAverager` exactly as the
    serial loop does. Only the partial averages travel back (running sums, means and squared
    deviations of the derived fields), and the client merges them in time order
    (:meth:`~demcg.averaging.TimeAverager.merge`): with one snapshot per task this is bit for bit the
    serial result, with longer runs it equals it to rounding. Tasks are submitted lazily with at most
    ``2 x (worker threads)`` in flight, so memory stays bounded. When the series is a
    :class:`SnapshotSeries` (or an unstarted ``demcg.read_series`` generator) and every worker sees
    the files, the workers read the snapshots themselves; otherwise the client reads them and sends
    each run to a worker.

One large snapshot (:func:`deposit_blocks`)
    On a :class:`~demcg.meshes.uniform.UniformGrid` the cells are split into blocks along one resolved axis (the
    one with the most cells, block edges chosen to balance particles + contacts). Each block receives
    the particles, pair contacts and wall contacts whose kernel footprint can reach it (a halo one
    kernel support wide, periodic images included) and deposits onto its own sub-range of cells
    (same cell centres as the full grid); the blocks are then placed side by side, no sum is shared.
    Other meshes (``Mesh``, ``OpenFOAMMesh``) deposit a single snapshot serially.

The Dask workers use one numba thread per task (the parallelism is across tasks). Worker processes
are spawned, so a script that uses ``scheduler="processes"`` needs the usual
``if __name__ == "__main__":`` guard. The mesh and kernel are pickled to the workers once.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import os
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence, Sized
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .averaging import TimeAverager
from .engine.sums import SUM_NAMES, Sums
from .errors import DemcgError, InputError, ParameterError
from .meshes.uniform import UniformGrid as _UniformGrid
from .snapshot import Contacts, Particles, Snapshot, Walls

if TYPE_CHECKING:
    from .meshes import MeshBase

FloatArray = NDArray[np.float64]

__all__ = ["SCHEDULERS", "SnapshotSeries", "check_scheduler", "is_serial", "open_scheduler", "time_average",
           "deposit", "deposit_blocks", "split_snapshot", "prefetched"]

#: named schedulers (besides a Dask address "tcp://HOST:PORT" and a ``distributed.Client``)
SCHEDULERS: tuple[str, ...] = ("serial", "threads", "processes")
_ADDRESS_PREFIXES = ("tcp://", "tls://", "inproc://", "ucx://", "ws://", "wss://")


# ----------------------------------------------------------------------------------- scheduler handling
def _is_client(obj: Any) -> bool:
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - dask[distributed] is a dependency
        return False
    return isinstance(obj, Client)


def is_serial(scheduler: Any) -> bool:
    """True for ``None`` and ``"serial"``."""
    return scheduler is None or (isinstance(scheduler, str) and scheduler.strip().lower() == "serial")


def check_scheduler(scheduler: Any) -> None:
    """Raise :class:`ParameterError` unless ``scheduler`` is one ``coarse_grain`` understands."""
    if is_serial(scheduler) or _is_client(scheduler):
        return
    if isinstance(scheduler, str):
        s = scheduler.strip().lower()
        if s in SCHEDULERS or s.startswith(_ADDRESS_PREFIXES):
            return
    raise ParameterError(f"scheduler must be serial, threads, processes, a Dask scheduler address "
                         f"tcp://HOST:PORT or a distributed.Client, got {scheduler!r}")


@contextmanager
def open_scheduler(scheduler: Any, n_workers: int | None = None, timeout: float = 10.0) -> Iterator[Any]:
    """Context manager giving a ``distributed.Client`` for ``scheduler`` (``None`` when serial).

    Temporary clusters ("threads", "processes") and clients of an address are closed on exit; a
    given ``Client`` is left open. ``n_workers`` (default: the number of cores) sets the local size;
    ``timeout`` [s] bounds the wait for a scheduler address.
    """
    check_scheduler(scheduler)
    if is_serial(scheduler):
        yield None
        return
    if _is_client(scheduler):
        yield scheduler
        return
    import logging

    from distributed import Client, LocalCluster

    s = str(scheduler).strip()
    n = max(1, int(n_workers or os.cpu_count() or 1))
    quiet = {"silence_logs": logging.ERROR}
    if s.lower() == "threads":
        cluster = LocalCluster(n_workers=1, threads_per_worker=n, processes=False, dashboard_address=None, **quiet)
    elif s.lower() == "processes":
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, **quiet)
    else:
        try:
            client = Client(s, timeout=f"{float(timeout)}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ParameterError(f"cannot connect to the Dask scheduler at {s}: {exc}") from None
        try:
            yield client
        finally:
            client.close()
        return
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def _n_threads(client: Any) -> int:
    try:
        return max(1, int(sum(client.nthreads().values())))
    except Exception:  # pragma: no cover - scheduler without workers yet
        return 1


# ----------------------------------------------------------------------------------- lazy series
class SnapshotSeries:
    """A re-iterable, picklable series of snapshots of one case: what :func:`demcg.read_series` yields.

    Iterating reads the snapshots one at a time (like ``read_series``); Dask workers use
    :meth:`read` to read their own snapshot by time, so the files are read in parallel.

    Parameters
    ----------
    path:
        Case directory or DEM output file.
    times:
        Time selection, as for :func:`demcg.read_series` (``"all"``, ``"4:5"``, a list, ...).
    format:
        Reader name (default: detected).
    first:
        The first selected snapshot if it was already read (e.g. to build the grid); reused.
    **options:
        Passed to the reader.
    """

    def __init__(self, path: str | Path, times: Any = "all", format: str | None = None,
                 first: Snapshot | None = None, **options: Any) -> None:
        from . import readers

        self.path = Path(path).absolute()
        self.format = format or readers.detect_format(self.path)
        self.options = dict(options)
        self.times: list[float] = readers.select_times(
            readers.list_times(self.path, format=self.format, **self.options), times, self.path)
        self.first = first

    def __len__(self) -> int:
        return len(self.times)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["first"] = None  # never ship the cached snapshot with the description
        return state

    def read(self, time: float) -> Snapshot:
        """Read the snapshot at ``time`` [s] (one of :attr:`times`)."""
        from . import readers

        if self.first is not None and time == self.times[0]:
            return self.first
        return next(iter(readers.read_series(self.path, [float(time)], format=self.format, **self.options)))

    def __iter__(self) -> Iterator[Snapshot]:
        from . import readers

        times = self.times
        if self.first is not None and times:
            yield self.first
            times = times[1:]
        if times:
            yield from readers.read_series(self.path, times, format=self.format, **self.options)

    def __repr__(self) -> str:
        return f"SnapshotSeries({str(self.path)!r}, {len(self.times)} times, format={self.format!r})"


def _as_series(obj: Any) -> SnapshotSeries | None:
    """A :class:`SnapshotSeries` for an unstarted :class:`demcg.readers.Series` (what ``demcg.read_series``
    returns: it knows its path, format, times and options), else None."""
    from . import readers

    if isinstance(obj, SnapshotSeries):
        return obj
    if isinstance(obj, readers.Series) and not obj.started:
        return SnapshotSeries(obj.path, obj.times, obj.format, **obj.options)
    return None


# ----------------------------------------------------------------------------------- tasks
@dataclass
class _Failure:
    """A user error raised on a worker, shipped back as plain data (``InputError`` does not unpickle)."""

    kind: str
    message: str
    path: str | None = None
    reason: str | None = None
    line: int | None = None

    @classmethod
    def of(cls, exc: DemcgError) -> _Failure:
        if isinstance(exc, InputError):
            return cls("input", str(exc), str(exc.path), exc.reason, exc.line)
        return cls("parameter" if isinstance(exc, ParameterError) else "demcg", str(exc))

    def error(self) -> DemcgError:
        if self.kind == "input" and self.path is not None and self.reason is not None:
            return InputError(self.path, self.reason, self.line)
        if self.kind == "parameter":
            return ParameterError(self.message)
        return DemcgError(self.message)


def _set_numba_threads(n: int | None) -> None:
    if n is None:
        return
    import numba

    numba.set_num_threads(max(1, min(int(n), int(getattr(numba.config, "NUMBA_NUM_THREADS", 1)))))


def _contiguous(sums: Sums) -> Sums:
    return Sums(**{k: np.ascontiguousarray(v) for k, v in sums.as_dict().items()})


def fixed_particles_label(exclude_fixed: bool) -> str:
    """The ``fixed_particles`` metadata value: how fixed particles were treated."""
    return "boundary (excluded)" if exclude_fixed else "particles"


def snapshot_metadata(snap: Snapshot, exclude_fixed: bool) -> dict[str, Any]:
    """The metadata a snapshot gives its fields: source, format, unit system (``unit_system``, which labels
    every output), how fixed particles were treated and found (``fixed_by``) (a new dict, no reference to the
    snapshot)."""
    meta = {"source": snap.source, "format": snap.format, "fixed_particles": fixed_particles_label(exclude_fixed),
            "unit_system": str(snap.metadata.get("unit_system") or "si")}
    if snap.metadata.get("fixed_by") is not None:
        meta["fixed_by"] = str(snap.metadata["fixed_by"])
    return meta


def _accumulate(snapshots: Iterable[Snapshot], mesh: MeshBase, kernel: Any, contacts: str, sign: str,
                names: Sequence[str] | None, on_snapshot: Callable[[float], None] | None = None,
                exclude_fixed: bool = False) -> tuple[TimeAverager | None, dict[str, Any]]:
    """The serial loop: deposit each snapshot and add it to a :class:`TimeAverager`, in order."""
    avg: TimeAverager | None = None
    meta: dict[str, Any] = {}
    # without standard errors a UniformGrid deposits every snapshot into one running sum (no accumulator
    # to allocate, zero and add per snapshot)
    grid = mesh if isinstance(mesh, _UniformGrid) and names is not None and len(names) == 0 else None
    running = grid.accumulator() if grid is not None else None
    times: list[float | None] = []
    for snap in snapshots:
        if not isinstance(snap, Snapshot):
            raise ParameterError(f"the series holds a {type(snap).__name__}, not a Snapshot")
        if avg is None:
            meta = snapshot_metadata(snap, exclude_fixed)  # no reference to the snapshot (bounded memory)
            avg = TimeAverager(mesh.n_cells, dim=snap.dim, empty_axis=snap.empty_axis, sign=sign, names=names)
        if grid is not None and running is not None:
            if snap.dim != avg.dim:
                raise ParameterError(f"cannot average a {snap.dim}-D snapshot with {avg.dim}-D ones")
            grid.deposit(snap, kernel, contacts=contacts, out=running, exclude_fixed=exclude_fixed)
            times.append(snap.time)
        else:
            avg.add(_mesh_deposit(mesh, snap, kernel, contacts, exclude_fixed), snap.time, dim=snap.dim)
        t = float(snap.time)
        del snap
        if on_snapshot is not None:
            on_snapshot(t)
    if running is not None and avg is not None:
        avg.add_total(running.sums(), times)
    return avg, meta


def _chunk_task(source: SnapshotSeries | list[Snapshot], times: list[float] | None, mesh: MeshBase, kernel: Any,
                contacts: str, sign: str, names: Sequence[str] | None, numba_threads: int | None,
                exclude_fixed: bool = False) -> tuple[TimeAverager | None, dict[str, Any]] | _Failure:
    """Dask task: the partial average of a run of consecutive snapshots (read here when ``times``)."""
    try:
        _set_numba_threads(numba_threads)
        if isinstance(source, SnapshotSeries):
            from . import readers

            snaps: Iterable[Snapshot] = readers.read_series(source.path, times or [], format=source.format,
                                                            **source.options)
        else:
            snaps = source
        return _accumulate(snaps, mesh, kernel, contacts, sign, names, exclude_fixed=exclude_fixed)
    except DemcgError as exc:
        return _Failure.of(exc)


def _unwrap(res: Any) -> Any:
    if isinstance(res, _Failure):
        raise res.error()
    return res


def _workers_see(client: Any, path: Path) -> bool:
    try:
        seen = client.run(os.path.exists, str(path))
    except Exception:
        return False
    return bool(seen) and all(bool(v) for v in seen.values())


# ----------------------------------------------------------------------------------- prefetching
def prefetched(snapshots: Iterable[Snapshot]) -> Iterator[Snapshot]:
    """Iterate ``snapshots`` while a helper thread reads the next one (one-slot prefetch).

    At most two snapshots are alive: the one returned and the one being read. Exceptions of the
    underlying iterator are re-raised here.
    """
    it = iter(snapshots)
    done = object()

    def step() -> Any:
        return next(it, done)

    with cf.ThreadPoolExecutor(max_workers=1, thread_name_prefix="demcg-prefetch") as pool:
        fut = pool.submit(step)
        while True:
            item = fut.result()
            del fut
            if item is done:
                return
            fut = pool.submit(step)  # read the next snapshot while the caller works on this one
            yield item
            del item


# ----------------------------------------------------------------------------------- time averages
def _dask_average(client: Any, snapshots: Iterable[Snapshot], mesh: MeshBase, kernel: Any, contacts: str,
                  sign: str, names: Sequence[str] | None, chunk: int | None, max_in_flight: int | None,
                  on_snapshot: Callable[[float], None] | None,
                  exclude_fixed: bool = False) -> tuple[TimeAverager | None, dict[str, Any]]:
    threads = _n_threads(client)
    limit = max(1, int(max_in_flight or 2 * threads))
    series = _as_series(snapshots)
    remote_read = series is not None and _workers_see(client, series.path)
    n_total = len(series) if series is not None else (len(snapshots) if isinstance(snapshots, Sized) else None)
    if chunk is None:
        chunk = max(1, math.ceil(n_total / (2 * threads))) if n_total else 4
    chunk = max(1, int(chunk))
    [mesh_f] = client.scatter([mesh], broadcast=True, hash=False)
    args = (mesh_f, kernel, contacts, sign, None if names is None else tuple(names), 1, exclude_fixed)

    def submit_all() -> Iterator[tuple[Any, int]]:
        if series is not None and remote_read:
            for k in range(0, len(series.times), chunk):
                part = series.times[k:k + chunk]
                yield client.submit(_chunk_task, series, part, *args, pure=False), len(part)
            return
        it = iter(series if series is not None else snapshots)
        while True:
            batch = [s for _, s in zip(range(chunk), it, strict=False)]
            if not batch:
                return
            for s in batch:
                if not isinstance(s, Snapshot):
                    raise ParameterError(f"the series holds a {type(s).__name__}, not a Snapshot")
            [batch_f] = client.scatter([batch], hash=False)
            n_b = len(batch)
            del batch  # the worker holds them now (bounded memory here)
            yield client.submit(_chunk_task, batch_f, None, *args, pure=False), n_b

    avg: TimeAverager | None = None
    meta: dict[str, Any] = {}
    pending: deque[tuple[Any, int]] = deque()

    def consume() -> None:
        nonlocal avg, meta
        fut, _ = pending.popleft()
        part, pmeta = _unwrap(fut.result())
        del fut
        if part is None:
            return
        if avg is None:
            avg, meta = part, pmeta
        else:
            avg.merge(part)
        if on_snapshot is not None:
            for t in part.times:
                on_snapshot(t)

    try:
        for item in submit_all():
            pending.append(item)
            while len(pending) >= limit:
                consume()
        while pending:
            consume()
    finally:
        if pending:
            client.cancel([f for f, _ in pending])
    return avg, meta


def time_average(snapshots: Iterable[Snapshot], mesh: MeshBase, kernel: Any, *, contacts: str = "line",
                 sign: str = "tension", names: Sequence[str] | None = None, scheduler: Any = None,
                 prefetch: bool | None = None, chunk: int | None = None, max_in_flight: int | None = None,
                 on_snapshot: Callable[[float], None] | None = None,
                 exclude_fixed: bool = False) -> tuple[TimeAverager, dict[str, Any]]:
    """The :class:`TimeAverager` of a series of snapshots and the first snapshot's metadata.

    Parameters
    ----------
    snapshots:
        Any iterable of snapshots; a :class:`SnapshotSeries` or an unstarted ``read_series`` generator
        lets Dask workers read the files themselves.
    mesh, kernel, contacts, sign, names:
        As for :func:`demcg.api.coarse_grain` (``names``: the fields with standard errors).
    exclude_fixed:
        Fixed particles as a boundary (``UniformGrid.deposit(..., exclude_fixed=True)``; uniform grids only).
    scheduler:
        See the module doc.
    prefetch:
        Serial path: read the next snapshot in a helper thread (default: for lazy iterables, i.e.
        anything but a list or tuple).
    chunk:
        Dask: consecutive snapshots per task (default: the series split into 2 chunks per worker
        thread when its length is known, else 4). Each task returns its partial average; the partial
        averages are merged in time order (:meth:`TimeAverager.merge`).
    max_in_flight:
        Dask: tasks submitted but not yet merged (default 2 x worker threads).
    on_snapshot:
        Called with each snapshot's time once it is included (progress bars).
    """
    check_scheduler(scheduler)
    if is_serial(scheduler):
        if prefetch is None:
            prefetch = not isinstance(snapshots, list | tuple)
        src = prefetched(snapshots) if prefetch else snapshots
        avg, meta = _accumulate(src, mesh, kernel, contacts, sign, names, on_snapshot, exclude_fixed)
    else:
        with open_scheduler(scheduler) as client:
            avg, meta = _dask_average(client, snapshots, mesh, kernel, contacts, sign, names, chunk, max_in_flight,
                                      on_snapshot, exclude_fixed)
    if avg is None:
        raise ParameterError("no snapshots to coarse-grain (the series is empty)")
    return avg, meta


# ----------------------------------------------------------------------------------- block split
def _make_block_grid(grid: Any, axis: int, i0: int, i1: int) -> Any:
    """The sub-grid of ``grid`` holding cells ``i0 <= i < i1`` along ``axis``, same cell centres."""
    lo = grid.lower.copy()
    hi = grid.upper.copy()
    h = float(grid.spacing[axis])
    lo[axis] = grid.lower[axis] + i0 * h
    hi[axis] = grid.upper[axis] if i1 == grid.shape3[axis] else grid.lower[axis] + i1 * h
    shape = list(grid.shape3)
    shape[axis] = i1 - i0
    names = tuple("xyz"[k] for k in range(3) if grid.averaged[k])
    sub = _BlockGrid(lo, hi, shape, average=names)
    sub.spacing = grid.spacing.copy()  # exactly the parent's spacing (not (hi - lo) / n re-rounded)
    return sub


def _interval_hits(lo: FloatArray, hi: FloatArray, b0: float, b1: float, period: float,
                   periodic: bool) -> NDArray[np.bool_]:
    """Items with extent [lo, hi] (or a periodic image of it) meeting [b0, b1]."""
    if not periodic or period <= 0:
        return (hi >= b0) & (lo <= b1)
    kmin = np.ceil((b0 - hi) / period)
    kmax = np.floor((b1 - lo) / period)
    return kmin <= kmax


def _wrap(x: FloatArray, lower: float, period: float, periodic: bool) -> FloatArray:
    if periodic and period > 0:
        return lower + np.mod(x - lower, period)
    return x


def split_snapshot(snap: Snapshot, axis: int, b0: float, b1: float, halo: float) -> Snapshot:
    """The part of ``snap`` whose kernel footprint (``halo`` wide) can reach ``b0 <= x_axis <= b1``.

    Keeps the particles within ``halo`` of the slab (periodic images included), every pair and wall
    contact whose segment (branch from ``x_j``, resp. from the contact point) comes within ``halo``,
    and the particles these contacts name; indices are renumbered. The domain is unchanged. Every
    contact of a kept particle within the halo is kept, so contact numbers and fabric are complete.
    """
    p, c, w = snap.particles, snap.contacts, snap.walls
    per = bool(snap.periodic[axis])
    L = float(snap.period[axis])
    lo0 = float(snap.lower[axis])
    x = _wrap(p.position[:, axis], lo0, L, per)
    a0, a1 = b0 - halo, b1 + halo
    keep = _interval_hits(x, x, a0, a1, L, per)
    # pair contacts: segment from x_j (wrapped) along the branch x_i - x_j
    if c.n:
        s = x[c.j]
        e = s + c.branch[:, axis]
        csel = _interval_hits(np.minimum(s, e), np.maximum(s, e), a0, a1, L, per)
        keep[c.i[csel]] = True
        keep[c.j[csel]] = True
    else:
        csel = np.zeros(0, bool)
    if w.n:
        e = x[w.i]
        s = e - w.branch[:, axis]
        wsel = _interval_hits(np.minimum(s, e), np.maximum(s, e), a0, a1, L, per)
        keep[w.i[wsel]] = True
    else:
        wsel = np.zeros(0, bool)
    idx = np.flatnonzero(keep)
    new = np.full(p.n, -1, np.int64)
    new[idx] = np.arange(idx.size)
    parts = Particles(p.id[idx], p.position[idx], p.velocity[idx], p.angular_velocity[idx], p.diameter[idx],
                      p.mass[idx], p.density[idx], p.fixed[idx])
    cons = Contacts(new[c.i[csel]], new[c.j[csel]], c.force[csel], c.branch[csel], c.point[csel])
    walls = Walls(new[w.i[wsel]], w.force[wsel], w.point[wsel], w.branch[wsel], w.wall[wsel])
    return replace(snap, particles=parts, contacts=cons, walls=walls, metadata=dict(snap.metadata))


def _split_axis(grid: Any, snap: Snapshot) -> int:
    res = [k for k in range(3) if not grid.averaged[k] and not (snap.dim == 2 and snap.empty_axis == k)]
    if not res:
        raise ParameterError("the grid has no resolved axis to split into blocks")
    return max(res, key=lambda k: grid.shape3[k])


def _block_edges(grid: Any, snap: Snapshot, axis: int, n_blocks: int, min_cells: int) -> list[int]:
    """Cell indices 0 = e_0 < e_1 < ... < e_B = n along ``axis``, balancing particles + contacts."""
    n = int(grid.shape3[axis])
    nb = max(1, min(int(n_blocks), n // max(1, min_cells)))
    if nb == 1:
        return [0, n]
    h = float(grid.spacing[axis])
    x = _wrap(snap.particles.position[:, axis], float(snap.lower[axis]), float(snap.period[axis]),
              bool(snap.periodic[axis]))
    pts = [x]
    if snap.contacts.n:
        pts.append(x[snap.contacts.j] + 0.5 * snap.contacts.branch[:, axis])
    cell = np.clip(np.floor((np.concatenate(pts) - grid.lower[axis]) / h), 0, n - 1).astype(np.int64)
    work = np.bincount(cell, minlength=n).astype(np.float64) + 1.0  # + 1: the cells themselves cost too
    cum = np.concatenate([[0.0], np.cumsum(work)])
    edges = [0]
    for b in range(1, nb):
        target = cum[-1] * b / nb
        e = int(np.searchsorted(cum, target))
        e = max(e, edges[-1] + min_cells)
        if e > n - min_cells * (nb - b):
            e = n - min_cells * (nb - b)
        edges.append(e)
    edges.append(n)
    return [e for k, e in enumerate(edges) if k == 0 or e > edges[k - 1]]


def _deposit_block(sub: Any, snap: Snapshot, kernel: Any, contacts: str,
                   numba_threads: int | None, exclude_fixed: bool = False) -> Sums | _Failure:
    try:
        _set_numba_threads(numba_threads)
        if snap.particles.n == 0:
            return Sums.zeros(sub.n_cells)
        return _contiguous(_mesh_deposit(sub, snap, kernel, contacts, exclude_fixed))
    except DemcgError as exc:
        return _Failure.of(exc)


def _merge_blocks(grid: Any, axis: int, edges: Sequence[int], parts: Sequence[Sums]) -> Sums:
    out = Sums.zeros(grid.n_cells)
    for name in SUM_NAMES:
        full = getattr(out, name)
        tail = full.shape[1:]
        view = full.reshape(*grid.shape3, *tail)
        for (i0, i1), s in zip(zip(edges[:-1], edges[1:], strict=True), parts, strict=True):
            shp = list(grid.shape3)
            shp[axis] = i1 - i0
            sl: list[Any] = [slice(None)] * 3
            sl[axis] = slice(i0, i1)
            view[tuple(sl)] = np.asarray(getattr(s, name)).reshape(*shp, *tail)
    return out


def deposit_blocks(grid: Any, snap: Snapshot, kernel: Any, contacts: str = "line", scheduler: Any = None,
                   n_blocks: int | None = None, axis: int | None = None, exclude_fixed: bool = False) -> Sums:
    """Deposit one snapshot on a :class:`~demcg.meshes.uniform.UniformGrid` as independent spatial blocks.

    Parameters
    ----------
    grid:
        The uniform grid.
    snap, kernel, contacts:
        As for ``grid.deposit``.
    scheduler:
        Where the blocks run (see the module doc); serial runs them one after the other here.
    n_blocks:
        Number of blocks (default: 2 per worker thread; at least ~2 kernel supports of cells each).
    axis:
        Split axis (default: the resolved axis with the most cells).

    Returns
    -------
    Sums
        Equal to ``grid.deposit(snap, kernel, contacts)`` to rounding (the summation order inside a
        cell differs).
    """
    if not isinstance(grid, _UniformGrid):
        raise ParameterError(f"block splitting needs a UniformGrid, got {type(grid).__name__}")
    check = getattr(grid, "_check", None)
    if callable(check):
        check(snap, kernel)  # validation on the full grid (overlap, periodic support, 2-D extent)
    ax = _split_axis(grid, snap) if axis is None else int(axis)
    if grid.averaged[ax] or not 0 <= ax < 3:
        raise ParameterError(f"cannot split along the averaged axis {'xyz'[ax]}")
    support = float(getattr(kernel, "support", 0.0))
    h = float(grid.spacing[ax])
    halo = support * math.sqrt(2.0) + 2.0 * h  # covers MercuryCG's c*sqrt(2) segment reach and cell extents
    min_cells = max(1, int(math.ceil(2.0 * support / h)))
    with open_scheduler(scheduler) as client:
        nb = n_blocks or (2 * _n_threads(client) if client is not None else 2)
        edges = _block_edges(grid, snap, ax, nb, min_cells)
        jobs = []
        for i0, i1 in zip(edges[:-1], edges[1:], strict=True):
            sub = _make_block_grid(grid, ax, i0, i1)
            b0 = float(grid.lower[ax] + i0 * h)
            b1 = float(grid.lower[ax] + i1 * h)
            jobs.append((sub, split_snapshot(snap, ax, b0, b1, halo)))
        if client is None:
            parts = [_unwrap_sums(_deposit_block(sub, s, kernel, contacts, None, exclude_fixed)) for sub, s in jobs]
        else:
            futs = []
            for sub, s in jobs:
                [sf] = client.scatter([s], hash=False)
                futs.append(client.submit(_deposit_block, sub, sf, kernel, contacts, 1, exclude_fixed, pure=False))
            del jobs
            parts = [_unwrap_sums(f.result()) for f in futs]
    return _merge_blocks(grid, ax, edges, parts)


def _unwrap_sums(res: Sums | _Failure) -> Sums:
    if isinstance(res, _Failure):
        raise res.error()
    return res


class _BlockGrid(_UniformGrid):
    """A block of a :class:`UniformGrid`: the particle-overlap check is skipped (done on the full grid)."""

    def _check(self, snap: Snapshot, kernel: Any) -> tuple[bool, bool, bool]:
        try:
            return super()._check(snap, kernel)
        except ParameterError:
            avg = list(self.averaged)
            if snap.dim == 2 and snap.empty_axis is not None:
                avg[snap.empty_axis] = True
            return avg[0], avg[1], avg[2]


def _mesh_deposit(mesh: MeshBase, snap: Snapshot, kernel: Any, contacts: str, exclude_fixed: bool) -> Sums:
    if exclude_fixed:
        if not isinstance(mesh, _UniformGrid):
            raise ParameterError(f"exclude_fixed needs a UniformGrid, not a {type(mesh).__name__}")
        return mesh.deposit(snap, kernel, contacts=contacts, exclude_fixed=True)
    return mesh.deposit(snap, kernel, contacts=contacts)


def deposit(mesh: MeshBase, snap: Snapshot, kernel: Any, contacts: str = "line", scheduler: Any = None,
            exclude_fixed: bool = False) -> Sums:
    """One snapshot's sums: block-split on a UniformGrid with a Dask scheduler, else ``mesh.deposit``."""
    if is_serial(scheduler) or not isinstance(mesh, _UniformGrid):
        return _mesh_deposit(mesh, snap, kernel, contacts, exclude_fixed)
    return deposit_blocks(mesh, snap, kernel, contacts=contacts, scheduler=scheduler, exclude_fixed=exclude_fixed)
