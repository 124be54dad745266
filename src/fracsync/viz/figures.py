"""Time-series figures of closed-loop results (the paper's Figs. 4-7, 9-12, 15-16)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._atomic import atomic_write

__all__ = [
    "error_limits",
    "plot_comparison",
    "plot_control",
    "plot_errors",
    "plot_metric_vs",
    "plot_synchronization",
    "plot_tracking",
    "save_figure",
]


def _plt() -> Any:
    try:
        import matplotlib

        if os.environ.get("DISPLAY", "") == "" and "MPLBACKEND" not in os.environ:
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("fracsync.viz needs matplotlib: pip install matplotlib") from exc
    return plt


def _names(result: Any, attr: str, prefix: str, n: int) -> list[str]:
    """The result's labels ``attr`` (``state_names``, ...), or ``<prefix>1 .. <prefix>n``."""
    names = getattr(result, attr, None)
    return (
        list(names)
        if names is not None and len(names) == n
        else [f"{prefix}{i + 1}" for i in range(n)]
    )


def _math(name: str, prefix: str) -> str:
    """``$x_{1}$`` for a default label ``x1``; a label of the user's as it is."""
    tail = name[len(prefix) :]
    return f"${prefix}_{{{tail}}}$" if name.startswith(prefix) and tail.isdigit() else name


def save_figure(fig: Any, path: str | os.PathLike[str], *, dpi: int = 110) -> Path:
    """Save ``fig`` to ``path`` atomically (directories created) and close it.

    The format follows the suffix of ``path`` (``.png``, ``.pdf``, ``.svg``, ...).
    """
    p = Path(path)
    fmt = p.suffix.lstrip(".") or None
    try:
        atomic_write(p, lambda fh: fig.savefig(fh, format=fmt, dpi=dpi, bbox_inches="tight"))
    finally:
        _plt().close(fig)
    return p


def plot_synchronization(
    result: Any, *, labels: Sequence[str] | None = None, title: str | None = None
) -> Any:
    """Master (dashed) and slave (solid) states against time, one panel per state.

    The panels are labelled by the result's ``state_names`` (``labels`` overrides them).
    """
    plt = _plt()
    d = result.x.shape[1]
    states = list(labels) if labels else _names(result, "state_names", "x", d)
    refs = _names(result, "reference_names", "y", d)
    fig, axes = plt.subplots(d, 1, figsize=(8, 2.2 * d + 0.6), sharex=True, squeeze=False)
    for i, ax in enumerate(axes[:, 0]):
        ax.plot(result.t, result.y[:, i], "--", lw=1.4, label=f"master {_math(refs[i], 'y')}")
        ax.plot(result.t, result.x[:, i], lw=1.0, label=f"slave {_math(states[i], 'x')}")
        ax.set_ylabel(_math(states[i], "x"))
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    return fig


def error_limits(results: Sequence[Any], t0: float) -> list[float]:
    """Per error component, 1.2 times the largest ``|e_i|`` at ``t >= t0`` over ``results``.

    Pass it as ``plot_errors(..., limits=...)`` to figures that are to be read side by side
    (the paper's Figs. 11 and 12): they then share their y-scale.
    """
    d = results[0].x.shape[1]
    out = []
    for i in range(d):
        peaks = [float(np.max(np.abs(r.e[r.t >= t0, i]))) for r in results if np.any(r.t >= t0)]
        out.append(1.2 * max(peaks, default=0.0) or 1.0)
    return out


def plot_errors(
    result: Any,
    *,
    title: str | None = None,
    zoom: tuple[float, float] | None = None,
    limits: Sequence[float] | None = None,
) -> Any:
    """Tracking errors ``e_i = x_i - y_i`` against time.

    ``zoom = (t0, t1)`` scales each panel to the error after ``t0``; ``limits`` (one per
    component, e.g. from :func:`error_limits`) sets the y-range ``[-l, l]`` instead.
    """
    plt = _plt()
    d = result.x.shape[1]
    names = _names(result, "error_names", "e", d)
    fig, axes = plt.subplots(d, 1, figsize=(8, 2.0 * d + 0.6), sharex=True, squeeze=False)
    e = result.e
    for i, ax in enumerate(axes[:, 0]):
        ax.plot(result.t, e[:, i], lw=0.9)
        ax.set_ylabel(_math(names[i], "e"))
        ax.grid(alpha=0.3)
        if limits is not None:
            ax.set_ylim(-limits[i], limits[i])
        elif zoom is not None:
            mask = result.t >= zoom[0]
            if mask.any():
                lim = 1.2 * float(np.max(np.abs(e[mask, i]))) or 1.0
                ax.set_ylim(-lim, lim)
    axes[-1, 0].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    return fig


def plot_control(
    result: Any, *, parts: Sequence[str] | None = None, title: str | None = None
) -> Any:
    """The applied input(s) and, below, the named control parts (e.g. ``uc``, ``up``)."""
    plt = _plt()
    names = [p for p in (parts or list(result.parts)) if p in result.parts]
    m = result.u.shape[1]
    inputs = _names(result, "input_names", "u", m)
    rows = m + (1 if names else 0)
    fig, axes = plt.subplots(rows, 1, figsize=(8, 2.2 * rows + 0.6), sharex=True, squeeze=False)
    for i in range(m):
        axes[i, 0].plot(result.t[:-1], result.u[:-1, i], lw=0.8)
        label = "$u$" if m == 1 and inputs[0] == "u1" else _math(inputs[i], "u")
        axes[i, 0].set_ylabel(label)
        axes[i, 0].grid(alpha=0.3)
    if names:
        ax = axes[-1, 0]
        for name in names:
            arr = np.asarray(result.parts[name])
            arr = arr.reshape(arr.shape[0], -1)
            for j in range(arr.shape[1]):
                suffix = f"[{j + 1}]" if arr.shape[1] > 1 else ""
                ax.plot(result.t[:-1], arr[:-1, j], lw=0.8, label=f"{name}{suffix}")
        ax.legend(loc="upper right", fontsize=8, ncol=min(4, len(names)))
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    return fig


def plot_tracking(result: Any, *, component: int = 0, title: str | None = None) -> Any:
    """Reference and output of one component (top) and its tracking error (bottom)."""
    plt = _plt()
    d = result.x.shape[1]
    state = _names(result, "state_names", "x", d)[component]
    error = _names(result, "error_names", "e", d)[component]
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    a.plot(result.t, result.y[:, component], "--", lw=1.4, label="reference")
    a.plot(result.t, result.x[:, component], lw=1.0, label="output")
    a.set_ylabel(_math(state, "x"))
    a.legend(loc="upper right", fontsize=8)
    a.grid(alpha=0.3)
    b.plot(result.t, result.e[:, component], lw=0.9)
    b.set_ylabel("error" if error == f"e{component + 1}" else error)
    b.set_xlabel("t [s]")
    b.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig


def plot_metric_vs(
    x: Sequence[float],
    series: Mapping[str, Sequence[float]],
    *,
    xlabel: str,
    ylabel: str,
    logx: bool = False,
    bands: Mapping[str, tuple[Sequence[float], Sequence[float]]] | None = None,
    title: str | None = None,
) -> Any:
    """Metrics against a swept parameter, with optional confidence bands."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, ys in series.items():
        ax.plot(x, ys, "o-", ms=4, label=name)
        if bands and name in bands:
            lo, hi = bands[name]
            ax.fill_between(x, lo, hi, alpha=0.2)
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    return fig


def plot_comparison(
    results: Mapping[str, Any], *, components: Sequence[int] | None = None, title: str | None = None
) -> Any:
    """Errors of several runs side by side: one column per run, one row per error component.

    The panels of a row share their y-axis, so the runs are read on one scale.
    """
    plt = _plt()
    names = list(results)
    first = results[names[0]]
    comps = list(components) if components is not None else list(range(first.x.shape[1]))
    fig, axes = plt.subplots(
        len(comps),
        len(names),
        figsize=(4.2 * len(names), 2.2 * len(comps) + 0.8),
        sharex=True,
        sharey="row",
        squeeze=False,
    )
    errors = _names(first, "error_names", "e", first.x.shape[1])
    for j, name in enumerate(names):
        res = results[name]
        for i, c in enumerate(comps):
            ax = axes[i, j]
            ax.plot(res.t, res.e[:, c], lw=0.9)
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel(_math(errors[c], "e"))
        axes[0, j].set_title(name, fontsize=9)
        axes[-1, j].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    return fig
