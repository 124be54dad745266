"""Running a sweep: every unfinished point, in chunks, on any executor (:func:`run_sweep`)."""

from __future__ import annotations

import contextlib
import copy
import math
import os
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..._atomic import TMP_PREFIX
from ..._errors import ConfigError, SimulationDiverged
from ..._validation import check_positive_int, expected, is_real
from ..pool import SerialExecutor, default_workers, open_pool
from ..registry import (
    Experiment,
    get_experiment,
)
from ..store import SWEEP, output_folder
from .records import (
    STATUSES,
    SweepResult,
    _check_spec_dir,
    _describe,
    _Outcome,
    _read_record,
    _write_outcome,
    _write_summary,
)
from .spec import METRIC_BOUND, RunPoint, SweepSpec, load_spec

__all__ = ["SweepError", "dask_executor", "provenance", "run_sweep"]


class SweepError(RuntimeError):
    """The executor itself failed (a worker died, the cluster went away); rerun to resume."""


@dataclass(frozen=True)
class _Task:
    """What a worker needs to run one point: the point and how (picklable, no spec)."""

    point: RunPoint
    experiment: str
    module: str
    save_trajectories: bool
    metric_bound: float = METRIC_BOUND
    timeout: float | None = None


def _run_chunk(tasks: Sequence[_Task]) -> list[_Outcome]:
    """Run several points one after the other (one executor task, to amortise its overhead)."""
    return [_run_one(task) for task in tasks]


class _RunTimedOut(BaseException):
    """Raised by the alarm inside a run that outlived its timeout (not an ``Exception``, so
    that an experiment's own ``except Exception`` cannot swallow it)."""


@contextlib.contextmanager
def _alarm(seconds: float | None) -> Iterator[None]:
    """Raise :class:`_RunTimedOut` in this thread after ``seconds`` (main thread only)."""
    usable = (
        seconds is not None
        and hasattr(signal, "setitimer")
        and threading.current_thread() is threading.main_thread()
    )
    if not usable:
        yield
        return

    def fire(signum: int, frame: Any) -> None:
        raise _RunTimedOut()

    old = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_REAL, float(seconds))  # type: ignore[arg-type]
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)


def provenance() -> dict[str, str]:
    """What computes a run here: the fracsync version, the arithmetic path, numpy's version."""
    from ..._jit import jit_default
    from ..._version import __version__

    return {
        "fracsync": __version__,
        "path": "compiled" if jit_default() else "numpy",
        "numpy": np.__version__,
    }


def _beyond(metrics: Mapping[str, Any], bound: float) -> str:
    """The first metric whose magnitude exceeds ``bound`` (or is infinite), described."""
    for name, value in metrics.items():
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if math.isinf(value) or abs(value) > bound:
                return f"metric {name} = {value:.4g} is beyond the bound {bound:.4g}"
    return ""


class _NoTrajectories(Exception):
    """A run asked for trajectories returned none."""


def _run_one(task: _Task) -> _Outcome:
    point = task.point
    start = time.perf_counter()
    status, error, tb = "ok", "", ""
    metrics: dict[str, float] = {}
    trajectories = None
    try:
        exp = get_experiment(task.experiment, task.module)
        with _alarm(task.timeout):
            out = exp(copy.deepcopy(dict(point.config)), point.seed)
        metrics = dict(out.metrics)
        if task.save_trajectories:
            trajectories = dict(out.trajectories)
            if not trajectories:  # asked for and silently absent would read as saved
                raise _NoTrajectories(
                    f"experiment {task.experiment!r} returned no trajectories but the spec "
                    "asks for them (save_trajectories = true): return them as "
                    "RunOutput(trajectories=...), or set save_trajectories = false"
                )
        error = _beyond(metrics, task.metric_bound)
        if error:
            status = "flagged"
    except _NoTrajectories as exc:
        status, error, metrics = "failed", str(exc), {}
    except _RunTimedOut:
        status, error = "timed_out", f"longer than the timeout of {task.timeout:g} s"
    except SimulationDiverged as exc:
        status, error = "diverged", str(exc)
    except Exception as exc:  # any failure of one run is data, not a reason to stop the sweep
        status, error, tb = "failed", f"{type(exc).__name__}: {exc}", traceback.format_exc()
    record = {
        "run_id": point.run_id,
        "index": point.index,
        "repeat": point.repeat,
        "experiment": task.experiment,
        "params": dict(point.params),
        "status": status,
        "error": error,
        "metrics": metrics,
        "seed": {"entropy": point.seed.entropy, "spawn_key": list(point.seed.spawn_key)},
        "elapsed_s": time.perf_counter() - start,
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "provenance": provenance(),
        "traceback": tb,
        "trajectories": None,  # set when the file is written (name, size, hash)
    }
    return _Outcome(record, trajectories)


def dask_executor(address: str) -> tuple[Executor, int, Callable[[], None]]:
    """An executor on the Dask scheduler at ``address``: ``(executor, threads, close)``.

    Raises
    ------
    ImportError
        Without the ``distributed`` package (the ``fracsync[dask]`` extra).
    SweepError
        If the scheduler cannot be reached within 10 s.
    """
    try:
        from distributed import Client
    except ImportError as exc:
        raise ImportError(
            "running a sweep on a Dask cluster needs the 'distributed' package: "
            "pip install 'fracsync[dask]'"
        ) from exc
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise SweepError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
    threads = sum(int(w.get("nthreads", 1)) for w in client.scheduler_info()["workers"].values())
    return client.get_executor(pure=False), max(threads, 1), client.close


def run_sweep(
    spec: str | os.PathLike[str] | Mapping[str, Any] | SweepSpec,
    out_dir: str | os.PathLike[str],
    *,
    executor: Executor | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk_size: int | None = None,
    progress: bool = True,
    force: bool = False,
    retry_failed: bool = False,
    on_run: Callable[[int, int], None] | None = None,
    timeout: float | None = None,
    points: Sequence[RunPoint] | None = None,
    recompute: bool = False,
) -> SweepResult:
    """Run every point of a sweep that is not finished yet, and write the summary.

    Parameters
    ----------
    spec
        A path to a TOML spec, a dict with the same content, or a :class:`SweepSpec`.
    out_dir
        Output directory (created); rerunning into it resumes the sweep.
    executor
        Any :class:`concurrent.futures.Executor` to run on (left open). Overrides ``workers``
        and ``scheduler``.
    workers
        Size of the local process pool (default: the usable CPUs); ``1`` runs serially in this
        process.
    scheduler
        Address of a Dask scheduler (``"tcp://host:8786"``); needs ``fracsync[dask]``.
    chunk_size
        Runs per executor task (default: about four tasks per worker, at most 16 runs each).
        At most two chunks per worker are in flight; a killed sweep loses at most those.
    progress
        Show a progress bar (only when standard error is a terminal).
    force
        Continue in a directory whose saved spec differs from ``spec``.
    retry_failed
        Run again the runs recorded as failed or diverged.
    on_run
        Called as ``on_run(done, total)`` once the finished runs are known and after each run
        (for a caller's own progress report).
    timeout
        Seconds a run may take; a longer one stops and is recorded ``timed_out`` (enforced in
        the local pool and in serial runs, not on Dask workers, which run tasks in threads).
    points
        The runs to make instead of ``spec.points()``, for a driver that builds its own runs
        on this engine (:func:`fracsync.experiments.compare.run_compare`: variants paired by
        draw). Each needs a unique ``run_id``; ``spec`` then only names the experiment, is
        copied to ``spec.toml`` and is compared on resume.
    recompute
        Compute every run again, finished ones included (their records are replaced as the
        new ones are written; nothing is deleted first).

    Returns
    -------
    SweepResult

    Raises
    ------
    ConfigError
        For a malformed spec, a directory started with another spec (or whose saved spec is
        damaged), or finished runs in it computed by another fracsync version, arithmetic
        path or numpy (their provenance differs; with ``force`` they are computed again);
        before any run. A folder that holds another output, or (with ``force``) anything
        fracsync did not write, is refused (:func:`fracsync.experiments.store.output_folder`);
        :class:`~fracsync.experiments.store.FolderBusy` if another process writes into it.
    SweepError
        If the executor itself fails (a worker process dies); what finished is kept.
    """
    if not isinstance(spec, SweepSpec):
        spec = load_spec(spec)
    if workers is not None:
        check_positive_int("workers", workers)
    if chunk_size is not None:
        check_positive_int("chunk_size", chunk_size)
    if timeout is not None and not (is_real(timeout) and timeout > 0):
        raise expected("timeout", "a positive number of seconds", timeout)
    points = spec.points() if points is None else list(points)
    if len({p.run_id for p in points}) != len(points):
        raise ValueError("points must have distinct run_ids")
    exp = get_experiment(spec.experiment)
    out = Path(out_dir)
    with output_folder(out, SWEEP, force=force):
        runs_dir = out / "runs"
        runs_dir.mkdir(exist_ok=True)
        _check_spec_dir(out, spec, force)
        for tmp in runs_dir.glob(f"{TMP_PREFIX}*"):  # left by a killed sweep
            with contextlib.suppress(OSError):
                tmp.unlink()
        records: dict[str, Any] = {}
        here = provenance()
        stale: dict[str, dict[str, Any]] = {}
        for p in points:
            rec = _read_record(
                runs_dir / f"{p.run_id}.json", p.run_id, trajectories=spec.save_trajectories
            )
            if rec is None or recompute or (retry_failed and rec["status"] != "ok"):
                continue
            if rec.get("provenance") != here:
                stale[p.run_id] = rec
                continue
            records[p.run_id] = rec
        if stale and not force:
            raise ConfigError(
                f"{len(stale)} finished run(s) in {out} were computed by "
                f"{_describe(next(iter(stale.values())).get('provenance'))}, this environment "
                f"is {_describe(here)}; resume where they were computed, use another output "
                "directory, or --force (force=True) to compute them again here",
                source=spec.source,
            )
        pending = [p for p in points if p.run_id not in records]
        if on_run is not None:
            on_run(len(records), len(points))
        n_executed = 0
        try:
            if pending:
                n_executed = _execute(
                    spec,
                    exp,
                    pending,
                    records,
                    runs_dir,
                    executor=executor,
                    workers=workers,
                    scheduler=scheduler,
                    chunk_size=chunk_size,
                    progress=progress,
                    n_total=len(points),
                    on_run=on_run,
                    timeout=timeout,
                )
        finally:
            # After an interrupt, a run may be on disk but not yet in ``records``: the summary
            # describes what is on disk.
            for p in pending:
                if p.run_id not in records and p.run_id not in stale:
                    rec = _read_record(
                        runs_dir / f"{p.run_id}.json", p.run_id, trajectories=spec.save_trajectories
                    )
                    if rec is not None:
                        records[p.run_id] = rec
            path, rows = _write_summary(out, spec, points, records)
    counts = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    return SweepResult(out, path, rows, len(points), n_executed, counts)


def _execute(
    spec: SweepSpec,
    exp: Experiment,
    pending: Sequence[RunPoint],
    records: dict[str, Any],
    runs_dir: Path,
    *,
    executor: Executor | None,
    workers: int | None,
    scheduler: str | None,
    chunk_size: int | None,
    progress: bool,
    n_total: int,
    on_run: Callable[[int, int], None] | None = None,
    timeout: float | None = None,
) -> int:
    """Submit the pending runs in chunks, write each outcome as its chunk returns."""
    cleanup: Callable[[], None] = lambda: None  # noqa: E731
    interrupted = True  # until the loop below completes
    if executor is not None:
        n_workers = int(getattr(executor, "_max_workers", 0) or default_workers())
    elif scheduler is not None:
        executor, n_workers, cleanup = dask_executor(scheduler)
    elif workers == 1:
        executor, n_workers = SerialExecutor(), 1
    else:
        n_workers = min(workers or default_workers(), len(pending))
        if n_workers > 1:  # the workers then only load the kernels
            from ..warmup import warm_kernels

            warm_kernels((p.config for p in pending), exp.name)
        executor, close = open_pool(n_workers)

        def cleanup() -> None:
            # After an interrupt, do not wait for the chunks in flight: their results are lost.
            close(interrupted)

    serial = isinstance(executor, SerialExecutor)
    if chunk_size is None:
        chunk_size = 1 if serial else max(1, min(16, len(pending) // (4 * n_workers)))
    tasks = [
        _Task(p, exp.name, exp.module, spec.save_trajectories, spec.metric_bound, timeout)
        for p in pending
    ]
    chunks = iter([tasks[i : i + chunk_size] for i in range(0, len(tasks), chunk_size)])
    max_in_flight = 1 if serial else 2 * n_workers
    n_failed = sum(r["status"] != "ok" for r in records.values())
    n_executed = 0

    from tqdm.auto import tqdm

    bar = tqdm(
        total=n_total,
        initial=len(records),
        unit="run",
        desc=f"sweep {exp.name}",
        disable=not (progress and sys.stderr.isatty()),
        dynamic_ncols=True,
    )
    bar.set_postfix(failed=n_failed, remaining=n_total - len(records), refresh=False)
    in_flight: dict[Future[list[_Outcome]], list[_Task]] = {}
    try:

        def submit_next() -> None:
            chunk = next(chunks, None)
            if chunk is not None:
                in_flight[executor.submit(_run_chunk, chunk)] = chunk

        for _ in range(max_in_flight):
            submit_next()
        failure: tuple[list[_Task], Exception] | None = None
        while in_flight:
            done, _ = wait(list(in_flight), return_when=FIRST_COMPLETED)
            for future in sorted(done, key=lambda f: in_flight[f][0].point.index):
                chunk = in_flight.pop(future)
                try:
                    outcomes = future.result()
                except Exception as exc:
                    # Stop submitting, but keep whatever the chunks in flight still deliver.
                    failure = failure or (chunk, exc)
                    continue
                for outcome in outcomes:
                    _write_outcome(runs_dir, outcome)
                    records[outcome.record["run_id"]] = outcome.record
                    n_executed += 1
                    n_failed += outcome.record["status"] != "ok"
                    bar.update(1)
                    bar.set_postfix(
                        failed=n_failed, remaining=n_total - len(records), refresh=False
                    )
                    if on_run is not None:
                        on_run(len(records), n_total)
                if failure is None:
                    submit_next()
        if failure is not None:
            bad, error = failure
            raise SweepError(
                f"the executor failed on runs {bad[0].point.index}..{bad[-1].point.index} "
                f"({type(error).__name__}: {error}); {len(records)} of {n_total} runs are "
                "finished and kept, rerun the same command to resume"
            ) from error
        interrupted = False
    finally:
        for future in in_flight:
            future.cancel()
        bar.close()
        cleanup()
    return n_executed
