"""``fracsync run``: everything checked first, one run per folder, the settling time honoured."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from _holder import held_elsewhere
from fracsync.cli import main
from fracsync.experiments.store import LOCK_NAME

QUICK = "[run]\nt_final = 0.05\nsettle_time = 0.02\n"


def _write(tmp_path: Path, text: str, name: str = "my.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _run(cfg: Path, out: Path, *extra: str) -> int:
    return main(["run", str(cfg), "--out", str(out), "--no-figures", *extra])


@pytest.mark.reliability(
    tried="run with run.settle_time set",
    happens="result.json's metrics equal metrics.json's (settling time honoured); strict JSON",
)
def test_metrics_in_result_json_use_the_settling_time(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert _run(_write(tmp_path, QUICK), out) == 0
    from_metrics = json.loads((out / "metrics.json").read_text())
    from_result = json.loads((out / "result.json").read_text())["metrics"]
    assert from_result == from_metrics
    assert from_metrics["max_e1"] > 0  # computed over t >= 0.02 s of a 0.05 s run, not nan
    assert "NaN" not in (out / "result.json").read_text()  # strict JSON


@pytest.mark.reliability(
    tried="fracsync run with run.settle_time = nan, 100 (beyond t_final) or -1",
    happens="exit 2 naming the file, run.settle_time and the value; nothing written (it gave "
    "null metrics, or was silently taken as 0)",
)
@pytest.mark.parametrize("value", ["nan", "100.0", "-1.0"])
def test_a_settle_time_outside_the_run_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], value: str
) -> None:
    out = tmp_path / "out"
    cfg = _write(tmp_path, f"[run]\nt_final = 0.05\nsettle_time = {value}\n")
    assert _run(cfg, out) == 2
    err = capsys.readouterr().err
    assert "my.toml: key 'run.settle_time'" in err and f"got {float(value)!r}" in err, err
    assert not out.exists()


@pytest.mark.reliability(
    tried="fracsync run of a config with a negative run.dt",
    happens="exit 2 naming the file and run.dt; nothing written",
)
def test_a_bad_config_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    cfg = _write(tmp_path, "[run]\nt_final = 0.05\ndt = -1e-3\n")
    assert _run(cfg, out) == 2
    err = capsys.readouterr().err
    assert "my.toml: key 'run.dt'" in err  # the file and the key, not "controller"
    assert not out.exists()


@pytest.mark.reliability(
    tried="an invalid config run into a folder holding a previous run",
    happens="refused before any file is touched: the previous run's files stay",
)
def test_a_failed_rerun_leaves_the_previous_results(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert _run(_write(tmp_path, QUICK), out) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    bad = _write(tmp_path, "[controller]\ngama = 1.0\n", "bad.toml")
    assert _run(bad, out, "--force") == 2
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.reliability(
    tried="fracsync run into a folder holding a previous run",
    happens="refused unless --force, which replaces the files the manifest lists (never mixes)",
)
def test_a_non_empty_folder_needs_force(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    cfg = _write(tmp_path, QUICK)
    assert _run(cfg, out) == 0
    (out / "result.npz").write_bytes(b"stands for a previous run's result")
    assert _run(cfg, out) == 2
    assert "is not empty (" in capsys.readouterr().err
    assert _run(cfg, out, "--force") == 0
    assert (out / "result.npz").read_bytes()[:2] == b"PK"  # replaced, not mixed
    names = {p.name for p in out.iterdir()}
    assert {"config.toml", "result.npz", "result.json", "metrics.json"} <= names


@pytest.mark.reliability(
    tried="two fracsync runs into one --out at the same time",
    happens="the second is refused (the folder's lock), exit 2, naming the holder's pid",
)
def test_two_runs_into_one_folder_at_once_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    with held_elsewhere(out / LOCK_NAME) as holder:  # another fracsync process holds the folder
        assert _run(_write(tmp_path, QUICK), out) == 2
    assert f"is being written by fracsync sweep (pid {holder.pid} on" in capsys.readouterr().err
    assert list(out.iterdir()) == []  # nothing written; the holder removed its lock file


@pytest.mark.reliability(
    tried="fracsync run of a diverging loop (gamma = 1e14)",
    happens="exit 3, config.toml and partial.npz saved, no result.npz",
)
def test_divergence_saves_the_partial_result_and_exits_3(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    cfg = _write(
        tmp_path,
        'experiment = "example2"\n'
        + QUICK
        + '[controller.estimator]\nkind = "network"\ngamma = 1e14\n',
    )
    assert _run(cfg, out) == 3
    assert "partial result saved in" in capsys.readouterr().err
    names = {p.name for p in out.iterdir()}
    assert {"config.toml", "partial.npz", "partial.json"} <= names
    assert "result.npz" not in names


@pytest.mark.reliability(
    tried="a non-UTF-8 config, a folder as config, --out pointing at a file",
    happens="one-line errors, exit 2",
)
def test_unreadable_config_files_are_clear_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"[run]\nt_final = \xff\n")
    assert _run(binary, tmp_path / "o") == 2
    assert "bin.toml: not UTF-8 text" in capsys.readouterr().err
    assert _run(tmp_path, tmp_path / "o") == 2  # a folder
    assert "cannot read it" in capsys.readouterr().err
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    assert _run(_write(tmp_path, QUICK), a_file) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
