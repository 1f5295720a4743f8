"""The consumers of :func:`demcg.coarse_grain` and :func:`demcg.time_smooth`: the fields of each snapshot, a time
average, a Gaussian smoothing in time (see :class:`demcg.series.loop.Consumer`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ..fields import Fields
from ..meshes.uniform import UniformGrid
from ..snapshot import Snapshot
from .averaging import SmoothedSums, TimeAverager, TimeSmoother
from .loop import Consumer, Job, SeriesInfo, force_check_metadata, worst_force_check
from .stationarity import Drift

__all__ = ["EachSnapshot", "TimeAverage", "TimeSmoothing"]


class EachSnapshot(Consumer):
    """The :class:`~demcg.fields.Fields` of every snapshot, one output per snapshot (each with its own
    metadata). ``fields_kw``: the keywords every Fields takes (kernel, sign, contacts, variables)."""

    verb = None

    def __init__(self, fields_kw: Mapping[str, Any]) -> None:
        self.fields_kw = dict(fields_kw)

    def single(self, snap: Snapshot, job: Job) -> list[Fields]:
        sums = job.deposit(snap)
        return [Fields(sums, job.mesh, times=(snap.time,), dim=snap.dim, empty_axis=snap.empty_axis, n_snapshots=1,
                       metadata=job.metadata(snap), **self.fields_kw)]


class TimeAverage(Consumer):
    """The :class:`~demcg.series.averaging.TimeAverager` of a series (:attr:`average`, with :attr:`info` of its
    first snapshot). Mergeable: runs of snapshots can be Dask tasks.

    Parameters
    ----------
    sign:
        "tension" or "compression".
    names:
        The derived fields whose standard errors to keep (default all; ``()``: none, and on a UniformGrid every
        snapshot is then deposited into one running sum).
    """

    verb = "average"
    mergeable = True

    def __init__(self, sign: str = "tension", names: Sequence[str] | None = None) -> None:
        self.sign = sign
        self.names = None if names is None else tuple(names)
        self.average: TimeAverager | None = None
        self.info: SeriesInfo | None = None
        self._running: Any = None
        self._times: list[float | None] = []
        #: the bulk motion per snapshot, for :meth:`Drift.check` (is the series stationary?)
        self.drift = Drift()

    def prepare(self, info: SeriesInfo, job: Job) -> None:
        self.info = info
        self.average = TimeAverager(job.mesh.n_cells, dim=info.dim, empty_axis=info.empty_axis, sign=self.sign,
                                    names=self.names)
        if isinstance(job.mesh, UniformGrid) and self.names == () and job.client is None:
            # no standard errors: deposit every snapshot into one running sum (no accumulator to allocate, zero
            # and add per snapshot)
            self._running = job.mesh.accumulator(job.sums)

    def single(self, snap: Snapshot, job: Job) -> tuple[()]:
        assert self.average is not None
        self.drift.add(snap)
        if self._running is not None:
            assert isinstance(job.mesh, UniformGrid)
            # into the running sum without making this snapshot's Sums (mirrored tensor copies) that nothing reads
            job.mesh._accumulate(snap, job.kernel, contacts=job.contacts, out=self._running,
                                 exclude_fixed=job.exclude_fixed, sums=job.sums)
            self._times.append(snap.time)
        else:
            self.average.add(job.deposit(snap), snap.time, dim=snap.dim)
        self._fold(job.metadata(snap))
        return ()

    def _fold(self, meta: dict[str, Any]) -> None:
        """The average's force check: the worst of its snapshots' (:func:`~demcg.series.loop.worst_force_check`)."""
        assert self.info is not None
        if force_check_metadata(meta):
            self.info.metadata.update(worst_force_check(self.info.metadata, meta))

    def close(self, job: Job) -> tuple[()]:
        if self._running is not None and self.average is not None:
            self.average.add_total(self._running.sums(), self._times)
            self._running, self._times = None, []
        return ()

    def merge(self, other: Consumer) -> None:
        assert isinstance(other, TimeAverage)
        self.drift.merge(other.drift)
        if other.average is None:
            return
        if self.average is None:
            self.average, self.info = other.average, other.info
        else:
            self.average.merge(other.average)
            assert other.info is not None
            self._fold(other.info.metadata)

    def merged_times(self) -> list[float]:
        return [] if self.average is None else list(self.average.times)


class TimeSmoothing(Consumer):
    """Gaussian smoothing in time (a :class:`~demcg.series.averaging.TimeSmoother`): one
    :class:`~demcg.fields.Fields` per output time, yielded as soon as no later snapshot can change it.

    Parameters
    ----------
    smoother:
        The smoother (width, output times, cutoff).
    fields_kw:
        The keywords every Fields takes (kernel, sign, contacts, variables).
    """

    verb = "smooth"

    def __init__(self, smoother: TimeSmoother, fields_kw: Mapping[str, Any]) -> None:
        self.smoother = smoother
        self.fields_kw = dict(fields_kw)
        self.info: SeriesInfo | None = None
        self._checks: dict[float, dict[str, Any]] = {}  # force check of each snapshot still in a window
        #: what the metadata of every output records about the smoothing
        self.description: dict[str, Any] = {
            "time_smoothing": f"gaussian, width {smoother.width:g} s, cut at {smoother.cutoff:g} widths, "
                              "weights normalised over the snapshots in the window",
            "smoothing_width": smoother.width, "smoothing_cutoff": smoother.cutoff}

    def prepare(self, info: SeriesInfo, job: Job) -> None:
        self.info = info

    def _metadata(self, sm: SmoothedSums) -> dict[str, Any]:
        """An output's metadata: the first snapshot's, with the worst force check of its window's snapshots."""
        assert self.info is not None
        meta = {k: v for k, v in self.info.metadata.items() if not k.startswith("force_")}
        for t in sm.times:
            meta = worst_force_check(meta, self._checks.get(float(t), {}))
        if sm.times:  # snapshots before this window's first are in no later window
            first = min(float(t) for t in sm.times)
            self._checks = {t: c for t, c in self._checks.items() if t >= first}
        return {**meta, **self.description, "smoothing_times": list(sm.times), "smoothing_weights": list(sm.weights)}

    def _fields(self, outs: list[SmoothedSums], job: Job) -> list[Fields]:
        assert self.info is not None
        return [Fields(sm.sums, job.mesh, times=(sm.time,), dim=self.info.dim, empty_axis=self.info.empty_axis,
                       n_snapshots=len(sm.times), metadata=self._metadata(sm), **self.fields_kw)
                for sm in outs]

    def single(self, snap: Snapshot, job: Job) -> list[Fields]:
        t = float(snap.time)
        self._checks[t] = force_check_metadata(job.metadata(snap))
        return self._fields(self.smoother.add(job.deposit(snap), t), job)

    def close(self, job: Job) -> list[Fields]:
        return self._fields(self.smoother.finish(), job)
