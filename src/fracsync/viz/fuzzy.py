"""Footprint of uncertainty of a fuzzy network's membership functions (Section 3, eq. 10-12)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .._validation import expected
from ..fuzzy import FuzzyNetwork
from ..fuzzy.membership import gaussian
from .figures import _plt

__all__ = ["plot_footprint"]


def plot_footprint(
    net: FuzzyNetwork,
    ax: Any = None,
    *,
    inputs: Sequence[int] | None = None,
    x_range: tuple[float, float] | None = None,
    n_points: int = 400,
    effective: bool = False,
    labels: Sequence[str] | None = None,
) -> Any:
    """Upper and lower MFs of each input, the band between them shaded (one panel per input).

    Parameters
    ----------
    net
        An :class:`~fracsync.fuzzy.RNT2FNN` or :class:`~fracsync.fuzzy.RNT1FNN`.
    ax
        ``None`` (a new figure), one Axes (one input), or one Axes per plotted input.
    inputs
        Indices of the inputs to draw (all by default).
    x_range
        Common abscissa range; by default each input gets its centres +- 3 upper widths.
    n_points
        Grid size.
    effective
        Also draw (dashed) the memberships after non-singleton fuzzification, i.e. the
        Gaussians of width ``net.effective_sigma`` that a crisp input actually sees.
    labels
        Names of the inputs (default ``x_1 .. x_n``).

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = _plt()
    idx = list(range(net.n_inputs)) if inputs is None else [int(i) for i in inputs]
    for i in idx:
        if not 0 <= i < net.n_inputs:
            raise expected("inputs", f"indices in [0, {net.n_inputs})", i)
    if ax is None:
        fig, grid = plt.subplots(
            len(idx), 1, figsize=(6.5, 2.4 * len(idx) + 0.5), squeeze=False, layout="constrained"
        )
        axes = list(grid[:, 0])
    else:
        axes = list(ax) if isinstance(ax, (list, tuple, np.ndarray)) else [ax]
        if len(axes) != len(idx):
            raise expected("ax", f"one Axes per plotted input ({len(idx)})", ax)
        fig = axes[0].figure
    m = net.centers
    s_lo, s_up = net.sigma
    e_lo, e_up = net.effective_sigma
    colors = plt.rcParams["axes.prop_cycle"].by_key().get("color", ["C0"])
    for a, i in zip(axes, idx, strict=True):
        if x_range is None:
            lo_x = float(np.min(m[i]) - 3 * np.max(s_up[i]))
            hi_x = float(np.max(m[i]) + 3 * np.max(s_up[i]))
        else:
            lo_x, hi_x = float(x_range[0]), float(x_range[1])
        x = np.linspace(lo_x, hi_x, int(n_points))
        for j in range(net.n_mfs):
            c = colors[j % len(colors)]
            lower = gaussian(x, m[i, j], s_lo[i, j])
            upper = gaussian(x, m[i, j], s_up[i, j])
            a.fill_between(x, lower, upper, color=c, alpha=0.25, lw=0)
            a.plot(x, upper, color=c, lw=1.3, label=f"MF {j + 1} upper")
            a.plot(x, lower, color=c, lw=0.9, ls=":", label=f"MF {j + 1} lower")
            if effective:
                a.plot(x, gaussian(x, m[i, j], e_up[i, j]), color=c, lw=0.8, ls="--")
                a.plot(x, gaussian(x, m[i, j], e_lo[i, j]), color=c, lw=0.8, ls="--")
        name = labels[i] if labels is not None else f"x_{{{i + 1}}}"
        a.set_xlabel(f"${name}$")
        a.set_ylabel("membership")
        a.set_ylim(-0.02, 1.35)  # headroom for the legend above the peaks
        a.grid(alpha=0.3)
        a.legend(loc="upper center", fontsize=7, ncol=max(1, net.n_mfs), frameon=False)
    return fig
