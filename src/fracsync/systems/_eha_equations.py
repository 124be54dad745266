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
    # tanh(v / eps) from one exp (three times cheaper than tanh; absolute error ~1e-16)
    q = math.exp(-2.0 * abs(v) / p[EPS])
    return (p[F_C] + (p[F_S] - p[F_C]) * math.exp(-r * r)) * math.copysign((1.0 - q) / (1.0 + q), v)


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


#: The free-motion zone starts at ``|v| >= FREE_MOTION * eps``: there the friction's ``tanh``
#: has the slope ``(F_s / eps) sech^2(10) = 8e-9 F_s / eps`` (3.7e-2 N s/m by default, against
#: 4.5e6 at rest), so the plant is no stiffer than its hydraulic and motor modes.
FREE_MOTION = 10.0


@jitable
def free(pos: float, vel: float, dp: float, sgn: float, p: Any) -> bool:
    """In the smooth, non-stiff zone: moving in direction ``sgn`` at ``|v| >= FREE_MOTION eps``,
    off both end stops and below the relief pressure (no kink of the force or the flow)."""
    if sgn * vel < FREE_MOTION * p[EPS] or pos < 0.0 or pos > p[X_MAX]:
        return False
    return abs(dp) <= p[P_RELIEF]


@jitable
def rk4_step_reduced(
    x0: float, x1: float, x2: float, x3: float, x4: float, V: float, p: Any, h: float,
    sgn: float,
) -> tuple[float, float, float, float, float, bool]:  # fmt: skip
    """One classical RK4 step of ``h`` of the reduced model.

    With ``sgn`` non-zero it also reports whether every stage and the end point stayed in
    the free-motion zone of :func:`free` (``sgn = 0``: not checked, reported ``True``).
    """
    hh = 0.5 * h
    a0, a1, a2, a3, a4 = reduced(x0, x1, x2, x3, x4, V, p)
    y0, y1, y2, y3, y4 = x0 + hh * a0, x1 + hh * a1, x2 + hh * a2, x3 + hh * a3, x4 + hh * a4
    ok = sgn == 0.0 or free(y0, y1, y2, sgn, p)
    b0, b1, b2, b3, b4 = reduced(y0, y1, y2, y3, y4, V, p)
    y0, y1, y2, y3, y4 = x0 + hh * b0, x1 + hh * b1, x2 + hh * b2, x3 + hh * b3, x4 + hh * b4
    ok = ok and (sgn == 0.0 or free(y0, y1, y2, sgn, p))
    c0, c1, c2, c3, c4 = reduced(y0, y1, y2, y3, y4, V, p)
    y0, y1, y2, y3, y4 = x0 + h * c0, x1 + h * c1, x2 + h * c2, x3 + h * c3, x4 + h * c4
    ok = ok and (sgn == 0.0 or free(y0, y1, y2, sgn, p))
    d0, d1, d2, d3, d4 = reduced(y0, y1, y2, y3, y4, V, p)
    h6 = h / 6.0
    y0 = x0 + h6 * (a0 + 2.0 * (b0 + c0) + d0)
    y1 = x1 + h6 * (a1 + 2.0 * (b1 + c1) + d1)
    y2 = x2 + h6 * (a2 + 2.0 * (b2 + c2) + d2)
    y3 = x3 + h6 * (a3 + 2.0 * (b3 + c3) + d3)
    y4 = x4 + h6 * (a4 + 2.0 * (b4 + c4) + d4)
    ok = ok and (sgn == 0.0 or free(y0, y1, y2, sgn, p))
    return y0, y1, y2, y3, y4, ok


@jitable
def rk4_step_two_chamber(
    x0: float, x1: float, x2: float, x3: float, x4: float, x5: float, V: float, p: Any,
    h: float, sgn: float,
) -> tuple[float, float, float, float, float, float, bool]:  # fmt: skip
    """:func:`rk4_step_reduced` for the two-chamber model (6 states)."""
    hh = 0.5 * h
    a0, a1, a2, a3, a4, a5 = two_chamber(x0, x1, x2, x3, x4, x5, V, p)
    y0, y1, y2, y3, y4, y5 = (
        x0 + hh * a0, x1 + hh * a1, x2 + hh * a2, x3 + hh * a3, x4 + hh * a4, x5 + hh * a5
    )  # fmt: skip
    ok = sgn == 0.0 or free(y0, y1, y2 - y3, sgn, p)
    b0, b1, b2, b3, b4, b5 = two_chamber(y0, y1, y2, y3, y4, y5, V, p)
    y0, y1, y2, y3, y4, y5 = (
        x0 + hh * b0, x1 + hh * b1, x2 + hh * b2, x3 + hh * b3, x4 + hh * b4, x5 + hh * b5
    )  # fmt: skip
    ok = ok and (sgn == 0.0 or free(y0, y1, y2 - y3, sgn, p))
    c0, c1, c2, c3, c4, c5 = two_chamber(y0, y1, y2, y3, y4, y5, V, p)
    y0, y1, y2, y3, y4, y5 = (
        x0 + h * c0, x1 + h * c1, x2 + h * c2, x3 + h * c3, x4 + h * c4, x5 + h * c5
    )  # fmt: skip
    ok = ok and (sgn == 0.0 or free(y0, y1, y2 - y3, sgn, p))
    d0, d1, d2, d3, d4, d5 = two_chamber(y0, y1, y2, y3, y4, y5, V, p)
    h6 = h / 6.0
    y0 = x0 + h6 * (a0 + 2.0 * (b0 + c0) + d0)
    y1 = x1 + h6 * (a1 + 2.0 * (b1 + c1) + d1)
    y2 = x2 + h6 * (a2 + 2.0 * (b2 + c2) + d2)
    y3 = x3 + h6 * (a3 + 2.0 * (b3 + c3) + d3)
    y4 = x4 + h6 * (a4 + 2.0 * (b4 + c4) + d4)
    y5 = x5 + h6 * (a5 + 2.0 * (b5 + c5) + d5)
    ok = ok and (sgn == 0.0 or free(y0, y1, y2 - y3, sgn, p))
    return y0, y1, y2, y3, y4, y5, ok


@njit
def rk4_reduced(x: Any, out: Any, V: float, p: Any, h: float, substeps: int, ratio: int) -> float:
    """One control sample of the reduced model from ``x`` into ``out`` (may be ``x``).

    Returns the sum of the new state (non-finite if any entry is: one check for the caller).

    ``substeps`` RK4 steps of ``h`` (the fine grid), except that at every ``ratio``-th fine
    point at which the piston moves freely (:func:`free`) one step of ``ratio h`` is tried
    instead and kept if all its stages stayed free (else the ``ratio`` fine steps are taken).
    ``ratio = 1`` is plain fixed-step RK4. The steps taken depend only on the state, so the
    interpreter and the kernel take the same ones.
    """
    x0, x1, x2, x3, x4 = x[0], x[1], x[2], x[3], x[4]
    hc = ratio * h
    k = 0
    while k < substeps:
        if ratio > 1 and k % ratio == 0 and k + ratio <= substeps:
            sgn = 1.0 if x1 > 0.0 else -1.0
            if free(x0, x1, x2, sgn, p):
                y0, y1, y2, y3, y4, ok = rk4_step_reduced(x0, x1, x2, x3, x4, V, p, hc, sgn)
                if ok:
                    x0, x1, x2, x3, x4 = y0, y1, y2, y3, y4
                    k += ratio
                    continue
        x0, x1, x2, x3, x4, _ = rk4_step_reduced(x0, x1, x2, x3, x4, V, p, h, 0.0)
        k += 1
    out[0], out[1], out[2], out[3], out[4] = x0, x1, x2, x3, x4
    return x0 + x1 + x2 + x3 + x4


@njit
def rk4_two_chamber(
    x: Any, out: Any, V: float, p: Any, h: float, substeps: int, ratio: int
) -> float:
    """:func:`rk4_reduced` for the two-chamber model (6 states)."""
    x0, x1, x2, x3, x4, x5 = x[0], x[1], x[2], x[3], x[4], x[5]
    hc = ratio * h
    k = 0
    while k < substeps:
        if ratio > 1 and k % ratio == 0 and k + ratio <= substeps:
            sgn = 1.0 if x1 > 0.0 else -1.0
            if free(x0, x1, x2 - x3, sgn, p):
                y0, y1, y2, y3, y4, y5, ok = rk4_step_two_chamber(
                    x0, x1, x2, x3, x4, x5, V, p, hc, sgn
                )
                if ok:
                    x0, x1, x2, x3, x4, x5 = y0, y1, y2, y3, y4, y5
                    k += ratio
                    continue
        x0, x1, x2, x3, x4, x5, _ = rk4_step_two_chamber(x0, x1, x2, x3, x4, x5, V, p, h, 0.0)
        k += 1
    out[0], out[1], out[2], out[3], out[4], out[5] = x0, x1, x2, x3, x4, x5
    return x0 + x1 + x2 + x3 + x4 + x5
