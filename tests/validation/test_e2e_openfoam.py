"""End to end with the real solver: generate a tiny DEM case, run OpenFOAM v1912, read it with demcg.

The case (``tests/e2e/make_tiny_case.py``, a synthetic set-up run by the real solver): 200 polydisperse
spheres falling onto the floor of a box that is cyclic in x and walled in z, written at 5 times. It is run
twice, with ``writeFormat ascii`` and with ``writeFormat binary`` (mesh and output), and every test below
runs on both. Running it needs Debian's ``openfoam`` package (``ci/install_system.sh``); without it every
test here skips.

What is checked, at every written time:

* the times demcg lists are the solver's output times, a snapshot's time is its directory name's value (the
  time as written) and ``uniform/time``'s value is kept in the metadata;
* particle count == the case's 200 == the solver log's "Current number of parcels";
* total mass == sum of m_p == the log's "Current mass in system" (1e-12 relative), m_p = rho pi d^3 / 6
  with OpenFOAM's own d and rho;
* the number of pair contacts == half the pair collision records, wall contacts == the wall records;
* the recovered contact forces summed per particle (pair forces on i and, reversed, on j, plus wall
  forces) reproduce OpenFOAM's stored per-parcel force ``f``: max |sum - f| / max |f| <= 1e-8;
* coarse-grained density conserves mass: sum(rho * cell_volume) == total mass to 1e-10 on a grid
  covering the domain, with Heaviside cell binning and with a cell-averaged top-hat that crosses the
  cyclic boundary (skipped while demcg.coarse_grain / Heaviside / UniformGrid do not exist);
* ``demcg write-openfoam`` writes in the case's writeFormat and writeCompression (ascii / binary, plain /
  ``.gz``), and OpenFOAM itself reads what it wrote: ``foamListTimes`` lists the time, ``postProcess -func
  'mag(U.cg)'`` equals |u| and sum(rho.cg V) (OpenFOAM's V) is the particles' mass.
"""

from __future__ import annotations

import gzip
import importlib.util
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

import demcg

SOLVER = "icoUncoupledKinematicParcelFoam"
WM_PROJECT_DIR = "/usr/share/openfoam"

pytestmark = [
    pytest.mark.openfoam,
    pytest.mark.slow,
    pytest.mark.skipif(
        shutil.which(SOLVER) is None or shutil.which("blockMesh") is None,
        reason=f"{SOLVER} / blockMesh not on PATH (install Debian's openfoam package: ci/install_system.sh)",
    ),
]


def _load_generator() -> ModuleType:
    path = Path(__file__).parents[1] / "e2e" / "make_tiny_case.py"
    spec = importlib.util.spec_from_file_location("make_tiny_case", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses need the module registered
    spec.loader.exec_module(mod)
    return mod


gen = _load_generator()


def _run(app: str, case: Path, timeout: float = 300.0) -> None:
    env = dict(os.environ, WM_PROJECT_DIR=os.environ.get("WM_PROJECT_DIR", WM_PROJECT_DIR))
    log = case / f"log.{app}"
    with open(log, "w") as fh:
        proc = subprocess.run([app], cwd=case, env=env, stdout=fh, stderr=subprocess.STDOUT, timeout=timeout)
    if proc.returncode != 0:
        tail = log.read_text(errors="replace").strip().splitlines()[-15:]
        pytest.fail(f"{app} failed with exit code {proc.returncode}:\n" + "\n".join(tail))


@pytest.fixture(scope="module", params=["ascii", "binary"])
def case(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    """The tiny case, generated and run once per write format (about 6 s each on 2 cores)."""
    c = tmp_path_factory.mktemp(f"of_e2e_{request.param}") / "tiny"
    params = gen.make_case(c, gen.TinyCase(write_format=request.param))
    _run("blockMesh", c)
    _run(SOLVER, c)  # keeps log.icoUncoupledKinematicParcelFoam in the case: nSubCycles come from it
    return c, params


# ---------------------------------------------------------------------------------------- helpers
def _time_dirs(c: Path) -> dict[float, Path]:
    out = {}
    for p in c.iterdir():
        try:
            t = float(p.name)
        except ValueError:
            continue
        if (p / "lagrangian" / "kinematicCloud").is_dir():
            out[t] = p
    return dict(sorted(out.items()))


def _dir_for(c: Path, t: float) -> Path:
    dirs = _time_dirs(c)
    best = min(dirs, key=lambda x: abs(x - t))
    assert abs(best - t) <= 1e-6 * max(abs(t), 1.0), f"no time directory for t={t}"
    return dirs[best]


def _is_binary(path: Path) -> bool:
    return re.search(rb"^\s*format\s+binary;", path.read_bytes()[:2000], re.M) is not None


def _field(tdir: Path, name: str) -> np.ndarray:
    """One cloud field as OpenFOAM wrote it, parsed by foamlib (independent of demcg's reader)."""
    from foamlib import FoamFile

    a = np.asarray(FoamFile(tdir / "lagrangian" / "kinematicCloud" / name)[None], dtype=float)
    return a


def _record_counts(tdir: Path, name: str) -> np.ndarray:
    """Per-parcel entry counts of a collision-record field-field (``k(...)`` or ``k{...}`` per line; in
    binary the compact form, start offsets then values, parsed by foamlib)."""
    path = tdir / "lagrangian" / "kinematicCloud" / name
    if _is_binary(path):
        from foamlib import FoamFile

        offsets, _ = FoamFile(path)[None]  # type: ignore[misc]
        return np.diff(np.asarray(offsets, dtype=np.int64))
    text = path.read_text()
    body = text.split("}", 1)[1]  # after the FoamFile header
    m = re.search(r"^\s*(\d+)\s*\(\s*$", body, re.M)
    assert m is not None, f"unexpected layout of {name}"
    n = int(m.group(1))
    lines = body[m.end():].strip().splitlines()[:n]
    counts = np.array([int(re.match(r"\s*(\d+)", ln).group(1)) for ln in lines])  # type: ignore[union-attr]
    assert counts.size == n
    return counts


def _log_blocks(c: Path) -> dict[float, str]:
    """The solver log, split into per-time-step blocks keyed by the (rounded) time name."""
    text = (c / f"log.{SOLVER}").read_text()
    parts = re.split(r"^Time = (\S+)\s*$", text, flags=re.M)
    return {float(parts[k]): parts[k + 1] for k in range(1, len(parts) - 1, 2)}


def _log_value(block: str, label: str) -> float:
    m = re.search(rf"{re.escape(label)}\s*=\s*(\S+)", block)
    assert m is not None, f"'{label}' not in the solver log block"
    return float(m.group(1))


# ------------------------------------------------------------------------------------------ tests
def test_times_and_exact_time(case: tuple[Path, Any]) -> None:
    c, params = case
    times = demcg.list_times(c)
    expected = gen.expected_write_times(params)
    assert len(times) == len(expected) == 5
    np.testing.assert_allclose(times, expected, rtol=1e-9)
    snap = demcg.read(c, time="latest")
    text = (_dir_for(c, times[-1]) / "uniform" / "time").read_text()
    exact = float(re.search(r"^value\s+(\S+);", text, re.M).group(1))  # type: ignore[union-attr]
    assert snap.time == times[-1] == float(_dir_for(c, times[-1]).name)
    assert snap.metadata["time_value"] == pytest.approx(exact, rel=1e-14, abs=0.0)
    assert snap.format == "openfoam"


def test_count_mass_domain_and_contact_counts(case: tuple[Path, Any]) -> None:
    c, params = case
    lx, ly, lz = params.box
    blocks = _log_blocks(c)
    snaps = list(demcg.read_series(c, times="all"))
    assert len(snaps) == 5
    for snap in snaps:
        tdir = _dir_for(c, snap.time)
        block = blocks[float(tdir.name)]
        p = snap.particles
        # particle count: the case, the log, the reader
        assert p.n == params.n_particles == int(_log_value(block, "Current number of parcels"))
        # mass: reader's m == rho pi d^3/6 from OpenFOAM's own d and rho; total == the log's
        d_of, rho_of, oid = _field(tdir, "d"), _field(tdir, "rho"), _field(tdir, "origId").astype(np.int64)
        m_of = dict(zip(oid.tolist(), (rho_of * math.pi / 6.0 * d_of**3).tolist(), strict=True))
        np.testing.assert_allclose(p.mass, [m_of[i] for i in p.id.tolist()], rtol=1e-13)
        np.testing.assert_allclose(p.diameter, [dict(zip(oid.tolist(), d_of.tolist(), strict=True))[i]
                                                for i in p.id.tolist()], rtol=1e-14)
        assert p.mass.sum() == pytest.approx(_log_value(block, "Current mass in system"), rel=1e-12)
        assert p.mass.sum() == pytest.approx(float(np.sum(p.density * p.volume)), rel=1e-13)
        # domain from the mesh: cyclic x, walled y and z; every centre inside
        assert tuple(snap.periodic) == (True, False, False) and snap.dim == 3
        assert snap.gravity is not None  # from constant/g
        np.testing.assert_allclose(snap.gravity, params.gravity, rtol=1e-12)
        np.testing.assert_allclose(snap.bounds, [[0, 0, 0], [lx, ly, lz]], atol=1e-12)
        r = p.radius
        assert np.all(p.position[:, 1] > 0.5 * r) and np.all(p.position[:, 2] > 0.5 * r)
        assert np.all(p.position[:, 2] < lz - 0.5 * r)
        assert np.all((p.position[:, 0] >= 0) & (p.position[:, 0] <= lx))
        # one contact row per pair (each pair is recorded by both parcels), one row per wall record
        assert snap.contacts.n == _record_counts(tdir, "collisionRecordsPairOrigIdOfOther").sum() // 2
        assert snap.walls.n == _record_counts(tdir, "collisionRecordsWallPRel").sum()
    # no parcel escaped: the mass is the same at every time
    masses = [s.particles.mass.sum() for s in snaps]
    assert max(masses) == pytest.approx(min(masses), rel=1e-14)


def test_recovered_forces_match_openfoam_f(case: tuple[Path, Any]) -> None:
    c, params = case
    lx = params.box[0]
    crossing = corner = 0
    for snap in demcg.read_series(c, times="all"):
        tdir = _dir_for(c, snap.time)
        p, ct, w = snap.particles, snap.contacts, snap.walls
        assert ct.n > 0 and w.n > 0
        fsum = np.zeros((p.n, 3))
        np.add.at(fsum, ct.i, ct.force)  # force on i by j
        np.add.at(fsum, ct.j, -ct.force)  # Newton's third law: the force on j by i
        np.add.at(fsum, w.i, w.force)
        f_of = _field(tdir, "f")
        oid = _field(tdir, "origId").astype(np.int64)
        row = {k: r for r, k in enumerate(oid.tolist())}
        f_ref = f_of[[row[i] for i in p.id.tolist()]]
        err = np.max(np.abs(fsum - f_ref)) / np.max(np.abs(f_ref))
        assert err <= 1e-8, f"t={snap.time:g}: max|sum - f|/max|f| = {err:.3g}"
        # the sub-step dt_s = deltaT / nSub came from this step's "N move-collide subCycles" log line
        m = re.search(r"(\d+) move-collide subCycles", _log_blocks(c)[float(tdir.name)])
        assert snap.metadata.get("nSub") == (int(m.group(1)) if m else 1)
        assert snap.metadata.get("nSub_source") == "log"
        # every wall contact is on the one wall patch
        assert snap.wall_names == ("walls",) and np.all(w.wall == 0)
        # branch = x_i - x_j with the minimum image: never longer than the two radii
        blen = np.linalg.norm(ct.branch, axis=1)
        assert np.all(blen <= 0.5 * (p.diameter[ct.i] + p.diameter[ct.j]) * (1 + 1e-12))
        crossing += int(np.sum(np.abs(p.position[ct.i, 0] - p.position[ct.j, 0]) > 0.5 * lx))
        corner += int(np.sum(np.bincount(w.i, minlength=p.n) >= 2))
    # the case exercises contacts across the cyclic boundary and spheres in floor/side-wall corners
    assert crossing > 0
    assert corner > 0


def test_reader_force_check_per_parcel(case: tuple[Path, Any]) -> None:
    """The reader's own diagnostic: recovered per-parcel force and torque sums vs OpenFOAM's f, torque."""
    of = pytest.importorskip("demcg.readers.openfoam")
    check = getattr(of, "check_forces", None)
    if check is None:
        pytest.skip("demcg.readers.openfoam.check_forces not available")
    c, params = case
    for t in demcg.list_times(c):
        r = check(c, t)
        assert r["n"] == params.n_particles
        assert r["nsub_source"] == "log" and r["nsub"] >= 1
        assert r["dt_s"] == pytest.approx(params.delta_t / r["nsub"], rel=1e-12)
        assert r["rel"] <= 1e-8, f"t={t:g}: force rel error {r['rel']:.3g}"
        assert r["rel_torque"] is not None and r["rel_torque"] <= 1e-8, f"t={t:g}: torque {r['rel_torque']}"
        # without undoing the last half kick of U and omega the damping terms are wrong: the check must see it
        bad = check(c, t, half_kick=False)
        assert bad["rel"] > 100 * max(r["rel"], 1e-13)


@pytest.mark.parametrize("average", [(), ("x", "z")], ids=["3d", "y-profile"])
@pytest.mark.parametrize("kernel", ["binning", "tophat-cell"])
def test_coarse_grained_mass_conservation(case: tuple[Path, Any], kernel: str, average: tuple[str, ...]) -> None:
    """sum(rho * cell volume) over a grid covering the domain == total particle mass (1e-10 relative)."""
    missing = [n for n in ("coarse_grain", "Heaviside", "UniformGrid") if not hasattr(demcg, n)]
    if missing:
        pytest.skip(f"demcg.{', demcg.'.join(missing)} not available yet")
    c, params = case
    lx, ly, lz = params.box
    snap = demcg.read(c, time="latest")
    if kernel == "binning":
        # cell binning: every centre lies in the domain, so a grid on the domain bounds holds all the mass
        k = demcg.Heaviside()
        lower, upper = [0.0, 0.0, 0.0], [lx, ly, lz]
    else:
        # cell-averaged top-hat of radius d: exactly one period along cyclic x (the engine must wrap the
        # kernel across the periodic faces), one radius beyond the walls in y and z
        w = params.d_mean
        k = demcg.Heaviside(radius=w, mode="cell")
        lower, upper = [0.0, -w, -w], [lx, ly + w, lz + w]
    shape = tuple(1 if ax in average else n for ax, n in zip("xyz", (6, 20, 6), strict=True))
    grid = demcg.UniformGrid(lower, upper, shape, average=average)
    fields = demcg.coarse_grain(snap, grid, k)
    rho = np.asarray(fields.to_xarray()["rho"].values, dtype=float).reshape(-1)
    vol = np.asarray(grid.cell_volume(), dtype=float).reshape(-1)
    assert rho.shape == vol.shape
    total = float(np.sum(rho * vol))
    assert total == pytest.approx(float(snap.particles.mass.sum()), rel=1e-10)


@pytest.mark.parametrize("compress", [False, True], ids=["plain", "writeCompression"])
def test_write_openfoam_in_the_case_format_read_by_openfoam(case: tuple[Path, Any], compress: bool,
                                                            tmp_path: Path) -> None:
    """``demcg write-openfoam`` writes the fields as the case writes its own files; OpenFOAM reads them."""
    from foamlib import FoamFieldFile

    from demcg.cli import main
    from demcg.meshes.openfoam import OpenFOAMMesh

    src, _ = case
    c = tmp_path / "case"
    shutil.copytree(src, c)
    cd = c / "system" / "controlDict"
    cd.write_text(re.sub(r"^writeCompression\s+\w+;", f"writeCompression {'on' if compress else 'off'};",
                         cd.read_text(), flags=re.M))
    binary = _is_binary(c / "constant" / "polyMesh" / "points")
    assert main(["write-openfoam", str(c), "--times", "latest", "--kernel", "heaviside", "--fields", "rho,u",
                 "-q"]) == 0
    tdir = _dir_for(c, demcg.list_times(c)[-1])
    ext = ".gz" if compress else ""
    for name in ("rho.cg", "U.cg"):
        assert (tdir / (name + ext)).is_file() and not (tdir / (name + ("" if compress else ".gz"))).exists()
        head = (gzip.decompress if compress else bytes)((tdir / (name + ext)).read_bytes())[:800]
        assert re.search(rb"format\s+" + (b"binary" if binary else b"ascii") + b";", head), head
    snap = demcg.read(c, time="latest")
    mesh = OpenFOAMMesh(c)
    u = np.asarray(FoamFieldFile(tdir / f"U.cg{ext}").internal_field, dtype=float)
    rho = np.asarray(FoamFieldFile(tdir / f"rho.cg{ext}").internal_field, dtype=float)
    fields = demcg.coarse_grain(snap, mesh, demcg.Heaviside(), fields=["rho", "u"])
    np.testing.assert_array_equal(u, fields["u"])  # foamlib reads back exactly what was written
    np.testing.assert_array_equal(rho, fields["rho"])
    env = dict(os.environ, WM_PROJECT_DIR=os.environ.get("WM_PROJECT_DIR", WM_PROJECT_DIR))
    out = subprocess.run(["foamListTimes", "-case", str(c)], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and tdir.name in out.stdout.split(), out.stdout + out.stderr
    for func in ("mag(U.cg)", "mag(rho.cg)"):
        run = subprocess.run(["postProcess", "-case", str(c), "-func", func, "-time", tdir.name], env=env,
                             capture_output=True, text=True, timeout=300)
        assert run.returncode == 0 and "FOAM FATAL" not in run.stdout + run.stderr, run.stdout[-2000:]
    # postProcess writes in the case's format too (v1912 never compresses binary output)
    mag_u = next(p for p in tdir.iterdir() if p.name.startswith("mag(U.cg)"))
    got = np.asarray(FoamFieldFile(mag_u).internal_field, dtype=float)
    np.testing.assert_allclose(got, np.linalg.norm(u, axis=1), rtol=1e-13, atol=1e-15)
    mag_rho = next(p for p in tdir.iterdir() if p.name.startswith("mag(rho.cg)"))
    vol = mesh.cell_volume()
    total = float(np.sum(np.asarray(FoamFieldFile(mag_rho).internal_field, dtype=float) * vol))
    assert total == pytest.approx(float(snap.particles.mass.sum()), rel=1e-12)
