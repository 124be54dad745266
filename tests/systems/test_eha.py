"""The electro-hydrostatic actuator plant of Example 3 (fracsync.systems.eha)."""

from __future__ import annotations

import numpy as np
import pytest

from fracsync.systems.eha import (
    EHAParameters,
    EHAPlant,
    default_state,
    eha_rhs,
    friction_force,
    linearize,
    published_linear_model,
)


def _drive(plant: EHAPlant, T: float, voltage) -> np.ndarray:
    """Run ``plant`` from rest for ``T`` seconds; return rows ``[x, v, dP, V_applied]``."""
    plant.reset()
    out = []
    for n in range(round(T / plant.dt_control)):
        y = plant.step(voltage(n * plant.dt_control))
        out.append([y[0], y[1], plant.pressure_difference, plant.applied_voltage])
    return np.array(out)


def _exciting(t: float) -> float:
    # Voltage steps and a sine: velocity reversals (stiff friction) and the hydraulic mode.
    return 60.0 * np.sin(2 * np.pi * 10 * t) + (40.0 if int(t / 0.025) % 2 else -40.0)


# -- the published linear model ------------------------------------------------------------------
def test_linearisation_matches_published_model() -> None:
    """Around rest, without Coulomb friction, X/omega_p = 13.2 / (s^3 + 40 s^2 + 39150 s)."""
    p = EHAParameters().without_friction()
    A, _ = linearize(p)
    A3, b_omega = A[:3, :3], A[:3, 4]  # (x, v, dP) driven by the pump speed omega
    gain, den = published_linear_model()
    poles = np.sort_complex(np.linalg.eigvals(A3))
    expected = np.sort_complex(np.roots(den))
    assert np.allclose(abs(poles), abs(expected), rtol=0.03, atol=1e-9)
    osc, osc_ref = poles[np.argmax(poles.imag)], expected[np.argmax(expected.imag)]
    assert abs(osc.real - osc_ref.real) / abs(osc_ref.real) < 0.03  # damping 0.1
    assert abs(osc.imag - osc_ref.imag) / osc_ref.imag < 0.03  # ~31 Hz
    assert abs(osc_ref.imag / (2 * np.pi) - 31.3) < 0.1
    # Gain: G(s) * den(s) is the numerator constant at any s.
    for s in (3j, 50j, 400j):
        G = np.linalg.solve(s * np.eye(3) - A3, b_omega)[0]
        assert abs(G * np.polyval(den, s) - gain) / gain < 0.03


def test_friction_makes_rest_stiff() -> None:
    """The smoothed Coulomb friction acts as a damper F_s/eps near v = 0: the stiff mode."""
    p = EHAParameters()
    eig = np.linalg.eigvals(linearize(p)[0])
    assert np.min(eig.real) == pytest.approx(-p.F_s / (p.eps * p.M), rel=0.01)
    assert friction_force(1.0, p) == pytest.approx(p.F_c, rel=1e-6)
    assert friction_force(-1.0, p) == pytest.approx(-p.F_c, rel=1e-6)
    assert friction_force(0.0, p) == 0.0
    # Stribeck: the peak just above eps exceeds the Coulomb level.
    assert friction_force(5 * p.eps, p) > 1.3 * p.F_c


# -- integration: convergence and agreement between methods -------------------------------------
@pytest.mark.parametrize("model", ["reduced", "two-chamber"])
def test_default_integration_is_converged(model: str) -> None:
    """The default (RK4, 100 substeps) and LSODA both agree with a 10x finer RK4 and with
    the solve_ivp reference at a tight tolerance."""
    T = 0.1
    ref = _drive(EHAPlant(substeps=1000, method="rk4", model=model), T, _exciting)
    tight = _drive(EHAPlant(method="LSODA", rtol=1e-10, atol=1e-13, model=model), T, _exciting)
    default = EHAPlant(model=model)
    assert default.method == "rk4" and default.substeps == 100
    assert default.coarse_substeps == 10  # 100 us steps while the piston moves freely
    for plant in (default, EHAPlant(method="LSODA", model=model)):
        y = _drive(plant, T, _exciting)
        for r in (ref, tight):
            assert np.max(np.abs(y[:, 0] - r[:, 0])) < 1e-8  # metres
            assert np.max(np.abs(y[:, 1] - r[:, 1])) < 2e-5  # m/s
    # And RK4 with too few substeps is visibly worse (the check can fail).
    coarse = _drive(EHAPlant(substeps=25, method="rk4", model=model), T, _exciting)
    assert np.max(np.abs(coarse[:, 0] - ref[:, 0])) > 1e-7


@pytest.mark.parametrize("model", ["reduced", "two-chamber"])
def test_coarse_steps_in_free_motion_change_nothing_measurable(model: str) -> None:
    """The free-motion coarse steps (the default) against fixed-step RK4 on the fine grid and
    the tight solve_ivp reference, over 0.5 s with velocity reversals at 2 Hz and steps.

    Tolerances: 1e-9 m and 1e-6 m/s against the fixed-step RK4 (measured 2.6e-10 m and
    2e-8 m/s with any libm: both are the same IEEE operations except in the coarse steps),
    and the default's own bound against LSODA at rtol 1e-10. The coarse steps must actually
    be taken (the two differ) or the check proves nothing.
    """

    def voltage(t: float) -> float:
        return 60.0 * np.sin(2 * np.pi * 2 * t) + (40.0 if int(t / 0.1) % 2 else -40.0)

    T = 0.5
    fixed = _drive(EHAPlant(model=model, coarse_substeps=100), T, voltage)
    coarse = _drive(EHAPlant(model=model), T, voltage)
    tight = _drive(EHAPlant(method="LSODA", rtol=1e-10, atol=1e-13, model=model), T, voltage)
    assert not np.array_equal(fixed, coarse)
    assert np.max(np.abs(coarse[:, 0] - fixed[:, 0])) < 1e-9
    assert np.max(np.abs(coarse[:, 1] - fixed[:, 1])) < 1e-6
    assert np.max(np.abs(coarse[:, 0] - tight[:, 0])) < 1e-8
    assert np.max(np.abs(coarse[:, 1] - tight[:, 1])) < 2e-5
    # Coarser than the free zone allows is visibly worse (the comparison can fail).
    too_coarse = _drive(EHAPlant(model=model, coarse_substeps=2), T, voltage)
    assert np.max(np.abs(too_coarse[:, 0] - fixed[:, 0])) > 1e-8


def test_a_coarse_step_is_refused_when_a_stage_leaves_free_motion() -> None:
    """The check of every RK4 stage: a piston decelerating into the friction's stiff zone
    within the step is not free; one moving fast is; the end stops and slow motion are not."""
    from fracsync.systems import _eha_equations as eq

    p = np.array(EHAParameters().vector())
    eps = EHAParameters().eps
    mid = 0.06
    # 2 mm/s with a full braking pressure: v falls below 10 eps = 1 mm/s within 100 us
    braking = (mid, 2e-3, -5e6, 0.0, 0.0)
    *_, ok = eq.rk4_step_reduced(*braking, 0.0, p, 1e-4, 1.0)
    assert eq.free(mid, 2e-3, -5e6, 1.0, p) and not ok
    *_, ok = eq.rk4_step_reduced(mid, 0.05, 0.0, 0.0, 0.0, 0.0, p, 1e-4, 1.0)
    assert ok
    assert not eq.free(mid, 5 * eps, 0.0, 1.0, p)  # slow: the stiff zone
    assert not eq.free(mid, 0.05, 0.0, -1.0, p)  # the other direction
    assert not eq.free(0.121, 0.05, 0.0, 1.0, p)  # in the end stop
    assert not eq.free(mid, 0.05, 21e6, 1.0, p)  # relief valve open
    with pytest.raises(ValueError, match="coarse_substeps"):
        EHAPlant(substeps=100, coarse_substeps=30)


@pytest.mark.parametrize("model", ["reduced", "two-chamber"])
def test_compiled_rk4_equals_the_interpreted_one_bitwise(model: str) -> None:
    """One compiled call per sample (numba) does the interpreter's RK4 operation for operation,
    through the stops, the relief valves and the friction's stiff zone."""
    from fracsync._jit import jit_available

    if not jit_available():
        pytest.skip("numba is not installed")

    def voltage(t: float) -> float:  # into the upper stop, back, and a sine
        return 200.0 if t < 0.9 else -120.0 if t < 1.1 else float(_exciting(t))

    a = EHAPlant(model=model, use_jit=False)
    b = EHAPlant(model=model, use_jit=True)
    assert not a.use_jit and b.use_jit
    ya, yb = _drive(a, 1.3, voltage), _drive(b, 1.3, voltage)
    assert ya[:, 0].max() > a.params.x_max  # the stop was reached
    assert np.abs(ya[:, 2]).max() > 0.9 * a.params.P_relief  # and the relief valve opened
    assert np.array_equal(ya, yb)
    assert np.array_equal(a.state, b.state)
    assert not EHAPlant(method="LSODA").use_jit  # the solve_ivp methods run in scipy


def test_radau_agrees() -> None:
    T = 0.1
    a = _drive(EHAPlant(method="Radau", rtol=1e-8), T, _exciting)
    b = _drive(EHAPlant(), T, _exciting)
    assert np.max(np.abs(a[:, 0] - b[:, 0])) < 1e-8


def test_a_failed_sample_keeps_the_last_state() -> None:
    plant = EHAPlant(params=EHAParameters(M=1e-300))  # a mass that makes the state overflow
    plant.reset()
    before = plant.state
    with pytest.raises(FloatingPointError, match="non-finite"), np.errstate(all="ignore"):
        for _ in range(10):
            plant.step(100.0)
    assert plant.t < 10 * plant.dt_control
    assert np.all(np.isfinite(plant.state)) and plant.state.shape == before.shape
    kept = plant.state
    with pytest.raises(FloatingPointError), np.errstate(all="ignore"):
        plant.step(100.0)  # refused again: the state is still the last finite one
    assert np.array_equal(plant.state, kept)


# -- nonlinearities ---------------------------------------------------------------------------
def test_voltage_saturation() -> None:
    p = EHAParameters()
    plant = EHAPlant(p)
    plant.step(1e4)
    assert plant.applied_voltage == p.V_max
    plant.step(-1e4)
    assert plant.applied_voltage == -p.V_max
    big = _drive(EHAPlant(p), 0.05, lambda t: 1e4)
    limit = _drive(EHAPlant(p), 0.05, lambda t: p.V_max)
    assert np.array_equal(big[:, :3], limit[:, :3])
    x = default_state(p)
    assert np.array_equal(eha_rhs(0.0, x, 5e3, p), eha_rhs(0.0, x, p.V_max, p))


@pytest.mark.parametrize("model", ["reduced", "two-chamber"])
def test_end_stop_holds_and_relief_bounds_pressure(model: str) -> None:
    """Full voltage into the stop: the piston stops at x_max (mm penetration), dP <= relief."""
    p = EHAParameters()
    y = _drive(EHAPlant(p, model=model), 1.0, lambda t: p.V_max)
    assert y[:, 0].max() > p.x_max  # it did reach the stop
    assert y[:, 0].max() < p.x_max + 2e-3
    assert abs(y[-1, 1]) < 1e-3  # at rest against the stop
    assert np.abs(y[:, 2]).max() < 1.05 * p.P_relief
    assert np.abs(y[-1, 2]) > 0.9 * p.P_relief  # the pump stalls against the relief valve
    # And the lower stop.
    y = _drive(EHAPlant(p, model=model), 1.0, lambda t: -p.V_max)
    assert -2e-3 < y[:, 0].min() < 0.0


def test_stiction_holds_small_voltage() -> None:
    """Below break-away (F_s = 450 N) the piston only creeps (the tanh smoothing lets it move at
    about ``eps * F / F_s``); without Coulomb friction it moves 30 times further."""
    p = EHAParameters()
    # 0.05 V -> stall torque 0.1 N m -> dP = 0.59 MPa -> 297 N < F_s (and < F_c).
    held = _drive(EHAPlant(p), 0.5, lambda t: 0.05)
    free = _drive(EHAPlant(p.without_friction()), 0.5, lambda t: 0.05)
    moved_held = abs(held[-1, 0] - 0.5 * p.x_max)
    moved_free = abs(free[-1, 0] - 0.5 * p.x_max)
    assert moved_free > 1e-5
    assert moved_held < moved_free / 20


def test_two_chamber_agrees_with_reduced_near_mid_stroke() -> None:
    T = 0.3
    a = _drive(EHAPlant(model="reduced"), T, lambda t: 80.0 * np.sin(2 * np.pi * t / T))
    b = _drive(EHAPlant(model="two-chamber"), T, lambda t: 80.0 * np.sin(2 * np.pi * t / T))
    travel = np.ptp(a[:, 0])
    assert travel > 3e-3
    assert np.max(np.abs(a[:, 0] - b[:, 0])) < 0.02 * travel
    assert np.max(np.abs(a[:, 2] - b[:, 2])) < 0.05 * np.max(np.abs(a[:, 2]))
    # Same linearisation at mid-stroke (the chamber volume 2 V_0 is what makes it so).
    p = EHAParameters().without_friction()
    ea = np.sort_complex(np.linalg.eigvals(linearize(p)[0]))
    eb = np.linalg.eigvals(linearize(p, model="two-chamber")[0])
    eb = np.sort_complex(eb[np.abs(eb) > 1e-6])  # drop the extra zero (P1 + P2 is conserved)
    assert np.allclose(ea[np.abs(ea) > 1e-6], eb, rtol=1e-3)


def test_mean_velocity_matches_pump_flow() -> None:
    """At constant voltage the mean piston speed is the pump flow ``D_p * omega / A``.

    The speed itself oscillates: at these speeds the lightly damped hydraulic mode (zeta 0.1)
    with the Coulomb/Stribeck friction gives stick-slip, a real feature of this plant.
    """
    p = EHAParameters()
    plant = EHAPlant(p)
    plant.reset(0.01)
    for _ in range(300):
        plant.step(50.0)
    x_start, omegas = plant.measurement[0], []
    for _ in range(200):
        plant.step(50.0)
        omegas.append(plant.state[4])
    mean_v = (plant.measurement[0] - x_start) / (200 * plant.dt_control)
    assert mean_v == pytest.approx(p.D_p * np.mean(omegas) / p.A, rel=0.01)
    assert mean_v > 0.02


# -- API ------------------------------------------------------------------------------------------
def test_reset_and_state_access() -> None:
    plant = EHAPlant(model="two-chamber")
    assert plant.state_names[2] == "pressure_1"
    y0 = plant.reset(0.03)
    assert y0.tolist() == [0.03, 0.0]
    assert plant.state.shape == (6,)
    plant.step(10.0)
    assert plant.t == pytest.approx(1e-3)
    plant.reset()
    assert plant.t == 0.0 and plant.measurement[0] == pytest.approx(0.06)
    with pytest.raises(ValueError, match="x0"):
        plant.reset([1.0, 2.0])
    with pytest.raises(ValueError, match="voltage"):
        plant.step(float("nan"))
    with pytest.raises(ValueError, match="method"):
        EHAPlant(method="euler")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="substeps"):
        EHAPlant(substeps=0, method="rk4")
    with pytest.raises(ValueError, match="V_max"):
        EHAParameters(V_max=-1.0)
