"""The compiled kernels against the numpy path on the real Example 1 loop (the ``fast`` extra).

The inputs are recorded from a numpy run of the Example 1 closed loop (300 samples); each
kernel then sees the same inputs as its numpy counterpart. The kernels' sums run left to
right (numpy's are BLAS's) and their ``exp`` is the C library's, so the numbers agree to
round-off (here about 1e-15 relative), checked to 1e-12. Quantities that are differences of
predictions divided by the probing step ``du`` (the step response ``g``) are checked against
that error bound, ``1e-12 max|E| / |du|``.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import pytest

pytest.importorskip("numba")

from _examples import network_example
from fracsync._jit import jit_available
from fracsync.control import PredictiveController
from fracsync.control.parts import build_f_network, build_psi_network
from fracsync.control.predictor.printed import dynamic_matrix, predictive_increments
from fracsync.experiments.closedloop import (
    build_controller,
    build_system,
)
from fracsync.fuzzy import RLS, RNT1FNN, RNT2FNN
from fracsync.fuzzy.rollout import HeldInputRollout
from fracsync.sim import simulate

pytestmark = pytest.mark.skipif(not jit_available(), reason="FRACSYNC_NO_JIT is set")

RTOL = 1e-12


def _rel(a: Any, b: Any) -> float:
    """Largest difference relative to the reference's largest magnitude (0 if both are 0)."""
    a, b = np.asarray(a), np.asarray(b)
    d = float(np.max(np.abs(a - b)))
    return 0.0 if d == 0.0 else d / float(np.max(np.abs(b)))


@pytest.fixture(scope="module")
def recorded() -> dict[str, Any]:
    """Inputs and outputs of every part, from 300 samples of the numpy Example 1 loop."""
    cfg = network_example("example1")
    cfg["controller"]["predictor"]["kind"] = "printed"  # the printed NMPC's kernels
    master = build_system(cfg["master"], key="master")
    plant = build_system(cfg["plant"], key="plant")
    old = os.environ.get("FRACSYNC_JIT")
    os.environ["FRACSYNC_JIT"] = "0"  # the reference is the numpy path
    try:
        ctrl = build_controller(cfg["controller"], master, plant)
    finally:
        if old is None:
            del os.environ["FRACSYNC_JIT"]
        else:
            os.environ["FRACSYNC_JIT"] = old
    nmpc = ctrl.nmpc
    assert nmpc is not None and nmpc._rollout is not None
    assert not (nmpc.use_jit or nmpc.model.use_jit or ctrl.f_network.use_jit)
    rec: dict[str, Any] = {"fhat": [], "psi": [], "rls": [], "roll": [], "nmpc": []}
    f_reg, psi_reg, rls_up = ctrl.f_network.regressor, nmpc.model.regressor, nmpc.learner.update
    roll_run, step = nmpc._rollout.run, nmpc.step

    def f_wrap(x: Any) -> Any:
        rec["fhat"].append(np.array(x))
        return f_reg(x)

    def psi_wrap(x: Any) -> Any:
        rec["psi"].append(np.array(x))
        return psi_reg(x)

    def rls_wrap(phi: Any, t: float) -> float:
        rec["rls"].append((np.array(phi), float(t)))
        return rls_up(phi, t)

    def roll_wrap(h: Any, held: Any, th: Any) -> Any:
        Y = roll_run(h, held, th)
        rec["roll"].append((h.copy(), held.copy(), th.copy(), Y.copy()))
        return Y

    def step_wrap(e: float, u_c: float = 0.0) -> float:
        state = (nmpc._buf.copy(), nmpc._next_du, nmpc._n, nmpc._u_p)
        u = step(e, u_c)
        rec["nmpc"].append((*state, e, u_c, nmpc._theta.copy(), nmpc.last))
        return u

    ctrl.f_network.regressor = f_wrap
    nmpc.model.regressor = psi_wrap
    nmpc.learner.update = rls_wrap
    nmpc._rollout.run = roll_wrap
    nmpc.step = step_wrap
    simulate(plant, ctrl, master=master, t_final=0.299, dt=1e-3)
    rec["config"] = ctrl.config
    return rec


@pytest.mark.parametrize(("name", "build"), [("fhat", build_f_network), ("psi", build_psi_network)])
def test_regressor_and_recurrent_state(recorded: dict[str, Any], name: str, build: Any) -> None:
    xs = recorded[name]
    assert len(xs) == 300
    ref, jit = build(recorded["config"]), build(recorded["config"])
    jit.use_jit = True
    for x in xs:
        z_ref, z_jit = ref.regressor(x), jit.regressor(x)
        assert _rel(z_jit, z_ref) <= RTOL
        assert _rel(jit._z, ref._z) <= RTOL  # the convex recurrence's state lambda mu
    if name == "fhat":  # the recurrent one: its state moved
        assert ref.recurrence == "convex" and np.any(ref._z != 0.0)


@pytest.mark.parametrize(
    "net",
    [
        RNT2FNN(
            np.tile([-1.0, 0.0, 1.0], (3, 1)),
            (0.4, 0.9),
            recurrence="paper",
            recurrent_weight=0.5,
            normalization="paper",
        ),
        RNT2FNN(
            np.tile([-1.0, 1.0], (2, 1)),
            (0.4, 0.9),
            input_sigma=(0.1, 0.3),
            recurrent_weight=(np.full((2, 2), 0.2), np.full((2, 2), 0.8)),
            fuzzification="paper",
        ),
        RNT1FNN(np.tile([-1.0, 1.0], (1, 1)), 0.5, recurrence="none"),
    ],
    ids=["paper-recurrence", "crossing-weights", "type1-one-input"],
)
def test_other_network_forms(net: Any) -> None:
    rng = np.random.default_rng(0)
    X = rng.uniform(-2.0, 2.0, size=(200, net.n_inputs))
    X[50] = 40.0  # far from every centre
    ref = net.regressor(X)  # the vectorised sequence path (numpy) is the reference
    net.reset()
    net.use_jit = True
    got = np.array([net.regressor(x) for x in X])
    if net.recurrence == "none":  # no rule fires: zeta = 0 on both paths
        assert np.all(got[50] == 0.0) and np.all(ref[50] == 0.0)
    assert _rel(got, ref) <= RTOL
    assert np.array_equal(net.peek(X[0]), net.peek(X[0]))  # peek moves no state
    with pytest.raises(ValueError, match="finite"):
        net.regressor(np.full(net.n_inputs, np.nan))
    z = net.snapshot()
    net.restore(z)
    assert np.array_equal(net.regressor(X[1]), (net.restore(z), net.regressor(X[1]))[1])


def test_rls_theta_and_covariance(recorded: dict[str, Any]) -> None:
    samples = recorded["rls"]
    assert len(samples) >= 290
    for rho, max_trace in ((1.0, None), (0.97, 50.0)):
        ref = RLS(16, p0=100.0, forgetting=rho, max_trace=max_trace)
        jit = RLS(16, p0=100.0, forgetting=rho, max_trace=max_trace, use_jit=True)
        for phi, t in samples:
            e_ref, e_jit = ref.update(phi, t), jit.update(phi, t)
            # e = t - theta^T phi: relative to the terms it is the difference of
            assert abs(e_jit - e_ref) <= RTOL * (abs(t) + abs(e_ref - t))
            assert _rel(jit.theta, ref.theta) <= RTOL
            assert _rel(jit.P, ref.P) <= RTOL
        assert np.array_equal(jit.P, jit.P.T)
    with pytest.raises(ValueError, match="finite"):
        jit.update(samples[0][0], np.nan)


def test_rollout_predictions(recorded: dict[str, Any]) -> None:
    psi = build_psi_network(recorded["config"])
    jit = HeldInputRollout(psi, (1, 2), 2, 10, use_jit=True)
    n_moving = 0
    for h, held, th, Y in recorded["roll"]:
        assert _rel(jit.run(h, held, th), Y) <= RTOL
        n_moving += int(np.ptp(Y) > 0.0)
    assert n_moving > 200


def test_nmpc_step_from_the_same_state(recorded: dict[str, Any]) -> None:
    cfg = recorded["config"]
    jit = PredictiveController(
        build_psi_network(cfg),
        Np=cfg.predictor.printed.Np,
        Q=cfg.predictor.printed.Q,
        R=cfg.predictor.printed.R,
        max_up=cfg.predictor.max_up,
        du_min=cfg.predictor.printed.du_min,
        p0=cfg.predictor.printed.p0,
        learn=False,
        use_jit=True,
    )
    assert jit._rollout is not None and jit._rollout.use_jit
    worst = 0.0
    for buf, du, n, u_p, e, u_c, theta, last in recorded["nmpc"]:
        # the state the numpy controller had, with theta after its RLS update
        jit._buf[:] = buf
        jit._next_du, jit._n, jit._u_p, jit._chol = du, n, u_p, None
        jit._theta = theta.copy()
        jit.model.theta = theta
        jit.step(e, u_c)
        got = jit.last
        assert got is not None
        assert _rel(got.E_free, last.E_free) <= RTOL
        E = max(float(np.max(np.abs(last.E_free))), 1e-300)
        assert float(np.max(np.abs(got.g - last.g))) <= RTOL * E / abs(du) + 1e-300
        # the compiled solve against LAPACK's on the same g and E_free
        ref = predictive_increments(
            dynamic_matrix(got.g, cfg.predictor.printed.Nc),
            got.E_free,
            cfg.predictor.printed.Q,
            cfg.predictor.printed.R,
        )
        worst = max(worst, _rel(got.dU, ref))
        assert np.isclose(
            got.u_p, np.clip(u_p + got.dU[0], -cfg.predictor.max_up, cfg.predictor.max_up)
        )
    assert worst <= RTOL


def test_rollout_paper_forms_lags_and_batches() -> None:
    rng = np.random.default_rng(2)
    net = RNT2FNN(
        rng.normal(size=(4, 3)),
        (0.4, 1.5),
        input_sigma=(0.3, 0.6),
        fuzzification="paper",
        normalization="paper",
        recurrence="none",
    )
    ref = HeldInputRollout(net, (3, 1), 2, 6, max_batch=3, use_jit=False)
    jit = HeldInputRollout(net, (3, 1), 2, 6, max_batch=3, use_jit=True)
    for b in (1, 2, 3, 3):
        theta = rng.normal(size=81)
        hist, held = rng.normal(size=3), rng.normal(size=(b, 2))
        Y = ref.run(hist, held, theta).copy()
        assert _rel(jit.run(hist, held, theta), Y) <= RTOL
    with pytest.raises(FloatingPointError, match="NaN"):  # NaN predictions: a NaN total at step 2
        jit.run(hist, held, np.full(81, np.nan))


def test_held_input_integrator_fast_memory() -> None:
    from fracsync.fde.integrator import HeldInputIntegrator

    rng = np.random.default_rng(3)
    U = rng.normal(size=(700, 9))  # 700 steps: past many folds of the memory (W = 32)
    ref = HeldInputIntegrator(0.98, np.ones(9), dt=1e-3, memory="fast", use_jit=False)
    jit = HeldInputIntegrator(0.98, np.ones(9), dt=1e-3, memory="fast", use_jit=True)
    assert jit._view is not None and ref._view is None
    for u in U:
        assert _rel(jit.step_scaled(u, 3e3), ref.step_scaled(u, 3e3)) <= RTOL
    with pytest.raises(ValueError, match="finite"):
        jit.step_scaled(np.full(9, np.inf), 1.0)
    assert jit.n == ref.n == 700  # a refused step does not advance
    assert _rel(jit.step_scaled(U[0], 1.0), ref.step_scaled(U[0], 1.0)) <= RTOL
    mixed = HeldInputIntegrator([0.9, 0.98], np.zeros(2), dt=1e-3, memory="fast", use_jit=True)
    assert mixed._view is None  # two orders: the numpy path
    import copy  # a copy reads its own memory's state through its own view

    twin = copy.deepcopy(jit)
    assert np.shares_memory(twin._view.flat, twin._fast.kernel_view().state)
    for u in U[:100]:
        assert np.array_equal(twin.step_scaled(u, 1.0), jit.step_scaled(u, 1.0))


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copied_printed_nmpc_continues_as_the_original(how: str) -> None:
    # Its compiled state (W, the Cholesky factor, g, dU, E_free) lives in one block, read
    # through views; a copy must read its own block, not a stale array of its own.
    import copy
    import pickle

    cfg = network_example("example1")
    cfg["controller"]["predictor"]["kind"] = "printed"
    # samples that reuse the factor read it from the copied block
    cfg["controller"]["predictor"]["printed"]["step_response_every"] = 3
    master = build_system(cfg["master"], key="master")
    plant = build_system(cfg["plant"], key="plant")
    nm = build_controller(cfg["controller"], master, plant).nmpc
    assert isinstance(nm, PredictiveController) and nm.step_response_every == 3
    assert nm._kb is not None
    t = np.arange(120) * 1e-2
    errors = 0.5 * np.sin(7 * t) * np.exp(-t)
    for e in errors[:60]:
        nm.step(float(e), 0.1)
    twin = pickle.loads(pickle.dumps(nm)) if how == "pickle" else copy.deepcopy(nm)
    a, b = [], []
    for e in errors[60:]:
        a.append((nm.step(float(e), 0.1), nm.last))
        b.append((twin.step(float(e), 0.1), twin.last))
    assert any(u != 0.0 for u, _ in a)
    for (ua, la), (ub, lb) in zip(a, b, strict=True):
        assert ua == ub
        assert np.array_equal(la.E_free, lb.E_free) and np.array_equal(la.dU, lb.dU)
        assert np.array_equal(la.g, lb.g)
