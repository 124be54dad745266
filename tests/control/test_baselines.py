"""Baseline controllers (fracsync.control.baselines) in small closed loops of their own."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fracsync import FractionalStepper
from fracsync.control.baselines import (
    PID,
    FractionalIntegral,
    HPSParameters,
    LinLeeFuzzySMC,
    LinLeeParameters,
    PIDParameters,
    WangHPS,
    fuzzy_basis,
    run_eha_tracking,
)
from fracsync.systems import DuffingMaster, DuffingSlave, LiuSlave, WangMaster
from fracsync.systems.eha import EHAParameters, linearize


def _pair_loop(master, slave, ctrl, t_final: float, dt: float = 1e-3):
    """Master and slave as one stepper (the slave's input zero-order held); returns t, e, u.

    Both systems of each example share their delay, so one delay line serves the pair.
    """
    assert master.delays == slave.delays
    dm = master.dim

    def rhs(t, z, zd, u):
        return np.concatenate(
            [master.rhs(t, z[:dm], zd[:, :dm], None), slave.rhs(t, z[dm:], zd[:, dm:], u)]
        )

    z0 = np.concatenate([master.x0, slave.x0])
    st = FractionalStepper(rhs, master.order, z0, dt=dt, delays=master.delays, keep_every=0)
    n_steps = round(t_final / dt)
    E = np.empty((n_steps + 1, dm))
    U = []
    for n in range(n_steps + 1):
        z, zd = st.y, st.y_delayed
        y, x = z[:dm], z[dm:]
        dqy = master.rhs(st.t, y, zd[:, :dm], None)
        E[n] = x - y
        u, _ = ctrl(st.t, x, y, dqy)
        U.append(np.atleast_1d(u).copy())
        if n < n_steps:
            st.step(u)
    return np.arange(n_steps + 1) * dt, E, np.array(U)


# -- the fractional integral of the sliding surface -------------------------------------------
def test_fractional_integral_of_constant_is_exact() -> None:
    alpha, dt = 0.3, 1e-2
    fi = FractionalIntegral(alpha, dt, capacity=16)  # grows past its capacity
    out = [fi.update(2.0) for _ in range(501)]
    t = np.arange(501) * dt
    assert np.allclose(out, 2.0 * t**alpha / math.gamma(alpha + 1), rtol=1e-12, atol=1e-15)


def test_fractional_integral_converges_first_order() -> None:
    alpha, T = 0.02, 1.0
    errs = []
    for dt in (1e-2, 5e-3, 2.5e-3):
        fi = FractionalIntegral(alpha, dt)
        n = round(T / dt)
        val = [fi.update(k * dt) for k in range(n + 1)][-1]
        errs.append(abs(val - T ** (1 + alpha) / math.gamma(2 + alpha)))
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(rates > 0.75)
    # alpha = 1 is the running (right-end rectangle) integral.
    fi = FractionalIntegral(1.0, 0.1)
    vals = [fi.update(v) for v in (5.0, 1.0, 2.0, 3.0)]
    assert np.allclose(vals, [0.0, 0.1, 0.3, 0.6])


def test_fuzzy_basis_is_a_partition_of_unity() -> None:
    c = np.array([-10.0, 0.0, 10.0])
    for x in ([0.0, 0.0], [3.0, -7.0], [1e6, -1e6]):
        xi = fuzzy_basis(np.array(x), c, 7.5)
        assert xi.shape == (9,) and np.all(np.isfinite(xi))
        assert xi.sum() == pytest.approx(1.0)
    # Rule order: itertools.product, last input fastest -> rule 5 is (x1 ~ 0, x2 ~ +10).
    assert np.argmax(fuzzy_basis(np.array([0.0, 10.0]), c, 2.0)) == 5


# -- Lin & Lee adaptive fuzzy sliding mode, Example 1 -----------------------------------------
def test_lin_lee_synchronises_duffing_holmes() -> None:
    t, e, u = _pair_loop(DuffingMaster(), DuffingSlave(), LinLeeFuzzySMC(), 6.0)
    late = t >= 2.0
    assert np.max(np.abs(e[late, 0])) < 0.02
    assert np.sqrt(np.mean(e[late, 0] ** 2)) < 5e-3
    assert np.all(np.isfinite(u)) and np.max(np.abs(u)) < 1000.0
    # Both parts matter: without the fuzzy estimate (gamma = 0, same switching) the steady
    # error is larger once theta has learnt (t >= 4 s), and without the switching term too
    # (plain linear feedback) it is larger still (about 0.1, the ~200 of unknown f over 900).
    learnt = t >= 4.0
    rms = np.sqrt(np.mean(e[learnt, 0] ** 2))
    plain = LinLeeFuzzySMC(LinLeeParameters(gamma=0.0))
    _, e0, _ = _pair_loop(DuffingMaster(), DuffingSlave(), plain, 6.0)
    assert np.sqrt(np.mean(e0[learnt, 0] ** 2)) > 2 * rms
    linear = LinLeeFuzzySMC(LinLeeParameters(gamma=0.0, eta=0.0))
    _, e00, _ = _pair_loop(DuffingMaster(), DuffingSlave(), linear, 6.0)
    assert np.sqrt(np.mean(e00[learnt, 0] ** 2)) > 100 * rms


def test_lin_lee_reset_and_parts() -> None:
    ctrl = LinLeeFuzzySMC()
    u, parts = ctrl(0.0, np.array([1.0, -1.0]), np.zeros(2), np.zeros(2))
    # s(0) = 0 (the integrals start empty): u = -k1 e1 - k2 e2 with theta = 0.
    assert parts["s"] == 0.0 and parts["f_hat"] == 0.0
    assert u == pytest.approx(-900.0 * 1.0 - 30.0 * (-1.0))
    for n in range(1, 50):
        ctrl(n * 1e-3, np.array([1.0, -1.0]), np.zeros(2), np.zeros(2))
    assert np.linalg.norm(ctrl.theta) > 0
    ctrl.reset()
    assert np.linalg.norm(ctrl.theta) == 0.0
    with pytest.raises(ValueError, match="k must be positive"):
        LinLeeParameters(k=(900.0, -1.0))


def _genesio_tesi_pair():
    """A 3-state fractional Genesio-Tesi chain pair (not shipped): the slave with other
    coefficients, a delayed term and a disturbance; the same initial state (e(0) = 0), so
    that the steady error is the mismatch's alone, not the slow fractional transient."""
    from fracsync.systems import ChainMaster, ChainSlave

    def g(t, y, yd):
        return -6.0 * y[0] - 2.92 * y[1] - 1.2 * y[2] + y[0] ** 2

    def f(t, x, xd):
        return -5.5 * x[0] - 3.0 * x[1] - 1.0 * x[2] + 1.1 * x[0] ** 2 + 0.1 * xd[0, 0]

    x0 = (0.1, 0.2, -0.1)
    master = ChainMaster(g, n=3, order=0.95, delays=(0.01,), x0=x0)
    slave = ChainSlave(f, n=3, order=0.95, delays=(0.01,), x0=x0, d=lambda t: 0.3 * math.sin(3 * t))
    return master, slave


def test_lin_lee_synchronises_a_three_state_chain() -> None:
    master, slave = _genesio_tesi_pair()
    common = {"k": (1000.0, 300.0, 30.0), "order": 0.95, "centres": (-2.0, 0.0, 2.0), "width": 1.5}
    ctrl = LinLeeFuzzySMC(LinLeeParameters(**common))
    t, e, u = _pair_loop(master, slave, ctrl, 4.0)
    assert ctrl.theta.shape == (27,)  # 3 MFs on each of the 3 states
    late = t >= 1.0
    rms = float(np.sqrt(np.mean(e[late, 0] ** 2)))
    # the linear surface alone (no estimate, no switching) leaves the mismatch over k_1
    linear = LinLeeFuzzySMC(LinLeeParameters(**common, gamma=0.0, eta=0.0))
    _, e0, _ = _pair_loop(master, slave, linear, 4.0)
    rms_linear = float(np.sqrt(np.mean(e0[late, 0] ** 2)))
    assert rms_linear > 1e-4
    assert rms < 1e-2 * rms_linear
    assert np.all(np.isfinite(u))


def test_lin_lee_refuses_an_unstable_surface_of_three_states() -> None:
    # s^3 + s^2 + s + 1000 has roots in the right half plane although every gain is positive
    with pytest.raises(ValueError, match="violates Matignon"):
        LinLeeParameters(k=(1000.0, 1.0, 1.0), order=0.95)
    LinLeeParameters(k=(1000.0, 300.0, 30.0), order=0.95)  # stable: accepted


def test_lin_lee_refuses_a_state_shorter_than_its_surface() -> None:
    ctrl = LinLeeFuzzySMC(LinLeeParameters(k=(1000.0, 300.0, 30.0)))
    with pytest.raises(ValueError, match="3 states"):
        ctrl(0.0, np.zeros(2), np.zeros(2), np.zeros(2))


# -- Wang et al. hybrid projective synchronization, Example 2 ---------------------------------
def test_hps_synchronises_liu_to_master() -> None:
    t, e, u = _pair_loop(WangMaster(), LiuSlave(), WangHPS(), 2.0)
    late = t >= 0.5
    # D^q e = -K e + (d^s - d^m): the residual is the disturbance over the gain.
    assert np.max(np.abs(e[late]), axis=0).max() < 0.05
    assert np.abs(e[-1]).max() < 0.05
    assert np.max(np.abs(u), axis=0).max() < 1000.0


def test_hps_hybrid_scaling() -> None:
    alpha = (1.0, -1.0, 2.0)
    ctrl = WangHPS(params=HPSParameters(alpha=alpha))
    master = WangMaster()
    dm = 3

    def rhs(t, z, zd, u):
        return np.concatenate(
            [master.rhs(t, z[:dm], zd[:, :dm], None), LiuSlave().rhs(t, z[dm:], zd[:, dm:], u)]
        )

    st = FractionalStepper(
        rhs, 0.92, np.concatenate([master.x0, LiuSlave().x0]), dt=1e-3, delays=(0.01,)
    )
    for _ in range(1500):
        z, zd = st.y, st.y_delayed
        u, _ = ctrl(st.t, z[dm:], z[:dm], master.rhs(st.t, z[:dm], zd[:, :dm], None))
        st.step(u)
    z = st.y
    assert np.allclose(z[dm:], np.array(alpha) * z[:dm], atol=0.05)


def test_hps_relies_on_known_dynamics() -> None:
    """With a wrong slave model (b = 30 instead of 40) the synchronization error grows."""
    good = _pair_loop(WangMaster(), LiuSlave(), WangHPS(), 1.5)[1]
    wrong = WangHPS(LiuSlave(b=30.0))
    bad = _pair_loop(WangMaster(), LiuSlave(), wrong, 1.5)[1]
    late = slice(500, None)
    assert np.abs(bad[late, 1]).max() > 5 * np.abs(good[late, 1]).max()


def test_hps_validation() -> None:
    with pytest.raises(ValueError, match="multiple of dt"):
        HPSParameters(tau=0.0105)
    with pytest.raises(ValueError, match="gains"):
        HPSParameters(gains=(1.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="shape"):
        WangHPS()(0.0, np.zeros(2), np.zeros(2), np.zeros(2))


# -- PID on the electro-hydrostatic actuator ---------------------------------------------------
def test_pid_discrete_behaviour() -> None:
    p = PIDParameters(Kp=2.0, Ki=10.0, Kd=0.0, u_max=100.0, Kt=0.0, dt=0.01)
    pid = PID(p)
    outs = [pid(n * 0.01, np.array([0.0, 0.0]), np.array([1.0, 0.0]))[0] for n in range(11)]
    # u_n = Kp e + Ki e t_n for a constant error e = 1.
    assert np.allclose(outs, 2.0 + 10.0 * 0.01 * np.arange(11))
    # Output limit and anti-windup: a saturated loop's integrator stops growing with Kt > 0.
    lim = PIDParameters(Kp=0.0, Ki=100.0, Kd=0.0, u_max=1.0, Kt=100.0, dt=0.01)
    wind = PIDParameters(Kp=0.0, Ki=100.0, Kd=0.0, u_max=1.0, Kt=0.0, dt=0.01)
    a, b = PID(lim), PID(wind)
    for n in range(200):
        ua, pa = a(n * 0.01, np.zeros(2), np.ones(2))
        ub, pb = b(n * 0.01, np.zeros(2), np.ones(2))
    assert ua == ub == 1.0
    assert pa["I"] < 3.0 < pb["I"]
    # Derivative on measurement: no kick when the reference steps.
    d = PID(PIDParameters(Kp=0.0, Ki=0.0, Kd=1.0, N=100.0, dt=0.01))
    d(0.0, np.zeros(2), np.zeros(2))
    assert d(0.01, np.zeros(2), np.ones(2))[1]["D"] == 0.0


def test_pid_tracks_eha_sine_within_voltage_limit() -> None:
    ref = lambda t: 0.06 + 0.02 * math.sin(2 * math.pi * 0.5 * t)  # noqa: E731
    run = run_eha_tracking(PID(), ref, 1.5)
    late = run.t >= 0.5
    err = np.abs(run.x - run.r)[late]
    assert err.max() < 6e-3  # 30 % of the amplitude at worst, mostly velocity lag
    assert np.sqrt(np.mean(err**2)) < 4e-3
    assert np.max(np.abs(run.u)) <= 200.0
    # A much weaker P-only loop is clearly worse (so the check can fail).
    weak = run_eha_tracking(PID(PIDParameters(Kp=2e3, Ki=0.0, Kd=0.0)), ref, 1.5)
    assert np.sqrt(np.mean((weak.x - weak.r)[late] ** 2)) > 2 * np.sqrt(np.mean(err**2))


def _pi_margins(p: PIDParameters) -> tuple[float, float]:
    """Gain and phase margin of the PID on the frictionless linearised EHA (ZOH ~ dt/2 delay)."""
    A, b = linearize(EHAParameters().without_friction())
    w = np.logspace(0, 3.5, 6000)
    s = 1j * w
    G = np.array([np.linalg.solve(si * np.eye(5) - A, b)[0] for si in s])
    C = p.Kp + p.Ki / s + p.Kd * p.N * s / (s + p.N)
    L = C * G * np.exp(-s * p.dt / 2)
    ph = np.unwrap(np.angle(L))
    i180 = np.flatnonzero(np.diff(np.sign(ph + np.pi)))
    ic = np.flatnonzero(np.diff(np.sign(np.abs(L) - 1)))
    gm = min(1 / np.abs(L[i]) for i in i180)
    pm = min(np.degrees(ph[i] + np.pi) for i in ic)
    return float(gm), float(pm)


def test_pid_defaults_keep_stability_margins() -> None:
    """The tuned PID keeps 6 dB / 30 deg on the linear plant without Coulomb friction.

    The RMS-optimal gains of the unconstrained search (Kp = 6e4, Ki = 2e6) are linearly
    unstable there: only the (placeholder) friction held them, which the tuning rejects.
    """
    gm, pm = _pi_margins(PIDParameters())
    assert gm >= 2.0 and pm >= 30.0
    gm_fast, _ = _pi_margins(PIDParameters(Kp=6e4, Ki=2e6))
    assert gm_fast < 1.0
