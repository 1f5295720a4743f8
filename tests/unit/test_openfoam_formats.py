"""OpenFOAM output as production runs write it: binary, compressed, decomposed, reconstructed, and mixes.

The fixtures (``tests/fixtures/openfoam/formats/``, made by ``make_format_fixtures.py`` there) are ONE
200-parcel run of OpenFOAM v1912 written by the solver itself in ascii and in binary, with writeCompression
on, and split by decomposePar / joined by reconstructPar. v1912 refuses to compress binary output (it warns
"Disabled binary format compression"), so the binary-and-compressed variants here are the real binary files
gzipped by the test (other OpenFOAM versions write them so). "mixed" gzips every other file of the decomposed
binary case, meshes included.

The equality table (variant x time): the recovered contact forces reproduce each variant's own ``f``
(forces vs f), and every particle array, every recovered pair and wall force and the coarse-grained fields
equal those of the serial ASCII original to 1e-9 of their maximum (fields vs ASCII). Binary and ASCII differ by
more than the 15-digit rounding: blockMesh's ASCII mesh is rounded, so the two solver runs start 1e-17 m apart
and their trajectories drift to ~1e-12 by 0.06 s (measured; see the table printed by running this file).

    python tests/unit/test_openfoam_formats.py        # prints the table
"""

from __future__ import annotations

import gzip
import re
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import demcg
from demcg.errors import InputError
from demcg.kernels import Gaussian
from demcg.meshes.uniform import UniformGrid
from demcg.readers import openfoam as of
from demcg.readers.openfoam import binary as fb
from demcg.readers.openfoam.lists import open_list, read_field_field, read_list
from openfoam_helpers import FIXTURES

FORMATS = FIXTURES / "formats"
TIMES = (0.03, 0.06)
CLOUD = Path("lagrangian") / "kinematicCloud"
TOL = 1e-9  # the issue's tolerance: round-off amplified by the overlap
FIELDS = ("rho", "u", "sigma", "p")
PARTICLE_ARRAYS = ("position", "velocity", "angular_velocity", "diameter", "mass")
NEVER_COMPRESSED = {"boundary", "time", "cloudProperties", "kinematicCloudOutputProperties",
                    "functionObjectProperties"}


# ------------------------------------------------------------------------------------------ variants
def _gzip_files(case: Path, every: int = 1) -> None:
    """gzip the list files of a copied case (cloud and mesh files; OpenFOAM leaves dictionaries plain)."""
    files = sorted(p for p in case.rglob("*") if p.is_file() and p.suffix != ".gz" and p.name not in NEVER_COMPRESSED
                   and ("lagrangian" in p.parts or "polyMesh" in p.parts))
    for k, p in enumerate(files):
        if k % every == 0:
            p.with_name(p.name + ".gz").write_bytes(gzip.compress(p.read_bytes(), mtime=0))
            p.unlink()


def _gzipped(src: str, every: int = 1) -> Callable[[Path], Path]:
    def make(tmp: Path) -> Path:
        dst = tmp / f"{src}-gz{every}"
        if not dst.exists():
            shutil.copytree(FORMATS / src, dst)
            _gzip_files(dst, every)
        return dst
    return make


def _fixture(name: str) -> Callable[[Path], Path]:
    return lambda tmp: FORMATS / name


VARIANTS: dict[str, Callable[[Path], Path]] = {
    "ascii": _fixture("ascii"),
    "ascii-gz": _fixture("ascii-gz"),
    "ascii-decomposed": _fixture("ascii-decomposed"),
    "ascii-gz-decomposed": _fixture("ascii-gz-decomposed"),
    "binary": _fixture("binary"),
    "binary-decomposed": _fixture("binary-decomposed"),
    "binary-reconstructed": _fixture("binary-reconstructed"),
    "binary-gz (gzip of binary)": _gzipped("binary"),
    "binary-gz-decomposed (gzip)": _gzipped("binary-decomposed"),
    "mixed (every 2nd file gzipped)": _gzipped("binary-decomposed", 2),
}


# ------------------------------------------------------------------------------------------ comparison
def _rel(a: np.ndarray, b: np.ndarray) -> float:
    scale = float(np.abs(a).max()) if a.size else 0.0
    return float(np.abs(a - b).max() / scale) if scale > 0 else float(np.abs(a - b).max(initial=0.0))


def _pairs(s: demcg.Snapshot) -> dict[tuple[int, int], np.ndarray]:
    ids = s.particles.id
    out = {}
    for i, j, f in zip(ids[s.contacts.i].tolist(), ids[s.contacts.j].tolist(), s.contacts.force, strict=True):
        out[(i, j) if i < j else (j, i)] = f if i < j else -f
    return out


def _wall_sums(s: demcg.Snapshot) -> dict[int, np.ndarray]:
    acc = np.zeros((s.particles.n, 3))
    np.add.at(acc, s.walls.i, s.walls.force)
    return dict(zip(s.particles.id.tolist(), acc, strict=True))


def _cg(s: demcg.Snapshot, bounds: np.ndarray) -> dict[str, np.ndarray]:
    grid = UniformGrid(bounds[0], bounds[1], (4, 8, 4))
    f = demcg.coarse_grain(s, grid, Gaussian(width=0.004), fields=list(FIELDS))
    return {k: np.asarray(f[k], dtype=float) for k in FIELDS}


Reference = tuple[demcg.Snapshot, dict[str, np.ndarray]]  # the serial ASCII snapshot and its fields


def compare(reference: Reference, s: demcg.Snapshot) -> dict[str, float]:
    """Max relative differences (to the reference's maximum) of everything a snapshot holds."""
    ref, ca = reference
    oa, ob = np.argsort(ref.particles.id), np.argsort(s.particles.id)
    assert np.array_equal(ref.particles.id[oa], s.particles.id[ob])
    out = {name: _rel(getattr(ref.particles, name)[oa], getattr(s.particles, name)[ob]) for name in PARTICLE_ARRAYS}
    pa, pb = _pairs(ref), _pairs(s)
    assert pa.keys() == pb.keys() and len(pa) == ref.contacts.n == s.contacts.n
    keys = sorted(pa)
    out["pair forces"] = _rel(np.array([pa[k] for k in keys]), np.array([pb[k] for k in keys]))
    wa, wb = _wall_sums(ref), _wall_sums(s)
    assert ref.walls.n == s.walls.n
    ids = sorted(wa)
    out["wall forces"] = _rel(np.array([wa[k] for k in ids]), np.array([wb[k] for k in ids]))
    cb = _cg(s, ref.bounds)
    for k in FIELDS:
        out[f"cg {k}"] = _rel(ca[k], cb[k])
    out["time"] = abs(ref.time - s.time) / ref.time
    return out


def references() -> dict[float, Reference]:
    out = {}
    for t in TIMES:
        s = demcg.read(FORMATS / "ascii", time=t)
        out[t] = (s, _cg(s, s.bounds))
    return out


@pytest.fixture(scope="module")
def reference() -> dict[float, Reference]:
    return references()


def row(name: str, t: float, tmp: Path, reference: dict[float, Reference]) -> dict[str, float]:
    """One row of the equality table: forces vs f (the variant's own) and everything vs the ASCII original."""
    case = VARIANTS[name](tmp)
    chk = of.check_forces(case, t)
    assert chk["nsub_source"] == "log" and chk["n"] == 200
    out = {"forces vs f": chk["rel"], "torques vs torque": chk["rel_torque"]}
    s = demcg.read(case, time=t)
    assert s.metadata["decomposed"] == ("decomposed" in name or "mixed" in name)
    out.update(compare(reference[t], s))
    return out


@pytest.mark.parametrize("t", TIMES)
@pytest.mark.parametrize("name", list(VARIANTS))
def test_equality_table(name: str, t: float, tmp_path_factory: pytest.TempPathFactory,
                        reference: dict[float, Reference]) -> None:
    r = row(name, t, tmp_path_factory.getbasetemp(), reference)
    assert r["forces vs f"] <= TOL and r["torques vs torque"] <= TOL, r
    bad = {k: v for k, v in r.items() if v > TOL}
    assert not bad, f"{name} t={t}: differs from the serial ASCII original: {bad}"
    if name.startswith("ascii") and "decomposed" not in name:  # the same numbers, only compressed
        assert all(v == 0.0 for k, v in r.items() if k not in ("forces vs f", "torques vs torque")), r


def test_binary_and_compressed_are_really_what_they_claim() -> None:
    """The fixtures hold what their names say: binary headers and raw bytes, .gz files, processor dirs."""
    b = open_list(FORMATS / "binary" / "0.06" / CLOUD / "U")
    assert b.binary and b.header["arch"] == "LSB;label=32;scalar=64"
    assert open_list(FORMATS / "binary" / "constant/polyMesh/faces").header["class"] == "faceCompactList"
    assert open_list(FORMATS / "binary" / "0.06" / CLOUD / "collisionRecordsPairData").header["class"] == \
        "vectorFieldCompactField"
    gz = FORMATS / "ascii-gz" / "0.06" / CLOUD
    assert (gz / "positions.gz").is_file() and not (gz / "positions").exists()
    assert (FORMATS / "ascii-gz" / "constant/polyMesh/points.gz").is_file()
    dec = FORMATS / "binary-decomposed"
    assert not (dec / "0.06").exists() and not (dec / "processor0" / "0.06" / CLOUD / "positions").exists()
    assert not (dec / "processor3" / "0.06" / "lagrangian").exists()  # decomposePar: no parcel, no cloud dir
    assert of.FoamCase(dec).decomposed and len(of.FoamCase(dec).processors) == 4


def test_decomposed_coordinates_equal_serial_positions() -> None:
    """Processor clouds hold only barycentric coordinates (binary), converted on the binary processor meshes."""
    for t in TIMES:
        s = demcg.read(FORMATS / "binary-decomposed", time=t)
        b = demcg.read(FORMATS / "binary", time=t)
        oa, ob = np.argsort(b.particles.id), np.argsort(s.particles.id)
        assert np.abs(b.particles.position[oa] - s.particles.position[ob]).max() <= 1e-15


def test_nested_binary_field_fields_equal_ascii() -> None:
    """foamFormatConvert writes the collision records as nested binary lists (labelFieldField in binary)."""
    a, c = FORMATS / "ascii" / "0.06" / CLOUD, FORMATS / "converted" / "0.06" / CLOUD
    assert open_list(c / "collisionRecordsPairData").header["class"] == "vectorFieldField"
    for name, width in (("collisionRecordsPairData", 3), ("collisionRecordsPairOrigIdOfOther", 1),
                        ("collisionRecordsWallPRel", 3)):
        ca, va = read_field_field(a / name, width)
        cc, vc = read_field_field(c / name, width)
        np.testing.assert_array_equal(ca, cc)
        np.testing.assert_array_equal(va, vc)  # converted from the parsed ASCII numbers: bit-identical
    np.testing.assert_array_equal(read_list(a / "f", 3), read_list(c / "f", 3))


def test_nested_binary_errors(tmp_path: Path) -> None:
    """A truncated or corrupted nested binary list of lists (the real converted file, cut or poked)."""
    src = FORMATS / "converted" / "0.06" / CLOUD / "collisionRecordsPairOrigIdOfOther"
    p = tmp_path / "collisionRecordsPairOrigIdOfOther"
    data = src.read_bytes()
    p.write_bytes(data[: int(0.6 * len(data))])
    with pytest.raises(InputError, match=r"sub-list \d+ is not 'k \(k x 4 bytes\)'.*truncated or corrupted"):
        read_field_field(p, 1)
    k = data.index(b"\n\n2\n(")  # a sub-list of 2 labels: claim 3
    p.write_bytes(data[:k] + b"\n\n3\n(" + data[k + 5:])
    with pytest.raises(InputError, match="sub-list"):
        read_field_field(p, 1)
    with pytest.raises(InputError, match="class labelFieldField holds 1 value"):
        read_field_field(src, 3)


def test_foamformatconvert_origid_refused() -> None:
    with pytest.raises(InputError, match=r"origId is -1 for all 200 parcels.*foamFormatConvert.*cannot be "
                                         r"matched") as ei:
        demcg.read(FORMATS / "converted", time=0.06)
    assert str(FORMATS / "converted" / "0.06" / CLOUD / "origId") in str(ei.value)


def test_plain_and_gz_both_present_refused(tmp_path: Path) -> None:
    case = shutil.copytree(FORMATS / "ascii-gz", tmp_path / "c")
    cdir = case / "0.06" / CLOUD
    (cdir / "U").write_bytes(gzip.decompress((cdir / "U.gz").read_bytes()))
    with pytest.raises(InputError, match=r"/U: both U and U.gz exist"):
        demcg.read(case, time=0.06)


# ------------------------------------------------------------------------------------------ arch
def _encode_flat(a: np.ndarray, dtype: np.dtype) -> bytes:
    a = np.ascontiguousarray(a.astype(dtype))
    return f"\n{a.shape[0]}\n".encode() + (b"(" + a.tobytes() + b")" if a.shape[0] else b"")


def reencode(src: Path, dst: Path, arch: fb.Arch) -> None:
    """Rewrite one real binary list file in another arch (values converted, layout kept). SYNTHETIC bytes."""
    fl = open_list(src)
    assert fl.data is not None
    old = fb.parse_arch(fl.header, src)
    head = re.sub(rb'arch\s+"[^"]*";', f'arch        "{arch}";'.encode(), fl.data[: fl.start].rstrip())
    cls = fl.header["class"]
    if cls.startswith("Cloud"):
        ns, nl = (3, 1) if src.name == "positions" else (4, 3)
        sc, lb, _ = fb.read_cloud(fl.data, fl.start, ns, nl, src, old)
        rec = np.dtype([("o", "u1"), ("s", arch.dtype("scalar"), (ns,)), ("l", arch.dtype("label"), (nl,)),
                        ("c", "u1"), ("n", "u1")])
        r = np.zeros(sc.shape[0], rec)
        r["o"], r["c"], r["n"] = 40, 41, 10
        r["s"], r["l"] = sc, lb
        body = f"\n{sc.shape[0]}\n(\n".encode() + r.tobytes() + b")\n"
    else:
        kind, width = fb.list_kind(cls, src)
        if "Compact" in cls:
            counts, vals, _ = fb.read_compact(fl.data, fl.start, kind, width, src, old)
            offs = np.concatenate([[0], np.cumsum(counts)])
            body = _encode_flat(offs, arch.dtype("label")) + _encode_flat(vals, arch.dtype(kind))
        else:
            vals, _ = fb.read_flat(fl.data, fl.start, old.dtype(kind), width, src, old)
            body = _encode_flat(vals, arch.dtype(kind))
    dst.write_bytes(head + b"\n" + body + b"\n\n// ************ //\n")


@pytest.mark.parametrize("arch", ["MSB;label=32;scalar=64", "LSB;label=64;scalar=64", "MSB;label=64;scalar=32",
                                  "LSB;label=32;scalar=32"])
def test_arch_is_honoured(arch: str, tmp_path: Path) -> None:
    """SYNTHETIC re-encoding of the real binary case (cloud and mesh) into another byte order / label and
    scalar width: every value read back equals the original (rounded to float32 where scalar=32)."""
    a = fb.parse_arch({"arch": arch}, tmp_path)
    case = shutil.copytree(FORMATS / "binary", tmp_path / "c")
    files = [*(case / "0.06" / CLOUD).iterdir(), *(case / "constant" / "polyMesh" / n for n in
                                                    ("points", "faces", "owner", "neighbour"))]
    for p in files:
        reencode(p, p, a)
    assert open_list(case / "0.06" / CLOUD / "d").header["arch"] == arch
    src = FORMATS / "binary"

    def same(x: np.ndarray, y: np.ndarray, scalar: bool) -> None:
        np.testing.assert_array_equal(y, x.astype(np.float32).astype(np.float64) if scalar and a.scalar == 4 else x)

    for rel, width in (("positions", 4), ("coordinates", 7), ("d", 1), ("U", 3), ("origId", 1)):
        x, y = read_list(src / "0.06" / CLOUD / rel, width), read_list(case / "0.06" / CLOUD / rel, width)
        ns = {"positions": 3, "coordinates": 4}.get(rel, width if rel != "origId" else 0)
        same(x[:, :ns], y[:, :ns], True)
        np.testing.assert_array_equal(x[:, ns:], y[:, ns:])
    ca, va = read_field_field(src / "0.06" / CLOUD / "collisionRecordsPairData", 3)
    cb, vb = read_field_field(case / "0.06" / CLOUD / "collisionRecordsPairData", 3)
    np.testing.assert_array_equal(ca, cb)
    same(va, vb, True)
    np.testing.assert_array_equal(read_field_field(src / "constant/polyMesh/faces", 1)[1],
                                  read_field_field(case / "constant/polyMesh/faces", 1)[1])
    if a.scalar == 4:  # float32 states cannot reproduce the float64 run's forces: the default refuses, saying why
        from demcg.readers.openfoam.reconcile import ReconcileError

        with pytest.raises(ReconcileError, match="reconcile='off'"):
            demcg.read(case, time=0.06)
    s = demcg.read(case, time=0.06, reconcile="off" if a.scalar == 4 else "auto")
    r = demcg.read(src, time=0.06)
    assert s.particles.n == 200 and s.contacts.n == r.contacts.n
    if a.scalar == 8:  # exact values: the same snapshot
        np.testing.assert_array_equal(s.particles.position, r.particles.position)
        np.testing.assert_array_equal(s.contacts.force, r.contacts.force)


def test_binary_uniform_and_empty_lists(tmp_path: Path) -> None:
    """SYNTHETIC bytes in the binary grammar: an empty list is the bare count, N{v} is uniform, a 0-parcel
    compact list is '1(0) 0'."""
    hdr = (b'FoamFile\n{\n    format      binary;\n    class       %s;\n    arch        "LSB;label=32;scalar=64";\n'
           b'    object      x;\n}\n// * * //\n')
    p = tmp_path / "x"
    p.write_bytes(hdr % b"scalarField" + b"\n0\n\n// *** //\n")
    assert read_list(p, 1).shape == (0, 1)
    p.write_bytes(hdr % b"vectorField" + b"\n4{" + np.array([1.0, 2.0, 3.0]).tobytes() + b"}\n")
    np.testing.assert_array_equal(read_list(p, 3), np.tile([1.0, 2.0, 3.0], (4, 1)))
    p.write_bytes(hdr % b"labelFieldCompactField" + b"\n1\n(" + np.zeros(1, "<i4").tobytes() + b")\n0\n")
    c, v = read_field_field(p, 1)
    assert c.size == 0 and v.shape == (0, 1)
    p.write_bytes(hdr % b"Cloud<basicKinematicCollidingParcel>" + b"\n0\n(\n)\n")
    assert read_list(p, 4).shape == (0, 4)
    with pytest.raises(InputError, match="class scalarField holds 1 value"):
        p.write_bytes(hdr % b"scalarField" + b"\n0\n")
        read_list(p, 3)


def equality_table(tmp: Path) -> str:
    """The table as text: one line per variant and time, the largest relative difference of each kind."""
    ref = references()
    lines = [f"{'variant':32s} {'t':>5s} {'forces vs f':>11s} {'particles':>9s} {'pair f':>8s} {'wall f':>8s} "
             f"{'cg fields':>9s}   (max relative difference; fields vs the serial ASCII original)"]
    for name in VARIANTS:
        for t in TIMES:
            r = row(name, t, tmp, ref)
            part = max(r[k] for k in PARTICLE_ARRAYS)
            cg = max(r[f"cg {k}"] for k in FIELDS)
            lines.append(f"{name:32s} {t:5.2f} {r['forces vs f']:11.1e} {part:9.1e} {r['pair forces']:8.1e} "
                         f"{r['wall forces']:8.1e} {cg:9.1e}")
    return "\n".join(lines)


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        print(equality_table(Path(d)))
