"""OpenFOAM's own hopper tutorial (``lagrangian/icoUncoupledKinematicParcelFoam/hopper/hopperInitialState``,
Debian's openfoam-examples, v1912), shortened for CI and run the way its ``Allrun`` does.

What is kept of the tutorial: the mesh (blockMesh), the cloud and its models (pairSpringSliderDashpot,
wallLocalSpringSliderDashpot with the ``walls`` and ``frontAndBack`` patches' own coefficients, sphereDrag,
gravity), the time step, the decomposition (decomposePar, 4 processors, simple (4 1 1)) and the run
(``mpirun -np 4 icoUncoupledKinematicParcelFoam -parallel``, then ``reconstructPar`` and ``reconstructPar
-lagrangianFields`` with the collision-record fields).

What is changed, and why (documented in :func:`prepare`):

* only the ``rows`` lowest rows of the tutorial's 47 x 71 lattice of injected parcels are kept (the
  parcels nearest the inclined walls: they make the first wall and pair contacts, at the same time as in
  the full run, and they span all four processors);
* ``endTime`` is 0.04 s instead of 0.25 s (the first contacts appear near t = 0.03 s, the first with the
  ``walls`` patch by 0.04 s) and the case writes every 0.01 s;
* ``writePrecision`` is 15 (the tutorial's 6 leaves the recovered forces wrong by tens of percent: the
  point of the test is that they are exact when written with enough digits).
"""

from __future__ import annotations

import gzip
import os
import re
import shutil
import subprocess
from pathlib import Path

TUTORIAL = Path("/usr/share/doc/openfoam-examples/examples/lagrangian/icoUncoupledKinematicParcelFoam/hopper"
                "/hopperInitialState")
SOLVER = "icoUncoupledKinematicParcelFoam"
WM_PROJECT_DIR = "/usr/share/openfoam"
COLLISION_FIELDS = ("collisionRecordsPairAccessed", "collisionRecordsPairData", "collisionRecordsPairOrigIdOfOther",
                    "collisionRecordsPairOrigProcOfOther", "collisionRecordsWallAccessed", "collisionRecordsWallData",
                    "collisionRecordsWallPRel")
PROGRAMS = ("blockMesh", "decomposePar", SOLVER, "reconstructPar", "mpirun")


def _set(text: str, key: str, value: str) -> str:
    new, n = re.subn(rf"^(\s*{key}\s+)[^;]*;", rf"\g<1>{value};", text, count=1, flags=re.M)
    if n != 1:
        raise ValueError(f"controlDict has no {key} entry")
    return new


def prepare(dst: Path, rows: int = 6, end_time: float = 0.04, write_interval: float = 0.01,
            precision: int = 15) -> int:
    """Copy the tutorial to ``dst`` keeping the ``rows`` lowest rows of its injected parcels, ending at
    ``end_time`` [s], writing every ``write_interval`` [s] with ``writePrecision precision``. Returns the
    parcel count."""
    shutil.copytree(TUTORIAL, dst)
    gz = dst / "constant" / "kinematicCloudPositions.gz"
    text = gzip.decompress(gz.read_bytes()).decode()
    gz.unlink()
    head, body = text.split("\n(\n", 1)
    body, tail = body.split("\n)\n", 1)
    pts = [ln for ln in body.splitlines() if ln.strip()]
    ys = sorted({float(ln.strip("()").split()[1]) for ln in pts})
    keep = [ln for ln in pts if float(ln.strip("()").split()[1]) <= ys[rows - 1]]
    (dst / "constant" / "kinematicCloudPositions").write_text(head + "\n(\n" + "\n".join(keep) + "\n)\n" + tail)
    cd = dst / "system" / "controlDict"
    txt = cd.read_text()
    for key, val in (("endTime", f"{end_time:g}"), ("writeInterval", f"{write_interval:g}"),
                     ("writePrecision", str(precision))):
        txt = _set(txt, key, val)
    cd.write_text(txt)
    return len(keep)


def run(case: Path, *args: str, np_: int = 0, timeout: float = 900.0) -> float:
    """Run one OpenFOAM program in ``case`` (log in ``log.<program>``; with ``np_`` under ``mpirun -np``);
    returns its wall time [s]. Raises RuntimeError with the log's tail when it fails."""
    import time

    env = dict(os.environ, WM_PROJECT_DIR=os.environ.get("WM_PROJECT_DIR", WM_PROJECT_DIR),
               OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    app = args[0]
    cmd = list(args)
    if np_:
        # more ranks than cores is the usual case here: oversubscribe, and let idle ranks yield the core
        # instead of spinning (Open MPI's busy polling otherwise makes 4 ranks on 2 cores ~20x slower)
        cmd = ["mpirun", "-np", str(np_), "--oversubscribe", "--mca", "mpi_yield_when_idle", "1", *cmd, "-parallel"]
    log = case / f"log.{app}"
    t0 = time.perf_counter()
    with open(log, "a") as fh:
        proc = subprocess.run(cmd, cwd=case, env=env, stdout=fh, stderr=subprocess.STDOUT, timeout=timeout,
                              stdin=subprocess.DEVNULL)
    if proc.returncode != 0:
        tail = log.read_text(errors="replace").strip().splitlines()[-15:]
        raise RuntimeError(f"{' '.join(cmd)} failed with exit code {proc.returncode}:\n" + "\n".join(tail))
    return time.perf_counter() - t0


def allrun(case: Path) -> dict[str, float]:
    """The tutorial's Allrun on ``case``: blockMesh, decomposePar, the solver on 4 ranks; the wall time of each."""
    return {"blockMesh": run(case, "blockMesh"), "decomposePar": run(case, "decomposePar"),
            SOLVER: run(case, SOLVER, np_=4)}


def reconstruct(case: Path) -> float:
    """Allrun's two reconstructPar calls (all fields, then the collision records), for every written time;
    their wall time [s]."""
    return (run(case, "reconstructPar")
            + run(case, "reconstructPar", "-lagrangianFields", "(" + " ".join(COLLISION_FIELDS) + ")"))
