"""``fracsync reproduce``: the paper's tables and figures from the shipped example configs.

Each target writes into ``OUT/<target>/``: CSV tables with the paper's values beside ours,
the figures named after the paper's numbers, the metrics of every run (JSON) and the resolved
configuration (TOML) with every choice the paper leaves open. Runs of one target are
independent and go to a process pool.

This module plans, checks and runs; what each part computes and writes is in its own module:
:mod:`.example1` (Example 1 and Table 1), :mod:`.example2`, :mod:`.example3`, and the studies
(:mod:`.studies`, :mod:`.claims`).
"""

from __future__ import annotations

import contextlib
import copy
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import Executor, as_completed
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from .._errors import ConfigError
from .._validation import check_positive_int, expected, is_real
from ..sim import Result
from ._files import write_config
from .closedloop import build_closed_loop, run_closed_loop
from .example1 import (
    PAPER_TABLE1,
    Variant,
    plan_example1,
    plan_table1,
    write_example1,
    write_table1,
)
from .example2 import plan_example2, write_example2
from .example3 import plan_example3, write_example3
from .pool import SerialExecutor, default_workers, local_pool
from .progress import Progress
from .runcache import RunCache
from .store import REPRODUCE, output_folder
from .targets import STUDY_TARGETS, TARGETS
from .warmup import warm_kernels

__all__ = [
    "PAPER_TABLE1",
    "PARTS",
    "TARGETS",
    "Part",
    "Plan",
    "Variant",
    "check_output_dir",
    "plan_reproduction",
    "reproduce",
    "run_variants",
    "write_config",
]


def _run_one(job: tuple[str, dict[str, Any]]) -> tuple[str, Result]:
    name, cfg = job
    return name, run_closed_loop(cfg)


def _results_as_done(
    executor: Executor, jobs: Sequence[tuple[str, dict[str, Any]]]
) -> Iterator[tuple[str, Result]]:
    """``(name, result)`` of every job as it finishes (one by one on a serial executor)."""
    if isinstance(executor, SerialExecutor):
        for job in jobs:
            yield _run_one(job)
        return
    futures = [executor.submit(_run_one, job) for job in jobs]
    for future in as_completed(futures):
        yield future.result()


def run_variants(
    configs: Mapping[str, Mapping[str, Any]],
    *,
    workers: int | None = None,
    executor: Executor | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Result]:
    """Run named resolved configs, in parallel; returns ``{name: Result}`` in input order.

    ``workers`` processes of :func:`fracsync.experiments.pool.local_pool` (default: the
    usable CPUs, at most one per run; ``1`` runs here), or any ``executor``. ``progress`` is
    called with each name as its run finishes.
    """
    jobs = [(name, copy.deepcopy(dict(cfg))) for name, cfg in configs.items()]
    results: dict[str, Result] = {}
    n_workers = _check_workers(workers, len(jobs))
    with contextlib.ExitStack() as stack:
        ex = executor if executor is not None else stack.enter_context(local_pool(n_workers))
        for name, res in _results_as_done(ex, jobs):
            results[name] = res
            if progress:
                progress(name)
    return {name: results[name] for name, _ in jobs}


def _check_workers(workers: int | None, n_jobs: int) -> int:
    """The pool size for ``n_jobs`` runs: ``workers`` (checked) or the usable CPUs."""
    if workers is None:
        return max(1, min(n_jobs, default_workers()))
    check_positive_int("workers", workers)
    return max(1, min(n_jobs, workers))


@dataclass(frozen=True)
class Part:
    """One piece of a reproduction: the runs it needs and how to write its files.

    ``plan(base_configs)`` returns ``{run_name: resolved config}``; ``write(results, out)``
    writes ``out/<name>/...`` from the finished runs and returns a summary for the report.
    """

    name: str
    plan: Callable[[float | None], dict[str, dict[str, Any]]]
    write: Callable[[Mapping[str, Result], Path, float | None], dict[str, Any]]


PARTS: dict[str, Part] = {
    "example1": Part("example1", plan_example1, write_example1),
    "table1": Part("table1", plan_table1, write_table1),
    "example2": Part("example2", plan_example2, write_example2),
    "example3": Part("example3", plan_example3, write_example3),
}


@dataclass(frozen=True)
class Plan:
    """A checked reproduction: its parts' runs and the studies, before anything is computed."""

    target: str
    parts: tuple[Part, ...]
    runs: dict[str, dict[str, Any]]  # every run of the parts, by name (shared runs once)
    part_runs: dict[str, tuple[str, ...]]  # the runs each part needs
    studies: tuple[str, ...]


def plan_reproduction(target: str, t_final: float | None = None) -> Plan:
    """The runs and studies of ``target``, every config built once so that a bad one fails now.

    Raises
    ------
    ValueError
        An unknown target or a non-positive ``t_final``.
    ConfigError
        A config (shipped or changed) that would fail when its run starts.
    """
    try:
        names = TARGETS[target]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown target {target!r}; available: {', '.join(sorted(TARGETS))}"
        ) from None
    if t_final is not None and not (is_real(t_final) and t_final > 0):
        raise expected("t_final", "a positive number of seconds", t_final)
    parts = tuple(PARTS[name] for name in names if name not in STUDY_TARGETS)
    runs: dict[str, dict[str, Any]] = {}
    part_runs: dict[str, tuple[str, ...]] = {}
    for part in parts:
        planned = part.plan(t_final)
        part_runs[part.name] = tuple(planned)
        runs.update(planned)
    for name, cfg in runs.items():
        build_closed_loop(cfg, source=f"reproduce {target}: run {name}")
    studies = tuple(name for name in names if name in STUDY_TARGETS)
    for name in studies:
        if name == "claims":
            from .claims import check_claims

            check_claims(t_final)
        else:
            from .studies import check_study

            check_study(name, t_final)
    return Plan(target, parts, runs, part_runs, studies)


def check_output_dir(out: str | os.PathLike[str]) -> Path:
    """``out`` as a folder that exists and can be written to (created if missing).

    Raises
    ------
    ConfigError
        If ``out`` is a file.
    OSError
        If ``out`` cannot be created or written to (naming it: a read-only or full disk, no
        permission, a file where a parent folder should be).
    """
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"--out {str(path)!r} is a file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".fracsync-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OSError(exc.errno, f"cannot write to --out: {exc.strerror}", str(path)) from None
    return path


def _check_figures() -> None:
    """The figures need matplotlib: say so before computing anything."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise ConfigError(
            "reproduce writes figures and needs matplotlib: pip install matplotlib"
        ) from None


#: The folder under ``--out`` that keeps every finished run (see :mod:`.runcache`).
CACHE_DIR = ".fracsync-cache"


def reproduce(
    target: str,
    out: str | os.PathLike[str],
    *,
    t_final: float | None = None,
    workers: int | None = None,
    force: bool = False,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Reproduce ``target`` (a key of :data:`TARGETS`) into ``out``.

    Everything is checked first (the target, ``out``, the figures' dependency, every config),
    then every run the target's parts need goes to one pool (shared runs are done once). Each
    finished run is kept under ``out/.fracsync-cache`` (keyed by its resolved config, the
    fracsync version and the arithmetic path) and each part writes its files as soon as its
    runs are done, so an interrupted reproduction resumes where it stopped: a rerun computes
    nothing that finished. The studies resume the same way through the sweep engine.
    ``target = "all"`` also writes ``out/report.md``.

    Parameters
    ----------
    target
        A key of :data:`TARGETS`.
    out
        The output folder (created).
    t_final
        Shorten every run to this horizon (s); the numbers are then not the paper's.
    workers
        Worker processes (default: the usable CPUs; ``1`` runs in this process).
    force
        Compute everything again, ignoring finished runs.
    progress
        Where to report the parts' progress (default: nothing).

    Returns
    -------
    dict
        ``target`` (where it was written), ``parts`` (each part's summary), ``runs``,
        ``computed`` and ``reused`` (counts of closed-loop runs and study runs), and
        ``report`` for ``"all"``.
    """
    plan = plan_reproduction(target, t_final)
    n_workers = _check_workers(workers, max(1, len(plan.runs)))
    outp = check_output_dir(out)
    _check_figures()
    progress = progress if progress is not None else Progress()
    # one reproduction per folder; only fracsync's entries are written over
    with output_folder(outp, REPRODUCE, force=force, what="fracsync reproduce"):
        cache = RunCache(outp / CACHE_DIR)
        results: dict[str, Result] = {}
        pending: list[tuple[str, dict[str, Any]]] = []
        for name, cfg in plan.runs.items():
            res = None if force else cache.get(cfg)
            if res is None:
                pending.append((name, copy.deepcopy(cfg)))
            else:
                results[name] = res
        computed = {name for name, _ in pending}
        summaries: dict[str, Any] = {}

        def write_ready() -> None:
            for part in plan.parts:
                needs = plan.part_runs[part.name]
                if part.name not in summaries and all(r in results for r in needs):
                    summaries[part.name] = part.write(results, outp, t_final)
                    reused = not any(r in computed for r in needs)
                    progress.finish(part.name, str(outp / part.name), "reused" if reused else "")

        try:
            for part in plan.parts:
                needs = plan.part_runs[part.name]
                progress.start(part.name, len(needs))
                progress.advance(part.name, sum(r in results for r in needs))
            write_ready()
            if pending:
                if min(n_workers, len(pending)) > 1:  # the workers then only load the kernels
                    warm_kernels(cfg for _, cfg in pending)
                with local_pool(min(n_workers, len(pending))) as ex:
                    for name, res in _results_as_done(ex, pending):
                        cache.put(plan.runs[name], res)
                        results[name] = res
                        for part in plan.parts:
                            if name in plan.part_runs[part.name]:
                                progress.advance(part.name)
                        write_ready()
            n_runs, n_computed = len(plan.runs), len(computed)
            for name in plan.studies:
                from .claims import run_claims
                from .studies import run_study

                run = run_claims if name == "claims" else partial(run_study, name)
                summaries[name] = run(
                    outp, t_final=t_final, workers=workers, progress=progress, force=force
                )
                n_runs += int(summaries[name].get("n_runs", 0))
                n_computed += int(summaries[name].get("n_executed", 0))
        finally:
            progress.close()
        summary: dict[str, Any] = {
            "target": str(outp / target if len(TARGETS[target]) == 1 else outp),
            "parts": summaries,
            "runs": n_runs,
            "computed": n_computed,
            "reused": n_runs - n_computed,
        }
        if target == "all":
            from .report import write_report

            summary["report"] = str(write_report(outp, summaries, t_final=t_final))
    return summary
