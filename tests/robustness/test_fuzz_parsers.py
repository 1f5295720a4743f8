"""Property-based tests of the parsers (hypothesis).

* Random valid OpenFOAM lists (scalars, vectors, labels, uniform ``N{v}``, nested ``k(...)`` lists,
  one-line and multi-line forms), written by the small writer below, are read back equal by
  :mod:`demcg.readers.openfoam.lists` (every number compared with Python's ``float`` of the token).
* Random valid LAMMPS dump files (random column order, several snapshots) round-trip through the
  LAMMPS reader.
* Random corruptions (byte flips, truncations at random offsets, deleted / duplicated lines, injected
  tokens) of the REAL fixture files either raise :class:`InputError` or parse to a valid snapshot;
  nothing else (IndexError, ValueError, UnicodeDecodeError, ...) may leak.

The data written here are synthetic (random numbers); the corrupted files are the real fixtures.
"""

from __future__ import annotations

import gzip
import os
import shutil
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import demcg.readers as readers
from demcg.errors import InputError
from demcg.readers import lammps
from demcg.readers.openfoam.lists import read_field_field, read_list
from demcg.snapshot import Snapshot

FIX = Path(__file__).resolve().parents[1] / "fixtures"
SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# ------------------------------------------------------------------------------------ OpenFOAM writer
HEADER = """/*--------------------------------*- C++ -*----------------------------------*\\
  synthetic list written by tests/robustness/test_fuzz_parsers.py
\\*---------------------------------------------------------------------------*/
FoamFile
{{
    version     2.0;
    format      ascii;
    class       {cls};
    object      data;
}}
// * * * * * * * * * * * * * * * * * * * * * * * * * * * * * * * * * * * * * //

"""
FOOTER = "\n\n// ************************************************************************* //\n"

finite = st.floats(min_value=-1e300, max_value=1e300, allow_nan=False, allow_infinity=False)
labels = st.integers(min_value=0, max_value=2**31 - 1)
num_style = st.sampled_from(["repr", "g", ".6e", "int-ish"])


def fmt(x: float, style: str) -> str:
    if style == "repr":
        return repr(float(x))
    if style == "g":
        return f"{x:.15g}"
    if style == ".6e":
        return f"{x:.6e}"
    return f"{x:.17g}"


def entry_text(vals: list[float], width: int, style: str, is_label: bool) -> str:
    toks = [str(int(v)) if is_label else fmt(v, style) for v in vals]
    return toks[0] if width == 1 else "(" + " ".join(toks) + ")"


@st.composite
def flat_lists(draw: st.DrawFn) -> tuple[str, int, list[list[str]], bool, int]:
    """(file text, width, expected tokens per entry, uniform, count)."""
    kind = draw(st.sampled_from(["scalar", "vector", "label"]))
    width = 3 if kind == "vector" else 1
    is_label = kind == "label"
    style = draw(num_style)
    elem = labels.map(float) if is_label else finite
    n = draw(st.integers(0, 40))
    cls = {"scalar": "scalarField", "vector": "vectorField", "label": "labelField"}[kind]
    if draw(st.booleans()) and n > 0:  # uniform N{v}
        v = draw(st.lists(elem, min_size=width, max_size=width))
        e = entry_text(v, width, style, is_label)
        body = f"{n}{{{e}}}"
        toks = [e.strip("()").split()] * n
        return HEADER.format(cls=cls) + body + FOOTER, width, toks, True, n
    entries = [draw(st.lists(elem, min_size=width, max_size=width)) for _ in range(n)]
    texts = [entry_text(v, width, style, is_label) for v in entries]
    if draw(st.booleans()) and n < 10:  # short lists: one line, as OpenFOAM writes them
        body = f"{n}(" + " ".join(texts) + ")"
    else:
        body = f"{n}\n(\n" + "\n".join(texts) + "\n)"
    return HEADER.format(cls=cls) + body + FOOTER, width, [t.strip("()").split() for t in texts], False, n


@st.composite
def field_fields(draw: st.DrawFn) -> tuple[str, int, list[list[list[str]]]]:
    """A labelFieldField / vectorFieldField: (text, width, tokens per sub-list entry)."""
    width = draw(st.sampled_from([1, 3]))
    is_label = width == 1
    style = draw(num_style)
    elem = labels.map(float) if is_label else finite
    n = draw(st.integers(0, 25))
    lines: list[str] = []
    expect: list[list[list[str]]] = []
    for _ in range(n):
        k = draw(st.integers(0, 12))
        form = draw(st.sampled_from(["inline", "uniform", "multiline"]))
        if k == 0:
            lines.append("0()")
            expect.append([])
            continue
        if form == "uniform":
            v = draw(st.lists(elem, min_size=width, max_size=width))
            e = entry_text(v, width, style, is_label)
            lines.append(f"{k}{{{e}}}")
            expect.append([e.strip("()").split()] * k)
            continue
        ents = [entry_text(draw(st.lists(elem, min_size=width, max_size=width)), width, style, is_label)
                for _ in range(k)]
        if form == "inline":
            lines.append(f"{k}(" + " ".join(ents) + ")")
        else:
            lines.append(f"{k}\n(\n" + "\n".join(ents) + "\n)")
        expect.append([e.strip("()").split() for e in ents])
    cls = "labelFieldField" if is_label else "vectorFieldField"
    body = f"{n}\n(\n" + "\n".join(lines) + "\n)"
    return HEADER.format(cls=cls) + body + FOOTER, width, expect


@SETTINGS
@given(flat_lists())
def test_random_flat_lists_round_trip(case: tuple[str, int, list[list[str]], bool, int]) -> None:
    text, width, toks, _uniform, n = case
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "data"
        p.write_text(text)
        arr = read_list(p, width)
    expect = np.array([[float(t) for t in e] for e in toks], dtype=np.float64).reshape(n, width)
    assert arr.shape == (n, width)
    np.testing.assert_array_equal(arr, expect)  # bit-identical: both are correctly rounded strtod


@SETTINGS
@given(field_fields())
def test_random_field_fields_round_trip(case: tuple[str, int, list[list[list[str]]]]) -> None:
    text, width, expect = case
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "data"
        p.write_text(text)
        counts, vals = read_field_field(p, width)
    assert counts.tolist() == [len(e) for e in expect]
    flat = np.array([[float(t) for t in ent] for sub in expect for ent in sub], dtype=np.float64)
    np.testing.assert_array_equal(vals, flat.reshape(-1, width))


@settings(max_examples=int(os.environ.get("DEMCG_FUZZ_SOUP", "150")), deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(0, 12), soup=st.text(alphabet="0123456789(){} \n.-+eanif", max_size=200),
       width=st.sampled_from([1, 3, 4]), ff=st.booleans(), closed=st.booleans())
def test_token_soup_lists_raise_input_error_or_parse(n: int, soup: str, width: int, ff: bool, closed: bool) -> None:
    """Random strings of list characters after a valid header: the parser (and its compiled walk over
    the field-field tokens) either returns well-formed arrays or raises InputError; never crashes."""
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "data"
        body = f"{n}\n(\n{soup}" + ("\n)" if closed else "")
        p.write_text(HEADER.format(cls="vectorFieldField" if ff else "vectorField") + body + FOOTER)
        try:
            if ff:
                counts, vals = read_field_field(p, min(width, 3))
                assert counts.ndim == 1 and np.all(counts >= 0) and vals.shape == (counts.sum(), min(width, 3))
            else:
                arr = read_list(p, width)
                assert arr.ndim == 2 and arr.shape[1] == width and np.all(np.isfinite(arr))
        except InputError as exc:
            assert "\n" not in str(exc) and str(p) in str(exc)


# ------------------------------------------------------------------------------------ LAMMPS writer
@st.composite
def dumps(draw: st.DrawFn) -> tuple[str, list[dict[str, np.ndarray]], list[int], bool]:
    """A particle dump with 1-3 snapshots; returns (text, per-snapshot arrays, steps, periodic)."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    cols = ["id", "type", "x", "y", "z", "vx", "vy", "vz", "radius", "mass"]
    extra = draw(st.sampled_from([[], ["fx"], ["c_sp[1]", "ix"]]))
    order = draw(st.permutations(cols + extra))
    periodic = draw(st.booleans())
    nsnap = draw(st.integers(1, 3))
    steps = sorted(draw(st.lists(st.integers(0, 10**7), min_size=nsnap, max_size=nsnap, unique=True)))
    lo = rng.uniform(-1, 1, 3)
    hi = lo + rng.uniform(0.1, 2.0, 3)
    out: list[str] = []
    snaps = []
    for s in steps:
        n = int(rng.integers(0, 30))
        ids = rng.permutation(np.arange(1, 10 * n + 2))[:n]
        data = {
            "id": ids.astype(float), "type": rng.integers(1, 3, n).astype(float),
            "x": lo[0] + (hi - lo)[0] * rng.uniform(0.01, 0.99, n),
            "y": lo[1] + (hi - lo)[1] * rng.uniform(0.01, 0.99, n),
            "z": lo[2] + (hi - lo)[2] * rng.uniform(0.01, 0.99, n),
            "vx": rng.normal(size=n), "vy": rng.normal(size=n), "vz": rng.normal(size=n),
            "radius": rng.uniform(1e-3, 1e-2, n), "mass": rng.uniform(1e-6, 1e-3, n),
            "fx": rng.normal(size=n), "c_sp[1]": rng.normal(size=n), "ix": np.zeros(n),
        }
        flag = "pp" if periodic else "ff"
        out += ["ITEM: TIMESTEP", str(s), "ITEM: NUMBER OF ATOMS", str(n), f"ITEM: BOX BOUNDS {flag} {flag} {flag}"]
        out += [f"{float(lo[k])!r} {float(hi[k])!r}" for k in range(3)]
        out.append("ITEM: ATOMS " + " ".join(order))
        for r in range(n):
            out.append(" ".join(str(int(data[c][r])) if c in ("id", "type", "ix") else repr(float(data[c][r]))
                                for c in order))
        snaps.append(data)
    return "\n".join(out) + "\n", snaps, steps, periodic


@SETTINGS
@given(dumps(), st.booleans())
def test_random_lammps_dumps_round_trip(case: tuple[str, list[dict[str, np.ndarray]], list[int], bool],
                                        gz: bool) -> None:
    text, snaps, steps, periodic = case
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d) / "run"
        folder.mkdir()
        p = folder / ("particles_1.dump.gz" if gz else "particles_1.dump")
        p.write_bytes(gzip.compress(text.encode()) if gz else text.encode())
        times = lammps.list_times(p)
        assert times == [float(s) for s in steps]  # no log: time = step number
        got = list(lammps.read_series(p, times))
    assert len(got) == len(snaps)
    for snap, data in zip(got, snaps, strict=True):
        order = np.argsort(data["id"])
        pp = snap.particles
        np.testing.assert_array_equal(pp.id, data["id"][order].astype(np.int64))
        pos = np.column_stack([data[a][order] for a in "xyz"])
        np.testing.assert_allclose(pp.position, pos, rtol=0, atol=1e-15 * (1 + np.abs(pos).max(initial=0)))
        np.testing.assert_array_equal(pp.velocity, np.column_stack([data[a][order] for a in ("vx", "vy", "vz")]))
        np.testing.assert_array_equal(pp.diameter, 2 * data["radius"][order])
        np.testing.assert_array_equal(pp.mass, data["mass"][order])
        assert snap.periodic == (periodic,) * 3
        assert snap.metadata["time_unit"] == "timestep"


# ------------------------------------------------------------------------------------ corruptions
@pytest.fixture(scope="module")
def work() -> Iterator[Path]:
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        for name in ("openfoam/silo", "openfoam/cohesion", "lammps", "mercury", "liggghts"):
            shutil.copytree(FIX / name, root / name)
        (root / "openfoam/silo/1.9").rename(root / "openfoam/silo/1.9.unused")  # read one time only
        vtk_gz = root / "liggghts/post/particles_210000.vtk.gz"
        (root / "liggghts/vtk").mkdir()
        (root / "liggghts/vtk/particles_210000.vtk").write_bytes(gzip.decompress(vtk_gz.read_bytes()))
        yield root


SILO = "openfoam/silo/2/lagrangian/kinematicCloud"
TARGETS: dict[str, tuple[str, list[str]]] = {
    # name: (what to read, files to corrupt)
    "openfoam": ("openfoam/silo", [f"{SILO}/{f}" for f in (
        "positions", "U", "d", "origId", "origProcId", "rho", "f", "torque", "angularMomentum", "nParticle",
        "collisionRecordsPairData", "collisionRecordsPairOrigIdOfOther", "collisionRecordsPairOrigProcOfOther",
        "collisionRecordsWallPRel", "collisionRecordsWallData")] + [
        "openfoam/silo/constant/polyMesh/points", "openfoam/silo/constant/polyMesh/faces",
        "openfoam/silo/constant/polyMesh/owner", "openfoam/silo/constant/polyMesh/boundary",
        "openfoam/silo/constant/kinematicCloudProperties", "openfoam/silo/2/uniform/time",
        "openfoam/silo/log.icoUncoupledKinematicParcelFoam"]),
    "openfoam-cohesion": ("openfoam/cohesion", [f"openfoam/cohesion/0.08/lagrangian/kinematicCloud/{f}" for f in (
        "positions", "collisionRecordsWallPRel", "collisionRecordsWallData", "collisionRecordsPairData")] + [
        "openfoam/cohesion/constant/polyMesh/boundary", "openfoam/cohesion/constant/kinematicCloudProperties",
        "openfoam/cohesion/0/U"]),
    "lammps": ("lammps/post/particles_210000.dump.gz", ["lammps/post/particles_210000.dump.gz",
                                                        "lammps/post/contacts_pp_210000.dump.gz"]),
    "liggghts": ("liggghts/post/particles_210000.dump.gz", ["liggghts/post/contacts_pw_210000.dump",
                                                            "liggghts/post/particles_210000.dump.gz"]),
    "mercury": ("mercury/chute.data.gz", ["mercury/chute.data.gz", "mercury/chute.fstat.gz",
                                          "mercury/chute.restart.gz"]),
    "vtk": ("liggghts/vtk/particles_210000.vtk", ["liggghts/vtk/particles_210000.vtk"]),
}


def corrupt(data: bytes, how: str, pos: float, byte: int, token: str) -> bytes:
    """One random corruption of ``data`` at relative position ``pos``."""
    k = min(int(pos * len(data)), max(len(data) - 1, 0))
    if how == "flip":
        return data[:k] + bytes([byte]) + data[k + 1:]
    if how == "truncate":
        return data[:k]
    lines = data.split(b"\n")
    i = min(int(pos * len(lines)), len(lines) - 1)
    if how == "delete-line":
        return b"\n".join(lines[:i] + lines[i + 1:])
    if how == "duplicate-line":
        return b"\n".join(lines[: i + 1] + lines[i:])
    # inject a token in place of a word
    words = lines[i].split(b" ")
    j = min(int(pos * 7919) % max(len(words), 1), len(words) - 1)
    words[j] = token.encode()
    return b"\n".join(lines[:i] + [b" ".join(words)] + lines[i + 1:])


@settings(max_examples=int(os.environ.get("DEMCG_FUZZ_EXAMPLES", "60")), deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(target=st.sampled_from(sorted(TARGETS)), which=st.integers(0, 100),
       how=st.sampled_from(["flip", "truncate", "delete-line", "duplicate-line", "inject"]),
       pos=st.floats(0.0, 1.0), byte=st.integers(0, 255),
       token=st.sampled_from(["abc", "nan", "inf", "-inf", "1e999", "", "(", ")", "{", "}", "-1", "1.5",
                              "99999999999", "\x00", "\xff", "ITEM:", "#"]),
       raw=st.booleans())
def test_random_corruptions_raise_input_error_or_parse(work: Path, target: str, which: int, how: str, pos: float,
                                                       byte: int, token: str, raw: bool) -> None:
    read_path, files = TARGETS[target]
    rel = files[which % len(files)]
    p = work / rel
    orig = p.read_bytes()
    gz = p.suffix == ".gz"
    if gz and not raw:  # corrupt the text inside the gzip stream
        new = gzip.compress(corrupt(gzip.decompress(orig), how, pos, byte, token), mtime=0)
    else:
        new = corrupt(orig, how, pos, byte, token)
    assume(new != orig)
    p.write_bytes(new)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            snap = readers.read(work / read_path)
        assert isinstance(snap, Snapshot)
        snap.validate()
        assert np.all(np.isfinite(snap.particles.position))
    except InputError as exc:
        msg = str(exc)
        assert "\n" not in msg, msg
        assert str(work) in msg, f"message names no file: {msg}"
    finally:
        p.write_bytes(orig)
