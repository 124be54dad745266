"""The NMPC's fast rollouts on a stateless psi agree with the general path (issue 5).

The general path (``regressor`` per horizon step, ``snapshot``/``restore``) is forced by hiding
the network behind :class:`Opaque`; the reference of the closed-loop test also uses the
stepper-based adaptive law and the textbook RLS, so that it is the code before issue 5.

Why bitwise: the step response divides prediction differences by ``du >= du_min = 1e-3`` and
the increments solve with ``R = 1e-3``, so one ulp in a prediction moves ``u_p`` by about 1e-10
(:func:`test_general_path_amplifies_one_ulp`); agreement to 1e-12 therefore needs the same
arithmetic, which the fast path keeps.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import fracsync.fuzzy
from _examples import network_example
from fracsync import FractionalStepper
from fracsync.control import ControllerConfig, PredictiveController, SynchronizingController
from fracsync.control.config import NetworkSpec, PredictorConfig, PrintedPredictorConfig
from fracsync.control.parts import build_psi_network
from fracsync.control.predictor.printed import PsiInputs
from fracsync.experiments.closedloop import build_controller, build_system
from fracsync.fuzzy import RNT2FNN
from fracsync.fuzzy.rollout import HeldInputRollout, is_stateless
from fracsync.sim import simulate


@pytest.fixture(autouse=True)
def _numpy_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """These tests pin the numpy path's bitwise guarantees: keep the compiled kernels off."""
    monkeypatch.setenv("FRACSYNC_JIT", "0")


class Opaque:
    """A network behind the bare :class:`RegressorModel` protocol: the general path."""

    def __init__(self, net: Any) -> None:
        self.net = net
        self.n_inputs = net.n_inputs
        self.calls = 0

    @property
    def theta(self) -> np.ndarray:
        return self.net.theta

    @theta.setter
    def theta(self, value: Any) -> None:
        self.net.theta = value

    def regressor(self, x: Any) -> np.ndarray:
        self.calls += 1
        return self.net.regressor(x)

    def snapshot(self) -> Any:
        return self.net.snapshot()

    def restore(self, snap: Any) -> None:
        self.net.restore(snap)

    def reset(self) -> None:
        self.net.reset()


class CountingRNT2FNN(RNT2FNN):
    calls = 0

    def regressor(self, x: Any) -> np.ndarray:
        self.calls += 1
        return super().regressor(x)


class TextbookRLS:
    """RLS as written before issue 5 (np.outer, P += P.T)."""

    def __init__(self, n: int, p0: float, theta0: Any) -> None:
        self.n, self.p0 = n, p0
        self.theta = np.array(theta0, dtype=float)
        self.reset()

    def reset(self) -> None:
        self.P = self.p0 * np.eye(self.n)

    def update(self, ph: Any, y: float) -> float:
        e = y - float(self.theta @ ph)
        Pphi = self.P @ ph
        k = Pphi / (1.0 + float(ph @ Pphi))
        self.theta = self.theta + k * e
        self.P -= np.outer(k, Pphi)
        self.P += self.P.T
        self.P *= 0.5
        return e


class StepperLaw:
    """The adaptive law before issue 5: the ABM stepper with rhs = u."""

    def __init__(self, n_params, order, dt, gamma, theta0=None, radius=None, memory="exact"):
        assert radius is None
        self.gamma = gamma
        self.st = FractionalStepper(
            lambda t, y, yd, u: u, order, theta0, dt=dt, memory=memory, keep_every=0
        )

    def update(self, s: float, zeta: Any) -> np.ndarray:
        return self.st.step((self.gamma * float(s)) * np.asarray(zeta))


def _pair(config: ControllerConfig, **kw: Any) -> tuple[PredictiveController, PredictiveController]:
    inputs = PsiInputs(
        config.predictor.printed.e_lags,
        config.predictor.printed.input_uc,
        config.predictor.printed.input_up,
    )
    opts = dict(
        Np=config.predictor.printed.Np,
        Nc=config.predictor.printed.Nc,
        Q=config.predictor.printed.Q,
        R=config.predictor.printed.R,
        max_up=config.predictor.max_up,
        du_min=config.predictor.printed.du_min,
        inputs=inputs,
        p0=config.predictor.printed.p0,
        step_tol=config.predictor.printed.step_tol,
        **kw,
    )
    fast = PredictiveController(build_psi_network(config), **opts)
    general = PredictiveController(Opaque(build_psi_network(config)), **opts)
    return fast, general


def _example1(t_final: float) -> tuple[Any, Any, Any, dict[str, Any]]:
    cfg = network_example("example1")
    cfg["controller"]["predictor"]["kind"] = "printed"  # these tests pin the printed NMPC's paths
    master = build_system(cfg["master"], key="master")
    plant = build_system(cfg["plant"], key="plant")
    ctrl = build_controller(cfg["controller"], master, plant)
    return master, plant, ctrl, cfg


def test_example1_psi_takes_the_fast_path_with_one_model_call_per_sample() -> None:
    _, _, ctrl, _ = _example1(0.1)
    cfg = ctrl.config
    assert is_stateless(ctrl.nmpc.model)
    psi = build_psi_network(cfg)
    nmpc = PredictiveController(psi, Np=10)
    calls = []
    evaluate = psi.regressor
    psi.regressor = lambda x: calls.append(1) or evaluate(x)  # type: ignore[method-assign]
    opaque = Opaque(build_psi_network(cfg))
    general = PredictiveController(opaque, Np=10)
    for k in range(20):
        nmpc.step(0.1 * np.sin(k), 11.0)
        general.step(0.1 * np.sin(k), 11.0)
    assert len(calls) == 20  # only the data step: the rollouts need no regressor calls
    assert opaque.calls == 20 * (2 * 10 + 1)
    assert np.array_equal(nmpc.theta, general.theta)


def test_a_subclass_with_its_own_evaluation_takes_the_general_path() -> None:
    ref = build_psi_network(ControllerConfig())
    sx_lo, sx_up = ref.input_sigma
    psi = CountingRNT2FNN(ref.centers, ref.sigma, input_sigma=(sx_lo[:, 0], sx_up[:, 0]))
    assert not is_stateless(psi)
    nmpc = PredictiveController(psi, Np=10)
    for k in range(5):
        nmpc.step(0.1 * np.sin(k), 11.0)
    assert psi.calls == 5 * 21


def test_real_example1_loop_u_p_sequence_agrees_with_the_general_path() -> None:
    master, plant, ctrl, _ = _example1(0.4)
    fast = ctrl.nmpc
    _, general = _pair(ctrl.config)
    rows: list[tuple[float, float, float, float]] = []
    step = fast.step

    def both(e: float, u_c: float = 0.0) -> float:
        a, b = step(e, u_c), general.step(e, u_c)
        rows.append((a, b, float(np.max(np.abs(fast.last.E_free - general.last.E_free))), e))
        return a

    fast.step = both  # type: ignore[method-assign]
    reset = ctrl.reset

    def reset_both() -> None:
        reset()
        general.reset()

    ctrl.reset = reset_both  # type: ignore[method-assign]
    res = simulate(plant, ctrl, master=master, t_final=0.4, dt=1e-3)
    a, b, dE, _ = np.array(rows).T
    assert len(a) == 401
    assert np.max(np.abs(a - b)) <= 1e-12
    assert np.all(dE == 0.0)  # the same arithmetic: the predictions agree to the bit
    assert np.ptp(a) > 10.0  # u_p really moves (both saturation bounds are reached)
    assert np.array_equal(res.parts["u_p"], a)


@pytest.mark.parametrize(
    "changes",
    [
        {},
        {"network": {"kind": "type1"}},
        {"network": {"kind": "type1"}, "step_tol": 0.0},
        {"Nc": 3, "Q": 2.0},
        {"step_response_every": 3},
        {"input_up": False},
        {"input_uc": False},
        {"e_lags": (1, 2, 3)},
        {"e_lags": (2,)},
        {"e_lags": (), "input_uc": True},
        {"network": {"fuzzifier": "singleton"}},
    ],
    ids=lambda c: ",".join(f"{k}={v}" for k, v in c.items()) or "example1",
)
def test_fast_and_general_give_the_same_u_p(changes: dict[str, Any]) -> None:
    # changes of the printed predictor (predictor.printed)
    cfg = ControllerConfig().replace(predictor={"printed": changes})
    fast, general = _pair(cfg, step_response_every=cfg.predictor.printed.step_response_every)
    assert fast._rollout is not None and general._rollout is None
    t = np.arange(300) * 1e-3
    es = 0.3 * np.exp(-3 * t) * np.cos(40 * t) + 0.01 * np.sin(400 * t)
    ucs = np.where(np.sin(170 * t + 0.3) > 0, 11.0, -11.0)
    a = np.array([fast.step(e, u) for e, u in zip(es, ucs, strict=True)])
    b = np.array([general.step(e, u) for e, u in zip(es, ucs, strict=True)])
    assert np.max(np.abs(a - b)) <= 1e-12
    assert np.array_equal(fast.last.E_free, general.last.E_free)
    assert np.array_equal(fast.last.g, general.last.g)
    if cfg.predictor.printed.network.kind == "type1" and cfg.predictor.printed.step_tol > 0.0:
        # symmetric u_p MFs and theta(0) = 0: the step response is round-off, filtered to 0
        # (tests/control/test_startup.py)
        assert np.all(a == 0.0)
    elif cfg.predictor.printed.input_up:
        assert np.ptp(a) > 1.0  # not a trivially constant sequence
    else:
        assert np.all(a == 0.0)  # without u_p in psi the step response is zero


def test_paper_normalisation_and_fuzzification_rollouts_match_the_network() -> None:
    rng = np.random.default_rng(2)
    net = RNT2FNN(
        rng.normal(size=(4, 3)),
        (0.4, 1.5),
        input_sigma=(0.3, 0.6),
        fuzzification="paper",
        normalization="paper",
    )
    roll = HeldInputRollout(net, (3, 1), 2, 6)
    for _ in range(20):
        theta = rng.normal(size=81)
        hist, held = rng.normal(size=3), rng.normal(size=(2, 2))
        Y = roll.run(hist, held, theta)
        for r in range(2):
            vals = list(hist)
            for j in range(6):
                x = [vals[3 + j - 3], vals[3 + j - 1], *held[r]]
                vals.append(float(net.regressor(np.array(x)).dot(theta)))
                assert Y[r, j] == vals[-1]


def test_no_rule_fires_gives_zero_like_the_network() -> None:
    net = RNT2FNN([[-1.0, 1.0], [-1.0, 1.0]], (0.01, 0.02), recurrence="none")
    roll = HeldInputRollout(net, (1,), 1, 3)
    Y = roll.run(np.array([0.0]), np.array([[1e6]]), np.ones(4))  # the held input is far away
    assert np.array_equal(Y[0], [0.0, 0.0, 0.0])
    assert float(net.regressor([0.0, 1e6]).dot(np.ones(4))) == 0.0


def test_recurrent_psi_keeps_the_general_path() -> None:
    recurrent = PrintedPredictorConfig(network=NetworkSpec(recurrent_weight=0.3))
    cfg = ControllerConfig(predictor=PredictorConfig(printed=recurrent))
    psi = build_psi_network(cfg)
    assert not is_stateless(psi)
    ctrl = PredictiveController(psi, Np=10)
    assert ctrl._rollout is None
    with pytest.raises(ValueError, match="without recurrent state"):
        HeldInputRollout(psi, (1, 2), 2, 10)


def test_general_path_amplifies_one_ulp() -> None:
    # Why the fast path must be bitwise: one ulp in the measured error moves the general
    # path's own u_p by far more than 1e-12.
    cfg = ControllerConfig()
    a = PredictiveController(Opaque(build_psi_network(cfg)), Np=10)
    b = PredictiveController(Opaque(build_psi_network(cfg)), Np=10)
    es = 0.3 * np.cos(40 * np.arange(30) * 1e-3)
    ua = [a.step(e, 11.0) for e in es]
    ub = [b.step(e, 11.0) for e in np.nextafter(es, np.inf)]
    assert np.max(np.abs(np.subtract(ua, ub))) > 1e-10


def test_example1_mse_unchanged_against_the_general_paths(monkeypatch: Any) -> None:
    t_final = 1.0
    master, plant, ctrl, _ = _example1(t_final)
    new = simulate(plant, ctrl, master=master, t_final=t_final, dt=1e-3)
    cfg = ctrl.config
    # The reference: general NMPC rollouts, textbook RLS, stepper-based adaptive law.
    monkeypatch.setattr(fracsync.fuzzy, "FractionalAdaptiveLaw", StepperLaw)
    psi = Opaque(build_psi_network(cfg))
    ref_ctrl = SynchronizingController(
        cfg, psi_network=psi, psi_learner=TextbookRLS(16, cfg.predictor.printed.p0, np.zeros(16))
    )
    assert ref_ctrl.nmpc is not None and ref_ctrl.nmpc._rollout is None
    assert isinstance(ref_ctrl._law, StepperLaw)
    ref = simulate(plant, ref_ctrl, master=master, t_final=t_final, dt=1e-3)
    assert psi.calls == (2 * cfg.predictor.printed.Np + 1) * 1001
    m_new, m_ref = new.metrics(settle_time=0.0), ref.metrics(settle_time=0.0)
    for key in ("mse_e1", "mse_e2"):
        assert abs(m_new[key] - m_ref[key]) <= 1e-9 * abs(m_ref[key]), key
    assert np.max(np.abs(new.parts["u_p"] - ref.parts["u_p"])) <= 1e-6


def test_a_large_psi_keeps_the_general_path() -> None:
    # 13 inputs x 2 MFs = 8192 rules: the fast path's gather plans would not be small.
    inputs = PsiInputs(tuple(range(1, 12)), True, True)
    psi = RNT2FNN(np.tile([-1.0, 1.0], (13, 1)), (0.5, 1.0), recurrence="none")
    assert is_stateless(psi) and psi.n_rules == 8192
    nmpc = PredictiveController(psi, Np=3, inputs=inputs)
    assert nmpc._rollout is None
    small = PredictiveController(build_psi_network(ControllerConfig()), Np=3)
    assert small._rollout is not None
    assert np.isfinite(nmpc.step(0.1, 11.0))
