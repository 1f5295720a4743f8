"""Split of one 3-D deposit into its particle and contact parts (the harness behind benchmarks/README.md).

Synthetic packing of ``bench_engine.packing`` (jittered cubic lattice, ~3 contacts per particle), 3-D grid
of spacing d/2, Gaussian w = d cut at 3w: times ``grid.deposit`` of the packing without contacts
(particles only) and with them, after a warm-up, on the given number of numba threads.

Usage::

    python benchmarks/bench_split.py 30000 1          # N, threads [, point|cell]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numba
import numpy as np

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
    for name, s in (("particles only", alone), ("particles + contacts", snap)):
        t0, c0 = time.perf_counter(), time.process_time()
        g.deposit(s, k)
        print(f"{name:<22} wall {time.perf_counter() - t0:7.3f} s   cpu {time.process_time() - c0:7.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
