"""Each format records its unit system, the outputs carry it, and ``demcg info`` names the program.

Issue 17, items 6 and 7, on the real fixtures: the MercuryDPM chute is dimensionless (d = 1, gravity of
magnitude 1, density 6/pi) but its fields were labelled m, Pa, kg/m^3; LIGGGHTS dumps were reported as
"lammps" by ``demcg info``.
"""

from __future__ import annotations

import gzip
import json
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

import demcg
from demcg.cli import main
from demcg.errors import InputError, ParameterError
from demcg.writers.csv import read_csv

FIX = Path(__file__).resolve().parents[1] / "fixtures"
DEMO = Path(demcg.__file__).parent / "data" / "demo_chute"
MER = FIX / "mercury" / "chute.data.gz"


def _cli(args: list[object], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


# ------------------------------------------------------------------------------ unit systems
def test_each_format_records_its_unit_system(tmp_path: Path) -> None:
    assert demcg.read(MER).metadata["unit_system"] == "dimensionless"
    assert demcg.read(DEMO).metadata["unit_system"] == "si"
    vtk = tmp_path / "particles_210000.vtk"
    vtk.write_bytes(gzip.decompress((FIX / "liggghts/post/particles_210000.vtk.gz").read_bytes()))
    assert demcg.read(vtk).metadata["unit_system"] == "si"
    assert demcg.read(MER, unit_system="si").metadata["unit_system"] == "si"  # the user knows better
    with pytest.raises(ParameterError, match="unknown unit system"):
        demcg.read(MER, unit_system="imperial")


def test_mercury_si_run_is_recognised_by_its_gravity(tmp_path: Path) -> None:
    """A MercuryDPM run set up in SI (as the HourGlass demos: gravity 9.81): labelled SI."""
    for name in ("chute.data.gz", "chute.fstat.gz"):
        shutil.copy(FIX / "mercury" / name, tmp_path / name)
    text = gzip.decompress((FIX / "mercury" / "chute.restart.gz").read_bytes()).decode()
    text = text.replace("gravity 0.4067366430758 0 -0.913545457642601", "gravity 0 0 -9.81")
    (tmp_path / "chute.restart.gz").write_bytes(gzip.compress(text.encode()))
    assert demcg.read(tmp_path / "chute.data.gz").metadata["unit_system"] == "si"


def test_fields_of_a_dimensionless_run_are_labelled_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    snap = demcg.read(MER)
    grid = demcg.UniformGrid(snap.lower, snap.upper, (1, 1, 5), average=("x", "y"))
    f = demcg.coarse_grain(snap, grid, demcg.Heaviside())
    assert f.unit_system == "dimensionless" and f.unit("p") == "M L^-1 T^-2 (dimensionless units)"
    rc, out, err = _cli(["info", MER], capsys)  # lengths and times in the run's units, not m and s
    assert rc == 0 and "z: [0, 21.8414] L" in out and "time [T]" in out and "[m]" not in out, out
    f2 = demcg.coarse_grain(demcg.read_series(MER, "latest"), grid, demcg.Heaviside())
    assert f2.unit_system == "dimensionless"
    rc, _, err = _cli(["profile", MER, "-o", tmp_path / "m.csv", "--axis", "z", "--bins", "5", "--kernel",
                       "heaviside", "--fields", "rho,p", "-q"], capsys)
    assert rc == 0, err
    _, meta = read_csv(tmp_path / "m.csv")
    assert meta["unit_system"] == "dimensionless"
    assert "rho=M L^-3 (dimensionless units)" in meta["units"] and "kg/m^3" not in meta["units"]


def _lammps_copy(tmp_path: Path, edit: Callable[[str], str] | None = None, log: bool = True) -> Path:
    """The real LAMMPS chute fixture, its log edited by ``edit`` (or removed): what the units come from."""
    root = tmp_path / "lammps"
    shutil.copytree(FIX / "lammps", root)
    if not log:
        (root / "log.lammps").unlink()
    elif edit is not None:
        (root / "log.lammps").write_text(edit((root / "log.lammps").read_text()))
    return root / "post" / "particles_210000.dump.gz"


def test_lammps_unit_system_is_the_units_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The log's ``units`` style labels the outputs: lj, real, metal, micro, nano, cgs as written."""
    snap = demcg.read(FIX / "lammps" / "post" / "particles_210000.dump.gz")
    assert snap.metadata["unit_system"] == "si" and "log.lammps" in snap.metadata["units"]
    assert demcg.read(FIX / "liggghts" / "post" / "particles_210000.dump.gz").metadata["unit_system"] == "si"
    for style in ("lj", "real", "metal", "cgs", "micro", "nano"):
        dump = _lammps_copy(tmp_path / style, lambda t, s=style: t.replace("units           si", f"units {s}"))
        assert demcg.read(dump).metadata["unit_system"] == style, style
    dump = _lammps_copy(tmp_path / "cli", lambda t: t.replace("units           si", "units lj"))
    rc, _, err = _cli(["profile", dump, "-o", tmp_path / "p.csv", "--axis", "z", "--bins", "4", "--kernel",
                       "heaviside", "--fields", "rho,p", "-q"], capsys)
    assert rc == 0, err
    _, meta = read_csv(tmp_path / "p.csv")
    assert meta["unit_system"] == "lj" and "(lj units)" in meta["units"] and "Pa" not in meta["units"]
    rc, out, err = _cli(["info", dump], capsys)
    assert rc == 0 and "lj (the units command of log.lammps)" in out, out


def test_lammps_log_without_units_is_lj_and_no_log_is_said(tmp_path: Path) -> None:
    """A log echoes every command: without ``units`` the run used LAMMPS's default, lj. Without any log or
    input script the reader assumes SI and says so; ``unit_system=`` decides; a dump's ITEM: UNITS wins."""
    dump = _lammps_copy(tmp_path / "a", lambda t: t.replace("units           si", ""))
    snap = demcg.read(dump)
    assert snap.metadata["unit_system"] == "lj" and "default" in snap.metadata["units"]
    bare = _lammps_copy(tmp_path / "b", log=False)
    snap = demcg.read(bare, contacts=False)
    assert snap.metadata["unit_system"] == "si" and "assumed" in snap.metadata["units"]
    assert demcg.read(bare, contacts=False, unit_system="real").metadata["unit_system"] == "real"
    with pytest.raises(ParameterError, match="unknown LAMMPS unit system 'imperial'"):
        demcg.read(bare, contacts=False, unit_system="imperial")
    text = gzip.decompress(bare.read_bytes()).decode()
    bare.write_bytes(gzip.compress(text.replace("ITEM: NUMBER OF ATOMS", "ITEM: UNITS\nmetal\nITEM: NUMBER OF ATOMS",
                                                1).encode()))
    assert demcg.read(bare, contacts=False).metadata["unit_system"] == "metal"
    bad = _lammps_copy(tmp_path / "c", lambda t: t.replace("units           si", "units furlong"))
    with pytest.raises(InputError, match="unknown LAMMPS unit system 'furlong'"):
        demcg.read(bad)


def test_particle_vtk_takes_the_units_of_the_log_next_to_it(tmp_path: Path) -> None:
    root = tmp_path / "run"
    (root / "post").mkdir(parents=True)
    vtk = root / "post" / "particles_210000.vtk"
    vtk.write_bytes(gzip.decompress((FIX / "liggghts/post/particles_210000.vtk.gz").read_bytes()))
    log = (FIX / "liggghts" / "log.liggghts").read_text()
    (root / "log.liggghts").write_text(log.replace("units           si", "units           cgs"))
    assert demcg.read(vtk).metadata["unit_system"] == "cgs"
    assert demcg.read(vtk, unit_system="si").metadata["unit_system"] == "si"


# ------------------------------------------------------------------------------ the program
@pytest.mark.parametrize(("fixture", "program"), [("liggghts", "liggghts"), ("lammps", "lammps")])
@pytest.mark.parametrize("with_log", [True, False])
def test_info_names_the_program_that_wrote_the_dumps(fixture: str, program: str, with_log: bool, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    root = tmp_path / fixture
    shutil.copytree(FIX / fixture, root)
    if not with_log:
        for log in root.glob("log.*"):
            log.unlink()
        for loc in root.glob("post/contacts_*"):  # the dump local files tell LIGGGHTS too: leave the particles
            loc.unlink()
    rc, out, err = _cli(["info", root / "post" / "particles_210000.dump.gz", "--json"], capsys)
    assert rc == 0, err
    data = json.loads(out)
    assert data["format"] == "lammps"  # the reader
    assert data["program"] == program, data
    assert ("log." if with_log else "box bounds") in data["program_from"], data
    assert demcg.read(root / "post" / "particles_210000.dump.gz").format == program
    rc, out, err = _cli(["info", root / "post" / "particles_210000.dump.gz"], capsys)
    assert rc == 0 and {"liggghts": "LIGGGHTS", "lammps": "LAMMPS"}[program] in out, out


def test_info_names_the_other_programs(capsys: pytest.CaptureFixture[str]) -> None:
    for path, program in ((MER, "mercury"), (DEMO, "openfoam")):
        rc, out, err = _cli(["info", path, "--json"], capsys)
        assert rc == 0, err
        assert json.loads(out)["program"] == program
