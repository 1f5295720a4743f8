"""The top-level coarse-graining call: snapshots + mesh + kernel -> :class:`~demcg.fields.Fields`."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import TYPE_CHECKING, Any

from .averaging import TimeAverager
from .errors import ParameterError
from .fields import Fields, check_names, check_sign
from .snapshot import Snapshot

if TYPE_CHECKING:
    from .meshes import MeshBase

__all__ = ["coarse_grain", "CONTACT_MODES", "SCHEDULERS"]

#: contact attributions understood by the meshes' ``deposit``
CONTACT_MODES: tuple[str, ...] = ("line", "contact_point", "particles")
#: execution back-ends accepted by ``scheduler=`` (Dask comes later)
SCHEDULERS: tuple[str, ...] = ("serial",)


def _check_scheduler(scheduler: Any) -> None:
    if scheduler is None or scheduler == "serial":
        return
    raise ParameterError(f"scheduler {scheduler!r} is not supported yet; use None or 'serial'")


def _effective_contacts(kernel: Any, contacts: str) -> str:
    """The attribution recorded in the metadata: ``Heaviside(contacts="contact_point")`` binning turns
    "line" into "contact_point" (as the meshes do)."""
    if contacts == "line" and getattr(kernel, "is_binning", False) \
            and getattr(kernel, "contacts", "segment") == "contact_point":
        return "contact_point"
    return contacts


def _metadata(snap: Snapshot) -> dict[str, Any]:
    return {"source": snap.source, "format": snap.format}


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


def coarse_grain(
    snapshot_or_iterable: Snapshot | Iterable[Snapshot],
    mesh: MeshBase,
    kernel: Any,
    fields: str | Iterable[str] | None = None,
    contacts: str = "line",
    sign: str = "tension",
    progress: bool = False,
    scheduler: Any = None,
) -> Fields:
    """Coarse-grain one snapshot, or time-average a series of them, on ``mesh`` with ``kernel``.

    Parameters
    ----------
    snapshot_or_iterable:
        One :class:`~demcg.snapshot.Snapshot` -> its fields; an iterable of snapshots (e.g.
        ``demcg.read_series(case, "4:5")``) -> the time-averaged fields, computed in one streaming pass
        with bounded memory (one snapshot, the running sums and running moments of the derived fields).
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
        Execution hook: only ``None``/"serial" for now (Dask is planned); anything else raises
        :class:`~demcg.errors.ParameterError`.

    Returns
    -------
    Fields
        For a series: fields derived from the averaged sums (as MercuryCG's ``-timeaverage``) with
        ``<name>_se`` standard errors across snapshots (``std(ddof=1)/sqrt(n)``; NaN for one snapshot).
    """
    names = check_names(fields)
    check_sign(sign)
    if contacts not in CONTACT_MODES:
        raise ParameterError(f"contacts must be one of {', '.join(CONTACT_MODES)}, got {contacts!r}")
    _check_scheduler(scheduler)
    if not callable(getattr(mesh, "deposit", None)):
        raise ParameterError(f"mesh must be a demcg mesh (UniformGrid, Mesh, OpenFOAMMesh), got {type(mesh).__name__}")
    common = {"kernel": kernel, "sign": sign, "contacts": _effective_contacts(kernel, contacts),
              "variables": names}

    if isinstance(snapshot_or_iterable, Snapshot):
        snap = snapshot_or_iterable
        for _ in _progress([snap], progress):
            pass
        sums = mesh.deposit(snap, kernel, contacts=contacts)
        return Fields(sums, mesh, times=(snap.time,), dim=snap.dim, empty_axis=snap.empty_axis,
                      n_snapshots=1, metadata=_metadata(snap), **common)

    if isinstance(snapshot_or_iterable, str | bytes) or not isinstance(snapshot_or_iterable, Iterable):
        raise ParameterError("coarse_grain takes a Snapshot or an iterable of Snapshots "
                             f"(e.g. demcg.read_series(...)), got {type(snapshot_or_iterable).__name__}")

    avg: TimeAverager | None = None
    meta: dict[str, Any] = {}
    for snap in _progress(snapshot_or_iterable, progress):
        if not isinstance(snap, Snapshot):
            raise ParameterError(f"the series holds a {type(snap).__name__}, not a Snapshot")
        if avg is None:
            meta = _metadata(snap)  # keep no reference to the snapshot itself (bounded memory)
            avg = TimeAverager(mesh.n_cells, dim=snap.dim, empty_axis=snap.empty_axis, sign=sign, names=names)
        avg.add(mesh.deposit(snap, kernel, contacts=contacts), snap.time, dim=snap.dim)
    if avg is None:
        raise ParameterError("no snapshots to coarse-grain (the series is empty)")
    return Fields(avg.mean_sums(), mesh, times=avg.times, dim=avg.dim, empty_axis=avg.empty_axis,
                  n_snapshots=avg.n, se=avg.standard_errors(), metadata=meta, **common)
