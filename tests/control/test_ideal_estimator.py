"""The ideal-estimator reference: eq. (6) with the slave's exact f (issue 5's yardstick)."""

from __future__ import annotations

import numpy as np
import pytest

from _examples import network_example
from fracsync.control import ControllerConfig, IdealEstimator
from fracsync.control.config import EstimatorConfig, FeedbackConfig, NetworkSpec, PredictorConfig
from fracsync.experiments.closedloop import (
    ConfigError,
    build_controller,
    build_system,
    example_config,
    run_closed_loop,
)
from fracsync.experiments.registry import merge_config
from fracsync.sim import simulate
from fracsync.systems import DuffingMaster, DuffingSlave


def _pair() -> tuple[DuffingMaster, DuffingSlave]:
    return (
        DuffingMaster(tau=1e-3, order=0.98, x0=(0.0, 0.0)),
        DuffingSlave(tau=1e-3, order=0.98, x0=(1.0, -1.0)),
    )


def test_it_cancels_the_exact_f_of_the_measured_states() -> None:
    master, slave = _pair()
    cfg = ControllerConfig(
        feedback=FeedbackConfig(H=((1000.0, 0.0), (0.0, 1.0))),
        predictor=PredictorConfig(enabled=False),
    )
    res = simulate(slave, IdealEstimator(cfg, slave), master=master, t_final=0.2, dt=1e-3)
    x = res.x
    # f(t_n, x_n, x_{n-1}) with the constant history x0 before t = 0, recomputed here
    prev = np.vstack([x[:1], x[:-1]])
    f = np.array([slave.f(t, xn, xd[None, :]) for t, xn, xd in zip(res.t, x, prev, strict=True)])
    np.testing.assert_allclose(res.parts["u_fhat"][: len(f)], -f, rtol=1e-14, atol=1e-12)
    assert np.max(np.abs(f)) > 1.0  # it does cancel something


def test_with_f_cancelled_the_error_after_the_transient_is_far_below_the_learned_loops() -> None:
    over = {"run": {"t_final": 1.0, "settle_time": 0.5}}
    base = merge_config(network_example("example1"), over)  # the network learns f
    ideal = run_closed_loop(merge_config(base, {"controller": {"kind": "ideal_estimator"}}))
    learned = run_closed_loop(base)
    m_ideal, m_learned = ideal.metrics(settle_time=0.5), learned.metrics(settle_time=0.5)
    assert m_ideal["max_e1"] * 5.0 < m_learned["max_e1"]


def test_config_kind_builds_it_and_unknown_kinds_name_it() -> None:
    cfg = example_config("example1")
    master = build_system(cfg["master"], key="master")
    plant = build_system(cfg["plant"], key="plant")
    section = dict(cfg["controller"], kind="ideal_estimator")
    ctrl = build_controller(section, master, plant)
    assert isinstance(ctrl, IdealEstimator) and ctrl.config.estimator.enabled is False
    with pytest.raises(ConfigError, match="ideal_estimator"):
        build_controller(dict(cfg["controller"], kind="oracle"), master, plant)


def test_bad_plants_and_configs_are_refused() -> None:
    _, slave = _pair()
    with pytest.raises(ValueError, match="chain-form"):
        IdealEstimator(
            ControllerConfig(feedback=FeedbackConfig(K=(300.0,)), channel=0, state_dim=3), slave
        )
    with pytest.raises(ValueError, match="unknown"):
        IdealEstimator(ControllerConfig(), object())


def test_oracle_u_p_is_minus_the_clipped_true_residual() -> None:
    from fracsync.control import OracleResidual

    master, slave = _pair()
    cfg = ControllerConfig(
        feedback=FeedbackConfig(H=((1000.0, 0.0), (0.0, 1.0))),
        estimator=EstimatorConfig(gamma=1e6, network=NetworkSpec(recurrent_weight=0.95)),
    )
    res = simulate(slave, OracleResidual(cfg, slave), master=master, t_final=0.3, dt=1e-3)
    x = res.x
    prev = np.vstack([x[:1], x[:-1]])
    f = np.array([slave.f(t, xn, xd[None, :]) for t, xn, xd in zip(res.t, x, prev, strict=True)])
    d = np.array([slave.disturbance(t)[0] for t in res.t])
    r = f + d + res.parts["u_fhat"].reshape(-1)  # u_fhat = -f_hat: the learnt estimate stays
    assert np.max(np.abs(res.parts["u_fhat"])) > 1.0
    np.testing.assert_allclose(
        res.parts["u_p"].reshape(-1), -np.clip(r, -10.0, 10.0), rtol=1e-13, atol=1e-12
    )
    assert np.any(np.abs(r) < 10.0) and np.any(np.abs(r) > 10.0)  # both branches of the clip
    # the rest of the law is the controller's own
    u = res.parts["u_fhat"] + res.parts["u_fb"] + res.parts["u_c"] + res.parts["u_p"]
    assert np.all(np.isfinite(u))


def test_oracle_kind_in_a_config() -> None:
    base = example_config("example1")
    cfg = merge_config(base, {"run": {"t_final": 0.05}, "controller": {"kind": "oracle_up"}})
    res = run_closed_loop(cfg)
    assert np.any(res.parts["u_p"] != 0.0)
