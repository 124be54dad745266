"""simulate() runs the compatibility checks an experiment file meets."""

from __future__ import annotations

import numpy as np
import pytest

from fracsync import simulate
from fracsync.control import ConfigFieldError, ControllerConfig, SynchronizingController
from fracsync.control.saturation import Saturated
from fracsync.sim.references import Sinusoid
from fracsync.systems import DuffingMaster, DuffingSlave


def _ctrl(**changes):
    cfg = ControllerConfig().replace(predictor={"enabled": False}, **changes)
    return SynchronizingController(cfg)


@pytest.mark.reliability(
    tried="simulate() with a controller left at order 0.98 against a 0.95 pair",
    happens="ConfigFieldError on feedback.order before the first sample (as the CLI says)",
)
def test_a_controller_of_another_order_is_refused_before_the_first_sample() -> None:
    ctrl = _ctrl()  # feedback.order 0.98
    with pytest.raises(ConfigFieldError, match=r"feedback.order \(0.98\) must equal") as info:
        simulate(
            DuffingSlave(order=0.95), ctrl, master=DuffingMaster(order=0.95), t_final=0.01, dt=1e-3
        )
    assert info.value.path == "feedback.order"
    # under an actuator limit too, and tracking a reference
    with pytest.raises(ConfigFieldError, match=r"feedback\.order"):
        simulate(DuffingSlave(order=0.95), Saturated(ctrl, 100.0), reference=Sinusoid(),
                 t_final=0.01, dt=1e-3)  # fmt: skip


def test_a_gain_per_state_is_checked_before_the_first_sample() -> None:
    ctrl = _ctrl(feedback={"K": [1000.0, 300.0, 30.0]}, state_dim=3)
    with pytest.raises(ConfigFieldError, match=r"feedback\.K has 3 gains but the slave has 2"):
        simulate(DuffingSlave(), ctrl, master=DuffingMaster(), t_final=0.01, dt=1e-3)
    with pytest.raises(ConfigFieldError, match=r"feedback\.K has 3 gains but the plant has 2"):
        simulate(DuffingSlave(), ctrl, reference=Sinusoid(), t_final=0.01, dt=1e-3)


def test_a_plant_order_outside_the_unit_interval_is_blamed_on_the_plant() -> None:
    class Odd:  # a user's model whose order nothing checked
        order = -0.5

    with pytest.raises(ValueError, match=r"the plant's order must be in \(0, 1\], got -0.5"):
        _ctrl().check_plant(Odd())


def test_a_fitting_controller_runs() -> None:
    res = simulate(DuffingSlave(), _ctrl(), master=DuffingMaster(), t_final=0.01, dt=1e-3)
    assert np.all(np.isfinite(res.u))


def test_a_result_prints_its_shape_not_its_arrays() -> None:
    res = simulate(DuffingSlave(), _ctrl(), master=DuffingMaster(), t_final=0.05, dt=1e-3)
    text = repr(res)
    assert text.startswith("Result(51 samples, t = 0 .. 0.05, states ['x1', 'x2'], inputs ['u1']")
    assert "u_fb" in text and len(text) < 400
    assert "array(" not in text
