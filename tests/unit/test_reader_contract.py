"""The reader contract (demcg.readers.contract.Reader) and the SnapshotSeries that demcg.read_series returns.

Every reader module must provide guess_can_open / list_times / read / read_series with the contract's
parameters (mypy checks the types, in readers/__init__.py; this checks them at run time), tell its own
real fixtures from the others', and read the same snapshot through read() and read_series(). The series
is checked to behave like the generator it replaced (lazy, one pass, close) while knowing its path,
format and times.
"""

from __future__ import annotations

import gzip
import inspect
import pickle
import shutil
import types
from collections.abc import Iterator, Sized
from pathlib import Path

import numpy as np
import pytest

import demcg
from demcg import readers
from demcg.errors import InputError, ParameterError
from demcg.readers.contract import Reader
from demcg.readers.openfoam import demo_case
from demcg.snapshot import Snapshot

FIX = Path(__file__).parents[1] / "fixtures"
DEMO = demo_case()


@pytest.fixture(scope="module")
def cases(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One real fixture per format (the LIGGGHTS VTK slice gunzipped: VTK reads no .gz)."""
    vtk = tmp_path_factory.mktemp("vtk")
    with gzip.open(FIX / "liggghts" / "post" / "particles_210000.vtk.gz", "rb") as src, \
            open(vtk / "particles_210000.vtk", "wb") as dst:
        shutil.copyfileobj(src, dst)
    return {"openfoam": DEMO, "mercury": FIX / "mercury" / "chute.data.gz", "lammps": FIX / "lammps" / "post",
            "vtkfile": vtk / "particles_210000.vtk"}


def arrays(s: Snapshot) -> dict[str, np.ndarray]:
    out = {"bounds": s.bounds}
    for part in ("particles", "contacts", "walls"):
        obj = getattr(s, part)
        for name in obj.__dataclass_fields__:
            out[f"{part}.{name}"] = getattr(obj, name)
    return out


def assert_same(a: Snapshot, b: Snapshot) -> None:
    assert (a.time, a.format, a.source, a.periodic, a.dim) == (b.time, b.format, b.source, b.periodic, b.dim)
    x, y = arrays(a), arrays(b)
    for k in x:
        assert x[k].dtype == y[k].dtype and np.array_equal(x[k], y[k]), k


# ----------------------------------------------------------------------------------------- the contract
@pytest.mark.parametrize("fmt", readers.FORMATS)
def test_every_reader_module_satisfies_the_contract(fmt: str) -> None:
    mod = readers.reader(fmt)
    assert isinstance(mod, Reader)
    assert mod.detect is mod.guess_can_open  # type: ignore[attr-defined]  # the former name
    want = {"guess_can_open": ["path"], "list_times": ["path"], "read": ["path", "time"],
            "read_series": ["path", "times"]}
    for name, first in want.items():
        params = list(inspect.signature(getattr(mod, name)).parameters.values())
        assert [p.name for p in params[: len(first)]] == first, (fmt, name)
        if name != "guess_can_open":  # the reader options
            assert params[-1].kind is inspect.Parameter.VAR_KEYWORD, (fmt, name)


def test_a_module_without_read_is_not_a_reader() -> None:
    fake = types.SimpleNamespace(guess_can_open=lambda p: True, list_times=lambda p, **o: [],
                                 read_series=lambda p, t, **o: iter(()))
    assert not isinstance(fake, Reader)
    assert isinstance(types.SimpleNamespace(**vars(fake), read=lambda p, t, **o: None), Reader)
    with pytest.raises(ParameterError, match="unknown format 'xyz'"):
        readers.reader("xyz")


def test_each_reader_opens_its_own_fixture_only(cases: dict[str, Path]) -> None:
    for fmt, path in cases.items():
        assert readers.detect_format(path) == fmt
        opened = [other for other in readers.FORMATS if readers.reader(other).guess_can_open(path)]
        assert opened == [fmt], (path, opened)


@pytest.mark.parametrize("fmt", readers.FORMATS)
def test_read_equals_read_series(fmt: str, cases: dict[str, Path]) -> None:
    mod, path = readers.reader(fmt), cases[fmt]
    times = mod.list_times(path)
    assert times == sorted(times) and times
    one = mod.read(path, times[-1])
    assert one.time == pytest.approx(times[-1], rel=1e-9) and one.particles.n > 0
    (again,) = list(mod.read_series(path, times[-1:]))
    assert_same(one, again)
    assert_same(one, demcg.read(path))  # the dispatch: latest time, format detected
    with pytest.raises(InputError):
        mod.read(path, times[-1] + 12345.0)


def test_read_takes_exactly_one_time() -> None:
    with pytest.raises(ParameterError, match="selects 2"):
        demcg.read(DEMO, "4.5,5")
    with pytest.raises(ParameterError, match="one time"):
        demcg.read(DEMO, "all")


# ----------------------------------------------------------------------------------------- the series
def test_series_knows_its_case_and_iterates_once() -> None:
    s = demcg.read_series(DEMO, "4.5:5")
    assert isinstance(s, readers.SnapshotSeries) and isinstance(s, Iterator) and isinstance(s, Sized)
    assert readers.Series is readers.SnapshotSeries  # the former name
    assert not s.started and repr(s) == f"SnapshotSeries({str(DEMO)!r}, 3 of 3 times, format='openfoam')"
    assert s.path == DEMO and s.format == "openfoam" and s.times == [4.5, 4.75, 5.0] and s.options == {}
    assert iter(s) is s and len(s) == 3
    assert s.peek().time == pytest.approx(4.5, rel=1e-9) and not s.started and len(s) == 3  # peek keeps it
    first = next(s)
    assert s.started and first.time == pytest.approx(4.5, rel=1e-9) and len(s) == 2
    assert_same(first, demcg.read(DEMO, 4.5))
    rest = list(s)
    assert [r.time for r in rest] == pytest.approx([4.75, 5.0], rel=1e-9)
    assert list(s) == [] and next(s, None) is None and len(s) == 0  # one pass, like a generator
    assert_same(s.read(4.75), rest[0])  # any time again, whatever the iteration's state
    with pytest.raises(InputError, match="time 4.25 is not one of this series' times; nearest: 4.5"):
        s.read(4.25)  # not one of the selected times


def test_series_checks_path_and_times_when_made(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file"):
        demcg.read_series(tmp_path / "nothing_here", "all")
    with pytest.raises(InputError, match="time 99 is not an output time"):
        demcg.read_series(DEMO, "99")
    with pytest.raises(InputError, match="not a recognised DEM output"):
        demcg.read_series(tmp_path, "all")


def test_series_close_part_and_pickle() -> None:
    s = demcg.read_series(DEMO, "all", cloud="kinematicCloud")
    copy = pickle.loads(pickle.dumps(s))  # a description of what to read, never a snapshot
    assert copy.times == s.times == demcg.list_times(DEMO) and copy.options == {"cloud": "kinematicCloud"}
    assert_same(next(copy), next(s))
    rest = pickle.loads(pickle.dumps(s))  # started: the times still to come
    assert rest.times == s.remaining == demcg.list_times(DEMO)[1:]
    part = s.part([4.5, 5.0])
    assert part.times == [4.5, 5.0] and not part.started and len(s) == 3
    assert [p.time for p in part] == pytest.approx([4.5, 5.0], rel=1e-9)
    s.close()
    assert next(s, None) is None and len(s) == 0
