"""The statistics and tables of a comparison: ``compare.csv``, ``pairs.csv``, ``variants.csv``.

From the finished runs' records: per comparison, stratum and metric the paired statistics of
:mod:`fracsync.experiments.paired`; per variant and metric the distribution over the draws
(and the tuning score); and ``compare.md``, the same as Markdown.
"""

from __future__ import annotations

import fnmatch
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..._errors import ConfigError
from .spec import CompareSpec

__all__ = [
    "CLAIM_COLUMNS",
    "EXTRA_COLUMNS",
    "VARIANT_COLUMNS",
    "markdown",
    "statistics",
    "variant_rows",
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
    "lost_a",
    "lost_b",
    "higher_is_better",
    "knows_a",
    "knows_b",
    "u_max_a",
    "u_max_b",
)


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


def _stratum_label(stratum: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={json.dumps(v)}" for k, v in stratum.items()) or "all"


def statistics(
    spec: CompareSpec, by_id: Mapping[str, Mapping[str, Any]]
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """``compare.csv`` and ``pairs.csv`` rows from the finished runs."""
    from ..paired import paired_stats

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
            ok_a = [r["status"] == "ok" for r in ra]
            ok_b = [r["status"] == "ok" for r in rb]
            failed_a, failed_b = ok_a.count(False), ok_b.count(False)
            # a draw on which one side failed (diverged, raised, timed out) and the other ran
            # is a loss of the side that failed
            lost_a = sum(b and not a for a, b in zip(ok_a, ok_b, strict=True))
            lost_b = sum(a and not b for a, b in zip(ok_a, ok_b, strict=True))
            for m in metrics:
                higher = any(fnmatch.fnmatchcase(m, p) for p in spec.higher_is_better)
                va = [_metric(r, m) for r in ra]
                vb = [_metric(r, m) for r in rb]
                st = paired_stats(va, vb, higher_is_better=higher, level=spec.level)
                verdict = _with_losses(st.verdict, lost_a, lost_b)
                winner = {"A better": comp.a, "B better": comp.b}.get(verdict, "")
                rows.append(
                    {
                        "claim": comp.claim,
                        "metric": m,
                        "population": pop,
                        "n": st.n + lost_a + lost_b,
                        "mean_rel_diff": st.mean_rel_diff,
                        "ci_low": st.ci_low,
                        "ci_high": st.ci_high,
                        "wins_a": st.wins_a + lost_b,
                        "wins_b": st.wins_b + lost_a,
                        "verdict": verdict,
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
                        "n_excluded": st.n_excluded - lost_a - lost_b,
                        "failed_a": failed_a,
                        "failed_b": failed_b,
                        "lost_a": lost_a,
                        "lost_b": lost_b,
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


VARIANT_COLUMNS = (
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


def variant_rows(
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


def _with_losses(verdict: str, lost_a: int, lost_b: int) -> str:
    """The verdict of the interval over the pairs where both ran, with the one-sided failures.

    Failures on one side only make the other side the winner, unless the interval over the
    pairs where both ran says the failing side is better: conflicting evidence, no winner.
    Failures on both sides leave the interval's verdict.
    """
    from ..paired import VERDICTS

    a_better, b_better, none = VERDICTS
    if lost_a and not lost_b:
        return none if verdict == a_better else b_better
    if lost_b and not lost_a:
        return none if verdict == b_better else a_better
    return verdict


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
    from ..closedloop import resolve_config

    return resolve_config(spec.variants[variant], source=spec.source)["run"].get("u_max", math.inf)


def markdown(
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
