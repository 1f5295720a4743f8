"""The deviation report over the shared reference data (tests/validation/report.py) runs and agrees."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


def _report_module():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("demcg_validation_report", HERE / "report.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.shared
def test_report_covers_every_program_and_agrees(capsys: pytest.CaptureFixture[str]) -> None:
    rep = _report_module()
    data = rep.default_data()
    if data is None:
        pytest.skip("../shared is absent")
    rows = rep.report(data)
    runs = {r[0].split()[0] for r in rows}
    assert runs == {"mercury", "lammps", "liggghts"}, runs
    assert all(math.isfinite(r[2]) and math.isfinite(r[3]) for r in rows)
    # LAMMPS's binned profiles: the particle sums to their printed precision; the contact sums within the
    # re-evaluation of the dumped forces at output time (tests/validation/test_match_lammps.py gives the details)
    lammps = {(r[0], r[1]): r for r in rows if r[0].startswith("lammps")}
    particle = [r for (run, name), r in lammps.items() if not name.startswith(("v_c", "v_t", "c_sc"))]
    contact = [r for (run, name), r in lammps.items() if name.startswith(("v_c", "v_t", "c_sc"))]
    assert len(particle) == 15 and max(r[3] for r in particle) < 1e-5, max(particle, key=lambda r: r[3])
    assert len(contact) == 18 and max(r[3] for r in contact) < 1e-2, max(contact, key=lambda r: r[3])
    # LIGGGHTS' stress/atom is the virial of the integrated forces, the contact dump re-evaluates them:
    # the diagonal agrees to a few 1e-3 (shared/data/liggghts/chute/check_liggghts_virial.txt)
    lig = {r[1]: r for r in rows if r[0].startswith("liggghts")}
    assert len(lig) == 6 and max(abs(lig[f"sigma_{c}"][2]) for c in ("xx", "yy", "zz")) < 5e-3
    assert rep.main([str(data)]) == 0
    assert "max rel (not small)" in capsys.readouterr().out
