"""What the series loop costs beyond the deposits: the public calls on the bundled demo case, CPU time.

Real data: the bundled OpenFOAM demo chute (4 snapshots, ~5000 particles each), a 1 mm map (12500 cells,
z averaged), Gaussian w = 5 mm; the rheology on a 60-bin depth profile (w = 2.5 mm, cut 5w). Each call runs
once to warm up (numba cache, first-touch allocations), then 5 times; the minimum CPU time
(``time.process_time``, all threads) is printed, with its ratio to the 4 bare ``grid.deposit`` calls of the
same run (the yardstick: what any loop has to pay). Run it with ``NUMBA_NUM_THREADS=1`` for numbers that do
not depend on the machine's load, and alternately on two trees (``PYTHONPATH=old/src``) to compare them.

Usage::

    NUMBA_NUM_THREADS=1 python benchmarks/bench_series.py
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def main() -> int:
    import demcg
    from demcg.analysis.rheology import coarse_grain_rheology
    from demcg.kernels import Gaussian
    from demcg.meshes.uniform import UniformGrid

    case = Path(demcg.__file__).parent / "data" / "demo_chute"
    snaps = list(demcg.read_series(case, "all"))
    grid = UniformGrid.from_snapshot(snaps[0], spacing=0.001, average="z")
    prof = UniformGrid([0, 0, 0], [0.05, 0.15, 0.015], (1, 60, 1), average=("x", "z"))
    k = Gaussian(0.005)
    kr = Gaussian(0.0025, cutoff=5.0)
    cases: dict[str, Callable[[], Any]] = {
        "grid.deposit x 4": lambda: [grid.deposit(s, k) for s in snaps],
        "coarse_grain(list)": lambda: demcg.coarse_grain(snaps, grid, k),
        "coarse_grain(list, standard_errors=False)": lambda: demcg.coarse_grain(snaps, grid, k, standard_errors=False),
        "coarse_grain(read_series(...))": lambda: demcg.coarse_grain(demcg.read_series(case, "all"), grid, k),
        "time_smooth(list, 0.3 s)": lambda: list(demcg.time_smooth(snaps, grid, k, 0.3)),
        "coarse_grain_rheology(list), profile": lambda: coarse_grain_rheology(snaps, prof, kr),
    }
    best: dict[str, float] = {}
    for name, call in cases.items():
        call()
        times = []
        for _ in range(5):
            t = time.process_time()
            call()
            times.append(time.process_time() - t)
        best[name] = min(times)
    load = "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    print(f"series loop on the demo case, {len(snaps)} snapshots, {grid.n_cells} cells, numba threads "
          f"{os.environ.get('NUMBA_NUM_THREADS', 'default')} ({load})")
    ref = best["grid.deposit x 4"]
    for name, t in best.items():
        print(f"  {name:45s} {t:7.3f} s cpu  {t / ref:5.2f} x the deposits")
    print(json.dumps(best))
    return 0


if __name__ == "__main__":
    sys.exit(main())
