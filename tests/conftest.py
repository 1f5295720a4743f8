"""Suite-wide settings.

``DEMCG_NO_SKIP=1`` (set by ``.ci/run``) turns every skipped test into a failure: in CI the system programs
and the shared data are installed on purpose, so a test that would skip for want of them has found a broken
install, not an optional extra.
"""

from __future__ import annotations

import os
import resource
from pathlib import Path
from typing import Any

import pytest


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]):  # type: ignore[no-untyped-def]
    outcome = yield
    report = outcome.get_result()
    _stamp_cpu(report)
    if os.environ.get("DEMCG_NO_SKIP") != "1":
        return
    if report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        report.outcome = "failed"
        report.longrepr = f"skipped in CI (DEMCG_NO_SKIP=1), which counts as a failure: {reason}"


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector: pytest.Collector):  # type: ignore[no-untyped-def]
    outcome = yield
    if os.environ.get("DEMCG_NO_SKIP") != "1":
        return
    report = outcome.get_result()
    if report.skipped:
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        report.outcome = "failed"
        report.longrepr = f"module skipped in CI (DEMCG_NO_SKIP=1), which counts as a failure: {reason}"


# --------------------------------------------------------------------------- end-to-end runs and the time table
#: test files that run a real solver (OpenFOAM, LAMMPS, LIGGGHTS) end to end get the ``e2e`` marker
E2E_FILES = "test_e2e_*.py"
#: the files that took longest in the measured run (tests/README.md: CPU s per file, cold numba cache),
#: longest first: handed out first
LONGEST_FILES = ("test_e2e_openfoam_hopper.py", "test_e2e_openfoam.py", "test_engine_grid.py", "test_lint.py",
                 "test_docs.py", "test_jit_status.py", "test_parallel.py", "test_robustness.py",
                 "test_interrupt.py", "test_openfoam_forces.py", "test_cli_fields.py")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark the solver runs ``e2e``; put the longest files first (LONGEST_FILES, then the files holding
    ``e2e`` or ``slow`` tests, then the rest in their usual order).

    The suite runs under pytest-xdist with ``--dist loadfile`` (pyproject.toml): a file's tests stay on one
    worker (its module fixtures, e.g. a solver run or the docs build, are made once) and the files are
    handed out in this order as workers free up, so the longest ones start first instead of finishing
    last on one worker while the other idles. The order inside a file is kept.
    """
    for item in items:
        if item.path.match(E2E_FILES):
            item.add_marker(pytest.mark.e2e)
    longest = {name: i for i, name in enumerate(LONGEST_FILES)}
    rank: dict[Path, tuple[int, int]] = {}
    for item in items:
        r = (0, longest[item.path.name]) if item.path.name in longest else (
            (1, 0) if item.get_closest_marker("e2e") or item.get_closest_marker("slow") else (2, 0))
        rank[item.path] = min(rank.get(item.path, (2, 0)), r)
    first_seen = {p: i for i, p in enumerate(dict.fromkeys(item.path for item in items))}
    items.sort(key=lambda item: (rank[item.path], first_seen[item.path]))


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """``-n auto``: one worker per core this process may use, at most 4 (beyond that the longest file,
    the hopper tutorial run, sets the wall time and more workers only add numba compilations)."""
    return max(1, min(len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1, 4))


def _cpu_seconds() -> float:
    """CPU seconds (user + system) of this process and of its finished children (solvers, CLI runs)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


_cpu_mark: list[float] = [0.0]


def pytest_runtest_logstart(nodeid: str, location: tuple[str, int | None, str]) -> None:
    _cpu_mark[0] = _cpu_seconds()


def _stamp_cpu(report: pytest.TestReport) -> None:
    """Each phase's report carries ``cpu_s``: the CPU seconds spent since the previous phase (xdist
    sends it from the worker with the report)."""
    now = _cpu_seconds()
    report.cpu_s = now - _cpu_mark[0]  # type: ignore[attr-defined]
    _cpu_mark[0] = now


def _group(report: pytest.TestReport) -> str:
    if "e2e" in report.keywords:
        return "e2e (real solvers)"
    return report.nodeid.split("/")[1] if report.nodeid.count("/") >= 2 else "other"


_table: dict[str, list[float]] = {}


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    row = _table.setdefault(_group(report), [0.0, 0.0, 0.0])
    row[0] += report.duration
    row[1] += getattr(report, "cpu_s", 0.0)
    if report.when == "call":
        row[2] += 1


def pytest_terminal_summary(terminalreporter: Any, exitstatus: int, config: pytest.Config) -> None:
    """The time per group of tests: the end-to-end solver runs apart from the rest (tests/README.md)."""
    if not _table or hasattr(config, "workerinput"):
        return
    tr = terminalreporter
    tr.section("time per group (wall = sum of the tests' durations; CPU = the workers' and their children's)")
    tr.write_line(f"{'group':<22} {'tests':>6} {'wall s':>9} {'CPU s':>9}")
    for name, (wall, cpu, n) in sorted(_table.items()):
        tr.write_line(f"{name:<22} {int(n):>6} {wall:>9.1f} {cpu:>9.1f}")
    rest = [v for k, v in _table.items() if not k.startswith("e2e")]
    tr.write_line(f"{'all but e2e':<22} {int(sum(v[2] for v in rest)):>6} {sum(v[0] for v in rest):>9.1f} "
                  f"{sum(v[1] for v in rest):>9.1f}")
