"""Writing coarse-grained fields into OpenFOAM cases (demcg.writers.openfoam, ``demcg write-openfoam``).

Cases: tmp copies of the bundled real demo chute (3-D, cyclic x and z, wall bottom, open top) and of the
real silo fixture (2-D: ``empty`` front and back). Read back with foamlib, pyvista's OpenFOAMReader and,
where installed, OpenFOAM itself (``foamListTimes``, ``postProcess -func 'mag(U.cg)'``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import demcg
from demcg.analysis.rheology import coarse_grain_rheology, rheology_arrays
from demcg.cli import main
from demcg.errors import ParameterError
from demcg.kernels import Gaussian, Heaviside
from demcg.meshes.openfoam import OpenFOAMMesh
from demcg.writers.openfoam import foam_name, time_directory, write_foam_field, write_openfoam

ROOT = Path(__file__).resolve().parents[2]
DEMO = Path(demcg.__file__).parent / "data" / "demo_chute"
SILO = ROOT / "tests" / "fixtures" / "openfoam" / "silo"
HAVE_OPENFOAM = shutil.which("postProcess") is not None and shutil.which("foamListTimes") is not None
SYM = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _copy_case(src: Path, dst: Path, times: tuple[str, ...]) -> Path:
    dst.mkdir()
    for name in ("constant", "system", "0", "log.icoUncoupledKinematicParcelFoam", *times):
        if (src / name).is_dir():
            shutil.copytree(src / name, dst / name)
        elif (src / name).is_file():
            shutil.copy2(src / name, dst / name)
    return dst


@pytest.fixture(scope="module")
def chute(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any, Any]:
    case = _copy_case(DEMO, tmp_path_factory.mktemp("of") / "chute", ("5",))
    mesh = OpenFOAMMesh(case)
    snap = demcg.read(case, "latest")
    f = coarse_grain_rheology(snap, mesh, Gaussian(0.0025, cutoff=5.0))  # support < the z period 0.015 m
    r = rheology_arrays(f)
    write_openfoam(f, extra={k: r[k] for k in ("gamma_dot", "I", "mu")})
    return case, mesh, f


def test_foamlib_reads_back_cell_by_cell(chute: tuple[Path, Any, Any]) -> None:
    from foamlib import DimensionSet, FoamFieldFile

    case, mesh, f = chute
    tdir = case / "5"
    expect = {
        "rho.cg": ("volScalarField", f["rho"], DimensionSet(mass=1, length=-3)),
        "phi.cg": ("volScalarField", f["phi"], DimensionSet()),
        "U.cg": ("volVectorField", f["u"], DimensionSet(length=1, time=-1)),
        "p.cg": ("volScalarField", f["p"], DimensionSet(mass=1, length=-1, time=-2)),
    }
    for name, (cls, val, dims) in expect.items():
        ff = FoamFieldFile(tdir / name)
        assert ff.class_ == cls
        assert ff.dimensions == dims
        np.testing.assert_array_equal(np.asarray(ff.internal_field), val)
    sig = FoamFieldFile(tdir / "sigma.cg")
    assert sig.class_ == "volSymmTensorField"
    s = 0.5 * (f["sigma"] + np.swapaxes(f["sigma"], 1, 2))
    np.testing.assert_array_equal(np.asarray(sig.internal_field), np.stack([s[:, i, j] for i, j in SYM], 1))
    # boundary: cyclic patches cyclic, wall / patch calculated with the owner cells' values
    bf = FoamFieldFile(tdir / "rho.cg").boundary_field
    for patch in mesh.boundary:
        entry = bf[patch["name"]]
        if patch["type"] == "cyclic":
            assert entry["type"] == "cyclic"
        else:
            assert entry["type"] == "calculated"
            owners = mesh.owner[patch["startFace"]:patch["startFace"] + patch["nFaces"]]
            np.testing.assert_array_equal(np.asarray(entry["value"]), f["rho"][owners])
    assert not [p for p in tdir.iterdir() if p.name.startswith(".")]  # no temp files left


def test_pyvista_openfoam_reader_matches(chute: tuple[Path, Any, Any]) -> None:
    import pyvista as pv

    case, _mesh, f = chute
    foam = case / "case.foam"
    foam.touch()
    reader = pv.OpenFOAMReader(str(foam))
    try:
        reader.decompose_polyhedra = False
    except AttributeError:
        pass
    reader.set_active_time_value(5.0)
    reader.disable_all_patch_arrays()
    reader.enable_patch_array("internalMesh")
    ds = reader.read()
    block = ds["internalMesh"] if "internalMesh" in ds.keys() else ds[0]
    assert block.n_cells == f.mesh.n_cells
    # VTK's OpenFOAM reader parses ASCII fields into float32: equal cell by cell to float32 rounding
    f32 = float(np.finfo(np.float32).eps)
    for name, val in (("rho.cg", f["rho"]), ("U.cg", f["u"]), ("p.cg", f["p"]), ("phi.cg", f["phi"])):
        got = np.asarray(block.cell_data[name], dtype=np.float64)
        assert got.shape == val.shape
        np.testing.assert_allclose(got, val, rtol=f32, atol=f32 * np.abs(val).max())
    assert np.all(np.isfinite(block.cell_data["I.cg"]))


@pytest.mark.skipif(not HAVE_OPENFOAM, reason="OpenFOAM (foamListTimes, postProcess) is not installed")
def test_openfoam_accepts_the_fields(chute: tuple[Path, Any, Any]) -> None:
    """OpenFOAM v1912 lists the time and evaluates mag(U.cg) and mag(sigma.cg) from the written files."""
    from foamlib import FoamFieldFile

    case, _mesh, f = chute
    env = dict(os.environ, WM_PROJECT_DIR=os.environ.get("WM_PROJECT_DIR", "/usr/share/openfoam"))
    out = subprocess.run(["foamListTimes", "-case", str(case)], env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "5" in out.stdout.split()
    for func, src in (("mag(U.cg)", "u"), ("mag(rho.cg)", "rho")):
        run = subprocess.run(["postProcess", "-case", str(case), "-func", func, "-time", "5"], env=env,
                             capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
        assert "FOAM FATAL" not in run.stdout + run.stderr
        got = np.asarray(FoamFieldFile(case / "5" / func).internal_field, dtype=float)
        want = np.linalg.norm(f[src], axis=1) if src == "u" else np.abs(f[src])
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    run = subprocess.run(["postProcess", "-case", str(case), "-func", "mag(sigma.cg)", "-time", "5"], env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0 and (case / "5" / "mag(sigma.cg)").is_file(), run.stdout[-2000:]


def test_empty_patches_2d_silo_and_zero_gradient(tmp_path: Path) -> None:
    from foamlib import FoamFieldFile

    case = _copy_case(SILO, tmp_path / "silo", ("2",))
    mesh = OpenFOAMMesh(case)
    f = demcg.coarse_grain(demcg.read(case, "latest"), mesh, Heaviside())
    paths = write_openfoam(f, names=["rho", "u", "sigma_k"], boundary="zeroGradient", suffix="_dem")
    assert [p.name for p in paths] == ["rho_dem", "U_dem", "sigma_k_dem"]
    bf = FoamFieldFile(case / "2" / "U_dem").boundary_field
    kinds = {b["name"]: b["type"] for b in mesh.boundary}
    for name, kind in kinds.items():
        assert bf[name]["type"] == ("empty" if kind == "empty" else "zeroGradient")
    # mass conservation of the binning survives the round trip: sum rho V = total particle mass
    rho = np.asarray(FoamFieldFile(case / "2" / "rho_dem").internal_field)
    snap = demcg.read(case, "latest")
    assert np.isclose((rho * mesh.cell_volume()).sum(), snap.particles.mass.sum(), rtol=1e-12)


def test_writer_refusals(chute: tuple[Path, Any, Any], tmp_path: Path) -> None:
    case, mesh, f = chute
    with pytest.raises(ParameterError, match="overwrite"):
        write_openfoam(f, names=["u"], suffix="")
    with pytest.raises(ParameterError, match="finite"):
        write_foam_field(tmp_path / "x", np.full(mesh.n_cells, np.nan), mesh)
    with pytest.raises(ParameterError, match="values for a mesh"):
        write_foam_field(tmp_path / "x", np.zeros(3), mesh)
    assert not list(tmp_path.iterdir())  # nothing half-written
    with pytest.raises(ParameterError, match="unknown"):
        write_openfoam(f, names=["nope"])
    grid_f = demcg.coarse_grain(demcg.read(case, "latest"),
                                demcg.meshes.uniform.UniformGrid([0, 0, 0], [0.05, 0.25, 0.015], (2, 2, 2)), Heaviside())
    with pytest.raises(ParameterError, match="OpenFOAMMesh"):
        write_openfoam(grid_f, case)
    assert foam_name("u") == "U.cg" and foam_name("rho", "") == "rho"
    assert time_directory(case, 5.0).name == "5"
    assert time_directory(case, "5.25").name == "5.25"


def test_cli_write_openfoam(tmp_path: Path) -> None:
    from foamlib import FoamFieldFile

    case = _copy_case(DEMO, tmp_path / "chute", ("4.75", "5"))
    code = main(["write-openfoam", str(case), "--times", "all", "--time-average", "--rheology", "--se",
                 "--width", "0.5d", "--cutoff", "5", "--fields", "rho,u,p", "-q"])
    assert code == 0
    for name in ("rho.cg", "U.cg", "p.cg", "gamma_dot.cg", "I.cg", "mu.cg", "rho_se.cg", "U_se.cg"):
        assert (case / "5" / name).is_file()
    f = demcg.coarse_grain(demcg.read_series(case, "all"), OpenFOAMMesh(case), Gaussian(0.0025, cutoff=5.0))
    np.testing.assert_allclose(np.asarray(FoamFieldFile(case / "5" / "rho.cg").internal_field), f["rho"],
                               rtol=1e-13)  # same average, summation order may differ
    np.testing.assert_allclose(np.asarray(FoamFieldFile(case / "5" / "U_se.cg").internal_field), f.se["u"],
                               rtol=1e-12, atol=1e-15)
    assert not (case / "4.75" / "rho.cg").exists()
    code = main(["write-openfoam", str(case), "--times", "4.75", "--kernel", "heaviside", "--fields", "rho", "-q"])
    assert code == 0
    rho = np.asarray(FoamFieldFile(case / "4.75" / "rho.cg").internal_field)
    snap = demcg.read(case, "4.75")
    assert np.isclose((rho * OpenFOAMMesh(case).cell_volume()).sum(), snap.particles.mass.sum(), rtol=1e-12)
    assert main(["write-openfoam", str(case), "--time-dir", "5", "-q"]) == 2


FORMATS = ROOT / "tests" / "fixtures" / "openfoam" / "formats"


@pytest.mark.parametrize("variant,binary,compress", [("binary", True, False), ("ascii-gz", False, True),
                                                     ("binary", True, True)])
def test_writes_in_the_case_format(variant: str, binary: bool, compress: bool, tmp_path: Path) -> None:
    """The case's writeFormat / writeCompression (real OpenFOAM cases of the formats fixture); read back by
    foamlib bit for bit; a stale twin (NAME beside NAME.gz) is removed as OpenFOAM does."""
    import gzip
    import re

    from foamlib import FoamFieldFile

    from demcg.errors import OutputError
    from demcg.writers.openfoam import FoamFormat, case_format

    case = shutil.copytree(FORMATS / variant, tmp_path / "c")
    cd = case / "system" / "controlDict"
    cd.write_text(re.sub(r"^writeCompression\s+\w+;", f"writeCompression {'on' if compress else 'off'};",
                         cd.read_text(), flags=re.M))
    fmt = case_format(case)
    assert (fmt.binary, fmt.compress, fmt.arch) == (binary, compress, "LSB;label=32;scalar=64")
    mesh = OpenFOAMMesh(case)
    f = demcg.coarse_grain(demcg.read(case, time=0.06), mesh, Heaviside())
    # a twin demcg did not write is left alone: refused before anything is written
    stale = case / "0.06" / ("U.cg" if compress else "U.cg.gz")
    stale.write_bytes(b"someone else's file")
    with pytest.raises(OutputError, match="exists and was not written by demcg"):
        write_openfoam(f, names=["rho", "u", "sigma"])
    assert not (case / "0.06" / "rho.cg").exists() and not (case / "0.06" / "rho.cg.gz").exists()
    # demcg's own earlier output in the other compression is replaced
    stale.unlink()
    write_foam_field(stale, f["u"], mesh, fmt=FoamFormat(binary, not compress))
    assert stale.is_file()
    paths = write_openfoam(f, names=["rho", "u", "sigma"])
    assert [p.name for p in paths] == [n + (".gz" if compress else "") for n in ("rho.cg", "U.cg", "sigma.cg")]
    assert not stale.exists()
    for p in paths:
        raw = gzip.decompress(p.read_bytes()) if compress else p.read_bytes()
        assert re.search(rb"^\s*format\s+" + (b"binary" if binary else b"ascii") + rb";", raw, re.M)
        assert (b'arch        "LSB;label=32;scalar=64";' in raw) == binary
    np.testing.assert_array_equal(np.asarray(FoamFieldFile(paths[0]).internal_field), f["rho"])
    np.testing.assert_array_equal(np.asarray(FoamFieldFile(paths[1]).internal_field), f["u"])
    # the 9-face 'top' patch of a scalar field is a list of 9 scalars, not a uniform tensor (foamlib would
    # write a (9,) array as 'uniform (...)', which OpenFOAM rejects)
    bf = FoamFieldFile(paths[0]).boundary_field
    top = next(b for b in mesh.boundary if b["name"] == "top")
    assert top["nFaces"] == 9
    np.testing.assert_array_equal(np.asarray(bf["top"]["value"]), f["rho"][mesh.owner[top["startFace"]:][:9]])
    raw = gzip.decompress(paths[0].read_bytes()) if compress else paths[0].read_bytes()
    assert b"nonuniform List<scalar> \n9\n(" in raw


def test_case_format_refusals(tmp_path: Path) -> None:
    import re

    from demcg.errors import InputError
    from demcg.writers.openfoam import case_format

    case = shutil.copytree(FORMATS / "binary", tmp_path / "c")
    cd = case / "system" / "controlDict"
    text = cd.read_text()
    cd.write_text(re.sub(r"^writeFormat\s+\w+;", "writeFormat binry;", text, flags=re.M))
    with pytest.raises(InputError, match="writeFormat 'binry' is not ascii or binary"):
        case_format(case)
    cd.write_text(re.sub(r"^writeCompression\s+\w+;", "writeCompression maybe;", text, flags=re.M))
    with pytest.raises(InputError, match="writeCompression 'maybe' is not on or off"):
        case_format(case)
    cd.write_text(text)
    pts = case / "constant" / "polyMesh" / "points"
    pts.write_bytes(pts.read_bytes().replace(b'"LSB;label=32;scalar=64"', b'"MSB;label=32;scalar=64"'))
    with pytest.raises(ParameterError, match="arch is MSB;label=32;scalar=64.*set writeFormat ascii"):
        case_format(case)
