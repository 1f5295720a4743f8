"""demcg's MercuryCG-identical path vs its exact path on MercuryCG's own job, before/after interleaved.

The job (shared/data/mercury/chute; MercuryCG's recorded cost in README.txt there): XYZ 80 x 40 x 64 cells over
[0,20] x [0,10] x [-2,14], Gauss w = 0.5 cut at 3w, time average, snapshots of 2296 particles (296 fixed).
demcg runs the 6 stored snapshots cycled to ``--snapshots``, one numba thread by default
(``NUMBA_NUM_THREADS=1``, comparable to MercuryCG's one thread; ``--threads 1 2`` also with two, for the wall
time on 2 cores), after a warm-up (numba cache warm, no JIT), in a fresh process per configuration. Per
snapshot, CPU (``time.process_time``) and wall:

* ``read``: ``demcg.read_series`` of the .data/.fstat blocks;
* ``identical, sums``: ``validation.mercurycg_sums`` (``Gaussian(0.5, mercury_compatible=True)``,
  MercuryCG's visiting rule, fixed base as a boundary, no periodic images with MercuryCG's treatment of
  contacts across the periodic faces) of the in-memory snapshots and their mean;
* ``identical, pipeline``: the same reading every snapshot from the files, then MercuryCG's columns;
* ``exact, deposit``: ``grid.deposit(s, Gaussian(0.5), exclude_fixed=True)``;
* ``exact, pipeline``: ``coarse_grain(read_series(...), grid, Gaussian(0.5), standard_errors=False,
  exclude_fixed=True)`` (the like-for-like exact run of bench_mercurycg.py);
* ``exact, ... MercuryCG's sums / fields``: the same computing only what MercuryCG writes
  (:data:`MERCURY_FIELDS`, whose sums are ``validation.mercurycg.MERCURY_SUMS``: 13 particle channels, no
  ``contact_number`` or ``fabric``), the deposit into one running accumulator.

The identical path runs ``validation.mercurycg_mean_sums`` (one running accumulator of MercuryCG's sums) where
the version has it, else (main before it) ``mean_sums`` of per-snapshot ``mercurycg_sums`` of every sum.

With ``--before SRC`` (a ``src`` folder of another version, e.g. ``git archive main src | tar -x -C /tmp/x``)
each round runs that version and this one in turn (``PYTHONPATH``), ``--rounds`` times: before/after
interleaved in one run. The load average is printed with the numbers.

Usage::

    python benchmarks/bench_mercury_identical.py --before /tmp/x/src --rounds 3 --snapshots 12
    python benchmarks/bench_mercury_identical.py --before /tmp/x/src --threads 1 2   # 1 core and 2 cores
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from bench_mercurycg import DEFAULT_DATA, LOWER, SHAPE, UPPER, WIDTH, Clock, load, mercury_reference

KEYS = (("read", "read (.data + .fstat)"), ("merc_sums", "identical, sums (in memory)"),
        ("merc_pipeline", "identical, pipeline (read + sums + columns)"),
        ("exact_deposit", "exact, deposit (in memory)"), ("exact_pipeline", "exact, pipeline (no SEs)"),
        ("exact_deposit_m", "exact, deposit of MercuryCG's sums"),
        ("exact_pipeline_m", "exact, pipeline of MercuryCG's fields (no SEs)"))
#: demcg's fields that hold what MercuryCG's StandardFields columns hold (VolumeFraction, Density, Momentum,
#: MomentumFlux, ContactStress with the boundary, InteractionForce, ParticleSize): their sums are exactly
#: ``validation.mercurycg.MERCURY_SUMS`` (13 particle channels of 20, pair contacts, walls)
MERCURY_FIELDS = ("phi", "rho", "momentum", "u", "sigma_k", "sigma_c", "sigma_w", "wall_force", "n", "d_mean")
MERCURY_SUMS = ("volume", "mass", "momentum", "momentum_flux", "number", "diameter", "contact_stress",
                "wall_stress", "wall_force")


def child(data: Path, n_snap: int) -> dict[str, Any]:
    """Every measurement of one version, in this process."""
    import demcg
    from demcg.kernels import Gaussian
    from demcg.readers import SnapshotSeries
    from demcg.validation import mercurycg as C
    from demcg.validation.deviation import mean_sums

    grid = C.mercurycg_grid("XYZ", LOWER, UPPER, SHAPE)
    km = Gaussian(WIDTH, cutoff=3.0, mercury_compatible=True)
    ke = Gaussian(WIDTH, cutoff=3.0)
    out: dict[str, Any] = {"version": demcg.__file__}
    with Clock() as c:
        snaps = list(demcg.read_series(data, "all"))
    out["read"] = (c.cpu / len(snaps), c.wall / len(snaps))
    cycle = [snaps[k % len(snaps)] for k in range(n_snap)]
    for s in snaps[:2]:  # warm-up: numba cache load, first-touch allocations
        C.mercurycg_sums(s, grid, km)
        grid.deposit(s, ke, exclude_fixed=True)
    demcg.coarse_grain(snaps[:2], grid, ke, standard_errors=False, exclude_fixed=True)

    def series() -> SnapshotSeries:
        s = SnapshotSeries(data, "all")
        s.times = [s.times[k % len(s.times)] for k in range(n_snap)]
        return s

    if hasattr(C, "mercurycg_mean_sums"):  # one running accumulator of MercuryCG's sums
        def identical(snaps: Any) -> Any:
            return C.mercurycg_mean_sums(snaps, grid, km)
    else:  # main before it: per-snapshot Sums of every sum, then their mean
        def identical(snaps: Any) -> Any:
            return mean_sums(C.mercurycg_sums(s, grid, km) for s in snaps)
    with Clock() as c:
        identical(cycle)
    out["merc_sums"] = (c.cpu / n_snap, c.wall / n_snap)
    with Clock() as c:
        C.mercurycg_columns(identical(series()))
    out["merc_pipeline"] = (c.cpu / n_snap, c.wall / n_snap)
    with Clock() as c:
        for s in cycle:
            grid.deposit(s, ke, exclude_fixed=True)
    out["exact_deposit"] = (c.cpu / n_snap, c.wall / n_snap)
    with Clock() as c:
        demcg.coarse_grain(series(), grid, ke, standard_errors=False, exclude_fixed=True)
    out["exact_pipeline"] = (c.cpu / n_snap, c.wall / n_snap)
    acc = grid.accumulator(MERCURY_SUMS)
    with Clock() as c:
        for s in cycle:
            grid.deposit(s, ke, exclude_fixed=True, out=acc)
    out["exact_deposit_m"] = (c.cpu / n_snap, c.wall / n_snap)
    with Clock() as c:
        demcg.coarse_grain(series(), grid, ke, standard_errors=False, exclude_fixed=True, fields=list(MERCURY_FIELDS))
    out["exact_pipeline_m"] = (c.cpu / n_snap, c.wall / n_snap)
    return out


def run_child(data: Path, n_snap: int, src: Path | None, threads: int) -> dict[str, Any]:
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    if src is not None:
        env["PYTHONPATH"] = str(src)
    cmd = [sys.executable, __file__, "--child", "--data", str(data), "--snapshots", str(n_snap)]
    t0 = time.strftime("%H:%M:%S")
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if res.returncode != 0:
        sys.stderr.write(res.stderr)
        raise SystemExit("benchmark child failed")
    r: dict[str, Any] = json.loads([ln for ln in res.stdout.splitlines() if ln.startswith("{")][-1])
    r["start"] = t0
    r["load"] = load()
    return r


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the MercuryDPM chute folder")
    ap.add_argument("--snapshots", type=int, default=12, help="snapshots to time (the 6 files, cycled)")
    ap.add_argument("--rounds", type=int, default=2, help="interleaved rounds")
    ap.add_argument("--before", type=Path, default=None, help="src folder of the version to compare with")
    ap.add_argument("--threads", type=int, nargs="+", default=[1], help="numba threads of each configuration")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    data = args.data.resolve()
    if not (data / "chute.data").is_file():
        print(f"MercuryDPM chute data not found at {data}: nothing to compare; pass --data DIR")
        return 0
    if args.child:
        print(json.dumps(child(data, args.snapshots)))
        return 0
    merc_s, merc_n = mercury_reference(data)
    merc = merc_s / merc_n
    print(f"MercuryCG (recorded, README.txt): XYZ 80x40x64 Gauss w=0.5, -timeaverage, {merc_n} snapshots: "
          f"{merc_s:g} s user = {merc:.3f} s/snapshot; 10x = {merc / 10:.4f} s/snapshot")
    print(f"demcg: {args.snapshots} snapshots (the stored 6, cycled), numba threads {args.threads}, "
          "per snapshot [s] cpu / wall")
    versions: list[tuple[str, Path | None]] = [("after", None)]
    if args.before is not None:
        versions.insert(0, ("before", args.before.resolve()))
    for rnd in range(args.rounds):
        for threads in args.threads:
            for name, src in versions:
                r = run_child(data, args.snapshots, src, threads)
                cells = "  ".join(f"{k} {r[k][0]:.4f}/{r[k][1]:.4f}" for k, _ in KEYS if k in r)
                print(f"round {rnd + 1} {name:<6} {threads} thr {r['start']} {r['load']}: {cells}", flush=True)
                ratios = "  ".join(f"{k} {merc / r[k][0]:5.2f}x / {merc / r[k][1]:5.2f}x" for k in
                                   ("merc_pipeline", "exact_pipeline", "exact_pipeline_m") if k in r)
                print(f"    MercuryCG / demcg (cpu / wall): {ratios}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
