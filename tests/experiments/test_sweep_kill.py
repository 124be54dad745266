"""A sweep killed midway resumes: every run once in the summary, nothing finished recomputed."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from _sweep_helpers import subprocess_env

N_RUNS = 16


def _spec(write_spec, log: Path, sleep: float) -> Path:
    return write_spec(
        f"""
        experiment = "_sweep_helpers:toy_hooks"
        root_seed = 5
        [base]
        t_final = 0.1
        sleep = {sleep}
        log_path = "{log}"
        [grid]
        lam = [0.5, 1.0, 1.5, 2.0]
        tau = [0.0, 0.05]
        [repeat]
        seeds = 2
        """
    )


def _cli(spec: Path, out: Path, *extra: str) -> list[str]:
    """``python -m fracsync sweep ...``."""
    return [sys.executable, "-m", "fracsync", "sweep", str(spec), "--out", str(out), *extra]


def _wait_for_records(proc: subprocess.Popen[bytes], runs: Path, n: int) -> None:
    deadline = time.monotonic() + 60
    while len(list(runs.glob("*.json"))) < n:
        assert proc.poll() is None, proc.communicate()[1].decode()
        assert time.monotonic() < deadline, "the sweep made no progress"
        time.sleep(0.02)


def _executed(log: Path) -> list[int]:
    """Run indices (last element of the spawn key) of every finished execution, in order."""
    return [int(line.split()[1]) for line in log.read_text().splitlines()]


@pytest.mark.reliability(
    tried="a sweep on a process pool killed with SIGKILL (its whole process group) midway",
    happens="a rerun computes each missing run exactly once; finished records left byte for byte",
)
def test_sigkill_midway_then_resume(write_spec, tmp_path: Path) -> None:
    log, out = tmp_path / "exec.log", tmp_path / "out"
    spec = _spec(write_spec, log, sleep=0.25)
    # A pool of two workers, two runs per task; the whole process group is killed.
    proc = subprocess.Popen(
        _cli(spec, out, "--workers", "2", "--chunk-size", "2", "--quiet"),
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=subprocess_env(),
    )
    try:
        _wait_for_records(proc, out / "runs", 4)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    time.sleep(0.3)  # let the killed workers vanish before reading their log
    finished = {
        f.name: (f.stat().st_mtime_ns, f.read_bytes()) for f in (out / "runs").glob("*.json")
    }
    done = {json.loads(data)["index"] for _, data in finished.values()}
    assert 4 <= len(done) < N_RUNS and not (out / "summary.csv").exists()
    before = _executed(log)
    # lost work (finished but not recorded): at most the chunks in flight, 2 per worker
    assert len(set(before) - done) <= 2 * 2 * 2

    rerun = subprocess.run(
        _cli(spec, out, "--workers", "2"), capture_output=True, timeout=120, env=subprocess_env()
    )
    assert rerun.returncode == 0, rerun.stderr.decode()
    assert f"{N_RUNS} runs: {N_RUNS} ok" in rerun.stdout.decode()
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted(int(r["index"]) for r in rows) == list(range(N_RUNS))
    assert len({r["run_id"] for r in rows}) == N_RUNS and {r["status"] for r in rows} == {"ok"}
    # finished runs were neither recomputed nor rewritten; each missing one ran exactly once
    for name, (mtime, data) in finished.items():
        path = out / "runs" / name
        assert path.stat().st_mtime_ns == mtime and path.read_bytes() == data
    after = _executed(log)[len(before) :]
    assert sorted(after) == sorted(set(range(N_RUNS)) - done)
    assert not list((out / "runs").glob(".tmp-*"))


@pytest.mark.reliability(
    tried="Ctrl-C during a serial sweep",
    happens="exit 130 after writing the summary of what finished; the rerun resumes",
)
def test_ctrl_c_writes_the_summary_of_finished_runs(write_spec, tmp_path: Path) -> None:
    log, out = tmp_path / "exec.log", tmp_path / "out"
    spec = _spec(write_spec, log, sleep=0.2)
    proc = subprocess.Popen(
        _cli(spec, out, "--workers", "1"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=subprocess_env(),
        # a shell's background job starts with SIGINT ignored, and children inherit that
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        _wait_for_records(proc, out / "runs", 2)
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()
    assert "interrupted; rerun the same command to resume" in err.decode()
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert 2 <= len(rows) < N_RUNS
    assert len(rows) == len(list((out / "runs").glob("*.json")))
