"""The README's two set-up commands exist and CI runs the test one verbatim."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```bash\n(.*?)```", text, re.S)
    assert block is not None, "README must open with a bash block of set-up commands"
    return [line.strip() for line in block.group(1).splitlines() if line.strip()]


def test_readme_has_exactly_two_setup_commands() -> None:
    cmds = _readme_commands()
    assert len(cmds) == 2
    assert "fracsync reproduce" in cmds[0]
    assert "pytest" in cmds[1]


def test_ci_runs_both_readme_commands_in_its_own_venv() -> None:
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    main_job, tests = _readme_commands()
    assert main_job in ci and tests in ci
    venv = ci.index("python3 -m venv .ci-venv")
    activate = ci.index(". .ci-venv/bin/activate")
    assert venv < activate < ci.index(main_job) < ci.index(tests)
    assert any(line.startswith("export") and "CI=true" in line for line in ci[:activate])
