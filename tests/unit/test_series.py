"""The one series loop (demcg.series): what read_series returns, the progress count, the checks, the metadata,
Ctrl-C, resuming, and that every public call goes through it.

Real data: the bundled OpenFOAM demo chute (4 output times). Synthetic data (labelled so): a few particles in
a box, where the expected outcome (a refusal, a count) is known without computing.
"""

from __future__ import annotations

import pickle
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import demcg
from demcg import interrupt, series
from demcg.analysis.rheology import RheologyFields, coarse_grain_rheology
from demcg.analysis.widthscan import scan_widths
from demcg.api import coarse_grain_each
from demcg.errors import ParameterError
from demcg.kernels import Gaussian
from demcg.meshes.uniform import UniformGrid
from demcg.readers import SnapshotSeries

DEMO = Path(demcg.__file__).parent / "data" / "demo_chute"


def demo_grid() -> UniformGrid:
    first = demcg.read(DEMO, "first")
    return UniformGrid(first.lower, first.upper, (10, 25, 1), average=("z",))


def two_particles(t: float, dim: int = 3, shift: float = 0.0) -> demcg.Snapshot:
    """Synthetic: two spheres in a 0.1 m box (moved by ``shift`` along x), at time ``t``."""
    pos = np.array([[0.02, 0.05, 0.05], [0.07, 0.05, 0.05]]) + [shift, 0.0, 0.0]
    if dim == 2:
        pos[:, 2] = 0.0
    return demcg.Snapshot.from_arrays(pos, 0.004, density=2500.0, bounds=[[shift, 0, 0], [0.1 + shift, 0.1, 0.1]],
                                      dim=dim, empty_axis=2 if dim == 2 else None, time=t)


# ------------------------------------------------------------------------------------------ SnapshotSeries
def test_read_series_is_an_iterator_that_knows_its_times() -> None:
    s = demcg.read_series(DEMO, "4.5:5")
    assert isinstance(s, SnapshotSeries) and s.format == "openfoam" and s.times == [4.5, 4.75, 5.0]
    assert len(s) == 3 and not s.started and iter(s) is s
    a = next(s)
    assert a.time == pytest.approx(4.5, rel=1e-9) and s.started and len(s) == 2 and s.remaining == [4.75, 5.0]
    # pickles as its description: the remaining times, by absolute path, no snapshot
    copy = pickle.loads(pickle.dumps(s))
    assert copy.times == [4.75, 5.0] and copy.path == DEMO.absolute() and not copy.started
    assert [x.time for x in copy] == pytest.approx([4.75, 5.0], rel=1e-9)
    part = s.part([5.0])
    assert [x.time for x in part] == pytest.approx([5.0], rel=1e-9) and len(s) == 2  # a fresh reader: s is untouched
    assert s.read(4.75).time == pytest.approx(4.75, rel=1e-9)
    assert [x.time for x in s] == pytest.approx([4.75, 5.0], rel=1e-9) and len(s) == 0 and next(s, None) is None
    t = demcg.read_series(DEMO, "all")
    t.close()
    assert list(t) == [] and len(t) == 0
    first = demcg.read(DEMO, "first")
    u = SnapshotSeries(DEMO, "all", first=first)
    assert next(u) is first and [x.time for x in u] == pytest.approx([4.5, 4.75, 5.0], rel=1e-9)
    v = demcg.read_series(DEMO, "all")
    head = v.peek()
    assert v.peek() is head and len(v) == 4 and not v.started  # peeking reads, but does not consume
    assert next(v) is head and len(v) == 3 and v.started
    with pytest.raises(demcg.InputError, match="99"):
        demcg.read_series(DEMO, [99.0])  # the selection is checked when the series is made


# ------------------------------------------------------------------------------------------ progress
@pytest.fixture
def bars(monkeypatch: pytest.MonkeyPatch) -> list[dict[str, Any]]:
    """Record every progress bar of the runner: its total, label and the times it was advanced by."""
    made: list[dict[str, Any]] = []

    @contextmanager
    def fake(enabled: bool, total: int | None, label: str = "coarse-graining") -> Iterator[Any]:
        rec: dict[str, Any] = {"enabled": enabled, "total": total, "label": label, "steps": []}
        made.append(rec)
        yield rec["steps"].append if enabled else None

    monkeypatch.setattr(series.runner, "progress_bar", fake)
    return made


def test_one_progress_bar_with_the_known_count(bars: list[dict[str, Any]]) -> None:
    grid = demo_grid()
    k = Gaussian(0.005)
    demcg.coarse_grain(demcg.read_series(DEMO, "all"), grid, k, progress=True)
    list(demcg.time_smooth(demcg.read_series(DEMO, "all"), grid, k, 0.3, progress=True))
    coarse_grain_rheology(demcg.read_series(DEMO, "4.75:5"), grid, Gaussian(0.0025, cutoff=5.0), progress=True)
    demcg.coarse_grain(iter(list(demcg.read_series(DEMO, "4.5:5"))), grid, k, progress=True)  # length unknown
    demcg.coarse_grain(demcg.read(DEMO, "latest"), grid, k, progress=True)
    assert [(b["total"], len(b["steps"])) for b in bars] == [(4, 4), (4, 4), (2, 2), (None, 3), (1, 1)]
    assert bars[0]["steps"] == pytest.approx([4.25, 4.5, 4.75, 5.0], rel=1e-9)
    assert bars[2]["label"] == "coarse-graining (+ gradients)"


def test_the_cli_bars_know_the_count(bars: list[dict[str, Any]], tmp_path: Path) -> None:
    """The commands hand the series on whole (the first snapshot peeked, not chained): the bar counts to 4."""
    from demcg.cli import main

    assert main(["profile", str(DEMO), "-o", str(tmp_path / "p.csv"), "--bins", "10", "-w", "1d", "-t", "all"]) == 0
    assert main(["rheology", str(DEMO), "-o", str(tmp_path / "r.csv"), "--bins", "20", "-w", "0.5d"]) == 0
    assert [(b["total"], len(b["steps"])) for b in bars] == [(4, 4), (4, 4)]


# ------------------------------------------------------------------------------------------ checks
def test_every_call_checks_each_snapshot_against_the_mesh() -> None:
    """Synthetic: particles 1 m away from a VTK mesh (no built-in check): refused by every call, lists too."""
    import pyvista as pv

    mesh = demcg.Mesh(pv.ImageData(dimensions=(3, 3, 3), spacing=(0.05, 0.05, 0.05)).cast_to_unstructured_grid())
    far = [two_particles(0.0, shift=1.0), two_particles(1.0, shift=1.0)]
    k = Gaussian(0.004)
    calls = [lambda: demcg.coarse_grain(far, mesh, k), lambda: demcg.coarse_grain(far[0], mesh, k),
             lambda: list(demcg.time_smooth(far, mesh, k, 1.0)), lambda: coarse_grain_rheology(far, mesh, Gaussian(0.004, cutoff=5.0)),
             lambda: list(coarse_grain_each(far, mesh, k))]
    for call in calls:
        with pytest.raises(ParameterError, match="does not overlap"):
            call()
    near = [two_particles(0.0), two_particles(1.0)]  # y = 0.05, the cell centres' y 0.025 and 0.075:
    assert demcg.coarse_grain(near, mesh, Gaussian(0.01)).n_snapshots == 2  # a kernel that reaches them
    with pytest.raises(ParameterError, match="along y"):  # the support 0.012 m does not (every field 0)
        demcg.coarse_grain(near, mesh, k)


def test_mixed_dimensions_and_non_snapshots_are_refused() -> None:
    """Synthetic: a 2-D snapshot after a 3-D one; a string in the series; an empty series."""
    grid = UniformGrid([0, 0, 0], [0.1, 0.1, 0.1], (4, 5, 1), average="z")  # a y centre at the particles'
    k = Gaussian(0.004)
    mixed = [two_particles(0.0), two_particles(1.0, dim=2)]
    with pytest.raises(ParameterError, match="cannot average a 2-D snapshot with 3-D ones"):
        demcg.coarse_grain(mixed, grid, k)
    with pytest.raises(ParameterError, match="cannot smooth a 2-D snapshot with 3-D ones"):
        list(demcg.time_smooth(mixed, grid, k, 1.0))
    with pytest.raises(ParameterError, match="cannot average"):
        coarse_grain_rheology(mixed, grid, Gaussian(0.004, cutoff=5.0))
    assert len(list(coarse_grain_each(mixed, grid, k))) == 2  # independent snapshots
    with pytest.raises(ParameterError, match="holds a str"):
        demcg.coarse_grain([two_particles(0.0), "x"], grid, k)  # type: ignore[list-item]
    with pytest.raises(ParameterError, match="series is empty"):
        demcg.coarse_grain([], grid, k)
    with pytest.raises(ParameterError, match="series is empty"):
        coarse_grain_rheology([], grid, Gaussian(0.004, cutoff=5.0))


# ------------------------------------------------------------------------------------------ metadata
def test_the_same_metadata_from_every_call() -> None:
    """The first snapshot's source, format and unit system, and how fixed particles were treated (rheology
    had no fixed_particles before the series loop); the reader's force check: the snapshot's, or the worst of
    an average's snapshots."""
    grid = UniformGrid([0, 0, 0], [0.05, 0.15, 0.015], (1, 30, 1), average=("x", "z"))
    k = Gaussian(0.0025, cutoff=5.0)
    first = demcg.read(DEMO, "first")
    want = {"source": first.source, "format": "openfoam", "fixed_particles": "particles", "unit_system": "si"}
    avg = demcg.coarse_grain(demcg.read_series(DEMO, "all"), grid, k)
    sm = next(demcg.time_smooth(demcg.read_series(DEMO, "all"), grid, k, 0.3))
    rh = coarse_grain_rheology(demcg.read_series(DEMO, "all"), grid, k)
    one = demcg.coarse_grain(first, grid, k)
    # a time average also records whether its series is stationary (the same verdict from both averages)
    assert avg.metadata == rh.metadata and avg.metadata["stationary"] == 1
    force = {k for k in avg.metadata if k.startswith("force_")}  # the reader's force check (OpenFOAM)
    assert force and {k for k in one.metadata if k.startswith("force_")} == force
    drift = {k for k in avg.metadata if k == "stationary" or k.startswith("drift_")}
    assert {k: v for k, v in avg.metadata.items() if k not in force | drift} == want
    assert {k: v for k, v in one.metadata.items() if k not in force} == want
    assert {k: v for k, v in rh.metadata.items() if k not in force | drift} == want
    assert {key: sm.metadata[key] for key in want} == want and sm.metadata["smoothing_width"] == 0.3
    # one snapshot: its own check; an average: the worst over its snapshots (the same for every average)
    assert all(one.metadata[k] == first.metadata[k] for k in force)
    assert all(avg.metadata[k] == rh.metadata[k] for k in force)
    worst = max(s.metadata["force_check_force"] for s in demcg.read_series(DEMO, "all"))
    assert avg.metadata["force_check_force"] == worst >= one.metadata["force_check_force"]


# ------------------------------------------------------------------------------------------ Ctrl-C, resume
def test_a_pending_ctrl_c_stops_every_loop_before_the_first_deposit(monkeypatch: pytest.MonkeyPatch) -> None:
    grid = UniformGrid([0, 0, 0], [0.1, 0.1, 0.1], (4, 4, 4))
    deposits: list[int] = []
    real = UniformGrid.deposit
    monkeypatch.setattr(UniformGrid, "deposit", lambda self, *a, **kw: deposits.append(1) or real(self, *a, **kw))
    snaps = [two_particles(0.0), two_particles(1.0)]
    k = Gaussian(0.004)
    interrupt._pending.set()
    try:
        for call in (lambda: demcg.coarse_grain(snaps, grid, k), lambda: list(demcg.time_smooth(snaps, grid, k, 1.0)),
                     lambda: coarse_grain_rheology(snaps, grid, Gaussian(0.004, cutoff=5.0)),
                     lambda: scan_widths(snaps, [0.004, 0.006, 0.008], axis="x", d=0.004, names=("rho",))):
            with pytest.raises(KeyboardInterrupt):
                call()
    finally:
        interrupt._pending.clear()
    assert deposits == []


def test_resume_skips_the_snapshots_already_done() -> None:
    grid = demo_grid()
    k = Gaussian(0.005)
    def done(snap: demcg.Snapshot) -> str | None:
        return "earlier/fields_4.5.vti" if abs(snap.time - 4.5) < 1e-9 else None

    got = list(coarse_grain_each(demcg.read_series(DEMO, "all"), grid, k, resume=done))
    assert [type(g).__name__ for g in got] == ["Fields", "Skipped", "Fields", "Fields"]
    assert isinstance(got[1], series.Skipped) and got[1].done == "earlier/fields_4.5.vti"
    assert got[1].time == pytest.approx(4.5, rel=1e-9)
    for g in (got[0], got[2], got[3]):
        ref = demcg.coarse_grain(demcg.read(DEMO, g.times[0]), grid, k)
        for name, a in ref.sums.as_dict().items():
            assert np.array_equal(a, g.sums.as_dict()[name]), name
        assert g.metadata == ref.metadata


def test_dask_tasks_need_a_mergeable_consumer() -> None:
    with pytest.raises(ParameterError, match="cannot run as Dask tasks"):
        series.backends.run_snapshot_tasks(object(), [], series.EachSnapshot({}), series.Job(demo_grid(), None))


def test_time_smooth_takes_the_times_of_read_series() -> None:
    grid = demo_grid()
    out = list(demcg.time_smooth(demcg.read_series(DEMO, "all"), grid, Gaussian(0.005), 0.3))
    assert [f.times[0] for f in out] == demcg.list_times(DEMO)
    it = iter(list(demcg.read_series(DEMO, "all")))
    with pytest.raises(ParameterError, match="give the output times"):
        demcg.time_smooth(it, grid, Gaussian(0.005), 0.3)


def test_rheology_result_type() -> None:
    grid = UniformGrid([0, 0, 0], [0.05, 0.15, 0.015], (1, 30, 1), average=("x", "z"))
    r = coarse_grain_rheology(demcg.read_series(DEMO, "4.75:5"), grid, Gaussian(0.0025, cutoff=5.0))
    assert isinstance(r, RheologyFields) and isinstance(r, demcg.Fields)
    assert r.method == "analytic" and r.n_snapshots == 2 and set(r.rheology_se) == {"gamma_dot", "I", "mu"}
    plain = demcg.coarse_grain(demcg.read_series(DEMO, "4.75:5"), grid, Gaussian(0.0025, cutoff=5.0))
    assert not hasattr(plain, "gradients") and not hasattr(plain, "rheology_se") and not hasattr(plain, "rheology")
    for name in plain.variables:  # the same fields as coarse_grain's
        assert np.array_equal(r[name], plain[name], equal_nan=True), name
    # the gradient sums' density is the engine's (same kernel, same cells)
    assert r.gradients is not None
    assert np.max(np.abs(r.gradients.rho - r["rho"])) <= 1e-12 * r["rho"].max()
