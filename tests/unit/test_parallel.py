"""Dask execution, block-split deposits and prefetching (demcg.series: runner, backends, blocks).

Real data: the bundled OpenFOAM demo chute (src/demcg/data/demo_chute, 4 output times), coarse-grained
serially and on a real ``dask.distributed`` LocalCluster of two single-threaded worker processes on
loopback; the results must agree to 1e-12. Synthetic data (labelled so): random periodic packings with
contacts across the periodic faces and wall contacts, to compare block-split and unsplit deposits
for several kernels and grids.
"""

from __future__ import annotations

import gc
import weakref
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

import demcg
from demcg import series
from demcg.api import coarse_grain
from demcg.engine.sums import SUM_NAMES, Sums
from demcg.errors import InputError, ParameterError
from demcg.fields import Fields
from demcg.kernels import Gaussian, Heaviside, Lucy
from demcg.meshes.uniform import UniformGrid

DEMO = Path(demcg.__file__).parent / "data" / "demo_chute"
TOL = 1e-12


def max_rel_diff(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> float:
    """Largest |a - b| / max|a| over the arrays (NaN where both are NaN counts as equal)."""
    worst = 0.0
    assert set(a) == set(b)
    for k in a:
        x = np.asarray(a[k], dtype=np.float64)
        y = np.asarray(b[k], dtype=np.float64)
        assert x.shape == y.shape, k
        assert np.array_equal(np.isnan(x), np.isnan(y)), f"NaN pattern of {k} differs"
        if not np.isfinite(x).any():
            continue
        scale = float(np.nanmax(np.abs(x))) or 1.0
        base = k[:-3] if k.endswith("_se") else None
        if base in a and np.isfinite(np.asarray(a[base], dtype=np.float64)).any():
            # a standard error is round-off noise where its field is constant (e.g. d_mean of a monodisperse
            # bed): measure it against the field it belongs to
            scale = max(scale, float(np.nanmax(np.abs(np.asarray(a[base], dtype=np.float64)))))
        worst = max(worst, float(np.nanmax(np.abs(x - y))) / scale)
    return worst


def field_arrays(f: Fields) -> dict[str, np.ndarray]:
    out = {n: np.asarray(f[n]) for n in f.variables}
    out.update({f"{n}_se": v for n, v in f.se.items()})
    return out


def sums_arrays(s: Sums) -> dict[str, np.ndarray]:
    return {n: np.asarray(getattr(s, n)) for n in SUM_NAMES}


def demo_grid(snap: demcg.Snapshot) -> UniformGrid:
    # 20 x 50 cells of 2.5 x 5 mm, z (the 15 mm periodic depth) averaged
    return UniformGrid(snap.lower, snap.upper, (20, 50, 1), average=("z",))


@pytest.fixture(autouse=True)
def one_numba_thread() -> Iterator[None]:
    """Deposits here use one numba thread (the machine is shared; the Dask workers do so anyway)."""
    import numba

    n = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(n)


@pytest.fixture(scope="module")
def cluster() -> Iterator[Any]:
    distributed = pytest.importorskip("distributed")
    lc = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None)
    client = distributed.Client(lc)
    try:
        yield client
    finally:
        client.close()
        lc.close()


@pytest.fixture(scope="module")
def demo_serial() -> tuple[demcg.Snapshot, UniformGrid, Gaussian, Fields]:
    first = demcg.read(DEMO, "first")
    grid = demo_grid(first)
    kern = Gaussian(width=0.005)
    return first, grid, kern, coarse_grain(demcg.read_series(DEMO, "all"), grid, kern)


# ------------------------------------------------------------------------------------- Dask, real data
def test_time_smoothing_on_local_cluster_equals_serial(cluster: Any, demo_serial: Any) -> None:
    """Each snapshot split into spatial blocks on the cluster; the smoothed fields equal the serial ones."""
    first, grid, kern, _ = demo_serial
    times = demcg.list_times(DEMO)
    ref = list(demcg.time_smooth(demcg.read_series(DEMO, "all"), grid, kern, 0.3, times=times))
    got = list(demcg.time_smooth(demcg.read_series(DEMO, "all"), grid, kern, 0.3, times=times, scheduler=cluster))
    assert [f.times for f in got] == [f.times for f in ref] and len(got) == len(times)
    for g, r in zip(got, ref, strict=True):
        assert g.metadata == r.metadata
        for name, a in r.sums.as_dict().items():
            b = g.sums.as_dict()[name]
            assert np.abs(b - a).max() <= 1e-12 * max(np.abs(a).max(), 1e-300), name


def test_time_average_on_local_cluster_equals_serial(cluster: Any, demo_serial: Any) -> None:
    first, grid, kern, ref = demo_serial
    assert ref.n_snapshots == 4
    # workers read the files themselves (unstarted read_series generator -> SnapshotSeries)
    got = coarse_grain(demcg.read_series(DEMO, "all"), grid, kern, scheduler=cluster)
    assert got.times == ref.times and got.n_snapshots == 4 and got.metadata == ref.metadata
    assert set(got.se) == set(ref.se) and "sigma_se" not in got.se
    assert max_rel_diff(field_arrays(ref), field_arrays(got)) <= TOL
    # snapshots read here and sent to the workers in chunks of 1 and 3, at most 2 tasks in flight
    snaps = list(demcg.read_series(DEMO, "all"))
    for chunk in (1, 3):
        avg, meta = series.time_average(iter(snaps), grid, kern, names=("p", "rho"), scheduler=cluster,
                                          chunk=chunk, max_in_flight=2)
        assert avg.times == list(ref.times) and avg.n == 4 and meta == ref.metadata
        assert max_rel_diff(sums_arrays(ref.sums), sums_arrays(avg.mean_sums())) <= TOL
        assert max_rel_diff({k: ref.se[k] for k in ("p", "rho")}, avg.standard_errors()) <= TOL
    # the standard errors are not trivial: the snapshots differ
    assert np.nanmax(ref.se["p"]) > 0


def test_block_split_single_snapshot_on_cluster_equals_unsplit(cluster: Any, demo_serial: Any) -> None:
    first, grid, kern, _ = demo_serial
    ref = coarse_grain(first, grid, kern)
    got = coarse_grain(first, grid, kern, scheduler=cluster)
    assert max_rel_diff(field_arrays(ref), field_arrays(got)) <= TOL
    blocks = series.deposit_blocks(grid, first, kern, scheduler=cluster, n_blocks=5)
    assert max_rel_diff(sums_arrays(ref.sums), sums_arrays(blocks)) <= TOL
    # the mass in the grid is the particles' mass to within the point-mode Riemann sum and the kernel
    # mass beyond y = 0 of the particles on the chute base (x is periodic)
    np.testing.assert_allclose(blocks.mass.sum() * grid.cell_volume()[0], first.particles.mass.sum(), rtol=0.01)


def test_worker_errors_come_back_as_demcg_errors(cluster: Any, tmp_path: Path) -> None:
    first = demcg.read(DEMO, "first")
    grid = demo_grid(first)
    sel = demcg.read_series(DEMO, "4.25,4.5")
    sel.times = [4.25, 99.0]  # a time that does not exist: the worker's reader fails
    with pytest.raises(InputError, match="99"):
        coarse_grain(sel, grid, Gaussian(width=0.005), scheduler=cluster)


def test_cli_profile_on_dask_address_matches_serial(cluster: Any, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    from demcg.cli import main

    out_s, out_d = tmp_path / "serial.csv", tmp_path / "dask.csv"
    common = [str(DEMO), "--axis", "y", "--bins", "25", "--width", "0.004", "--times", "all", "-q"]
    assert main(["profile", *common, "-o", str(out_s)]) == 0
    assert main(["profile", *common, "-o", str(out_d), "--scheduler", cluster.scheduler.address]) == 0
    a, b = pd.read_csv(out_s, comment="#"), pd.read_csv(out_d, comment="#")
    assert list(a.columns) == list(b.columns) and "p_se" in a.columns and len(a) == 25
    assert max_rel_diff({c: a[c].to_numpy() for c in a.columns}, {c: b[c].to_numpy() for c in b.columns}) <= TOL
    assert main(["profile", *common, "-o", str(out_d), "--scheduler", "dask"]) == 2
    assert "scheduler" in capsys.readouterr().err


# ------------------------------------------------------------------------------------- block split, synthetic
def synthetic_packing(n: int = 400, seed: int = 1, dim: int = 3) -> demcg.Snapshot:
    """Synthetic: random spheres in a box periodic in x and y, contacts between near neighbours
    (some across the periodic faces), random forces, and wall contacts at the z = 0 floor."""
    rng = np.random.default_rng(seed)
    L = np.array([0.1, 0.08, 0.05])
    pos = rng.uniform(0.0, 1.0, (n, 3)) * L
    if dim == 2:
        pos[:, 2] = 0.0025
        L[2] = 0.005
    d = rng.uniform(0.004, 0.006, n)
    delta = pos[:, None, :] - pos[None, :, :]
    for k in (0, 1):
        delta[..., k] -= L[k] * np.round(delta[..., k] / L[k])
    dist = np.linalg.norm(delta, axis=2)
    i, j = np.nonzero(np.triu(dist < 0.009, 1))
    low = np.flatnonzero(pos[:, 2] < 0.004)
    wp = pos[low].copy()
    wp[:, 2] = 0.0
    return demcg.Snapshot.from_arrays(
        pos, d, density=2500.0, velocity=rng.normal(size=(n, 3)), contact_i=i, contact_j=j,
        contact_force=rng.normal(size=(i.size, 3)), wall_i=low, wall_force=rng.normal(size=(low.size, 3)),
        wall_point=wp, bounds=[[0, 0, 0], L], periodic=(True, True, False), dim=dim,
        empty_axis=2 if dim == 2 else None)


KERNELS = [Gaussian(width=0.004), Gaussian(width=0.004, mode="cell"), Lucy(radius=0.01), Heaviside(),
           Gaussian(width=0.004, mercury_compatible=True)]


CASES = [(k, lay) for k in KERNELS for lay in ("3d", "xy map")] + [
    (KERNELS[0], "z profile"), (KERNELS[1], "x profile"), (KERNELS[3], "z profile"), (KERNELS[4], "x profile")]


@pytest.mark.parametrize(("kernel", "layout"), CASES, ids=lambda c: getattr(c, "name", c))
def test_block_split_equals_unsplit_synthetic(kernel: Any, layout: str) -> None:
    snap = synthetic_packing()
    lo, hi = np.array([0.0, 0.0, -0.005]), np.array([0.1, 0.08, 0.05])
    grid = {"3d": UniformGrid(lo, hi, (25, 16, 11)),
            "xy map": UniformGrid(lo, hi, (40, 32, 1), average="z"),
            "z profile": UniformGrid(lo, hi, (1, 1, 22), average="xy"),
            "x profile": UniformGrid(lo, hi, (30, 1, 1), average="yz")}[layout]
    ref = grid.deposit(snap, kernel)
    assert abs(ref.contact_stress).max() > 0 and abs(ref.wall_stress).max() > 0
    for nb in (2, 5):
        got = series.deposit_blocks(grid, snap, kernel, n_blocks=nb)
        assert max_rel_diff(sums_arrays(ref), sums_arrays(got)) <= TOL, nb


def test_block_split_along_each_axis_2d_snapshot_and_partial_grid() -> None:
    snap = synthetic_packing(dim=2, seed=3)
    grid = UniformGrid.from_snapshot(snap, shape=(30, 24))
    k = Lucy(radius=0.008)
    ref = grid.deposit(snap, k)
    for ax in (0, 1):
        got = series.deposit_blocks(grid, snap, k, n_blocks=4, axis=ax)
        assert max_rel_diff(sums_arrays(ref), sums_arrays(got)) <= TOL
    with pytest.raises(ParameterError, match="averaged"):
        series.deposit_blocks(grid, snap, k, axis=2)
    # a grid covering part of the domain: blocks far from every particle still come out right (zeros)
    snap3 = synthetic_packing(seed=4)
    part = UniformGrid([0.02, -0.01, 0.0], [0.07, 0.03, 0.06], (20, 8, 6))
    g = Gaussian(width=0.003)
    assert max_rel_diff(sums_arrays(part.deposit(snap3, g)),
                        sums_arrays(series.deposit_blocks(part, snap3, g, n_blocks=6))) <= TOL


def test_block_split_with_empty_blocks() -> None:
    """Synthetic: particles only in x < 0.04 of a 0.1 m grid: some blocks hold no particle, some only
    halo particles beyond the kernel's reach (the engine's overlap check would reject those blocks)."""
    snap = synthetic_packing(seed=7)
    keep = np.flatnonzero(snap.particles.position[:, 0] < 0.04)
    sub = series.split_snapshot(snap, 0, 0.0, 0.04, 0.0)
    assert sub.particles.n >= keep.size
    grid = UniformGrid([0, 0, 0], [0.1, 0.08, 0.05], (40, 4, 4))
    g = Gaussian(width=0.002)
    lone = demcg.Snapshot.from_arrays(snap.particles.position[keep], snap.particles.diameter[keep],
                                      mass=snap.particles.mass[keep], bounds=snap.bounds, periodic=(False, True, False))
    ref = grid.deposit(lone, g)
    got = series.deposit_blocks(grid, lone, g, n_blocks=8)
    assert np.all(ref.mass.reshape(40, 4, 4)[-10:] == 0) and ref.mass.max() > 0
    assert max_rel_diff(sums_arrays(ref), sums_arrays(got)) <= TOL


def test_split_snapshot_keeps_every_contact_of_halo_particles() -> None:
    snap = synthetic_packing(seed=5)
    sub = series.split_snapshot(snap, 0, 0.0, 0.01, 0.006)
    assert 0 < sub.particles.n < snap.particles.n and 0 < sub.contacts.n < snap.contacts.n
    x = sub.particles.position[:, 0]
    near = (x <= 0.016) | (x >= 0.1 - 0.006)  # within the halo, periodic image included
    ids = set(sub.particles.id[near].tolist())
    full_z = {int(pid): 0 for pid in ids}
    for a, b in zip(snap.particles.id[snap.contacts.i], snap.particles.id[snap.contacts.j], strict=True):
        for q in (int(a), int(b)):
            if q in full_z:
                full_z[q] += 1
    sub_z = {int(pid): 0 for pid in ids}
    for a, b in zip(sub.particles.id[sub.contacts.i], sub.particles.id[sub.contacts.j], strict=True):
        for q in (int(a), int(b)):
            if q in sub_z:
                sub_z[q] += 1
    assert sub_z == full_z
    sub.validate()  # indices renumbered consistently
    np.testing.assert_allclose(sub.contacts.branch,
                               demcg.snapshot.minimum_image(sub.particles.position[sub.contacts.i]
                                                            - sub.particles.position[sub.contacts.j],
                                                            snap.period, snap.periodic), atol=1e-15)


def test_block_split_serial_scheduler_and_other_meshes() -> None:
    snap = synthetic_packing(seed=6)
    grid = UniformGrid([0, 0, 0], [0.1, 0.08, 0.05], (20, 16, 10))
    with pytest.raises(ParameterError, match="UniformGrid"):
        series.deposit_blocks(object(), snap, Gaussian(width=0.004))
    with pytest.raises(ParameterError, match="scheduler"):
        series.deposit_blocks(grid, snap, Gaussian(width=0.004), scheduler="mpi")


# ------------------------------------------------------------------------------------- prefetch, serial path
def test_prefetch_bounded_memory_order_and_errors() -> None:
    snaps_alive: list[weakref.ref[demcg.Snapshot]] = []

    def reading() -> Iterator[demcg.Snapshot]:
        for k in range(4):
            gc.collect()
            alive = sum(r() is not None for r in snaps_alive)
            assert alive <= 1, f"{alive} older snapshots alive while reading the next one"
            s = synthetic_packing(n=50, seed=k)
            s.time = float(k)
            snaps_alive.append(weakref.ref(s))
            yield s
            del s

    times = [s.time for s in series.prefetched(reading())]
    assert times == [0.0, 1.0, 2.0, 3.0]

    def broken() -> Iterator[demcg.Snapshot]:
        yield synthetic_packing(n=50)
        raise InputError("case/1", "truncated file")

    grid = UniformGrid([0, 0, 0], [0.1, 0.08, 0.05], (5, 4, 3))
    with pytest.raises(InputError, match="truncated"):
        coarse_grain(broken(), grid, Gaussian(width=0.004))


def test_prefetch_and_serial_equal_and_scheduler_validation() -> None:
    snaps = [synthetic_packing(n=120, seed=k) for k in range(3)]
    for k, s in enumerate(snaps):
        s.time = float(k)
    grid = UniformGrid([0, 0, 0], [0.1, 0.08, 0.05], (10, 8, 5))
    k = Gaussian(width=0.004)
    a = coarse_grain(list(snaps), grid, k)  # a list: no prefetch thread
    b = coarse_grain(iter(snaps), grid, k)  # an iterator: prefetched
    assert max_rel_diff(field_arrays(a), field_arrays(b)) == 0.0
    # partial averages merged (what Dask tasks return) equal the one-pass average
    whole, _ = series.time_average(snaps, grid, k)
    first, _ = series.time_average(snaps[:1], grid, k)
    rest, _ = series.time_average(snaps[1:], grid, k)
    first.merge(rest)
    assert first.times == whole.times == [0.0, 1.0, 2.0]
    assert max_rel_diff(sums_arrays(whole.mean_sums()), sums_arrays(first.mean_sums())) <= 1e-15
    assert max_rel_diff(whole.standard_errors(), first.standard_errors()) <= TOL
    assert np.nanmax(whole.standard_errors()["rho"]) > 0
    for bad in ("dask", "mpi://x", 3):
        with pytest.raises(ParameterError, match="scheduler"):
            coarse_grain(snaps[0], grid, k, scheduler=bad)
    for ok in (None, "serial", "threads", "processes", "tcp://127.0.0.1:8786"):
        series.check_scheduler(ok)
    with pytest.raises(ParameterError, match="cannot connect"):
        with series.open_scheduler("tcp://127.0.0.1:9", timeout=1.0):
            pass
