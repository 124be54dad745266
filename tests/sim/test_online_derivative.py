"""The online ``D^q y`` of a deployed controller (``fracsync.sim.deploy.OnlineDerivative``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fracsync.fde.integrator import HeldInputIntegrator
from fracsync.sim.deploy import OnlineDerivative


@pytest.mark.parametrize("q", [0.6, 0.98])
def test_a_signal_with_a_held_derivative_is_read_back_one_sample_late(q: float) -> None:
    # y from held inputs v_n: the estimate at t_{n+1} is v_n to round-off
    rng = np.random.default_rng(3)
    v = rng.standard_normal((400, 3))
    integ = HeldInputIntegrator(q, [0.5, -1.0, 2.0], dt=1e-3, memory="exact")
    ys = [integ.y.copy()] + [integ.step(row).copy() for row in v]
    est = OnlineDerivative(q, 3, 1e-3, "channels")
    out = np.array([est.update(y).copy() for y in ys])
    assert np.array_equal(out[0], np.zeros(3))  # nothing known at the first sample
    assert np.allclose(out[1:], v, rtol=0, atol=1e-8 * np.abs(v).max())


def test_a_chain_estimates_only_its_last_entry() -> None:
    q, dt = 0.9, 1e-3
    t = np.arange(500) * dt
    # y2 = t^(1+q) / Gamma(2+q), whose D^q is t (y1 is any signal: its D^q is y2 in a chain)
    y2 = t ** (1 + q) / math.gamma(2 + q)
    ys = np.stack([t**2 / 2, y2], axis=1)
    est = OnlineDerivative(q, 2, dt, "chain")
    out = np.array([est.update(y).copy() for y in ys])
    assert np.array_equal(out[:, 0], ys[:, 1])  # D^q y_1 = y_2, exactly
    # D^q y2 = t: the held-equivalent over [t_{n-1}, t_n) is about t_n - dt/2
    err = out[50:, 1] - (t[50:] - dt / 2)
    assert np.abs(err).max() < 1e-3 * dt  # measured 3.3e-7: the midpoint's value


def test_the_estimator_copies_and_rebinds_its_views() -> None:
    import copy

    est = OnlineDerivative(0.9, 2, 1e-3, "chain")
    est.update(np.array([0.0, 1.0]))
    twin = copy.deepcopy(est)
    a = est.update(np.array([0.1, 1.5])).copy()
    b = twin.update(np.array([0.1, 1.5])).copy()
    assert np.array_equal(a, b) and a[0] == 1.5
