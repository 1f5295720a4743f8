"""Benchmark of the uniform-grid engine on a synthetic dense packing (jittered cubic lattice).

Synthetic data: N particles of diameter d = 1 on a jittered simple cubic lattice of spacing 0.98 d,
each touching its +x, +y, +z neighbours (3 contacts per particle, random forces), non-periodic box.
Kernels Gaussian w = d (cut at 3w), Lucy c = 3d, Heaviside binning, on a 3-D grid of spacing d/2, a
2-D map (z averaged) and a 1-D depth profile (x, y averaged). Also a plain numpy/scipy reference
(cKDTree.query_ball_point + vectorised sums) for the point-mode Gaussian at one size.

Usage::

    python benchmarks/bench_engine.py               # N = 1e4, 1e5 (+ reference at 1e5)
    python benchmarks/bench_engine.py --full        # also N = 1e6
    python benchmarks/bench_engine.py --sizes 10000 --no-reference
    python benchmarks/bench_engine.py --sizes 1000000 --kernels gauss --meshes 1d --no-reference
    python benchmarks/bench_engine.py --sizes 100000 --kernels heaviside --no-reference --repeat 7
"""

from __future__ import annotations

import argparse
import math
import resource
import sys
import time
import tracemalloc

import numpy as np
from scipy.spatial import cKDTree
from scipy.special import erf

from demcg.kernels import Gaussian, Heaviside, Kernel, Lucy
from demcg.meshes.uniform import UniformGrid
from demcg.snapshot import Snapshot


def packing(n_target: int, seed: int = 0) -> Snapshot:
    """Synthetic jittered-lattice packing with ~3 contacts per particle."""
    m = max(2, round(n_target ** (1 / 3)))
    a = 0.98
    rng = np.random.default_rng(seed)
    idx = np.stack(np.meshgrid(*[np.arange(m)] * 3, indexing="ij"), -1).reshape(-1, 3)
    pos = idx * a + 0.5 + rng.normal(0, 0.01, idx.shape)
    lin = (idx[:, 0] * m + idx[:, 1]) * m + idx[:, 2]
    ci, cj = [], []
    for ax, step in ((0, m * m), (1, m), (2, 1)):
        ok = idx[:, ax] < m - 1
        ci.append(lin[ok])
        cj.append(lin[ok] + step)
    i = np.concatenate(ci)
    j = np.concatenate(cj)
    f = rng.normal(size=(i.size, 3))
    L = m * a + 1.0
    return Snapshot.from_arrays(pos, 1.0, density=6 / np.pi, velocity=rng.normal(size=pos.shape),
                                contact_i=i, contact_j=j, contact_force=f, bounds=[[0, 0, 0], [L, L, L]])


def grids(snap: Snapshot, c: float) -> dict[str, UniformGrid]:
    lo, hi = snap.lower - c, snap.upper + c
    n = np.ceil((hi - lo) / 0.5).astype(int)
    hi = lo + n * 0.5
    return {
        "3D h=d/2": UniformGrid(lo, hi, n),
        "2D map (z avg)": UniformGrid(lo, hi, (n[0], n[1], 1), average=("z",)),
        "1D profile (xy avg)": UniformGrid(lo, hi, (1, 1, n[2]), average=("x", "y")),
    }


def timed(grid: UniformGrid, snap: Snapshot, k: Kernel) -> tuple[float, float, float, object]:
    """Wall time [s], CPU time of all threads [s], peak numpy memory [MB] and the sums."""
    tracemalloc.start()
    c0 = time.process_time()
    t0 = time.perf_counter()
    s = grid.deposit(snap, k)
    dt = time.perf_counter() - t0
    cpu = time.process_time() - c0
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return dt, cpu, peak, s


def reference_gauss(snap: Snapshot, grid: UniformGrid, w: float, chunk: int = 500) -> tuple[np.ndarray, np.ndarray]:
    """numpy/scipy reference: density and contact stress, point-mode truncated Gaussian (3-D)."""
    c = 3 * w
    X = grid.centers()
    tree = cKDTree(X)
    A = (2 * np.pi * w * w) ** -1.5 / (math.erf(3 / math.sqrt(2)) - math.sqrt(2 / math.pi) * 3 * math.exp(-4.5))
    p = snap.particles
    rho = np.zeros(len(X))
    for s0 in range(0, p.n, chunk):
        x = p.position[s0:s0 + chunk]
        lists = tree.query_ball_point(x, c)
        cnt = np.array([len(v) for v in lists])
        cells = np.concatenate([np.asarray(v, dtype=np.int64) for v in lists])
        own = np.repeat(np.arange(len(x)), cnt)
        r2 = ((X[cells] - x[own]) ** 2).sum(1)
        wgt = np.where(r2 < c * c, A * np.exp(-0.5 * r2 / w**2), 0.0)
        rho += np.bincount(cells, wgt * p.mass[s0 + own], minlength=len(X))
    cc = snap.contacts
    sig = np.zeros((len(X), 9))
    fb = -(cc.force[:, :, None] * cc.branch[:, None, :]).reshape(-1, 9)
    ws2 = w * math.sqrt(2)
    for s0 in range(0, cc.n, chunk):
        a = p.position[cc.j[s0:s0 + chunk]]
        e = cc.branch[s0:s0 + chunk]
        L = np.linalg.norm(e, axis=1)
        lists = tree.query_ball_point(a + 0.5 * e, c + 0.5 * L)
        cnt = np.array([len(v) for v in lists])
        cells = np.concatenate([np.asarray(v, dtype=np.int64) for v in lists])
        own = np.repeat(np.arange(len(a)), cnt)
        d = X[cells] - a[own]
        ee = e[own]
        L2 = (ee * ee).sum(1)
        s0_ = (d * ee).sum(1) / L2
        q2 = np.maximum((d * d).sum(1) - s0_ * s0_ * L2, 0.0)
        hh = np.sqrt(np.maximum(c * c - q2, 0.0) / L2)
        lo_ = np.maximum(0.0, s0_ - hh)
        hi_ = np.minimum(1.0, s0_ + hh)
        Ls = np.sqrt(L2)
        val = A * np.exp(-0.5 * q2 / w**2) * w * math.sqrt(math.pi / 2) * (
            erf(Ls * (hi_ - s0_) / ws2) - erf(Ls * (lo_ - s0_) / ws2)) / Ls
        val = np.where((q2 < c * c) & (hi_ > lo_), val, 0.0)
        for q in range(9):
            sig[:, q] += np.bincount(cells, val * fb[s0 + own, q], minlength=len(X))
    return rho, sig.reshape(-1, 3, 3)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--full", action="store_true", help="also N = 1e6")
    ap.add_argument("--sizes", type=int, nargs="*", default=None)
    ap.add_argument("--no-reference", action="store_true")
    ap.add_argument("--reference-size", type=int, default=100_000)
    ap.add_argument("--meshes", default="all", help="all, or a comma list of 3d,2d,1d")
    ap.add_argument("--kernels", default="all",
                    help="all, gauss (Gaussian point/cell and Heaviside only), gauss-point (Gaussian point only) "
                         "or heaviside (Heaviside only)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="deposit each case this many times and report the run of least CPU time")
    args = ap.parse_args(argv)
    sizes = args.sizes or ([10_000, 100_000] + ([1_000_000] if args.full else []))
    w = 1.0
    kernels: list[Kernel] = [Gaussian(w), Gaussian(w, mode="cell"), Heaviside()]
    if args.kernels == "gauss-point":
        kernels = [Gaussian(w)]
    if args.kernels == "heaviside":
        kernels = [Heaviside()]
    if args.kernels == "all":
        kernels += [Lucy(3.0), Lucy(3.0, mode="cell")]
    # warm-up (compilation, cached on disk afterwards)
    small = packing(300)
    for k in kernels:
        for g in grids(small, k.support).values():
            g.deposit(small, k)
    results: dict[tuple[str, str], list[tuple[int, float]]] = {}
    print(f"{'N':>8} {'contacts':>9} {'kernel':<34} {'mesh':<20} {'cells':>9} {'s/snapshot':>10} "
          f"{'cpu s':>8} {'numpy peak MB':>13}")
    ref_stats = None
    for n in sizes:
        snap = packing(n)
        for k in kernels:
            for gname, g in grids(snap, k.support).items():
                if args.meshes != "all" and gname[:2].lower() not in args.meshes.lower().split(","):
                    continue
                best = None
                for _ in range(max(1, args.repeat)):
                    s = None  # the previous run's sums freed before the next one allocates
                    dt, cpu, peak, s = timed(g, snap, k)
                    if best is None or cpu < best[1]:
                        best = (dt, cpu, peak)
                dt, cpu, peak = best
                results.setdefault((k.name, gname), []).append((snap.particles.n, cpu))
                print(f"{snap.particles.n:>8} {snap.contacts.n:>9} {k.name:<34} {gname:<20} {g.n_cells:>9} "
                      f"{dt:>10.3f} {cpu:>8.3f} {peak:>13.0f}", flush=True)
                if (not args.no_reference and n == args.reference_size and gname.startswith("3D")
                        and isinstance(k, Gaussian) and k.mode == "point"):
                    t0 = time.perf_counter()
                    rho, sig = reference_gauss(snap, g, w)
                    tref = time.perf_counter() - t0
                    err_r = np.abs(rho - s.mass).max() / rho.max()
                    err_s = np.abs(sig - s.contact_stress).max() / np.abs(sig).max()
                    ref_stats = (snap.particles.n, tref, dt, err_r, err_s)
                del s  # before the next case allocates its accumulators (process peak RSS = one case)
    print("\nscaling exponent b in cpu time ~ N^b (fit over the sizes run):")
    for (kn, gname), pts in results.items():
        if len(pts) >= 2:
            x = np.log([p[0] for p in pts])
            y = np.log([max(p[1], 1e-6) for p in pts])
            b = np.polyfit(x, y, 1)[0]
            print(f"  {kn:<34} {gname:<20} b = {b:.2f}")
    if ref_stats:
        n, tref, dt, er, es = ref_stats
        print(f"\nnumpy/scipy reference (cKDTree + vectorised), Gaussian point mode, 3D, N={n}: {tref:.1f} s "
              f"vs engine {dt:.2f} s: ratio {tref / dt:.1f}x; max rel. difference density {er:.1e}, "
              f"contact stress {es:.1e}")
    print(f"\nprocess peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
