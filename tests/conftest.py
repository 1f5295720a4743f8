"""Suite-wide settings.

``DEMCG_NO_SKIP=1`` (set by ``.ci/run``) turns every skipped test into a failure: in CI the system programs
and the shared data are installed on purpose, so a test that would skip for want of them has found a broken
install, not an optional extra.
"""

from __future__ import annotations

import os

import pytest


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]):  # type: ignore[no-untyped-def]
    outcome = yield
    if os.environ.get("DEMCG_NO_SKIP") != "1":
        return
    report = outcome.get_result()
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
