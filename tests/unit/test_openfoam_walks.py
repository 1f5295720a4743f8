"""The list readers' sequential walks (readers/openfoam/walks.py) give the same arrays interpreted and compiled.

Real files: the collision records of the bundled demo case (ASCII) and of the binary formats fixture, read
once with every walk interpreted and once with every walk compiled by numba.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from demcg.readers.openfoam import walks
from demcg.readers.openfoam.lists import open_list, parse_field_field_body

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "src" / "demcg" / "data" / "demo_chute" / "5" / "lagrangian" / "kinematicCloud"
BINARY = ROOT / "tests" / "fixtures" / "openfoam" / "formats" / "binary" / "0.06" / "lagrangian" / "kinematicCloud"
FILES = [(DEMO / "collisionRecordsPairData", 3), (DEMO / "collisionRecordsPairOrigIdOfOther", 1),
         (DEMO / "collisionRecordsWallData", 3), (BINARY / "collisionRecordsPairData", 3),
         (BINARY / "collisionRecordsPairOrigIdOfOther", 1)]


@pytest.mark.parametrize(("path", "width"), FILES, ids=lambda v: v.parent.parent.parent.name + "/" + v.name
                         if isinstance(v, Path) else str(v))
def test_interpreted_and_compiled_walks_agree(path: Path, width: int, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(walks, "COMPILE_ABOVE", 10**12)
    monkeypatch.setattr(walks, "INTERPRET_BUDGET", 10**15)
    counts_py, vals_py = parse_field_field_body(open_list(path), width)
    monkeypatch.setattr(walks, "COMPILE_ABOVE", -1)
    counts_nb, vals_nb = parse_field_field_body(open_list(path), width)
    assert counts_py.sum() >= 20  # real contacts (27 wall contacts in the demo), not an empty list
    np.testing.assert_array_equal(counts_py, counts_nb)
    np.testing.assert_array_equal(vals_py, vals_nb)
    assert vals_py.dtype == vals_nb.dtype


def test_malformed_entry_is_found_by_both(monkeypatch: pytest.MonkeyPatch) -> None:
    tok = np.array([2.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 3.0, 1.0])  # entry 1 claims 3 vectors, has 1 number
    monkeypatch.setattr(walks, "INTERPRET_BUDGET", 10**15)
    for limit in (10**12, -1):
        monkeypatch.setattr(walks, "COMPILE_ABOVE", limit)
        counts, vals, err = walks.run(walks.field_field, tok.size, tok, 2, 3)
        assert err == 2 and vals.shape == (0, 3)
    buf = np.frombuffer(b"3(" + bytes(8 * 3) + b") 12(", np.uint8)  # sub-list 1: 12 items announced, none there
    monkeypatch.setattr(walks, "INTERPRET_BUDGET", 10**15)
    for limit in (10**12, -1):
        monkeypatch.setattr(walks, "COMPILE_ABOVE", limit)
        counts, starts, end, err = walks.run(walks.binary_nested, 2, buf, 0, 2, 8)
        assert err == 2 and counts[0] == 3


def test_a_small_case_is_read_without_numba() -> None:
    """The bundled demo's records are walked by the interpreter: reading them does not import numba."""
    import subprocess

    code = ("import sys; from demcg.readers.openfoam.lists import open_list, parse_field_field_body; "
            f"parse_field_field_body(open_list(__import__('pathlib').Path({str(DEMO / 'collisionRecordsPairData')!r})), 3); "
            "print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_the_interpreted_budget_is_per_process(monkeypatch: pytest.MonkeyPatch) -> None:
    """Past INTERPRET_BUDGET items in one process every walk is compiled, even a small one."""
    monkeypatch.setattr(walks, "_spent", [0])
    monkeypatch.setattr(walks, "INTERPRET_BUDGET", 100)
    assert walks.interpreted(60, 1000) and walks._spent == [60]
    assert not walks.interpreted(60, 1000) and walks._spent == [60]  # 120 > 100: compiled, not counted
    assert walks.interpreted(40, 1000) and not walks.interpreted(1, 1000)
    assert not walks.interpreted(2000, 1000)  # too large on its own
