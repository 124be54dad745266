"""``fracsync run NAME``: a shipped experiment by its name (what a newcomer types first)."""

from __future__ import annotations

import json
from pathlib import Path

from fracsync.cli import main


def test_run_takes_a_shipped_experiments_name(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["run", "example1", "--out", "out", "--no-figures"]) == 0
    config = (tmp_path / "out" / "config.toml").read_text(encoding="utf-8")
    assert config.startswith("# Resolved from example1 (shipped)")
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text(encoding="utf-8"))
    assert metrics["mse_e1"] < 0.01  # the paper's Table 1 is 0.0031
    assert "wrote out" in capsys.readouterr().out


def test_a_file_of_that_name_wins_and_an_unknown_name_says_what_exists(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    monkeypatch.chdir(tmp_path)
    Path("example1").write_text('experiment = "example1"\n[run]\nt_final = 0.01\n')
    assert main(["run", "example1", "--out", "short", "--no-figures"]) == 0
    assert "# Resolved from example1\n" in (tmp_path / "short" / "config.toml").read_text()
    assert main(["run", "exmaple1", "--out", "x"]) == 2
    err = capsys.readouterr().err
    assert (
        "exmaple1: file not found (nor a shipped experiment: example1, example2, example3)" in err
    )
    assert not (tmp_path / "x").exists()
