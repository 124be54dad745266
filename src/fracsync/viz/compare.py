"""The figures of ``fracsync compare``: paired differences with intervals, error vs effort."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .figures import _plt

__all__ = ["plot_compare", "plot_pareto"]


def plot_compare(
    spec: Any,
    rows: Sequence[Mapping[str, Any]],
    pairs: Sequence[Mapping[str, Any]],
    path: Path,
) -> None:
    """One panel per comparison: ``d = (m_B - m_A) / m_A`` in % per metric, over all strata.

    Dots are the draws, the bar the 95 % t-interval of the mean, the diamond the mean; green
    where the verdict is B, red where it is A, grey where no difference is shown. The x-axis is
    shared by every panel (symmetric-log beyond ±100 %).
    """
    plt = _plt()
    from .figures import save_figure

    comps = list(dict.fromkeys((r["claim"], r["a"], r["b"]) for r in rows))
    metrics_of = {
        c: [r for r in rows if (r["claim"], r["a"], r["b"]) == c and r["stratum"] == "all"]
        for c in comps
    }
    height = max(2.5, 0.32 * max(len(v) for v in metrics_of.values()) + 1.2)
    fig, axes = plt.subplots(
        len(comps), 1, figsize=(8.5, height * len(comps)), sharex=True, squeeze=False
    )
    lim = 1.0
    for c, ax in zip(comps, axes[:, 0], strict=True):
        items = metrics_of[c]
        for k, r in enumerate(items):
            y = len(items) - 1 - k
            ds = [
                100 * float(p["rel_diff"])
                for p in pairs
                if (p["claim"], p["a"], p["b"]) == c and p["metric"] == r["metric"]
            ]
            ds = [v for v in ds if math.isfinite(v)]
            color = {"B better": "tab:green", "A better": "tab:red"}.get(r["verdict"], "0.45")
            if ds:
                jitter = np.linspace(-0.15, 0.15, len(ds)) if len(ds) > 1 else [0.0]
                ax.scatter(ds, y + np.asarray(jitter), s=9, color=color, alpha=0.35, lw=0)
                lim = max(lim, max(abs(v) for v in ds))
            m, lo, hi = (100 * float(r[key]) for key in ("mean_rel_diff", "ci_low", "ci_high"))
            if math.isfinite(lo):
                ax.plot([lo, hi], [y, y], color=color, lw=2.5)
            if math.isfinite(m):
                ax.plot([m], [y], "D", color=color, ms=5)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_yticks(range(len(items)))
        ax.set_yticklabels([r["metric"] for r in reversed(items)], fontsize=8)
        claim, a, b = c
        n = items[0]["n"] if items else 0
        lost = [
            f"{int(items[0].get(key, 0))} lost by {name}"
            for key, name in (("lost_a", a), ("lost_b", b))
            if items and int(items[0].get(key, 0) or 0)
        ]
        extra = "; " + ", ".join(lost) + " (failed runs)" if lost else ""
        ax.set_title(f"{claim}  (B = {b} vs A = {a}, n = {n}{extra})", fontsize=9)
        if items and not any(math.isfinite(float(r["mean_rel_diff"])) for r in items):
            ax.text(
                0.5, 0.5, "no draw on which both ran" + extra, transform=ax.transAxes,
                ha="center", va="center", fontsize=8, color="0.3",
            )  # fmt: skip
        ax.grid(axis="x", alpha=0.3)
    ax = axes[-1, 0]
    if lim > 100:
        ax.set_xscale("symlog", linthresh=10.0)
    ax.set_xlabel(r"paired relative difference $(m_B - m_A)/m_A$ [%]  (< 0: B smaller)")
    title = spec.name or "paired comparison"
    fig.suptitle(f"{title}\n{spec.describe_population()}", fontsize=9)
    # leave the two title lines their own band (about 0.5 inch) above the panels
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.55 / fig.get_figheight()))
    save_figure(fig, path)
    plt.close(fig)


def plot_pareto(spec: Any, runs: Sequence[Mapping[str, Any]], path: Path) -> None:
    """Steady error against control effort, one colour per variant, one point per draw.

    One panel per error component ``i``: ``win_rms_ei`` against ``peak_ui`` (the input of the
    same channel, or ``peak_u1`` for a single-input plant); large markers are the means.
    Log-log axes shared by every panel row.
    """
    plt = _plt()
    from .figures import save_figure

    ok = [r for r in runs if r.get("status") == "ok"]
    errs = sorted(
        {k for r in ok for k in r if k.startswith("win_rms_e") and k[9:].isdigit()},
        key=lambda k: int(k[9:]),
    )
    if not errs:
        return
    fig, axes = plt.subplots(1, len(errs), figsize=(4.2 * len(errs), 3.8), squeeze=False)
    variants = list(spec.variants)
    for ax, err in zip(axes[0], errs, strict=True):
        i = err[9:]
        effort = f"peak_u{i}" if any(f"peak_u{i}" in r for r in ok) else "peak_u1"
        for k, v in enumerate(variants):
            pts = [
                (float(r[effort]), float(r[err]))
                for r in ok
                if r["variant"] == v and effort in r and err in r
            ]
            pts = [(x, y) for x, y in pts if math.isfinite(x) and math.isfinite(y) and y > 0]
            if not pts:
                continue
            xs, ys = np.array(pts).T
            color = f"C{k % 10}"
            ax.scatter(xs, ys, s=12, color=color, alpha=0.45, lw=0)
            ax.scatter([xs.mean()], [ys.mean()], s=70, color=color, edgecolor="k", label=v)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"{effort} (max |u| over the run)")
        ax.set_ylabel(f"{err} (RMS over the window)")
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=7)
    window = f"[{spec.window[0]:g}, {spec.window[1]:g}] s" if spec.window else ""
    fig.suptitle(f"{spec.name or 'comparison'}: steady error vs effort {window}", fontsize=9)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.3 / fig.get_figheight()))
    save_figure(fig, path)
    plt.close(fig)
