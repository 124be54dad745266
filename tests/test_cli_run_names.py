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


def test_simulate_reports_progress_about_every_percent() -> None:
    from fracsync import simulate
    from fracsync.control import ControllerConfig, SynchronizingController
    from fracsync.systems import DuffingMaster, DuffingSlave

    calls: list[tuple[int, int]] = []
    ctrl = SynchronizingController(ControllerConfig().replace(predictor={"enabled": False}))
    simulate(
        DuffingSlave(), ctrl, master=DuffingMaster(), t_final=0.5, dt=1e-3,
        progress=lambda done, total: calls.append((done, total)),
    )  # fmt: skip
    assert {total for _, total in calls} == {501}
    done = [d for d, _ in calls]
    assert done == sorted(set(done)) and done[-1] == 501 and done[0] == 5
    assert 95 <= len(done) <= 102


def test_run_progress_prints_a_line_every_tenth_off_a_terminal(monkeypatch) -> None:
    import io

    from fracsync.cli import _run

    clock = iter([0.0] + [2.0 + 0.1 * k for k in range(1000)])
    monkeypatch.setattr(_run.time, "perf_counter", lambda: next(clock))
    out = io.StringIO()
    bar = _run._RunProgress(1e-3, stream=out)
    for done in range(10, 1001, 10):
        bar(done, 1001)
    bar.close()
    lines = out.getvalue().splitlines()
    assert len(lines) == 9  # 10 %, ..., 90 % (100 % of 1001 samples is the last one only)
    assert lines[0] == "fracsync run: 10 % (0.11 of 1 s simulated) after 3.0 s, about 24 s to go"
    # a short run (under a second) stays silent
    clock = iter([0.0] + [0.01 * k for k in range(1000)])
    quiet = io.StringIO()
    bar = _run._RunProgress(1e-3, stream=quiet)
    for done in range(10, 1002, 10):
        bar(done, 1001)
    assert quiet.getvalue() == ""


def test_run_progress_draws_a_bar_on_a_terminal() -> None:
    import io
    import time

    from fracsync.cli import _run

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    out = Terminal()
    bar = _run._RunProgress(1e-3, stream=out)
    bar(10, 1001)
    time.sleep(0.6)  # the bar shows once the run has taken half a second
    bar(1001, 1001)
    bar.close()
    assert "fracsync run" in out.getvalue() and "1.00k/1.00k" in out.getvalue()
