"""The code stays ruff- and mypy-clean (both are in the test extra)."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("tool", [["ruff", "check", "."], ["mypy"]], ids=["ruff", "mypy"])
def test_clean(tool):
    if shutil.which(tool[0]) is None and subprocess.run([sys.executable, "-m", tool[0], "--version"],
                                                        capture_output=True).returncode != 0:
        pytest.skip(f"{tool[0]} is not installed")
    r = subprocess.run([sys.executable, "-m", *tool], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
