"""The readers' fast text path (whole file at once, rows parsed by pandas' C parser) against the straightforward
line-by-line parse: the same blocks, the same floats bit for bit, the same errors.

REAL fixtures: every LAMMPS/LIGGGHTS dump and the MercuryDPM .data/.fstat under tests/fixtures (slices of real
runs, see their README.md). SYNTHETIC variants of them (blank lines, trailing spaces, CRLF, a bad value, a short
block) check that anything unusual gives what the line-by-line reader gives.
"""

from __future__ import annotations

import gzip
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from demcg.errors import InputError
from demcg.readers import mercury as M
from demcg.readers import text
from demcg.readers.lammps import dump as D

FIX = Path(__file__).parents[1] / "fixtures"
DUMPS = sorted(p for p in FIX.glob("**/*.dump*") if p.name != "in.dump")
DATA = sorted(FIX.glob("**/*.data*"))
FSTAT = sorted(FIX.glob("**/*.fstat*"))


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype
                and a.shape == b.shape and a.tobytes() == b.tobytes())
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


def _dump_fields(b: D.DumpBlock) -> tuple[Any, ...]:
    return (b.timestep, b.kind, b.columns, b.data, b.lo, b.hi, b.flags, b.line, b.time, b.units, b.full_precision_box)


def _no_fallback(monkeypatch: pytest.MonkeyPatch) -> None:
    def fail(*a: Any, **k: Any) -> Any:
        raise AssertionError("the line-by-line reader was used")

    monkeypatch.setattr(D, "_line_blocks", fail)
    monkeypatch.setattr(M, "_line_data_blocks", fail)
    monkeypatch.setattr(M, "_line_fstat_index", fail)


def _dump_result(path: Path, reader: Any) -> Any:
    try:
        return [_dump_fields(b) for b in reader(path)]
    except InputError as exc:
        return str(exc)


@pytest.fixture(params=["pandas", "loadtxt"])
def parser(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Every block parsed by pandas (the big blocks' parser), or by np.loadtxt (the small ones')."""
    monkeypatch.setattr(text, "PANDAS_FROM", 0 if request.param == "pandas" else 1 << 62)
    return str(request.param)


def test_the_fixtures_are_read_by_the_fast_path(monkeypatch: pytest.MonkeyPatch, parser: str) -> None:
    assert len(DUMPS) >= 10 and DATA and FSTAT
    ref = {p: [_dump_fields(b) for b in D._line_blocks(p, None, True)] for p in DUMPS}
    refd = {p: [(b.time, b.header, b.rows, b.line) for b in M._line_data_blocks(p, None)] for p in DATA}
    _no_fallback(monkeypatch)
    for p in DUMPS:
        assert _same([_dump_fields(b) for b in D.read_blocks(p)], ref[p]), p
    for p in DATA:
        assert _same([(b.time, b.header, b.rows, b.line) for b in M._data_blocks(p, None)], refd[p]), p


def test_fstat_blocks_equal_the_line_by_line_parse(parser: str) -> None:
    for p in FSTAT:
        M._FSTAT.clear()
        fast, ranges = M._fstat_entry(p)
        assert fast == M._line_fstat_index(p)
        (key,) = M._FSTAT
        for k, (t, _) in enumerate(fast):
            rows = M._fast_fstat_rows(p, ranges, k)
            M._FSTAT[key] = (fast, None)  # the line-by-line parse of the same block
            ref = M._fstat_block(p, t)
            assert rows is not None and ref is not None and _same(rows, ref.rows), (p, t)
            M._FSTAT[key] = (fast, ranges)


def _variants(text: str) -> dict[str, str]:
    """Unusual but readable, or broken, variants of a dump's text (SYNTHETIC)."""
    lines = text.splitlines(keepends=True)
    k = next(i for i, ln in enumerate(lines) if ln.startswith("ITEM: ATOMS")) + 3
    bad = lines[k].split()
    bad[2] = "1.0x"
    return {
        "blank lines between blocks": text + "\n\n" + text.replace("ITEM: TIMESTEP\n", "ITEM: TIMESTEP\n7", 1),
        "trailing spaces": "".join(ln.rstrip("\n") + "  \n" if not ln.startswith("ITEM") else ln for ln in lines),
        "no final newline": text.rstrip("\n"),
        "crlf": text.replace("\n", "\r\n"),
        "a bad value": "".join(lines[:k]) + " ".join(bad) + "\n" + "".join(lines[k + 1:]),
        "a blank line among the rows": "".join(lines[:k]) + "\n" + "".join(lines[k:]),
        "a short block": "".join(lines[:-1]),
        "a row too long": "".join(lines[:k]) + lines[k].rstrip("\n") + " 1\n" + "".join(lines[k + 1:]),
        "nan": "".join(lines[:k]) + " ".join(["nan"] + lines[k].split()[1:]) + "\n" + "".join(lines[k + 1:]),
    }


@pytest.mark.parametrize("name", ["blank lines between blocks", "trailing spaces", "no final newline", "crlf",
                                  "a bad value", "a blank line among the rows", "a short block", "a row too long",
                                  "nan"])
def test_unusual_dumps_read_as_line_by_line(tmp_path: Path, name: str, parser: str) -> None:
    src = next(p for p in DUMPS if "lammps_pour_walls" in str(p) and "part_" in p.name)
    text = gzip.decompress(src.read_bytes()).decode()
    path = tmp_path / "part_8000.dump"
    path.write_bytes(_variants(text)[name].encode())
    ref = _dump_result(path, lambda p: D._line_blocks(p, None, True))
    assert _same(_dump_result(path, D.read_blocks), ref), name
    if name in ("a bad value", "a blank line among the rows", "a short block", "nan"):
        assert isinstance(ref, str) and "part_8000.dump:" in ref  # an error, naming the file and line
    # a scan without parsing (parse=False) gives the same headers (or the same error)
    def scan(blocks: Any) -> Any:
        try:
            return [(b.timestep, b.line, b.n) for b in blocks]
        except InputError as exc:
            return str(exc)

    assert scan(D.read_blocks(path, parse=False)) == scan(D._line_blocks(path, None, False))


@pytest.mark.parametrize("edit", ["bad value", "short block", "blank lines", "extra row"])
def test_unusual_mercury_data_read_as_line_by_line(tmp_path: Path, edit: str, parser: str) -> None:
    text = gzip.decompress(DATA[0].read_bytes()).decode() if DATA[0].suffix == ".gz" else DATA[0].read_text()
    lines = text.splitlines(keepends=True)
    if edit == "bad value":
        lines[5] = lines[5].replace(" ", " x", 1)
    elif edit == "short block":
        lines = lines[:-1]
    elif edit == "blank lines":
        lines = lines + ["\n", "\n"] + lines
    else:
        lines = lines + lines[-1:]
    path = tmp_path / "chute.data"
    path.write_text("".join(lines))

    def result(reader: Any) -> Any:
        try:
            return [(b.time, b.header, b.rows, b.line) for b in reader(path, None)]
        except InputError as exc:
            return str(exc)

    ref = result(M._line_data_blocks)
    assert _same(result(M._data_blocks), ref)
    assert isinstance(ref, str) == (edit != "blank lines")


# ------------------------------------------------------------------ fast_float's edge cases in DEM dumps (SYNTHETIC)
#: values a DEM dump can hold, as LAMMPS/LIGGGHTS (printf %g, %.16e) or MercuryDPM (C++ streams) write them
EDGE = ["1e-310", "4.9406564584124654e-324", "2.2250738585072011e-308", "2.2250738585072014e-308", "-0", "-0.0",
        "0", "-0e0", "1e-400", "1.7976931348623157e308", "0.30000000000000004", "0.1234567890123456789",
        "9007199254740993", "123456789012345678901234567890", "12", "+1.5", ".5", "1.", "-.5", "1E5", "5e+05",
        "1e05", "00012", "6.02214076e+23", "-2.5e-05"]


def _rows(tokens: list[str], ncol: int, trailing: str = "") -> bytes:
    return "".join(" ".join(tokens[k:k + ncol]) + trailing + "\n" for k in range(0, len(tokens), ncol)).encode()


@pytest.mark.parametrize("trailing", ["", " "])
def test_parse_block_gives_the_bits_of_float(trailing: str, parser: str) -> None:
    """Subnormals, -0, 17- and 30-digit numbers, integers in float columns, and 30000 random values printed with
    17, 16 (%.16e) and 6 (%g) digits: the fast parse gives exactly float()'s bits (a space after the last value
    of a row, as in LAMMPS's dump local, or none)."""
    rng = np.random.default_rng(7)
    x = rng.standard_normal(10000) * 10.0 ** rng.integers(-320, 300, 10000)
    toks = EDGE * 4 + [f"{v:.17g}" for v in x] + [f"{v:.16e}" for v in x] + [f"{v:.6g}" for v in x]
    toks = toks[: len(toks) // 5 * 5]
    got = text.parse_block(_rows(toks, 5, trailing), len(toks) // 5, 5)
    ref = np.array([float(t) for t in toks]).reshape(-1, 5)
    assert got is not None and got.shape == ref.shape and got.tobytes() == ref.tobytes()
    assert np.signbit(got.ravel()[EDGE.index("-0")]) and got.ravel()[0] == 1e-310


#: rows the fast parse must not take (pandas would read the letters as NaN, inf or booleans, or the spacing
#: shifts a value): each falls to the line-by-line parse, which reads or refuses it as before
ODD = {"nan": "nan", "-nan (LAMMPS's printf)": "-nan", "inf": "inf", "-inf": "-inf", "NaN": "NaN",
       "TRUE": "TRUE", "None": "None", "NA": "NA", "underscore": "1_000", "tab": "1\t2", "two spaces": "1  2",
       "leading space": " 1", "1e400 (overflows to inf)": "1e400", "D exponent": "1D5", "empty": ""}


@pytest.mark.parametrize("name", sorted(ODD))
def test_odd_values_go_to_the_line_by_line_parse(name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(text, "PANDAS_FROM", 0)
    lines = ["1 2 3\n"] * 3 + [f"{ODD[name]} 5 6\n" if name not in ("tab", "two spaces") else f"{ODD[name]} 3\n"]
    rows = "".join(lines)
    assert text.parse_block(rows.encode(), 4, 3) is None
    try:
        ref: Any = text.parse_rows(lines, 3, tmp_path / "x", 1)
    except InputError as exc:
        ref = str(exc)
    if name in ("underscore", "tab", "two spaces", "leading space"):  # read as before: float() takes "1_000",
        assert isinstance(ref, np.ndarray) and ref[3, 0] == (1000.0 if name == "underscore" else 1.0)  # any blanks
    else:
        assert isinstance(ref, str) and "x:4" in ref, ref


@pytest.mark.parametrize("rows", ["1 2 3\n1 2\n", "1 2 3\n1 2 3 4\n", "1 2\n1 2 3\n", "1 2 3 \n1 2 3 4 \n",
                                  "1 2 3 \n1 2 3 4\n", "1 2 3 \n1 2 \n", "1 2 3\n\n", "1 2 3 4\n1 2 3 4\n"])
def test_a_wrong_count_of_values_is_never_read(rows: str, parser: str) -> None:
    """A short or a long row, with or without a space after its last value, anywhere in the block: None (the
    line-by-line parse names the row), never values shifted into other columns or dropped."""
    assert text.parse_block(rows.encode(), 2, 3) is None


def test_nan_as_lammps_prints_it_is_refused_naming_the_line(tmp_path: Path, parser: str) -> None:
    """LAMMPS prints a NaN force as ``-nan`` (glibc printf): the reader refuses the dump, naming file and line."""
    src = next(p for p in DUMPS if "lammps_pour_walls" in str(p) and "part_" in p.name)
    lines = gzip.decompress(src.read_bytes()).decode().splitlines(keepends=True)
    k = next(i for i, ln in enumerate(lines) if ln.startswith("ITEM: ATOMS")) + 2
    w = lines[k].split()
    lines[k] = " ".join(w[:-1] + ["-nan"]) + "\n"
    path = tmp_path / "part_8000.dump"
    path.write_text("".join(lines))
    with pytest.raises(InputError, match=rf"part_8000\.dump:{k + 1}: value '-nan' in column {len(w)} .* not finite"):
        list(D.read_blocks(path))


def test_ids_beyond_2_53_are_refused_not_rounded(tmp_path: Path, parser: str) -> None:
    """An atom id of 2**53 + 1 (LAMMPS -DLAMMPS_BIGBIG) parses as the float 2**53: the reader refuses it, naming its
    line, where it would have become another atom's id; 2**53 - 1 is read exactly."""
    from demcg.readers import lammps as L

    src = FIX / "lammps" / "post" / "particles_210000.dump.gz"
    lines = gzip.decompress(src.read_bytes()).decode().splitlines(keepends=True)
    k = next(i for i, ln in enumerate(lines) if ln.startswith("ITEM: ATOMS")) + 1
    cols = lines[k - 1].split()[2:]
    at = cols.index("id")
    for big, ok in ((2**53 + 1, False), (2**53 - 1, True)):
        w = lines[k].split()
        w[at] = str(big)
        path = tmp_path / "particles_210000.dump"
        path.write_text("".join(lines[:k] + [" ".join(w) + "\n"] + lines[k + 1:]))
        if ok:
            snap = next(L.read_series(path, L.list_times(path), contacts=False))
            assert int(snap.particles.id.max()) == big
        else:
            with pytest.raises(InputError, match=rf"particles_210000\.dump:{k + 1}: atom id 9007199254740992 is "
                                                 r"2\^53 or more"):
                next(L.read_series(path, L.list_times(path), contacts=False))


def test_first_header_reads_the_first_block_of_every_fixture_dump(tmp_path: Path) -> None:
    """The contact files' kinds are told from their first header, read from the file's first 64 KB: the same block
    as the whole-file scan gives (data None), and for a damaged header the same error."""
    for p in DUMPS:
        assert _same(_dump_fields(D.first_header(p)), _dump_fields(next(D.read_blocks(p, parse=False)))), p
    bad = tmp_path / "pair_1.dump"
    bad.write_text("ITEM: TIMESTEP\n1\nITEM: NUMBER OF ENTRIES\nx\nITEM: ENTRIES a b\n")
    with pytest.raises(InputError, match=r"pair_1\.dump:4: bad number of atoms/entries 'x'"):
        D.first_header(bad)


def test_a_bad_contact_dump_names_its_line(tmp_path: Path) -> None:
    """A contact dump's wanted block is parsed in the read that indexes the file: its error still comes out of the
    reader naming the contact file and line."""
    from demcg.readers import lammps as L

    post = FIX / "lammps" / "post"
    for name in ("particles_210000.dump.gz", "contacts_pp_210000.dump.gz"):
        lines = gzip.decompress((post / name).read_bytes()).decode().splitlines(keepends=True)
        if name.startswith("contacts"):
            lines[11] = lines[11].replace(lines[11].split()[3], "1.0.0", 1)
        (tmp_path / name[:-3]).write_text("".join(lines))
    (tmp_path / "log.lammps").write_bytes((FIX / "lammps" / "log.lammps").read_bytes())
    path = tmp_path / "particles_210000.dump"
    with pytest.raises(InputError, match=r"contacts_pp_210000\.dump:12: non-numeric value '1\.0\.0'"):
        list(L.read_series(path, L.list_times(path)))


def test_demcg_info_on_small_snapshots_does_not_import_pandas() -> None:
    """pandas (~0.3 s to import) parses only blocks of 1 MB or more: ``demcg info`` on a run of small snapshots (the
    LAMMPS fixture: 2770 atoms, ~0.8 MB a dump) never imports it (a fresh interpreter)."""
    import json
    import subprocess
    import sys

    code = ("import contextlib, io, json, sys\nfrom demcg.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):\n"
            f"    rc = main(['info', {str(FIX / 'lammps' / 'post')!r}])\n"
            "print(json.dumps([rc, 'pandas' in sys.modules, 'numpy' in sys.modules]))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == [0, False, True]  # read (numpy), without pandas
