"""The status line the CLI shows while numba compiles (demcg.engine.jit): on a terminal only, only when numba
really compiles (empty cache), not when it loads from a warm cache, and never in a pipe."""

from __future__ import annotations

import os
import pty
import select
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from demcg.engine.jit import STATUS_TEXT
from demcg.readers.openfoam import demo_case

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="needs a pseudo-terminal")

JIT = Path(__file__).resolve().parents[2] / "src" / "demcg" / "engine" / "jit.py"


def _run_on_pty(args: list[str], env: dict[str, str]) -> tuple[int, str]:
    """Run ``args`` with stderr on a pseudo-terminal; (exit code, what it wrote to stderr)."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=slave, env=env,
                            close_fds=True)
    os.close(slave)
    buf = b""
    while True:
        ready, _, _ = select.select([master], [], [], 0.2)
        if ready:
            try:
                data = os.read(master, 65536)
            except OSError:  # the child closed the terminal
                break
            if not data:
                break
            buf += data
        elif proc.poll() is not None:
            break
    os.close(master)
    return proc.wait(timeout=300), buf.decode("utf-8", "replace")


def _profile_cmd(out: Path, quiet: bool = True) -> list[str]:
    """A 1-D profile of the demo case: its deposit loops are compiled on an empty cache (reading the demo
    compiles nothing since readers/openfoam/walks.py interprets small files)."""
    return [sys.executable, "-m", "demcg", "profile", str(demo_case()), "-o", str(out), "--axis", "y", "-n", "10",
            "-w", "1d", "--overwrite", *(["-q"] if quiet else [])]


#: the cache entry of one small loop the profile calls from Python (uniform/schedule.py's image expansion):
#: removed from a warm cache, it alone is compiled again (~2 s instead of the whole profile's ~10 s)
SMALL_LOOP = "schedule._expand-*"


@pytest.fixture(scope="module")
def first_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, str, Path]:
    """The profile on a pseudo-terminal with an empty numba cache: (exit code, its stderr, the cache it filled)."""
    tmp = tmp_path_factory.mktemp("jit")
    cache = tmp / "numba-cache"
    rc, err = _run_on_pty(_profile_cmd(tmp / "p.csv"), dict(os.environ, NUMBA_CACHE_DIR=str(cache)))
    return rc, err, cache


def test_cli_status_line_on_a_terminal_only_when_compiling(first_run: tuple[int, str, Path], tmp_path: Path) -> None:
    rc, err, cache = first_run  # empty cache: compiled
    assert rc == 0
    assert STATUS_TEXT in err
    warm = tmp_path / "numba-cache"
    shutil.copytree(cache, warm)
    rc, err = _run_on_pty(_profile_cmd(tmp_path / "p.csv"), dict(os.environ, NUMBA_CACHE_DIR=str(warm)))
    assert rc == 0  # warm cache: loaded, not compiled
    assert STATUS_TEXT not in err


def test_cli_no_status_line_in_a_pipe(first_run: tuple[int, str, Path], tmp_path: Path) -> None:
    """Compiling with stderr in a pipe (not a terminal): no status line. The run compiles one small loop: its
    entry is removed from the warm cache of the first run, and numba writes it back (so it compiled)."""
    cache = tmp_path / "numba-cache"
    shutil.copytree(first_run[2], cache)
    entries = list(cache.rglob(SMALL_LOOP))
    assert entries, f"no {SMALL_LOOP} in the profile's numba cache: pick another loop it calls from Python"
    for f in entries:
        f.unlink()
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    res = subprocess.run(_profile_cmd(tmp_path / "p.csv", quiet=False), env=env, capture_output=True, text=True,
                         timeout=600)  # without -q
    assert res.returncode == 0
    assert list(cache.rglob(SMALL_LOOP)), "the run did not compile the loop removed from its cache"
    assert STATUS_TEXT not in res.stderr and STATUS_TEXT not in res.stdout


def test_listener_registered_when_numba_is_imported_after_the_block_starts(tmp_path: Path) -> None:
    # jit.py loaded on its own (no demcg package, no numba yet): the import hook registers the listener when
    # numba is imported inside the block; a forced terminal writes the status into a buffer
    code = f"""
import importlib.util, io, sys
spec = importlib.util.spec_from_file_location("jit_alone", {str(JIT)!r})
jit = importlib.util.module_from_spec(spec)
spec.loader.exec_module(jit)
assert "numba" not in sys.modules
buf = io.StringIO()
with jit.compile_status(stream=buf, force_terminal=True):
    import numba
    assert numba.njit(lambda x: x + 1)(1) == 2
assert jit.STATUS_TEXT in buf.getvalue(), buf.getvalue()
second = io.StringIO()
with jit.compile_status(stream=second, force_terminal=True):
    f = numba.njit(lambda x: x + 2)
    f.compile("int64(int64)")
    assert f(1) == 3
assert jit.STATUS_TEXT in second.getvalue()  # a second block, numba already imported
idle = io.StringIO()
with jit.compile_status(stream=idle, force_terminal=True):
    assert f(2) == 4  # already compiled: no event
assert idle.getvalue() == "", idle.getvalue()
print("ok")
"""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok"
