"""Output folders are fracsync's own: a manifest, one writer, clear errors from the disk.

Every command (run, sweep, compare, reproduce, tune, setup) is tried against a folder holding
a file of the user's with ``--force`` (refused, the file kept), against a folder whose lock
another process holds (refused, naming its pid), and the lock of a killed process is taken
over. Each of these refusals happens before any run, so the tests are quick.
"""

from __future__ import annotations

import errno
import json
import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from _holder import held_elsewhere
from fracsync.cli import main
from fracsync.experiments import _lock
from fracsync.experiments.store import LOCK_NAME, MANIFEST, SWEEP, FolderBusy, output_folder

QUICK = "[run]\nt_final = 0.05\nsettle_time = 0.02\n"

SWEEP_SPEC = """\
experiment = "toy_relaxation"
root_seed = 3
[base]
t_final = 0.2
[grid]
lam = [1.0, 2.0]
"""

COMPARE_SPEC = """\
base = "toy_relaxation"
root_seed = 5
[common]
t_final = 0.2
[variants.slow]
lam = 1.0
[variants.fast]
lam = 3.0
[population]
n = 2
y0 = { uniform = [0.5, 2.0] }
[[comparisons]]
a = "slow"
b = "fast"
metrics = ["rms"]
"""

SPACE = """\
trials = 1
metrics = ["win_rms_e*"]
window = [0.02, 0.05]
t_final = 0.05
[tuning]
root_seed = 101
n = 2
[heldout]
root_seed = 2
n = 2
[population]
"plant.params.x0" = { uniform = [[-0.5, 0.5], [-1.0, 1.0]] }
[params]
"controller.compensator.max_eps" = { uniform = [0.5, 2.0] }
"""


def _inputs(tmp_path: Path) -> dict[str, Path]:
    files = {
        "config": ("my.toml", QUICK),
        "sweep": ("sweep.toml", SWEEP_SPEC),
        "compare": ("compare.toml", COMPARE_SPEC),
        "space": ("space.toml", SPACE),
    }
    paths = {}
    for key, (name, text) in files.items():
        paths[key] = tmp_path / name
        paths[key].write_text(text)
    return paths


def _argv(command: str, inputs: dict[str, Path], out: Path) -> list[str]:
    """The command line of ``command`` writing into ``out`` (the file ``out`` for setup)."""
    return {
        "run": ["run", str(inputs["config"]), "--no-figures"],
        "sweep": ["sweep", str(inputs["sweep"]), "--workers", "1", "--quiet"],
        "compare": ["compare", str(inputs["compare"]), "--workers", "1", "--quiet"],
        "reproduce": ["reproduce", "example2", "--t-final", "0.05", "--workers", "1", "--quiet"],
        "tune": ["tune", str(inputs["config"]), "--space", str(inputs["space"]), "--workers", "1"],
        "setup": ["setup", str(inputs["config"]), "--probe-time", "0.05", "--quiet"],
    }[command] + ["--out", str(out)]


COMMANDS = ("run", "sweep", "compare", "reproduce", "tune", "setup")


@pytest.mark.reliability(
    tried="every command (run, sweep, compare, reproduce, tune, setup) with --force into a "
    "folder that holds a file of the user's (for setup: --out naming the user's own file)",
    happens="exit 2 naming that file, before any run; the file and the folder are left as "
    "they were (--force replaces only what fracsync's manifest lists)",
)
@pytest.mark.parametrize("command", COMMANDS)
def test_force_never_deletes_a_users_file(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    inputs = _inputs(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    mine = out / ("notes.toml" if command == "setup" else "notes.txt")
    mine.write_text("the user's notes\n")
    target = mine if command == "setup" else out
    assert main([*_argv(command, inputs, target), "--force"]) == 2
    err = capsys.readouterr().err
    assert mine.name in err and len(err.strip().splitlines()) == 1, err
    assert mine.read_text() == "the user's notes\n"
    assert sorted(p.name for p in out.iterdir()) == [mine.name]


@pytest.mark.reliability(
    tried="fracsync run my.toml --out . --force in a project folder (.git, data/, src/, my.toml)",
    happens="exit 2 naming the first entry fracsync did not write; nothing is deleted",
)
def test_run_into_the_working_directory_deletes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    for d in (".git", "data", "src"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "keep").write_text(d)
    (tmp_path / "my.toml").write_text(QUICK)
    before = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))
    monkeypatch.chdir(tmp_path)
    assert main(["run", "my.toml", "--out", ".", "--force", "--no-figures"]) == 2
    assert "holds .git, which fracsync did not write" in capsys.readouterr().err
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")) == before


@pytest.mark.reliability(
    tried="fracsync run --force into a sweep's folder (its runs/ and summary)",
    happens="exit 2: the folder holds the output of fracsync sweep; its runs are kept",
)
def test_run_force_refuses_another_commands_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    inputs = _inputs(tmp_path)
    out = tmp_path / "out"
    assert main(_argv("sweep", inputs, out)) == 0
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert main([*_argv("run", inputs, out), "--force"]) == 2
    assert "holds the output of fracsync sweep" in capsys.readouterr().err
    assert sorted(p.name for p in (out / "runs").iterdir()) == runs and len(runs) == 2


@pytest.mark.reliability(
    tried="a folder written by an older fracsync (no manifest): --force, then a plain rerun",
    happens="--force is refused (exit 2, saying to rerun once without it); the rerun adopts a "
    "folder holding only that command's files and resumes; run --force refuses it",
)
def test_an_older_folder_without_a_manifest(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    inputs = _inputs(tmp_path)
    out = tmp_path / "out"
    assert main(_argv("sweep", inputs, out)) == 0
    (out / MANIFEST).unlink()  # as an older fracsync left it
    assert main([*_argv("sweep", inputs, out), "--force"]) == 2
    assert "rerun once without --force" in capsys.readouterr().err
    assert main(_argv("sweep", inputs, out)) == 0
    assert "adopted" in capsys.readouterr().err
    assert json.loads((out / MANIFEST).read_text())["kind"] == "sweep"
    assert main([*_argv("sweep", inputs, out), "--force"]) == 0
    run_out = tmp_path / "run"
    assert main(_argv("run", inputs, run_out)) == 0
    (run_out / MANIFEST).unlink()
    assert main([*_argv("run", inputs, run_out), "--force"]) == 2
    assert "config.toml, which fracsync did not write" in capsys.readouterr().err
    assert (run_out / "result.npz").exists()


@pytest.mark.reliability(
    tried="every command into a folder whose lock another running process holds (two tunes, "
    "two reproductions into one --out, ...)",
    happens="exit 2 before any work, naming the holder's pid and host; the holder's files "
    "are not touched",
)
@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_refuses_a_busy_folder(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    inputs = _inputs(tmp_path)
    out = tmp_path / "out"
    target = out / "new.toml" if command == "setup" else out
    lock = out / ".new.toml.fracsync.lock" if command == "setup" else out / LOCK_NAME
    with held_elsewhere(lock) as holder:
        assert main(_argv(command, inputs, target)) == 2
    err = capsys.readouterr().err
    assert f"(pid {holder.pid} on {socket.gethostname()}" in err, err
    assert not target.exists() or sorted(p.name for p in out.iterdir()) == []


@pytest.mark.reliability(
    tried="the lock file of a fracsync process killed with SIGKILL, or one naming a pid now "
    "used by another process, or a garbled one",
    happens="taken over with a line naming whose it was; the command runs",
)
def test_a_stale_lock_is_taken_over(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    inputs = _inputs(tmp_path)
    out = tmp_path / "out"
    with held_elsewhere(out / LOCK_NAME, kill=True) as holder:
        pass
    assert (out / LOCK_NAME).exists()  # left by the killed process
    assert main(_argv("sweep", inputs, out)) == 0
    err = capsys.readouterr().err
    assert f"took over {out / LOCK_NAME}, left by fracsync sweep (pid {holder.pid}" in err
    assert not (out / LOCK_NAME).exists()  # released
    # a pid that runs, but is another process than the one that wrote the lock
    reused = dict(pid=os.getpid(), host=socket.gethostname(), start="other-boot:1", what="x")
    (out / LOCK_NAME).write_text(json.dumps({**reused, "since": "then"}))
    assert main(_argv("sweep", inputs, out)) == 0
    assert f"left by x (pid {os.getpid()}" in capsys.readouterr().err
    (out / LOCK_NAME).write_text('{"pid": 1')  # damaged
    assert main(_argv("sweep", inputs, out)) == 0
    assert "a damaged lock file" in capsys.readouterr().err


def test_without_flock_the_holders_pid_decides(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import fcntl

    def no_flock(fd: int, op: int) -> None:
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(fcntl, "flock", no_flock)
    lock = tmp_path / LOCK_NAME
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        alive = _lock.Holder(
            sleeper.pid, socket.gethostname(), _lock._process_start(sleeper.pid), "y", "now"
        )
        lock.write_text(json.dumps(alive.__dict__))
        with pytest.raises(FolderBusy, match=f"pid {sleeper.pid}"):
            with _lock.hold(lock, "test"):
                pass
    finally:
        sleeper.kill()
        sleeper.wait()
    said: list[str] = []
    with _lock.hold(lock, "test", say=said.append):  # its holder is gone now
        pass
    assert said and "no longer runs" in said[0]


def test_one_thread_reenters_its_lock_and_another_is_refused(tmp_path: Path) -> None:
    import threading

    seen: list[BaseException] = []
    with output_folder(tmp_path, SWEEP):
        with output_folder(tmp_path, SWEEP):  # the sweep engine inside compare
            pass

        def other() -> None:
            try:
                with output_folder(tmp_path, SWEEP):
                    pass
            except BaseException as exc:
                seen.append(exc)

        t = threading.Thread(target=other)
        t.start()
        t.join()
    assert len(seen) == 1 and isinstance(seen[0], FolderBusy)


# -- the disk ---------------------------------------------------------------------------------


@pytest.mark.reliability(
    tried="a full disk while fracsync run --force writes result.npz over a previous run",
    happens="exit 4 with one line naming result.npz, no traceback; the previous run's files "
    "stay byte for byte, nothing half-written",
)
def test_a_full_disk_is_one_line_and_leaves_the_previous_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    inputs = _inputs(tmp_path)
    out = tmp_path / "out"
    assert main(_argv("run", inputs, out)) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    real = np.savez_compressed

    def full(file: Any, *args: Any, **kwargs: Any) -> None:
        if ".tmp-result.npz." in os.readlink(f"/proc/self/fd/{file.fileno()}"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # as write() does: no name
        real(file, *args, **kwargs)

    monkeypatch.setattr(np, "savez_compressed", full)
    assert main([*_argv("run", inputs, out), "--force"]) == 4
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{out / 'result.npz'}: No space left on device" in err, err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.reliability(
    tried="a read-only disk under sweep, compare, tune, reproduce and run; an --out below a "
    "file; setup's --out in a folder that does not exist",
    happens="exit 4 with one line naming the path, before any run; no traceback",
)
@pytest.mark.parametrize("command", ("run", "sweep", "compare", "reproduce", "tune"))
def test_a_read_only_disk_is_one_line(
    command: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    inputs = _inputs(tmp_path)
    real = os.open

    def read_only(path: Any, flags: int, *args: Any, **kwargs: Any) -> int:
        if str(path).startswith(str(tmp_path / "out")) and flags & (os.O_WRONLY | os.O_RDWR):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
        return real(path, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", read_only)
    assert main(_argv(command, inputs, tmp_path / "out")) == 4
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Read-only file system" in err and str(tmp_path) in err, err
    monkeypatch.undo()
    (tmp_path / "a_file").write_text("")
    if command == "run":  # setup's --out is a file: its folder is missing, said before probing
        assert main(_argv("setup", inputs, tmp_path / "missing" / "new.toml")) == 4
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "missing/new.toml: its folder does not exist" in err
    assert main(_argv(command, inputs, tmp_path / "a_file" / "out")) == 4
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Not a directory" in err and "a_file" in err, err


# -- damaged state files ----------------------------------------------------------------------


@pytest.mark.reliability(
    tried="a truncated spec.toml, or a garbled .fracsync-manifest.json, in a sweep's folder",
    happens="exit 2 naming the file as damaged (not as a spec that differs); --force "
    "recovers (rewrites only that state file) and resumes",
)
def test_a_damaged_spec_or_manifest_is_named_and_force_recovers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    inputs = _inputs(tmp_path)
    out = tmp_path / "out"
    assert main(_argv("sweep", inputs, out)) == 0
    spec = out / "spec.toml"
    spec.write_text(spec.read_text()[:40])  # cut inside a key
    assert main(_argv("sweep", inputs, out)) == 2
    err = capsys.readouterr().err
    assert f"{spec} is damaged" in err and "every key" not in err, err
    assert main([*_argv("sweep", inputs, out), "--force"]) == 0
    assert spec.read_text() == SWEEP_SPEC
    (out / MANIFEST).write_text('{"kind": "sw')
    assert main(_argv("sweep", inputs, out)) == 2
    assert f"{out / MANIFEST} is damaged" in capsys.readouterr().err
    assert main([*_argv("sweep", inputs, out), "--force"]) == 0
    assert "rebuilt the damaged" in capsys.readouterr().err
    assert json.loads((out / MANIFEST).read_text())["kind"] == "sweep"


@pytest.mark.reliability(
    tried="a truncated study.json, or a study.db that is not an SQLite database, in tune's folder",
    happens="exit 2 naming the file as damaged (not as a study of another config), before "
    "any run; --force recovers (rewrites or starts anew only that file)",
)
def test_a_damaged_study_is_named_and_force_recovers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("optuna")
    inputs = _inputs(tmp_path)
    out = tmp_path / "out"
    assert main(_argv("tune", inputs, out)) == 0
    stamp = out / "study.json"
    stamp.write_text(stamp.read_text()[:25])
    assert main(_argv("tune", inputs, out)) == 2
    err = capsys.readouterr().err
    assert f"{stamp} is damaged" in err and "another config" not in err, err
    db = out / "study.db"
    db.write_bytes(b"not a database" * 100)
    assert main([*_argv("tune", inputs, out), "--force"]) == 0
    assert "was damaged" in capsys.readouterr().err
    assert json.loads(stamp.read_text())["space"] == SPACE
    db.write_bytes(b"not a database" * 100)
    assert main(_argv("tune", inputs, out)) == 2
    err = capsys.readouterr().err
    assert f"{db} is damaged" in err and "Traceback" not in err, err


# -- run after Ctrl-C -------------------------------------------------------------------------


@pytest.mark.reliability(
    tried="Ctrl-C during fracsync run, then what its message says to do",
    happens="exit 130; partial.npz kept; the message says a run cannot resume mid-way and "
    "to rerun with --force, which then starts it again and finishes",
)
def test_run_after_ctrl_c_says_what_works(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    stop = tmp_path / "stop"
    stop.write_text("")
    (tmp_path / "stopper.py").write_text(
        textwrap.dedent(
            f"""
            import os
            from fracsync.systems import DuffingSlave

            class Stopper(DuffingSlave):
                def rhs(self, t, x, xd, u):
                    if t > 0.02 and os.path.exists({str(stop)!r}):
                        raise KeyboardInterrupt
                    return super().rhs(t, x, xd, u)
            """
        )
    )
    cfg = tmp_path / "stop.toml"
    cfg.write_text(QUICK + '[plant]\nsystem = "stopper:Stopper"\n')
    out = tmp_path / "out"
    argv = ["run", str(cfg), "--out", str(out), "--no-figures"]
    assert main(argv) == 130
    err = capsys.readouterr().err
    assert "cannot resume mid-way: rerun with --force" in err, err
    assert "rerun the same command to resume" not in err
    assert (out / "partial.npz").exists()
    stop.unlink()
    assert main(argv) == 2  # what the message does not say to do is refused, as before
    assert main([*argv, "--force"]) == 0
    names = {p.name for p in out.iterdir()}
    assert "result.npz" in names and "partial.npz" not in names


def test_the_studys_storage_errors_are_the_disks_or_a_damaged_file(tmp_path: Path) -> None:
    import sqlite3

    sqlalchemy = pytest.importorskip("sqlalchemy")
    from fracsync.experiments.store import StateDamaged
    from fracsync.experiments.tune import _storage_problem

    db = tmp_path / "study.db"

    def wrapped(text: str) -> Exception:
        return sqlalchemy.exc.OperationalError("INSERT ...", None, sqlite3.OperationalError(text))

    problem = _storage_problem(wrapped("attempt to write a readonly database"), db)
    assert isinstance(problem, OSError) and problem.errno == errno.EROFS
    assert problem.filename == str(db)
    problem = _storage_problem(wrapped("database or disk is full"), db)
    assert isinstance(problem, OSError) and problem.errno == errno.ENOSPC
    assert isinstance(_storage_problem(wrapped("file is not a database"), db), StateDamaged)
    assert _storage_problem(ValueError("a bug"), db) is None


@pytest.mark.reliability(
    tried="reproduce --force over a study's sweep folder that holds a file of the user's in runs/",
    happens="every run is computed again in place (records replaced as they are written); "
    "nothing is deleted first (it was removed with the whole folder)",
)
def test_a_forced_study_recomputes_without_deleting(tmp_path: Path) -> None:
    from fracsync.experiments.studies import run_sweeps

    spec = {
        "experiment": "toy_relaxation",
        "root_seed": 1,
        "base": {"t_final": 0.2},
        "grid": {"lam": [1.0, 2.0]},
    }
    args: dict[str, Any] = {"workers": 1, "progress": None}
    _, n_runs, n_exec = run_sweeps("toy", tmp_path, [("s", spec, None)], force=False, **args)
    assert n_exec == n_runs == 2
    mine = tmp_path / "s" / "runs" / "mine.txt"
    mine.write_text("the user's")
    _, _, n_exec = run_sweeps("toy", tmp_path, [("s", spec, None)], force=False, **args)
    assert n_exec == 0
    _, _, n_exec = run_sweeps("toy", tmp_path, [("s", spec, None)], force=True, **args)
    assert n_exec == 2 and mine.read_text() == "the user's"


@pytest.mark.reliability(
    tried="a user's folder holding a .lock file and a .staging/ folder of its own, as --out "
    "of run and sweep",
    happens="exit 2 naming them; fracsync's own lock and staging folder have names of their "
    "own (.fracsync.lock, .fracsync-staging), so the user's are never truncated or removed",
)
@pytest.mark.parametrize("command", ("run", "sweep"))
def test_the_users_lock_and_staging_names_are_not_fracsyncs(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    inputs = _inputs(tmp_path)
    out = tmp_path / "out"
    (out / ".staging").mkdir(parents=True)
    (out / ".staging" / "keep").write_text("the user's")
    (out / ".lock").write_text("another tool's lock")
    assert main(_argv(command, inputs, out)) == 2
    err = capsys.readouterr().err
    assert ".staging" in err or ".lock" in err, err
    assert (out / ".staging" / "keep").read_text() == "the user's"
    assert (out / ".lock").read_text() == "another tool's lock"
