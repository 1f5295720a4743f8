"""The non-local wall model ``wallSpringSliderDashpot`` (one coefficient set for all walls): a real run
(fixture ``wallssd``, README there) with wall E = 5e6 Pa (particles 2e6) and wall friction 0.3 (pairs 0.5).

Measured: the recovered forces reproduce OpenFOAM's f to 1.2e-12 (torque 6.2e-13); with the particles'
E for the wall, or with the pairs' friction for the wall, the check fails (> 1e-3).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from demcg.readers.openfoam import FoamCase, check_forces, read_time
from demcg.readers.openfoam.forces import contact_model
from openfoam_helpers import FIXTURES, copy_case

WSS = FIXTURES / "wallssd"


def test_wall_spring_slider_dashpot_reproduces_f() -> None:
    fc = FoamCase(WSS)
    m = contact_model(fc.cloud_properties, fc.wall_patches, fc.root / "constant" / "kinematicCloudProperties")
    assert m.wall_model == "wallSpringSliderDashpot" and m.walls["walls"].E_w == 5e6 and m.walls["walls"].mu == 0.3
    r = check_forces(WSS, 0.08)
    assert r["nsub_source"] == "log"
    assert r["rel"] <= 1e-8 and r["rel_torque"] <= 1e-8
    snap = read_time(WSS, 0.08)
    assert snap.walls.n > 0 and snap.metadata["force_check"] == "passed"
    assert snap.metadata["wall_model"] == "wallSpringSliderDashpot"


@pytest.mark.parametrize(("old", "new"), [("youngsModulus   5e6;", "youngsModulus   2e6;"),
                                          ("mu              0.3;", "mu              0.5;")])
def test_wall_coefficients_matter(tmp_path: Path, old: str, new: str) -> None:
    case = copy_case(WSS, tmp_path / "c")
    props = case / "constant" / "kinematicCloudProperties"
    txt = props.read_text()
    head, tail = txt.split("wallSpringSliderDashpotCoeffs", 1)
    assert old in tail
    props.write_text(head + "wallSpringSliderDashpotCoeffs" + tail.replace(old, new, 1))
    assert check_forces(case, 0.08)["rel"] > 1e-3
