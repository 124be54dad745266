"""The synchronizing controller (6): parts, adaptive law (40), ablations, closed loops."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fracsync.control import (
    ChannelBank,
    ControllerConfig,
    PredictiveController,
    PsiInputs,
    SynchronizingController,
    channel_bank,
    check_compatible,
    companion_matrix,
    lyapunov_P,
)
from fracsync.control.config import (
    CompensatorConfig,
    EstimatorConfig,
    FeedbackConfig,
    NetworkSpec,
    PredictorConfig,
    PrintedPredictorConfig,
)
from fracsync.systems import ChainMaster, get_system

from ._models import LinearModel, SimpleRLS


class StateModel(LinearModel):
    """``zeta(x) = [x_1, x_2, 1]``."""

    def __init__(self, theta) -> None:
        super().__init__(3, theta)
        self.n_inputs = 2

    def regressor(self, x):
        return np.array([x[0], x[1], 1.0])


class ConstantModel(LinearModel):
    """``zeta(x) = (0.25, 0.75)`` whatever ``x``."""

    def __init__(self) -> None:
        super().__init__(2)
        self.n_inputs = 2

    def regressor(self, x):
        return np.array([0.25, 0.75])


def test_law_6_parts_add_up() -> None:
    cfg = ControllerConfig(
        estimator=EstimatorConfig(gamma=0.0),
        predictor=PredictorConfig(
            printed=PrintedPredictorConfig(Np=4, Nc=2, R=1e-2), kind="printed"
        ),
        compensator=CompensatorConfig(kind="sign"),
    )
    theta_f = np.array([1.5, -0.5, 2.0])
    psi_theta = np.array([0.9, 0.0, 0.01, 0.02])
    ctrl = SynchronizingController(
        cfg,
        f_network=StateModel(theta_f),
        psi_network=LinearModel(4, psi_theta),
        psi_learner=SimpleRLS(4),
    )
    ref_nmpc = PredictiveController(
        LinearModel(4, psi_theta), SimpleRLS(4), Np=4, Nc=2, R=1e-2, max_up=10.0
    )
    K = np.array([900.0, 30.0])
    P = lyapunov_P(companion_matrix(K))
    rng = np.random.default_rng(11)
    for k in range(8):
        x, y = rng.normal(size=2), rng.normal(size=2)
        dqy = rng.normal(size=2)
        out = ctrl.step(0.001 * k, x, y, dqy)
        e = x - y
        f_hat = theta_f @ [x[0], x[1], 1.0]
        uc = -11.0 * np.sign(e @ P[:, 1])
        up = ref_nmpc.step(e[0], uc)
        assert out.u_fhat == pytest.approx(-f_hat, rel=1e-14)
        assert out.u_fb == pytest.approx(-K @ e, rel=1e-14)
        assert out.u_c == uc
        assert out.u_p == pytest.approx(up, rel=1e-12, abs=1e-15)
        assert out.dqy_n == dqy[-1]
        assert out.u == pytest.approx(-f_hat - K @ e + dqy[-1] + uc + up, rel=1e-13)
    u, parts = ctrl(0.0, x, y, dqy)
    assert set(parts) == {"u_fhat", "u_fb", "u_c", "u_p"}
    assert u == pytest.approx(sum(parts.values()) + dqy[-1], rel=1e-13)


@pytest.mark.parametrize("q", [0.98, 1.0])
def test_adaptive_law_40_direction_and_order(q) -> None:
    # constant e and zeta: theta(t_n) = gamma s zeta t_n^q / Gamma(q + 1) (ZOH-exact)
    gamma, dt, n = 7.0, 1e-3, 50
    cfg = ControllerConfig(
        feedback=FeedbackConfig(order=0.98),
        estimator=EstimatorConfig(adaptive_order=q, gamma=gamma),
        dt=dt,
        predictor=PredictorConfig(enabled=False),
    )
    ctrl = SynchronizingController(cfg, f_network=ConstantModel())
    x, y = np.array([0.3, 0.2]), np.array([0.1, -0.1])
    for _ in range(n):
        ctrl.step(0.0, x, y, 0.0)
    P = lyapunov_P(companion_matrix(cfg.feedback.K))
    s = (x - y) @ P[:, 1]
    expect = gamma * s * np.array([0.25, 0.75]) * (n * dt) ** q / math.gamma(q + 1)
    np.testing.assert_allclose(ctrl.theta, expect, rtol=1e-10)
    # positive s makes f_hat grow: the estimate chases an f larger than itself (eq. 39)
    assert s > 0 and np.all(ctrl.theta > 0)
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.theta, [0.0, 0.0])


def test_ablations_and_network_kinds() -> None:
    from fracsync.fuzzy import RNT1FNN, RNT2FNN

    x, y = np.array([1.0, -1.0]), np.zeros(2)
    base = ControllerConfig(
        predictor=PredictorConfig(printed=PrintedPredictorConfig(Np=3), kind="printed"),
        compensator=CompensatorConfig(kind="sign"),
    )
    c = SynchronizingController(base)
    assert isinstance(c.f_network, RNT2FNN) and c.f_network.n_rules == 9
    assert isinstance(c.nmpc.model, RNT2FNN) and c.nmpc.model.n_rules == 16
    t1 = SynchronizingController(
        base.replace(
            estimator={"network": {"kind": "type1", "fuzzifier": "singleton"}},
            predictor={"printed": {"network": {"kind": "type1", "fuzzifier": "singleton"}}},
        )
    )
    assert isinstance(t1.f_network, RNT1FNN) and isinstance(t1.nmpc.model, RNT1FNN)
    off = SynchronizingController(
        base.replace(
            estimator={"enabled": False},
            compensator={"enabled": False},
            predictor={"enabled": False},
        )
    )
    out = off.step(0.0, x, y, 2.0)
    assert (out.u_fhat, out.u_c, out.u_p) == (0.0, 0.0, 0.0)
    assert out.u == pytest.approx(-900.0 + 30.0 + 2.0)
    assert off.theta is None and off.nmpc is None
    sm = SynchronizingController(
        base.replace(compensator={"kind": "tanh", "width": 0.01}, predictor={"enabled": False})
    )
    s = sm.P[:, 1] @ (x - y)
    assert sm.step(0.0, x, y, 0.0).u_c == pytest.approx(-11 * math.tanh(s / 0.01))
    big = SynchronizingController(
        base.replace(compensator={"gain": 50.0}, predictor={"enabled": False})
    )
    assert abs(big.step(0.0, x, y, 0.0).u_c) == 50.0


def test_compensator_width_rule() -> None:
    """uc_width = None: w = 2 (P b)_n G dt^q / Gamma(1 + q), from the design's own P (eq. 37)."""
    from fracsync.control import companion_matrix, input_vector, lyapunov_P

    ex1 = ControllerConfig(
        feedback=FeedbackConfig(K=(900.0, 30.0), H=((1000.0, 0.0), (0.0, 1.0)), order=0.98)
    )
    assert ex1.compensator.width is None
    assert ex1.compensator_width == pytest.approx(8.962e-4, rel=1e-4)
    tut = ControllerConfig(feedback=FeedbackConfig(K=(300.0,), H=1.0, order=0.95))
    # n = 1: P = H / (2 k), so (P b)_n = 1 / 600 and w = 2 G dt^q / (600 Gamma(1 + q))
    assert tut.compensator_width == pytest.approx(
        2.0 * 11.0 * 1e-3**0.95 / (600.0 * math.gamma(1.95)), rel=1e-12
    )
    assert tut.compensator_width == pytest.approx(5.286e-5, rel=1e-3)
    # other gains, step, order and compensator gain move w as the formula says
    cfg = ControllerConfig(
        feedback=FeedbackConfig(K=(400.0, 40.0), H=2.0, order=0.9),
        dt=5e-4,
        predictor=PredictorConfig(max_up=4.0),
        compensator=CompensatorConfig(max_eps=2.0),
    )
    pb = lyapunov_P(companion_matrix(cfg.feedback.K), cfg.feedback.H) @ input_vector(2)
    want = 2.0 * pb[-1] * 6.0 * 5e-4**0.9 / math.gamma(1.9)
    assert cfg.compensator_width == pytest.approx(want, rel=1e-12)
    from fracsync.control import boundary_layer

    assert boundary_layer(pb[-1], 6.0, 0.9, 5e-4) == pytest.approx(want, rel=1e-12)
    assert boundary_layer(pb[-1], 6.0, 0.9, 5e-4, loop_gain=1.0) == pytest.approx(want / 2)
    assert cfg.replace(compensator={"width": 0.25}).compensator_width == 0.25
    # the controller uses it: one sample's u_c is -G tanh(s / w)
    x, y = np.array([1e-4, -2e-4]), np.zeros(2)
    c = SynchronizingController(
        ex1.replace(compensator={"kind": "tanh"}, predictor={"enabled": False})
    )
    s = c.P[:, 1] @ (x - y)
    w = ex1.compensator_width
    assert c.step(0.0, x, y, 0.0).u_c == pytest.approx(-11.0 * math.tanh(s / w))
    with pytest.raises(ValueError, match="width must be a positive finite number"):
        ControllerConfig(compensator=CompensatorConfig(width=0.0))


def test_closed_loop_duffing_short() -> None:
    from fracsync.sim import simulate

    m, s = get_system("duffing_master"), get_system("duffing_slave")
    cfg = ControllerConfig(
        estimator=EstimatorConfig(gamma=3e4),
        predictor=PredictorConfig(printed=PrintedPredictorConfig(Np=5, step_response_every=2)),
        compensator=CompensatorConfig(kind="sign"),
    )
    check_compatible(m, s, cfg)
    ctrl = SynchronizingController(cfg)
    r = simulate(s, ctrl, t_final=1.0, dt=1e-3, master=m)
    e = r.x - r.y
    assert np.all(np.isfinite(e))
    assert np.max(np.abs(e[-300:, 0])) < 0.5 * abs(e[0, 0])  # |e1(0)| = 1
    assert np.max(np.abs(r.parts["u_p"])) <= 10.0
    assert set(np.unique(np.abs(r.parts["u_c"]))) <= {0.0, 11.0}
    # u = parts + D^q y_2 of the master (tau = dt: the delayed state is the previous sample)
    y_del = np.vstack([r.y[:1], r.y[:-1]])
    dqy = [m.g(t, y, yd[None]) for t, y, yd in zip(r.t, r.y, y_del, strict=True)]
    parts = r.parts["u_fhat"] + r.parts["u_fb"] + r.parts["u_c"] + r.parts["u_p"]
    np.testing.assert_allclose(r.u[:, 0], parts + dqy, rtol=1e-12, atol=1e-9)


def test_per_channel_example2() -> None:
    from fracsync.sim import simulate

    m, s = get_system("example2_master"), get_system("liu_slave")
    cfg = ControllerConfig(
        feedback=FeedbackConfig(K=(500.0,), order=0.92),
        estimator=EstimatorConfig(gamma=100.0),
        predictor=PredictorConfig(printed=PrintedPredictorConfig(Np=3), max_up=2.0),
    )
    bank = channel_bank(m, s, cfg)
    assert isinstance(bank, ChannelBank) and len(bank.controllers) == 3
    assert [c.config.channel for c in bank.controllers] == [0, 1, 2]
    r = simulate(s, bank, t_final=0.3, dt=1e-3, master=m)
    e = r.x - r.y
    assert r.u.shape == (301, 3) and r.parts["u_p"].shape == (301, 3)
    assert np.all(np.abs(e[-1]) < 0.2 * np.abs(e[0]))


def test_bad_inputs() -> None:
    with pytest.raises(ValueError, match="K violates Matignon's condition"):
        SynchronizingController(ControllerConfig(feedback=FeedbackConfig(K=(904.0, -4.0))))
    with pytest.raises(ValueError, match="A must be Hurwitz"):  # Matignon-stable, not Hurwitz
        SynchronizingController(
            ControllerConfig(
                feedback=FeedbackConfig(K=(900.25, -1.0)), predictor=PredictorConfig(enabled=False)
            )
        )
    with pytest.raises(ValueError, match="H must be positive definite"):
        SynchronizingController(
            ControllerConfig(feedback=FeedbackConfig(H=((1.0, 0.0), (0.0, -1.0))))
        )
    with pytest.raises(ValueError, match="Np must be an integer >= 1"):
        ControllerConfig(predictor=PredictorConfig(printed=PrintedPredictorConfig(Np=0)))
    with pytest.raises(ValueError, match="Nc must satisfy"):
        ControllerConfig(predictor=PredictorConfig(printed=PrintedPredictorConfig(Np=3, Nc=4)))
    with pytest.raises(ValueError, match="max_up"):
        ControllerConfig(predictor=PredictorConfig(max_up=0.0))
    with pytest.raises(ValueError, match="gamma"):
        ControllerConfig(estimator=EstimatorConfig(gamma=-1.0))
    with pytest.raises(ValueError, match="Q must be positive definite"):
        SynchronizingController(
            ControllerConfig(
                predictor=PredictorConfig(
                    printed=PrintedPredictorConfig(Np=2, Q=((1.0, 0.0), (0.0, 0.0)))
                )
            )
        )
    with pytest.raises(ValueError, match="R must be"):
        SynchronizingController(
            ControllerConfig(predictor=PredictorConfig(printed=PrintedPredictorConfig(R=-1.0)))
        )
    with pytest.raises(ValueError, match="state_dim is required"):
        ControllerConfig(feedback=FeedbackConfig(K=(1.0,)), channel=0)
    with pytest.raises(ValueError, match=r"feedback\.K must have length 1"):
        ControllerConfig(channel=0, state_dim=3)
    with pytest.raises(ValueError, match="channel must be < state_dim"):
        ControllerConfig(feedback=FeedbackConfig(K=(1.0,)), channel=3, state_dim=3)
    with pytest.raises(ValueError, match=r"state_dim \(3\) must equal len\(feedback\.K\)"):
        ControllerConfig(state_dim=3)
    with pytest.raises(ValueError, match="kind must be one of 'type2', 'type1'"):
        NetworkSpec(kind="type3")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"estimator\.network\.kind must be one of"):
        ControllerConfig.from_dict({"estimator": {"network": {"kind": "type3"}}})
    with pytest.raises(ValueError, match="Kp is not a field of ControllerConfig"):
        ControllerConfig().replace(Kp=1)
    with pytest.raises(ValueError, match="e_lags"):
        ControllerConfig(predictor=PredictorConfig(printed=PrintedPredictorConfig(e_lags=(0,))))
    with pytest.raises(ValueError, match="f_network has 3 inputs"):
        model = StateModel(np.zeros(3))
        model.n_inputs = 3
        SynchronizingController(
            ControllerConfig(predictor=PredictorConfig(enabled=False)), f_network=model
        )
    with pytest.raises(ValueError, match="model has 4 inputs"):
        SynchronizingController(
            ControllerConfig(
                predictor=PredictorConfig(
                    printed=PrintedPredictorConfig(e_lags=(1,)), kind="printed"
                )
            ),
            psi_network=LinearModel(4),
            psi_learner=SimpleRLS(4),
        )
    ctrl = SynchronizingController(
        ControllerConfig(
            predictor=PredictorConfig(enabled=False), estimator=EstimatorConfig(enabled=False)
        )
    )
    with pytest.raises(ValueError, match="x and y must have shape"):
        ctrl.step(0.0, np.zeros(3), np.zeros(3), 0.0)
    with pytest.raises(ValueError, match="dqy must be"):
        ctrl.step(0.0, np.zeros(2), np.zeros(2), np.zeros(3))


def test_compatibility_checks() -> None:
    dm, ds = get_system("duffing_master"), get_system("duffing_slave")
    m2, s2 = get_system("example2_master"), get_system("liu_slave")
    cfg = ControllerConfig()
    check_compatible(dm, ds, cfg)
    with pytest.raises(ValueError, match="master has 3 states but slave has 2"):
        check_compatible(m2, ds, cfg)
    with pytest.raises(ValueError, match="structure"):
        chain3 = ChainMaster(lambda t, y, yd: 0.0, n=3, order=0.92, delays=(0.01,))
        check_compatible(chain3, s2, cfg)
    with pytest.raises(ValueError, match=r"feedback\.K has 3 gains but the slave has 2"):
        check_compatible(dm, ds, ControllerConfig(feedback=FeedbackConfig(K=(6.0, 11.0, 6.0))))
    with pytest.raises(ValueError, match=r"feedback\.order \(0\.98\) must equal the orders"):
        check_compatible(dm, get_system("duffing_slave", order=0.9), cfg)
    with pytest.raises(ValueError, match="channel is needed for a per-channel slave"):
        check_compatible(
            m2, s2, ControllerConfig(feedback=FeedbackConfig(K=(1.0, 2.0, 3.0), order=0.92))
        )
    with pytest.raises(ValueError, match="K must have length 1"):
        channel_bank(m2, s2, ControllerConfig(feedback=FeedbackConfig(order=0.92)))
    with pytest.raises(ValueError, match=r"state_dim \(2\) must equal the slave's dimension"):
        check_compatible(
            m2,
            s2,
            ControllerConfig(feedback=FeedbackConfig(K=(1.0,), order=0.92), channel=0, state_dim=2),
        )
    assert PsiInputs().n_inputs == 4


def test_config_from_mapping_is_hashable() -> None:
    cfg = ControllerConfig.from_dict(
        {
            "feedback": {"K": [900, 30], "H": [[2.0, 0.0], [0.0, 1.0]]},
            "predictor": {"printed": {"Q": [1.0, 2.0, 3.0], "Np": 3, "e_lags": [1, 2]}},
        }
    )
    assert cfg.feedback.K == (900.0, 30.0) and cfg.feedback.H == ((2.0, 0.0), (0.0, 1.0))
    assert cfg.predictor.printed.Q == ((1.0, 0.0, 0.0), (0.0, 2.0, 0.0), (0.0, 0.0, 3.0))
    assert cfg.predictor.printed.e_lags == (1, 2)
    assert hash(cfg) == hash(
        ControllerConfig.from_dict(
            {
                "feedback": {"K": (900.0, 30.0), "H": ((2.0, 0.0), (0.0, 1.0))},
                "predictor": {"printed": {"Q": [[1, 0, 0], [0, 2, 0], [0, 0, 3]], "Np": 3}},
            }
        )
    )
    c = SynchronizingController(cfg)
    np.testing.assert_allclose(c.A.T @ c.P + c.P @ c.A, -np.diag([2.0, 1.0]), atol=1e-10)
    with pytest.raises(ValueError, match=r"Kp is not a field of ControllerConfig"):
        ControllerConfig.from_dict({"Kp": 1})
    with pytest.raises(ValueError, match=r"estimator\.gama is not a field of EstimatorConfig"):
        ControllerConfig.from_dict({"estimator": {"gama": 1.0}})
