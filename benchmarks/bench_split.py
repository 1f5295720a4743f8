"""Split of one 3-D deposit into its particle and contact parts (the harness behind benchmarks/README.md).

Synthetic packing of ``bench_engine.packing`` (jittered cubic lattice, ~3 contacts per particle), 3-D grid
of spacing d/2, Gaussian w = d cut at 3w: times ``grid.deposit`` of the packing without contacts
(particles only) and with them, after a warm-up, on the given number of numba threads, and the timed
deposit's phases: building the items (serial numpy), the particle deposit and the contact deposit.

Usage::

    python benchmarks/bench_split.py 30000 1          # N, threads [, point|cell]
    python benchmarks/bench_split.py 1000000 2        # the 1e6 target case (~2 min, ~3.8 GB)
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numba
import numpy as np

import demcg.engine.dispatch as eng
import demcg.meshes.uniform as gridmod

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_engine import grids, packing  # noqa: E402
from demcg.kernels import Gaussian  # noqa: E402
from demcg.snapshot import Snapshot  # noqa: E402


def main(argv: list[str]) -> int:
    n = int(argv[0]) if argv else 30000
    threads = int(argv[1]) if len(argv) > 1 else 1
    mode = argv[2] if len(argv) > 2 else "point"
    numba.set_num_threads(threads)
    snap = packing(n)
    k = Gaussian(1.0, mode=mode)
    g = grids(snap, k.support)["3D h=d/2"]
    p = snap.particles
    alone = Snapshot.from_arrays(p.position, 1.0, density=6 / np.pi, velocity=p.velocity,
                                 bounds=[snap.lower, snap.upper])
    g.deposit(alone, k)
    g.deposit(snap, k)
    print(f"N = {p.n}, {snap.contacts.n} contacts, {threads} thread(s), Gaussian {mode} mode, {g.n_cells} cells")
    phases: dict[str, list[float]] = {}

    def timed(fn, name):  # type: ignore[no-untyped-def]
        def run(*args, **kwargs):  # type: ignore[no-untyped-def]
            t0, c0 = time.perf_counter(), time.process_time()
            out = fn(*args, **kwargs)
            acc = phases.setdefault(name, [0.0, 0.0])
            acc[0] += time.perf_counter() - t0
            acc[1] += time.process_time() - c0
            return out
        return run

    for name, s in (("particles only", alone), ("particles + contacts", snap)):
        phases.clear()
        t0, c0 = time.perf_counter(), time.process_time()
        sums = g.deposit(s, k)
        print(f"{name:<22} wall {time.perf_counter() - t0:7.3f} s   cpu {time.process_time() - c0:7.3f} s")
        del sums
    # the phases of one more full deposit (wrapping the engine's entry points)
    saved = (gridmod.prepare_items, eng._run_points, eng._run_segments)
    gridmod.prepare_items = timed(saved[0], "items (numpy, serial)")
    eng._run_points = timed(saved[1], "particle deposit")
    eng._run_segments = timed(saved[2], "contact deposit")
    try:
        g.deposit(snap, k)
    finally:
        gridmod.prepare_items, eng._run_points, eng._run_segments = saved
    for name, (wall, cpu) in phases.items():
        print(f"  {name:<20} wall {wall:7.3f} s   cpu {cpu:7.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
