"""docs/own_plant.md runs as written: its files are written, its commands run in order.

The page's ```bash blocks (not marked ``<!-- notest -->``) are the three commands; each line
``fracsync ...`` is run through :func:`fracsync.cli.main` in a temporary folder holding the
page's ``<!-- file: NAME -->`` blocks and ``docs/examples/chen.py``, and must exit 0. The error
messages the page shows must be what ``fracsync tune`` prints.
"""

from __future__ import annotations

import re
import shlex
import shutil
from pathlib import Path

import pytest

from fracsync.cli import main

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "own_plant.md"
_MARK = re.compile(r"^<!--\s*(notest|output|file:\s*(\S+))\s*-->\s*$")


def _blocks() -> list[tuple[str, str, str | None]]:
    """``(lang, code, marker)`` of every fenced block of the page."""
    lines = PAGE.read_text().splitlines()
    out = []
    i = 0
    while i < len(lines):
        m = re.match(r"^```(\w+)\s*$", lines[i])
        if not m:
            i += 1
            continue
        mark = _MARK.match(lines[i - 1]) if i else None
        j = i + 1
        while lines[j].strip() != "```":
            j += 1
        marker = None if mark is None else (mark.group(2) or mark.group(1))
        out.append((m.group(1), "\n".join(lines[i + 1 : j]) + "\n", marker))
        i = j + 1
    return out


@pytest.fixture(scope="module")
def page_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    work = tmp_path_factory.mktemp("own_plant")
    shutil.copy(ROOT / "docs" / "examples" / "chen.py", work / "chen.py")
    for _lang, code, marker in _blocks():
        if marker not in (None, "notest", "output"):
            (work / marker).write_text(code)
    return work


def test_the_pages_commands_run_in_order(
    page_dir: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(page_dir)
    commands = [
        line.strip()
        for lang, code, marker in _blocks()
        if lang == "bash" and marker != "notest"
        for line in code.splitlines()
        if line.strip().startswith("fracsync ")
    ]
    assert [c.split()[1] for c in commands] == ["setup", "tune", "run"]
    for cmd in commands:
        assert main(shlex.split(cmd)[1:]) == 0, (cmd, capsys.readouterr().err)
    text = (page_dir / "my_plant_setup.toml").read_text()
    assert "# gamma: half of the best rate" in text
    tuned = (page_dir / "tuned" / "tuned.toml").read_text()
    assert "Held-out verdict (root_seed 2, 3 draws" in tuned
    assert (page_dir / "out" / "metrics.json").exists()


def test_the_error_messages_shown_are_what_tune_prints(
    page_dir: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(page_dir)
    space = (page_dir / "space.toml").read_text()
    bad = {
        "gama": space.replace('"controller.estimator.gamma"', '"controller.estimator.gama"'),
        "K": space.replace('"controller.estimator.gamma"', '"controller.feedback.K"'),
        "old": space.replace('"controller.estimator.gamma"', '"controller.gamma"'),
        "seed": space.replace("root_seed = 2", "root_seed = 101"),
    }
    printed = []
    for name, text in bad.items():
        path = page_dir / "space.toml"
        original = path.read_text()
        path.write_text(text)
        try:
            args = ["tune", "my_plant.toml", "--space", "space.toml", "--out", f"bad_{name}"]
            assert main(args) == 2
        finally:
            path.write_text(original)
        printed.append(capsys.readouterr().err.strip().removeprefix("fracsync tune: error: "))
    shown = next(
        code for lang, code, _ in _blocks() if lang == "text" and "space.toml: key" in code
    )
    assert shown.splitlines() == printed
