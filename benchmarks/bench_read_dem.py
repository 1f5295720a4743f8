"""Reading speed of the LAMMPS/LIGGGHTS dump and MercuryDPM readers on the shared runs, against a baseline.

Cases (real data of ``shared/data``): the LAMMPS chute's five particle + contact dumps (``lammps/chute/post``),
the LIGGGHTS chute's five particle + pair + wall dumps (``liggghts/chute/post/particles_*.dump``), and the
MercuryDPM chute's six ``.data`` blocks with their ``.fstat`` contacts (``mercury/chute/chute.data``). Each
measurement is ``list(demcg.read_series(case, "all"))`` in a fresh interpreter (the imports of demcg and of
the reader's modules excluded), so no cache carries over; with ``--baseline SRC`` (the ``src`` folder of another checkout, e.g. from
``git archive main src | tar -x -C /tmp/base``) the two trees are measured alternately in the same run
and the ratios of their best wall and CPU (``time.process_time``) times are printed; under load the CPU
ratio is the steadier one.

    python benchmarks/bench_read_dem.py [--shared ../shared] [--baseline /tmp/base/src] [--repeats 5] [--tile N]

``--tile N`` reads, instead of the shared runs, big SYNTHETIC copies of them written to a temporary folder under
/tmp (removed at the end, never committed): each LAMMPS/LIGGGHTS snapshot file repeated N times under new step
numbers (one file per snapshot, as the runs write them), the MercuryDPM ``.data`` and ``.fstat`` blocks repeated
N times under new times (one file each, as MercuryDPM writes them); the speed is then also given in MB/s of
text read per CPU second (one core).

``--particles P`` (with ``--tile``) also reads the LAMMPS chute tiled in x and y to ~P particles a snapshot
(:mod:`workload_data`, as ``bench_workload.py`` writes it: 5 snapshots, one particle and one contact file each),
whose blocks are big enough (>= 1 MB) for pandas' parser (readers/text.py ``PANDAS_FROM``); the shared runs'
blocks (~0.8 MB) are parsed by ``np.loadtxt``.

Single-threaded (one core: the series read in order, no read-ahead). Give the load average (``uptime``) with the
numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CASES = {
    "lammps": ("data/lammps/chute/post", {}),
    "liggghts": ("data/liggghts/chute/post/particles_*.dump", {}),
    "mercury": ("data/mercury/chute/chute.data", {}),
}
_CHILD = """
import importlib, json, sys, time
import demcg, demcg.readers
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


def _tile_dumps(src: Path, dst: Path, n: int, pattern: str) -> None:
    """Each dump of ``src`` matching ``pattern`` written ``n`` times to ``dst`` under step + k * 10**7."""
    dst.mkdir(parents=True)
    for f in src.glob(pattern):
        text = f.read_text()
        step = int(re.search(r"ITEM: TIMESTEP\n(\d+)\n", text).group(1))  # type: ignore[union-attr]
        for k in range(n):
            new = step + k * 10**7
            body = text.replace(f"ITEM: TIMESTEP\n{step}\n", f"ITEM: TIMESTEP\n{new}\n")
            (dst / f.name.replace(str(step), str(new))).write_text(body)
    for log in src.parent.glob("log.*"):
        shutil.copy(log, dst.parent / log.name)


def _tile_mercury(src: Path, dst: Path, n: int) -> None:
    """The .data and .fstat blocks of the MercuryDPM chute repeated ``n`` times under t + k * 1000."""
    dst.mkdir(parents=True)
    lines = (src / "chute.data").read_text().splitlines(keepends=True)
    blocks, i = [], 0
    while i < len(lines):
        w = lines[i].split()
        blocks.append((w, lines[i + 1:i + 1 + int(w[0])]))
        i += 1 + int(w[0])
    with open(dst / "chute.data", "w") as out:
        for k in range(n):
            for w, rows in blocks:
                out.write(" ".join([w[0], repr(float(w[1]) + 1000 * k), *w[2:]]) + "\n")
                out.writelines(rows)
    fstat = (src / "chute.fstat").read_text().splitlines(keepends=True)
    with open(dst / "chute.fstat", "w") as out:
        for k in range(n):
            left = 0
            for line in fstat:
                if line.startswith("#") and left == 0:
                    w = line[1:].split()
                    line, left = f"# {float(w[0]) + 1000 * k!r} {' '.join(w[1:])}\n", 3
                left -= line.startswith("#")
                out.write(line)
    shutil.copy(src / "chute.restart", dst / "chute.restart")


def _tiled(shared: Path, n: int, root: Path, particles: int) -> dict[str, tuple[Path, int]]:
    """The tiled cases under ``root``: name -> (path to read, bytes of text the reader parses)."""
    out = {}
    if particles:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from workload_data import make_series

        make_series(shared / "data/lammps/chute", root / "lammps_xy", 5, particles)
        post = root / "lammps_xy/post"
        out["lammps-xy"] = (post, sum(f.stat().st_size for f in post.glob("*.dump")))
    _tile_dumps(shared / "data/lammps/chute/post", root / "lammps/post", n, "*.dump")
    _tile_dumps(shared / "data/liggghts/chute/post", root / "liggghts/post", n, "*.dump")
    _tile_mercury(shared / "data/mercury/chute", root / "mercury", n)
    for name, path, glob in (("lammps", root / "lammps/post", "*.dump"),
                             ("liggghts", root / "liggghts/post", "*.dump"),
                             ("mercury", root / "mercury/chute.data", "chute.[df]*")):
        folder = path if path.is_dir() else path.parent
        out[name] = (path, sum(f.stat().st_size for f in folder.glob(glob)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", help="folder holding data/ (default ../shared beside the repository, /work/shared)")
    ap.add_argument("--baseline", type=Path, help="src folder of the tree to compare with")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cases", nargs="+", choices=sorted(CASES), default=list(CASES))
    ap.add_argument("--tile", type=int, default=0, help="read big tiled copies of the runs (N copies, under /tmp)")
    ap.add_argument("--particles", type=int, default=0, help="with --tile: also the LAMMPS chute tiled in x, y to ~P "
                                                             "particles a snapshot")
    args = ap.parse_args()
    shared = _shared(args.shared)
    tmp = Path(tempfile.mkdtemp(prefix="bench_read_dem_", dir="/tmp")) if args.tile else None
    try:
        _measure(args, shared, tmp)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp)


def _measure(args: argparse.Namespace, shared: Path, tmp: Path | None) -> None:
    """Time every case of ``args`` in each tree, alternately, and print a line per case."""
    tiled = _tiled(shared, args.tile, tmp, args.particles) if tmp is not None else {}
    trees = {"this": REPO / "src"}
    if args.baseline is not None:
        trees["baseline"] = args.baseline.resolve()
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    for name in args.cases + (["lammps-xy"] if "lammps-xy" in tiled else []):
        rel, opts = CASES.get(name, ("", {}))
        path, nbytes = tiled[name] if tiled else (shared / rel, 0)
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
        if nbytes:
            line += f", {nbytes / 1e6:.1f} MB: {nbytes / 1e6 / min(cpus['this']):.1f} MB/s of CPU"
        if "baseline" in times:
            if nbytes:
                line += f" (baseline {nbytes / 1e6 / min(cpus['baseline']):.1f} MB/s)"
            line += (f" | baseline wall {min(times['baseline']):.3f} s (median "
                     f"{statistics.median(times['baseline']):.3f}), CPU {min(cpus['baseline']):.3f} s"
                     f" | this/baseline wall {min(times['this']) / min(times['baseline']):.3f}, "
                     f"CPU {min(cpus['this']) / min(cpus['baseline']):.3f}")
        print(line)


if __name__ == "__main__":
    main()
