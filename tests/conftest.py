"""Suite-wide rules.

In CI (``CI`` set to a true value, as ``.ci/run`` does) a skipped test fails the run: every
cross-check dependency is declared in the ``test`` extra, so a skip there means an install
step is missing (a dependency used but not declared), which a green run must not hide.
"""

from __future__ import annotations

import os
from typing import Any

import pytest


def _in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


_SKIPPED: list[str] = []


def pytest_runtest_logreport(report: Any) -> None:
    if report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        _SKIPPED.append(f"{report.nodeid}: {reason}")


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if _in_ci() and _SKIPPED and exitstatus == 0:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(terminalreporter: Any) -> None:
    if _in_ci() and _SKIPPED:
        terminalreporter.section("skipped tests fail the run in CI", sep="=", red=True)
        for line in _SKIPPED:
            terminalreporter.line(line, red=True)
