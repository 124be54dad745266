"""``fracsync reproduce`` checks everything first; a rerun after a kill computes nothing twice."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from fracsync import ConfigError
from fracsync.cli import main
from fracsync.experiments import reproduce as rep
from fracsync.experiments.example2 import plan_example2
from fracsync.experiments.progress import LineProgress
from fracsync.experiments.registry import merge_config

T_FINAL = "0.2"


def _cached(out: Path) -> dict[str, float]:
    """The finished runs under ``out`` (their JSON marks them complete) and their mtimes."""
    return {p.name: p.stat().st_mtime_ns for p in (out / rep.CACHE_DIR).glob("*.json")}


@pytest.mark.reliability(
    tried="fracsync reproduce killed with SIGKILL partway",
    happens="the rerun computes only the runs that had not finished, rewriting none of the others",
)
def test_a_killed_reproduce_resumes_without_recomputing(tmp_path: Path) -> None:
    out = tmp_path / "results"
    cmd = [sys.executable, "-m", "fracsync", "reproduce", "example1", "--out", str(out)]
    cmd += ["--t-final", T_FINAL, "--workers", "1", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300
    try:
        while len(_cached(out)) < 3:
            assert proc.poll() is None, f"finished before it could be killed: {proc.stderr}"
            assert time.monotonic() < deadline, "no run finished in 300 s"
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    before = _cached(out)
    total = len(rep.plan_reproduction("example1", float(T_FINAL)).runs)
    assert 3 <= len(before) < total  # killed partway
    summary = rep.reproduce("example1", out, t_final=float(T_FINAL), workers=1)
    assert summary["runs"] == total
    assert summary["computed"] == total - len(before)  # only what had not finished
    after = _cached(out)
    assert {k: after[k] for k in before} == before  # the finished runs were not rewritten
    assert len(after) == total
    again = rep.reproduce("example1", out, t_final=float(T_FINAL), workers=1)
    assert (again["computed"], again["reused"]) == (0, total)
    assert (out / "example1" / "table1.csv").exists()


def test_force_recomputes_and_a_changed_config_is_not_reused(tmp_path: Path) -> None:
    first = rep.reproduce("example2", tmp_path, t_final=0.05, workers=1)
    n = len(plan_example2(0.05))  # printed, working and the HPS baseline
    assert first["computed"] == first["runs"] == n
    forced = rep.reproduce("example2", tmp_path, t_final=0.05, workers=1, force=True)
    assert forced["computed"] == n
    other = rep.reproduce("example2", tmp_path, t_final=0.06, workers=1)
    assert other["computed"] == n  # another horizon is another config


@pytest.mark.reliability(
    tried="a damaged file in reproduce's run cache",
    happens="that run is computed again, the others reused",
)
def test_a_damaged_cached_run_is_computed_again(tmp_path: Path) -> None:
    rep.reproduce("example2", tmp_path, t_final=0.05, workers=1)
    npz = sorted((tmp_path / rep.CACHE_DIR).glob("*.npz"))[0]
    npz.write_bytes(b"not a zip file")
    again = rep.reproduce("example2", tmp_path, t_final=0.05, workers=1)
    assert again["computed"] == 1


def test_progress_lines_off_a_terminal(tmp_path: Path) -> None:
    import io

    stream = io.StringIO()
    rep.reproduce("example2", tmp_path, t_final=0.05, workers=1, progress=LineProgress(stream))
    rep.reproduce("example2", tmp_path, t_final=0.05, workers=1, progress=LineProgress(stream))
    lines = stream.getvalue().splitlines()
    assert len(lines) == 2
    assert lines[0].startswith("reproduce: example2 done after ") and " s -> " in lines[0]
    assert lines[0].endswith(str(tmp_path / "example2"))
    assert "(reused)" in lines[1]


def test_quiet_prints_no_progress(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["reproduce", "example2", "--out", str(tmp_path), "--t-final", "0.05"]
    assert main([*args, "--workers", "1", "--quiet"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    n = len(plan_example2(0.05))
    assert f"{n} runs ({n} computed, 0 reused)" in captured.out
    assert main([*args, "--workers", "1"]) == 0
    err = capsys.readouterr().err  # not a terminal here: one line per part
    assert err.count("\n") == 1 and "example2 done after" in err


# -- fail fast -------------------------------------------------------------------------------


@pytest.mark.reliability(
    tried="reproduce --out pointing at a file",
    happens="a one-line error, exit 2, before any computation",
)
def test_out_that_is_a_file_is_refused_before_anything(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "a_file"
    target.write_text("")
    assert main(["reproduce", "example2", "--out", str(target), "--t-final", "0.05"]) == 2
    err = capsys.readouterr().err
    assert "is a file, not a folder" in err and len(err.splitlines()) == 1


def test_out_that_cannot_be_written_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # (a read-only folder would do, but not for root, which CI may be)
    def denied(*args: Any, **kwargs: Any) -> Any:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(rep.tempfile, "mkstemp", denied)
    with pytest.raises(OSError, match=r"cannot write to --out: Permission denied.*sub"):
        rep.check_output_dir(tmp_path / "sub")


def test_out_that_cannot_be_created_is_refused(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("")
    with pytest.raises(OSError, match="cannot write to --out: Not a directory"):
        rep.check_output_dir(tmp_path / "f" / "sub")


@pytest.mark.reliability(
    tried="reproduce --workers 0, or an unknown target",
    happens="refused with exit 2 and the valid values",
)
def test_workers_zero_and_unknown_target_are_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["reproduce", "example1", "--workers", "0"])
    assert exc.value.code == 2
    assert "expected an integer >= 1" in capsys.readouterr().err
    assert main(["reproduce", "example9", "--out", "/nonexistent/never"]) == 2
    assert "unknown target 'example9'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="workers must be an integer >= 1"):
        rep.reproduce("example2", "/nonexistent/never", workers=0)


@pytest.mark.reliability(
    tried="a reproduction with one config that would fail when its run starts",
    happens="ConfigError naming the run and the key, before any run is computed",
)
def test_a_config_that_does_not_build_fails_before_any_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    good = rep.PARTS["example2"]

    def plan(t_final: float | None) -> dict[str, Any]:
        configs = good.plan(t_final)
        bad = merge_config(configs["example2/hps"], {"run": {"dt": -1e-3}})
        return {**configs, "example2/bad": bad}

    monkeypatch.setitem(rep.PARTS, "example2", rep.Part("example2", plan, good.write))
    with pytest.raises(ConfigError, match=r"run example2/bad: key 'run.dt'"):
        rep.reproduce("example2", tmp_path, t_final=0.05, workers=1)
    assert not (tmp_path / rep.CACHE_DIR).exists()  # nothing was computed


@pytest.mark.reliability(
    tried="reproduce on a machine without matplotlib",
    happens="a one-line error saying how to install it, before computing",
)
def test_missing_matplotlib_is_said_before_computing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    with pytest.raises(ConfigError, match="needs matplotlib: pip install matplotlib"):
        rep.reproduce("example2", tmp_path, t_final=0.05, workers=1)
    assert not (tmp_path / rep.CACHE_DIR).exists()


@pytest.mark.reliability(
    tried="SIGTERM to fracsync reproduce",
    happens="exit 143; the finished runs are kept and the rerun computes the rest",
)
def test_sigterm_stops_a_reproduction_like_ctrl_c(tmp_path: Path) -> None:
    out = tmp_path / "results"
    cmd = [sys.executable, "-m", "fracsync", "reproduce", "example1", "--out", str(out)]
    proc = subprocess.Popen(
        [*cmd, "--t-final", T_FINAL, "--workers", "2", "--quiet"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 300
    try:
        while not _cached(out):
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 143, err.decode()
    assert "terminated; what finished is kept" in err.decode()
    kept = _cached(out)
    summary = rep.reproduce("example1", out, t_final=float(T_FINAL), workers=1)
    assert summary["computed"] == summary["runs"] - len(kept)
