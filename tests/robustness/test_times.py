"""A number passed as a time is a time, and a snapshot's time is the output's own time as written.

Issue 17, item 1, each trap as a user met it on the bundled real demo chute (OpenFOAM, time directories
4.25, 4.5, 4.75, 5; their ``uniform/time`` values carry the deltaT accumulation noise, e.g.
4.50000000000285105):

* ``demcg.read(case, time=3)`` took the int as an index (t = 5 here, 3.75 on the user's case); an index
  now has its own keyword ``index=`` (negative allowed);
* ``time=4.5`` returned 4.500000000002851 (the ``uniform/time`` value), and the .pvd carried it: the
  time is now the directory name's value, so 4.5 is 4.5 in the snapshot, the file names and the .pvd;
* a time that is no output time is an error listing the nearest ones; a time within a small fraction
  of the output interval of an output time is that time. The CLI's ``--times`` follows the same rules.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

import demcg
from demcg.cli import main
from demcg.errors import InputError, ParameterError
from demcg.readers import select_times

DEMO = Path(demcg.__file__).parent / "data" / "demo_chute"
TIMES = [4.25, 4.5, 4.75, 5.0]


def _cli(args: list[object], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


# ------------------------------------------------------------------------------ an int is a time, not an index
def test_an_int_time_is_a_time_not_an_index() -> None:
    assert demcg.read(DEMO, time=5).time == 5.0  # was: index 5 out of range
    with pytest.raises(InputError, match=r"time 3 is not an output time.*nearest.*4\.25"):
        demcg.read(DEMO, time=3)  # was: index 3, t = 5, without a word
    assert [s.time for s in demcg.read_series(DEMO, [5, 4.5])] == [5.0, 4.5]


def test_an_index_has_its_own_keyword() -> None:
    assert demcg.read(DEMO, index=0).time == 4.25
    assert demcg.read(DEMO, index=-1).time == 5.0
    assert demcg.read(DEMO, index=-4).time == 4.25
    assert [s.time for s in demcg.read_series(DEMO, index=[0, -1])] == [4.25, 5.0]
    assert demcg.read_series(DEMO, index=slice(1, 3)).times == [4.5, 4.75]
    with pytest.raises(InputError, match="index 4 is out of range: 4 output times"):
        demcg.read(DEMO, index=4)
    with pytest.raises(ParameterError, match="time= or index="):
        demcg.read(DEMO, time=4.5, index=1)
    with pytest.raises(ParameterError, match="index"):
        demcg.read(DEMO, index=1.0)  # type: ignore[arg-type]


# ------------------------------------------------------------------------------ the time as written
def test_the_snapshot_time_is_the_time_directory_s_value() -> None:
    assert "4.50000000000285" in (DEMO / "4.5" / "uniform" / "time").read_text()  # the noise is in the file
    for t in TIMES:
        snap = demcg.read(DEMO, time=t)
        assert snap.time == t  # exactly: float("4.5"), not the value accumulated from deltaT
        assert snap.metadata["time_name"] == f"{t:g}"
    assert demcg.read(DEMO).time == 5.0
    assert [s.time for s in demcg.read_series(DEMO)] == TIMES
    assert demcg.list_times(DEMO) == TIMES


def test_fields_files_and_pvd_carry_the_written_times(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    rc, _, err = _cli(["fields", DEMO, "-o", out, "--grid", "1x5x1", "--average", "x,z", "--kernel", "heaviside",
                       "--times", "all", "-q"], capsys)
    assert rc == 0, err
    pvd = (out / "fields.pvd").read_text()
    assert re.findall(r'timestep="([^"]+)"', pvd) == ["4.25", "4.5", "4.75", "5.0"]
    assert sorted(p.name for p in out.glob("fields_*.vti")) == ["fields_4.25.vti", "fields_4.5.vti",
                                                                "fields_4.75.vti", "fields_5.vti"]
    import pyvista as pv

    ds = pv.read(out / "fields_4.5.vti")
    assert float(np.asarray(ds.field_data["times"]).reshape(-1)[0]) == 4.5


# ------------------------------------------------------------------------------ nearest, within a tolerance
def test_a_time_near_an_output_time_is_that_time_and_a_far_one_is_an_error() -> None:
    assert demcg.read(DEMO, time=4.5 + 1e-9).time == 4.5  # 4e-9 of the 0.25 s interval
    assert demcg.read(DEMO, time=4.500000000002851).time == 4.5  # the old, noisy value still finds it
    with pytest.raises(InputError) as ei:
        demcg.read(DEMO, time=4.51)
    msg = str(ei.value)
    assert "time 4.51 is not an output time" in msg and "4.5" in msg and "4.75" in msg, msg
    assert str(DEMO) in msg and "\n" not in msg


def test_the_tolerance_is_relative_to_the_output_interval() -> None:
    avail = [0.001, 0.002, 0.003]  # interval 1 ms
    assert select_times(avail, 0.002 + 1e-10) == [0.002]
    with pytest.raises(InputError, match="nearest"):
        select_times(avail, 0.0021)  # a tenth of the interval off: another time, not this one
    big = [1000.0, 2000.0]
    assert select_times(big, 1000.0001) == [1000.0]  # 1e-7 of the interval
    with pytest.raises(InputError):
        select_times(big, 1005.0)  # 5e-3 of the interval
    # ints are times too, in lists and in comma-separated strings
    assert select_times([1.0, 2.0, 3.0], [3, 1]) == [3.0, 1.0]
    assert select_times([1.0, 2.0, 3.0], "3,1") == [3.0, 1.0]
    # one output time: matched to 1e-9 relative
    assert select_times([2.0], 2.0000000001) == [2.0]
    with pytest.raises(InputError, match="nearest: 2"):
        select_times([2.0], 2.1)


def test_cli_times_follow_the_same_rules(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _cli(["info", DEMO, "--times", "5", "--json"], capsys)
    assert rc == 0, err
    import json

    assert [r["time"] for r in json.loads(out)["selected"]] == [5.0]
    rc, out, err = _cli(["info", DEMO, "--times", "4.51"], capsys)
    assert rc == 2 and err.count("\n") == 1 and "not an output time" in err and "4.5" in err, err
    rc, out, err = _cli(["profile", DEMO, "-o", tmp_path / "p.csv", "--bins", "4", "--kernel", "heaviside",
                         "--times", "3", "-q"], capsys)
    assert rc == 2 and "time 3 is not an output time" in err, err


def test_mercury_lammps_and_vtk_times_are_as_written(tmp_path: Path) -> None:
    fix = Path(__file__).resolve().parents[1] / "fixtures"
    lig = demcg.read(fix / "liggghts")
    assert lig.time == 21.0  # step 210000 x dt 1e-4
    mer = demcg.list_times(fix / "mercury" / "chute.data.gz")
    assert demcg.read(fix / "mercury" / "chute.data.gz", time=mer[0]).time == mer[0]
    # a .pvd's times are its timestep attributes, as written
    import pyvista as pv

    src = fix / "liggghts" / "post" / "particles_210000.vtk.gz"
    import gzip

    raw = tmp_path / "p.vtk"
    raw.write_bytes(gzip.decompress(src.read_bytes()))
    mesh = pv.read(raw)
    for k in range(2):
        mesh.save(tmp_path / f"p_{k}.vtp")
    (tmp_path / "p.pvd").write_text('<?xml version="1.0"?><VTKFile type="Collection"><Collection>'
                                    '<DataSet timestep="0.1" file="p_0.vtp"/><DataSet timestep="0.3" '
                                    'file="p_1.vtp"/></Collection></VTKFile>')
    raw.unlink()
    assert demcg.list_times(tmp_path / "p.pvd") == [0.1, 0.3]
    assert demcg.read(tmp_path / "p.pvd", time=0.3).time == 0.3
    with pytest.raises(InputError, match="nearest"):
        demcg.read(tmp_path / "p.pvd", time=0.2)


def test_series_read_uses_the_same_matching(tmp_path: Path) -> None:
    case = tmp_path / "chute"
    shutil.copytree(DEMO, case)
    s = demcg.read_series(case, "4.5:5")
    assert s.times == [4.5, 4.75, 5.0]
    assert s.read(4.75 + 1e-12).time == 4.75
    with pytest.raises(InputError, match="nearest"):
        s.read(4.6)
