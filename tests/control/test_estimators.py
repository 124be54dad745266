"""The estimator kinds: the time-delay estimate, the composite law, their configuration."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fracsync.cli import main
from fracsync.control import (
    ChannelBank,
    ConfigFieldError,
    ControllerConfig,
    SynchronizingController,
    TimeDelayEstimator,
)
from fracsync.control.config import FeedbackConfig, PredictorConfig
from fracsync.control.ideal import TrueUnknown
from fracsync.control.saturation import Saturated
from fracsync.experiments.closedloop import (
    ConfigError,
    build_controller,
    build_system,
    example_config,
)
from fracsync.experiments.config import load_toml, resolve_config
from fracsync.fde.integrator import HeldInputIntegrator
from fracsync.sim import simulate
from fracsync.systems import DuffingMaster, DuffingSlave

H = ((1000.0, 0.0), (0.0, 1.0))


def _pair() -> tuple[DuffingMaster, DuffingSlave]:
    return (
        DuffingMaster(tau=1e-3, order=0.98, x0=(0.0, 0.0)),
        DuffingSlave(tau=1e-3, order=0.98, x0=(1.0, -1.0)),
    )


def _cfg(**estimator: Any) -> ControllerConfig:
    return ControllerConfig(
        feedback=FeedbackConfig(H=H), predictor=PredictorConfig(enabled=False)
    ).replace(estimator=estimator)


def _f_plus_d(slave: DuffingSlave, res: Any) -> np.ndarray:
    """The slave's exact ``f + d`` at every measured sample."""
    tu = TrueUnknown(slave, 1e-3)
    return np.array(
        [
            tu(t, x)[0] + float(np.asarray(slave.disturbance(t)).reshape(-1)[0])
            for t, x in zip(res.t, res.x, strict=True)
        ]
    )


# -- the time-delay estimate -------------------------------------------------------------------


@pytest.mark.parametrize("memory", ["exact", "fast"])
def test_the_tde_recovers_f_plus_d_of_the_duffing_slave_one_sample_late(memory: str) -> None:
    master, slave = _pair()
    ctrl = SynchronizingController(_cfg(kind="tde", memory=memory))
    res = simulate(slave, ctrl, master=master, t_final=1.0, dt=1e-3, memory=memory)
    F = _f_plus_d(slave, res)
    est = -res.parts["u_fhat"]  # f_hat = TDE_k, the held-equivalent f + d of [t_{k-1}, t_k)
    n = len(est)
    assert est[0] == 0.0  # nothing seen yet
    mid = 0.5 * (F[1 : n - 1] + F[2:n])  # f + d over the interval, by the trapezoid
    # measured: max 4.7e-3 with either memory, for |f + d| up to 900 (RMS 168)
    assert np.max(np.abs(est[2:n] - mid)) < 0.02
    assert np.sqrt(np.mean(F**2)) > 100.0  # there is something to estimate


def test_the_tde_of_a_held_input_plant_is_exact_and_subtracts_the_applied_input() -> None:
    plant = HeldInputIntegrator(0.7, [0.3], dt=0.01, memory="exact")
    tde = TimeDelayEstimator(0.7, 0.01, input_gain=2.0, memory="exact")
    x, unknown = 0.3, []
    for k in range(40):
        assert tde.ready is (k >= 2)
        est = tde.update(x)
        if k >= 2:
            assert est == pytest.approx(unknown[k - 1], abs=1e-9)
        f = np.sin(0.3 * k)
        u = -0.5 + 0.01 * k
        tde.applied(u)
        unknown.append(f)
        x = float(plant.step([f + 2.0 * u])[0])


def test_the_low_pass_lags_a_step_by_its_time_constant() -> None:
    plant = HeldInputIntegrator(1.0, [0.0], dt=1e-3)
    tde = TimeDelayEstimator(1.0, 1e-3, time_constant=0.05)
    x = 0.0
    out = []
    for k in range(400):
        out.append(tde.update(x))
        tde.applied(0.0)
        x = float(plant.step([0.0 if k < 100 else 1.0])[0])
    # the step of interval 100 is seen at sample 101; m samples later the filter (a = 1/51)
    # is at 1 - (1 - a)^(m + 1), about 1 - 1/e after one time constant (50 samples)
    assert out[101 + 50] == pytest.approx(1.0 - (50 / 51) ** 51, rel=1e-12)
    assert out[101 + 50] == pytest.approx(1.0 - np.exp(-1.0), abs=0.02)


def test_the_tde_refuses_bad_settings_and_states() -> None:
    with pytest.raises(ValueError, match="input_gain"):
        TimeDelayEstimator(0.9, 1e-3, input_gain=0.0)
    with pytest.raises(ValueError, match="time_constant"):
        TimeDelayEstimator(0.9, 1e-3, time_constant=-1.0)
    with pytest.raises(ValueError, match="x_c must be finite"):
        TimeDelayEstimator(0.9, 1e-3).update(float("nan"))


# -- the applied input -------------------------------------------------------------------------


@pytest.mark.reliability(
    tried="the time-delay estimate under an actuator limit (run.u_max clips u)",
    happens="the estimate subtracts the clipped input the plant got, not the one asked for",
)
def test_an_actuator_limit_tells_the_tde_what_the_plant_got() -> None:
    master, slave = _pair()
    F = None
    errs = {}
    for told in (True, False):
        ctrl = SynchronizingController(_cfg(kind="tde"))
        inner: Any = ctrl if told else ctrl.__call__  # a bound method has no applied()
        res = simulate(slave, Saturated(inner, 300.0), master=master, t_final=0.3, dt=1e-3)
        F = _f_plus_d(slave, res)
        n = len(F)
        mid = 0.5 * (F[1 : n - 1] + F[2:n])
        errs[told] = float(np.max(np.abs(-res.parts["u_fhat"][2:n] - mid)))
        assert np.mean(np.abs(res.parts["u_unsat"]) > 300.0) > 0.01  # the limit acts
    assert errs[True] < 0.05  # told the clipped input: the estimate holds
    assert errs[False] > 10.0  # not told: the estimate is off by the clipped part


def test_saturated_calls_applied_with_the_clipped_input_per_channel() -> None:
    seen: list[Any] = []

    class Ctrl:
        def __call__(self, t: float, x: Any, y: Any, dqy: Any) -> tuple[Any, dict[str, Any]]:
            return np.array([5.0, -0.5]), {}

        def applied(self, u: Any) -> None:
            seen.append(np.array(u))

    u, _ = Saturated(Ctrl(), 1.0)(0.0, [0.0], [0.0], [0.0])
    np.testing.assert_array_equal(seen[0], [1.0, -0.5])
    np.testing.assert_array_equal(u, [1.0, -0.5])


def test_a_channel_bank_passes_each_channel_its_applied_input() -> None:
    calls: list[float] = []

    class C:
        config = ControllerConfig()

        def applied(self, u: float) -> None:
            calls.append(u)

    ChannelBank([C(), C()]).applied(np.array([1.5, -2.0]))  # type: ignore[list-item]
    assert calls == [1.5, -2.0]


def test_a_nominal_input_gain_divides_the_law() -> None:
    res = {}
    for b0 in (1.0, 2.0):
        cfg = _cfg(kind="tde", tde={"input_gain": b0})
        ctrl = SynchronizingController(cfg)
        out = ctrl.step(0.0, [1.0, -1.0], [0.0, 0.0], 0.0)
        res[b0] = out
        total = out.u_fhat + out.u_fb + out.dqy_n + out.u_c + out.u_p
        assert out.u == pytest.approx(total / b0, rel=1e-15)
    assert res[2.0].u == pytest.approx(res[1.0].u / 2.0, rel=1e-15)


# -- the composite law -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "extra",
    [{}, {"adaptive_order": 1.0}, {"theta_radius": 50.0}],
    ids=["fractional", "integer-order", "projected"],
)
def test_the_composite_law_with_gamma_p_zero_is_eq_40_bit_for_bit(extra: dict) -> None:
    master, slave = _pair()
    runs = {}
    for kind in ("network", "composite"):
        cfg = _cfg(kind=kind, gamma=1e6, memory="exact", composite={"gamma_p": 0.0}, **extra)
        runs[kind] = simulate(
            slave, SynchronizingController(cfg), master=master, t_final=0.3, dt=1e-3
        )
    np.testing.assert_array_equal(runs["network"].u, runs["composite"].u)
    assert np.max(np.abs(runs["network"].parts["u_fhat"])) > 1.0  # the law did learn


def test_the_composite_law_learns_f_where_eq_40_does_not() -> None:
    master, slave = _pair()
    resid = {}
    for kind in ("network", "composite"):
        cfg = _cfg(kind=kind, gamma=1e6, memory="fast").replace(
            estimator={"network": {"recurrent_weight": 0.95}}
        )
        res = simulate(slave, SynchronizingController(cfg), master=master, t_final=3.0, dt=1e-3)
        F = _f_plus_d(slave, res)
        late = res.t >= 2.0
        resid[kind] = float(np.sqrt(np.mean((F + res.parts["u_fhat"])[late] ** 2)))
    # measured: 23 (eq. 40) against a few (composite, gamma_p = 3000 normalised)
    assert resid["composite"] < 0.3 * resid["network"]


def test_the_normalised_gain_is_stable_for_any_gamma_p() -> None:
    # unnormalised, gamma_p = 1e12 diverges within a few samples (the exit-3 test below);
    # normalised, the one-sample correction is at most the whole error, whatever gamma_p
    master, slave = _pair()
    cfg = _cfg(kind="composite", gamma=1e6, memory="fast", composite={"gamma_p": 1e12})
    res = simulate(slave, SynchronizingController(cfg), master=master, t_final=1.0, dt=1e-3)
    F = _f_plus_d(slave, res)
    late = res.t >= 0.5
    assert np.all(np.isfinite(res.u))
    # measured: 4.0 (law 40 alone keeps a steady RMS of about 18 to 23 on Example 1)
    assert float(np.sqrt(np.mean((F + res.parts["u_fhat"])[late] ** 2))) < 10.0


# -- configuration -------------------------------------------------------------------------------


@pytest.mark.reliability(
    tried="an unknown estimator.kind, a negative gamma_p, an unknown key in estimator.composite",
    happens="ConfigFieldError / ConfigError naming controller.estimator.<key>, before any run",
)
@pytest.mark.parametrize(
    ("estimator", "path"),
    [
        ({"kind": "kalman"}, "estimator.kind"),
        ({"composite": {"gamma_p": -1.0}}, "estimator.composite.gamma_p"),
        ({"composite": {"normalized": 1}}, "estimator.composite.normalized"),
        ({"composite": {"beta": 1}}, "estimator.composite.beta"),
        ({"tde": {"input_gain": 0.0}}, "estimator.tde.input_gain"),
        ({"tde": {"time_constant": float("nan")}}, "estimator.tde.time_constant"),
    ],
)
def test_bad_estimator_settings_name_their_key(estimator: dict, path: str) -> None:
    with pytest.raises(ConfigFieldError) as info:
        ControllerConfig.from_dict({"estimator": estimator})
    assert info.value.path == path
    cfg = example_config("example1")
    master = build_system(cfg["master"], key="master")
    plant = build_system(cfg["plant"], key="plant")
    section = dict(cfg["controller"], estimator={**cfg["controller"]["estimator"], **estimator})
    with pytest.raises(ConfigError) as err:
        build_controller(section, master, plant)
    assert f"controller.{path}" in str(err.value)


def test_a_file_sets_the_estimator_kind_and_its_tables(tmp_path: Path) -> None:
    path = tmp_path / "comp.toml"
    path.write_text(
        'experiment = "example1"\n[controller.estimator]\nkind = "composite"\n'
        "[controller.estimator.composite]\ngamma_p = 100\nnormalized = false\n"
        "[controller.estimator.tde]\ntime_constant = 0.01\n"
    )
    cfg = resolve_config(load_toml(path), source=str(path))
    est = cfg["controller"]["estimator"]
    assert est["kind"] == "composite" and est["composite"]["gamma_p"] == 100.0
    bad = tmp_path / "bad.toml"
    bad.write_text('experiment = "example1"\n[controller.estimator.composite]\ngain = 1.0\n')
    with pytest.raises(ConfigError, match=r"controller\.estimator\.composite\.gain"):
        resolve_config(load_toml(bad), source=str(bad))


@pytest.mark.reliability(
    tried="fracsync run of a diverging composite law (unnormalised gamma_p = 1e12)",
    happens="exit 3, config.toml and partial.npz saved, as any diverging run",
)
def test_a_diverging_composite_law_exits_3_with_its_partial_result(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "div.toml"
    cfg.write_text(
        'experiment = "example1"\n[run]\nt_final = 0.2\nsettle_time = 0.1\n'
        '[controller.estimator]\nkind = "composite"\n'
        "[controller.estimator.composite]\ngamma_p = 1e12\nnormalized = false\n"
    )
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--no-figures"]) == 3
    assert "partial result saved in" in capsys.readouterr().err
    assert {"config.toml", "partial.npz"} <= {p.name for p in out.iterdir()}


def test_a_comparison_says_what_each_estimator_kind_knows() -> None:
    from fracsync.experiments.compare import describe_knowledge

    def knows(**estimator: Any) -> str:
        return describe_knowledge({"controller": {"estimator": estimator}})

    assert knows().endswith("f learned online (fuzzy network)")
    assert "the applied u and the nominal input gain 1.0" in knows(kind="composite")
    assert "time-delay estimation" in knows(kind="tde", tde={"input_gain": 2.0})
    assert "input gain 2.0" in knows(kind="tde", tde={"input_gain": 2.0})
    assert knows(kind="tde", enabled=False).endswith("f not estimated")


def test_the_oracle_reference_tells_its_tde_the_whole_input() -> None:
    from fracsync.control import OracleResidual

    _, slave = _pair()
    cfg = ControllerConfig(feedback=FeedbackConfig(H=H)).replace(estimator={"kind": "composite"})
    oracle = OracleResidual(cfg, slave)
    tde = oracle.inner._tde
    assert tde is not None
    u, parts = oracle(0.0, [1.0, -1.0], [0.0, 0.0], [0.0, 0.0])
    assert parts["u_p"] != 0.0 and tde._u == u  # the oracle's u_p included
    Saturated(oracle, 50.0)(0.001, [1.0, -1.0], [0.0, 0.0], [0.0, 0.0])
    assert tde._u == 50.0 or tde._u == -50.0  # and the clipped input, through Saturated


def test_the_extrapolated_estimate_is_one_sample_ahead() -> None:
    # D^q x = f(t) + u with f linear in t, q = 1: the interval's estimate lags by one sample,
    # the extrapolated one is the next interval's value exactly
    plant = HeldInputIntegrator(1.0, [0.0], dt=0.1)
    plain = TimeDelayEstimator(1.0, 0.1)
    ahead = TimeDelayEstimator(1.0, 0.1, extrapolate=True)
    x = 0.0
    for k in range(6):
        p, a = plain.update(x), ahead.update(x)
        if k >= 2:
            assert p == pytest.approx(2.0 * (k - 1), abs=1e-9)  # f over [t_{k-1}, t_k)
            assert a == pytest.approx(2.0 * k, abs=1e-9)  # f over [t_k, t_{k+1})
            assert ahead.estimate == pytest.approx(p, abs=1e-12)
        plain.applied(0.0)
        ahead.applied(0.0)
        x = float(plant.step([2.0 * k])[0])
    with pytest.raises(ConfigFieldError, match=r"estimator\.tde\.extrapolate"):
        ControllerConfig.from_dict({"estimator": {"tde": {"extrapolate": 1}}})
