"""The one loop over a series of snapshots: :func:`run` feeds a consumer, here or on Dask, with one progress bar.

:func:`run` takes the snapshots (one :class:`~demcg.snapshot.Snapshot`, a list, what
:func:`demcg.read_series` returns, any iterable), a :class:`~demcg.series.loop.Consumer` (the analysis) and
a :class:`~demcg.series.loop.Job` (mesh, kernel, contacts), and decides where the work runs:

* serial (``scheduler=None``): the loop of :func:`demcg.series.loop.serial` here; a lazy series (anything
  but a list or tuple) is read one snapshot ahead in a helper thread (:func:`prefetched`), so reading
  overlaps the deposit (the engine's compiled loops release the GIL, and so does pandas' parser of the text
  readers' big blocks; their Python parts and small blocks' np.loadtxt hold it); with
  ``prefetch="process"`` a :class:`~demcg.readers.SnapshotSeries` is read one snapshot ahead in a
  separate process instead (:func:`read_ahead_in_process`: reading then overlaps everything done here,
  the Python parts of the deposit and the averaging included, at the cost of a process start and one
  pickled snapshot per step);
* a Dask ``scheduler`` and a mergeable consumer (a time average): runs of consecutive snapshots as Dask
  tasks (:func:`demcg.series.backends.run_snapshot_tasks`);
* a Dask ``scheduler`` and any other consumer (a smoothing in time, the fields of each snapshot, a single
  snapshot): the snapshots are read and fed here, in order, and each one on a UniformGrid is split into
  spatial blocks run on the cluster (:mod:`demcg.series.blocks`); one cluster or client for the series.

The progress bar (rich, on stderr, transient) counts the snapshots against the series' length when it has
one (``len()``), and shows the time of the last one done.
"""

from __future__ import annotations

import concurrent.futures as cf
import warnings
from collections.abc import Callable, Iterable, Iterator, Sized
from contextlib import contextmanager
from dataclasses import replace
from typing import Any

from ..errors import DemcgError, ParameterError
from ..readers import SnapshotSeries
from ..snapshot import Snapshot
from .backends import run_snapshot_tasks
from .loop import Consumer, Job, serial
from .schedulers import Failure, check_scheduler, open_scheduler

__all__ = ["run", "prefetched", "read_ahead_in_process", "progress_bar"]

#: the values of ``prefetch=``
PREFETCH = (None, True, False, "thread", "process")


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


def _next_from(queue: Any, proc: Any, series: SnapshotSeries) -> Any:
    """The next item the read-ahead process put on ``queue``; a :class:`DemcgError` if it died first."""
    import queue as queues

    while True:
        try:
            return queue.get(timeout=0.5)
        except queues.Empty:
            if not proc.is_alive():
                try:
                    return queue.get(timeout=0.5)
                except queues.Empty:
                    raise DemcgError(f"the read-ahead process of {series.path} stopped (exit code "
                                     f"{proc.exitcode}) before the series' end") from None


def read_ahead_in_process(series: SnapshotSeries) -> Iterator[Snapshot]:
    """Iterate ``series`` while a separate process reads the snapshots that follow (one ahead).

    The first snapshot is read here while the process starts (it imports only the readers:
    :mod:`demcg.readers.readahead`); the process reads the others in order with one reader (as the series
    itself would) and sends each back pickled through a queue of one slot. The reader's warnings are
    raised again here, its :class:`~demcg.errors.DemcgError` too. At most two snapshots are alive here and
    two in the process (one read, one queued). Ending early stops the process.
    """
    times = series.remaining
    if len(times) < 2:
        yield from series
        return
    import multiprocessing

    from ..readers.readahead import read_all

    # spawn: a forked child of a process running the engine's threads could inherit a held lock
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue(maxsize=1)
    proc = ctx.Process(target=read_all, args=(series.part(times[1:]), queue), daemon=True,
                       name="demcg-read-ahead")
    proc.start()
    try:
        first = next(series)
        series.close()
        yield first
        del first
        while True:
            item, caught = _next_from(queue, proc, series)
            for message, category in caught:
                warnings.warn(message, category, stacklevel=2)
            if item is None:
                return
            if isinstance(item, tuple):  # the reader's error, as data
                raise Failure(*item).error()
            yield item
            del item
    finally:
        if proc.is_alive():
            proc.terminate()
        proc.join()
        queue.close()


@contextmanager
def progress_bar(enabled: bool, total: int | None, label: str = "coarse-graining"
                 ) -> Iterator[Callable[[float], None] | None]:
    """A rich progress bar on stderr; yields the per-snapshot callback (``None`` when disabled).

    ``total``: the number of snapshots when known (else the count runs without a bar's end).
    """
    if not enabled:
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    columns = (TextColumn(label), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("t = {task.fields[time]}"))
    with Progress(*columns, console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task("cg", total=total, time="")

        def step(t: float) -> None:
            bar.update(task, time=f"{t:g} s")
            bar.advance(task)

        yield step


def _as_iterable(snapshots: Snapshot | Iterable[Any]) -> Iterable[Any]:
    return [snapshots] if isinstance(snapshots, Snapshot) else snapshots


def run(snapshots: Snapshot | Iterable[Any], consumer: Consumer, job: Job, *, scheduler: Any = None,
        progress: bool = False, label: str = "coarse-graining", prefetch: bool | str | None = None,
        chunk: int | None = None, max_in_flight: int | None = None,
        resume: Callable[[Snapshot], Any] | None = None) -> Iterator[Any]:
    """Feed a series to ``consumer``; yield the outputs it streams (see the module doc for where it runs).

    A generator: nothing is read (and no cluster started) before the first ``next()``.

    Parameters
    ----------
    snapshots:
        One Snapshot, or an iterable of them in order (read one at a time).
    consumer:
        The analysis (:class:`~demcg.series.loop.Consumer`); its results of the whole series stay on it.
    job:
        Mesh, kernel, contact attribution (``job.client`` is set here for block-split deposits).
    scheduler:
        ``None``/"serial", "threads", "processes", a Dask address or a ``distributed.Client``
        (:mod:`demcg.series.schedulers`).
    progress, label:
        Show a rich progress bar on stderr, with this label.
    prefetch:
        Serial: read the next snapshot while this one is worked on: ``True``/``"thread"`` in a helper
        thread, ``"process"`` in a separate process (a :class:`~demcg.readers.SnapshotSeries` not yet
        started, else a thread), ``False`` not at all; default (``None``): a thread for lazy iterables,
        i.e. anything but a list or tuple (whose snapshots are in memory already).
    chunk, max_in_flight:
        Dask tasks over snapshots: consecutive snapshots per task, tasks in flight
        (:func:`~demcg.series.backends.run_snapshot_tasks`).
    resume:
        Called with each snapshot; a result other than ``None`` marks it done by an earlier run (yielded as
        :class:`~demcg.series.loop.Skipped`, not fed to the consumer). Not with Dask tasks over snapshots.
    """
    check_scheduler(scheduler)
    if prefetch not in PREFETCH:
        raise ParameterError(f"prefetch must be one of None, True, False, 'thread', 'process', got {prefetch!r}")
    source = _as_iterable(snapshots)
    total = len(source) if isinstance(source, Sized) else None
    with open_scheduler(scheduler) as client, progress_bar(progress, total, label) as step:
        if client is not None and consumer.mergeable and resume is None and not isinstance(snapshots, Snapshot):
            if not run_snapshot_tasks(client, source, consumer, job, chunk=chunk, max_in_flight=max_in_flight,
                                      on_snapshot=step):
                raise ParameterError("no snapshots to coarse-grain (the series is empty)")
            return
        if prefetch is None:
            prefetch = not isinstance(source, list | tuple)
        if prefetch == "process" and isinstance(source, SnapshotSeries) and not source.started:
            source = read_ahead_in_process(source)
        elif prefetch:
            source = prefetched(source)
        here = replace(job, client=client) if client is not None else job
        yield from serial(source, consumer, here, resume=resume, on_snapshot=step)
