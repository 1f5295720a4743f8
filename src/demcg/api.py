"""The top-level coarse-graining call: snapshots + mesh + kernel -> :class:`~demcg.fields.Fields`."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence, Sized
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

from . import interrupt, parallel
from .errors import ParameterError
from .fields import Fields, check_names, check_sign
from .meshes.reach import check_mesh_reach
from .meshes.uniform import UniformGrid
from .snapshot import Snapshot

if TYPE_CHECKING:
    from .meshes import MeshBase

__all__ = ["coarse_grain", "time_smooth", "CONTACT_MODES", "SCHEDULERS"]

#: contact attributions understood by the meshes' ``deposit``
CONTACT_MODES: tuple[str, ...] = ("line", "contact_point", "particles")
#: named execution back-ends accepted by ``scheduler=`` (also "tcp://HOST:PORT" or a distributed.Client)
SCHEDULERS: tuple[str, ...] = parallel.SCHEDULERS


def _effective_contacts(kernel: Any, contacts: str) -> str:
    """The attribution recorded in the metadata: ``Heaviside(contacts="contact_point")`` binning turns
    "line" into "contact_point" (as the meshes do)."""
    if contacts == "line" and getattr(kernel, "is_binning", False) \
            and getattr(kernel, "contacts", "segment") == "contact_point":
        return "contact_point"
    return contacts


def check_support_and_overlap(mesh: Any, snap: Snapshot, kernel: Any) -> None:
    """Raise :class:`ParameterError` when the fields could only be wrong or empty.

    * the kernel support is wider than a periodic length along an axis the mesh resolves (the engines
      add the images one period away, no further; :class:`~demcg.meshes.uniform.UniformGrid` needs half of it);
    * no particle or contact lies within the kernel support of the mesh's bounding box (non-periodic axes),
      or none is within the kernel's reach of its evaluation points (every field would be zero; see
      :func:`demcg.meshes.reach.check_mesh_reach`).

    :class:`~demcg.meshes.uniform.UniformGrid` does the same checks itself; this covers every other mesh.
    """
    import numpy as np

    c = float(getattr(kernel, "support", 0.0) or 0.0)
    if not np.isfinite(c) or c < 0:
        raise ParameterError(f"kernel support must be a finite length >= 0, got {c!r}")
    avg = tuple(bool(a) for a in getattr(mesh, "averaged", (False, False, False)))
    for k in range(3):
        if snap.dim == 2 and snap.empty_axis == k:
            continue
        if snap.periodic[k] and not avg[k] and c > float(snap.period[k]):
            raise ParameterError(f"kernel support {c:g} m is wider than the periodic length along "
                                 f"{'xyz'[k]} ({float(snap.period[k]):g} m)")
    check_mesh_reach(mesh, snap, kernel)


def _checked_options(mesh: Any, kernel: Any, fields: str | Iterable[str] | None, contacts: str, sign: str,
                     scheduler: Any, exclude_fixed: bool) -> tuple[tuple[str, ...], dict[str, Any]]:
    """Validate the options of :func:`coarse_grain` / :func:`time_smooth`: the field names and the keywords
    every resulting :class:`Fields` takes (kernel, sign, contacts, variables)."""
    names = check_names(fields)
    check_sign(sign)
    if contacts not in CONTACT_MODES:
        raise ParameterError(f"contacts must be one of {', '.join(CONTACT_MODES)}, got {contacts!r}")
    parallel.check_scheduler(scheduler)
    if exclude_fixed and not isinstance(mesh, UniformGrid):
        raise ParameterError(f"exclude_fixed needs a UniformGrid mesh, not a {type(mesh).__name__}")
    if not callable(getattr(mesh, "deposit", None)):
        raise ParameterError(f"mesh must be a demcg mesh (UniformGrid, Mesh, OpenFOAMMesh), got {type(mesh).__name__}")
    common = {"kernel": kernel, "sign": sign, "contacts": _effective_contacts(kernel, contacts), "variables": names}
    return names, common


def _checked(snapshots: Iterable[Snapshot], mesh: Any, kernel: Any) -> Iterator[Snapshot]:
    for snap in snapshots:
        interrupt.check()  # a Ctrl-C a finaliser swallowed ends the series here
        if isinstance(snap, Snapshot):
            check_support_and_overlap(mesh, snap, kernel)
        yield snap


def _progress(snapshots: Iterable[Snapshot], enabled: bool) -> Iterator[Snapshot]:
    if not enabled:
        yield from snapshots
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    total = len(snapshots) if hasattr(snapshots, "__len__") else None  # type: ignore[arg-type]
    columns = (TextColumn("coarse-graining"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("t = {task.fields[time]}"))
    with Progress(*columns, console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task("cg", total=total, time="")
        for snap in snapshots:
            bar.update(task, time=f"{snap.time:g} s")
            yield snap
            bar.advance(task)


@contextmanager
def _progress_bar(enabled: bool, total: int | None) -> Iterator[Callable[[float], None] | None]:
    """A rich progress bar on stderr; yields the per-snapshot callback (``None`` when disabled)."""
    if not enabled:
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    columns = (TextColumn("coarse-graining"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("t = {task.fields[time]}"))
    with Progress(*columns, console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task("cg", total=total, time="")

        def step(t: float) -> None:
            bar.update(task, time=f"{t:g} s")
            bar.advance(task)

        yield step


def coarse_grain(
    snapshot_or_iterable: Snapshot | Iterable[Snapshot],
    mesh: MeshBase,
    kernel: Any,
    fields: str | Iterable[str] | None = None,
    contacts: str = "line",
    sign: str = "tension",
    progress: bool = False,
    scheduler: Any = None,
    standard_errors: bool = True,
    exclude_fixed: bool = False,
) -> Fields:
    """Coarse-grain one snapshot, or time-average a series of them, on ``mesh`` with ``kernel``.

    Parameters
    ----------
    snapshot_or_iterable:
        One :class:`~demcg.snapshot.Snapshot` -> its fields; an iterable of snapshots (e.g.
        ``demcg.read_series(case, "4:5")``) -> the time-averaged fields, computed in one streaming pass
        with bounded memory (the snapshot being deposited and the next one being read ahead, the running
        sums and running moments of the derived fields).
    mesh:
        The evaluation mesh (:class:`~demcg.meshes.MeshBase`: ``UniformGrid``, ``Mesh``, ``OpenFOAMMesh``).
    kernel:
        The coarse-graining function (``Heaviside()``, ``Gaussian(width)``, ``Lucy(radius)``).
    fields:
        Restrict the output variables (names of :data:`demcg.fields.FIELD_NAMES`, a list or a
        comma-separated string); default all.
    contacts:
        Contact attribution: "line" (line integral, default), "contact_point", "particles".
    sign:
        "tension" (Cauchy, default) or "compression" (MercuryCG); ``p`` is compression-positive either way.
    progress:
        Show a rich progress bar on stderr.
    scheduler:
        ``None``/"serial" (this process; a lazy series is read one snapshot ahead in a helper thread),
        "threads", "processes" (temporary local Dask clusters), a Dask scheduler address
        "tcp://HOST:PORT" or a ``distributed.Client``: a series runs as Dask tasks of consecutive
        snapshots whose partial averages are merged in time order (equal to the serial result to
        rounding), and one snapshot on a ``UniformGrid`` is split into spatial blocks. See
        :mod:`demcg.parallel`.
    standard_errors:
        For a series: keep the standard error of every output field (default). ``False`` accumulates
        only the sums (no per-snapshot derivation of the fields, as MercuryCG's ``-timeaverage``): the
        same averaged fields, no ``_se`` variables, less work per snapshot.
    exclude_fixed:
        Treat fixed particles (``Particles.fixed``, e.g. MercuryDPM's rough base) as a boundary, as
        MercuryCG does: they are left out of the particle fields and their contacts with free particles
        count as wall contacts (``UniformGrid`` only; see ``UniformGrid.deposit``).

    Returns
    -------
    Fields
        For a series: fields derived from the averaged sums (as MercuryCG's ``-timeaverage``) with
        ``<name>_se`` standard errors across snapshots (``std(ddof=1)/sqrt(n)``; NaN for one snapshot).
    """
    names, common = _checked_options(mesh, kernel, fields, contacts, sign, scheduler, exclude_fixed)

    if isinstance(snapshot_or_iterable, Snapshot):
        snap = snapshot_or_iterable
        check_support_and_overlap(mesh, snap, kernel)
        for _ in _progress([snap], progress):
            pass
        sums = parallel.deposit(mesh, snap, kernel, contacts=contacts, scheduler=scheduler,
                                exclude_fixed=exclude_fixed)
        return Fields(sums, mesh, times=(snap.time,), dim=snap.dim, empty_axis=snap.empty_axis,
                      n_snapshots=1, metadata=parallel.snapshot_metadata(snap, exclude_fixed), **common)

    if isinstance(snapshot_or_iterable, str | bytes) or not isinstance(snapshot_or_iterable, Iterable):
        raise ParameterError("coarse_grain takes a Snapshot or an iterable of Snapshots "
                             f"(e.g. demcg.read_series(...)), got {type(snapshot_or_iterable).__name__}")

    total = len(snapshot_or_iterable) if isinstance(snapshot_or_iterable, Sized) else None
    if total is None and parallel.is_serial(scheduler):  # a lazy series read here: check each snapshot
        snapshot_or_iterable = _checked(snapshot_or_iterable, mesh, kernel)
    with _progress_bar(progress, total) as step:
        avg, meta = parallel.time_average(snapshot_or_iterable, mesh, kernel, contacts=contacts, sign=sign,
                                          names=names if standard_errors else (), scheduler=scheduler,
                                          on_snapshot=step, exclude_fixed=exclude_fixed)
    return Fields(avg.mean_sums(), mesh, times=avg.times, dim=avg.dim, empty_axis=avg.empty_axis,
                  n_snapshots=avg.n, se=avg.standard_errors(), metadata=meta, **common)


def time_smooth(
    snapshots: Iterable[Snapshot],
    mesh: MeshBase,
    kernel: Any,
    width: float,
    *,
    times: Sequence[float] | None = None,
    every: float | None = None,
    start: float | None = None,
    cutoff: float = 3.0,
    fields: str | Iterable[str] | None = None,
    contacts: str = "line",
    sign: str = "tension",
    progress: bool = False,
    exclude_fixed: bool = False,
    scheduler: Any = None,
) -> Iterator[Fields]:
    """Coarse-grain a series in space and smooth it in time with a Gaussian: one :class:`Fields` per output time.

    The fields at output time t come from the Gaussian-weighted mean of the snapshots' sums,
    ``w_s = exp(-(t_s - t)^2 / (2 width^2))`` for ``|t_s - t| <= cutoff * width``, normalised over the
    snapshots in that window (MercuryCG's ``-timesmooth``; see :class:`~demcg.averaging.TimeSmoother`).
    One pass over the series in time order, the next snapshot read while the current one is deposited.

    Parameters
    ----------
    snapshots:
        The series in time order (e.g. ``demcg.read_series(case, "all")``).
    mesh, kernel, fields, contacts, sign, progress, exclude_fixed:
        As for :func:`coarse_grain`.
    width:
        Standard deviation of the Gaussian in time [s].
    times, every, start:
        Output times [s]: ``times``, or ``start + k every`` (``start``: the first snapshot's time by
        default) up to the last snapshot's time. Neither: the snapshots' own times (a list, tuple or
        :class:`~demcg.parallel.SnapshotSeries` only, whose times are known before reading).
    cutoff:
        Window half-width in units of ``width`` (default 3, as MercuryCG).
    scheduler:
        As for :func:`coarse_grain`: each snapshot on a ``UniformGrid`` is split into spatial blocks run as
        Dask tasks (one cluster or client for the whole series); the snapshots are read and smoothed here,
        in order. Default serial.

    Returns
    -------
    Iterator[Fields]
        In time order, each as soon as no later snapshot can change it. No standard errors; the metadata
        records the smoothing (``time_smoothing``, ``smoothing_width``, ``smoothing_cutoff``) and the
        snapshot times and normalised weights that entered (``smoothing_times``, ``smoothing_weights``).
        Output times with no snapshot within the cutoff give no fields.
    """
    from .averaging import TimeSmoother

    _, common = _checked_options(mesh, kernel, fields, contacts, sign, scheduler, exclude_fixed)
    if isinstance(snapshots, Snapshot | str | bytes) or not isinstance(snapshots, Iterable):
        raise ParameterError("time_smooth takes an iterable of Snapshots in time order "
                             f"(e.g. demcg.read_series(...)), got {type(snapshots).__name__}")
    if times is None and every is None:
        if isinstance(snapshots, list | tuple):
            times = [float(s.time) for s in snapshots]
        elif isinstance(snapshots, parallel.SnapshotSeries):
            times = list(snapshots.times)
        else:
            raise ParameterError("give the output times (times=[...] or every=DT): this series' times are "
                                 "not known before it is read")
    smoother = TimeSmoother(mesh.n_cells, width, times=times, every=every, start=start, cutoff=cutoff)
    total = len(snapshots) if isinstance(snapshots, Sized) else None
    lazy = not isinstance(snapshots, list | tuple)
    info = {"time_smoothing": f"gaussian, width {smoother.width:g} s, cut at {smoother.cutoff:g} widths, "
                              "weights normalised over the snapshots in the window",
            "smoothing_width": smoother.width, "smoothing_cutoff": smoother.cutoff}

    def run() -> Iterator[Fields]:
        meta: dict[str, Any] = {}
        dim: tuple[int, int | None] | None = None

        def emit(outs: list[Any]) -> Iterator[Fields]:
            assert dim is not None
            for sm in outs:
                md = {**meta, **info, "smoothing_times": list(sm.times), "smoothing_weights": list(sm.weights)}
                yield Fields(sm.sums, mesh, times=(sm.time,), dim=dim[0], empty_axis=dim[1],
                             n_snapshots=len(sm.times), metadata=md, **common)

        src = _checked(parallel.prefetched(snapshots) if lazy else snapshots, mesh, kernel)
        with parallel.open_scheduler(scheduler) as client, _progress_bar(progress, total) as step:
            for snap in src:
                if not isinstance(snap, Snapshot):
                    raise ParameterError(f"the series holds a {type(snap).__name__}, not a Snapshot")
                if dim is None:
                    dim = (snap.dim, snap.empty_axis if snap.dim == 2 else None)
                    meta = parallel.snapshot_metadata(snap, exclude_fixed)
                elif (snap.dim, snap.empty_axis if snap.dim == 2 else None) != dim:
                    raise ParameterError(f"cannot smooth a {snap.dim}-D snapshot with {dim[0]}-D ones")
                t = float(snap.time)
                sums = parallel.deposit(mesh, snap, kernel, contacts=contacts, scheduler=client,
                                        exclude_fixed=exclude_fixed)
                del snap
                outs = smoother.add(sums, t)
                del sums
                if step is not None:
                    step(t)
                yield from emit(outs)
        if dim is None:
            raise ParameterError("no snapshots to coarse-grain (the series is empty)")
        yield from emit(smoother.finish())

    return run()
