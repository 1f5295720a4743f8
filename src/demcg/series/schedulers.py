"""Where a series runs: the ``scheduler=`` values, opening a Dask client, and what a worker task needs.

``scheduler=`` accepts

* ``None`` / ``"serial"``: in this process (the engine's compiled loops still use all numba threads);
* ``"threads"``: a temporary in-process ``dask.distributed`` cluster, one worker with one thread per core;
* ``"processes"``: a temporary local cluster of one single-threaded worker process per core (loopback
  only, no dashboard);
* ``"tcp://HOST:PORT"`` (any Dask scheduler address): an existing cluster;
* a ``distributed.Client``: used as it is (not closed).

Worker processes are spawned, so a script that uses ``scheduler="processes"`` needs the usual
``if __name__ == "__main__":`` guard.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from ..errors import DemcgError, InputError, ParameterError

__all__ = ["SCHEDULERS", "check_scheduler", "is_serial", "open_scheduler", "n_threads"]

#: named schedulers (besides a Dask address "tcp://HOST:PORT" and a ``distributed.Client``)
SCHEDULERS: tuple[str, ...] = ("serial", "threads", "processes")
_ADDRESS_PREFIXES = ("tcp://", "tls://", "inproc://", "ucx://", "ws://", "wss://")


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


def n_threads(client: Any) -> int:
    """The number of worker threads of a Dask client's cluster (1 when it has none yet)."""
    try:
        return max(1, int(sum(client.nthreads().values())))
    except Exception:  # pragma: no cover - scheduler without workers yet
        return 1


@dataclass
class Failure:
    """A user error raised on a worker, shipped back as plain data (``InputError`` does not unpickle)."""

    kind: str
    message: str
    path: str | None = None
    reason: str | None = None
    line: int | None = None

    @classmethod
    def of(cls, exc: DemcgError) -> Failure:
        if isinstance(exc, InputError):
            return cls("input", str(exc), str(exc.path), exc.reason, exc.line)
        return cls("parameter" if isinstance(exc, ParameterError) else "demcg", str(exc))

    def error(self) -> DemcgError:
        if self.kind == "input" and self.path is not None and self.reason is not None:
            return InputError(self.path, self.reason, self.line)
        if self.kind == "parameter":
            return ParameterError(self.message)
        return DemcgError(self.message)


def unwrap(result: Any) -> Any:
    """A worker task's result, or its :class:`Failure` raised here as the demcg error it was."""
    if isinstance(result, Failure):
        raise result.error()
    return result


def set_numba_threads(n: int | None) -> None:
    """Limit this worker's numba threads to ``n`` (``None``: leave them)."""
    if n is None:
        return
    import numba

    numba.set_num_threads(max(1, min(int(n), int(getattr(numba.config, "NUMBA_NUM_THREADS", 1)))))
