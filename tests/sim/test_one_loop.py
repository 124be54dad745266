"""One closed loop and one set of numerics: the baselines run on the library's own machinery.

``simulate`` is the closed loop of every controller, the PID on the sampled EHA plant
included; the baselines' numerics are the library's (the fractional integral of the sliding
surface is ``HeldInputIntegrator``, the fuzzy rule base an ``RNT1FNN``). Each is held equal
here to the independent statement it replaced.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fracsync.control.baselines import (
    PID,
    FractionalIntegral,
    LinLeeFuzzySMC,
    LinLeeParameters,
    fuzzy_basis,
    run_eha_tracking,
)
from fracsync.fuzzy import RNT1FNN
from fracsync.sim import CallableReference, simulate
from fracsync.systems.eha import EHAPlant


def _reference(t):  # type: ignore[no-untyped-def]
    return 0.06 + 0.02 * np.sin(math.pi * np.asarray(t))


def test_the_pid_on_the_eha_is_simulate_bit_for_bit() -> None:
    ref = CallableReference(_reference, derivatives="setpoint")
    res = simulate(EHAPlant(), PID(), reference=ref, t_final=0.3, dt=1e-3, reference_order=1.0)
    old = run_eha_tracking(PID(), lambda t: float(_reference(t)), 0.3)
    assert np.array_equal(res.x[:, 0], old.x) and np.array_equal(res.x[:, 1], old.v)
    assert np.array_equal(res.u[:, 0], old.u) and np.array_equal(res.y[:, 0], old.r)
    for name in ("P", "I", "D", "u_unsat"):
        assert np.array_equal(res.parts[name], old.parts[name])
    assert res.state_names == ("position", "velocity") and res.input_names == ("voltage",)
    # the loop is not trivially equal: the actuator moved and the PID worked
    assert np.ptp(res.x[:, 0]) > 1e-3 and np.max(np.abs(res.u)) > 10.0


@pytest.mark.parametrize("alpha", [0.02, 0.5, 1.0])
def test_fractional_integral_is_the_rectangle_rule(alpha: float) -> None:
    """The integral of the sliding surface against the product rectangle rule written out."""
    dt, n = 1e-2, 300
    rng = np.random.default_rng(3)
    v = rng.normal(size=n + 1)
    fi = FractionalIntegral(alpha, dt, capacity=16)
    got = np.array([fi.update(x) for x in v])
    m = np.arange(1, n + 1, dtype=np.float64)
    w = dt**alpha / math.gamma(alpha + 1.0) * (m**alpha - (m - 1.0) ** alpha)
    want = np.array([0.0] + [float(np.dot(v[1 : k + 1], w[k - 1 :: -1])) for k in range(1, n + 1)])
    assert np.allclose(got, want, rtol=1e-12, atol=1e-14)
    fi.reset()  # and again: one interval of a unit signal gives dt^alpha / Gamma(alpha + 1)
    assert fi.update(5.0) == 0.0
    assert fi.update(1.0) == pytest.approx(dt**alpha / math.gamma(alpha + 1.0), rel=1e-14)


def test_lin_lee_rule_base_is_the_rnt1fnn_and_the_formula() -> None:
    p = LinLeeParameters()
    c = np.asarray(p.centres)
    net = RNT1FNN(np.stack([c, c]), p.width, recurrence="none")
    rng = np.random.default_rng(0)
    for x in rng.normal(scale=12.0, size=(300, 2)):
        assert np.allclose(net.regressor(x), fuzzy_basis(x, c, p.width), rtol=0, atol=1e-15)
    # where no rule fires the network is defined (zeros) and the formula uniform, never NaN
    far = np.array([1e6, -1e6])
    assert not net.regressor(far).any() and fuzzy_basis(far, c, p.width).sum() == 1.0


def test_lin_lee_uses_that_rule_base() -> None:
    ctrl = LinLeeFuzzySMC()
    x = np.array([1.0, -2.0])
    for n in range(20):
        ctrl(n * 1e-3, x, np.zeros(2), np.zeros(2))
    theta = ctrl.theta
    _, parts = ctrl(0.02, x, np.zeros(2), np.zeros(2))
    p = ctrl.params
    xi = fuzzy_basis(x, np.asarray(p.centres), p.width)
    assert parts["f_hat"] == pytest.approx(float(theta @ xi), rel=1e-14)
