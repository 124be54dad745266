"""Example 3 (the hydrostatic actuator, eqs. 54-55, Figs. 13-16) for ``fracsync reproduce``.

Two references (Fig. 15: a multi-sine; Fig. 16: a staircase of varying amplitudes) times two
controllers (ours, eq. 55, and the PID baseline of ``docs/baselines.md``), all from the
shipped ``example3.toml`` through the same config machinery; the PID sees the same units
(its gains are stored converted in ``[baseline.params]``). Writes ``OUT/example3/``:
``tracking.csv`` (mm and V), ``fig13.png`` (the implemented control loop), ``fig14.png`` (the
simulated plant's structure), ``fig15.png``, ``fig16.png``, ``metrics.json`` and
``config.toml``. The paper prints no numbers for Example 3, so nothing is compared with it.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._json import dumps
from ..sim import Result
from ._files import write_text_atomic
from .closedloop import example_config

__all__ = [
    "EXAMPLE3_CONTROLLERS",
    "EXAMPLE3_REFERENCES",
    "example3_metrics",
    "example3_section",
    "plan_example3",
    "write_example3",
]

#: Fig. 16's reference, in the controller's units (5 cm about mid-stroke; see example3.toml):
#: levels 0, 1, 3, 1.5, -0.5, -2.5, -1.5, 0.5 cm, 0.5-s raised-cosine edges every 1.25 s.
STAIRCASE: dict[str, Any] = {
    "kind": "staircase",
    "params": {
        "levels": [0.0, 0.2, 0.6, 0.3, -0.1, -0.5, -0.3, 0.1],
        "times": [0.5, 1.75, 3.0, 4.25, 5.5, 6.75, 8.0],
        "ramp": 0.5,
    },
}

#: ``{name: (figure, description, reference table or None for the config's own)}``.
EXAMPLE3_REFERENCES: dict[str, tuple[str, str, dict[str, Any] | None]] = {
    "multisine": ("fig15", "multi-sine 2.25 cm at 0.2 Hz - 0.75 cm at 0.6 Hz", None),
    "staircase": ("fig16", "steps of 1-2 cm, 0.5 s raised-cosine edges", STAIRCASE),
}

#: ``{name: controller.kind}``: ours (eq. 55) and the PID baseline.
EXAMPLE3_CONTROLLERS: dict[str, str] = {"ours": "channel", "pid": "pid"}


def _base(t_final: float | None) -> dict[str, Any]:
    from ._files import shorten as _shorten

    return _shorten(example_config("example3"), t_final)


def plan_example3(t_final: float | None) -> dict[str, dict[str, Any]]:
    """The four runs ``example3/<reference>/<controller>`` as resolved configs."""
    base = _base(t_final)
    configs: dict[str, dict[str, Any]] = {}
    for ref_name, (_, _, ref) in EXAMPLE3_REFERENCES.items():
        for ctrl_name, kind in EXAMPLE3_CONTROLLERS.items():
            cfg = copy.deepcopy(base)
            if ref is not None:
                cfg["reference"] = copy.deepcopy(ref)  # replace, not merge: other params
            cfg["controller"]["kind"] = kind
            configs[f"example3/{ref_name}/{ctrl_name}"] = cfg
    return configs


def example3_metrics(result: Result, config: Mapping[str, Any]) -> dict[str, float]:
    """Tracking metrics in physical units: mm and the commanded voltage in V.

    ``rms_mm`` over all samples, ``max_after_settle_mm`` and ``late_rms_mm`` after
    ``run.settle_time`` (1 s), ``peak_u_V`` the largest commanded ``|u|`` over the applied
    samples and ``saturated_fraction`` the share of them at or beyond the drive's ``V_max``.
    """
    params = config["plant"].get("params", {})
    scale = np.atleast_1d(np.asarray(params.get("scale", 100.0), dtype=float))[0]
    v_max = float(params.get("V_max", 200.0))
    settle = float(config["run"].get("settle_time", 1.0))
    e_mm = result.e[:, 0] * 1000.0 / scale
    u = result.u[:-1, 0]
    late = result.t >= settle
    if not late.any():
        late = np.ones_like(result.t, dtype=bool)
    return {
        "rms_mm": float(np.sqrt(np.mean(e_mm**2))),
        "max_after_settle_mm": float(np.max(np.abs(e_mm[late]))),
        "late_rms_mm": float(np.sqrt(np.mean(e_mm[late] ** 2))),
        "peak_u_V": float(np.max(np.abs(u))) if u.size else 0.0,
        "saturated_fraction": float(np.mean(np.abs(u) >= v_max * (1 - 1e-12))) if u.size else 0.0,
        "settle_time_s": settle,
    }


_COLS = [
    "reference",
    "controller",
    "rms_mm",
    "max_after_settle_mm",
    "late_rms_mm",
    "peak_u_V",
    "saturated_fraction",
]


def _tracking_figure(ours: Result, pid: Result, scale: float, title: str) -> Any:
    from ..viz.figures import _plt

    plt = _plt()
    to_mm = 1000.0 / scale
    fig, (ax1, ax2, ax3) = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    t = ours.t
    ax1.plot(t, ours.y[:, 0] * to_mm / 10, "k--", lw=1.6, label="reference r")
    ax1.plot(t, ours.x[:, 0] * to_mm / 10, lw=1.0, label="position, ours (eq. 55)")
    ax1.plot(pid.t, pid.x[:, 0] * to_mm / 10, lw=1.0, alpha=0.8, label="position, PID")
    ax1.set_ylabel("position about\nmid-stroke [cm]")
    ax1.legend(loc="upper right", fontsize=8)
    ax2.plot(t, ours.e[:, 0] * to_mm, lw=0.9, label="ours")
    ax2.plot(pid.t, pid.e[:, 0] * to_mm, lw=0.9, alpha=0.8, label="PID")
    ax2.set_ylabel("error e = x - r [mm]")
    ax2.legend(loc="upper right", fontsize=8)
    ax3.plot(t[:-1], ours.u[:-1, 0], lw=0.8, label="ours")
    ax3.plot(pid.t[:-1], pid.u[:-1, 0], lw=0.8, alpha=0.8, label="PID")
    ax3.axhline(200.0, color="r", lw=0.6, ls=":")
    ax3.axhline(-200.0, color="r", lw=0.6, ls=":", label="+-200 V drive limit")
    ax3.set_ylabel("commanded\nvoltage [V]")
    ax3.set_xlabel("t [s]")
    ax3.legend(loc="upper right", fontsize=8)
    for ax in (ax1, ax2, ax3):
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    return fig


def _box(ax: Any, x: float, y: float, w: float, h: float, text: str, color: str) -> None:
    from matplotlib.patches import FancyBboxPatch

    ax.add_patch(
        FancyBboxPatch(
            (x - w / 2, y - h / 2), w, h, boxstyle="round,pad=0.02", fc=color, ec="k", lw=1.0
        )
    )
    ax.text(x, y, text, ha="center", va="center", fontsize=8)


def _arrow(ax: Any, a: tuple[float, float], b: tuple[float, float], label: str = "") -> None:
    ax.annotate("", xy=b, xytext=a, arrowprops={"arrowstyle": "->", "lw": 1.0})
    if label:
        ax.text((a[0] + b[0]) / 2, (a[1] + b[1]) / 2 + 0.12, label, ha="center", fontsize=7)


def _loop_diagram(config: Mapping[str, Any]) -> Any:
    """Fig. 13 (the paper's is a photograph): the control loop as implemented."""
    from ..viz.figures import _plt

    plt = _plt()
    c = config["controller"]
    scale = config["plant"]["params"].get("scale")
    fig, ax = plt.subplots(figsize=(11, 5.6))
    ax.set_xlim(0, 11)
    ax.set_ylim(-0.8, 4.8)
    ax.axis("off")
    up = (
        f"u_p: NMPC on the error model psi\n(Np = {c['Np']}, |u_p| <= {c['max_up']:g})"
        if c.get("use_up")
        else "u_p = 0 (switched off)"
    )
    rows = [
        (4.0, "D^q r (L1 scheme, q = 0.98)", "#eef"),
        (3.1, f"-K e,  K = {c['K'][0]:g}", "#efe"),
        (
            2.2,
            f"u_c = -{c['uc_gain']:g} tanh(s / {c['uc_width']:g})\ns = e P b = e H / (2K)",
            "#efe",
        ),
        (1.3, up, "#fee"),
        (
            0.4,
            f"-f_hat,  f_hat = RNT2FNN([x, v])\nD^q theta = gamma s zeta, gamma = {c['gamma']:g}",
            "#fee",
        ),
    ]
    _box(ax, 0.9, 4.0, 1.4, 0.6, "reference r(t)", "#eef")
    _box(ax, 2.6, 2.2, 1.2, 0.6, "e = x - r", "#fff")
    for y, text, color in rows:
        _box(ax, 5.4, y, 2.9, 0.7, text, color)
        ax.plot([6.85, 7.45], [y, 2.2 + (y - 2.2) * 0.08], "k-", lw=0.9)
    ax.add_patch(plt.Circle((7.6, 2.2), 0.2, fc="#ffd", ec="k"))
    ax.text(7.6, 2.2, "+", ha="center", va="center", fontsize=11)
    _box(
        ax,
        9.5,
        2.2,
        2.0,
        1.3,
        f"EHA, clip +-200 V\nLSODA per 1 ms sample\n(docs/eha.md)\nshown in 1/{scale:g} m",
        "#ddd",
    )
    _arrow(ax, (1.6, 4.0), (3.95, 4.0), "r")
    ax.plot([1.9, 1.9], [4.0, 2.35], "k-", lw=0.9)
    _arrow(ax, (1.9, 2.35), (2.0, 2.35))
    _arrow(ax, (3.2, 2.2), (3.75, 2.2), "e")
    ax.plot([3.75, 3.75], [1.3, 3.1], "k-", lw=0.9)
    for y in (3.1, 2.2, 1.3):
        _arrow(ax, (3.75, y), (3.95, y))
    _arrow(ax, (7.8, 2.2), (8.5, 2.2), "u [V]")
    ax.plot([9.5, 9.5], [1.55, -0.5], "k-", lw=0.9)
    ax.plot([9.5, 1.6], [-0.5, -0.5], "k-", lw=0.9)
    ax.plot([1.6, 1.6], [-0.5, 2.05], "k-", lw=0.9)
    _arrow(ax, (1.6, 2.05), (2.0, 2.05), "x")
    ax.plot([3.4, 3.4], [-0.5, 0.4], "k-", lw=0.9)
    _arrow(ax, (3.4, 0.4), (3.95, 0.4), "[x, v]")
    ax.text(
        5.5, -0.72, "measured [position, speed] in the controller's units", ha="center", fontsize=8
    )
    ax.set_title(
        "Fig. 13 (redrawn as a block diagram; the paper's is a photograph): the implemented loop, "
        "u = -f_hat - K e + D^q r + u_c + u_p (eq. 55)",
        fontsize=9,
    )
    return fig


def _plant_diagram() -> Any:
    """Fig. 14 (the paper's is a mechanical diagram): the simulated EHA's structure."""
    from ..viz.figures import _plt

    plt = _plt()
    fig, ax = plt.subplots(figsize=(11, 3.6))
    ax.set_xlim(0, 11)
    ax.set_ylim(0, 3.6)
    ax.axis("off")
    _box(ax, 1.0, 2.2, 1.6, 0.9, "drive\nV = clip(u, +-200 V)", "#ffd")
    _box(ax, 3.2, 2.2, 2.0, 1.1, "DC motor\nL_c di/dt = V - R_c i - K_w w\nK_c = 1 N m/A", "#eef")
    _box(ax, 5.6, 2.2, 2.0, 1.1, "pump + motor inertia\nJ dw/dt = K_c i - K_f w\n - D_p dP", "#eef")
    _box(
        ax,
        8.0,
        2.2,
        2.2,
        1.1,
        "cylinder (2 chambers)\n(V_0/beta) dP' = D_p w - A v\n - L dP - Q_relief",
        "#efe",
    )
    _box(
        ax,
        7.0,
        0.55,
        5.6,
        0.8,
        "piston + load M dv/dt = A dP - B v - F_f(v) + F_stop(x)\n"
        "F_f: Coulomb + Stribeck (tanh-smoothed, placeholders); end stops at 0, 12 cm",
        "#fee",
    )
    _arrow(ax, (1.8, 2.2), (2.2, 2.2), "V")
    _arrow(ax, (4.2, 2.2), (4.6, 2.2), "torque")
    _arrow(ax, (6.6, 2.2), (6.9, 2.2), "D_p w")
    _arrow(ax, (8.0, 1.65), (8.0, 1.0), "A dP")
    _arrow(ax, (9.6, 0.95), (9.0, 1.65), "v (flow A v)")
    _arrow(ax, (6.9, 1.95), (6.6, 1.95))
    ax.text(6.75, 1.72, "dP", ha="center", fontsize=7)
    ax.set_title(
        "Fig. 14 (redrawn): structure of the simulated EHA (Habibi & Goldenberg 2000; "
        "reduced 5-state model)",
        fontsize=10,
    )
    return fig


def write_example3(
    results: Mapping[str, Result], out: Path, t_final: float | None
) -> dict[str, Any]:
    """Write ``out/example3/`` and return the summary for the report."""
    from ..viz import save_figure
    from ._files import write_config
    from ._files import write_csv as _write_csv

    target = out / "example3"
    target.mkdir(parents=True, exist_ok=True)
    configs = plan_example3(t_final)
    base = _base(t_final)
    scale = float(np.atleast_1d(base["plant"]["params"].get("scale", 100.0))[0])
    metrics: dict[str, dict[str, dict[str, float]]] = {}
    rows = []
    for ref_name, (fig, desc, _) in EXAMPLE3_REFERENCES.items():
        metrics[ref_name] = {}
        for ctrl_name in EXAMPLE3_CONTROLLERS:
            key = f"example3/{ref_name}/{ctrl_name}"
            m = example3_metrics(results[key], configs[key])
            metrics[ref_name][ctrl_name] = m
            rows.append({"reference": ref_name, "controller": ctrl_name, **m})
        num = fig[3:]
        save_figure(
            _tracking_figure(
                results[f"example3/{ref_name}/ours"],
                results[f"example3/{ref_name}/pid"],
                scale,
                f"Fig. {num}: {desc}, Example 3",
            ),
            target / f"{fig}.png",
        )
    _write_csv(target / "tracking.csv", rows, _COLS)
    save_figure(_loop_diagram(base), target / "fig13.png")
    save_figure(_plant_diagram(), target / "fig14.png")
    write_text_atomic(target / "metrics.json", dumps(metrics, indent=2, sort_keys=True))
    write_config(
        target / "config.toml",
        base,
        "# Resolved configuration of Example 3 (ours, Fig. 15 reference). The PID runs set\n"
        '# controller.kind = "pid"; Fig. 16 replaces [reference] by the staircase of\n'
        "# fracsync.experiments.example3.STAIRCASE. The choices the paper leaves open:\n"
        "# fracsync/experiments/data/example3.toml and docs/example3.md",
    )
    return {
        "target": str(target),
        "rows": rows,
        "metrics": metrics,
        "config": base,
        "staircase": STAIRCASE,
    }


def example3_section(s: Mapping[str, Any]) -> list[str]:
    """The report's section: ours beside the PID, per reference."""
    from .report import _choices, _table

    out = ["## Example 3 (hydrostatic actuator, eqs. 54-55, Figs. 13-16)", ""]
    out += [
        "The paper prints no numbers for Example 3 (only Figs. 15-16), so there is nothing to "
        "compare with; ours (eq. 55) is shown beside the PID baseline of `docs/baselines.md`, "
        "run through the same config on the same references and in the same units. Errors in "
        "mm, `max_after_settle_mm` after 1 s, `peak_u_V` the largest commanded |u|, "
        "`saturated_fraction` the share of samples at the +-200 V limit "
        "(`example3/tracking.csv`):",
        "",
    ]
    out += [_table(s["rows"], _COLS)]
    m = s["metrics"]
    verdict = []
    for ref in m:
        o, p = m[ref]["ours"]["rms_mm"], m[ref]["pid"]["rms_mm"]
        if o == p:
            verdict.append(f"{ref}: ours and the PID tie ({o:.3g} mm RMS)")
        else:
            who = "ours" if o < p else "the PID"
            verdict.append(f"{ref}: {who} has the lower RMS (ours {o:.3g}, PID {p:.3g} mm)")
    out += ["", "; ".join(verdict) + "."]
    scale = s["config"]["plant"]["params"].get("scale")
    out += [
        "",
        f"Units: the controller sees the position in 1/{scale:g} m about mid-stroke; the "
        "paper gives none, and the 1000 of eq. 55 multiplies e, so the unit is the loop gain. "
        "It is chosen by the PID's own rule (gain margin >= 2, phase margin >= 30 deg on the "
        "frictionless linearised loop); centimetres would fail it (docs/example3.md).",
        "Figures: `example3/fig13.png` (the implemented loop; the paper's Fig. 13 is a "
        "photograph), `fig14.png` (the simulated plant's structure; the paper's is a "
        "mechanical drawing), `fig15.png`, `fig16.png`.",
        "",
        "Choices where the paper is silent (`example3/config.toml`):",
        "",
    ]
    out += [
        _choices(
            s["config"],
            [
                "K",
                "H",
                "gamma",
                "theta_radius",
                "f_recurrent_weight",
                "f_centers",
                "f_sigma",
                "uc_gain",
                "uc_width",
                "use_up",
                "max_up",
                "psi_e_scale",
            ],
        )
    ]
    return out
