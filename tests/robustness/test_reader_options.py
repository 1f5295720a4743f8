"""Every reader refuses an option it does not know, and fixed particles are identified in one documented
way per format, or ``--exclude-fixed`` refuses to run.

Issue 17, item 2, on the real fixtures (LIGGGHTS and LAMMPS chutes with a frozen base of 70 type-2
spheres, MercuryDPM chute whose base has ``invMass 0`` in the restart, the OpenFOAM silo, the LIGGGHTS
particle VTK file):

* ``demcg.read(liggghts_dumps, fixed_tpye=[2])`` (a typo) was accepted and did nothing;
* the CLI had no way to say which atom types are fixed, and ``profile --exclude-fixed`` on LIGGGHTS wrote
  "fixed_particles: boundary (excluded)" while excluding nothing.
"""

from __future__ import annotations

import gzip
import shutil
from pathlib import Path

import numpy as np
import pytest

import demcg
from demcg.cli import main
from demcg.errors import InputError, ParameterError
from demcg.writers.csv import read_csv

FIX = Path(__file__).resolve().parents[1] / "fixtures"
LIG, LMP = FIX / "liggghts", FIX / "lammps"
MER = FIX / "mercury" / "chute.data.gz"
SILO = FIX / "openfoam" / "silo"


def _vtk(tmp_path: Path) -> Path:
    p = tmp_path / "particles_210000.vtk"
    p.write_bytes(gzip.decompress((LIG / "post" / "particles_210000.vtk.gz").read_bytes()))
    shutil.copy(LIG / "post" / "particles_boundingBox_210000.vtk", tmp_path)
    return p


def _cli(args: list[object], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


# ------------------------------------------------------------------------------ unknown options
@pytest.mark.parametrize("fmt", ["liggghts", "lammps", "mercury", "openfoam", "vtk"])
def test_every_reader_refuses_an_unknown_option_naming_it_and_the_known_ones(fmt: str, tmp_path: Path) -> None:
    path = {"liggghts": LIG, "lammps": LMP, "mercury": MER, "openfoam": SILO}.get(fmt) or _vtk(tmp_path)
    with pytest.raises(ParameterError) as ei:
        demcg.read(path, fixed_tpye=[2])
    msg = str(ei.value)
    assert "fixed_tpye" in msg and "\n" not in msg, msg
    known = {"liggghts": "fixed_types", "lammps": "fixed_types", "mercury": "fixed_species", "openfoam": "cloud",
             "vtk": "fixed_types"}[fmt]
    assert known in msg, msg  # the accepted ones are listed
    with pytest.raises(ParameterError, match="fixed_tpye"):
        demcg.list_times(path, fixed_tpye=[2])
    with pytest.raises(ParameterError, match="fixed_tpye"):
        next(iter(demcg.read_series(path, fixed_tpye=[2])))


def test_a_close_misspelling_is_named() -> None:
    with pytest.raises(ParameterError, match="did you mean fixed_types"):
        demcg.read(LIG, fixed_tpye=[2])


# ------------------------------------------------------------------------------ fixed particles per format
def test_liggghts_fixed_by_types_group_or_speed_are_the_same_70_base_spheres() -> None:
    by_type = demcg.read(LIG, fixed_types=[2])
    types = by_type.metadata["types"]
    assert by_type.particles.fixed.sum() == 70
    np.testing.assert_array_equal(by_type.particles.fixed, types == 2)
    assert by_type.metadata["fixed_by"] == "atom types 2"
    by_group = demcg.read(LIG, fixed_group="base")  # 'group base type 2' in log.liggghts
    np.testing.assert_array_equal(by_group.particles.fixed, types == 2)
    assert "group base" in by_group.metadata["fixed_by"]
    by_speed = demcg.read(LIG, fixed_max_speed=0.0)  # the frozen base is never integrated: v = 0 exactly
    np.testing.assert_array_equal(by_speed.particles.fixed, types == 2)
    nothing = demcg.read(LIG)
    assert not nothing.particles.fixed.any() and "fixed_by" not in nothing.metadata


def test_lammps_group_errors_are_clear() -> None:
    with pytest.raises(ParameterError, match=r"no group 'bse'.*base, flow"):
        demcg.read(LMP, fixed_group="bse")
    with pytest.raises(ParameterError, match="one of fixed_types, fixed_group, fixed_max_speed"):
        demcg.read(LMP, fixed_types=[2], fixed_group="base")
    with pytest.raises(ParameterError, match="fixed_max_speed"):
        demcg.read(LMP, fixed_max_speed=-1.0)


def test_mercury_fixed_from_inv_mass_and_vtk_from_types(tmp_path: Path) -> None:
    mer = demcg.read(MER)
    assert mer.particles.fixed.sum() == 296 and "invMass" in mer.metadata["fixed_by"]
    vtk = demcg.read(_vtk(tmp_path), fixed_types=[2])
    assert vtk.particles.fixed.sum() == 70 and vtk.metadata["fixed_by"] == "atom types 2"
    of = demcg.read(SILO)
    assert not of.particles.fixed.any()


# ------------------------------------------------------------------------------ --exclude-fixed needs them
def test_exclude_fixed_with_nothing_fixed_is_an_error_that_says_how(capsys: pytest.CaptureFixture[str],
                                                                    tmp_path: Path) -> None:
    out = tmp_path / "p.csv"
    rc, _, err = _cli(["profile", LIG, "-o", out, "--axis", "z", "--bins", "10", "--kernel", "heaviside",
                       "--exclude-fixed", "-q"], capsys)
    assert rc == 2, err
    errors = [ln for ln in err.splitlines() if ln.startswith("error:")]  # (the reader may warn first)
    assert len(errors) == 1 and "no particle is marked fixed" in errors[0] and "--fixed-types" in errors[0], err
    assert "Traceback" not in err
    assert not out.exists()
    snap = demcg.read(LIG)
    grid = demcg.UniformGrid(snap.lower, snap.upper, (1, 1, 10), average=("x", "y"))
    with pytest.raises(ParameterError, match="fixed_types="):
        demcg.coarse_grain(snap, grid, demcg.Heaviside(), exclude_fixed=True)
    rc, _, err = _cli(["profile", SILO, "-o", out, "--bins", "10", "--kernel", "heaviside", "--exclude-fixed",
                       "-q"], capsys)
    assert rc == 2 and "OpenFOAM" in err and "no fixed" in err, err


def test_cli_fixed_types_excludes_the_base(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    args = ["--axis", "z", "--bins", "10", "--range", "-0.002", "0.8", "--kernel", "heaviside", "--fields", "n", "-q"]
    rc, _, err = _cli(["profile", LIG, "-o", tmp_path / "all.csv", *args], capsys)
    assert rc == 0, err
    rc, _, err = _cli(["profile", LIG, "-o", tmp_path / "free.csv", *args, "--exclude-fixed", "--fixed-types", "2"],
                      capsys)
    assert rc == 0, err
    full, _ = read_csv(tmp_path / "all.csv")
    free, meta = read_csv(tmp_path / "free.csv")
    vol = (0.15 * 0.105 * 0.802 / 10)
    assert np.sum(full["n"]) * vol == pytest.approx(2770)
    assert np.sum(free["n"]) * vol == pytest.approx(2700)  # the 70 base spheres are out
    assert meta["fixed_particles"] == "boundary (excluded)" and meta["fixed_by"] == "atom types 2"
    rc, _, err = _cli(["profile", LIG, "-o", tmp_path / "g.csv", *args, "--exclude-fixed", "--fixed-group", "base"],
                      capsys)
    assert rc == 0, err
    g, _ = read_csv(tmp_path / "g.csv")
    np.testing.assert_allclose(g["n"], free["n"])
    # the options go to the reader: a format without fixed particles refuses them
    rc, _, err = _cli(["profile", SILO, "-o", tmp_path / "s.csv", "--bins", "4", "--kernel", "heaviside",
                       "--fixed-types", "2", "-q"], capsys)
    assert rc == 2 and "OpenFOAM" in err, err


def test_info_counts_the_fixed_particles(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    rc, out, err = _cli(["info", LIG, "--fixed-types", "2", "--json"], capsys)
    assert rc == 0, err
    row = json.loads(out)["selected"][0]
    assert row["fixed"] == 70 and row["fixed_by"] == "atom types 2"


def test_mercury_exclude_fixed_still_works_from_the_restart(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = _cli(["profile", MER, "-o", tmp_path / "m.csv", "--axis", "z", "--bins", "5", "--kernel",
                       "heaviside", "--exclude-fixed", "-q"], capsys)
    assert rc == 0, err


def test_fixed_options_are_checked_for_type() -> None:
    with pytest.raises(ParameterError, match="fixed_types"):
        demcg.read(LIG, fixed_types="two")
    with pytest.raises((ParameterError, InputError)):
        demcg.read(MER, fixed_species=["a"])
