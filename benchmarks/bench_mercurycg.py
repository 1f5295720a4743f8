"""demcg vs MercuryCG's recorded timing on the MercuryDPM chute (shared/data/mercury/chute).

MercuryCG (README.txt and cglogs/ there): ``-stattype XYZ -function Gauss -w 0.5`` on an 80 x 40 x 64 grid
over [0,20] x [0,10] x [-2,14] (204800 cells), ``-timeaverage`` over 71 snapshots of 2296 particles
(~1500 contacts each): 23.5 s user time, i.e. 0.33 s per snapshot (reading the text files included).

demcg runs the same grid and kernel (``Gaussian(0.5)``, cut at 3w) on the 6 snapshots stored there,
cycled to 71 snapshots (the same 6 in memory, or read again from the files), after a warm-up run (numba
cache warm, no JIT). Each configuration runs in a fresh process with ``NUMBA_NUM_THREADS`` = 1 or 2; the
2-worker Dask run (``scheduler="processes"``, workers read the files themselves) is timed as well.

Reported per snapshot, as CPU time (user + system of the process and its threads, comparable to
MercuryCG's user time) and wall time:

* ``read``: ``demcg.read_series`` of the .data/.fstat blocks;
* ``deposit``: ``grid.deposit`` (the compiled engine) with all 2296 particles, and with the 296 fixed base
  particles excluded (``exclude_fixed=True``, what MercuryCG evaluates);
* ``average``: ``coarse_grain`` of the in-memory list (deposit + running sums + standard errors of every
  derived field across snapshots; MercuryCG computes no standard errors);
* ``pipeline``: ``coarse_grain(read_series(...))``, reading included, with standard errors;
* ``pipeline, no SEs``: the same with ``standard_errors=False`` (only the running sums, as MercuryCG's
  ``-timeaverage``, which computes no standard errors) and ``exclude_fixed=True`` (the fixed base as a
  boundary, as MercuryCG: "Fixed particles are not counted" in its fields): the like-for-like number.

Usage::

    python benchmarks/bench_mercurycg.py                 # 1 and 2 numba threads, Dask 2 workers
    python benchmarks/bench_mercurycg.py --snapshots 12 --no-dask
    python benchmarks/bench_mercurycg.py --data /path/to/mercury/chute

Exits 0 with a message when the shared data is missing. The machine is shared: the load average
(``uptime``) is printed next to the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

DEFAULT_DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "mercury" / "chute"
LOWER, UPPER, SHAPE = (0.0, 0.0, -2.0), (20.0, 10.0, 14.0), (80, 40, 64)
WIDTH = 0.5


def mercury_reference(data: Path) -> tuple[float, int]:
    """MercuryCG's XYZ Gauss w0.5 80x40x64 -timeaverage user time [s] and snapshot count, from README.txt."""
    seconds, count = 23.5, 71
    readme = data / "README.txt"
    if readme.is_file():
        text = readme.read_text()
        m = re.search(r"XYZ Gauss w0\.5, 80x40x64 = 204800 points, -timeaverage:\s*([0-9.]+) s user", text)
        if m:
            seconds = float(m.group(1))
        m = re.search(r"complete run \((\d+) snapshots", text)
        if m:
            count = int(m.group(1))
    return seconds, count


def load() -> str:
    try:
        return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    except OSError:  # pragma: no cover
        return "load average n/a"


class Clock:
    """CPU (process, all threads) and wall time of a block."""

    def __enter__(self) -> Clock:
        self.c0, self.w0 = time.process_time(), time.perf_counter()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.cpu = time.process_time() - self.c0
        self.wall = time.perf_counter() - self.w0


def child(data: Path, n_snap: int, dask: bool) -> dict[str, Any]:
    """One configuration, in this process (NUMBA_NUM_THREADS set by the parent)."""
    import numba

    import demcg
    from demcg.kernels import Gaussian
    from demcg.meshes.uniform import UniformGrid
    from demcg.readers import SnapshotSeries

    out: dict[str, Any] = {"threads": numba.config.NUMBA_NUM_THREADS, "layer": None}
    grid = UniformGrid(LOWER, UPPER, SHAPE)
    kern = Gaussian(WIDTH)
    with Clock() as c:
        snaps = list(demcg.read_series(data, "all"))
    out["read"] = (c.cpu / len(snaps), c.wall / len(snaps))
    out["n_files"] = len(snaps)
    out["particles"] = snaps[0].particles.n
    out["contacts"] = [s.contacts.n for s in snaps]
    cycle = [snaps[k % len(snaps)] for k in range(n_snap)]
    # warm-up: numba cache load (no compilation when the cache is warm) and first-touch allocations
    for s in snaps[:2]:
        grid.deposit(s, kern)
        grid.deposit(s, kern, exclude_fixed=True)
    demcg.coarse_grain(snaps[:2], grid, kern)
    out["layer"] = numba.threading_layer()
    with Clock() as c:
        for s in cycle:
            grid.deposit(s, kern)
    out["deposit"] = (c.cpu / n_snap, c.wall / n_snap)
    with Clock() as c:
        for s in cycle:
            grid.deposit(s, kern, exclude_fixed=True)
    out["deposit_nofixed"] = (c.cpu / n_snap, c.wall / n_snap)
    with Clock() as c:
        f = demcg.coarse_grain(cycle, grid, kern)
    out["average"] = (c.cpu / n_snap, c.wall / n_snap)
    assert f.n_snapshots == n_snap
    def series() -> SnapshotSeries:
        """The stored snapshots cycled to n_snap, read from the files (a fresh one each time: it is consumed)."""
        s = SnapshotSeries(data, "all")
        s.times = [s.times[k % len(s.times)] for k in range(n_snap)]
        return s

    lazy = series()
    with Clock() as c:
        demcg.coarse_grain(lazy, grid, kern)  # lazy: serial path with the prefetch thread
    out["pipeline"] = (c.cpu / n_snap, c.wall / n_snap)
    lazy = series()
    with Clock() as c:
        demcg.coarse_grain(lazy, grid, kern, standard_errors=False, exclude_fixed=True)
    out["pipeline_nose"] = (c.cpu / n_snap, c.wall / n_snap)
    if dask:
        from demcg.series import open_scheduler

        with open_scheduler("processes", n_workers=2) as client:
            demcg.coarse_grain(SnapshotSeries(data, [0, 1]), grid, kern, scheduler=client)  # warm the workers
            w0 = client.run(time.process_time)
            lazy = series()
            with Clock() as c:
                demcg.coarse_grain(lazy, grid, kern, scheduler=client)
            w1 = client.run(time.process_time)
            lazy = series()
            with Clock() as c2:
                demcg.coarse_grain(lazy, grid, kern, scheduler=client, standard_errors=False, exclude_fixed=True)
            w2 = client.run(time.process_time)
        out["dask2"] = (c.cpu / n_snap, c.wall / n_snap)
        out["dask2_workers_cpu"] = sorted((w1[k] - w0[k]) / n_snap for k in w1)
        out["dask2_nose"] = (c2.cpu / n_snap, c2.wall / n_snap)
        out["dask2_nose_workers_cpu"] = sorted((w2[k] - w1[k]) / n_snap for k in w2)
    return out


def run_child(data: Path, n_snap: int, threads: int, dask: bool) -> dict[str, Any]:
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    cmd = [sys.executable, __file__, "--child", "--data", str(data), "--snapshots", str(n_snap)]
    if dask:
        cmd.append("--dask")
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if res.returncode != 0:
        sys.stderr.write(res.stderr)
        raise SystemExit(f"benchmark child failed (threads={threads})")
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("{")][-1]
    return json.loads(line)


def fmt(v: tuple[float | None, float] | None) -> str:
    if v is None:
        return f"{'-':>9} {'-':>9}"
    cpu, wall = v
    return f"{'-' if cpu is None else f'{cpu:.3f}':>9} {wall:>9.3f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the MercuryDPM chute folder")
    ap.add_argument("--snapshots", type=int, default=71, help="snapshots to time (the 6 files, cycled)")
    ap.add_argument("--no-dask", action="store_true", help="skip the 2-worker Dask run")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--dask", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    data = args.data.resolve()
    if not (data / "chute.data").is_file() or not (data / "chute.fstat").is_file():
        print(f"MercuryDPM chute data not found at {data} (chute.data, chute.fstat): nothing to compare; "
              "pass --data DIR")
        return 0
    if args.child:
        print(json.dumps(child(data, args.snapshots, args.dask)))
        return 0

    merc_s, merc_n = mercury_reference(data)
    merc = merc_s / merc_n
    print(f"MercuryCG (recorded): XYZ 80x40x64 Gauss w=0.5 cut 3w, -timeaverage over {merc_n} snapshots: "
          f"{merc_s:g} s user = {merc:.3f} s/snapshot")
    print(f"demcg: same grid and kernel, {args.snapshots} snapshots (the stored 6, cycled), second run")
    print(f"before: {load()}")
    results = {1: run_child(data, args.snapshots, 1, False),
               2: run_child(data, args.snapshots, 2, not args.no_dask)}
    print(f"after:  {load()}")
    r1 = results[1]
    print(f"{r1['particles']} particles, contacts/snapshot {min(r1['contacts'])}-{max(r1['contacts'])}, "
          f"numba threading layer {r1['layer']}\n")
    print(f"{'per snapshot [s]':<44} {'1 thread':>19} {'2 threads':>19}")
    print(f"{'':<44} {'cpu':>9} {'wall':>9} {'cpu':>9} {'wall':>9}")
    rows = [("read (.data + .fstat)", "read"), ("deposit (engine)", "deposit"),
            ("deposit, fixed base excluded", "deposit_nofixed"),
            ("coarse_grain in memory (+ averages, SEs)", "average"),
            ("pipeline: coarse_grain(read_series)", "pipeline"),
            ("pipeline, no SEs, fixed base excluded", "pipeline_nose")]
    for label, key in rows:
        print(f"{label:<44} {fmt(results[1][key])} {fmt(results[2][key])}")
    if "dask2" in results[2]:
        d2 = results[2]
        print(f"{'pipeline, Dask 2 worker processes':<44} {fmt(None)} {fmt(d2['dask2'])}")
        wc = d2["dask2_workers_cpu"]
        print(f"{'  (cpu of each worker; cpu column = client)':<44} {'':>19} "
              + " ".join(f"{v:>9.3f}" for v in wc))
        print(f"{'pipeline, Dask 2 workers, no SEs':<44} {fmt(None)} {fmt(d2['dask2_nose'])}")
        wc = d2["dask2_nose_workers_cpu"]
        print(f"{'  (cpu of each worker; cpu column = client)':<44} {'':>19} "
              + " ".join(f"{v:>9.3f}" for v in wc))
    print("\nratio MercuryCG / demcg (per snapshot; > 1: demcg faster)")
    inf = (None, float("inf"))
    one_cpu = results[1]["pipeline_nose"][0]
    best2 = min(results[2]["pipeline_nose"][1], results[2].get("dask2_nose", inf)[1])
    print(f"  pipeline, no SEs, 1 core (cpu time):  {merc / one_cpu:5.2f}x   (target >= 2)")
    print(f"  pipeline, no SEs, 2 cores (wall, best): {merc / best2:5.2f}x   (target >= 3)")
    best2_se = min(results[2]["pipeline"][1], results[2].get("dask2", inf)[1])
    print(f"  pipeline with SEs, 1 core (cpu time): {merc / results[1]['pipeline'][0]:5.2f}x")
    print(f"  pipeline with SEs, 2 cores (wall):    {merc / best2_se:5.2f}x")
    print(f"  engine only, 1 core (cpu time):     {merc / results[1]['deposit'][0]:5.2f}x")
    if "dask2" in results[2]:
        busiest = max(results[2]["dask2_workers_cpu"]) + results[2]["dask2"][0]
        print(f"  pipeline, 2 workers, projected for 2 idle cores (busiest worker cpu + client cpu = "
              f"{busiest:.3f} s): {merc / busiest:5.2f}x")
    print(f"  engine only, 2 threads (wall):      {merc / results[2]['deposit'][1]:5.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
