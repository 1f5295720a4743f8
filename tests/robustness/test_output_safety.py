"""Outputs never destroy what demcg did not write, never leave a stale or broken set, and fail in words.

Issue 17's traps, each reproduced as a user met it (the bundled real demo chute as input):
* ``write-openfoam --suffix "" --fields rho,phi`` replaced the case's own ``rho`` and ``phi``;
* ``fields -o DIR`` into the folder of an earlier run with another grid left the old files beside the new;
* ``-o`` naming an existing file, or a path inside a file, gave exception class names;
* a full disk published truncated and empty VTK files under their final names after pages of VTK errors;
* ``--grid 15x10x20 --average x,y`` silently became 1x1x20; a ``--plot-field`` typo was found only after the
  whole computation; "1 times".
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

import demcg
from demcg.cli import main
from demcg.errors import OutputError
from demcg.writers.atomic import allow_overwrite, atomic_write_text, written_by_demcg

DEMO = Path(demcg.__file__).parent / "data" / "demo_chute"
#: a profile cheap enough for a test: a 1-D grid, the latest time, Heaviside bins
PROFILE = ["--axis", "y", "--bins", "8", "--kernel", "heaviside", "-q"]


def _cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


# ------------------------------------------------------------------------------ files demcg did not write
def test_write_openfoam_never_replaces_the_case_s_own_fields(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    case = tmp_path / "chute"
    for name in ("constant", "system", "5"):
        shutil.copytree(DEMO / name, case / name)
    shutil.copy(DEMO / "log.icoUncoupledKinematicParcelFoam", case)  # nSub from the log: no warning
    # the case's own carrier density and face flux, as a solver would have written them
    (case / "5" / "rho").write_text("FoamFile { object rho; }\ninternalField uniform 1.2;\n")
    (case / "5" / "phi").write_text("FoamFile { class surfaceScalarField; object phi; }\n")
    before = {p.name: p.read_bytes() for p in (case / "5").iterdir() if p.is_file()}
    rc, _, err = _cli(["write-openfoam", case, "--suffix", "", "--fields", "rho,phi", "-w", "0.0025",
                       "--cutoff", "5"], capsys)
    assert rc == 2
    assert err.count("\n") == 1 and "rho" in err and "not written by demcg" in err and "--overwrite" in err
    after = {p.name: p.read_bytes() for p in (case / "5").iterdir() if p.is_file()}
    assert after == before  # nothing replaced, nothing added (phi was not written either)
    # demcg's own earlier output is replaced without --overwrite
    rc, _, err = _cli(["write-openfoam", case, "--fields", "rho", "-w", "0.0025", "--cutoff", "5"], capsys)
    assert rc == 0, err
    assert written_by_demcg(case / "5" / "rho.cg")
    rc, _, err = _cli(["write-openfoam", case, "--fields", "rho", "-w", "0.0025", "--cutoff", "5"], capsys)
    assert rc == 0, err


def test_profile_refuses_a_user_s_file_unless_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mine = tmp_path / "profile.csv"
    mine.write_text("my own measurements\n1,2,3\n")
    rc, _, err = _cli(["profile", DEMO, "-o", mine, *PROFILE], capsys)
    assert rc == 2 and "not written by demcg" in err and err.count("\n") == 1
    assert mine.read_text() == "my own measurements\n1,2,3\n"
    rc, _, err = _cli(["profile", DEMO, "-o", mine, *PROFILE, "--overwrite"], capsys)
    assert rc == 0, err
    assert written_by_demcg(mine)
    first = mine.read_text()
    rc, _, err = _cli(["profile", DEMO, "-o", mine, *PROFILE], capsys)  # its own output: replaced
    assert rc == 0, err
    assert mine.read_text() == first


def test_every_output_kind_carries_the_mark(tmp_path: Path) -> None:
    snap = demcg.read(DEMO)
    grid = demcg.UniformGrid(snap.lower, snap.upper, (1, 6, 1), average=("x", "z"))
    f = demcg.coarse_grain(snap, grid, demcg.Heaviside())
    paths = [f.to_csv(tmp_path / "a.csv"), f.to_vtk(tmp_path / "a.vti"), f.to_netcdf(tmp_path / "a.nc")]
    from demcg.plots import plot_profile
    from demcg.writers.vtk import write_pvd

    paths.append(plot_profile(tmp_path / "a.png", grid.centers()[:, 1], f["rho"], axis="y", name="rho",
                              units="kg/m^3"))
    paths.append(write_pvd([paths[1]], [5.0], tmp_path / "a.pvd"))
    assert all(written_by_demcg(p) for p in paths), [p for p in paths if not written_by_demcg(p)]
    other = tmp_path / "other.csv"
    other.write_text("x,y\n1,2\n")
    assert not written_by_demcg(other)
    with pytest.raises(OutputError, match="not written by demcg"):
        f.to_csv(other)
    with allow_overwrite():
        f.to_csv(other)
    assert written_by_demcg(other)


# ------------------------------------------------------------------------------ no stale set
def test_fields_into_an_earlier_run_s_folder_leaves_one_set(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    common = ["--average", "x,z", "--kernel", "heaviside", "-q", "-o", out]
    rc, _, err = _cli(["fields", DEMO, "--grid", "1x10x1", "-t", "4.25:5", *common], capsys)
    assert rc == 0, err
    assert sorted(p.name for p in out.iterdir()) == [
        "fields.pvd", "fields_4.25.vti", "fields_4.5.vti", "fields_4.75.vti", "fields_5.vti"]
    (out / "notes.txt").write_text("mine")  # the user's own file in that folder
    rc, _, err = _cli(["fields", DEMO, "--grid", "1x20x1", "-t", "5", *common], capsys)
    assert rc == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["fields.pvd", "fields_5.vti", "notes.txt"]
    import pyvista as pv

    assert pv.read(out / "fields_5.vti").n_cells == 20
    assert (out / "notes.txt").read_text() == "mine"
    assert 'file="fields_5.vti"' in (out / "fields.pvd").read_text()


# ------------------------------------------------------------------------------ path problems in words
@pytest.mark.parametrize("case", ["file", "inside_file"])
def test_output_path_problems_are_one_line_in_words(case: str, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    afile = tmp_path / "afile"
    afile.write_text("x")
    out = afile if case == "file" else afile / "sub" / "out"
    rc, _, err = _cli(["fields", DEMO, "--grid", "1x4x1", "--average", "x,z", "-k", "heaviside", "-q",
                       "-o", out], capsys)
    assert rc == 2
    assert err.count("\n") == 1 and "Error" not in err and "Errno" not in err
    assert ("is a file, not a folder" in err), err
    assert afile.read_text() == "x"


@contextlib.contextmanager
def _tiny_tmpfs(where: Path, size: str) -> Iterator[Path]:
    where.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("a full disk is made with a small tmpfs, which needs root (CI runs as root)")
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def test_disk_full_publishes_no_broken_file(tmp_path: Path) -> None:
    with _tiny_tmpfs(tmp_path / "small", "300k") as small:
        out = small / "out"
        proc = subprocess.run([sys.executable, "-m", "demcg", "fields", str(DEMO), "--grid", "20x40x1",
                               "--average", "z", "-w", "1d", "-t", "all", "-o", str(out)],
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 2, proc.stderr
        err = proc.stderr.strip().splitlines()
        assert len(err) == 1 and "no space left on device" in err[0] and err[0].startswith("error: "), err
        import pyvista as pv

        for p in out.iterdir():  # whatever is there under a final name is complete and readable
            assert not p.name.startswith("."), p
            assert p.stat().st_size > 0
            assert pv.read(p).n_cells == 800
        assert not (out / "fields.pvd").exists()


def test_atomic_write_on_a_full_disk_keeps_the_old_file(tmp_path: Path) -> None:
    with _tiny_tmpfs(tmp_path / "small", "64k") as small:
        target = small / "t.txt"
        atomic_write_text(target, "old")
        with pytest.raises(OutputError, match="no space left on device .the existing file is unchanged"):
            atomic_write_text(target, "x" * 200_000, overwrite=True)
        assert target.read_text() == "old"
        assert [p.name for p in small.iterdir()] == ["t.txt"]


# ------------------------------------------------------------------------------ options refused up front
def test_grid_resolving_an_averaged_axis_is_refused(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rc, _, err = _cli(["fields", tmp_path / "no-such-case", "--grid", "15x10x20", "--average", "x,y", "-o",
                       tmp_path / "o"], capsys)
    assert rc == 2 and "--grid 1x1x20" in err and "x (15 cells), y (10 cells)" in err
    assert not (tmp_path / "o").exists()


def test_plot_field_typo_is_refused_before_any_work(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    # the case does not exist: the option is checked before the data are read
    rc, _, err = _cli(["profile", tmp_path / "no-such-case", "-o", tmp_path / "p.csv", *PROFILE, "--plot",
                       tmp_path / "p.png", "--plot-field", "u_q"], capsys)
    assert rc == 2 and "--plot-field 'u_q'" in err and "u_x" in err
    assert not (tmp_path / "p.csv").exists()


def test_one_time_is_singular(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rc, out, err = _cli(["fields", DEMO, "--grid", "1x4x1", "--average", "x,z", "-k", "heaviside",
                         "-o", tmp_path / "o"], capsys)
    assert rc == 0, err
    assert "(1 time)" in out and "1 times" not in out
