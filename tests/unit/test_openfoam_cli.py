"""``demcg info`` on the bundled demo and the silo fixture."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from demcg.cli import app, main
from openfoam_helpers import DEMO, SILO

runner = CliRunner()


def test_info_table() -> None:
    r = runner.invoke(app, ["info", str(DEMO), "--times", "all"])
    assert r.exit_code == 0, r.output
    out = r.output
    assert "openfoam" in out and "kinematicCloud" in out and "4.25, 4.5, 4.75, 5" in out
    assert "x, z" in out and "3-D" in out and "1371" in out  # pair contacts at t = 5


def test_info_json_check_forces() -> None:
    r = runner.invoke(app, ["info", str(SILO), "--times", "all", "--check-forces", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["format"] == "openfoam" and d["dim"] == 2 and d["periodic"] == [False, False, False]
    assert [c["nsub"] for c in d["check_forces"]] == [1, 1]
    assert all(c["max_rel_force_error"] <= 1e-8 for c in d["check_forces"])
    assert [s["particles"] for s in d["selected"]] == [624, 624]
    assert d["selected"][1]["pair_contacts"] == 1041


def test_info_errors(capsys: object) -> None:
    assert main(["info", str(DEMO), "--times", "3.3"]) == 2
    assert main(["info", str(DEMO / "nope")]) == 2
