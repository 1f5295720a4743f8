"""Throughput of the OpenFOAM cloud reader, ``writeFormat binary`` against ``ascii`` on the same parcels.

Both time directories are built by replicating a real one: t = 0.06 s of the formats fixture
(``tests/fixtures/openfoam/formats/{ascii,binary}``: the same 200-parcel run written by OpenFOAM v1912 in
ascii and in binary). Copy k is shifted by k * LX in x (LX = the cyclic period, so every copy stays a valid
periodic image) and its origId, and the partners' origId in the collision records, are offset by k * 200;
everything else is copied verbatim (ASCII entry lines, binary records and values).

    python benchmarks/bench_read_openfoam.py [--parcels 100000] [--repeat 5] [--gzip]

Pinned to one core. Reads are interleaved (ascii, binary, ascii, ...), best of ``--repeat``; the file pages
are in the page cache (warm-up read first), so this is parsing speed, not disk speed. Prints per format the
bytes parsed, the time of :func:`demcg.readers.openfoam.read_raw` (every file of the time directory parsed
into arrays and merged, partners matched), MB/s, and the ratio binary / ascii; ``--gzip`` also times the
same directories with every file gzipped (``writeCompression on``).
"""

from __future__ import annotations

import argparse
import gzip
import os
import re
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from demcg.readers.openfoam import FoamCase, read_raw
from demcg.readers.openfoam import binary as fb
from demcg.readers.openfoam.cloud import to_snapshot
from demcg.readers.openfoam.lists import open_list, read_field_field, read_list

REPO = Path(__file__).resolve().parents[1]
FORMATS = REPO / "tests" / "fixtures" / "openfoam" / "formats"
TIME = "0.06"
CLOUD = Path("lagrangian") / "kinematicCloud"
END = b"\n\n// ************************************************************************* //\n"


def _period(case: Path) -> float:
    pts = read_list(case / "constant" / "polyMesh" / "points", 3)
    return float(pts[:, 0].max() - pts[:, 0].min())


def _copy_case(src: Path, dst: Path) -> None:
    for sub in ("system", "constant", "0"):
        shutil.copytree(src / sub, dst / sub)
    shutil.copy2(src / "log.icoUncoupledKinematicParcelFoam", dst)
    shutil.copytree(src / TIME / "uniform", dst / TIME / "uniform")
    (dst / TIME / CLOUD).mkdir(parents=True)


# ------------------------------------------------------------------------------------------------ ascii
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


def build_ascii(src: Path, copies: int, dst: Path) -> Path:
    _copy_case(src, dst)
    sdir, ddir = src / TIME / CLOUD, dst / TIME / CLOUD
    n = read_list(sdir / "origId", 1).shape[0]
    lx = _period(src)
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
    return dst


# ----------------------------------------------------------------------------------------------- binary
def _flat(a: np.ndarray) -> bytes:
    return f"\n{a.shape[0]}\n".encode() + (b"(" + np.ascontiguousarray(a).tobytes() + b")" if a.shape[0] else b"")


def build_binary(src: Path, copies: int, dst: Path) -> Path:
    """The binary time directory replicated: values decoded by dtype, tiled, written in OpenFOAM's layout."""
    _copy_case(src, dst)
    sdir, ddir = src / TIME / CLOUD, dst / TIME / CLOUD
    n = read_list(sdir / "origId", 1).shape[0]
    lx = _period(src)
    shift = np.repeat(np.arange(copies), n)
    for f in sorted(sdir.iterdir()):
        fl = open_list(f)
        assert fl.data is not None
        arch = fb.parse_arch(fl.header, f)
        head = fl.data[: fl.start].rstrip() + b"\n"
        cls = fl.header["class"]
        if cls.startswith("Cloud"):
            ns, nl = (3, 1) if f.name == "positions" else (4, 3)
            sc, lb, _ = fb.read_cloud(fl.data, fl.start, ns, nl, f, arch)
            rec = np.dtype([("o", "u1"), ("s", arch.dtype("scalar"), (ns,)), ("l", arch.dtype("label"), (nl,)),
                            ("c", "u1"), ("nl", "u1")])
            r = np.zeros(n * copies, rec)
            r["o"], r["c"], r["nl"] = 40, 41, 10
            r["s"] = np.tile(sc, (copies, 1))
            r["l"] = np.tile(lb, (copies, 1))
            if f.name == "positions":
                r["s"][:, 0] += shift * lx
            body = f"\n{n * copies}\n(\n".encode() + r.tobytes() + b")\n"
        elif "Compact" in cls:
            kind, width = fb.list_kind(cls, f)
            counts, vals, _ = fb.read_compact(fl.data, fl.start, kind, width, f, arch)
            allc = np.tile(counts, copies)
            offs = np.concatenate([[0], np.cumsum(allc)]).astype(arch.dtype("label"))
            v = np.tile(vals, (copies, 1))
            if f.name == "collisionRecordsPairOrigIdOfOther":
                v = v + (np.repeat(shift, allc) * n).astype(v.dtype)[:, None]
            body = _flat(offs) + _flat(v)
        else:
            kind, width = fb.list_kind(cls, f)
            a, _ = fb.read_flat(fl.data, fl.start, arch.dtype(kind), width, f, arch)
            t = np.tile(a, (copies, 1))
            if f.name == "origId":
                t = np.arange(n * copies, dtype=t.dtype)[:, None]
            body = _flat(t)
        (ddir / f.name).write_bytes(head + body + END)
    return dst


def gzip_copy(case: Path, dst: Path) -> Path:
    shutil.copytree(case, dst)
    for f in (dst / TIME / CLOUD).iterdir():
        f.with_name(f.name + ".gz").write_bytes(gzip.compress(f.read_bytes(), compresslevel=6, mtime=0))
        f.unlink()
    return dst


# ------------------------------------------------------------------------------------------------- main
def _time(case: Path) -> tuple[float, float, int]:
    fc = FoamCase(case)
    e = fc.entry(float(TIME))
    t0, c0 = time.perf_counter(), time.process_time()
    raw = read_raw(fc, e)
    return time.perf_counter() - t0, time.process_time() - c0, raw.nbytes


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--parcels", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--gzip", action="store_true", help="also time the gzipped directories")
    a = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    n0 = read_list(FORMATS / "binary" / TIME / CLOUD / "origId", 1).shape[0]
    copies = max(1, round(a.parcels / n0))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        cases = {"ascii": build_ascii(FORMATS / "ascii", copies, Path(tmp) / "ascii"),
                 "binary": build_binary(FORMATS / "binary", copies, Path(tmp) / "binary")}
        if a.gzip:
            cases["ascii.gz"] = gzip_copy(cases["ascii"], Path(tmp) / "ascii-gz")
            cases["binary.gz"] = gzip_copy(cases["binary"], Path(tmp) / "binary-gz")
        print(f"built {copies * n0} parcels per directory in {time.perf_counter() - t0:.1f} s; "
              f"load average {os.getloadavg()[0]:.2f}")
        ref = to_snapshot(FoamCase(cases["ascii"]), FoamCase(cases["ascii"]).entry(float(TIME)))
        for name, c in cases.items():
            _time(c)  # warm-up: numba cache, page cache
            s = to_snapshot(FoamCase(c), FoamCase(c).entry(float(TIME)))
            assert s.particles.n == ref.particles.n and s.contacts.n == ref.contacts.n, name
        best = {k: (float("inf"), float("inf"), 0) for k in cases}
        for _ in range(a.repeat):
            for name, c in cases.items():
                w, cpu, nb = _time(c)
                best[name] = (min(best[name][0], w), min(best[name][1], cpu), nb)
        print(f"load average after the runs {os.getloadavg()[0]:.2f} (2 cores shared)")
        size = {k: sum(p.stat().st_size for p in (c / TIME / CLOUD).iterdir()) for k, c in cases.items()}
        print(f"{'format':10s} {'file MB':>8s} {'parsed MB':>9s} {'read_raw s':>10s} {'MB/s':>7s} "
              f"{'CPU s':>7s} {'MB/s CPU':>8s} {'us/parcel':>9s}")
        for k, (w, cpu, nb) in best.items():
            print(f"{k:10s} {size[k] / 1e6:8.1f} {nb / 1e6:9.1f} {w:10.3f} {nb / 1e6 / w:7.0f} {cpu:7.3f} "
                  f"{nb / 1e6 / cpu:8.0f} {1e6 * w / (copies * n0):9.2f}")
        for i, what in ((0, "wall"), (1, "CPU")):
            ta, tb = best["ascii"][i], best["binary"][i]
            print(f"binary / ascii ({what}): {best['binary'][2] / tb / (best['ascii'][2] / ta):.1f}x the MB/s, "
                  f"{ta / tb:.1f}x faster per parcel")


if __name__ == "__main__":
    main()
