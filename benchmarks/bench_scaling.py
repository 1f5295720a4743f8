"""Scaling and parallel speed-up of demcg on two cores (extends bench_engine.py; same synthetic packings).

Synthetic data only (``bench_engine.packing``): N spheres of diameter d = 1 on a jittered cubic lattice,
~3 contacts per particle, random forces; meshes from ``bench_engine.grids`` (3-D grid h = d/2, 2-D map
with z averaged, 1-D depth profile). Kernels Gaussian w = d (cut 3w, point and cell mode), Lucy c = 3d,
Heaviside binning.

Sections (each configuration in a fresh process, ``NUMBA_NUM_THREADS`` set before numba loads):

1. throughput vs N on 1 and 2 numba threads: seconds per snapshot (wall and CPU), particles per
   second, the fitted exponent b of t ~ N^b, the 2-thread speed-up, peak RSS of the process;
2. Dask on 2 single-threaded worker processes: a time average of 8 snapshots of N = 1e4 (one task per
   run of snapshots) and one N = 1e5 snapshot split into spatial blocks, against the serial path on
   one numba thread;
3. streaming: the serial time average of the bundled demo case (4 real OpenFOAM snapshots read from
   disk) with and without the one-slot prefetch thread.

Usage::

    python benchmarks/bench_scaling.py                  # N = 1e4, 1e5 (3-D grid at 1e4 only)
    python benchmarks/bench_scaling.py --full           # + 3-D at 1e5, 1e6 on the 1-D profile
    python benchmarks/bench_scaling.py --sections 3     # only the prefetch measurement

The machine is shared: the load average is printed with the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def load() -> str:
    try:
        return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    except OSError:  # pragma: no cover
        return "load average n/a"


def kernels() -> list[Any]:
    from demcg.kernels import Gaussian, Heaviside, Lucy

    return [Gaussian(1.0), Gaussian(1.0, mode="cell"), Lucy(3.0), Heaviside()]


def clock() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def since(t: tuple[float, float]) -> tuple[float, float]:
    return time.perf_counter() - t[0], time.process_time() - t[1]


# ------------------------------------------------------------------------------ section 1 (child)
def child_throughput(sizes: list[int], full: bool) -> list[dict[str, Any]]:
    import tracemalloc

    from bench_engine import grids, packing

    rows = []
    ks = kernels()
    small = packing(300)
    for k in ks:  # warm-up: load the numba cache
        for g in grids(small, k.support).values():
            g.deposit(small, k)
    for n in sizes:
        snap = packing(n)
        for k in ks:
            for gname, g in grids(snap, k.support).items():
                if gname.startswith("3D") and n > 20_000 and not full:
                    continue
                if n > 200_000 and not gname.startswith("1D"):
                    continue
                tracemalloc.start()
                t = clock()
                g.deposit(snap, k)
                wall, cpu = since(t)
                peak = tracemalloc.get_traced_memory()[1] / 2**20
                tracemalloc.stop()
                rows.append({"n": snap.particles.n, "contacts": snap.contacts.n, "kernel": k.name, "mesh": gname,
                             "cells": g.n_cells, "wall": wall, "cpu": cpu, "numpy_mb": peak})
    rows.append({"rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024})
    return rows


# ------------------------------------------------------------------------------ section 2 (child)
def child_dask() -> dict[str, Any]:
    import numba

    import demcg
    from bench_engine import grids, packing
    from demcg import series
    from demcg.kernels import Gaussian

    numba.set_num_threads(1)
    k = Gaussian(1.0)
    snaps = [packing(10_000, seed=s) for s in range(8)]
    for s_, snap in enumerate(snaps):
        snap.time = float(s_)
    g2 = grids(snaps[0], k.support)["2D map (z avg)"]
    big = packing(100_000)
    gb = grids(big, k.support)["2D map (z avg)"]
    out: dict[str, Any] = {}
    demcg.coarse_grain(snaps[:1], g2, k)
    t = clock()
    ref = demcg.coarse_grain(snaps, g2, k)
    out["series_serial"] = since(t)
    t = clock()
    ref_b = gb.deposit(big, k)
    out["block_serial"] = since(t)
    with series.open_scheduler("processes", n_workers=2) as client:
        demcg.coarse_grain(snaps[:2], g2, k, scheduler=client)  # warm the workers (imports, numba cache)
        w0 = client.run(time.process_time)
        t = clock()
        got = demcg.coarse_grain(snaps, g2, k, scheduler=client)
        out["series_dask"] = since(t)
        w1 = client.run(time.process_time)
        out["series_workers"] = sorted(w1[q] - w0[q] for q in w1)
        series.deposit_blocks(gb, packing(2_000), k, scheduler=client)
        w0 = client.run(time.process_time)
        t = clock()
        got_b = series.deposit_blocks(gb, big, k, scheduler=client)
        out["block_dask"] = since(t)
        w1 = client.run(time.process_time)
        out["block_workers"] = sorted(w1[q] - w0[q] for q in w1)
    out["series_diff"] = float(np.nanmax(np.abs(np.asarray(got["p"]) - np.asarray(ref["p"])))
                               / np.nanmax(np.abs(np.asarray(ref["p"]))))
    out["block_diff"] = float(np.abs(got_b.contact_stress - ref_b.contact_stress).max()
                              / np.abs(ref_b.contact_stress).max())
    out["cells_series"], out["cells_block"] = g2.n_cells, gb.n_cells
    out["n_block"] = big.particles.n
    return out


# ------------------------------------------------------------------------------ section 3 (child)
def child_prefetch(repeats: int) -> dict[str, Any]:
    import demcg
    from demcg import series
    from demcg.kernels import Gaussian
    from demcg.meshes.uniform import UniformGrid

    case = Path(demcg.__file__).parent / "data" / "demo_chute"
    first = demcg.read(case, "first")
    grid = UniformGrid.from_snapshot(first, spacing=0.001, average="z")
    k = Gaussian(0.005)
    grid.deposit(first, k)
    t = clock()
    snaps = list(demcg.read_series(case, "all"))
    read = since(t)
    t = clock()
    for s in snaps:
        grid.deposit(s, k)
    dep = since(t)
    res: dict[str, list[float]] = {"off": [], "on": []}
    for _ in range(repeats):
        for key, pf in (("off", False), ("on", True)):
            t = clock()
            series.time_average(demcg.read_series(case, "all"), grid, k, prefetch=pf)
            res[key].append(since(t)[0])
    n = len(snaps)
    return {"n": n, "cells": grid.n_cells, "read": read[0] / n, "deposit": dep[0] / n,
            "off": float(np.median(res["off"])) / n, "on": float(np.median(res["on"])) / n,
            "off_all": res["off"], "on_all": res["on"]}


def run_child(args: list[str], threads: int) -> Any:
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    r = subprocess.run([sys.executable, __file__, "--child", *args], env=env, capture_output=True, text=True,
                       check=False)
    if r.returncode != 0:
        sys.stderr.write(r.stderr)
        raise SystemExit(f"child {args} failed")
    return json.loads([ln for ln in r.stdout.splitlines() if ln.startswith(("{", "["))][-1])


def fit(points: list[tuple[int, float]]) -> float | None:
    if len(points) < 2:
        return None
    x = np.log([p[0] for p in points])
    y = np.log([max(p[1], 1e-6) for p in points])
    return float(np.polyfit(x, y, 1)[0])


def section1(sizes: list[int], full: bool) -> None:
    print(f"== 1. throughput vs N, 1 and 2 numba threads ({load()})")
    arg = ["throughput", "--sizes", *map(str, sizes)] + (["--full"] if full else [])
    res = {t: run_child(arg, t) for t in (1, 2)}
    print(f"   after: {load()}")
    rows1 = [r for r in res[1] if "n" in r]
    rows2 = {(r["n"], r["kernel"], r["mesh"]): r for r in res[2] if "n" in r}
    print(f"{'N':>8} {'contacts':>9} {'kernel':<34} {'mesh':<20} {'cells':>8} {'1 thr wall':>10} {'cpu':>7} "
          f"{'2 thr wall':>10} {'cpu':>7} {'speed-up':>8} {'Mparticles/s':>12} {'numpy MB':>8}")
    for r in rows1:
        r2 = rows2[(r["n"], r["kernel"], r["mesh"])]
        print(f"{r['n']:>8} {r['contacts']:>9} {r['kernel']:<34} {r['mesh']:<20} {r['cells']:>8} "
              f"{r['wall']:>10.3f} {r['cpu']:>7.3f} {r2['wall']:>10.3f} {r2['cpu']:>7.3f} "
              f"{r['wall'] / r2['wall']:>8.2f} {r['n'] / r2['wall'] / 1e6:>12.3f} {r['numpy_mb']:>8.0f}")
    print("   fitted exponent b (t ~ N^b, CPU time, 1 thread):")
    keys = sorted({(r["kernel"], r["mesh"]) for r in rows1})
    for kn, m in keys:
        b = fit([(r["n"], r["cpu"]) for r in rows1 if (r["kernel"], r["mesh"]) == (kn, m)])
        if b is not None:
            print(f"     {kn:<34} {m:<20} b = {b:.2f}")
    rss = {t: [r["rss_mb"] for r in res[t] if "rss_mb" in r][0] for t in (1, 2)}
    print(f"   peak RSS: {rss[1]:.0f} MB (1 thread run), {rss[2]:.0f} MB (2 threads run)\n")


def section2() -> None:
    print(f"== 2. Dask, 2 single-threaded worker processes vs serial on 1 numba thread ({load()})")
    r = run_child(["dask"], 1)
    print(f"   after: {load()}")
    ss, sd = r["series_serial"], r["series_dask"]
    bs, bd = r["block_serial"], r["block_dask"]
    for name, ser, dsk, wk, extra in (
            (f"time average of 8 snapshots, N = 1e4, 2-D map ({r['cells_series']} cells)", ss, sd,
             r["series_workers"], f"max rel. diff of p {r['series_diff']:.1e}"),
            (f"one snapshot N = {r['n_block']}, 2-D map ({r['cells_block']} cells), block split", bs, bd,
             r["block_workers"], f"max rel. diff of the contact stress {r['block_diff']:.1e}")):
        proj = max(wk) + dsk[1]
        print(f"   {name}:\n     serial {ser[0]:.2f} s wall ({ser[1]:.2f} cpu); Dask {dsk[0]:.2f} s wall "
              f"(client cpu {dsk[1]:.2f}, workers cpu {', '.join(f'{v:.2f}' for v in wk)}): speed-up "
              f"{ser[0] / dsk[0]:.2f} wall, {ser[1] / proj:.2f} projected for 2 idle cores (serial cpu / "
              f"(busiest worker + client cpu)); {extra}")
    print()


def section3(repeats: int) -> None:
    print(f"== 3. streaming prefetch, bundled demo case (4 OpenFOAM snapshots, 1 mm map) ({load()})")
    for t in (1, 2):
        r = run_child(["prefetch", "--repeats", str(repeats)], t)
        print(f"   numba threads {t}: read {r['read']:.3f} s/snapshot, deposit {r['deposit']:.3f} s/snapshot "
              f"({r['cells']} cells); time average without prefetch {r['off']:.3f}, with prefetch "
              f"{r['on']:.3f} s/snapshot (median of {repeats}; gain {1 - r['on'] / r['off']:+.0%})")
    print(f"   after: {load()}\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--full", action="store_true", help="3-D grid at 1e5 and the 1-D profile at 1e6")
    ap.add_argument("--sizes", type=int, nargs="*", default=None)
    ap.add_argument("--sections", default="123", help="which sections to run, e.g. 13")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--child", nargs="?", const="", default=None, help=argparse.SUPPRESS)
    ap.add_argument("what", nargs="?", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    sizes = args.sizes or ([10_000, 100_000] + ([1_000_000] if args.full else []))
    if args.child is not None:
        what = args.what or args.child
        if what == "throughput":
            print(json.dumps(child_throughput(sizes, args.full)))
        elif what == "dask":
            print(json.dumps(child_dask()))
        elif what == "prefetch":
            print(json.dumps(child_prefetch(args.repeats)))
        return 0
    if "1" in args.sections:
        section1(sizes, args.full)
    if "2" in args.sections:
        section2()
    if "3" in args.sections:
        section3(args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
