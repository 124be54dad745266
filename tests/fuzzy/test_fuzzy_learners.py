"""RLS (eqs. 19-20) and the fractional adaptive law (eq. 40)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fracsync import FractionalStepper
from fracsync.fuzzy import RLS, RNT2FNN, FractionalAdaptiveLaw


def _regressors(T, seed=0):
    rng = np.random.default_rng(seed)
    net = RNT2FNN([[-1, 0, 1], [-1, 0, 1]], (0.4, 0.7), input_sigma=(0.05, 0.1), recurrence="none")
    return net.regressor(rng.uniform(-1.5, 1.5, size=(T, 2)))


def test_rls_recovers_a_linear_in_theta_target():
    Z = _regressors(400)
    theta_star = np.random.default_rng(1).normal(size=9)
    rls = RLS(9, p0=1e10)  # a weak prior: its bias is ~ 1/p0
    for z, y in zip(Z, Z @ theta_star, strict=True):
        e = rls.update(z, y)
    assert np.max(np.abs(rls.theta - theta_star)) < 1e-8
    assert abs(e) < 1e-8


def test_rls_is_the_regularised_least_squares_solution():
    Z = _regressors(60, seed=2)
    y = Z @ np.arange(9.0) + np.random.default_rng(3).normal(scale=0.1, size=60)
    theta0 = np.full(9, 0.5)
    rls = RLS(9, p0=100.0, theta0=theta0)
    for z, t in zip(Z, y, strict=True):
        rls.update(z, t)
    # Minimiser of |y - Z theta|^2 + |theta - theta0|^2 / p0, and P = (Z^T Z + I / p0)^-1.
    A = Z.T @ Z + np.eye(9) / 100.0
    want = np.linalg.solve(A, Z.T @ y + theta0 / 100.0)
    assert np.allclose(rls.theta, want, rtol=0, atol=1e-8)
    assert np.allclose(rls.P, np.linalg.inv(A), rtol=1e-7, atol=1e-9)
    assert np.array_equal(rls.P, rls.P.T)


def test_rls_with_forgetting_tracks_a_change_and_the_trace_bound_holds():
    Z = _regressors(1200, seed=4)
    a, b = np.ones(9), -np.ones(9)
    rls = RLS(9, p0=100.0, forgetting=0.95, max_trace=50.0)
    plain = RLS(9, p0=100.0)
    for k, z in enumerate(Z):
        y = z @ (a if k < 600 else b)
        rls.update(z, y)
        plain.update(z, y)
        assert np.trace(rls.P) <= 50.0 * (1 + 1e-12)
    assert np.max(np.abs(rls.theta - b)) < 1e-6
    assert np.max(np.abs(plain.theta - b)) > 0.1  # without forgetting it lags behind


def test_adaptive_law_integrates_a_held_input_exactly():
    q, dt, gamma = 0.7, 0.05, 3.0
    rng = np.random.default_rng(5)
    s = rng.normal(size=40)
    Z = rng.uniform(size=(40, 3))
    law = FractionalAdaptiveLaw(3, q, dt, gamma, theta0=[1.0, 0.0, -1.0])
    for k in range(40):
        theta = law.update(s[k], Z[k])
        # Riemann-Liouville integral of order q of the piecewise-constant input.
        m = (k + 1) - np.arange(k + 1.0)  # distances in samples from t_{k+1} to each t_j
        w = dt**q * (m**q - (m - 1) ** q) / math.gamma(q + 1)
        want = np.array([1.0, 0.0, -1.0]) + gamma * (w * s[: k + 1]) @ Z[: k + 1]
        assert np.allclose(theta, want, rtol=0, atol=1e-12)


def test_integer_order_variant_is_explicit_euler_and_matches_the_stepper():
    dt, gamma = 0.01, 2.0
    rng = np.random.default_rng(6)
    law = FractionalAdaptiveLaw(2, 1.0, dt, gamma)
    st = FractionalStepper(lambda t, y, yd, u: u, 1.0, np.zeros(2), dt=dt, keep_every=0)
    theta = np.zeros(2)
    for _ in range(50):
        s, z = rng.normal(), rng.uniform(size=2)
        theta = theta + dt * gamma * s * z
        assert np.allclose(law.update(s, z), theta, rtol=0, atol=1e-14)
        assert np.allclose(st.step(gamma * s * z), theta, rtol=0, atol=1e-13)


@pytest.mark.parametrize(("q", "shrink"), [(0.9, 0.05), (1.0, 0.01)])
def test_adaptive_law_drives_the_estimation_error_to_zero(q, shrink):
    """Plant y = theta*^T zeta(x(t)); the law D^q theta = gamma e zeta with e = y - theta^T zeta."""
    theta_star = np.array([1.0, -0.5, 2.0, 0.7])
    net = RNT2FNN([[-1, 1], [-1, 1]], (0.6, 0.9), input_sigma=(0.05, 0.1))
    dt = 0.01
    law = FractionalAdaptiveLaw(4, q, dt, gamma=20.0)
    err, dist = [], []
    for n in range(4000):
        t = n * dt
        zeta = net.regressor(np.array([np.sin(2 * t), np.cos(3.1 * t)]))
        e = float((theta_star - law.theta) @ zeta)
        err.append(abs(e))
        dist.append(float(np.linalg.norm(theta_star - law.theta)))
        law.update(e, zeta)
    windows = np.max(np.reshape(err, (8, 500)), axis=1)
    assert windows[-1] < shrink * windows[0]
    assert np.all(np.diff(windows) < 0)  # decays window after window
    assert dist[-1] < 0.05 * dist[0]


@pytest.mark.parametrize("q", [0.8, 1.0])
def test_projection_keeps_theta_in_the_ball(q):
    law = FractionalAdaptiveLaw(3, q, 0.01, gamma=50.0, theta0=[0.5, 0.0, 0.0], radius=1.0)
    z = np.array([1.0, 0.5, 0.2])
    norms = [np.linalg.norm(law.update(1.0, z)) for _ in range(300)]
    assert max(norms) <= 1.0 + 1e-12
    assert norms[-1] > 0.99  # pushed outward, it reaches the sphere and stays on it
    free = FractionalAdaptiveLaw(3, q, 0.01, gamma=50.0, theta0=[0.5, 0.0, 0.0])
    assert np.linalg.norm([free.update(1.0, z) for _ in range(300)][-1]) > 2.0


@pytest.mark.parametrize("memory", ["fast", "exact"])
def test_projected_law_compiled_step_is_its_python_rhs(memory, monkeypatch):
    """With numba the projected law's stepper takes each step in one compiled call
    (``fracsync.fuzzy._law_kernel``); its numbers are the Python rhs's (numpy path) to
    round-off, on and off the sphere."""
    pytest.importorskip("numba")
    from fracsync._jit import jit_available

    if not jit_available():
        pytest.skip("FRACSYNC_NO_JIT is set")
    rng = np.random.default_rng(8)
    data = [(rng.normal(), rng.uniform(size=9)) for _ in range(400)]

    def run(jit: str) -> tuple[np.ndarray, list[float]]:
        monkeypatch.setenv("FRACSYNC_JIT", jit)
        law = FractionalAdaptiveLaw(9, 0.9, 1e-3, gamma=400.0, radius=2.0, memory=memory)
        assert law._stepper.use_jit == (jit == "1")
        out = [law.update(s, z) for s, z in data]
        return np.array(out), [float(np.linalg.norm(t)) for t in out]

    jit, _ = run("1")
    ref, ref_norms = run("0")
    assert max(ref_norms) == pytest.approx(2.0)  # the projection acted
    assert min(ref_norms) < 1.0
    # (equal bit for bit on the development machine; BLAS may order numpy's sums otherwise)
    np.testing.assert_allclose(jit, ref, rtol=1e-12, atol=1e-14)


def test_adaptive_law_fast_memory_agrees_with_exact():
    rng = np.random.default_rng(12)
    exact = FractionalAdaptiveLaw(3, 0.8, 0.01, 2.0, memory="exact")
    fast = FractionalAdaptiveLaw(3, 0.8, 0.01, 2.0, memory="fast")
    for _ in range(600):
        s, z = rng.normal(), rng.uniform(size=3)
        a, b = exact.update(s, z), fast.update(s, z)
    assert np.allclose(a, b, rtol=0, atol=1e-7)


@pytest.mark.parametrize(
    ("q", "memory", "radius"), [(0.8, "fast", None), (0.8, "exact", 1.0), (1.0, "exact", None)]
)
def test_adaptive_law_advance_is_update_without_the_copy(q, memory, radius):
    # the same numbers, bit for bit; update's result is the caller's, advance's the law's
    rng = np.random.default_rng(3)
    a = FractionalAdaptiveLaw(3, q, 0.01, 5.0, memory=memory, radius=radius)
    b = FractionalAdaptiveLaw(3, q, 0.01, 5.0, memory=memory, radius=radius)
    for _ in range(300):
        s, z = rng.normal(), rng.uniform(size=3)
        got, want = b.advance(s, z), a.update(s, z)
        assert np.array_equal(got, want) and np.array_equal(b.theta, want)
    want[:] = 7.0  # update returned a copy: the law is unchanged
    assert not np.array_equal(a.theta, want)


def test_rls_theta_setter():
    rls = RLS(2)
    rls.theta = [1.0, 2.0]
    assert np.array_equal(rls.theta, [1.0, 2.0])
    with pytest.raises(ValueError, match="theta"):
        rls.theta = [1.0]
