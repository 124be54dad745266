"""What makes a comparison fair: window and effort metrics, the residual, the budget, knowledge."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fracsync import ConfigError
from fracsync.control.saturation import Saturated, check_u_max
from fracsync.experiments.closedloop import (
    build_closed_loop,
    resolve_config,
    run_closed_loop,
)
from fracsync.sim.metrics import (
    effort_metrics,
    estimate_from_parts,
    residual_metrics,
    unknown_along,
    window_error_metrics,
    window_mask,
)
from fracsync.systems import DuffingSlave, LiuSlave


def test_window_metrics_on_a_known_signal() -> None:
    t = np.arange(0, 1001) * 1e-3
    e = np.stack([np.sin(2 * np.pi * 5 * t), np.where(t > 0.5, 2.0, -3.0)], axis=1)
    m = window_error_metrics(t, e, window=(0.2, 1.0))
    # whole periods of the sine from 0.2 to 1.0 s (both ends included: 801 samples)
    assert m["win_rms_e1"] == pytest.approx(math.sqrt(0.5), rel=2e-3)
    assert m["win_max_e1"] == pytest.approx(1.0, abs=1e-6)
    n_neg = int(np.sum((t >= 0.2) & (t <= 0.5)))
    assert m["win_rms_e2"] == pytest.approx(math.sqrt((9 * n_neg + 4 * (801 - n_neg)) / 801))
    assert m["win_max_e2"] == 3.0
    assert int(window_mask(t, (0.2, 1.0)).sum()) == 801
    with pytest.raises(ValueError, match="t0 < t1"):
        window_mask(t, (0.5, 0.5))
    with pytest.raises(ValueError, match="holds no sample"):
        window_mask(t, (2.0, 3.0))


def test_effort_metrics_count_only_applied_samples() -> None:
    t = np.arange(11) * 0.1
    u = np.array([5.0, -1, 1, -1, 1, -1, 1, -1, 1, -1, 99.0])  # u[10] is never applied
    m = effort_metrics(t, u, window=(0.5, 1.0))
    assert m["peak_u1"] == 5.0 and m["tv_u1"] == pytest.approx(6.0 + 2 * 8)
    assert m["rms_u1"] == pytest.approx(math.sqrt((25 + 9) / 10))
    # window: samples 5..9 (t = 0.5..0.9), four alternations of 2
    assert m["win_peak_u1"] == 1.0 and m["win_tv_u1"] == 8.0 and m["win_rms_u1"] == 1.0
    two = effort_metrics(t, np.stack([u, 2 * u], axis=1))
    assert two["peak_u2"] == 10.0 and two["tv_u2"] == 2 * two["tv_u1"]


def test_unknown_along_reads_delays_as_the_solver_does() -> None:
    dt = 1e-3
    t = np.arange(0, 301) * dt
    x = np.stack([np.cos(3 * t) + 0.3, np.sin(2 * t) - 1.0], axis=1)
    for tau in (5 * dt, 5.5 * dt):
        plant = DuffingSlave(tau=tau, x0=(1.3, -1.0))
        got = unknown_along(plant, t, x)
        assert got is not None and got.shape == (301, 1)
        for n in (0, 3, 5, 6, 150, 300):
            s = t[n] - tau
            if s <= 0:
                xd = np.array(plant.x0)
            else:  # linear interpolation between the recorded samples
                k = math.floor(s / dt + 1e-9)
                w = s / dt - k
                xd = (1 - w) * x[k] + w * x[min(k + 1, 300)]
            expected = plant.f(t[n], x[n], xd[None, :]) + 0.7 * math.sin(t[n])
            assert got[n, 0] == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert unknown_along(object(), t, x) is None


def test_residual_and_estimates_from_parts() -> None:
    t = np.arange(0, 11) * 0.1
    r = np.ones((11, 2)) * [[1.0, -2.0]]
    m = residual_metrics(t, r, window=(0.5, 1.0))
    assert (m["win_rms_resid1"], m["win_max_resid2"]) == (1.0, 2.0)
    assert np.all(estimate_from_parts({"u_fhat": np.array([1.0, -2.0])}) == [-1.0, 2.0])
    assert estimate_from_parts({"f_hat": np.array([3.0])})[0] == 3.0
    assert estimate_from_parts({"F": np.array([4.0])})[0] == 4.0
    assert estimate_from_parts({"P": np.array([4.0])}) is None


def test_saturated_clips_logs_and_validates() -> None:
    calls: list[float] = []

    class Ctrl:
        def reset(self) -> None:
            calls.append(-1.0)

        def __call__(self, t, x, y, dqy):  # type: ignore[no-untyped-def]
            calls.append(t)
            return np.array([-870.0, 20.0, 1500.0]), {"k": 1}

    sat = Saturated(Ctrl(), [500.0, 10.0, math.inf])
    sat.reset()
    u, parts = sat(0.5, None, None, None)
    assert u.tolist() == [-500.0, 10.0, 1500.0]
    assert parts["u_unsat"].tolist() == [-870.0, 20.0, 1500.0] and parts["k"] == 1
    assert calls == [-1.0, 0.5]
    assert check_u_max(3) == 3.0 and check_u_max([1, 2]) == (1.0, 2.0)
    for bad in (0.0, -1.0, math.nan, True, "x", []):
        with pytest.raises(ValueError, match="u_max"):
            check_u_max(bad)
    with pytest.raises(ValueError, match="entries"):
        Saturated(Ctrl(), [1.0, 2.0])(0.0, None, None, None)


def _ex(name: str, t_final: float = 0.05, **over: object) -> dict:
    return resolve_config(
        {"experiment": name, "run": {"t_final": t_final, "memory": "exact"}, **over}
    )


def test_run_u_max_limits_every_controller() -> None:
    for controller in ({}, {"kind": "sliding_mode"}, {"kind": "ideal_estimator"}):
        cfg = _ex(
            "example1",
            run={"t_final": 0.05, "memory": "exact", "u_max": 300.0},
            controller=controller,
        )
        res = run_closed_loop(cfg)
        assert np.max(np.abs(res.u)) <= 300.0
        assert np.max(np.abs(res.parts["u_unsat"])) > 300.0  # e(0) = (1, -1) asks for ~870
        free = run_closed_loop(_ex("example1", controller=controller))
        assert "u_unsat" not in free.parts
    with pytest.raises(ConfigError, match=r"key 'run.u_max'.*> 0"):
        build_closed_loop(_ex("example1", run={"u_max": -5.0}))


def test_ideal_channel_bank_cancels_the_liu_slave_exactly() -> None:
    cfg = _ex("example2", controller={"kind": "ideal_estimator", "predictor": {"enabled": False}})
    loop = build_closed_loop(cfg)
    assert type(loop.controller).__name__ == "IdealChannelBank"
    res = run_closed_loop(cfg)
    truth = unknown_along(LiuSlave(), res.t, res.x)
    assert truth is not None
    resid = truth + res.parts["u_fhat"]  # f + d - F with F = f exactly: d
    d = np.array([LiuSlave().disturbance(tn) for tn in res.t])
    np.testing.assert_allclose(resid, d, rtol=0, atol=1e-10)
    # the feedback part is the per-channel -k e of eq. (6)
    np.testing.assert_allclose(res.parts["u_fb"], -300.0 * res.e, rtol=1e-12)


def test_hps_knows_what_the_config_says() -> None:
    exact = run_closed_loop(_ex("example2", controller={"kind": "hps"}))
    truth = unknown_along(LiuSlave(), exact.t, exact.x)
    assert truth is not None
    np.testing.assert_allclose(
        exact.parts["F"], truth - [LiuSlave().disturbance(t) for t in exact.t], rtol=0, atol=1e-9
    )
    none = run_closed_loop(_ex("example2", controller={"kind": "hps"}, baseline={"model": "none"}))
    assert np.all(none.parts["F"] == 0.0)
    wrong = run_closed_loop(
        _ex("example2", controller={"kind": "hps"}, baseline={"model_params": {"b": 30.0}})
    )
    # F_2 = b x1(t - tau) - x1 x3: the model's b is 30, the plant's 40 (the plant is unchanged)
    model = LiuSlave(b=30.0)
    xd = np.vstack([np.repeat(wrong.x[:1], 10, axis=0), wrong.x[:-10]])  # tau = 10 dt
    F2 = [model.unknown(t, x, d[None, :])[1] for t, x, d in zip(wrong.t, wrong.x, xd, strict=True)]
    np.testing.assert_allclose(wrong.parts["F"][:, 1], F2, rtol=1e-12, atol=1e-12)
    assert not np.allclose(wrong.x, exact.x)
    with pytest.raises(ConfigError, match=r"key 'baseline\.model'"):
        build_closed_loop(_ex("example2", controller={"kind": "hps"}, baseline={"model": "x"}))
    with pytest.raises(ConfigError, match=r"key 'baseline\.model_params'"):
        build_closed_loop(
            _ex(
                "example2",
                controller={"kind": "hps"},
                baseline={"model": "none", "model_params": {"b": 3.0}},
            )
        )
    with pytest.raises(ConfigError, match="only the model-based baseline"):
        build_closed_loop(
            _ex("example1", controller={"kind": "sliding_mode"}, baseline={"model": "none"})
        )


@pytest.mark.reliability(
    tried='controller.kind = "sliding_mode" on Example 2\'s three-channel plant',
    happens="ConfigError on controller.kind before any run: it synchronizes a chain",
)
def test_the_sliding_mode_on_a_plant_it_was_not_made_for_is_refused() -> None:
    # Lin & Lee's sliding mode synchronizes a chain of integrators; on Example 2's three
    # channels it used to run with one input for three and fail only when the result was
    # labelled.
    cfg = resolve_config({"experiment": "example2", "controller": {"kind": "sliding_mode"}})
    with pytest.raises(ConfigError, match="synchronizes a chain of integrators") as info:
        build_closed_loop(cfg)
    assert info.value.key == "controller.kind"


def test_the_sliding_mode_takes_its_surface_from_the_feedback_gain_on_any_chain() -> None:
    from fracsync.experiments.closedloop import build_controller
    from fracsync.systems import ChainMaster, ChainSlave

    def g(t, y, yd):
        return -y[0]

    master = ChainMaster(g, n=3, order=0.95)
    slave = ChainSlave(g, n=3, order=0.95)
    section = {"kind": "sliding_mode", "dt": 0.002, "feedback": {"K": [1000.0, 300.0, 30.0]}}
    section["feedback"]["order"] = 0.95
    ctrl = build_controller(section, master, slave)
    assert ctrl.params.k == (1000.0, 300.0, 30.0)
    assert (ctrl.params.order, ctrl.params.dt) == (0.95, 0.002)
    # [baseline.params] wins over the controller's section
    ctrl = build_controller(
        section, master, slave, baseline={"params": {"k": [800.0, 240.0, 24.0]}}
    )
    assert ctrl.params.k == (800.0, 240.0, 24.0)
    # one gain per state, named where it came from
    section["feedback"]["K"] = [900.0, 30.0]
    with pytest.raises(ConfigError, match="one gain per state of the 3-state chain") as info:
        build_controller(section, master, slave)
    assert info.value.key == "controller.feedback.K"


@pytest.mark.reliability(
    tried='controller.kind = "hps" on a chain plant, or on a model without unknown/known',
    happens="ConfigError before any run naming what HPS needs (controller.kind, baseline.model)",
)
def test_hps_says_what_it_needs_before_any_run() -> None:
    from dataclasses import dataclass
    from typing import ClassVar

    from fracsync.experiments.closedloop import build_controller
    from fracsync.systems import ChainMaster, ChainSlave, WangMaster

    def g(t, y, yd):
        return -y[0]

    chain = ChainSlave(g, n=3, order=0.95)
    with pytest.raises(ConfigError, match="one input per state") as info:
        build_controller({"kind": "hps"}, ChainMaster(g, n=3, order=0.95), chain)
    assert info.value.key == "controller.kind"

    @dataclass(frozen=True)
    class RhsOnly:  # a user's channels plant written with rhs alone
        order: float = 0.92
        dim: ClassVar[int] = 3
        n_inputs: ClassVar[int] = 3
        structure: ClassVar[str] = "channels"
        delays: ClassVar[tuple[float, ...]] = ()
        x0: ClassVar[tuple[float, ...]] = (0.0, 0.0, 0.0)

        def rhs(self, t, x, xd, u=None):
            return -x

    with pytest.raises(ConfigError, match=r"unknown\(t, x, x_delayed\) and known") as info:
        build_controller({"kind": "hps"}, WangMaster(), RhsOnly())
    assert info.value.key == "baseline.model"
    assert "RhsOnly, which has rhs only" in str(info.value)
    with pytest.raises(ConfigError, match="one gain per state: 3") as info:
        build_controller(
            {"kind": "hps"},
            WangMaster(),
            RhsOnly(),
            baseline={"params": {"gains": [1.0, 2.0], "alpha": [1.0, 1.0]}},
        )
    assert info.value.key == "baseline.params.gains"
