"""Throughput of the OpenFOAM cloud reader on a 1e5-parcel time directory.

The directory is built by replicating a real one (the bundled demo chute at t = 5, 720 parcels) in a
temporary case: copy k is shifted by k * 0.05 m in x and its origId (and the partners' origId in the
collision records) offset by k * 720; every other entry line is copied verbatim.

    python benchmarks/bench_read_openfoam.py [--parcels 100000]

Single-threaded (numpy parsing, one core). Prints the ASCII bytes parsed, the time of :func:`demcg.readers.openfoam.read_raw` (all files of the
time directory parsed into arrays) and of the full snapshot (plus force recovery), and MB/s.
"""

from __future__ import annotations

import argparse
import re
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from demcg.readers.openfoam import FoamCase, demo_case, read_raw
from demcg.readers.openfoam.cloud import to_snapshot
from demcg.readers.openfoam.lists import read_field_field, read_list

CLOUD = Path("lagrangian") / "kinematicCloud"


def _split(text: str) -> tuple[str, str | None, list[str], str]:
    """(text before the list, uniform value or None, entry lines, text after the list)."""
    hdr_end = text.index("}", text.index("FoamFile")) + 1
    m = re.match(r"(?:\s|//[^\n]*)*(\d+)(\{[^\n]*\})", text[hdr_end:])
    if m is not None:
        return text[: hdr_end + m.start(1)], m.group(2), [], text[hdr_end + m.end():]
    m = re.search(r"^(\d+)\n\(\n", text[hdr_end:], re.M)
    assert m is not None
    end = text.rindex("\n)")
    return text[: hdr_end + m.start()], None, text[hdr_end + m.end() : end].split("\n"), text[end:]


def build(src_case: Path, t: str, copies: int, dst: Path) -> Path:
    for sub in ("system", "constant", "0"):
        shutil.copytree(src_case / sub, dst / sub)
    shutil.copytree(src_case / t / "uniform", dst / t / "uniform")
    sdir, ddir = src_case / t / CLOUD, dst / t / CLOUD
    ddir.mkdir(parents=True)
    n = read_list(sdir / "origId", 1).shape[0]
    lx = 0.05
    for f in sorted(sdir.iterdir()):
        pre, uni, lines, post = _split(f.read_text())
        total = n * copies
        if uni is not None:
            (ddir / f.name).write_text(f"{pre}{total}{uni}{post}")
            continue
        if f.name == "positions":
            pos = read_list(f, 4)
            body = []
            for k in range(copies):
                p = pos.copy()
                p[:, 0] += k * lx
                body.append("\n".join(f"({a!r} {b!r} {c!r}) {int(ci)}" for a, b, c, ci in p.tolist()))
            text = "\n".join(body)
        elif f.name == "origId":
            text = "\n".join(str(i) for i in range(total))
        elif f.name == "collisionRecordsPairOrigIdOfOther":
            counts, vals = read_field_field(f, 1)
            ids = vals[:, 0].astype(np.int64)
            offs = np.concatenate([[0], np.cumsum(counts)])
            body = []
            for k in range(copies):
                for e in range(n):
                    sub = ids[offs[e] : offs[e + 1]] + k * n
                    body.append(f"{counts[e]}(" + " ".join(map(str, sub)) + ")")
            text = "\n".join(body)
        else:
            text = "\n".join(lines * copies)
        (ddir / f.name).write_text(f"{pre}{total}\n(\n{text}{post}")
    (dst / "system" / "controlDict").touch()
    return dst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--parcels", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    src = demo_case()
    n0 = 720
    copies = max(1, round(a.parcels / n0))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        case_dir = build(src, "5", copies, Path(tmp) / "big")
        print(f"built {copies * n0} parcels in {time.perf_counter() - t0:.1f} s")
        size = sum(p.stat().st_size for p in (case_dir / "5" / CLOUD).iterdir())
        case = FoamCase(case_dir)
        e = case.entry(5.0)
        read_raw(case, e)  # warm up (numba cache, page cache)
        best = cpu = float("inf")
        for _ in range(a.repeat):
            t1, c1 = time.perf_counter(), time.process_time()
            raw = read_raw(case, e)
            best = min(best, time.perf_counter() - t1)
            cpu = min(cpu, time.process_time() - c1)
        t2 = time.perf_counter()
        snap = to_snapshot(case, e)
        t_snap = time.perf_counter() - t2
        print(f"parcels {raw.n}, pair records {raw.pair_owner.size}, wall records {raw.wall_owner.size}")
        print(f"files {size / 1e6:.1f} MB, list bodies parsed {raw.nbytes / 1e6:.1f} MB")
        print(f"read_raw (parse all files): {best:.3f} s = {raw.nbytes / 1e6 / best:.0f} MB/s "
              f"({size / 1e6 / best:.0f} MB/s of file); CPU time {cpu:.3f} s = {raw.nbytes / 1e6 / cpu:.0f} MB/s")
        print(f"full snapshot incl. force recovery: {t_snap:.3f} s ({snap.contacts.n} contacts)")


if __name__ == "__main__":
    main()
