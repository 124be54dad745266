"""A noise study of Example 1: non-singleton against singleton, type-2 against type-1.

``fracsync reproduce noise`` runs Example 1 under white measurement noise on the slave states
(``run.noise``) for the levels of :data:`NOISE_LEVELS`, with many seeds per level. Every
variant of one seed sees the *same* noise sequence (one sweep run simulates all variants with
the run's seed), so the differences are paired. It writes ``OUT/noise/noise.csv`` (mean and
95 % confidence interval per level and variant), ``noise_paired.csv`` (paired differences per
level) and ``fig_noise.png``, through the experiment ``"noise_example1"`` (sweeps
``OUT/noise/sweep_*``, resumed there).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..._atomic import write_text_atomic
from ..._errors import ConfigError
from ..._json import dumps
from ...viz import save_figure
from ...viz.studies import plot_noise
from .._files import write_csv as _write_csv
from ..closedloop import build_closed_loop, example_config, run_closed_loop
from ..config import every_network, printed_preset
from ..progress import Progress
from ..registry import RunOutput, merge_config, register_experiment
from ._sweeps import mean_ci, run_sweeps

__all__ = [
    "NOISE_LEVELS",
    "NOISE_METRICS",
    "NOISE_VARIANTS",
    "check",
    "reproduce_noise",
    "run_noise",
    "specs",
]


#: Standard deviations of the measurement noise on each slave state.
NOISE_LEVELS: tuple[float, ...] = (0.0, 0.01, 0.03, 0.1, 0.3)


#: The variants compared, as controller overrides of Example 1 with the printed preset
#: (:func:`~fracsync.experiments.config.printed_preset`; the first is the paper's).
NOISE_VARIANTS: dict[str, dict[str, Any]] = {
    "t2_nonsingleton": {},
    "t2_singleton": every_network(fuzzifier="singleton"),
    "t1_nonsingleton": every_network(kind="type1"),
}


#: Paired comparisons reported: (name, variant, reference); the difference is variant - ref.
NOISE_COMPARISONS: tuple[tuple[str, str, str], ...] = (
    ("singleton - nonsingleton (type-2)", "t2_singleton", "t2_nonsingleton"),
    ("type1 - type2 (non-singleton)", "t1_nonsingleton", "t2_nonsingleton"),
)


#: Metrics kept per variant; the first is the headline one.
NOISE_METRICS: tuple[str, ...] = (
    "steady_rms_e1",
    "steady_rms_e2",
    "mse_e1",
    "mse_e2",
    "max_e1",
    "energy_u1",
)


#: Horizon of the noise study (s), shorter than the paper's 10 s to stay within minutes.
NOISE_T_FINAL = 2.0


NOISE_SEEDS = 20


_NOISE_DEFAULTS: dict[str, Any] = {
    "t_final": NOISE_T_FINAL,
    "settle_time": 1.0,
    "noise": 0.0,
    "variants": list(NOISE_VARIANTS),
}


def _noise_configs(config: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """The closed-loop config of each variant of a noise run (``config`` as the experiment's)."""
    base = merge_config(example_config("example1"), printed_preset("example1"))  # the paper's
    run = {
        "t_final": float(config["t_final"]),
        "settle_time": float(config["settle_time"]),
        "noise": float(config["noise"]),
    }
    base = merge_config(base, {"run": run})
    out: dict[str, dict[str, Any]] = {}
    for name in config["variants"]:
        if name not in NOISE_VARIANTS:
            raise ConfigError(
                f"unknown variant {name!r}; expected one of: {', '.join(NOISE_VARIANTS)}",
                key="variants",
            )
        out[name] = merge_config(base, {"controller": NOISE_VARIANTS[name]})
    return out


def check_noise(
    config: Mapping[str, Any], given: Mapping[str, Any], seed: Any, source: str
) -> None:
    """Every variant's loop of a noise run built without running it; an error names the
    noise study's parameter (``t_final``, ``settle_time``, ``noise``, ``variants``)."""
    from ..compare.reader import SpecReader
    from ._sweeps import check_settle_before_end

    try:
        for cfg in _noise_configs(config).values():
            build_closed_loop(cfg, seed, source=source)
        check_settle_before_end(config)
    except ConfigError as exc:
        key = (exc.key or "").removeprefix("run.")
        raise ConfigError(SpecReader.bare(exc), source=source, key=key or None) from None


@register_experiment("noise_example1", defaults=_NOISE_DEFAULTS, check=check_noise)
def run_noise(config: dict[str, Any], seed: np.random.SeedSequence) -> RunOutput:
    """Example 1 with measurement noise ``config["noise"]``, every variant on the same noise.

    Returns ``<variant>.<metric>`` for each variant of ``config["variants"]`` (names of
    :data:`NOISE_VARIANTS`) and metric of :data:`NOISE_METRICS`; as trajectories each
    variant's ``t``, ``e`` and ``u`` (``<variant>.t``, ...).
    """
    metrics: dict[str, float] = {}
    traj: dict[str, Any] = {}
    for name, cfg in _noise_configs(config).items():
        # The same seed for every variant: the same noise sequence, hence paired results.
        res = run_closed_loop(cfg, seed)
        m = res.metrics(settle_time=float(config["settle_time"]))
        metrics.update({f"{name}.{k}": m[k] for k in NOISE_METRICS})
        traj.update({f"{name}.t": res.t, f"{name}.e": res.e, f"{name}.u": res.u})
    return RunOutput(metrics=metrics, trajectories=traj)


def reproduce_noise(
    out: str | os.PathLike[str],
    *,
    t_final: float | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
    levels: Sequence[float] | None = None,
    seeds: int | None = None,
    force: bool = False,
) -> dict[str, Any]:
    """The noise study of Example 1 through the sweep engine, into ``out/noise``.

    Parameters
    ----------
    out
        The output directory (``noise/`` is made in it).
    t_final
        Horizon (default :data:`NOISE_T_FINAL`); the settling time is ``min(1, t_final / 2)``.
    workers
        Worker processes of the sweeps.
    progress
        Where to report the runs done (a :class:`~fracsync.experiments.progress.Progress`).
    levels, seeds
        Noise levels (default :data:`NOISE_LEVELS`) and seeds per noisy level (default
        :data:`NOISE_SEEDS`; a level 0 is deterministic and run once).
    force
        Compute every run again (the finished ones are discarded).

    Returns
    -------
    dict
        ``rows`` (noise.csv), ``paired`` (noise_paired.csv), the horizon, seeds and levels.
    """
    target = Path(out) / "noise"
    lv = tuple(float(v) for v in (NOISE_LEVELS if levels is None else levels))
    n_seeds = NOISE_SEEDS if seeds is None else int(seeds)
    horizon = float(NOISE_T_FINAL if t_final is None else t_final)
    settle = min(float(_NOISE_DEFAULTS["settle_time"]), 0.5 * horizon)
    specs = [
        (f"sweep_{name}", _noise_spec(horizon, settle, values, reps), 1)
        for name, values, reps in _noise_sweeps(lv, n_seeds)
    ]
    # small chunks (1): runs take seconds, and the tail of the sweep is then short
    results, n_runs, n_exec = run_sweeps(
        "noise", target, specs, workers=workers, progress=progress, force=force
    )
    rows_by_level: dict[float, list[dict[str, Any]]] = {}
    for res in results.values():
        bad = [r for r in res.rows if r["status"] != "ok"]
        if bad:
            raise RuntimeError(
                f"{len(bad)} noise run(s) failed, e.g. noise={bad[0]['noise']}: {bad[0]['error']}"
            )
        for r in res.rows:
            rows_by_level.setdefault(float(r["noise"]), []).append(r)
    table: list[dict[str, Any]] = []
    paired: list[dict[str, Any]] = []
    for level in lv:
        runs = rows_by_level[level]
        for variant in NOISE_VARIANTS:
            row: dict[str, Any] = {"sigma": level, "variant": variant, "n_seeds": len(runs)}
            for m in NOISE_METRICS:
                mean, half, _ = mean_ci([r[f"{variant}.{m}"] for r in runs])
                row[m] = mean
                row[f"{m}_ci95"] = half
            table.append(row)
        for label, var, ref in NOISE_COMPARISONS:
            for m in NOISE_METRICS[:3]:
                a = np.array([r[f"{var}.{m}"] for r in runs])
                b = np.array([r[f"{ref}.{m}"] for r in runs])
                d = a - b
                mean, half, _ = mean_ci(d)
                ref_mean = float(np.mean(b))
                paired.append(
                    {
                        "sigma": level,
                        "comparison": label,
                        "metric": m,
                        "n_seeds": d.size,
                        "mean_diff": mean,
                        "ci95_lo": mean - half,
                        "ci95_hi": mean + half,
                        "rel_diff": mean / ref_mean if ref_mean else math.nan,
                        "n_ref_better": int(np.sum(d > 0)),
                        "n_ties": int(np.sum(d == 0)),
                        "significant": bool(d.size > 1 and (mean - half > 0 or mean + half < 0)),
                    }
                )
    cols = ["sigma", "variant", "n_seeds"]
    for m in NOISE_METRICS:
        cols += [m, f"{m}_ci95"]
    _write_csv(target / "noise.csv", table, cols)
    _write_csv(target / "noise_paired.csv", paired, list(paired[0]) if paired else [])
    summary: dict[str, Any] = {
        "target": str(target),
        "t_final": horizon,
        "settle_time": settle,
        "levels": list(lv),
        "seeds": n_seeds,
        "variants": {k: v for k, v in NOISE_VARIANTS.items()},
        "rows": table,
        "paired": paired,
        "n_runs": n_runs,
        "n_executed": n_exec,
    }
    write_text_atomic(target / "summary.json", dumps(summary, indent=2))
    fig = plot_noise(table, list(NOISE_VARIANTS), NOISE_METRICS[0], horizon)
    save_figure(fig, target / "fig_noise.png")
    return summary


def _noise_sweeps(levels: Sequence[float], n_seeds: int) -> list[tuple[str, list[float], int]]:
    """``(name, levels, seeds)`` of the noise sweeps: level 0 once, the noisy ones seeded."""
    sweeps = []
    if any(v == 0 for v in levels):
        sweeps.append(("clean", [0.0], 1))
    noisy = [float(v) for v in levels if v > 0]
    if noisy:
        sweeps.append(("noisy", noisy, n_seeds))
    return sweeps


def _noise_spec(
    horizon: float, settle: float, values: Sequence[float], reps: int
) -> dict[str, Any]:
    return {
        "experiment": "fracsync.experiments.studies:noise_example1",
        "root_seed": 7,
        "base": {"t_final": horizon, "settle_time": settle},
        "grid": {"noise": list(values)},
        "repeat": {"seeds": reps},
    }


def specs(t_final: float | None = None) -> list[dict[str, Any]]:
    """The sweep specs of the study (level 0 once, the noisy levels seeded)."""
    horizon = float(NOISE_T_FINAL if t_final is None else t_final)
    settle = min(float(_NOISE_DEFAULTS["settle_time"]), 0.5 * horizon)
    return [
        _noise_spec(horizon, settle, values, reps)
        for _, values, reps in _noise_sweeps(NOISE_LEVELS, NOISE_SEEDS)
    ]


def check(t_final: float | None = None) -> None:
    """Build every variant's closed loop without running it (a bad config fails now)."""
    base = merge_config(example_config("example1"), printed_preset("example1"))
    for variant, over in NOISE_VARIANTS.items():
        build_closed_loop(merge_config(base, {"controller": over}), source=f"noise ({variant})")
