"""A scheduler's SIGTERM stops a sweep like Ctrl-C, and workers never outlive their parent."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from _sweep_helpers import subprocess_env


def _spec(write_spec, sleep: float) -> Path:
    return write_spec(
        f"""
        experiment = "_sweep_helpers:toy_hooks"
        root_seed = 5
        [base]
        t_final = 0.1
        sleep = {sleep}
        [grid]
        lam = [0.5, 1.0, 1.5, 2.0]
        [repeat]
        seeds = 4
        """
    )


def _children(pid: int) -> set[int]:
    """Processes whose parent is ``pid`` (from /proc)."""
    out = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid == pid:
                out.add(int(entry.name))
    return out


def _alive(pids: set[int]) -> set[int]:
    alive = set()
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.add(p)
    return alive


def _start(spec: Path, out: Path) -> subprocess.Popen[bytes]:
    cmd = [sys.executable, "-m", "fracsync", "sweep", str(spec), "--out", str(out)]
    return subprocess.Popen(
        [*cmd, "--workers", "2", "--chunk-size", "1"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=subprocess_env(),
        # a shell's background job starts with SIGINT ignored, and children inherit that
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _wait(cond, what: str, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, what
        time.sleep(0.05)


@pytest.mark.reliability(
    tried="SIGTERM (timeout, Slurm, docker stop) to a sweep on a pool",
    happens="handled as Ctrl-C: exit 143, the summary of what finished, no worker left",
)
def test_sigterm_keeps_what_finished_and_stops_the_workers(write_spec, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _start(_spec(write_spec, sleep=0.4), out)
    try:
        _wait(lambda: len(list((out / "runs").glob("*.json"))) >= 2, "no run finished")
        workers = _children(proc.pid)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 143, err.decode()
    assert "terminated; rerun the same command to resume" in err.decode()
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert 2 <= len(rows) < 16 and len(rows) == len(list((out / "runs").glob("*.json")))
    _wait(lambda: not _alive(workers), "a worker outlived the sweep", timeout=15)


@pytest.mark.reliability(
    tried="SIGKILL of a sweep's parent process alone, its workers mid-run",
    happens="the workers die with it (PR_SET_PDEATHSIG) instead of computing on",
)
def test_workers_die_with_a_killed_parent(write_spec, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _start(_spec(write_spec, sleep=60.0), out)  # runs far longer than the test
    try:
        _wait(lambda: len(_children(proc.pid)) >= 2, "no workers started")
        time.sleep(1.0)  # let them pick up their (minute-long) runs
        workers = _children(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)  # the parent alone, as an OOM killer would
        proc.communicate(timeout=60)
        _wait(lambda: not _alive(workers), "workers kept computing", timeout=15)
    finally:
        proc.kill()


_HALF_A_RESULT = """
import struct, time
from fracsync.experiments.pool import open_pool

if __name__ == "__main__":
    ex, close = open_pool(1)
    assert ex.submit(abs, -1).result() == 1  # the workers and the manager thread run
    # What a worker killed while sending its result leaves: half a message in the pipe (the
    # header announces 1 MiB, 100 bytes follow), which the manager thread starts reading.
    ex._result_queue._writer._send(struct.pack("!i", 1 << 20) + b"y" * 100)
    time.sleep(0.5)
    close(True)  # as on Ctrl-C or SIGTERM
    print("closed", flush=True)
"""


@pytest.mark.reliability(
    tried="a pool worker killed while it sends a result (half a message in the pipe), then exit",
    happens="the pool counts as broken and the process exits; it used to hang at exit",
)
def test_a_half_sent_result_does_not_hang_the_exit(tmp_path: Path) -> None:
    script = tmp_path / "half.py"
    script.write_text(_HALF_A_RESULT)
    out = subprocess.run([sys.executable, str(script)], env=subprocess_env(), capture_output=True,
                         text=True, timeout=30)  # fmt: skip
    assert out.stdout.strip() == "closed", out.stderr


def test_the_pool_managers_invalid_state_error_after_an_abort_is_not_printed(monkeypatch) -> None:
    # CPython 3.11's manager thread raises InvalidStateError on a future the interrupt had
    # cancelled (gh-107219) and printed its traceback after Ctrl-C in compare; other threads'
    # errors still reach the previous hook.
    import threading
    from concurrent.futures import InvalidStateError

    from fracsync.experiments import pool

    seen: list[type] = []
    monkeypatch.setattr(threading, "excepthook", lambda args: seen.append(args.exc_type))
    monkeypatch.setattr(pool, "_QUIET_HOOK", [])
    pool._quiet_cancelled_futures()

    def raising(exc: BaseException, name: str) -> threading.Thread:
        def run(self) -> None:
            raise exc

        return type(name, (threading.Thread,), {"run": run})()

    for thread in (
        raising(InvalidStateError("CANCELLED: <Future>"), "_ExecutorManagerThread"),
        raising(KeyError("x"), "_ExecutorManagerThread"),
        raising(InvalidStateError("CANCELLED"), "SomeOtherThread"),
    ):
        thread.start()
        thread.join()
    assert seen == [KeyError, InvalidStateError]
