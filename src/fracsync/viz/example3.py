"""Figures of Example 3: tracking against the PID, the implemented loop, the plant's structure.

The paper's Figs. 13-14 are a photograph and a mechanical drawing; these diagrams show what
fracsync implements instead (the loop of eq. 55 around the simulated actuator).
"""

from __future__ import annotations

from typing import Any

from .figures import _plt

__all__ = ["plot_eha_loop", "plot_eha_plant", "plot_eha_tracking"]


def plot_eha_tracking(ours: Any, pid: Any, scale: float, title: str) -> Any:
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


def plot_eha_loop(ctrl: Any, scale: float | None = None) -> Any:
    """Fig. 13 (the paper's is a photograph): the control loop as implemented.

    ``ctrl`` is the loop's :class:`~fracsync.control.ControllerConfig` (its values as the
    controller reads them, the rules' included); ``scale`` the position unit the controller
    sees (``1/scale`` m), if any.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(11, 5.6))
    ax.set_xlim(0, 11)
    ax.set_ylim(-0.8, 4.8)
    ax.axis("off")
    pred = ctrl.predictor
    kind = pred.kind
    Np = getattr(pred, kind).Np
    horizon = f"Np = {Np}" if Np is not None else "Np = T / dt"
    up = (
        f"u_p: {kind} NMPC on the error model psi\n({horizon}, |u_p| <= {pred.max_up:g})"
        if pred.enabled
        else "u_p = 0 (switched off)"
    )
    rows = [
        (4.0, "D^q r (L1 scheme, q = 0.98)", "#eef"),
        (3.1, f"-K e,  K = {ctrl.feedback.K[0]:g}", "#efe"),
        (
            2.2,
            f"u_c = -{ctrl.compensator_gain:g} tanh(s / {ctrl.compensator_width:g})\n"
            "s = e P b = e H / (2K)",
            "#efe",
        ),
        (1.3, up, "#fee"),
        (
            0.4,
            f"-f_hat,  f_hat = RNT2FNN([x, v])\nD^q theta = gamma s zeta, "
            f"gamma = {ctrl.estimator.gamma:g}",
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
        "EHA, clip +-200 V\ncompiled RK4, 10-100 substeps\nper 1 ms sample (docs/eha.md)\n"
        f"shown in 1/{scale:g} m",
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


def plot_eha_plant() -> Any:
    """Fig. 14 (the paper's is a mechanical diagram): the simulated EHA's structure."""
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
