"""Reading speed of the LAMMPS/LIGGGHTS dump and MercuryDPM readers on the shared runs, against a baseline.

Cases (real data of ``shared/data``): the LAMMPS chute's five particle + contact dumps (``lammps/chute/post``),
the LIGGGHTS chute's five particle + pair + wall dumps (``liggghts/chute/post/particles_*.dump``), and the
MercuryDPM chute's six ``.data`` blocks with their ``.fstat`` contacts (``mercury/chute/chute.data``). Each
measurement is ``list(demcg.read_series(case, "all"))`` in a fresh interpreter (the imports of demcg and of
the reader's modules excluded), so no cache carries over; with ``--baseline SRC`` (the ``src`` folder of another checkout, e.g. from
``git archive main src | tar -x -C /tmp/base``) the two trees are measured alternately in the same run
and the ratios of their best wall and CPU (``time.process_time``) times are printed; under load the CPU
ratio is the steadier one.

    python benchmarks/bench_read_dem.py [--shared ../shared] [--baseline /tmp/base/src] [--repeats 5]

Single-threaded (text parsing in numpy, one core). Give the load average (``uptime``) with the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CASES = {
    "lammps": ("data/lammps/chute/post", {}),
    "liggghts": ("data/liggghts/chute/post/particles_*.dump", {}),
    "mercury": ("data/mercury/chute/chute.data", {}),
}
_CHILD = """
import importlib, json, sys, time
import demcg
path, opts = sys.argv[1], json.loads(sys.argv[2])
importlib.import_module("demcg.readers." + demcg.readers.detect_format(path))  # imports before the clock
t0, c0 = time.perf_counter(), time.process_time()
snaps = list(demcg.read_series(path, "all", **opts))
dt, cpu = time.perf_counter() - t0, time.process_time() - c0
print(json.dumps([dt, cpu, len(snaps), sum(s.particles.n for s in snaps), sum(s.contacts.n + s.walls.n for s in snaps)]))
"""


def _shared(arg: str | None) -> Path:
    for cand in ([Path(arg)] if arg else [REPO.parent / "shared", Path("/work/shared")]):
        if (cand / "data").is_dir():
            return cand
    raise SystemExit("shared data not found: give --shared PATH (the folder holding data/)")


def _run(src: Path, path: Path, opts: dict[str, object]) -> tuple[float, float, int, int, int]:
    env = dict(os.environ, PYTHONPATH=str(src))
    out = subprocess.run([sys.executable, "-c", _CHILD, str(path), json.dumps(opts)], env=env, check=True,
                         capture_output=True, text=True).stdout
    dt, cpu, n, parts, contacts = json.loads(out.strip().splitlines()[-1])
    return float(dt), float(cpu), int(n), int(parts), int(contacts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", help="folder holding data/ (default ../shared beside the repository, /work/shared)")
    ap.add_argument("--baseline", type=Path, help="src folder of the tree to compare with")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cases", nargs="+", choices=sorted(CASES), default=list(CASES))
    args = ap.parse_args()
    shared = _shared(args.shared)
    trees = {"this": REPO / "src"}
    if args.baseline is not None:
        trees["baseline"] = args.baseline.resolve()
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    for name in args.cases:
        rel, opts = CASES[name]
        path = shared / rel
        times: dict[str, list[float]] = {t: [] for t in trees}
        cpus: dict[str, list[float]] = {t: [] for t in trees}
        counts: dict[str, tuple[int, int, int]] = {}
        for _ in range(args.repeats):  # alternate the trees: load changes hit both alike
            for tree, src in trees.items():
                dt, cpu, *cnt = _run(src, path, opts)
                times[tree].append(dt)
                cpus[tree].append(cpu)
                counts[tree] = (cnt[0], cnt[1], cnt[2])
        if len(set(counts.values())) != 1:
            raise SystemExit(f"{name}: the trees read different data: {counts}")
        n, parts, contacts = counts["this"]
        line = (f"{name:9s} {n} snapshots, {parts} particles, {contacts} contacts: wall best "
                f"{min(times['this']):.3f} s (median {statistics.median(times['this']):.3f}), CPU best "
                f"{min(cpus['this']):.3f} s")
        if "baseline" in times:
            line += (f" | baseline wall {min(times['baseline']):.3f} s (median "
                     f"{statistics.median(times['baseline']):.3f}), CPU {min(cpus['baseline']):.3f} s"
                     f" | this/baseline wall {min(times['this']) / min(times['baseline']):.3f}, "
                     f"CPU {min(cpus['this']) / min(cpus['baseline']):.3f}")
        print(line)


if __name__ == "__main__":
    main()
