"""Quick checks of the solver against closed forms (full convergence studies: test_convergence)."""

from __future__ import annotations

import numpy as np
import pytest

from fracsync import FractionalStepper, SimulationDiverged, solve


def test_relaxation_value_from_reference() -> None:
    # relaxation D^q y = -lam y, y = E_q(-lam t^q): q = 0.6, lam = 1, t = 10
    sol = solve(lambda t, y, yd: -y, 0.6, [1.0], t_final=10.0, dt=1e-3)
    assert abs(sol.y[-1, 0] - 0.12011304499569668563) < 1e-7
    assert sol.t.shape == (10001,) and sol.y.shape == (10001, 1)


def test_order_one_is_heun() -> None:
    dt = 0.1
    sol = solve(lambda t, y, yd: -y, 1.0, [1.0], t_final=1.0, dt=dt)
    # Heun on y' = -y: y_{n+1} = y_n (1 - h + h^2/2)
    assert np.allclose(sol.y[:, 0], (1 - dt + dt**2 / 2) ** np.arange(11), rtol=1e-14)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_divergence_is_reported_with_partial_result() -> None:
    with pytest.raises(SimulationDiverged) as info:
        solve(lambda t, y, yd: y**3, 0.9, [1.0], t_final=5.0, dt=1e-2)
    exc = info.value
    assert isinstance(exc, RuntimeError)
    assert exc.step > 1 and exc.time == pytest.approx(exc.step * 1e-2)
    assert len(exc.partial) == exc.step
    assert np.all(np.isfinite(exc.partial.y))


def test_stepper_with_constant_input_equals_solve() -> None:
    st = FractionalStepper(lambda t, y, yd, u: -y + u, 0.7, [1.0], dt=1e-2, delays=[0.05])
    for _ in range(200):
        st.step(0.3)
    ref = solve(lambda t, y, yd: -y + 0.3, 0.7, [1.0], t_final=2.0, dt=1e-2, delays=[0.05])
    assert np.array_equal(st.trajectory.y, ref.y)
