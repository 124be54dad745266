"""The report's sections of the studies (Table 2 and the noise study)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from ..studies.noise import NOISE_COMPARISONS, NOISE_METRICS
from ..studies.table2 import SPREAD_COLUMNS, TABLE2_COLUMNS
from ._md import md_lines

__all__ = ["noise_section", "table2_section"]


def _finding_lines(summary: Mapping[str, Any]) -> list[str]:
    """Sentences on what the table shows, from its numbers (unfinished runs, the masters)."""
    out = []
    for ex, short in (("Example 1", "ex1"), ("Example 2", "ex2")):
        bad = [r for r in summary["rows"] if r[f"status_{short}"] != "ok"]
        if not bad:
            continue
        by = {m["kappa"]: m for m in summary["mse_rows"]}
        parts = []
        for r in bad:
            m = by[r["kappa"]]
            at = m[f"master_diverged_at_{short}"]
            grow = (
                f"the master alone diverges at t = {at:g} s"
                if isinstance(at, float) and math.isfinite(at)
                else f"the master alone reaches max |y| = {m[f'master_max_{short}']:.3g}"
            )
            parts.append(f"kappa = {r['kappa']} ({r[f'status_{short}']}; {grow})")
        out.append(
            f"- {ex}: the closed loop does not finish for " + ", ".join(parts) + ". The "
            "master itself is unbounded there, so there is nothing bounded to synchronize "
            "to; the paper's finite values for these rows cannot come from the printed master "
            "with a constant history (see docs/studies.md)."
        )
    return out


def table2_section(summary: Mapping[str, Any]) -> list[str]:
    """Markdown lines of the Table 2 section of ``report.md``."""
    cols = [c for c, _, _ in TABLE2_COLUMNS]
    out = ["## Table 2 (delay effect, Remark 3)", ""]
    horizon = float(summary["t_final"])
    out += [
        f"`sqrt(sum e_i^2)` over every sample of {horizon:g} s (`table2/table2.csv`); the "
        "paper's values in the `paper_*` columns. Rows: tau = kappa * 0.001 s on every "
        "delayed term of master and slave; `random`: tau(t) = kappa(t) * 0.001 s, kappa "
        f"uniform on the integers 1..199, a new draw every {summary['tau_hold']:g} s, from "
        "the run's seed. `nan`: the run did not finish (its status is given).",
        "",
    ]
    paired_cols = ["kappa"]
    for c in cols:
        paired_cols += [c, f"paper_{c}"]
    out += md_lines(summary["rows"], [*paired_cols, "status_ex1", "status_ex2"])
    out += [
        "",
        "Spread (max - min) / min of each column over the finished rows (random row "
        "included), against max(10 %, the paper's own spread of that column); `ok` needs "
        "every row finished (`table2/spreads.csv`):",
        "",
    ]
    out += md_lines(summary["spreads"], SPREAD_COLUMNS)
    failing = [s["column"] for s in summary["spreads"] if not s["ok"]]
    out += [""]
    if failing:
        out += [f"Not within the criterion: {', '.join(failing)}.", ""]
    else:
        out += ["Every column is within its allowed spread.", ""]
    out += _finding_lines(summary)
    out += [
        "",
        "The paper's metric is not the MSE of Table 1 over the same samples (its e1 values "
        "match about 10^3 samples, not 10^4); the MSEs, the max |e| after the settling time, "
        "the share of the horizon on which the delayed terms read the constant history and "
        "the master alone (its max |y|, when it diverges, its deviation from the "
        "smallest-delay master, max |y - y_ref| / max |y_ref|) are in `table2/table2_mse.csv`:",
        "",
    ]
    out += md_lines(
        summary["mse_rows"],
        [
            "kappa",
            "mse_ex1_e1",
            "mse_ex1_e2",
            "mse_ex2_e1",
            "mse_ex2_e2",
            "mse_ex2_e3",
            "history_share_ex1",
            "master_dev_ex1",
            "master_dev_ex2",
            "master_max_ex2",
            "master_diverged_at_ex2",
        ],
    )
    out += ["", "Figure: `table2/fig_table2.png`."]
    return out


def noise_section(summary: Mapping[str, Any]) -> list[str]:
    """Markdown lines of the noise-study section of ``report.md``."""
    m = NOISE_METRICS[0]
    out = ["## Beyond the paper: Example 1 under measurement noise", ""]
    out += [
        f"White Gaussian noise of standard deviation sigma on each measured slave state, "
        f"{summary['seeds']} seeds per noisy level (sigma = 0 is deterministic: one run), "
        f"horizon {summary['t_final']:g} s (shorter than the paper's 10 s to keep the study "
        f"within minutes), metrics after t = {summary['settle_time']:g} s. Every variant of "
        "a seed sees the same noise sequence, so differences are paired. Mean ± 95 % CI "
        "(Student t) over seeds (`noise/noise.csv`):",
        "",
    ]
    rows = [
        {
            "sigma": r["sigma"],
            "variant": r["variant"],
            "n": r["n_seeds"],
            f"{m} (mean ± CI)": f"{r[m]:.4g} ± {r[f'{m}_ci95']:.2g}",
            "mse_e1 (mean ± CI)": f"{r['mse_e1']:.4g} ± {r['mse_e1_ci95']:.2g}",
        }
        for r in summary["rows"]
    ]
    out += md_lines(rows, list(rows[0]) if rows else [])
    out += [
        "",
        f"Paired differences of `{m}` (variant - reference; > 0: the reference, i.e. the "
        "paper's non-singleton type-2 choice, is better) (`noise/noise_paired.csv`):",
        "",
    ]
    prow = [
        {
            "sigma": p["sigma"],
            "comparison": p["comparison"],
            "mean diff [95% CI]": f"{p['mean_diff']:.3g} [{p['ci95_lo']:.3g}, {p['ci95_hi']:.3g}]",
            "relative": f"{100 * p['rel_diff']:+.2f} %",
            "ref better": f"{p['n_ref_better']}/{p['n_seeds']}",
            "significant": "yes" if p["significant"] else "no",
        }
        for p in summary["paired"]
        if p["metric"] == m
    ]
    out += md_lines(prow, list(prow[0]) if prow else [])
    out += [""]
    for label, _, _ in NOISE_COMPARISONS:
        ps = [q for q in summary["paired"] if q["metric"] == m and q["comparison"] == label]
        noisy = [q for q in ps if q["n_seeds"] > 1]
        if not noisy:
            continue
        sig = [q for q in noisy if q["significant"]]
        favour = sum(q["mean_diff"] > 0 for q in sig)
        rel = max(abs(q["rel_diff"]) for q in noisy)
        out.append(
            f"- {label}: significant at {len(sig)} of {len(noisy)} noisy levels "
            f"({favour} in favour of the reference), largest relative difference "
            f"{100 * rel:.2g} %."
        )
    out += ["", "Figure: `noise/fig_noise.png`; discussion in docs/studies.md."]
    return out
