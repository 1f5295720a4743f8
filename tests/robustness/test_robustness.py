"""Bad input is rejected with ONE line naming the file (and line or entry) and what is wrong.

Every case copies a REAL fixture (tests/fixtures/{openfoam,lammps,mercury}) into tmp_path, corrupts it
programmatically (truncate, delete a line, change a count, inject abc/nan/inf, remove a file, make it
binary, swap a model name, ...) and asserts that reading it raises :class:`InputError` (a
:class:`DemcgError`) whose one-line message names the corrupted file and says what is wrong. The same
table is run through the CLI (``demcg info``): exit code 2, one line on stderr, no traceback.

Also here: an empty cloud is valid (zero particles, zero coarse-grained fields), a time directory still
being written is reported (not a crash), and ``--debug`` shows the traceback.
"""

from __future__ import annotations

import gzip
import re
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import demcg.readers as readers
from demcg.cli import main as cli_main
from demcg.errors import DemcgError, InputError
from demcg.readers.openfoam.lists import read_list

FIX = Path(__file__).resolve().parents[1] / "fixtures"
SILO_CLOUD = "2/lagrangian/kinematicCloud"
COH_CLOUD = "0.08/lagrangian/kinematicCloud"
LMP_P = "post/particles_210000.dump.gz"
LMP_C = "post/contacts_pp_210000.dump.gz"
LIG_W = "post/contacts_pw_210000.dump"
MER_D = "chute.data.gz"
MER_F = "chute.fstat.gz"
MER_R = "chute.restart.gz"
VTK = "post/particles_210000.vtk"
VTP = "post/particles_210000.vtp"


# ------------------------------------------------------------------------------------------ corruptions
def _rd(p: Path) -> bytes:
    b = p.read_bytes()
    return gzip.decompress(b) if p.suffix == ".gz" else b


def _wr(p: Path, b: bytes) -> None:
    p.write_bytes(gzip.compress(b, mtime=0) if p.suffix == ".gz" else b)


def rm(*rels: str) -> Callable[[Path], None]:
    def f(root: Path) -> None:
        for r in rels:
            (root / r).unlink()
    return f


def empty(rel: str) -> Callable[[Path], None]:
    return lambda root: (root / rel).write_bytes(b"")


def cut_raw(rel: str, frac: float) -> Callable[[Path], None]:
    """Truncate the file's bytes (a .gz file becomes a corrupt gzip stream)."""
    def f(root: Path) -> None:
        p = root / rel
        b = p.read_bytes()
        p.write_bytes(b[: int(len(b) * frac)])
    return f


def cut_text(rel: str, frac: float) -> Callable[[Path], None]:
    """Truncate the (decompressed) text mid-way, as a file still being written."""
    def f(root: Path) -> None:
        p = root / rel
        b = _rd(p)
        _wr(p, b[: int(len(b) * frac)])
    return f


def sub(rel: str, pattern: str, repl: str, count: int = 1, nth: int = 0) -> Callable[[Path], None]:
    """Regex substitution on the (decompressed) text; ``nth`` skips the first matches."""
    def f(root: Path) -> None:
        p = root / rel
        t = _rd(p).decode()
        ms = list(re.finditer(pattern, t, flags=re.M))
        assert len(ms) > nth, f"{pattern!r} not found in {rel}"
        sel = ms[nth : nth + count]
        for m in reversed(sel):
            t = t[: m.start()] + m.expand(repl) + t[m.end():]
        _wr(p, t.encode())
    return f


def flip_gz(rel: str) -> Callable[[Path], None]:
    """Overwrite 64 bytes in the middle of a gzip stream with zeros."""
    def f(root: Path) -> None:
        p = root / rel
        b = bytearray(p.read_bytes())
        k = len(b) // 2
        b[k : k + 64] = bytes(64)
        p.write_bytes(bytes(b))
    return f


def binary_body(rel: str) -> Callable[[Path], None]:
    """Keep the ASCII FoamFile header, replace the list with binary bytes (as writeFormat binary)."""
    def f(root: Path) -> None:
        p = root / rel
        t = p.read_bytes()
        k = t.index(b"(", t.index(b"// * *"))
        rng = np.random.default_rng(0)
        p.write_bytes(t[: k + 1] + rng.integers(0, 256, 4000, dtype=np.uint8).tobytes() + b")\n")
    return f


def bsub(rel: str, old: bytes, new: bytes) -> Callable[[Path], None]:
    """Replace the first occurrence of ``old`` by ``new`` in the raw bytes (binary files)."""
    def f(root: Path) -> None:
        p = root / rel
        b = p.read_bytes()
        assert old in b, f"{old!r} not in {rel}"
        p.write_bytes(b.replace(old, new, 1))
    return f


def bpoke(rel: str, after: bytes, offset: int, data: bytes) -> Callable[[Path], None]:
    """Overwrite bytes ``offset`` bytes after the first ``after`` (binary files: values, delimiters)."""
    def f(root: Path) -> None:
        p = root / rel
        b = bytearray(p.read_bytes())
        k = b.index(after) + len(after) + offset
        b[k : k + len(data)] = data
        p.write_bytes(bytes(b))
    return f


def bdrop_last(rel: str, n: int, itemsize: int) -> Callable[[Path], None]:
    """A well-formed binary list one entry shorter: ``n-1`` in the count, the last entry's bytes removed."""
    def f(root: Path) -> None:
        p = root / rel
        b = p.read_bytes()
        k = b.index(f"\n{n}\n(".encode())
        body = k + len(f"\n{n}\n(")
        p.write_bytes(b[:k] + f"\n{n - 1}\n(".encode() + b[body : body + (n - 1) * itemsize] + b[body + n * itemsize:])
    return f


def bshift_offset(rel: str, n: int) -> Callable[[Path], None]:
    """Move one start offset of a compact list of lists by one (still rising): the per-parcel record counts
    change while the values stay, so they disagree with the other record files."""
    def f(root: Path) -> None:
        p = root / rel
        b = bytearray(p.read_bytes())
        k = b.index(f"\n{n + 1}\n(".encode()) + len(f"\n{n + 1}\n(")
        o = np.frombuffer(bytes(b[k : k + 4 * (n + 1)]), "<i4").copy()
        j = int(np.argmax((o[1:-1] > o[:-2]) & (o[1:-1] < o[2:]))) + 1  # strictly inside a rising run
        o[j] -= 1
        b[k : k + 4 * (n + 1)] = o.tobytes()
        p.write_bytes(bytes(b))
    return f


def vtk(then: Callable[[Path], None] | None = None) -> Callable[[Path], None]:
    """Decompress the LIGGGHTS particle VTK file (the reader takes plain .vtk), then corrupt it."""
    def f(root: Path) -> None:
        gz = root / "post" / "particles_210000.vtk.gz"
        (root / VTK).write_bytes(gzip.decompress(gz.read_bytes()))
        gz.unlink()
        if then is not None:
            then(root)
    return f


def vtp_truncated(root: Path) -> None:
    """The real particle VTK file converted to XML .vtp (pyvista), then cut mid-way."""
    import pyvista as pv

    pv.read(str(root / VTK)).save(str(root / VTP), binary=True)
    (root / VTK).unlink()
    cut_raw(VTP, 0.5)(root)


def binary_vtk(root: Path) -> None:
    (root / VTK).write_bytes(np.random.default_rng(1).integers(0, 256, 5000, dtype=np.uint8).tobytes())


def decompose_then(then: Callable[[Path], None]) -> Callable[[Path], None]:
    """Split the serial case into processor0/1 (real entries moved between files), then corrupt it."""
    def f(root: Path) -> None:
        from openfoam_helpers import split_list_file

        for tdir in [root / "1.9", root / "2"]:
            cloud = tdir / "lagrangian/kinematicCloud"
            x = read_list(cloud / "positions", 4)[:, 0]
            m0 = x < np.median(x)
            outs = [root / f"processor{k}" / tdir.name for k in range(2)]
            for fl in cloud.iterdir():
                split_list_file(fl, [m0, ~m0], [o / "lagrangian/kinematicCloud" / fl.name for o in outs])
            for o in outs:
                shutil.copytree(tdir / "uniform", o / "uniform")
            shutil.rmtree(tdir)
        then(root)
    return f


def both(*fs: Callable[[Path], None]) -> Callable[[Path], None]:
    def f(root: Path) -> None:
        for g in fs:
            g(root)
    return f


# first entry lines of OpenFOAM lists ("(x y z) celli", "(u v w)", "0.005", "2(7 9)")
_VEC = r"^\(([-0-9.e+]+) "
_SCAL = r"^([-0-9.e+]+)$"
_COUNT = r"^624$"


@dataclass(frozen=True)
class Case:
    id: str
    fixture: str
    corrupt: Callable[[Path], None]
    culprit: str  # path (relative to the fixture copy) the message must name
    reason: str  # regex the message must match
    target: str = ""  # what to read (relative to the copy)


S, C = "openfoam/silo", "openfoam/cohesion"
SC, CC = SILO_CLOUD, COH_CLOUD
# the formats fixture: one 200-parcel run written by OpenFOAM v1912 in binary, ascii + writeCompression,
# decomposed, foamFormatConvert'ed (tests/fixtures/openfoam/make_format_fixtures.py)
B, BD, GZ, CV = "openfoam/formats/binary", "openfoam/formats/binary-decomposed", "openfoam/formats/ascii-gz", \
    "openfoam/formats/converted"
BC = "0.06/lagrangian/kinematicCloud"
ARCH = b'"LSB;label=32;scalar=64"'
NAN = np.array([np.nan]).tobytes()
CASES: list[Case] = [
    # ---- OpenFOAM: missing / empty / truncated / partially written files
    Case("of-positions-missing", S, rm(f"{SC}/positions", f"{SC}/coordinates"), f"{SC}/positions", "missing"),
    Case("of-U-missing-time-being-written", S, rm(f"{SC}/U"), f"{SC}/U", "missing"),
    Case("of-d-missing", S, rm(f"{SC}/d"), f"{SC}/d", "missing"),
    Case("of-origId-missing", S, rm(f"{SC}/origId"), f"{SC}/origId", "missing"),
    Case("of-positions-empty", S, empty(f"{SC}/positions"), f"{SC}/positions", "empty"),
    Case("of-U-truncated-mid-list", S, cut_text(f"{SC}/U", 0.6), f"{SC}/U", "truncated"),
    Case("of-pairdata-truncated-mid-list", S, cut_text(f"{SC}/collisionRecordsPairData", 0.5),
         f"{SC}/collisionRecordsPairData", "truncated"),
    Case("of-wallprel-missing", S, rm(f"{SC}/collisionRecordsWallPRel"), f"{SC}/collisionRecordsWallPRel",
         "missing"),
    Case("of-f-missing-with-contacts", S, rm(f"{SC}/f"), f"{SC}/f", "missing"),
    Case("of-points-missing", S, rm("constant/polyMesh/points"), "constant/polyMesh/points", "missing"),
    Case("of-points-truncated", S, cut_text("constant/polyMesh/points", 0.5), "constant/polyMesh/points",
         "truncated"),
    Case("of-cloudProperties-missing", S, rm("constant/kinematicCloudProperties"),
         "constant/kinematicCloudProperties", "missing"),
    Case("of-controlDict-missing", S, rm("system/controlDict"), "system/controlDict", "missing"),
    Case("of-decomposed-processor-time-being-written", S,
         decompose_then(lambda r: shutil.rmtree(r / "processor1/2")), "processor1/2", "still being written"),
    Case("of-decomposed-processor-U-missing", S,
         decompose_then(rm("processor0/2/lagrangian/kinematicCloud/U")), "processor0/2/lagrangian/kinematicCloud/U",
         "missing"),
    # ---- OpenFOAM: counts that disagree with the entries / lengths that disagree
    Case("of-positions-count-up", S, sub(f"{SC}/positions", _COUNT, "625"), f"{SC}/positions", "announces 625"),
    Case("of-d-count-down", S, sub(f"{SC}/d", _COUNT, "623"), f"{SC}/d", "announces 623"),
    Case("of-U-entry-deleted-lengths-disagree", S,
         both(sub(f"{SC}/U", r"^\(.*\)\n", "", nth=5), sub(f"{SC}/U", _COUNT, "623")), f"{SC}/U",
         "623 entries but the other cloud files have 624"),
    Case("of-pairdata-count-down", S, sub(f"{SC}/collisionRecordsPairData", _COUNT, "620"),
         f"{SC}/collisionRecordsPairData", "list of lists"),
    Case("of-pair-record-counts-disagree", S,
         sub(f"{SC}/collisionRecordsPairOrigIdOfOther", r"^2\((\d+) (\d+)\)$", r"1(\1)"),
         f"{SC}/collisionRecordsPairOrigIdOfOther", "disagree|entries|list of lists"),
    # ---- OpenFOAM: non-numeric / NaN / inf / non-integer labels / binary
    Case("of-U-abc", S, sub(f"{SC}/U", _VEC, r"(abc ", nth=10), f"{SC}/U", r"'abc'.*not a number"),
    Case("of-d-nan", S, sub(f"{SC}/d", _SCAL, "nan", nth=3), f"{SC}/d", "not finite"),
    Case("of-U-inf", S, sub(f"{SC}/U", _VEC, r"(inf ", nth=7), f"{SC}/U", "not finite"),
    Case("of-positions-nan", S, sub(f"{SC}/positions", _VEC, r"(nan ", nth=0), f"{SC}/positions", "not finite"),
    Case("of-pairdata-nan", S, sub(f"{SC}/collisionRecordsPairData", r"\(\(([-0-9.e+]+) ", "((nan "),
         f"{SC}/collisionRecordsPairData", "not finite"),
    Case("of-origId-not-integer", S, sub(f"{SC}/origId", _SCAL, "1.5", nth=2), f"{SC}/origId", "integer"),
    Case("of-U-format-binary", S, sub(f"{SC}/U", r"format\s+ascii;", "format      binary;"), f"{SC}/U",
         "binary"),
    Case("of-positions-binary-bytes", S, binary_body(f"{SC}/positions"), f"{SC}/positions", "binary|not a number"),
    Case("of-U-no-FoamFile-header", S, sub(f"{SC}/U", r"FoamFile\n\{[^}]*\}", ""), f"{SC}/U", "FoamFile"),
    Case("of-U-text-after-list", S, lambda r: (r / SC / "U").open("a").write("garbage\n"), f"{SC}/U",
         "unexpected text"),
    Case("of-faces-label-out-of-range", S, sub("constant/polyMesh/faces", r"^4\((\d+) ", r"4(99999999 ", nth=3),
         "constant/polyMesh/faces", "point"),
    # ---- OpenFOAM: inconsistent content
    Case("of-pair-record-names-missing-parcel", S,
         sub(f"{SC}/collisionRecordsPairOrigIdOfOther", r"^2\((\d+) ", r"2(999999 "),
         f"{SC}/collisionRecordsPairOrigIdOfOther", "does not exist"),
    Case("of-pair-model-unknown", S, sub("constant/kinematicCloudProperties", r"pairModel\s+\w+;",
                                         "pairModel pairFancyModel;"), "constant/kinematicCloudProperties",
         "pairModel pairFancyModel is not supported"),
    Case("of-wall-model-unknown", S, sub("constant/kinematicCloudProperties", r"wallModel\s+\w+;",
                                         "wallModel wallFancyModel;"), "constant/kinematicCloudProperties",
         "wallModel wallFancyModel is not supported"),
    Case("of-pair-coeff-missing", S, sub("constant/kinematicCloudProperties", r"^\s*alpha\s+[^;]+;\n", ""),
         "constant/kinematicCloudProperties", "alpha"),
    Case("of-pair-coeff-abc", S, sub("constant/kinematicCloudProperties", r"^(\s*)alpha\s+[^;]+;", r"\1alpha abc;"),
         "constant/kinematicCloudProperties", "alpha.*number"),
    Case("of-cloudProperties-garbage", S, sub("constant/kinematicCloudProperties", r"subModels", "subModels {{{"),
         "constant/kinematicCloudProperties", "cannot parse"),
    Case("of-nParticle-2", S, sub(f"{SC}/nParticle", r"^624\{1\}$", "624{2}"), f"{SC}/nParticle", "nParticle"),
    Case("of-duplicate-origId", S, sub(f"{SC}/origId", r"^(\d+)$", "0", nth=2), f"{SC}/origId",
         "same .origProcId, origId"),
    Case("of-negative-diameter", S, sub(f"{SC}/d", _SCAL, "-0.005", nth=4), f"{SC}/d", "positive"),
    Case("of-uniform-time-garbage", S, sub("2/uniform/time", r"value\s+[^;]+;", "value {{ ;"), "2/uniform/time",
         "cannot parse"),
    Case("of-cohesion-wall-coeffs-missing", C, sub("constant/kinematicCloudProperties", r"^(\s*)poissonsRatio\s+[^;]+;\n",
                                                   "", nth=1),
         "constant/kinematicCloudProperties", "poissonsRatio"),
    Case("of-cohesion-wall-patch-without-faces", C,
         sub("constant/polyMesh/boundary", r"(type\s+wall;\s+inGroups\s+1\(wall\);\s+nFaces\s+)63;", r"\g<1>0;"),
         "constant/polyMesh/boundary", "no faces|faces"),
    Case("of-cohesion-walldata-nan", C, sub(f"{CC}/collisionRecordsWallData", r"\(\(([-0-9.e+]+) ", "((inf "),
         f"{CC}/collisionRecordsWallData", "not finite"),
    # ---- OpenFOAM writeFormat binary: truncated, sizes that disagree with the bytes, arch, bad values
    Case("of-bin-U-truncated", B, cut_raw(f"{BC}/U", 0.6), f"{BC}/U", "truncated"),
    Case("of-bin-positions-truncated", B, cut_raw(f"{BC}/positions", 0.5), f"{BC}/positions", "truncated"),
    Case("of-bin-pairdata-truncated", B, cut_raw(f"{BC}/collisionRecordsPairData", 0.7),
         f"{BC}/collisionRecordsPairData", "truncated"),
    Case("of-bin-U-count-up", B, bsub(f"{BC}/U", b"\n200\n(", b"\n201\n("), f"{BC}/U", "201 entries.*disagree"),
    Case("of-bin-d-count-down", B, bsub(f"{BC}/d", b"\n200\n(", b"\n199\n("), f"{BC}/d", "199 entries.*disagree"),
    Case("of-bin-arch-unknown", B, bsub(f"{BC}/U", ARCH, b'"LSB;label=16;scalar=64"'), f"{BC}/U",
         "arch 'LSB;label=16;scalar=64' is not understood"),
    Case("of-bin-arch-scalar32-on-64-bit-data", B, bsub(f"{BC}/U", ARCH, b'"LSB;label=32;scalar=32"'), f"{BC}/U",
         "arch LSB;label=32;scalar=32.*disagree"),
    Case("of-bin-arch-label64-on-32-bit-data", B, bsub(f"{BC}/origId", ARCH, b'"LSB;label=64;scalar=64"'),
         f"{BC}/origId", "arch LSB;label=64;scalar=64"),
    Case("of-bin-U-nan", B, bpoke(f"{BC}/U", b"\n200\n(", 8 * 3 * 7 + 8, NAN), f"{BC}/U", "entry 7: value nan is not finite"),
    Case("of-bin-positions-nan", B, bpoke(f"{BC}/positions", b"\n200\n(\n(", 0, NAN), f"{BC}/positions",
         "entry 0: value nan is not finite"),
    Case("of-bin-positions-record-corrupt", B, bpoke(f"{BC}/positions", b"\n200\n(\n(", 28, b"X"),
         f"{BC}/positions", "record 0 of the binary cloud list"),
    Case("of-bin-origId-lengths-disagree", B, bdrop_last(f"{BC}/origId", 200, 4), f"{BC}/origId",
         "199 entries but the other cloud files have 200"),
    Case("of-bin-pair-record-counts-disagree", B, bshift_offset(f"{BC}/collisionRecordsPairOrigIdOfOther", 200),
         f"{BC}/collisionRecordsPairOrigIdOfOther", "record counts per parcel disagree"),
    Case("of-bin-pair-offsets-corrupt", B, bpoke(f"{BC}/collisionRecordsPairData", b"\n201\n(", 20,
                                                  np.array([10**6], "<i4").tobytes()),
         f"{BC}/collisionRecordsPairData", "start offset .* inconsistent"),
    Case("of-bin-format-ascii-over-binary-body", B, bsub(f"{BC}/U", b"format      binary;", b"format      ascii;"),
         f"{BC}/U", "binary data where ASCII numbers are expected"),
    Case("of-bin-faces-truncated", B, cut_raw("constant/polyMesh/faces", 0.5), "constant/polyMesh/faces",
         "truncated"),
    Case("of-bin-decomposed-coordinates-truncated", BD, cut_raw(f"processor0/{BC}/coordinates", 0.5),
         f"processor0/{BC}/coordinates", "truncated"),
    Case("of-bin-decomposed-processor-points-truncated", BD, cut_raw("processor1/constant/polyMesh/points", 0.6),
         "processor1/constant/polyMesh/points", "truncated"),
    Case("of-bin-foamFormatConvert-origId", CV, lambda r: None, f"{BC}/origId",
         "origId is -1 for all 200 parcels, as v1912's foamFormatConvert"),
    # ---- OpenFOAM writeCompression on (NAME.gz)
    Case("of-gz-U-corrupt-bytes", GZ, flip_gz(f"{BC}/U.gz"), f"{BC}/U.gz", "cannot decompress"),
    Case("of-gz-U-truncated-stream", GZ, cut_raw(f"{BC}/U.gz", 0.5), f"{BC}/U.gz", "cannot decompress"),
    Case("of-gz-U-text-truncated", GZ, cut_text(f"{BC}/U.gz", 0.6), f"{BC}/U.gz", "truncated"),
    Case("of-gz-U-and-plain-U-both", GZ, lambda r: (r / BC / "U").write_bytes(gzip.decompress((r / BC / "U.gz")
                                                                                             .read_bytes())),
         f"{BC}/U", "both U and U.gz exist"),
    Case("of-gz-points-truncated", GZ, cut_raw("constant/polyMesh/points.gz", 0.5), "constant/polyMesh/points.gz",
         "cannot decompress"),
    # ---- issue 17's traps that are bad input (tests/robustness/ has the rest)
    Case("of-angularMomentum-missing-with-records", S, rm(f"{SC}/angularMomentum"), f"{SC}/angularMomentum",
         "missing while the cloud has \\d+ collision records"),
    Case("of-pairdata-parenthesis-lost", S, sub(f"{SC}/collisionRecordsPairData", r"^(2\(\(.*\))\)$", r"\1"),
         f"{SC}/collisionRecordsPairData", "not closed"),
    Case("of-pairdata-parenthesis-moved", S, sub(f"{SC}/collisionRecordsPairData",
                                                 r"^2\(\((\S+) (\S+) (\S+)\) \(", r"2((\1 \2) (\3 "),
         f"{SC}/collisionRecordsPairData", "3 numbers"),
    Case("lmp-units-unknown", "lammps", sub("log.lammps", r"^units\s+si", "units furlong"), "log.lammps",
         "unknown LAMMPS unit system 'furlong'", LMP_P),
    # ---- LAMMPS / LIGGGHTS
    Case("lmp-particle-dump-missing", "lammps", rm(LMP_P), LMP_P, "no such file", LMP_P),
    Case("lmp-gz-truncated", "lammps", cut_raw(LMP_P, 0.5), LMP_P, "gzip", LMP_P),
    Case("lmp-gz-corrupt-bytes", "lammps", flip_gz(LMP_P), LMP_P, "gzip", LMP_P),
    Case("lmp-missing-ITEM-NUMBER", "lammps", sub(LMP_P, r"^ITEM: NUMBER OF ATOMS\n", ""), LMP_P, "ITEM", LMP_P),
    Case("lmp-missing-ITEM-BOX", "lammps", sub(LMP_P, r"^ITEM: BOX BOUNDS.*\n", ""), LMP_P, "ITEM", LMP_P),
    Case("lmp-missing-ITEM-ATOMS", "lammps", sub(LMP_P, r"^ITEM: ATOMS.*\n", ""), LMP_P, "ITEM", LMP_P),
    Case("lmp-count-up", "lammps", sub(LMP_P, r"^2770$", "2771"), LMP_P, "truncated snapshot", LMP_P),
    Case("lmp-count-down", "lammps", sub(LMP_P, r"^2770$", "2769"), LMP_P, "NUMBER OF ATOMS", LMP_P),
    Case("lmp-rows-truncated", "lammps", cut_text(LMP_P, 0.7), LMP_P, "truncated|values, expected", LMP_P),
    Case("lmp-header-column-missing", "lammps", sub(LMP_P, r"^ITEM: ATOMS id type ", "ITEM: ATOMS id "), LMP_P,
         "row has 33 values, expected 32", LMP_P),
    Case("lmp-row-abc", "lammps", sub(LMP_P, r"^(\d+) (\d+) ([-0-9.e+]+) ", r"\1 \2 abc ", nth=20), LMP_P,
         "non-numeric value 'abc'", LMP_P),
    Case("lmp-row-nan", "lammps", sub(LMP_P, r"^(\d+) (\d+) ([-0-9.e+]+) ", r"\1 \2 nan ", nth=30), LMP_P,
         "not finite", LMP_P),
    Case("lmp-row-inf-radius", "lammps", sub(LMP_P, r" 0\.005 ", " inf ", nth=3), LMP_P, "not finite", LMP_P),
    Case("lmp-duplicate-id", "lammps", sub(LMP_P, r"^2 2 ", "1 2 "), LMP_P, "appears twice", LMP_P),
    Case("lmp-radius-column-renamed", "lammps", sub(LMP_P, r" radius ", " rad "), LMP_P, "missing column", LMP_P),
    Case("lmp-contact-unknown-atom", "lammps", sub(LMP_C, r"^(\d+) (\d+) ", r"99999 \2 ", nth=5), LMP_C,
         "not in the particle dump", LMP_P),
    Case("lmp-contact-abc", "lammps", sub(LMP_C, r"^(\d+) (\d+) ", r"\1 abc ", nth=3), LMP_C,
         "non-numeric value 'abc'", LMP_P),
    Case("lmp-contact-count-up", "lammps", sub(LMP_C, r"^ITEM: NUMBER OF ENTRIES\n(\d+)$", r"ITEM: NUMBER OF ENTRIES\n99999"),
         LMP_C, "truncated", LMP_P),
    Case("lig-wall-row-short", "liggghts", sub(LIG_W, r"^([-0-9.e+]+) ", "", nth=4), LIG_W, "values, expected",
         LMP_P),
    # ---- particle VTK (LIGGGHTS dump custom/vtk)
    Case("vtk-truncated", "liggghts", vtk(cut_text(VTK, 0.5)), VTK, "truncated", VTK),
    Case("vtk-array-abc", "liggghts", vtk(sub(VTK, r"^radius 1 2770 double\n(\S+)", r"radius 1 2770 double\nabc")),
         VTK, "'abc' in array radius is not a number", VTK),
    Case("vtk-radius-nan", "liggghts", vtk(sub(VTK, r"^radius 1 2770 double\n(\S+)", r"radius 1 2770 double\nnan")),
         VTK, "not finite", VTK),
    Case("vtp-truncated", "liggghts", vtk(vtp_truncated), VTP, "cannot read as VTK", VTP),
    Case("vtk-binary-garbage", "liggghts", vtk(binary_vtk), VTK, "not a legacy VTK file", VTK),
    # ---- MercuryDPM
    Case("mer-data-missing", "mercury", rm(MER_D), MER_D, "no such file", MER_D),
    Case("mer-header-count-up", "mercury", sub(MER_D, r"^2296 ", "2297 "), MER_D, "truncated block", MER_D),
    Case("mer-header-count-down", "mercury", sub(MER_D, r"^2296 ", "2295 "), MER_D, "announce", MER_D),
    Case("mer-header-2d-but-3d-lines", "mercury", sub(MER_D, r"^2296 (\S+) (\S+) (\S+) \S+ (\S+) (\S+) \S+ *$",
                                                       r"2296 \1 \2 \3 \4 \5"), MER_D,
         "particle line has 14 values, expected 8", MER_D),
    Case("mer-data-abc", "mercury", sub(MER_D, r"^([-0-9.e+]+) ", "abc ", nth=10), MER_D, "non-numeric value 'abc'",
         MER_D),
    Case("mer-data-nan", "mercury", sub(MER_D, r"^([-0-9.e+]+) ", "nan ", nth=10), MER_D, "not finite", MER_D),
    Case("mer-header-nan", "mercury", sub(MER_D, r"^2296 ", "nan "), MER_D, "header|first line", MER_D),
    Case("mer-data-truncated", "mercury", cut_text(MER_D, 0.5), MER_D, "truncated|values, expected", MER_D),
    Case("mer-data-gz-corrupt", "mercury", flip_gz(MER_D), MER_D, "gzip", MER_D),
    Case("mer-fstat-unknown-particle", "mercury", sub(MER_F, r"^(\S+) (\d+) (\d+) ", r"\1 \2 99999 ", nth=2), MER_F,
         "contact names particle", MER_D),
    Case("mer-fstat-abc", "mercury", sub(MER_F, r"^(\S+) (\d+) (\d+) (\S+) ", r"\1 \2 \3 abc ", nth=2), MER_F,
         "non-numeric value 'abc'", MER_D),
    Case("mer-fstat-gz-truncated", "mercury", cut_raw(MER_F, 0.5), MER_F, "gzip", MER_D),
    Case("mer-restart-gz-corrupt", "mercury", flip_gz(MER_R), MER_R, "gzip|expected", MER_D),
    Case("mer-negative-radius", "mercury", sub(MER_D, r"^(\S+ \S+ \S+ \S+ \S+ \S+) 0\.5 ", r"\1 -0.5 ", nth=3),
         MER_D, "radius must be positive", MER_D),
]


def _prepare(case: Case, tmp_path: Path) -> tuple[Path, Path]:
    root = tmp_path / "case"
    shutil.copytree(FIX / case.fixture, root)
    case.corrupt(root)
    return root, root / case.target


def _check_message(msg: str, case: Case, root: Path) -> None:
    assert "\n" not in msg.strip(), msg
    assert str(root / case.culprit) in msg, f"message does not name {root / case.culprit}: {msg}"
    assert re.search(case.reason, msg), f"message does not say {case.reason!r}: {msg}"


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_corrupted_input_raises_input_error(case: Case, tmp_path: Path) -> None:
    root, target = _prepare(case, tmp_path)
    with pytest.raises(InputError) as ei:
        readers.read(target)
    assert isinstance(ei.value, DemcgError)
    _check_message(str(ei.value), case, root)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_corrupted_input_cli_exit_2_one_line(case: Case, tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    root, target = _prepare(case, tmp_path)
    code = cli_main(["info", str(target)])
    out, err = capfd.readouterr()
    assert code == 2, (out, err)
    assert "Traceback" not in err and "Traceback" not in out
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ")
    _check_message(lines[0], case, root)


def test_table_is_large_and_distinct() -> None:
    assert len(CASES) >= 30
    assert len({c.id for c in CASES}) == len(CASES)


# ------------------------------------------------------------------------------------------ valid edge cases
def _empty_lists(cloud: Path) -> None:
    """Rewrite every file of a cloud directory as an empty list ``0()`` (header kept), as OpenFOAM writes
    a cloud that has lost all its parcels on one processor."""
    for f in cloud.iterdir():
        t = f.read_bytes()
        k = t.index(b"// * *")
        k = t.index(b"\n", k) + 1
        f.write_bytes(t[:k] + b"\n0()\n\n// ******** //\n")


@pytest.mark.parametrize("style", ["empty-directory", "empty-lists"])
def test_empty_cloud_is_valid(style: str, tmp_path: Path) -> None:
    root = tmp_path / "silo"
    shutil.copytree(FIX / "openfoam/silo", root)
    cloud = root / SILO_CLOUD
    if style == "empty-directory":  # OpenFOAM leaves the directory empty when there are no parcels
        for f in cloud.iterdir():
            f.unlink()
    else:
        _empty_lists(cloud)
    s = readers.read(root, time=2.0)
    assert s.particles.n == 0 and s.contacts.n == 0 and s.walls.n == 0
    assert s.particles.position.shape == (0, 3)
    np.testing.assert_array_equal(s.contact_virial(), np.zeros((3, 3)))
    # the other time is untouched
    assert readers.read(root, time=1.9).particles.n == 624
    # coarse-graining the empty snapshot gives zero fields (not NaN, not an error)
    from demcg.api import coarse_grain
    from demcg.kernels import Gaussian, Heaviside
    from demcg.meshes.uniform import UniformGrid

    grid = UniformGrid.from_snapshot(s, shape=(5, 7))
    for kernel in (Heaviside(), Gaussian(width=0.005, mode="cell")):
        f = coarse_grain(s, grid, kernel)
        for name in ("rho", "phi", "u", "sigma", "p", "T", "coordination", "fabric"):
            a = np.asarray(f[name])
            assert a.shape[0] == grid.n_cells and np.all(a == 0.0), name


def test_empty_lammps_snapshot_is_valid(tmp_path: Path) -> None:
    root = tmp_path / "lammps"
    shutil.copytree(FIX / "lammps", root)
    p = root / LMP_P
    t = _rd(p).decode()
    head, _ = t.split("ITEM: ATOMS", 1)
    cols = t.split("ITEM: ATOMS", 1)[1].split("\n", 1)[0]
    _wr(p, (head.replace("\n2770\n", "\n0\n") + "ITEM: ATOMS" + cols + "\n").encode())
    s = readers.read(p, contacts=False)
    assert s.particles.n == 0 and s.contacts.n == 0


def test_debug_flag_shows_the_traceback(tmp_path: Path) -> None:
    case = next(c for c in CASES if c.id == "of-U-abc")
    root, target = _prepare(case, tmp_path)
    with pytest.raises(InputError):  # --debug re-raises instead of printing one line
        cli_main(["--debug", "info", str(target)])


def test_cli_subprocess_one_line_and_debug_traceback(tmp_path: Path) -> None:
    """The real console script path: python -m demcg, stderr as the user sees it."""
    case = next(c for c in CASES if c.id == "lmp-gz-truncated")
    root, target = _prepare(case, tmp_path)
    r = subprocess.run([sys.executable, "-m", "demcg", "info", str(target)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2, r
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    _check_message(lines[0], case, root)
    r = subprocess.run([sys.executable, "-m", "demcg", "--debug", "info", str(target)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode != 0 and "Traceback" in r.stderr and "InputError" in r.stderr


FIELDS_CASES = [c for c in CASES if c.id in {
    "of-U-missing-time-being-written", "of-U-truncated-mid-list", "of-d-nan", "of-pair-model-unknown",
    "of-positions-binary-bytes", "lmp-gz-truncated", "lmp-contact-unknown-atom", "mer-header-count-down",
    "mer-fstat-unknown-particle", "vtk-truncated"}]


@pytest.mark.parametrize("command", ["fields", "profile"])
@pytest.mark.parametrize("case", FIELDS_CASES, ids=[c.id for c in FIELDS_CASES])
def test_corrupted_input_fields_and_profile_exit_2(case: Case, command: str, tmp_path: Path,
                                                    capfd: pytest.CaptureFixture[str]) -> None:
    root, target = _prepare(case, tmp_path)
    out = tmp_path / ("out" if command == "fields" else "out.csv")
    args = ["--grid", "4x4x1", "--average", "z"] if command == "fields" else ["--bins", "5"]
    code = cli_main([command, str(target), "-o", str(out), "--kernel", "heaviside", *args])
    _, err = capfd.readouterr()
    assert code == 2 and "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    _check_message(lines[0], case, root)
    assert not out.exists() or not any(out.iterdir())  # nothing written
