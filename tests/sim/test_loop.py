"""The closed loop on problems whose answer is known."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from fracsync import SimulationDiverged, solve
from fracsync.sim import CallableReference, Result, SquarePulse, caputo_l1, simulate


def _linear_plant(q: float = 0.8) -> SimpleNamespace:
    return SimpleNamespace(order=q, x0=[1.0], delays=[], rhs=lambda t, x, xd, u: -x + np.asarray(u))


class _Const:
    def __init__(self, value: float) -> None:
        self.value = value
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def __call__(self, t, x, y, dqy):  # type: ignore[no-untyped-def]
        return self.value, {"const": self.value}


def test_constant_input_equals_solve_and_logs_parts() -> None:
    ctrl = _Const(0.25)
    ref = CallableReference(lambda t: np.zeros_like(t))
    res = simulate(_linear_plant(), ctrl, reference=ref, t_final=1.0, dt=1e-2)
    exact = solve(lambda t, y, yd: -y + 0.25, 0.8, [1.0], t_final=1.0, dt=1e-2)
    assert np.array_equal(res.x, exact.y)
    assert ctrl.resets == 1
    assert res.parts["const"].shape == (101,) and np.all(res.parts["const"] == 0.25)
    assert np.allclose(res.e, res.x)


def test_master_is_integrated_alongside() -> None:
    master = SimpleNamespace(order=0.9, x0=[2.0], delays=[0.05], rhs=lambda t, y, yd, u: -yd[0])
    seen: list[float] = []

    def ctrl(t, x, y, dqy):  # type: ignore[no-untyped-def]
        seen.append(float(dqy[0]))
        return 0.0, {}

    res = simulate(_linear_plant(0.9), ctrl, master=master, t_final=0.5, dt=1e-2)
    ref = solve(lambda t, y, yd: -yd[0], 0.9, [2.0], t_final=0.5, dt=1e-2, delays=[0.05])
    # integrated in one stepper with the plant: the same scheme, summed in another order
    assert np.allclose(res.y, ref.y, rtol=0, atol=1e-13)
    # D^q y handed to the controller is the master's rhs at the sample
    assert seen[0] == pytest.approx(-2.0)
    # later samples reuse the stepper's right-end value: still -y(t_n - tau) exactly
    lag = 5  # tau / dt
    expect = [-(ref.y[max(n - lag, 0), 0]) for n in range(len(seen))]
    assert np.allclose(seen, expect, rtol=0, atol=1e-13)


def test_noise_is_seeded_and_only_measured() -> None:
    got = []

    def ctrl(t, x, y, dqy):  # type: ignore[no-untyped-def]
        got.append(x.copy())
        return 0.0, {}

    ref = CallableReference(lambda t: np.zeros_like(t))
    a = simulate(_linear_plant(), ctrl, reference=ref, t_final=0.2, dt=1e-2, noise=0.1, seed=3)
    first = np.array(got)
    got.clear()
    b = simulate(_linear_plant(), ctrl, reference=ref, t_final=0.2, dt=1e-2, noise=0.1, seed=3)
    assert np.array_equal(first, np.array(got))
    assert np.array_equal(a.x, b.x)
    noise = first[:, 0] - a.x[:, 0]
    assert 0.03 < noise.std() < 0.3


def test_divergence_keeps_partial_result() -> None:
    plant = SimpleNamespace(order=0.9, x0=[1.0], delays=[], rhs=lambda t, x, xd, u: x**3 + u)
    ref = CallableReference(lambda t: np.zeros_like(t))
    with pytest.raises(SimulationDiverged) as info:
        simulate(plant, _Const(1.0), reference=ref, t_final=10.0, dt=1e-2)
    part = info.value.partial
    assert isinstance(part, Result)
    assert 0 < len(part) <= info.value.step + 1
    assert np.all(np.isfinite(part.x))


def test_bad_arguments() -> None:
    ref = CallableReference(lambda t: np.zeros_like(t))
    with pytest.raises(ValueError, match="exactly one"):
        simulate(_linear_plant(), _Const(0.0), t_final=1.0, dt=0.1)
    with pytest.raises(ValueError, match="dt"):
        simulate(_linear_plant(), _Const(0.0), reference=ref, t_final=1.0, dt=-0.1)
    with pytest.raises(ValueError, match="noise"):
        simulate(_linear_plant(), _Const(0.0), reference=ref, t_final=1.0, dt=0.1, noise=-1)


def test_metrics_by_hand() -> None:
    t = np.arange(5) * 0.5
    e = np.array([[1.0], [0.0], [2.0], [0.0], [1.0]])
    res = Result(t=t, x=e, y=np.zeros_like(e), u=np.ones((5, 1)))
    m = res.metrics(settle_time=1.0)
    assert m["mse_e1"] == pytest.approx(6 / 5)
    assert m["rss_e1"] == pytest.approx(np.sqrt(6))
    assert m["iae_e1"] == pytest.approx(4 * 0.5)
    assert m["max_e1"] == pytest.approx(2.0)
    assert m["energy_u1"] == pytest.approx(4 * 0.5)


def test_result_roundtrip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    ref = SquarePulse(period=0.4, start=0.1)
    res = simulate(_linear_plant(), _Const(0.5), reference=ref, t_final=1.0, dt=1e-2)
    res.save(tmp_path)
    back = Result.load(tmp_path / "result.npz")
    assert np.array_equal(back.x, res.x) and np.array_equal(back.parts["const"], res.parts["const"])
    df = res.to_dataframe()
    assert list(df.columns[:4]) == ["t", "x1", "y1", "e1"] and len(df) == 101


def test_square_pulse_values_and_setpoint_derivatives() -> None:
    pulse = SquarePulse(low=-1, high=2, period=2.0, duty=0.25, start=1.0)
    t = np.array([0.0, 0.99, 1.0, 1.49, 1.5, 2.99, 3.0])
    assert pulse.value(t).tolist() == [-1, -1, 2, 2, -1, -1, 2]
    y, dy = pulse.tabulate(np.arange(11) * 0.1, 0.9, 2)
    assert np.all(y[:, 1] == 0) and np.all(dy == 0)


@pytest.mark.parametrize("q", [0.5, 0.9])
def test_l1_caputo_converges_on_a_power(q: float) -> None:
    from math import gamma

    errs = []
    for n in (200, 400, 800):
        t = np.linspace(0.0, 1.0, n + 1)
        exact = 2 / gamma(3 - q) * t ** (2 - q)
        errs.append(np.abs(caputo_l1(t**2, t[1], q) - exact).max())
    slope = np.polyfit(np.log([1 / 200, 1 / 400, 1 / 800]), np.log(errs), 1)[0]
    assert slope > (2 - q) - 0.15


class _Integrator:
    """A sampled plant: an exact discrete integrator y+ = y + dt u (with reset/step)."""

    dt_control = 0.01

    def __init__(self) -> None:
        self.y = np.zeros(1)

    def reset(self) -> np.ndarray:
        self.y = np.array([1.0])
        return self.y.copy()

    def step(self, u: float) -> np.ndarray:
        self.y = self.y + self.dt_control * float(u)
        return self.y.copy()


def test_sampled_plant_tracks_a_reference() -> None:
    def ctrl(t, x, y, dqy):  # type: ignore[no-untyped-def]
        return -5.0 * (x[0] - y[0]), {}

    ref = CallableReference(lambda t: np.zeros_like(t), derivatives="setpoint")
    res = simulate(_Integrator(), ctrl, reference=ref, t_final=1.0, dt=0.01, reference_order=1.0)
    # y_{n+1} = (1 - 5 dt) y_n exactly
    assert np.allclose(res.x[:, 0], 0.95 ** np.arange(101), rtol=1e-12)
    with pytest.raises(ValueError, match="reference_order"):
        simulate(_Integrator(), ctrl, reference=ref, t_final=1.0, dt=0.01)
    with pytest.raises(ValueError, match="steps by"):
        simulate(_Integrator(), ctrl, reference=ref, t_final=1.0, dt=0.02, reference_order=1.0)


# -- the lean loop against a plain one ------------------------------------------------------
def _plain_simulate(plant, controller, master, t_final, dt, noise, seed, memory):  # type: ignore[no-untyped-def]
    """The closed loop written plainly (the numpy stepper, fresh arrays every sample)."""
    from fracsync import FractionalStepper
    from fracsync.sim.loop import _couple

    d = len(plant.x0)
    rhs, orders, delays, _ = _couple(plant.rhs, plant, master, d)
    z0 = np.concatenate([plant.x0, master.x0])
    st = FractionalStepper(rhs, orders, z0, dt=dt, delays=delays, memory=memory, use_jit=False)
    rng = np.random.default_rng(seed)
    n_steps = round(t_final / dt)
    xs, ys, us, parts = [], [], [], {}
    for n in range(n_steps + 1):
        z = st.y
        x, y = z[:d], z[d:]
        f = st.last_derivative
        if f is None:
            dqy = master.rhs(n * dt, y, st.y_delayed[len(plant.delays) :, d:], None)
        else:
            dqy = f[d:]
        meas = x + noise * rng.standard_normal(d)
        u, logged = controller(n * dt, meas, y, dqy)
        xs.append(x)
        ys.append(y)
        us.append(np.atleast_1d(u))
        for k, v in logged.items():
            parts.setdefault(k, []).append(v)
        if n < n_steps:
            st.step(u)
    return np.array(xs), np.array(ys), np.array(us), {k: np.array(v) for k, v in parts.items()}


def _pd(t, x, y, dqy):  # type: ignore[no-untyped-def]
    e = x - y
    u = float(dqy[-1] - 900.0 * e[0] - 30.0 * e[1] - 11.0 * np.tanh(e[1]))
    return u, {"e1": float(e[0]), "both": np.array([e[0], e[1]])}


@pytest.mark.parametrize("memory", ["fast", "exact"])
@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_simulate_equals_a_plain_loop_bitwise(memory: str, noise: float) -> None:
    # Example 1's pair (their compiled rhs when numba is installed) with a Python PD law:
    # the lean loop's Result is the plain loop's, bit for bit.
    from fracsync.systems import DuffingMaster, DuffingSlave

    slave, master = DuffingSlave(), DuffingMaster()
    res = simulate(slave, _pd, master=master, t_final=0.5, dt=1e-3, noise=noise, seed=4,
                   memory=memory)  # fmt: skip
    X, Y, U, parts = _plain_simulate(slave, _pd, master, 0.5, 1e-3, noise, 4, memory)
    assert np.array_equal(res.x, X) and np.array_equal(res.y, Y) and np.array_equal(res.u, U)
    assert res.parts.keys() == parts.keys()
    assert all(np.array_equal(res.parts[k], parts[k]) for k in parts)
    assert res.parts["both"].shape == (501, 2) and res.u.shape == (501, 1)
    assert res.x.flags.c_contiguous and res.y.flags.c_contiguous


def test_simulate_runs_the_compiled_plant_when_there_is_one(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from fracsync._jit import jit_available
    from fracsync.systems import DuffingMaster, DuffingSlave

    if not jit_available():
        pytest.skip("numba is not installed")
    import fracsync.fde.stepper as stepper_mod

    made = []
    original = stepper_mod.FractionalStepper.__init__

    def spy(self, rhs, *a, **k):  # type: ignore[no-untyped-def]
        original(self, rhs, *a, **k)
        made.append(self)

    monkeypatch.setattr(stepper_mod.FractionalStepper, "__init__", spy)
    simulate(DuffingSlave(), _pd, master=DuffingMaster(), t_final=0.01, dt=1e-3)
    assert made[-1]._fused  # one compiled call per step
    simulate(DuffingSlave(), _pd, master=DuffingMaster(), t_final=0.01, dt=1e-3,
             disturbance=lambda t: np.zeros(2))  # fmt: skip
    assert not made[-1]._fused  # a Python disturbance: the Python rhs


def test_non_finite_inputs_are_reported_with_the_partial_result() -> None:
    ref = CallableReference(lambda t: np.zeros_like(t))

    def bad(t, x, y, dqy):  # type: ignore[no-untyped-def]
        return (np.array([1.0, np.nan]) if t > 0.05 else np.array([1.0, 2.0])), {"t": t}

    plant = SimpleNamespace(order=0.9, x0=[1.0, 0.0], delays=[],
                            rhs=lambda t, x, xd, u: -x + np.asarray(u))  # fmt: skip
    with pytest.raises(SimulationDiverged, match=r"non-finite input array\(\[ 1., nan\]\)") as info:
        simulate(plant, bad, reference=ref, t_final=1.0, dt=1e-2)
    part = info.value.partial
    assert info.value.step == 6 and len(part) == 7 and np.isnan(part.u[-1, 1])
    assert part.parts["t"][-1] == pytest.approx(0.06)
    with pytest.raises(SimulationDiverged, match="non-finite input"):
        simulate(_linear_plant(), lambda t, x, y, dqy: (math.inf, {}), reference=ref,
                 t_final=1.0, dt=1e-2)  # fmt: skip


@pytest.mark.reliability(
    tried="a controller returning 1 input to a plant that takes 3",
    happens="SimulationError at sample 0 naming both counts, not a failure after the whole run",
)
def test_an_input_of_another_length_than_the_plant_takes_is_refused_at_once() -> None:
    # Before, a single-input controller on a per-channel plant ran to the end (the stepper
    # fills every input with the one number) and failed only when the Result was labelled.
    from fracsync import SimulationError
    from fracsync.experiments.closedloop import build_system, example_config

    cfg = example_config("example2")
    plant = build_system(cfg["plant"], key="plant")
    master = build_system(cfg["master"], key="master")
    assert plant.n_inputs == 3
    with pytest.raises(
        SimulationError, match=r"returned 1 input\(s\) but the plant takes 3"
    ) as info:
        simulate(plant, lambda t, x, y, dqy: (0.0, {}), master=master, t_final=1.0, dt=1e-3)
    assert info.value.step == 0 and info.value.part == "controller"
    res = simulate(plant, lambda t, x, y, dqy: (np.zeros(3), {}), master=master, t_final=0.01,
                   dt=1e-3)  # fmt: skip
    assert res.u.shape == (11, 3)
