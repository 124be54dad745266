"""Compare variants of an experiment over a population, paired by draw: ``fracsync compare``.

A claim such as "type-2 has a smaller steady error than type-1" is a statement about a
population of runs, not about one trajectory. A compare spec (TOML, see ``docs/compare.md``)
names a base experiment, two or more **variants** (nested overrides of its config), a
**population** (draws of initial conditions, delays or any config value, optionally crossed
with a grid, plus one noise/random-delay seed per draw) and the metrics to compare. Every
variant runs on every draw with the *same* drawn values and the *same* seed, so the
comparison is paired; :mod:`fracsync.experiments.paired` gives per metric the mean paired
relative difference ``(m_B - m_A) / m_A``, its 95 % t-interval, the sign counts and a verdict
that names a winner only where the interval excludes 0.

The runs go through the sweep engine (:func:`fracsync.experiments.sweep.run_sweep`): a process
pool or a Dask cluster, resumable (a rerun computes only what is missing), one JSON record per
run. :func:`run_compare` writes::

    DIR/spec.toml      what defines the runs (base, seed, window, variants, population)
    DIR/compare.toml   the whole compare spec, copied
    DIR/runs/          one record per finished run (the sweep's store)
    DIR/summary.csv    one row per run: variant, draw, drawn values, status, metrics
    DIR/pairs.csv      one row per (comparison, stratum, metric, draw): m_A, m_B, d
    DIR/compare.csv    one row per (comparison, stratum, metric): the statistics; its first
                       ten columns are a claims row (claim, metric, population, n,
                       mean_rel_diff, ci_low, ci_high, wins_a, wins_b, verdict)
    DIR/compare.md     the same as a Markdown table
    DIR/variants.csv   one row per (variant, metric): mean, geometric mean, median, range
    DIR/fig_compare.png  paired relative differences with their intervals
    DIR/fig_pareto.png   steady error against effort, per variant (closed-loop bases)

Seeding: draw ``j`` takes its population values from
``default_rng(SeedSequence(root_seed, spawn_key=(j, 0)))`` (parameters in spec order,
components of a box in order) and runs with the seed ``SeedSequence(root_seed, spawn_key=(j,
1))`` (the measurement noise and a random delay come from it). A draw is therefore the same
whatever ``n``, the variants or the grid, and raising ``n`` keeps the finished runs.
"""

from __future__ import annotations

import fnmatch
import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ConfigError
from .compare_spec import (
    _RUN_KEYS,
    CLOSED_LOOP_EXPERIMENT,
    CLOSED_LOOP_METRICS,
    CompareSpec,
    Comparison,
    PopulationParameter,
    describe_knowledge,
    load_compare_spec,
)
from .registry import RunOutput, register_experiment

__all__ = [
    "CLAIM_COLUMNS",
    "CLOSED_LOOP_METRICS",
    "EXTRA_COLUMNS",
    "CompareResult",
    "CompareSpec",
    "Comparison",
    "PopulationParameter",
    "describe_knowledge",
    "load_compare_spec",
    "run_compare",
    "run_compare_point",
]

#: The columns of a claims row, first in ``compare.csv``.
CLAIM_COLUMNS = (
    "claim",
    "metric",
    "population",
    "n",
    "mean_rel_diff",
    "ci_low",
    "ci_high",
    "wins_a",
    "wins_b",
    "verdict",
)

#: The other columns of ``compare.csv``, after the claims columns.
EXTRA_COLUMNS = (
    "winner",
    "a",
    "b",
    "stratum",
    "window",
    "mean_a",
    "mean_b",
    "ratio",
    "ties",
    "p_sign",
    "n_excluded",
    "failed_a",
    "failed_b",
    "higher_is_better",
    "knows_a",
    "knows_b",
    "u_max_a",
    "u_max_b",
)

# -- one closed-loop run ---------------------------------------------------------------------


@register_experiment(CLOSED_LOOP_EXPERIMENT, defaults={"window": [0.0, 1.0]})
def run_compare_point(config: dict[str, Any], seed: np.random.SeedSequence) -> RunOutput:
    """One closed-loop run of a comparison and every metric of it.

    Parameters
    ----------
    config
        ``{"config": resolved closed-loop config, "window": [t0, t1],
        "save_trajectories": bool}``.
    seed
        The draw's seed (noise, random delay).

    Returns
    -------
    RunOutput
        ``Result.metrics(settle_time=t0)`` (``mse_ei``, ``rss_ei``, ``max_ei``,
        ``steady_rms_ei``, ... over the whole run or after ``t0``), the window's
        ``win_rms_ei``, ``win_max_ei``, the effort ``peak_ui``, ``rms_ui``, ``tv_ui``,
        ``win_peak_ui``, ``win_rms_ui``, ``win_tv_ui``, the estimator residual
        ``win_rms_residi``, ``win_max_residi`` where the plant exposes its unknown part and the
        controller logs its estimate, and ``sat_share_ui`` (share of applied samples at the
        limit) under a finite ``run.u_max``.
    """
    from ..sim.metrics import (
        effort_metrics,
        estimate_from_parts,
        residual_metrics,
        unknown_along,
        window_error_metrics,
    )
    from .closedloop import build_closed_loop

    cfg = config["config"]
    t0, t1 = (float(v) for v in config["window"])
    loop = build_closed_loop(cfg, seed)
    res = loop.run()
    metrics = res.metrics(settle_time=t0)
    metrics.update(window_error_metrics(res.t, res.e, window=(t0, t1)))
    metrics.update(effort_metrics(res.t, res.u, window=(t0, t1)))
    fhat = estimate_from_parts(res.parts)
    if fhat is not None:
        truth = unknown_along(loop.plant, res.t, res.x)
        if truth is not None and truth.shape[1] == np.reshape(fhat, (len(res), -1)).shape[1]:
            resid = truth - np.reshape(fhat, (len(res), -1))
            metrics.update(residual_metrics(res.t, resid, window=(t0, t1)))
    if "u_unsat" in res.parts:
        asked = np.reshape(res.parts["u_unsat"], (len(res), -1))[:-1]
        applied = res.u[:-1]
        for i in range(applied.shape[1]):
            metrics[f"sat_share_u{i + 1}"] = float(np.mean(asked[:, i] != applied[:, i]))
    traj: dict[str, Any] = {}
    if config.get("save_trajectories", False):
        traj = {"t": res.t, "e": res.e, "u": res.u}
    return RunOutput(metrics=metrics, trajectories=traj)


# -- running and reporting -------------------------------------------------------------------


@dataclass(frozen=True)
class CompareResult:
    """What :func:`run_compare` did.

    Attributes
    ----------
    out_dir
        The output directory.
    rows
        ``compare.csv``: one dict per (comparison, stratum, metric).
    pairs
        ``pairs.csv``: one dict per (comparison, stratum, metric, draw).
    variants
        ``variants.csv``: one dict per (variant, metric) over every draw and stratum: mean,
        geometric mean, median, min, max (and the tuning ``score`` of the spec).
    runs
        The sweep's summary rows (one per run).
    n_runs, n_executed
        Runs of the comparison, and those computed by this call.
    counts
        Finished runs by status.
    """

    out_dir: Path
    rows: list[dict[str, Any]]
    pairs: list[dict[str, Any]]
    variants: list[dict[str, Any]]
    runs: list[dict[str, Any]]
    n_runs: int
    n_executed: int
    counts: Mapping[str, int]

    def claims(self, stratum: str = "all") -> list[dict[str, Any]]:
        """The rows of ``stratum`` reduced to the claims columns (:data:`CLAIM_COLUMNS`)."""
        return [{k: r[k] for k in CLAIM_COLUMNS} for r in self.rows if r["stratum"] == stratum]

    def to_dataframe(self) -> Any:
        """``compare.csv`` as a :class:`pandas.DataFrame` (needs ``fracsync[data]``)."""
        try:
            import pandas as pd
        except ImportError as exc:
            raise ImportError("to_dataframe needs pandas: pip install 'fracsync[data]'") from exc
        return pd.DataFrame(list(self.rows))


def run_compare(
    spec: str | os.PathLike[str] | Mapping[str, Any] | CompareSpec,
    out_dir: str | os.PathLike[str],
    *,
    executor: Any = None,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk_size: int | None = None,
    progress: bool = True,
    force: bool = False,
    retry_failed: bool = False,
    figures: bool = True,
    timeout: float | None = None,
    on_run: Callable[[int, int], None] | None = None,
) -> CompareResult:
    """Run every variant on every draw (what is not finished yet) and compare them.

    Parameters
    ----------
    spec
        A compare spec: a TOML file, a dict with its content, or a :class:`CompareSpec`.
    out_dir
        Output directory; rerunning into it resumes (finished runs are not recomputed).
    executor, workers, scheduler, chunk_size, progress, retry_failed, timeout, on_run
        As for :func:`fracsync.experiments.sweep.run_sweep`.
    force
        Continue in a directory whose saved ``spec.toml`` (the part of the spec that defines
        the runs) differs: runs whose config and draw are unchanged are kept. Changing only
        the metrics or the comparisons needs no ``force``.
    figures
        Draw ``fig_compare.png`` and ``fig_pareto.png`` (needs matplotlib).

    Returns
    -------
    CompareResult

    Raises
    ------
    ConfigError
        For a malformed spec (before any run), or a metric pattern that matches no metric the
        runs returned (after them: rerunning with a corrected spec computes nothing again).
    """
    import tomli_w

    from .sweep import SweepSpec, run_sweep

    if not isinstance(spec, CompareSpec):
        spec = load_compare_spec(spec)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    run_raw = {k: spec.raw[k] for k in _RUN_KEYS if k in spec.raw}
    sweep_spec = SweepSpec(
        experiment=spec.experiment,
        root_seed=spec.root_seed,
        base={},
        grid=(),
        random=(),
        n_random=0,
        repeats=1,
        save_trajectories=spec.save_trajectories,
        source=spec.source,
        raw=run_raw,
        text=tomli_w.dumps(run_raw),
        # a run that bursts is a result of the comparison (it counts against its variant),
        # not a run to set aside: no metric bound
        metric_bound=math.inf,
    )
    points = spec.points()
    res = run_sweep(
        sweep_spec,
        out,
        executor=executor,
        workers=workers,
        scheduler=scheduler,
        chunk_size=chunk_size,
        progress=progress,
        force=force,
        retry_failed=retry_failed,
        points=points,
        timeout=timeout,
        on_run=on_run,
    )
    _write_text(out / "compare.toml", spec.text)
    records = _records(out / "runs", spec.run_ids().values())
    rows, pairs = _statistics(spec, records)
    per_variant = _variant_rows(spec, records)
    from ._files import md_table, write_csv

    write_csv(out / "compare.csv", rows, [*CLAIM_COLUMNS, *EXTRA_COLUMNS])
    pair_cols = ["claim", "a", "b", "stratum", "metric", "draw", "m_a", "m_b", "rel_diff"]
    write_csv(out / "pairs.csv", pairs, pair_cols)
    write_csv(out / "variants.csv", per_variant, list(_VARIANT_COLUMNS))
    _write_text(out / "compare.md", _markdown(spec, rows, per_variant, md_table) + "\n")
    if figures and rows:
        from ..viz.compare import plot_compare, plot_pareto

        plot_compare(spec, rows, pairs, out / "fig_compare.png")
        if spec.closed_loop:
            plot_pareto(spec, res.rows, out / "fig_pareto.png")
    return CompareResult(
        out, rows, pairs, per_variant, res.rows, res.n_runs, res.n_executed, res.counts
    )


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".tmp-{path.name}")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _select(patterns: Sequence[str], names: Sequence[str], source: str) -> list[str]:
    out: dict[str, None] = {}
    for pat in patterns:
        hits = [n for n in names if fnmatch.fnmatchcase(n, pat)]
        if not hits and names:
            raise ConfigError(
                f"{pat!r} matches no metric of the runs; they returned: {', '.join(names)}",
                source=source,
                key="metrics",
            )
        out.update(dict.fromkeys(hits))
    return list(out)


def _records(runs_dir: Path, run_ids: Any) -> dict[str, dict[str, Any]]:
    """The finished runs' records (status and metrics) by run id."""
    out = {}
    for rid in dict.fromkeys(run_ids):
        path = runs_dir / f"{rid}.json"
        try:
            rec = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        out[rid] = {"status": rec.get("status"), "metrics": dict(rec.get("metrics") or {})}
    return out


def _stratum_label(stratum: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={json.dumps(v)}" for k, v in stratum.items()) or "all"


def _statistics(
    spec: CompareSpec, by_id: Mapping[str, Mapping[str, Any]]
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """``compare.csv`` and ``pairs.csv`` rows from the finished runs."""
    from .paired import paired_stats

    ids = spec.run_ids()
    strata = spec.strata
    metric_names: dict[str, None] = {}
    for r in by_id.values():
        if r["status"] == "ok":
            metric_names.update(dict.fromkeys(r["metrics"]))
    names = list(metric_names)
    groups: list[tuple[str, list[int]]] = [("all", list(range(len(strata))))]
    if len(strata) > 1:
        groups += [(_stratum_label(s), [i]) for i, s in enumerate(strata)]
    rows: list[dict[str, Any]] = []
    pairs: list[dict[str, Any]] = []
    window = f"[{spec.window[0]:g}, {spec.window[1]:g}]" if spec.window else ""
    for comp in spec.comparisons:
        metrics = _select(comp.metrics or spec.metrics, names, spec.source)
        for label, members in groups:
            pop = spec.describe_population()
            if label != "all":
                pop += f"; {label}"
            # pairs present on both sides (a draw not yet run is missing, not excluded)
            keys = [
                (s, j)
                for s in members
                for j in range(spec.n)
                if ids[(s, comp.a, j)] in by_id and ids[(s, comp.b, j)] in by_id
            ]
            ra = [by_id[ids[(s, comp.a, j)]] for s, j in keys]
            rb = [by_id[ids[(s, comp.b, j)]] for s, j in keys]
            failed_a = sum(r["status"] != "ok" for r in ra)
            failed_b = sum(r["status"] != "ok" for r in rb)
            for m in metrics:
                higher = any(fnmatch.fnmatchcase(m, p) for p in spec.higher_is_better)
                va = [_metric(r, m) for r in ra]
                vb = [_metric(r, m) for r in rb]
                st = paired_stats(va, vb, higher_is_better=higher, level=spec.level)
                winner = {"A better": comp.a, "B better": comp.b}.get(st.verdict, "")
                rows.append(
                    {
                        "claim": comp.claim,
                        "metric": m,
                        "population": pop,
                        "n": st.n,
                        "mean_rel_diff": st.mean_rel_diff,
                        "ci_low": st.ci_low,
                        "ci_high": st.ci_high,
                        "wins_a": st.wins_a,
                        "wins_b": st.wins_b,
                        "verdict": st.verdict,
                        "winner": winner,
                        "a": comp.a,
                        "b": comp.b,
                        "stratum": label,
                        "window": window,
                        "mean_a": st.mean_a,
                        "mean_b": st.mean_b,
                        "ratio": st.ratio,
                        "ties": st.ties,
                        "p_sign": st.p_sign,
                        "n_excluded": st.n_excluded,
                        "failed_a": failed_a,
                        "failed_b": failed_b,
                        "higher_is_better": higher,
                        "knows_a": spec.knows[comp.a],
                        "knows_b": spec.knows[comp.b],
                        "u_max_a": _u_max(spec, comp.a),
                        "u_max_b": _u_max(spec, comp.b),
                    }
                )
                if label != "all" and len(groups) > 1:
                    continue  # pairs.csv lists each pair once, under "all"
                for (s, j), x, y in zip(keys, va, vb, strict=True):
                    d = (
                        (y - x) / x
                        if x != 0 and math.isfinite(x) and math.isfinite(y)
                        else (0.0 if x == y == 0 else math.nan)
                    )
                    pairs.append(
                        {
                            "claim": comp.claim,
                            "a": comp.a,
                            "b": comp.b,
                            "stratum": _stratum_label(strata[s]),
                            "metric": m,
                            "draw": j,
                            "m_a": x,
                            "m_b": y,
                            "rel_diff": d,
                        }
                    )
    return rows, pairs


_VARIANT_COLUMNS = (
    "variant",
    "label",
    "knows",
    "metric",
    "n_ok",
    "n_failed",
    "mean",
    "geomean",
    "median",
    "min",
    "max",
)


def _variant_rows(
    spec: CompareSpec, records: Mapping[str, Mapping[str, Any]]
) -> list[dict[str, Any]]:
    """Per variant and metric: the distribution over every draw (and stratum) that finished."""
    ids = spec.run_ids()
    names: dict[str, None] = {}
    for r in records.values():
        if r["status"] == "ok":
            names.update(dict.fromkeys(r["metrics"]))
    out: list[dict[str, Any]] = []
    scored = [m for m in names if any(fnmatch.fnmatchcase(m, p) for p in spec.score)]
    for v in spec.variants:
        recs = [records[rid] for (_, var, _), rid in ids.items() if var == v and rid in records]
        ok = [r for r in recs if r["status"] == "ok"]
        for m in names:
            vals = np.array([_metric(r, m) for r in ok], dtype=float)
            vals = vals[np.isfinite(vals)]
            pos = vals[vals > 0]
            out.append(
                {
                    "variant": v,
                    "label": spec.labels[v],
                    "knows": spec.knows[v],
                    "metric": m,
                    "n_ok": len(ok),
                    "n_failed": len(recs) - len(ok),
                    "mean": float(np.mean(vals)) if vals.size else math.nan,
                    "geomean": (
                        float(np.exp(np.mean(np.log(pos))))
                        if vals.size and pos.size == vals.size
                        else math.nan
                    ),
                    "median": float(np.median(vals)) if vals.size else math.nan,
                    "min": float(np.min(vals)) if vals.size else math.nan,
                    "max": float(np.max(vals)) if vals.size else math.nan,
                }
            )
        if scored:
            means = {r["metric"]: r["mean"] for r in out if r["variant"] == v}
            score_vals = [float(means[m]) for m in scored]
            # a score needs positive means (errors, effort); anything else has none
            total = (
                float(sum(math.log10(x) for x in score_vals))
                if all(x > 0 for x in score_vals)
                else math.nan
            )
            failed = len(ok) < len(recs)
            out.append(
                {
                    "variant": v,
                    "label": spec.labels[v],
                    "knows": spec.knows[v],
                    "metric": "score",
                    "n_ok": len(ok),
                    "n_failed": len(recs) - len(ok),
                    "mean": math.inf if failed else total,
                    "geomean": math.nan,
                    "median": math.nan,
                    "min": math.nan,
                    "max": math.nan,
                }
            )
    return out


def _metric(rec: Mapping[str, Any], name: str) -> float:
    if rec.get("status") != "ok":
        return math.nan
    v = rec["metrics"].get(name, math.nan)
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _u_max(spec: CompareSpec, variant: str) -> Any:
    if not spec.closed_loop:
        return ""
    from .closedloop import resolve_config

    return resolve_config(spec.variants[variant], source=spec.source)["run"].get("u_max", math.inf)


def _markdown(
    spec: CompareSpec,
    rows: Sequence[Mapping[str, Any]],
    per_variant: Sequence[Mapping[str, Any]],
    md_table: Any,
) -> str:
    lines = [f"# {spec.name or 'Comparison'}", ""]
    lines.append(f"Population: {spec.describe_population()}.")
    if spec.window:
        lines.append(f"Steady window (win_* metrics): [{spec.window[0]:g}, {spec.window[1]:g}] s.")
    lines.append(
        "d = (m_B - m_A) / m_A per draw; mean and 95 % t-interval of d in %; a winner only "
        "where the interval excludes 0."
    )
    lines.append("")
    for name in spec.variants:
        lines.append(f"- `{name}`" + (f": knows {spec.knows[name]}" if spec.knows[name] else ""))
    lines.append("")
    scores = sorted(
        (r for r in per_variant if r["metric"] == "score"), key=lambda r: float(r["mean"])
    )
    if scores:
        lines.append(
            "Tuning score, sum over " + ", ".join(f"`{p}`" for p in spec.score) + " of log10 of "
            "the mean over the draws (lower is better; inf: a run failed):"
        )
        lines.append("")
        lines.append(
            md_table(
                [{"variant": r["variant"], "score": f"{float(r['mean']):.4f}"} for r in scores],
                ["variant", "score"],
            )
        )
        lines.append("")
    table = [
        {
            "claim": r["claim"],
            "stratum": r["stratum"],
            "metric": r["metric"],
            "n": r["n"],
            "mean A": f"{r['mean_a']:.4g}",
            "mean B": f"{r['mean_b']:.4g}",
            "d [%] (95% CI)": _pct(r),
            "B/A": f"{r['ratio']:.3g}",
            "wins A/B": f"{r['wins_a']}/{r['wins_b']}",
            "sign p": f"{r['p_sign']:.3g}",
            "verdict": r["verdict"] + (f" ({r['winner']})" if r["winner"] else ""),
        }
        for r in rows
    ]
    lines.append(md_table(table, list(table[0]) if table else []))
    return "\n".join(lines)


def _pct(r: Mapping[str, Any]) -> str:
    m, lo, hi = (100 * float(r[k]) for k in ("mean_rel_diff", "ci_low", "ci_high"))
    if not math.isfinite(lo):
        return f"{m:+.3g}"
    return f"{m:+.3g} [{lo:+.3g}, {hi:+.3g}]"
