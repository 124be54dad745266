"""``fracsync reproduce``: the paper's tables and figures from the shipped example configs.

Each target writes into ``OUT/<target>/``: CSV tables with the paper's values beside ours,
the figures named after the paper's numbers, the metrics of every run (JSON) and the resolved
configuration (TOML) with every choice the paper leaves open. Runs of one target are
independent and go to a process pool.
"""

from __future__ import annotations

import contextlib
import copy
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import Executor, as_completed
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ConfigError
from .._json import dumps
from ..sim import Result
from ._files import shorten as _shorten
from ._files import write_config, write_text_atomic
from ._files import write_csv as _write_csv
from .closedloop import build_closed_loop, example_config, run_closed_loop
from .example3 import plan_example3, write_example3
from .pool import SerialExecutor, default_workers, local_pool
from .progress import Progress
from .registry import merge_config
from .runcache import RunCache
from .targets import STUDY_TARGETS, TARGETS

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

#: Table 1 of the paper: MSE of e1 and e2 in Example 1.
PAPER_TABLE1: dict[str, tuple[float, float]] = {
    "sliding_mode": (2500.0, 1900.0),
    "rnt1fnn": (0.0044, 1.2902),
    "rnt2fnn": (0.0031, 1.2897),
}


@dataclass(frozen=True)
class Variant:
    """A named change of a base config (``overrides`` is a nested dict merged into it)."""

    name: str
    description: str
    overrides: Mapping[str, Any] = field(default_factory=dict)

    def config(self, base: Mapping[str, Any]) -> dict[str, Any]:
        return merge_config(base, self.overrides)


#: The paper's method as printed (Section 4's psi and NMPC): Table 1's columns and Figs. 4-8
#: reproduce it; the shipped examples run fracsync's working predictive term instead.
PRINTED: Mapping[str, Any] = {"controller": {"predictor": "printed"}}

EXAMPLE1_VARIANTS: tuple[Variant, ...] = (
    Variant(
        "rnt2fnn",
        "the paper's method as printed: RNT2FNN f_hat + u_c + the printed u_p (eq. 49)",
        PRINTED,
    ),
    Variant(
        "rnt1fnn",
        "the same with type-1 networks (RNT1FNN), widths at the interval midpoints",
        merge_config(PRINTED, {"controller": {"network": "type1"}}),
    ),
    Variant(
        "working",
        "RNT2FNN with fracsync's working predictive term (the shipped default)",
    ),
    Variant(
        "oracle_up",
        "u_p = -clip(f + d - f_hat, Max_up) from the plant's exact f and d: the best a "
        "predictive term within the bound can do (a reference)",
        {"controller": {"kind": "oracle_up"}},
    ),
    Variant(
        "singleton",
        "singleton fuzzifier instead of non-singleton",
        {"controller": {"fuzzifier": "singleton"}},
    ),
    Variant(
        "no_recurrence",
        "memberships without recurrence (lambda = 0)",
        {"controller": {"f_recurrent_weight": 0.0}},
    ),
    Variant("no_up", "without any predictive term (u_p = 0)", {"controller": {"use_up": False}}),
    Variant("no_uc", "without the compensator u_c", {"controller": {"use_uc": False}}),
    Variant("fhat_zero", "without the estimator (f_hat = 0)", {"controller": {"use_fhat": False}}),
    Variant(
        "ideal_f",
        "the plant's exact f in place of f_hat (ideal estimator, a reference)",
        {"controller": {"kind": "ideal_estimator"}},
    ),
    Variant(
        "smooth_uc",
        "smooth compensator -11 tanh(s / 0.01) instead of the sign",
        {"controller": {"compensator": "tanh", "uc_width": 0.01}},
    ),
)

#: Fig. 7: the slave tracks a square pulse (as a set-point sequence) with the same controller.
EXAMPLE1_SQUARE = Variant(
    "square_pulse",
    "tracking of a square pulse between 0 and 2 with period 4 s (Fig. 7), the printed method",
    {
        **PRINTED,
        "reference": {
            "kind": "square",
            "params": {"low": 0.0, "high": 2.0, "period": 4.0, "duty": 0.5, "start": 1.0},
        },
    },
)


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
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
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


def _table1_rows(metrics: Mapping[str, Mapping[str, float]], names: Sequence[str]) -> list[dict]:
    rows = []
    for name in names:
        pe1, pe2 = PAPER_TABLE1.get(name, (None, None))  # fracsync's extra rows: no paper value
        rows.append(
            {
                "method": name,
                "mse_e1": metrics[name]["mse_e1"],
                "mse_e2": metrics[name]["mse_e2"],
                "paper_mse_e1": pe1,
                "paper_mse_e2": pe2,
            }
        )
    return rows


_TABLE1_COLS = ["method", "mse_e1", "mse_e2", "paper_mse_e1", "paper_mse_e2"]
_ABLATION_COLS = [
    "variant",
    "description",
    "mse_e1",
    "mse_e2",
    "max_e1",
    "steady_rms_e1",
    "steady_rms_e2",
    "iae_e1",
    "energy_u1",
    "peak_u1",
]


def _plan_example1(t_final: float | None) -> dict[str, dict[str, Any]]:
    base = _shorten(example_config("example1"), t_final)
    configs = {f"example1/{v.name}": v.config(base) for v in EXAMPLE1_VARIANTS}
    configs[f"example1/{EXAMPLE1_SQUARE.name}"] = EXAMPLE1_SQUARE.config(base)
    return configs


def _metrics(results: Mapping[str, Result], prefix: str, settle: float) -> dict[str, dict]:
    n = len(prefix)
    return {
        name[n:]: res.metrics(settle_time=settle)
        for name, res in results.items()
        if name.startswith(prefix)
    }


def _prepare(
    out: Path, name: str, example: str, t_final: float | None
) -> tuple[Path, dict[str, Any], float]:
    """A part's output folder, its (shortened) base config and settling time."""
    target = out / name
    target.mkdir(parents=True, exist_ok=True)
    base = _shorten(example_config(example), t_final)
    return target, base, float(base["run"].get("settle_time", 2.0))


def _write_example1(
    results: Mapping[str, Result], out: Path, t_final: float | None
) -> dict[str, Any]:
    """Example 1: Table 1 (proposed columns), the ablation, the square pulse, Figs. 4-7."""
    from ..viz import plot_control, plot_errors, plot_synchronization, plot_tracking, save_figure

    target, base, settle = _prepare(out, "example1", "example1", t_final)
    metrics = _metrics(results, "example1/", settle)
    table1 = _table1_rows(metrics, ("rnt2fnn", "rnt1fnn", "working", "oracle_up"))
    _write_csv(target / "table1.csv", table1, _TABLE1_COLS)
    ablation = [
        {"variant": v.name, "description": v.description, **metrics[v.name]}
        for v in EXAMPLE1_VARIANTS
    ]
    _write_csv(target / "ablation.csv", ablation, _ABLATION_COLS)
    windows = table2_windows(results["example1/rnt2fnn"])
    _write_csv(
        target / "table2_windows.csv",
        windows,
        ["samples", "rss_e1", "rss_e2", "paper_rss_e1", "paper_rss_e2"],
    )
    sq = metrics[EXAMPLE1_SQUARE.name]
    tracking = [{"reference": "square_pulse", "description": EXAMPLE1_SQUARE.description, **sq}]
    _write_csv(
        target / "tracking.csv",
        tracking,
        ["reference", "description", "mse_e1", "rss_e1", "iae_e1", "steady_rms_e1", "peak_u1"],
    )
    main = results["example1/rnt2fnn"]
    end = float(main.t[-1])
    save_figure(
        plot_synchronization(main, title="Fig. 4: synchronization, Example 1"), target / "fig04.png"
    )
    save_figure(
        plot_errors(main, title="Fig. 5: errors e = x - y, Example 1", zoom=(settle, end)),
        target / "fig05.png",
    )
    save_figure(
        plot_control(main, parts=["u_fhat", "u_c", "u_p"], title="Fig. 6: control, Example 1"),
        target / "fig06.png",
    )
    save_figure(
        plot_tracking(
            results[f"example1/{EXAMPLE1_SQUARE.name}"],
            title="Fig. 7: square-pulse tracking, Example 1",
        ),
        target / "fig07.png",
    )
    write_text_atomic(target / "metrics.json", dumps(metrics, indent=2, sort_keys=True))
    write_config(
        target / "config.toml",
        base,
        "# Resolved configuration of Example 1 (rnt2fnn); variants change the keys named in\n"
        "# ablation.csv. The choices the paper leaves open:\n"
        "# fracsync/experiments/data/example1.toml",
    )
    return {
        "target": str(target),
        "metrics": metrics,
        "table1": table1,
        "ablation": ablation,
        "tracking": tracking,
        "table2_windows": windows,
        "config": base,
    }


#: Table 2 of the paper at kappa = 1 (Example 1's own delay, the same run as Table 1's).
PAPER_TABLE2_EXAMPLE1 = (1.7049, 7.6933)

#: Start times of the windows over which Table 2's ``sqrt(sum e^2)`` is recomputed.
_WINDOW_STARTS = (0.0, 0.01, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0)


def table2_windows(result: Result) -> list[dict[str, Any]]:
    """Table 2's ``sqrt(sum e_i^2)`` of Example 1 over ``t >= t0`` and on every 10th sample.

    The hypothesis to test: that the paper left out the initial transient, or summed over
    10^3 samples (the ``dt = 0.01`` grid) rather than 10^4.
    """
    e, t = result.e, result.t
    rows = []
    for t0 in _WINDOW_STARTS:
        m = t >= t0
        rows.append(
            {
                "samples": f"t >= {t0:g} s",
                "rss_e1": float(np.sqrt(np.sum(e[m, 0] ** 2))),
                "rss_e2": float(np.sqrt(np.sum(e[m, 1] ** 2))),
            }
        )
    for t0 in (0.0, 0.1):
        m = t[::10] >= t0
        rows.append(
            {
                "samples": f"every 10th sample, t >= {t0:g} s",
                "rss_e1": float(np.sqrt(np.sum(e[::10, 0][m] ** 2))),
                "rss_e2": float(np.sqrt(np.sum(e[::10, 1][m] ** 2))),
            }
        )
    pe1, pe2 = PAPER_TABLE2_EXAMPLE1
    for row in rows:
        row["paper_rss_e1"], row["paper_rss_e2"] = pe1, pe2
    return rows


def _plan_table1(t_final: float | None) -> dict[str, dict[str, Any]]:
    base = _shorten(example_config("example1"), t_final)
    configs = {f"example1/{v.name}": v.config(base) for v in EXAMPLE1_VARIANTS[:2]}
    configs["table1/sliding_mode"] = merge_config(base, {"controller": {"kind": "sliding_mode"}})
    return configs


def _write_table1(
    results: Mapping[str, Result], out: Path, t_final: float | None
) -> dict[str, Any]:
    """Table 1 complete (sliding mode, RNT1FNN, RNT2FNN) and Fig. 8."""
    from ..viz import plot_comparison, save_figure

    target, _, settle = _prepare(out, "table1", "example1", t_final)
    metrics = {
        "sliding_mode": results["table1/sliding_mode"].metrics(settle_time=settle),
        "rnt1fnn": results["example1/rnt1fnn"].metrics(settle_time=settle),
        "rnt2fnn": results["example1/rnt2fnn"].metrics(settle_time=settle),
    }
    rows = _table1_rows(metrics, ("sliding_mode", "rnt1fnn", "rnt2fnn"))
    _write_csv(target / "table1.csv", rows, _TABLE1_COLS)
    extra = [{"method": k, **v} for k, v in metrics.items()]
    _write_csv(
        target / "metrics.csv",
        extra,
        [
            "method",
            "mse_e1",
            "mse_e2",
            "rss_e1",
            "rss_e2",
            "max_e1",
            "steady_rms_e1",
            "peak_u1",
            "energy_u1",
        ],
    )
    save_figure(
        plot_comparison(
            {
                "(a) sliding mode (Lin & Lee 2011, reconstructed)": results["table1/sliding_mode"],
                "(b) proposed (RNT2FNN)": results["example1/rnt2fnn"],
            },
            title="Fig. 8: synchronization errors, Example 1",
        ),
        target / "fig08.png",
    )
    return {"target": str(target), "rows": rows, "metrics": metrics}


#: Table 2 of the paper at kappa = 10 (tau = 0.01, Example 2's own delay): sqrt(sum e_i^2).
PAPER_EXAMPLE2_RSS = (3.8893, 3.9253, 17.1248)


def _plan_example2(t_final: float | None) -> dict[str, dict[str, Any]]:
    base = _shorten(example_config("example2"), t_final)
    return {
        "example2/rnt2fnn": merge_config(base, PRINTED),  # the paper's method (Figs. 9-12)
        "example2/working": base,  # as shipped: the working predictive term
        "example2/hps": merge_config(base, {"controller": {"kind": "hps"}}),
    }


def _write_example2(
    results: Mapping[str, Result], out: Path, t_final: float | None
) -> dict[str, Any]:
    """Example 2: per-channel metrics beside the HPS baseline; Figs. 9-12."""
    from ..viz import (
        error_limits,
        plot_control,
        plot_errors,
        plot_synchronization,
        save_figure,
    )

    target, base, settle = _prepare(out, "example2", "example2", t_final)
    ours = results["example2/rnt2fnn"]
    hps = results["example2/hps"]
    mo, mh = ours.metrics(settle_time=settle), hps.metrics(settle_time=settle)
    mw = results["example2/working"].metrics(settle_time=settle)
    rows = []
    for i in (1, 2, 3):
        rows.append(
            {
                "channel": f"e{i}",
                "mse_rnt2fnn": mo[f"mse_e{i}"],
                "mse_working": mw[f"mse_e{i}"],
                "mse_hps": mh[f"mse_e{i}"],
                "rss_rnt2fnn": mo[f"rss_e{i}"],
                "rss_working": mw[f"rss_e{i}"],
                "rss_hps": mh[f"rss_e{i}"],
                "paper_rss": PAPER_EXAMPLE2_RSS[i - 1],
                "max_after_settle_rnt2fnn": mo[f"max_e{i}"],
                "max_after_settle_working": mw[f"max_e{i}"],
                "max_after_settle_hps": mh[f"max_e{i}"],
            }
        )
    _write_csv(target / "channels.csv", rows, list(rows[0]))
    save_figure(
        plot_synchronization(ours, title="Fig. 9: synchronization, Example 2"), target / "fig09.png"
    )
    save_figure(
        plot_control(ours, parts=[], title="Fig. 10: control signals u1..u3, Example 2"),
        target / "fig10.png",
    )
    # Figs. 11 and 12 are read side by side: one y-scale per component for both
    limits = error_limits([hps, ours], settle)
    save_figure(
        plot_errors(
            hps,
            title="Fig. 11: errors, hybrid projective synchronization "
            "(Wang et al. 2014, reconstructed), Example 2 (same scale as Fig. 12)",
            limits=limits,
        ),
        target / "fig11.png",
    )
    save_figure(
        plot_errors(
            ours,
            title="Fig. 12: errors, proposed method, Example 2 (same scale as Fig. 11)",
            limits=limits,
        ),
        target / "fig12.png",
    )
    metrics = {"rnt2fnn": mo, "working": mw, "hps": mh}
    write_text_atomic(target / "metrics.json", dumps(metrics, indent=2, sort_keys=True))
    write_config(
        target / "config.toml",
        base,
        "# Resolved configuration of Example 2 (rnt2fnn). The choices the paper leaves "
        "open:\n# fracsync/experiments/data/example2.toml",
    )
    return {"target": str(target), "rows": rows, "metrics": metrics, "config": base}


PARTS: dict[str, Part] = {
    "example1": Part("example1", _plan_example1, _write_example1),
    "table1": Part("table1", _plan_table1, _write_table1),
    "example2": Part("example2", _plan_example2, _write_example2),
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
    if t_final is not None and not (isinstance(t_final, (int, float)) and t_final > 0):
        raise ValueError(f"t_final must be a positive number of seconds, got {t_final!r}")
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
        If ``out`` is a file, or a folder that cannot be created or written to.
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
        raise ConfigError(f"cannot write to --out {str(path)!r}: {exc.strerror or exc}") from None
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
