"""CPU time of the force reconciliation against the plain read of the same OpenFOAM time.

    python benchmarks/bench_reconcile.py [CASE] [--time 0.05] [--repeat 3]

CASE defaults to the hopper6 fixture (259 parcels of OpenFOAM's hopper tutorial written with writePrecision
6); pass a whole run (e.g. the tutorial's 3300 parcels, reconstructed or decomposed) for the real target
("a few seconds"). Interleaved, best of ``--repeat``: :func:`demcg.readers.openfoam.read_time` with
``reconcile="off"`` (read, plain force recovery, check) and with ``reconcile="on"``, and the solve alone
(:func:`demcg.readers.openfoam.reconcile.solve` on the same inputs). Process CPU time (``time.process_time``),
so that the other load on the machine counts less; prints the load average beside it.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from pathlib import Path

from demcg.readers.openfoam import FoamCase, read_raw, read_time, recover
from demcg.readers.openfoam import check as ck
from demcg.readers.openfoam import reconcile as rc
from demcg.readers.openfoam.cloud import resolve_nsub
from demcg.readers.openfoam.forces import contact_model

HOPPER6 = Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "openfoam" / "hopper6"


def _cpu(fn: object) -> float:
    c0 = time.process_time()
    fn()  # type: ignore[operator]
    return time.process_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("case", nargs="?", type=Path, default=HOPPER6)
    ap.add_argument("--time", default="0.05")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    warnings.simplefilter("ignore")
    fc = FoamCase(a.case)
    e = fc.entry(a.time)
    raw = read_raw(fc, e)
    model = contact_model(fc.cloud_properties, fc.wall_patches, fc.root / "constant" / f"{fc.cloud}Properties")
    n, _ = resolve_nsub(fc, e, raw, model, None)
    dt_s = fc.delta_t(e) / n
    inp = ck.inputs(fc, raw, recover(raw, fc, model, dt_s), dt_s, model)
    digits, _ = ck.precision(fc, raw)
    read_time(a.case, a.time, reconcile="off")  # warm-up (numba, page cache)
    best = {"plain read": float("inf"), "reconciled read": float("inf"), "solve": float("inf")}
    for _ in range(a.repeat):
        best["plain read"] = min(best["plain read"], _cpu(lambda: read_time(a.case, a.time, reconcile="off")))
        best["reconciled read"] = min(best["reconciled read"], _cpu(lambda: read_time(a.case, a.time, reconcile="on")))
        best["solve"] = min(best["solve"], _cpu(lambda: rc.solve(inp, model, digits, a.case, fc.empty_axis)))
    print(f"{a.case} t = {a.time}: {raw.n} parcels, {raw.pair_owner.size} pair and {raw.wall_owner.size} wall "
          f"records, {digits} digits; load average {os.getloadavg()[0]:.1f}")
    for k, v in best.items():
        print(f"  {k:16s} {v:7.2f} s CPU  ({v / best['plain read']:.2f} x the plain read)")


if __name__ == "__main__":
    main()
