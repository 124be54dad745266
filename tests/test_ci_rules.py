"""The suite-wide rule of ``tests/conftest.py``: in CI a skipped test fails the run."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run_pytest(tmp_path: Path, ci: str) -> subprocess.CompletedProcess[str]:
    (tmp_path / "conftest.py").write_text((ROOT / "tests" / "conftest.py").read_text())
    (tmp_path / "test_one.py").write_text(
        "import pytest\n\n"
        "def test_runs():\n    assert True\n\n"
        "def test_needs_a_module():\n    pytest.importorskip('a_module_that_is_not_installed')\n"
    )
    env = {"PATH": "/usr/bin:/bin", "CI": ci}
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(tmp_path)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        check=False,
    )


def test_a_skip_fails_the_run_in_ci(tmp_path: Path) -> None:
    res = _run_pytest(tmp_path, "true")
    assert res.returncode == 1, res.stdout
    assert "skipped tests fail the run in CI" in res.stdout
    assert "a_module_that_is_not_installed" in res.stdout


def test_a_skip_is_a_skip_outside_ci(tmp_path: Path) -> None:
    res = _run_pytest(tmp_path, "")
    assert res.returncode == 0, res.stdout
    assert "1 skipped" in res.stdout
