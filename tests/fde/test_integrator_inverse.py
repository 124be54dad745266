"""``HeldInputIntegrator.step_to``: the held input that reaches a given sample (the inverse of
``step``), i.e. the held-equivalent Caputo derivative of a sampled signal."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fracsync._jit import jit_available
from fracsync.fde.integrator import HeldInputIntegrator

PATHS = [("exact", False), ("fast", False)]
if jit_available():
    PATHS.append(("fast", True))


@pytest.mark.parametrize(("memory", "use_jit"), PATHS)
@pytest.mark.parametrize("order", [0.55, 0.98, 1.0])
def test_step_to_recovers_the_inputs_of_a_forward_run(memory: str, use_jit: bool, order: float):
    rng = np.random.default_rng(3)
    u = rng.normal(size=(700, 2)) * [1.0, 50.0]  # past the fast memory's window
    y0 = np.array([0.3, -1.0])
    fwd = HeldInputIntegrator(order, y0, dt=1e-3, memory=memory, use_jit=use_jit)
    ys = np.array([fwd.step(ui) for ui in u])
    inv = HeldInputIntegrator(order, y0, dt=1e-3, memory=memory, use_jit=use_jit)
    got = np.array([inv.step_to(yk).copy() for yk in ys])
    np.testing.assert_allclose(got, u, rtol=0, atol=1e-7 * np.abs(u).max())
    np.testing.assert_allclose(inv.y, ys[-1], rtol=1e-12, atol=1e-12)
    assert inv.n == len(u)


def test_step_to_with_one_order_per_component_on_exact_memory():
    rng = np.random.default_rng(5)
    u = rng.normal(size=(300, 2))
    fwd = HeldInputIntegrator([0.6, 0.9], [0.0, 1.0], dt=1e-2, capacity=16)  # grows
    ys = [fwd.step(ui) for ui in u]
    inv = HeldInputIntegrator([0.6, 0.9], [0.0, 1.0], dt=1e-2, capacity=16)
    got = np.array([inv.step_to(yk).copy() for yk in ys])
    np.testing.assert_allclose(got, u, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(
    order=st.floats(0.1, 1.0),
    u=st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=40),
)
def test_step_to_inverts_step_for_any_order_and_input(order: float, u: list[float]):
    fwd = HeldInputIntegrator(order, [0.0], dt=1e-2)
    inv = HeldInputIntegrator(order, [0.0], dt=1e-2)
    for ui in u:
        y = fwd.step([ui])
        v = inv.step_to(y)
        assert math.isclose(v[0], ui, rel_tol=1e-9, abs_tol=1e-9 * (1.0 + max(map(abs, u))))


def _eoc(errors: list[float], dts: list[float]) -> float:
    return float(np.polyfit(np.log(dts), np.log(errors), 1)[0])


@pytest.mark.parametrize(("memory", "use_jit"), PATHS)
def test_held_derivative_of_t_squared_converges(memory: str, use_jit: bool):
    # D^q t^2 = 2 t^(2-q) / Gamma(3-q). The held value of an interval is the derivative at
    # the interval's midpoint to order 1 + q, and at either end to order 1.
    q = 0.8
    dts = [1e-2, 5e-3, 2.5e-3, 1.25e-3]
    mid, left = [], []
    for dt in dts:
        integ = HeldInputIntegrator(q, [0.0], dt=dt, memory=memory, use_jit=use_jit)
        t = np.arange(round(1.0 / dt) + 1) * dt
        v = np.array([integ.step_to([tk**2])[0] for tk in t[1:]])
        late = t[:-1] >= 0.5
        exact = lambda s: 2.0 * s ** (2.0 - q) / math.gamma(3.0 - q)  # noqa: E731
        mid.append(float(np.abs(v - exact(t[:-1] + dt / 2))[late].max()))
        left.append(float(np.abs(v - exact(t[:-1]))[late].max()))
    assert _eoc(mid, dts) > 1.0 + q - 0.25
    assert _eoc(left, dts) > 1.0 - 0.25
    assert mid[-1] < 2e-6


@pytest.mark.parametrize(("memory", "use_jit"), PATHS)
@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf]])
def test_a_non_finite_sample_is_refused_and_changes_nothing(memory, use_jit, bad):
    integ = HeldInputIntegrator(0.9, [0.0, 0.0], dt=1e-3, memory=memory, use_jit=use_jit)
    twin = HeldInputIntegrator(0.9, [0.0, 0.0], dt=1e-3, memory=memory, use_jit=use_jit)
    for k in range(5):
        integ.step_to([0.1 * k, -0.2 * k])
        twin.step_to([0.1 * k, -0.2 * k])
    with pytest.raises(ValueError, match="y_next must be finite"):
        integ.step_to(bad)
    assert integ.n == 5
    np.testing.assert_array_equal(integ.y, twin.y)
    # and the next sample gives what the twin gives, bit for bit
    np.testing.assert_array_equal(integ.step_to([1.0, 2.0]), twin.step_to([1.0, 2.0]))


def test_a_sample_of_another_shape_is_refused():
    integ = HeldInputIntegrator(0.9, [0.0, 0.0], dt=1e-3)
    with pytest.raises(ValueError, match=r"y_next must have shape \(2,\), got shape \(3,\)"):
        integ.step_to([1.0, 2.0, 3.0])
    assert integ.n == 0


def test_step_to_agrees_between_the_compiled_and_numpy_fast_paths():
    if not jit_available():
        pytest.skip("numba is not installed")
    rng = np.random.default_rng(11)
    samples = np.cumsum(rng.normal(size=(500, 1)) * 1e-3, axis=0)
    a = HeldInputIntegrator(0.98, [0.0], dt=1e-3, memory="fast", use_jit=True)
    b = HeldInputIntegrator(0.98, [0.0], dt=1e-3, memory="fast", use_jit=False)
    va = np.array([a.step_to(s)[0] for s in samples])
    vb = np.array([b.step_to(s)[0] for s in samples])
    np.testing.assert_allclose(va, vb, rtol=1e-9, atol=1e-9)
