"""OpenFOAM cloud files: nothing damaged is read as if intact, nothing missing is replaced by zeros.

Issue 17, item 4, on copies of the real silo fixture (624 parcels with pair and wall collision records):

* a cloud with collision records but no ``angularMomentum`` file was read with zero angular velocities,
  so the recovered tangential damping forces were wrong without a word: it is now an error (the choice
  made here: refuse, rather than mark the forces), while a cloud without any collision record may lack it;
* a nested list with a parenthesis moved or missing (``2((a b c) (d e f)`` and the next line) was read
  as if intact (or called "truncated" without a line): every list is now checked for balanced
  parentheses and per-entry counts, and the error names the line.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import demcg
from demcg.errors import InputError

FIX = Path(__file__).resolve().parents[1] / "fixtures"
CLOUD = "2/lagrangian/kinematicCloud"
RECORDS = ("collisionRecordsPairData", "collisionRecordsPairOrigIdOfOther", "collisionRecordsPairOrigProcOfOther",
           "collisionRecordsWallData", "collisionRecordsWallPRel", "collisionRecordsPairAccessed",
           "collisionRecordsWallAccessed")


@pytest.fixture()
def silo(tmp_path: Path) -> Path:
    root = tmp_path / "silo"
    shutil.copytree(FIX / "openfoam" / "silo", root)
    return root


def _edit(path: Path, fn: Callable[[list[str]], int]) -> int:
    """Apply ``fn`` to the lines of ``path`` (it returns the 1-based line it changed); write them back."""
    lines = path.read_text().split("\n")
    k = fn(lines)
    path.write_text("\n".join(lines))
    return k


def _first(lines: list[str], pattern: str, nth: int = 0) -> int:
    hits = [k for k, ln in enumerate(lines) if re.match(pattern, ln)]
    return hits[nth]


# ------------------------------------------------------------------------------ angularMomentum
def test_angular_momentum_missing_with_collision_records_is_an_error(silo: Path) -> None:
    cloud = silo / CLOUD
    (cloud / "angularMomentum").unlink()
    with pytest.raises(InputError) as ei:
        demcg.read(silo, time=2.0)
    msg = str(ei.value)
    assert str(cloud / "angularMomentum") in msg and "missing" in msg and "collision records" in msg, msg
    assert "\n" not in msg


def test_angular_momentum_may_be_missing_without_collision_records(silo: Path) -> None:
    cloud = silo / CLOUD
    (cloud / "angularMomentum").unlink()
    for name in RECORDS:
        (cloud / name).unlink()
    with pytest.warns(UserWarning, match="no contact record"):  # f without records: refused unless "off"
        snap = demcg.read(silo, time=2.0, reconcile="off")
    assert snap.particles.n == 624 and snap.contacts.n == 0
    np.testing.assert_array_equal(snap.particles.angular_velocity, 0.0)
    assert any("angularMomentum" in n for n in snap.metadata["notes"])


# ------------------------------------------------------------------------------ nested lists
def _pair_line(lines: list[str], count: int = 2) -> int:
    return _first(lines, rf"^{count}\(\(")


@pytest.fixture(params=["interpreted", "compiled"])
def walk_mode(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """The structure walks run as Python (small bodies) or compiled by numba (large ones): both, here."""
    from demcg.readers.openfoam import nesting, walks

    monkeypatch.setattr(nesting, "COMPILE_ABOVE_BYTES", 10**12 if request.param == "interpreted" else -1)
    monkeypatch.setattr(walks, "INTERPRET_BUDGET", 10**15)  # interpreted whatever this process read before
    return str(request.param)


def test_pair_data_missing_closing_parenthesis_names_the_line(silo: Path, walk_mode: str) -> None:
    """The issue's case: ``2((a b c) (d e f)`` with the next line intact."""
    p = silo / CLOUD / "collisionRecordsPairData"

    def drop(lines: list[str]) -> int:
        k = _pair_line(lines)
        assert lines[k].endswith("))")
        lines[k] = lines[k][:-1]
        return k + 1

    line = _edit(p, drop)
    with pytest.raises(InputError) as ei:
        demcg.read(silo, time=2.0)
    msg = str(ei.value)
    assert str(p) in msg and f"{p}:{line}:" in msg and "not closed" in msg, msg


def test_pair_data_parenthesis_moved_between_vectors_names_the_line(silo: Path, walk_mode: str) -> None:
    """``2((a b) (c d e f))``: the same number of numbers, read as if intact today."""
    p = silo / CLOUD / "collisionRecordsPairData"

    def move(lines: list[str]) -> int:
        k = _pair_line(lines)
        lines[k] = re.sub(r"^2\(\((\S+) (\S+) (\S+)\) \(", r"2((\1 \2) (\3 ", lines[k])
        return k + 1

    line = _edit(p, move)
    with pytest.raises(InputError) as ei:
        demcg.read(silo, time=2.0)
    msg = str(ei.value)
    assert str(p) in msg and f"{p}:{line}:" in msg and "3 numbers" in msg, msg


def test_pair_data_sub_list_count_that_disagrees_names_the_line(silo: Path) -> None:
    """``2((a b c))`` followed by ``(d e f)`` as a one-entry line: counts per entry are checked."""
    p = silo / CLOUD / "collisionRecordsPairOrigIdOfOther"

    def recount(lines: list[str]) -> int:
        k = _first(lines, r"^2\(\d+ \d+\)$")
        j = _first(lines, r"^1\(\d+\)$")
        a, b = re.match(r"^2\((\d+) (\d+)\)$", lines[k]).groups()  # type: ignore[union-attr]
        lines[k] = f"3({a} {b})"  # one entry too few in this sub-list ...
        c = re.match(r"^1\((\d+)\)$", lines[j]).group(1)  # type: ignore[union-attr]
        lines[j] = f"0({c})"  # ... one too many in that one: the totals agree
        return min(k, j) + 1

    line = _edit(p, recount)
    with pytest.raises(InputError) as ei:
        demcg.read(silo, time=2.0)
    msg = str(ei.value)
    assert str(p) in msg and f"{p}:{line}:" in msg and "announces" in msg, msg


def test_vector_list_parenthesis_moved_to_the_next_line_names_the_line(silo: Path, walk_mode: str) -> None:
    p = silo / CLOUD / "U"

    def move(lines: list[str]) -> int:
        k = _first(lines, r"^\(.*\)$", nth=7)
        lines[k] = lines[k][:-1]
        lines[k + 1] = lines[k + 1] + ")"
        return k + 1

    line = _edit(p, move)
    with pytest.raises(InputError) as ei:
        demcg.read(silo, time=2.0)
    msg = str(ei.value)
    assert str(p) in msg and f"{p}:{line + 1}:" in msg, msg


def test_positions_vector_with_four_numbers_names_the_line(silo: Path, walk_mode: str) -> None:
    """``(x y z w) celli`` then ``(x y) celli``: the total count agrees, the entries do not."""
    p = silo / CLOUD / "positions"

    def shift(lines: list[str]) -> int:
        k = _first(lines, r"^\(\S+ \S+ \S+\) \d+$", nth=3)
        m1 = re.match(r"^\((\S+) (\S+) (\S+)\) (\d+)$", lines[k])
        m2 = re.match(r"^\((\S+) (\S+) (\S+)\) (\d+)$", lines[k + 1])
        assert m1 and m2
        lines[k] = f"({m1[1]} {m1[2]} {m1[3]} {m1[4]}) {m2[1]}"
        lines[k + 1] = f"({m2[2]} {m2[3]}) {m2[4]}"
        return k + 1

    line = _edit(p, shift)
    with pytest.raises(InputError) as ei:
        demcg.read(silo, time=2.0)
    msg = str(ei.value)
    assert str(p) in msg and f"{p}:{line}:" in msg, msg


def test_intact_files_still_read_and_scalar_lists_refuse_parentheses(silo: Path, walk_mode: str) -> None:
    assert demcg.read(silo, time=2.0).contacts.n > 0
    p = silo / CLOUD / "d"

    def wrap(lines: list[str]) -> int:
        k = _first(lines, r"^[0-9.e+-]+$", nth=4)
        lines[k] = f"({lines[k]})"
        return k + 1

    line = _edit(p, wrap)
    with pytest.raises(InputError) as ei:
        demcg.read(silo, time=2.0)
    assert f"{p}:{line}:" in str(ei.value), str(ei.value)
