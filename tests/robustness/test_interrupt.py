"""Outputs are atomic and a series run can be interrupted (and resumed).

A real CLI run (``python -m demcg fields ... --times all`` and ``demcg profile``) on the bundled demo case
is killed by SIGINT or SIGKILL as soon as its first output file appears; the output folder must then hold
only complete files (every visible VTK / CSV file reads back with all its arrays; no temporary file sits
under a final name; a SIGINT run removes its temporary files). ``demcg fields --resume`` then completes
the series, skipping the per-time files already written, and the result equals an uninterrupted run.

The series used here is the bundled demo case (real OpenFOAM output, 4 times) plus copies of its last time
under later time names (synthetic relabelling, to make the run long enough to interrupt).
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import struct
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from demcg.readers.openfoam import demo_case

EXTRA_TIMES = ("5.25", "5.5", "5.75", "6")
GRID = ["--grid", "24x24x1", "--average", "z", "--width", "1d", "--kernel", "gaussian"]


@pytest.fixture(scope="module")
def long_case(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The demo case with its last time copied under later names (uniform/time relabelled)."""
    root = tmp_path_factory.mktemp("interrupt") / "chute"
    shutil.copytree(demo_case(), root)
    for name in EXTRA_TIMES:
        dst = root / name
        shutil.copytree(root / "5", dst)
        f = dst / "uniform" / "time"
        t = f.read_text()
        t = re.sub(r"^value\s+[^;]+;", f"value           {name};", t, flags=re.M)
        t = re.sub(r'^name\s+"[^"]*";', f'name            "{name}";', t, flags=re.M)
        f.write_text(t)
    # the relabelled steps are not in the solver log: give them the log's nSub of t = 5 (no fit, no warning)
    log = root / "log.icoUncoupledKinematicParcelFoam"
    text = log.read_text()
    m = re.search(r"^Time = 5\n.*?(?=^Time = |\Z)", text, flags=re.M | re.S)
    assert m is not None
    log.write_text(text + "".join(m.group(0).replace("Time = 5\n", f"Time = {n}\n", 1) for n in EXTRA_TIMES))
    return root


def _cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "demcg", *args]


def _visible(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if not p.name.startswith(".")) if folder.is_dir() else []


def _wait_then_kill(proc: subprocess.Popen[str], ready: Callable[[], bool], sig: int, timeout: float = 180.0) -> None:
    t0 = time.time()
    while proc.poll() is None and time.time() - t0 < timeout:
        if ready():
            proc.send_signal(sig)
            return
        time.sleep(0.005)
    raise AssertionError(f"the run ended (rc {proc.returncode}) before its first output appeared")


def _check_vtk_complete(path: Path) -> None:
    import pyvista as pv

    with pv.VtkErrorCatcher(raise_errors=True, send_to_logging=False):
        ds = pv.read(str(path))
    assert ds.n_cells > 0 or ds.n_points > 0
    for name in ("rho", "phi", "u", "sigma", "p"):
        assert name in ds.cell_data or name in ds.point_data, f"{path.name} lacks {name}"
    rho = np.asarray(ds.cell_data["rho"] if "rho" in ds.cell_data else ds.point_data["rho"])
    assert np.all(np.isfinite(rho)) and rho.max() > 0


def _check_folder(out: Path, killed: bool) -> list[Path]:
    """Every visible file is complete; temporary files only after SIGKILL, and never under a final name."""
    files = _visible(out)
    for p in files:
        assert ".tmp" not in p.name, f"temporary file under a visible name: {p.name}"
        if p.suffix in (".vti", ".vtu", ".vts", ".vtk"):
            _check_vtk_complete(p)
        elif p.suffix == ".pvd":
            root = ET.parse(p).getroot()
            for ds in root.iter("DataSet"):
                assert (out / ds.get("file", "")).is_file()
        elif p.suffix == ".csv":
            _check_csv_complete(p)
    hidden = [p for p in out.iterdir() if p.name.startswith(".")] if out.is_dir() else []
    if not killed:
        assert hidden == [], f"SIGINT left temporary files: {hidden}"
    for p in hidden:
        assert ".tmp" in p.name
    return [p for p in files if p.name.startswith("fields_")]


def _check_csv_complete(p: Path) -> None:
    from demcg.writers.csv import read_csv

    cols, _meta = read_csv(p)
    assert "rho" in cols and len(cols["rho"]) > 0
    n = {len(v) for v in cols.values()}
    assert len(n) == 1  # every column complete


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses Linux inotify")
def test_fields_series_interrupted_leaves_only_complete_files(long_case: Path, tmp_path: Path) -> None:
    """Interrupted while the temporary file of the second time is being written (its creation is the cue).

    The same run killed by SIGKILL is the first step of :func:`test_resume_completes_an_interrupted_series`
    (exit status, only complete files, temporary files hidden), which then resumes it.
    """
    out = tmp_path / "out"
    out.mkdir()
    watch = _Watch([out], _Watch.IN_CREATE)

    def second_write_started() -> bool:
        return len([n for n in watch.events() if n.startswith(".fields_") and ".tmp" in n]) >= 2

    try:
        proc = subprocess.Popen(_cmd("fields", str(long_case), "-o", str(out), *GRID, "--times", "all", "-q"),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _wait_then_kill(proc, second_write_started, signal.SIGINT)
    finally:
        watch.close()
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "error: interrupted", err
    written = _check_folder(out, killed=False)
    assert 1 <= len(written) < 4 + len(EXTRA_TIMES), [p.name for p in written]  # really interrupted midway


class _Watch:
    """Linux inotify (ctypes): the names of files opened (``IN_OPEN``) or created (``IN_CREATE``) in the
    watched directories since the last call.

    Lets a test interrupt a run at a precise point (while it reads its input, or while it writes an
    output) without sleeps; the kernel queues the events, so fast opens are not missed.
    """

    IN_OPEN = 0x20
    IN_CREATE = 0x100

    def __init__(self, dirs: list[Path], mask: int) -> None:
        import ctypes
        import ctypes.util

        self.libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        self.fd = self.libc.inotify_init1(os.O_NONBLOCK)
        if self.fd < 0:
            pytest.skip("inotify is not available")
        for d in dirs:
            if self.libc.inotify_add_watch(self.fd, str(d).encode(), mask) < 0:
                pytest.skip("inotify_add_watch failed")
        self.seen: list[str] = []

    def events(self) -> list[str]:
        try:
            buf = os.read(self.fd, 65536)
        except BlockingIOError:
            return self.seen
        k = 0
        while k + 16 <= len(buf):
            _wd, _mask, _cookie, n = struct.unpack_from("iIII", buf, k)
            self.seen.append(buf[k + 16 : k + 16 + n].rstrip(b"\0").decode())
            k += 16 + n
        return self.seen

    def close(self) -> None:
        os.close(self.fd)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses Linux inotify")
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_profile_interrupted_leaves_no_partial_csv(long_case: Path, tmp_path: Path, sig: int) -> None:
    out = tmp_path / "prof"
    out.mkdir()
    csv = out / "profile.csv"
    old = "# written_by: demcg 0.1.0 (an earlier run)\nold content\n"
    csv.write_text(old)  # an existing output of demcg's must survive an interrupted overwrite
    # interrupt while the series is being read: when the 3rd time's cloud files are opened
    watch = _Watch([long_case / "4.75" / "lagrangian" / "kinematicCloud"], _Watch.IN_OPEN)
    try:
        proc = subprocess.Popen(_cmd("profile", str(long_case), "-o", str(csv), "--axis", "y", "--bins", "40",
                                     "--width", "1d", "--times", "all", "-q"),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _wait_then_kill(proc, lambda: bool(watch.events()), sig)
    finally:
        watch.close()
    _, err = proc.communicate(timeout=120)
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
    else:
        assert proc.returncode == 130, err
        assert "Traceback" not in err and err.strip().splitlines()[-1] == "error: interrupted", err
    assert csv.read_text() == old
    assert [p.name for p in _visible(out)] == ["profile.csv"]
    if sig == signal.SIGINT:
        assert [p for p in out.iterdir() if p.name.startswith(".")] == []


def _arrays(path: Path) -> dict[str, np.ndarray]:
    import pyvista as pv

    ds = pv.read(str(path))
    return {k: np.asarray(ds.cell_data[k]) for k in ds.cell_data.keys()}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses Linux inotify")
def test_resume_completes_an_interrupted_series(long_case: Path, tmp_path: Path) -> None:
    """SIGKILL mid-write, then ``--resume``: the files already written are kept (not recomputed), the
    stale temporary file is removed, the rest is computed, and the result equals an uninterrupted run."""
    out = tmp_path / "out"
    out.mkdir()
    watch = _Watch([out], _Watch.IN_CREATE)
    try:
        proc = subprocess.Popen(_cmd("fields", str(long_case), "-o", str(out), *GRID, "--times", "all", "-q"),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _wait_then_kill(proc, lambda: len([n for n in watch.events() if ".tmp" in n]) >= 3, signal.SIGKILL)
    finally:
        watch.close()
    proc.communicate(timeout=120)
    assert proc.returncode == -signal.SIGKILL
    kept = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in _check_folder(out, killed=True)}
    assert 1 <= len(kept) < 4 + len(EXTRA_TIMES)

    r = subprocess.run(_cmd("fields", str(long_case), "-o", str(out), *GRID, "--times", "all", "--resume"),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("kept ") == len(kept), r.stdout  # the complete files were not recomputed
    files = _check_folder(out, killed=False)  # no temporary file left either
    assert len(files) == 4 + len(EXTRA_TIMES)
    for name, (mtime, data) in kept.items():
        assert (out / name).stat().st_mtime_ns == mtime and (out / name).read_bytes() == data
    pvd = ET.parse(out / "fields.pvd").getroot()
    assert len(list(pvd.iter("DataSet"))) == len(files)

    ref = tmp_path / "ref"  # the same run, uninterrupted
    r = subprocess.run(_cmd("fields", str(long_case), "-o", str(ref), *GRID, "--times", "all", "-q"),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert [p.name for p in _visible(ref)] == [p.name for p in _visible(out)]
    for p in files:
        a, b = _arrays(p), _arrays(ref / p.name)
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])

    # resuming with another grid must not mix grids in one series
    r = subprocess.run(_cmd("fields", str(long_case), "-o", str(out), "--grid", "10x10x1", "--average", "z",
                            "--width", "1d", "--times", "all", "--resume", "-q"),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "--resume" in r.stderr


def test_resume_matches_exact_time_labels_only(tmp_path: Path) -> None:
    """``fields_4`` (t = 4 s) must not be mistaken for ``fields_4.25.vti`` when resuming."""
    from demcg.cli.fields import existing_output
    from demcg.kernels import Gaussian

    (tmp_path / "fields_4.25.vti").write_text("not looked at")
    assert existing_output(tmp_path / "fields_4", 10, Gaussian(width=0.01), "line", "tension", 4.0) is None
    (tmp_path / "fields_4.vti").write_text("truncated garbage")  # unreadable: recomputed, not an error
    assert existing_output(tmp_path / "fields_4", 10, Gaussian(width=0.01), "line", "tension", 4.0) is None


class _SwallowsSigint:
    """A finaliser during which SIGINT arrives: Python prints "Exception ignored in ..." and carries on
    (what llvmlite's ObjectRef.__del__ did to a CI run of the profile test above)."""

    def __del__(self) -> None:
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(100000):  # the Python-level handler runs here, inside __del__
            pass


def _swallowed_sigint() -> None:
    old = sys.unraisablehook
    seen: list[type[BaseException] | None] = []
    sys.unraisablehook = lambda u: seen.append(u.exc_type)
    try:
        obj = _SwallowsSigint()
        del obj
    finally:
        sys.unraisablehook = old
    assert seen == [KeyboardInterrupt]  # the interrupt was raised and swallowed


def test_sigint_swallowed_by_a_finaliser_still_stops_atomic_writes(tmp_path: Path) -> None:
    from demcg import interrupt
    from demcg.writers.atomic import atomic_write_text

    target = tmp_path / "out.csv"
    old = "# written_by: demcg 0.1.0 (an earlier run)\nold content\n"
    target.write_text(old)
    with interrupt.handling_sigint():
        _swallowed_sigint()
        assert interrupt.pending()
        with pytest.raises(KeyboardInterrupt):
            atomic_write_text(target, "new content\n")
    assert target.read_text() == old
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]  # no temporary file left
    assert signal.getsignal(signal.SIGINT) is not interrupt._handler  # the previous handler is back
    assert not interrupt.pending()  # and the record is gone: library writes after the block go through
    atomic_write_text(target, "new content\n")
    assert target.read_text() == "new content\n"


def _run_command(fn: Callable[[], None]) -> int:
    """``demcg.cli.main`` on a sub-command registered for the test (removed afterwards)."""
    from demcg.cli import app, main

    app.command("test-only")(fn)
    try:
        return main(["test-only"])
    finally:
        app.registered_commands.pop()


def test_cli_exits_130_after_a_swallowed_sigint(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A command whose only Ctrl-C was swallowed by a finaliser still ends with exit code 130, writes
    nothing, and prints the one-line error."""
    from demcg.writers.atomic import atomic_write_text

    target = tmp_path / "out.csv"

    def swallow_then_write() -> None:
        _swallowed_sigint()
        atomic_write_text(target, "written\n")

    assert _run_command(swallow_then_write) == 130
    assert not target.exists()
    assert capsys.readouterr().err.strip().splitlines()[-1] == "error: interrupted"


def _raise_keyboard_interrupt() -> None:
    raise KeyboardInterrupt


@pytest.mark.parametrize("command", [_swallowed_sigint, _raise_keyboard_interrupt],
                         ids=["swallowed-after-the-last-write", "plain-keyboard-interrupt"])
def test_every_command_reports_a_ctrl_c(command: Callable[[], None], capsys: pytest.CaptureFixture[str]) -> None:
    """A Ctrl-C in any sub-command ends with the one-line error and 130: a KeyboardInterrupt (which typer
    turns into a silent return value of 130) and one that a finaliser swallowed after the last write."""
    assert _run_command(command) == 130
    assert capsys.readouterr().err.strip() == "error: interrupted"


def test_a_sigint_swallowed_by_a_finaliser_is_not_printed_but_other_errors_are() -> None:
    """A KeyboardInterrupt raised in a finaliser while a command runs leaves no "Exception ignored ...
    Traceback" on stderr (the record stops the command); any other exception still reaches the hook."""
    from demcg import interrupt

    class _Raises:
        def __del__(self) -> None:
            raise ValueError("boom")

    old = sys.unraisablehook
    seen: list[type[BaseException] | None] = []

    def record(u: Any) -> None:
        seen.append(u.exc_type)

    sys.unraisablehook = record
    try:
        with interrupt.handling_sigint():
            obj = _SwallowsSigint()
            del obj
            assert interrupt.pending()
            other = _Raises()
            del other
        assert sys.unraisablehook is record  # restored by the block
        obj = _SwallowsSigint()  # outside the block: reported as before
        del obj
    finally:
        sys.unraisablehook = old
    assert seen == [ValueError, KeyboardInterrupt]


def test_a_sigint_inside_numba_or_llvmlite_is_deferred_to_the_next_check() -> None:
    """SIGINT while a numba/llvmlite frame is on the stack is recorded, not raised there (raising inside
    LLVM's bookkeeping can crash the process later); check() raises it at the next safe point."""
    from demcg import interrupt

    src = "def busy(kill):\n    kill()\n    for _ in range(200000):\n        pass\n    return 'finished'\n"
    ns: dict[str, Any] = {"__name__": "numba.core.fake_compiler"}
    exec(compile(src, "<fake numba module>", "exec"), ns)
    with interrupt.handling_sigint():
        assert ns["busy"](lambda: os.kill(os.getpid(), signal.SIGINT)) == "finished"  # not interrupted there
        assert interrupt.pending()
        with pytest.raises(KeyboardInterrupt):
            interrupt.check()
    with interrupt.handling_sigint():  # elsewhere the interrupt is raised at once
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(200000):
                pass
