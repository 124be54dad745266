"""The EHA's equations and its fixed-step RK4, shared by the interpreter and the kernels.

Every function here is written once on numbers and a parameter vector ``p`` (indexed by
the constants below, in the order of :data:`PARAMETERS`). With numba installed
:func:`rk4_reduced` and :func:`rk4_two_chamber` are compiled (the equations inlined); their
``py_func`` is the same code run by the interpreter on Python floats and a tuple ``p``,
which is the numpy path of :class:`~fracsync.systems.eha.EHAPlant`. Both do the same IEEE
operations in the same order (``math.exp`` and ``math.tanh`` are the C library's in both),
so the two paths give the same numbers bit for bit (``tests/systems/test_eha.py``).

Everything the kernels inline lives in this one file: numba's cache is invalidated by the
kernel's own file only.
"""

from __future__ import annotations

import math
from typing import Any

from .._jit import jitable, njit

__all__ = ["PARAMETERS", "friction", "reduced", "rk4_reduced", "rk4_two_chamber", "two_chamber"]

#: The fields of :class:`~fracsync.systems.eha.EHAParameters` in the vector ``p``, then
#: ``V_chamber`` (the two-chamber model's volume at mid-stroke).
PARAMETERS = (
    "D_p", "A", "V_0", "beta_e", "M", "B", "L", "J_pm", "K_f", "K_c", "K_w", "R_c", "L_c",
    "x_max", "F_c", "F_s", "v_s", "eps", "F_load", "V_max", "k_stop", "c_stop", "P_relief",
    "K_relief", "V_chamber",
)  # fmt: skip
(D_P, A, V_0, BETA, M, B, L, J_PM, K_F, K_C, K_W, R_C, L_C, X_MAX, F_C, F_S, V_S, EPS, F_LOAD,
 V_MAX, K_STOP, C_STOP, P_RELIEF, K_RELIEF, V_CH) = range(len(PARAMETERS))  # fmt: skip


@jitable(inline=True)
def friction(v: float, p: Any) -> float:
    """Smoothed Coulomb + Stribeck friction ``F_f(v)`` [N], opposing ``v``."""
    if p[F_C] == 0.0 and p[F_S] == 0.0:
        return 0.0
    r = v / p[V_S]
    return (p[F_C] + (p[F_S] - p[F_C]) * math.exp(-r * r)) * math.tanh(v / p[EPS])


@jitable(inline=True)
def stop_force(x: float, v: float, p: Any) -> float:
    """One-sided spring-damper contact at ``0`` and ``x_max``; it pushes, never pulls."""
    if x > p[X_MAX]:
        return -max(p[K_STOP] * (x - p[X_MAX]) + p[C_STOP] * v, 0.0)
    if x < 0.0:
        return max(-p[K_STOP] * x - p[C_STOP] * v, 0.0)
    return 0.0


@jitable(inline=True)
def relief_flow(dp: float, p: Any) -> float:
    """Flow across the cross-port relief valves (from the high- to the low-pressure side)."""
    excess = abs(dp) - p[P_RELIEF]
    if excess <= 0.0:
        return 0.0
    return math.copysign(p[K_RELIEF] * excess, dp)


@jitable
def reduced(
    pos: float, vel: float, dp: float, cur: float, om: float, V: float, p: Any
) -> tuple[float, float, float, float, float]:
    """The reduced model's derivatives for the (already saturated) voltage ``V``."""
    force = p[A] * dp - p[B] * vel - friction(vel, p) - p[F_LOAD] + stop_force(pos, vel, p)
    flow = p[D_P] * om - p[A] * vel - p[L] * dp - relief_flow(dp, p)
    return (
        vel,
        force / p[M],
        p[BETA] / p[V_0] * flow,
        (V - p[R_C] * cur - p[K_W] * om) / p[L_C],
        (p[K_C] * cur - p[K_F] * om - p[D_P] * dp) / p[J_PM],
    )


@jitable
def two_chamber(
    pos: float, vel: float, p1: float, p2: float, cur: float, om: float, V: float, p: Any
) -> tuple[float, float, float, float, float, float]:
    """The two-chamber model's derivatives for the (already saturated) voltage ``V``."""
    dp = p1 - p2
    force = p[A] * dp - p[B] * vel - friction(vel, p) - p[F_LOAD] + stop_force(pos, vel, p)
    # Chamber volumes (V_chamber at mid-stroke); kept positive if an end stop is overrun.
    vc = p[V_CH]
    shift = p[A] * (pos - 0.5 * p[X_MAX])
    v1 = max(vc + shift, 0.05 * vc)
    v2 = max(vc - shift, 0.05 * vc)
    cross = p[L] * dp + relief_flow(dp, p)
    pump = p[D_P] * om
    return (
        vel,
        force / p[M],
        p[BETA] / v1 * (pump - p[A] * vel - cross),
        p[BETA] / v2 * (-pump + p[A] * vel + cross),
        (V - p[R_C] * cur - p[K_W] * om) / p[L_C],
        (p[K_C] * cur - p[K_F] * om - p[D_P] * dp) / p[J_PM],
    )


@njit
def rk4_reduced(x: Any, V: float, p: Any, h: float, substeps: int) -> None:
    """``substeps`` classical RK4 steps of ``h`` of the reduced model, ``x`` updated in place."""
    x0, x1, x2, x3, x4 = x[0], x[1], x[2], x[3], x[4]
    hh = 0.5 * h
    h6 = h / 6.0
    for _ in range(substeps):
        a0, a1, a2, a3, a4 = reduced(x0, x1, x2, x3, x4, V, p)
        b0, b1, b2, b3, b4 = reduced(
            x0 + hh * a0, x1 + hh * a1, x2 + hh * a2, x3 + hh * a3, x4 + hh * a4, V, p
        )
        c0, c1, c2, c3, c4 = reduced(
            x0 + hh * b0, x1 + hh * b1, x2 + hh * b2, x3 + hh * b3, x4 + hh * b4, V, p
        )
        d0, d1, d2, d3, d4 = reduced(
            x0 + h * c0, x1 + h * c1, x2 + h * c2, x3 + h * c3, x4 + h * c4, V, p
        )
        x0 = x0 + h6 * (a0 + 2.0 * (b0 + c0) + d0)
        x1 = x1 + h6 * (a1 + 2.0 * (b1 + c1) + d1)
        x2 = x2 + h6 * (a2 + 2.0 * (b2 + c2) + d2)
        x3 = x3 + h6 * (a3 + 2.0 * (b3 + c3) + d3)
        x4 = x4 + h6 * (a4 + 2.0 * (b4 + c4) + d4)
    x[0], x[1], x[2], x[3], x[4] = x0, x1, x2, x3, x4


@njit
def rk4_two_chamber(x: Any, V: float, p: Any, h: float, substeps: int) -> None:
    """:func:`rk4_reduced` for the two-chamber model (6 states)."""
    x0, x1, x2, x3, x4, x5 = x[0], x[1], x[2], x[3], x[4], x[5]
    hh = 0.5 * h
    h6 = h / 6.0
    for _ in range(substeps):
        a0, a1, a2, a3, a4, a5 = two_chamber(x0, x1, x2, x3, x4, x5, V, p)
        b0, b1, b2, b3, b4, b5 = two_chamber(
            x0 + hh * a0, x1 + hh * a1, x2 + hh * a2, x3 + hh * a3, x4 + hh * a4,
            x5 + hh * a5, V, p,
        )  # fmt: skip
        c0, c1, c2, c3, c4, c5 = two_chamber(
            x0 + hh * b0, x1 + hh * b1, x2 + hh * b2, x3 + hh * b3, x4 + hh * b4,
            x5 + hh * b5, V, p,
        )  # fmt: skip
        d0, d1, d2, d3, d4, d5 = two_chamber(
            x0 + h * c0, x1 + h * c1, x2 + h * c2, x3 + h * c3, x4 + h * c4, x5 + h * c5, V, p
        )
        x0 = x0 + h6 * (a0 + 2.0 * (b0 + c0) + d0)
        x1 = x1 + h6 * (a1 + 2.0 * (b1 + c1) + d1)
        x2 = x2 + h6 * (a2 + 2.0 * (b2 + c2) + d2)
        x3 = x3 + h6 * (a3 + 2.0 * (b3 + c3) + d3)
        x4 = x4 + h6 * (a4 + 2.0 * (b4 + c4) + d4)
        x5 = x5 + h6 * (a5 + 2.0 * (b5 + c5) + d5)
    x[0], x[1], x[2], x[3], x[4], x[5] = x0, x1, x2, x3, x4, x5
