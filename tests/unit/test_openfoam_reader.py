"""The OpenFOAM reader on the real fixtures: detection, times, snapshot contents, decomposed cases,
barycentric coordinates, and one-line errors for broken input."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

import demcg.readers as readers
from demcg.errors import InputError
from demcg.readers import openfoam as of
from openfoam_helpers import DEMO, SILO, copy_case, shared_root, split_list_file

CLOUD = Path("lagrangian") / "kinematicCloud"


def test_detect_and_times() -> None:
    assert of.detect(DEMO) and of.detect(DEMO / "system" / "controlDict") and of.detect(DEMO / "5")
    assert not of.detect(DEMO / "constant") and not of.detect(DEMO / "system" / "fvSchemes")
    assert readers.detect_format(DEMO) == "openfoam"
    assert of.list_times(DEMO) == [4.25, 4.5, 4.75, 5.0]
    assert of.list_times(DEMO / "4.5") == [4.5]
    assert of.list_times(SILO / "system" / "controlDict") == [1.9, 2.0]
    # the installed package carries the same demo case as the source tree (pip install . copies it)
    demo = of.demo_case()
    assert of.list_times(demo) == of.list_times(DEMO)
    assert sorted(p.relative_to(demo).as_posix() for p in demo.rglob("*") if p.is_file()) == \
        sorted(p.relative_to(DEMO).as_posix() for p in DEMO.rglob("*") if p.is_file())


def test_snapshot_contents() -> None:
    s = readers.read(SILO, time=2.0)
    assert s.time == 2.0  # the directory name's value: the time as written (issue 17)
    assert s.metadata["time_value"] == 1.99999999999867351  # 2/uniform/time's value, accumulated from deltaT
    p = s.particles
    assert p.n == 624 and s.dim == 2 and s.empty_axis == 2 and s.periodic == (False, False, False)
    np.testing.assert_array_equal(s.bounds, [[0, 0, 0], [0.075, 0.35, 0.005]])
    np.testing.assert_array_equal(s.gravity, [0, -9.81, 0])
    raw = of.read_raw(of.FoamCase(SILO), of.FoamCase(SILO).entry(2.0))
    np.testing.assert_array_equal(p.id, raw.orig_id)
    np.testing.assert_array_equal(p.velocity, raw.U)  # written state, not the half-step velocity
    np.testing.assert_allclose(p.mass, 2500 * np.pi / 6 * p.diameter**3, rtol=1e-15)
    np.testing.assert_allclose(p.angular_velocity * (0.1 * p.mass * p.diameter**2)[:, None], raw.L, rtol=1e-14)
    assert 0.0045 <= p.diameter.min() < p.diameter.max() <= 0.0055
    assert s.wall_names == ("walls",) and np.all(s.walls.wall == 0)
    # wall contact point = x + pRel on the walls (y = 0 or x = 0 or x = 0.075)
    pt = s.walls.point
    on = np.isclose(pt[:, 1], 0, atol=1e-12) | np.isclose(pt[:, 0], 0, atol=1e-12) | np.isclose(pt[:, 0], 0.075)
    assert np.all(on)
    # the walls carry the weight of the settled bed: sum of wall forces ~ -m g within 1 % (at rest)
    fw = s.walls.force.sum(axis=0)
    w = p.mass.sum() * 9.81 * (1 - 1.2 / 2500)
    assert abs(fw[1] / w - 1) < 0.01
    assert s.metadata["nSub"] == 1 and s.metadata["dt_s"] == 2.5e-5
    assert s.metadata["wall_model"] == "wallLocalSpringSliderDashpot"
    c = readers.read(DEMO, time=4.5)
    assert c.dim == 3 and c.periodic == (True, False, True) and c.metadata["nSub"] == 2
    assert c.metadata["dt_s"] == 5e-5


def test_time_matching_and_missing_time() -> None:
    s = next(readers.read_series(DEMO, [4.75]))
    assert abs(s.time - 4.75) < 1e-9 and s.metadata["time_name"] == "4.75"
    with pytest.raises(InputError, match="not an output time; nearest: 4.5, 4.75"):
        readers.read(DEMO, time=4.6)
    with pytest.raises(InputError, match="does not exist"):
        of.read_time(DEMO, 3.0)


def _decompose(src: Path, dst: Path) -> None:
    """Split every time of a serial case into processor0/1 by x (real entries moved between files)."""
    copy_case(src, dst)
    for tdir in [d for d in dst.iterdir() if d.is_dir() and re.fullmatch(r"[0-9.]+", d.name) and (d / CLOUD).is_dir()]:
        pos = of.lists.read_list(tdir / CLOUD / "positions", 4)
        m0 = pos[:, 0] < np.median(pos[:, 0])
        masks = [m0, ~m0]
        outs = [dst / f"processor{k}" / tdir.name for k in range(2)]
        for f in (tdir / CLOUD).iterdir():
            split_list_file(f, masks, [o / CLOUD / f.name for o in outs])
        for o in outs:
            shutil.copytree(tdir / "uniform", o / "uniform")
        shutil.rmtree(tdir)


def test_decomposed_equals_serial(tmp_path: Path) -> None:
    case = tmp_path / "dec"
    _decompose(SILO, case)
    assert of.detect(case) and of.list_times(case) == [1.9, 2.0]
    assert of.FoamCase(case).decomposed
    for t in (1.9, 2.0):
        a = readers.read(SILO, time=t)
        b = readers.read(case, time=t)
        assert b.metadata["decomposed"] and a.time == b.time
        oa, ob = np.argsort(a.particles.id), np.argsort(b.particles.id)
        np.testing.assert_array_equal(a.particles.id[oa], b.particles.id[ob])
        for name in ("position", "velocity", "angular_velocity", "diameter", "mass"):
            np.testing.assert_array_equal(getattr(a.particles, name)[oa], getattr(b.particles, name)[ob])

        def pairs(s: object) -> dict[tuple[int, int], np.ndarray]:
            ids = s.particles.id  # type: ignore[attr-defined]
            c = s.contacts  # type: ignore[attr-defined]
            out = {}
            for i, j, f in zip(ids[c.i], ids[c.j], c.force, strict=True):
                out[(int(i), int(j)) if i < j else (int(j), int(i))] = f if i < j else -f
            return out

        pa, pb = pairs(a), pairs(b)
        assert pa.keys() == pb.keys() and len(pa) == a.contacts.n
        fa = np.array([pa[k] for k in sorted(pa)])
        fb = np.array([pb[k] for k in sorted(pa)])
        assert np.abs(fa - fb).max() <= 1e-12 * np.abs(fa).max()
        assert a.walls.n == b.walls.n
        np.testing.assert_allclose(np.sort(a.walls.force[:, 1]), np.sort(b.walls.force[:, 1]), rtol=0, atol=1e-15)
        r = of.check_forces(case, t)
        assert r["rel"] <= 1e-8


@pytest.mark.parametrize("src,t", [(SILO, "2"), (DEMO, "5")], ids=["silo", "chute"])
def test_coordinates_to_positions(tmp_path: Path, src: Path, t: str) -> None:
    """Barycentric coordinates -> Cartesian with OpenFOAM's tet decomposition (measured: 7e-16 m)."""
    case = copy_case(src, tmp_path / "c")
    ref = readers.read(src, time=float(t))
    (case / t / CLOUD / "positions").unlink()
    s = readers.read(case, time=float(t))
    assert np.abs(s.particles.position - ref.particles.position).max() <= 1e-12
    assert s.contacts.n == ref.contacts.n
    (case / "constant" / "polyMesh" / "faces").unlink()
    with pytest.raises(InputError, match="writeLagrangianPositions"):
        readers.read(case, time=float(t))


@pytest.mark.shared
def test_coordinates_shared() -> None:
    root = shared_root()
    if root is None:
        pytest.skip("/work/shared is absent")
    for name in ("chute", "silo"):
        fc = of.FoamCase(root / name)
        for e in fc.times:
            co = of.lists.read_list(e.dirs[0] / CLOUD / "coordinates", 7)
            pos = of.lists.read_list(e.dirs[0] / CLOUD / "positions", 4)
            x = fc.mesh.barycentric_to_points(co[:, :4], co[:, 4].astype(int), co[:, 5].astype(int),
                                              co[:, 6].astype(int))
            assert np.abs(x - pos[:, :3]).max() <= 1e-12


def _case(tmp_path: Path) -> Path:
    return copy_case(SILO, tmp_path / "c")


def test_errors_one_line(tmp_path: Path) -> None:
    case = _case(tmp_path)
    cdir = case / "2" / CLOUD
    (cdir / "d").unlink()
    with pytest.raises(InputError, match=r"2/lagrangian/kinematicCloud/d: file is missing") as ei:
        readers.read(case, time=2.0)
    assert "\n" not in str(ei.value)
    # counts that disagree: drop one entry of U (real lines, one removed)
    n = 624
    split_list_file(cdir / "U", [np.arange(n) > 0], [cdir / "U"])
    shutil.copy(SILO / "2" / CLOUD / "d", cdir / "d")
    with pytest.raises(InputError, match=r"/U: has 623 entries but the other cloud files have 624"):
        readers.read(case, time=2.0)
    shutil.copy(SILO / "2" / CLOUD / "U", cdir / "U")
    # a header that says binary over an ASCII body: the byte count cannot match
    txt = (cdir / "f").read_text()
    (cdir / "f").write_text(txt.replace("format      ascii;", "format      binary;"))
    with pytest.raises(InputError, match=r"/f: the binary list of 624 entries .* does not end with '\)'"):
        readers.read(case, time=2.0)
    shutil.copy(SILO / "2" / CLOUD / "f", cdir / "f")
    # a collision record naming a parcel that does not exist: remove parcel origId 17 from all files
    oid = of.lists.read_list(cdir / "origId", 1)[:, 0]
    keep = oid != 17
    for f in cdir.iterdir():
        split_list_file(f, [keep], [f])
    with pytest.raises(InputError, match=r"origId 17\), which does not exist"):
        readers.read(case, time=2.0)


def test_nparticle_refused(tmp_path: Path) -> None:
    case = _case(tmp_path)
    p = case / "1.9" / CLOUD / "nParticle"
    p.write_text(p.read_text().replace("624{1}", "624{2}"))
    with pytest.raises(InputError, match="nParticle != 1"):
        readers.read(case, time=1.9)


def test_empty_cloud(tmp_path: Path) -> None:
    """Synthetic edge case built from the real files: every list cut to zero entries."""
    case = _case(tmp_path)
    cdir = case / "2" / CLOUD
    for f in cdir.iterdir():
        split_list_file(f, [np.zeros(624, bool)], [f])
    s = readers.read(case, time=2.0)
    assert s.particles.n == 0 and s.contacts.n == 0 and s.walls.n == 0 and s.dim == 2
    assert s.summary()["particles"] == 0
    for f in cdir.iterdir():  # an empty cloud directory (no files at all) is an empty cloud too
        f.unlink()
    assert readers.read(case, time=2.0).particles.n == 0
