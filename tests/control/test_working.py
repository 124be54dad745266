"""The working predictive term (issue 12): identification, the skill gate, anti-windup, rules.

The plants here are known linear error dynamics of eq. (7) at order ``q = 1`` and a scalar
error, ``e(t+1) = e(t) + dt (d(t) + u(t))`` with ``u = u_rest + u_p``, so the exact one-sample
effect of ``u`` on ``e`` is ``c = dt`` and every number below has a closed form.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from fracsync._jit import jit_available
from fracsync.control import (
    CompensatorModel,
    ControllerConfig,
    SynchronizingController,
    WorkingPredictiveController,
    _kernels,
)
from fracsync.control.config import (
    CompensatorConfig,
    EstimatorConfig,
    FeedbackConfig,
    PredictorConfig,
    WorkingPredictorConfig,
)
from fracsync.control.parts import build_working_psi
from fracsync.control.predictor.working import (
    bryson_weights,
    horizon,
    nominal_step_response,
    nominal_time_constant,
)

DT = 1e-3
K1 = 50.0  # the feedback gain of the test loop: T = 1 / K1 = 20 ms, Np = 20


def _predictor(use_jit: bool = False, **kw: Any) -> WorkingPredictiveController:
    cfg = ControllerConfig(
        feedback=FeedbackConfig(K=(K1,), order=1.0), dt=DT, channel=0, state_dim=1
    )
    args: dict[str, Any] = {
        "K": (K1,),
        "order": 1.0,
        "dt": DT,
        "max_up": 10.0,
        "compensator": CompensatorModel.of("tanh", 5.0, 0.01, (1.0 / (2 * K1),), 1.0, DT),
        "use_jit": use_jit,
    }
    args.update(kw)
    return WorkingPredictiveController(build_working_psi(cfg), **args)


def _loop(
    pred: WorkingPredictiveController | None,
    d: Any,
    n: int,
    *,
    seed: int = 0,
    excite: float = 2.0,
    e0: float = 0.05,
) -> dict[str, np.ndarray]:
    """Close the loop ``e(t+1) = e(t) + dt (d(t) + u(t))`` with ``u = -K1 e + u_c + w + u_p``.

    ``u_c = -5 tanh(e / (2 K1) / 0.01)`` (the compensator the predictor models) and ``w`` a
    seeded excitation (white, ``excite`` units), standing for the parts of eq. (6) that move
    for reasons of their own (the adaptation of ``f_hat``).
    """
    rng = np.random.default_rng(seed)
    e = e0
    out = {k: np.zeros(n) for k in ("e", "u_p", "skill", "active")}
    for t in range(n):
        u_c = -5.0 * math.tanh(e / (2 * K1) / 0.01)
        u_rest = -K1 * e + u_c + excite * rng.normal()
        u_p = pred.step([e], u_c, u_rest) if pred is not None else 0.0
        out["e"][t], out["u_p"][t] = e, u_p
        if pred is not None:
            out["skill"][t], out["active"][t] = pred.skill, pred.last.active
        e = e + DT * (d(t) + u_rest + u_p)
    return out


def test_rules_have_their_closed_forms() -> None:
    assert nominal_time_constant((900.0, 30.0)) == pytest.approx(1.0 / 15.0)
    assert horizon((900.0, 30.0), 1e-3) == 67  # Example 1
    assert horizon((300.0,), 1e-3) == 3  # Example 2 and the tutorial
    assert horizon((1000.0,), 1e-3, 0.089) == 89  # Example 3's stated time constant
    # q = 1, n = 1: e(t+1) = (1 - K dt) e(t) + dt, so g_k = (1 - (1 - K dt)^(k+1)) / K
    g = nominal_step_response((K1,), 1.0, DT, 20)
    k = np.arange(20)
    np.testing.assert_allclose(g, (1.0 - (1.0 - K1 * DT) ** (k + 1)) / K1, rtol=1e-12)
    S, R = bryson_weights(g, 2.0)
    assert S == pytest.approx(2.0 * np.mean(g**2)) and R == pytest.approx(20**2 * S)
    with pytest.raises(ValueError, match="effort"):
        bryson_weights(g, 0.0)


def test_rls_identifies_the_input_gain_of_a_known_error_model() -> None:
    # open loop in u_p (the gate cannot open before skill_window samples; make it long):
    # only the excitation and the feedback move u, and psi must find c = dt from them
    pred = _predictor(skill_window=10**6)
    _loop(pred, lambda t: 20.0 * math.sin(2 * math.pi * 0.5 * t * DT), 3000)
    assert pred.input_gain(0.0) == pytest.approx(DT, rel=0.02)
    # and the coefficient of Delta e(t) is that of the increment form, 1 (scaled back)
    th = pred.theta
    zeta = pred.network.peek(np.array([0.0]))
    assert float(zeta @ th[:, 1]) == pytest.approx(1.0, abs=0.02)
    assert pred.skill > 0.9  # it predicts far better than persistence


def test_gate_keeps_u_p_zero_while_psi_does_not_beat_persistence() -> None:
    # a constant error: persistence is exact, psi can at best tie -> the gate never opens
    pred = _predictor(skill_window=50)
    for _ in range(400):
        assert pred.step([0.3], 0.0, 1.0) == 0.0
        assert not pred.last.active
    # a random walk driven by noise the model cannot see: persistence is optimal
    pred = _predictor(skill_window=50)
    rng = np.random.default_rng(5)
    e, ups = 0.0, []
    for _ in range(1500):
        ups.append(pred.step([e], 0.0, 0.0))
        e += 1e-3 * rng.normal()
    assert np.all(np.asarray(ups) == 0.0)
    assert pred.skill <= 0.0


@pytest.mark.parametrize("use_jit", [False, True])
def test_gate_stays_closed_on_measurement_noise_psi_only_predicts_reversing(use_jit: bool) -> None:
    # a constant true error measured with white noise: persistence errs by 2 sigma^2 and psi,
    # from the last increments, can beat it by predicting the noise's reversal (no control
    # authority); the smoothed mean errs by about sigma^2 and keeps the gate closed
    pred = _predictor(use_jit=use_jit, skill_window=50)
    rng = np.random.default_rng(3)
    ups = [pred.step([0.3 + 0.01 * rng.normal()], 0.0, 1.0) for _ in range(3000)]
    assert np.all(np.asarray(ups) == 0.0) and not pred.last.active
    if use_jit:
        kf = pred._kf
        m = [kf[_kernels.WK_MSE], kf[_kernels.WK_MSE + 1], kf[_kernels.WK_MSES]]
    else:
        m = list(pred._mse)
    assert m[0] < m[1]  # psi beats persistence: the gate of persistence alone would open
    assert m[2] < m[0]  # but not the noise floor
    assert m[2] == pytest.approx(1e-4, rel=0.3)  # the smoothed mean errs by about sigma^2


def test_gate_opens_on_a_predictable_plant_and_u_p_decays_when_skill_is_lost() -> None:
    pred = _predictor(skill_window=50)
    n = 2000

    def d(t: int) -> float:  # a slow residual, then (from t = 1200) noise psi cannot predict
        return 8.0 + 3.0 * math.sin(2 * math.pi * t * DT) if t < 1200 else 0.0

    rng = np.random.default_rng(1)
    e = 0.05
    ups, act = np.zeros(n), np.zeros(n, dtype=bool)
    for t in range(n):
        u_c = -5.0 * math.tanh(e / (2 * K1) / 0.01)
        u_rest = -K1 * e + u_c + 2.0 * rng.normal()
        ups[t] = pred.step([e], u_c, u_rest)
        act[t] = pred.last.active
        jump = 0.0 if t < 1200 else 0.02 * rng.normal()  # unpredictable steps of e
        e = e + DT * (d(t) + u_rest + ups[t]) + jump
    assert not act[:50].any()  # the window must fill first: no start-up kick
    assert np.all(ups[:50] == 0.0)
    assert act[200:1200].mean() > 0.9
    assert np.mean(ups[600:1200]) < -1.0  # it opposes the positive residual
    # after the switch the skill goes, the gate closes, u_p decays by (1 - 1/Np) per sample
    # (with the jumps psi and persistence are about even: the gate closes part of the time)
    closed = np.flatnonzero(~act[1200:]) + 1200
    assert closed.size > 0.2 * (n - 1200)
    run = closed[np.isin(closed - 1, closed)]  # closed after a closed sample
    assert run.size > 0
    np.testing.assert_array_equal(ups[run], ups[run - 1] * (1.0 - 1.0 / pred.Np))
    assert abs(np.mean(ups[-200:])) < 0.5 * abs(np.mean(ups[600:1200]))


def test_saturated_u_p_keeps_learning_and_does_not_wind_up() -> None:
    # a residual far beyond what u_p may offset: u_p sits at -Max_up for 1.5 s; the input
    # gain is still learnt (all of u excites it); when the residual reverses, u_p leaves the
    # bound at the next sample and reaches the other one before the error changes sign
    pred = _predictor(skill_window=50, max_up=2.0)

    def d(t: int) -> float:
        return 60.0 if t < 2000 else -60.0

    out = _loop(pred, d, 2200, seed=3)
    up, e = out["u_p"], out["e"]
    assert np.mean(up[500:2000] == -2.0) > 0.9
    assert pred.input_gain(float(e[1999])) == pytest.approx(DT, rel=0.05)
    assert up[2000] == -2.0 and up[2001] > -2.0  # no accumulated state to unwind
    flip = int(np.flatnonzero(e[2000:] < 0.0)[0])
    reach = int(np.flatnonzero(up[2000:] == 2.0)[0])
    assert reach < flip < pred.Np


def test_u_p_lowers_the_error_of_the_known_loop() -> None:
    # the claim in miniature: with a slowly varying residual the loop with u_p has a smaller
    # steady error than the same loop without it (same excitation seed)
    def d(t: int) -> float:
        return 6.0 * math.sin(2 * math.pi * 0.7 * t * DT) + 4.0

    base = _loop(None, d, 3000, seed=2)
    work = _loop(_predictor(skill_window=50), d, 3000, seed=2)
    rms = [float(np.sqrt(np.mean(r["e"][1000:] ** 2))) for r in (base, work)]
    assert rms[1] < 0.9 * rms[0]


def _reference_rollout(
    pred: WorkingPredictiveController, e: np.ndarray, dE: np.ndarray, du0: float, theta: np.ndarray
) -> np.ndarray:
    """The rollout of the module docstring on the network's own regressor and numpy arrays."""
    n, c, K, uc = pred.n, pred.c, pred.K, pred.compensator
    e, dE, dyl = e.copy(), dE.copy(), pred._dyl.copy()
    dul = np.concatenate(([du0], pred._dul[: pred.nb - 1]))
    uc_prev, out = pred._uc_prev, []
    for _ in range(pred.Np):
        zeta = pred.network.regressor(np.array([e[n - 1] / pred.se]))
        phi = np.concatenate(([1.0], dyl / pred.sy, dE[: n - 1] / pred.sy, dul / pred.su))
        dy = pred.sy * float(np.kron(zeta, phi) @ theta)
        dE = np.append(dE[:-1] + c * dE[1:], dy)
        e = e + dE
        out.append(e[0])
        dyl = np.concatenate(([dy], dyl[:-1]))
        u_c = uc(e)
        dul = np.concatenate(([-float(K @ dE) + (u_c - uc_prev)], dul[:-1]))
        uc_prev = u_c
    return np.array(out)


@pytest.mark.parametrize(("kind", "n_mfs", "lags"), [("tanh", 2, (2, 1)), ("sign", 3, (1, 3))])
def test_rollout_follows_the_network_and_the_known_laws(
    kind: str, n_mfs: int, lags: tuple[int, int]
) -> None:
    # the plain-float rollout against one on FuzzyNetwork.regressor: same values but the order
    # of the sums (a 2-state error, a random theta and history, the gate's state mid-run)
    from fracsync.fuzzy import RNT2FNN

    net = RNT2FNN([np.linspace(-1.0, 1.0, n_mfs)], (0.6, 1.0), recurrence="none")
    K = (900.0, 30.0)
    uc = CompensatorModel.of(kind, 11.0, 0.05, (0.02, 0.004), 0.98, DT)
    pred = WorkingPredictiveController(
        net, K=K, order=0.98, dt=DT, max_up=5.0, compensator=uc, lags_e=lags[0],
        lags_u=lags[1], use_jit=False,
    )  # fmt: skip
    rng = np.random.default_rng(7)
    for _ in range(3):
        pred._dyl[:] = rng.normal(size=pred.na) * pred.sy
        pred._dul[:] = rng.normal(size=pred.nb) * pred.su
        pred._uc_prev = float(rng.normal())
        e, dE = rng.normal(size=2) * pred.se, rng.normal(size=2) * pred.sy
        theta = rng.normal(size=pred.M * pred.p)
        got = pred._rollout(e, dE, 0.3, theta)
        want = _reference_rollout(pred, e, dE, 0.3, theta)
        assert got.shape == (pred.Np,)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want)))


@pytest.mark.skipif(not jit_available(), reason="needs numba (the fast extra)")
def test_compiled_path_matches_numpy_on_the_known_loop() -> None:
    def d(t: int) -> float:
        return 8.0 + 3.0 * math.sin(2 * math.pi * t * DT)

    a = _loop(_predictor(use_jit=False, skill_window=50), d, 800, seed=4)
    b = _loop(_predictor(use_jit=True, skill_window=50), d, 800, seed=4)
    assert np.array_equal(a["active"], b["active"])
    np.testing.assert_allclose(b["u_p"], a["u_p"], rtol=0.0, atol=1e-8 * np.max(np.abs(a["u_p"])))
    np.testing.assert_allclose(b["skill"], a["skill"], rtol=1e-8, atol=1e-12)


@pytest.mark.skipif(not jit_available(), reason="needs numba (the fast extra)")
def test_compiled_path_matches_numpy_in_example1() -> None:
    from fracsync.experiments.closedloop import example_config, run_closed_loop

    cfg = example_config("example1")
    cfg["run"]["t_final"] = 0.4
    runs = []
    for jit in ("0", "1"):
        with pytest.MonkeyPatch.context() as mp:
            mp.setenv("FRACSYNC_JIT", jit)
            runs.append(run_closed_loop(cfg))
    a, b = (np.asarray(r.parts["u_p"]).reshape(-1) for r in runs)
    assert np.count_nonzero(a) > 100  # the gate opened: the comparison covers the NMPC
    np.testing.assert_allclose(b, a, rtol=0.0, atol=1e-6 * np.max(np.abs(a)))


def test_working_is_the_default_and_printed_is_a_preset() -> None:
    c = SynchronizingController(ControllerConfig())
    assert isinstance(c.nmpc, WorkingPredictiveController)
    assert c.nmpc.Np == 67 and c.nmpc.Nc == 1
    from fracsync.control import PredictiveController

    p = SynchronizingController(ControllerConfig(predictor=PredictorConfig(kind="printed")))
    assert isinstance(p.nmpc, PredictiveController) and p.nmpc.Np == 10
    assert (
        SynchronizingController(ControllerConfig(predictor=PredictorConfig(enabled=False))).nmpc
        is None
    )


@pytest.mark.parametrize(
    ("field", "bad"),
    [
        ("lags_e", 0),
        ("lags_e", 1.5),
        ("lags_u", 0),
        ("Np", 0),
        ("time_constant", -0.1),
        ("time_constant", float("nan")),
        ("Nc", 0),
        ("effort", 0.0),
        ("input_gain", -1.0),
        ("skill_window", 0),
        ("skill_window", True),
        ("p0", -1.0),
        ("forgetting", 0.0),
        ("forgetting", 1.5),
    ],
)
def test_bad_working_fields_are_refused_by_name(field: str, bad: Any) -> None:
    with pytest.raises(ValueError, match=rf"^{field} must"):
        WorkingPredictorConfig(**{field: bad})
    from fracsync.experiments.closedloop import (
        ConfigError,
        build_controller,
        build_system,
        example_config,
    )

    cfg = example_config("example1")
    master = build_system(cfg["master"], key="master")
    plant = build_system(cfg["plant"], key="plant")
    cfg["controller"]["predictor"]["working"][field] = bad
    with pytest.raises(ConfigError, match=rf"key 'controller\.predictor\.working\.{field}': must"):
        build_controller(cfg["controller"], master, plant)


def test_an_unknown_predictor_kind_is_refused_by_its_path() -> None:
    with pytest.raises(ValueError, match=r"^predictor\.kind must be one of 'working', 'printed'"):
        ControllerConfig.from_dict({"predictor": {"kind": "best"}})


def test_control_horizon_must_fit_the_horizon() -> None:
    with pytest.raises(ValueError, match=r"predictor\.working\.Nc \(4\) must be <= Np \(3\)"):
        ControllerConfig.from_dict({"predictor": {"working": {"Np": 3, "Nc": 4}}})
    with pytest.raises(ValueError, match="Nc must be <= Np"):
        _predictor(Np=3, Nc=4)


def test_psi_network_is_refused_with_the_working_predictor() -> None:
    from fracsync.control.parts import build_psi_network

    cfg = ControllerConfig()
    with pytest.raises(ValueError, match="predictor='printed'"):
        SynchronizingController(cfg, psi_network=build_psi_network(cfg))


def test_step_checks_its_input() -> None:
    pred = _predictor()
    with pytest.raises(ValueError, match="1 entries"):
        pred.step([0.1, 0.2], 0.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        pred.step([float("nan")], 0.0, 0.0)
    with pytest.raises(ValueError, match="one input"):
        from fracsync.fuzzy import RNT2FNN

        WorkingPredictiveController(
            RNT2FNN([[-1, 1], [-1, 1]], (0.5, 1.0), recurrence="none"),
            K=(K1,),
            order=1.0,
            dt=DT,
            max_up=1.0,
            compensator=CompensatorModel.of(None, 0.0, 1.0, (1.0,), 1.0, DT),
        )


def test_sign_compensator_is_predicted_by_its_one_sample_boundary_layer() -> None:
    # Example 1: u_c = -11 sign(e^T P b); one sample of switching moves s by |Pb|_2 c 11
    ctrl = SynchronizingController(ControllerConfig(compensator=CompensatorConfig(kind="sign")))
    uc = ctrl.nmpc.compensator
    c = DT**0.98 / math.gamma(1.98)
    assert uc.kind == "sign" and uc.width == pytest.approx(abs(ctrl._Pb[1]) * c * 11.0)
    e = np.array([0.0, 10.0 * uc.width / ctrl._Pb[1]])
    assert uc(e) == pytest.approx(-11.0)  # beyond the layer: the sign compensator itself
    assert uc(0.5 * e / 10.0) == pytest.approx(-5.5)  # inside: its mean, linear in s


def test_the_default_smooth_compensator_is_predicted_as_it_acts() -> None:
    # the default u_c = -11 tanh(s / w), w by rule: the predictor's model is that same law
    cfg = ControllerConfig()
    ctrl = SynchronizingController(cfg)
    uc = ctrl.nmpc.compensator
    assert cfg.compensator.kind == "tanh" and uc.kind == "tanh"
    assert uc.width == pytest.approx(cfg.compensator_width)
    for s_val in (-3.0, -0.4, 0.0, 0.2, 5.0):
        e = np.array([0.0, s_val * uc.width / ctrl._Pb[1]])
        assert uc(e) == pytest.approx(-11.0 * math.tanh(s_val))


def test_the_predictor_gets_eq6_without_u_p_and_the_parts_add_up() -> None:
    cfg = ControllerConfig(estimator=EstimatorConfig(gamma=1e3))
    ctrl = SynchronizingController(cfg)
    seen: list[tuple[float, float]] = []
    step = ctrl.nmpc.step

    def spy(e: Any, u_c: float, u_rest: float) -> float:
        seen.append((u_c, u_rest))
        return step(e, u_c, u_rest)

    ctrl.nmpc.step = spy  # type: ignore[method-assign]
    rng = np.random.default_rng(2)
    for k in range(200):
        x, y, dqy = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
        out = ctrl.step(1e-3 * k, x, y, dqy)
        u_c, u_rest = seen[-1]
        assert u_c == out.u_c
        assert u_rest == pytest.approx(out.u_fhat + out.u_fb + out.dqy_n + out.u_c, rel=1e-13)
        assert out.u == pytest.approx(u_rest + out.u_p, rel=1e-13)
