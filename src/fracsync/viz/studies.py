"""Figures of the studies: Table 2 against the delay, a metric against the noise level."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .figures import _plt, plot_metric_vs

__all__ = ["plot_noise", "plot_table2"]


def plot_table2(
    rows: Sequence[Mapping[str, Any]],
    mtraj: Mapping[tuple[int, str], Mapping[str, np.ndarray]],
    ks: Sequence[int],
    columns: Sequence[tuple[str, str, int]],
) -> Any:
    """Table 2, each column relative to its first row, and the Example 2 master alone.

    ``rows`` are ``table2.csv``'s (one per ``kappa`` of ``ks``, ``0`` the random delay),
    ``columns`` ``(column, example, error index)``, ``mtraj`` the masters' trajectories by
    ``(kappa, example)``.
    """
    plt = _plt()
    fixed = [(k, r) for k, r in zip(ks, rows, strict=True) if k > 0]
    rand = [r for k, r in zip(ks, rows, strict=True) if k == 0]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    xs = [k for k, _ in fixed]
    # Ours and the paper's differ in scale (the metric's sample count, docs/studies.md): each
    # column is shown relative to its own first row, which is what the spread criterion uses.
    for ax, (col, ex, i) in zip(axes.flat, columns, strict=False):
        for key, style, name in ((col, "o-", "fracsync"), (f"paper_{col}", "s--", "paper")):
            ref = float(fixed[0][1][key]) if fixed else math.nan
            ys = [100 * (float(r[key]) / ref - 1) for _, r in fixed]
            ax.plot(xs, ys, style, label=f"{name} (kappa = {xs[0]}: {ref:.4g})" if xs else name)
            if rand:
                ax.axhline(
                    100 * (float(rand[0][key]) / ref - 1),
                    ls=":",
                    lw=1,
                    color="C0" if name == "fracsync" else "C1",
                    label=f"{name}, random",
                )
        ax.axhspan(-10, 10, color="0.85", alpha=0.4, lw=0)
        bad = [k for k, r in fixed if not np.isfinite(r[col])]
        for k in bad:
            ax.axvline(k, color="C3", lw=0.8, alpha=0.6)
        if xs:
            ax.set_xscale("log")
        ax.set_xlabel(r"$\kappa$ ($\tau = \kappa\, t_s$)")
        ax.set_ylabel("change from the first row [%]")
        title = f"{ex}: $\\sqrt{{\\sum e_{i}^2}}$"
        ax.set_title(title + (" (red: did not finish)" if bad else ""), fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    ax = axes.flat[5]
    # the master alone: where a long delay changes (or unbounds) its trajectory
    for k in [kk for kk in (1, 10, 200, 1000, 5000, 20000) if kk in ks]:
        if (k, "example2") in mtraj:
            d = mtraj[(k, "example2")]
            ax.semilogy(d["t"], np.abs(d["y"][:, 0]) + 1e-6, lw=0.8, label=rf"$\kappa$ = {k}")
    ax.set_ylim(1e-3, 1e12)
    ax.set_xlabel("t [s]")
    ax.set_title("Example 2 master alone: $|y_1|$", fontsize=10)
    ax.grid(alpha=0.3)
    if ax.lines:
        ax.legend(fontsize=7)
    fig.suptitle("Table 2: delay effect on the synchronization (the paper's metric)")
    fig.tight_layout()
    return fig


def plot_noise(
    rows: Sequence[Mapping[str, Any]], variants: Sequence[str], metric: str, horizon: float
) -> Any:
    """``metric`` against the noise level per variant, mean and 95 % band (``noise.csv``)."""
    levels = sorted({float(r["sigma"]) for r in rows})
    # log x needs positive levels: sigma = 0 is shown at a tenth of the smallest level
    pos = [v for v in levels if v > 0]
    x0 = 0.1 * min(pos) if pos else 1.0
    xs = [v if v > 0 else x0 for v in levels]
    series, bands = {}, {}
    m = metric
    for variant in variants:
        by = {float(r["sigma"]): r for r in rows if r["variant"] == variant}
        mean = [by[v][m] for v in levels]
        half = [by[v][f"{m}_ci95"] for v in levels]
        series[variant] = mean
        bands[variant] = (
            [a - b for a, b in zip(mean, half, strict=True)],
            [a + b for a, b in zip(mean, half, strict=True)],
        )
    fig = plot_metric_vs(
        xs,
        series,
        xlabel=r"measurement noise $\sigma$ (leftmost point: $\sigma$ = 0)",
        ylabel=r"RMS of $e_1$ after settling",
        logx=bool(pos),
        bands=bands,
        title=f"Example 1 under measurement noise ({horizon:g} s, mean ± 95% CI over seeds)",
    )
    fig.axes[0].set_yscale("log")
    return fig
