"""Running sweeps: outputs, failures, resume, executors (serial, process pool, Dask)."""

from __future__ import annotations

import csv
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import _sweep_helpers  # noqa: F401  (registers "sweep_probe")
import numpy as np
import pytest

from fracsync import ConfigError
from fracsync.cli import main as cli_main
from fracsync.experiments import get_experiment
from fracsync.experiments.sweep import SweepError, load_spec, run_sweep

SPEC = """
experiment = "_sweep_helpers:toy_hooks"
root_seed = 7
[base]
t_final = 0.3
[grid]
"tau" = [0.0, 0.05]
"order" = [0.6, 0.95]
[random]
n = 2
"noise" = { uniform = [0.0, 0.5] }
"""


def _read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_serial_sweep_writes_records_summary_and_seeds(write_spec, tmp_path: Path) -> None:
    spec_path = write_spec(SPEC)
    res = run_sweep(spec_path, tmp_path / "out", workers=1, progress=False)
    assert res.n_runs == res.n_executed == 8 and res.counts == {
        "ok": 8,
        "failed": 0,
        "diverged": 0,
        "timed_out": 0,
        "flagged": 0,
    }
    rows = _read_csv(res.summary_path)
    assert list(rows[0]) == [
        *("run_id", "index", "repeat", "tau", "order", "noise", "status", "error"),
        *("y_final", "rms", "max_abs", "noise_rms"),
    ]
    assert [int(r["index"]) for r in rows] == list(range(8))
    assert (tmp_path / "out" / "spec.toml").read_text() == spec_path.read_text()
    # Every metric is what the experiment gives with the i-th spawned seed, and nothing else.
    toy = get_experiment("toy_relaxation")
    seeds = np.random.SeedSequence(7).spawn(8)
    for row, point, seed in zip(rows, load_spec(spec_path).points(), seeds, strict=True):
        direct = toy(dict(point.config), seed).metrics
        assert {k: float(row[k]) for k in direct} == direct
        rec = json.loads((tmp_path / "out" / "runs" / f"{row['run_id']}.json").read_text())
        assert rec["seed"] == {"entropy": 7, "spawn_key": [int(row["index"])]}
        assert rec["elapsed_s"] > 0 and "elapsed_s" not in row
    # the noise really comes from each run's own stream
    assert len({r["noise_rms"] for r in rows}) == 8
    assert res.rows[0]["tau"] == 0.0 and isinstance(res.rows[0]["y_final"], float)
    pd = pytest.importorskip("pandas")
    frame = res.to_dataframe()
    assert isinstance(frame, pd.DataFrame) and frame.shape == (8, len(rows[0]))
    assert frame["noise_rms"].tolist() == [float(r["noise_rms"]) for r in rows]


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning")
def test_failed_and_diverged_runs_are_recorded_and_the_sweep_goes_on(
    write_spec, tmp_path: Path
) -> None:
    spec = write_spec(
        """
        experiment = "toy_relaxation"
        root_seed = 1
        [base]
        tau = 0.0
        [grid]
        lam = [1.0, -1e4, 2.0]
        order = [0.5, 1.5]
        """
    )
    res = run_sweep(spec, tmp_path / "out", workers=1, progress=False)
    status = {(r["lam"], r["order"]): (r["status"], r["error"]) for r in res.rows}
    assert len(res.rows) == 6
    assert status[(1.0, 0.5)] == ("ok", "") and status[(2.0, 0.5)] == ("ok", "")
    assert status[(-1e4, 0.5)][0] == "diverged"
    assert "non-finite or exceeded" in status[(-1e4, 0.5)][1]
    for lam in (1.0, -1e4, 2.0):
        message = "ValueError: order must be a number in (0, 1], got 1.5"
        assert status[(lam, 1.5)] == ("failed", message)
    assert res.counts == {"ok": 2, "failed": 3, "diverged": 1, "timed_out": 0, "flagged": 0}
    rows = _read_csv(res.summary_path)
    assert rows[1]["status"] == "failed" and rows[1]["y_final"] == "nan"
    rec = json.loads((tmp_path / "out" / "runs" / f"{rows[1]['run_id']}.json").read_text())
    assert "Traceback" in rec["traceback"] and "ValueError" in rec["traceback"]
    # a rerun keeps failures; --retry-failed computes them again (and they fail again)
    again = run_sweep(spec, tmp_path / "out", workers=1, progress=False)
    assert again.n_executed == 0 and again.rows == res.rows
    retry = run_sweep(spec, tmp_path / "out", workers=1, progress=False, retry_failed=True)
    assert retry.n_executed == 4 and retry.rows == res.rows


def test_resume_skips_finished_runs_and_refuses_another_spec(write_spec, tmp_path: Path) -> None:
    log = tmp_path / "exec.log"
    spec = write_spec(SPEC.replace("t_final = 0.3", f't_final = 0.3\nlog_path = "{log}"'))
    out = tmp_path / "out"
    first = run_sweep(spec, out, workers=1, progress=False)
    summary = first.summary_path.read_bytes()
    # drop three records: exactly those are recomputed, the others are not touched
    files = sorted((out / "runs").glob("*.json"))
    stamps = {f.name: f.stat().st_mtime_ns for f in files}
    for f in files[:3]:
        f.unlink()
    second = run_sweep(spec, out, workers=1, progress=False)
    assert second.n_executed == 3 and second.summary_path.read_bytes() == summary
    assert len(log.read_text().splitlines()) == 8 + 3
    for f in files[3:]:
        assert f.stat().st_mtime_ns == stamps[f.name]
    # another spec in the same directory is refused, before any run, unless forced
    changed = write_spec(spec.read_text().replace("0.3", "0.2"), "changed.toml")
    with pytest.raises(ConfigError, match=r"differs from the spec .*base\.t_final.*--force"):
        run_sweep(changed, out, workers=1, progress=False)
    assert len(log.read_text().splitlines()) == 11
    forced = run_sweep(changed, out, workers=1, progress=False, force=True)
    assert forced.n_executed == 8 and (out / "spec.toml").read_text() == changed.read_text()
    # comments and layout are not differences
    same = write_spec("# a comment\n" + changed.read_text(), "same.toml")
    assert run_sweep(same, out, workers=1, progress=False).n_executed == 0


def test_trajectories_are_saved_when_asked(write_spec, tmp_path: Path) -> None:
    spec = write_spec(SPEC.replace("root_seed = 7", "root_seed = 7\nsave_trajectories = true"))
    res = run_sweep(spec, tmp_path / "out", workers=1, progress=False)
    point = load_spec(spec).points()[5]
    with np.load(tmp_path / "out" / "runs" / f"{point.run_id}.npz") as data:
        direct = get_experiment("toy_relaxation")(dict(point.config), point.seed)
        assert set(data.files) == {"t", "y"}
        np.testing.assert_array_equal(data["y"], direct.trajectories["y"])
    assert res.rows[5]["run_id"] == point.run_id
    plain = run_sweep(write_spec(SPEC, "plain.toml"), tmp_path / "plain", workers=1, progress=False)
    assert not list((tmp_path / "plain" / "runs").glob("*.npz")) and plain.counts["ok"] == 8


def test_identical_summary_serial_pool_and_dask(write_spec, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    spec = write_spec(SPEC + "[repeat]\nseeds = 2\n")
    serial = run_sweep(spec, tmp_path / "serial", workers=1, progress=False)
    again = run_sweep(spec, tmp_path / "again", workers=1, progress=False)
    pool = run_sweep(spec, tmp_path / "pool", workers=2, chunk_size=3, progress=False)
    with distributed.LocalCluster(
        processes=False, n_workers=1, threads_per_worker=2, dashboard_address=None
    ) as cluster:
        dask = run_sweep(
            spec, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False
        )
    ref = serial.summary_path.read_bytes()
    assert serial.n_runs == 16 and serial.counts["ok"] == 16
    for other in (again, pool, dask):
        # (workers import the working tree afresh: a failure here shows its error first)
        assert other.counts["ok"] == 16, [r["error"] for r in other.rows if r["error"]]
        assert other.n_executed == 16 and other.summary_path.read_bytes() == ref
    pids = {row["pid"] for row in _read_csv(tmp_path / "pool" / "timing.csv")}
    assert str(os.getpid()) not in pids  # the pool really ran elsewhere


def test_pool_workers_run_with_one_blas_thread(tmp_path: Path) -> None:
    before = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    spec = {"experiment": "_sweep_helpers:sweep_probe", "root_seed": 3, "grid": {"n": [1, 2]}}
    res = run_sweep(spec, tmp_path / "out", workers=2, progress=False)
    assert res.counts["ok"] == 2, res.rows
    for row in res.rows:
        assert row["OMP_NUM_THREADS"] == row["OPENBLAS_NUM_THREADS"] == row["MKL_NUM_THREADS"] == 1
        assert row["value"] == row["n"] * 1.5 + 2.0
    assert {k: os.environ.get(k) for k in before} == before  # the parent is left as it was


def test_dask_needs_its_extra(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)
    spec = {"experiment": "toy_relaxation", "root_seed": 0}
    with pytest.raises(ImportError, match=r"fracsync\[dask\]"):
        run_sweep(spec, tmp_path / "out", scheduler="tcp://127.0.0.1:1", progress=False)


def test_an_executor_failure_keeps_finished_runs(tmp_path: Path) -> None:
    from concurrent.futures import Executor, Future

    class Flaky(Executor):
        calls = 0

        def __init__(self, max_workers: int) -> None:
            self._max_workers = max_workers  # read like a pool's: up to 2 chunks per worker

        def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
            future: Future[Any] = Future()
            Flaky.calls += 1
            if Flaky.calls == 3:
                future.set_exception(OSError("worker lost"))
            else:
                future.set_result(fn(*args, **kwargs))
            return future

    spec = {"experiment": "toy_relaxation", "root_seed": 0, "grid": {"lam": [1.0, 2.0, 3.0, 4.0]}}
    with pytest.raises(SweepError, match=r"runs 2\.\.2 .*worker lost.*resume"):
        run_sweep(
            spec, tmp_path / "out", executor=Flaky(max_workers=2), chunk_size=1, progress=False
        )
    # the other chunks were in flight (submitted before the failure): all kept
    assert [r["index"] for r in _read_csv(tmp_path / "out" / "summary.csv")] == ["0", "1", "3"]
    res = run_sweep(spec, tmp_path / "out", workers=1, progress=False)
    assert res.counts["ok"] == 4 and res.n_executed == 1


def test_cli_runs_and_reports_config_errors(write_spec, tmp_path: Path, capsys) -> None:
    spec = write_spec(SPEC)
    assert cli_main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--workers", "1"]) == 0
    out = capsys.readouterr()
    assert "8 runs: 8 ok (8 computed now)" in out.out
    assert out.err == ""  # progress bar off: stderr is not a terminal here
    bad = write_spec(SPEC.replace('"tau"', '"tauu"'), "bad.toml")
    assert cli_main(["sweep", str(bad), "--out", str(tmp_path / "b"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "'grid.tauu'" in err and "unknown parameter" in err


def test_dask_process_cluster_matches_serial(write_spec, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    spec = write_spec(SPEC)
    serial = run_sweep(spec, tmp_path / "serial", workers=1, progress=False)
    probe = {"experiment": "_sweep_helpers:sweep_probe", "root_seed": 3, "grid": {"n": [1, 2]}}
    with distributed.LocalCluster(
        processes=True,
        n_workers=2,
        threads_per_worker=1,
        memory_limit="400MB",
        dashboard_address=None,
    ) as cluster:
        dask = run_sweep(
            spec, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False
        )
        env = run_sweep(
            probe, tmp_path / "probe", scheduler=cluster.scheduler_address, progress=False
        )
    assert dask.counts["ok"] == 8, [r["error"] for r in dask.rows if r["error"]]
    assert dask.summary_path.read_bytes() == serial.summary_path.read_bytes()
    pids = {row["pid"] for row in _read_csv(tmp_path / "dask" / "timing.csv")}
    assert str(os.getpid()) not in pids
    assert env.counts["ok"] == 2, env.rows
    assert all(row["OMP_NUM_THREADS"] == row["OPENBLAS_NUM_THREADS"] == 1 for row in env.rows)
