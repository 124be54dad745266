"""Fitted convergence orders against closed-form and manufactured solutions.

Every study fits the least-squares slope of log(error) against log(dt) over several steps and
asserts ``expected - 0.25 < observed < expected + 0.5`` (see ``_fde_helpers.assert_order``).

Expected orders (Diethelm, Ford & Freed 2004, for PECE): ``1 + q`` at a fixed time when the
integrand is smooth away from t = 0; where the solution has a fresh ``(t - t*)^q`` start
(t = 0, a delay kink, an input jump) the max norm over the grid sees ``min(2q, 1 + q)``;
``q = 1`` is Heun's method, order 2.
"""

from __future__ import annotations

from math import gamma

import numpy as np
import pytest

from fracsync import solve

from ._fde_helpers import assert_order, ml, pure_delay

QS = [0.3, 0.6, 0.9, 0.98, 1.0]


def _max_norm_order(q: float) -> float:
    return min(2 * q, 1 + q)


@pytest.mark.parametrize("q", QS)
def test_mittag_leffler_relaxation(q: float) -> None:
    lam, y0, t_final = 1.5, 2.0, 2.0
    dts = [1 / 25, 1 / 50, 1 / 100, 1 / 200, 1 / 400, 1 / 800]
    errs = []
    for dt in dts:
        sol = solve(lambda t, y, yd: -lam * y, q, [y0], t_final=t_final, dt=dt)
        errs.append(abs(sol.y[-1, 0] - y0 * ml(-lam * t_final**q, q)))
    assert_order(dts, errs, 1 + q)


@pytest.mark.parametrize("q", QS)
def test_garrappa_forced(q: float) -> None:
    # Garrappa (2009), eq. 27: D^q y = t^2 - y + 2 t^(2-q)/Gamma(3-q), y = t^2.
    c = 2.0 / gamma(3 - q)
    dts = [1 / 20, 1 / 40, 1 / 80, 1 / 160, 1 / 320, 1 / 640]
    errs = []
    for dt in dts:
        sol = solve(lambda t, y, yd: t**2 - y + c * t ** (2 - q), q, [0.0], t_final=1.0, dt=dt)
        errs.append(np.max(np.abs(sol.y[:, 0] - sol.t**2)))
    assert_order(dts, errs, 1 + q)


def test_pure_delay_reference_values() -> None:
    # pure delay D^q y = b y(t - tau), constant history phi0 (q = 0.8, b = -1, tau = 1, phi0 = 1).
    sol = solve(lambda t, y, yd: -yd[0], 0.8, [1.0], t_final=10.0, dt=1e-2, delays=[1.0])
    ref = {100: -0.073671274030834314352, 200: -0.16988591851099383634}
    ref[1000] = 0.033537694724482019194
    for n, value in ref.items():
        assert sol.t[n] == pytest.approx(n * 1e-2, abs=1e-12)
        assert abs(sol.y[n, 0] - value) < 2e-4
    # On [0, tau] the integrand is the constant history: product integration is exact there.
    exact = pure_delay(sol.t[:101], 0.8, -1.0, 1.0, 1.0)
    assert np.max(np.abs(sol.y[:101, 0] - exact)) < 1e-13


@pytest.mark.parametrize("q", QS)
def test_pure_delay_max_norm(q: float) -> None:
    b, tau, phi0, t_final = -1.0, 1.0, 1.0, 3.0
    dts = [1 / 10, 1 / 20, 1 / 40, 1 / 80, 1 / 160, 1 / 320]
    errs = []
    for dt in dts:
        sol = solve(lambda t, y, yd: b * yd[0], q, [phi0], t_final=t_final, dt=dt, delays=[tau])
        errs.append(np.max(np.abs(sol.y[:, 0] - pure_delay(sol.t, q, b, tau, phi0))))
    assert_order(dts, errs, _max_norm_order(q))


@pytest.mark.parametrize("q", QS)
def test_multi_order_decoupled_relaxations(q: float) -> None:
    # Three states with different orders (q, and two fixed partners): each component must
    # converge at its own order 1 + q_i, so the per-state weights are really per state.
    orders = np.array([q, 0.5, 0.95])
    lam = np.array([1.0, 2.0, 0.5])
    y0 = np.array([1.0, -1.0, 2.0])
    t_final = 2.0
    exact = np.array([y0[i] * ml(-lam[i] * t_final ** orders[i], orders[i]) for i in range(3)])
    dts = [1 / 25, 1 / 50, 1 / 100, 1 / 200, 1 / 400, 1 / 800]
    errs = np.array(
        [
            np.abs(
                solve(lambda t, y, yd: -lam * y, orders, y0, t_final=t_final, dt=dt).y[-1] - exact
            )
            for dt in dts
        ]
    )
    for i in range(3):
        assert_order(dts, errs[:, i], 1 + orders[i])


def _power(t: np.ndarray | float, c: float, p: float, q: float) -> np.ndarray | float:
    """``D^q (c t^p)`` for ``t >= 0``."""
    return c * gamma(p + 1) / gamma(p + 1 - q) * np.asarray(t) ** (p - q)


@pytest.mark.parametrize(("q1", "q2"), [(0.3, 0.9), (0.6, 0.98), (0.9, 0.6), (0.98, 1.0)])
def test_multi_order_coupled_manufactured(q1: float, q2: float) -> None:
    # y1* = 1 + t^2 (order q1), y2* = -0.5 + 0.8 t^2 (order q2), nonlinearly coupled; the
    # residual of the exact solution is put into the rhs.
    def y1s(t: float) -> float:
        return 1.0 + t**2

    def y2s(t: float) -> float:
        return -0.5 + 0.8 * t**2

    def rhs(t: float, y: np.ndarray, yd: np.ndarray) -> np.ndarray:
        g1 = -y[0] * y[1] + np.sin(y[1])
        g2 = -y[1] + 0.5 * y[0] ** 2
        g1s = -y1s(t) * y2s(t) + np.sin(y2s(t))
        g2s = -y2s(t) + 0.5 * y1s(t) ** 2
        return np.array([_power(t, 1.0, 2, q1) + g1 - g1s, _power(t, 0.8, 2, q2) + g2 - g2s])

    dts = [1 / 20, 1 / 40, 1 / 80, 1 / 160, 1 / 320, 1 / 640]
    errs = []
    for dt in dts:
        sol = solve(rhs, [q1, q2], [1.0, -0.5], t_final=1.0, dt=dt)
        exact = np.stack([y1s(sol.t), y2s(sol.t)], axis=1)
        errs.append(np.max(np.abs(sol.y - exact)))
    assert_order(dts, errs, 1 + min(q1, q2))


@pytest.mark.parametrize("q", QS)
@pytest.mark.parametrize("tau", [0.5, 0.37])
def test_manufactured_nonlinear_delay(q: float, tau: float) -> None:
    # y*(t) = phi0 + c t^2 for t >= 0, history phi0; a nonlinear term in y(t) and y(t - tau).
    # tau = 0.37 is off every grid used here (linear interpolation of the delayed value).
    phi0, c, p = 0.5, -0.7, 2.0

    def ys(t: float) -> float:
        return phi0 + c * t**p if t > 0 else phi0

    def g(y: float, yd: float) -> float:
        return -(y**3) + 0.8 * np.sin(2.0 * yd) - 0.3 * y * yd

    def rhs(t: float, y: np.ndarray, yd: np.ndarray) -> np.ndarray:
        resid = _power(t, c, p, q) - g(ys(t), ys(t - tau))
        return np.array([resid + g(y[0], yd[0, 0])])

    dts = [1 / 20, 1 / 40, 1 / 80, 1 / 160, 1 / 320, 1 / 640]
    errs = []
    for dt in dts:
        sol = solve(rhs, q, [phi0], t_final=1.5, dt=dt, delays=[tau], history=[phi0])
        exact = phi0 + c * sol.t**p
        errs.append(np.max(np.abs(sol.y[:, 0] - exact)))
    assert_order(dts, errs, 1 + q if q < 1 else 2.0)
