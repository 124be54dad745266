"""Labels from the systems into a Result: its columns, its plots, its files."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from fracsync.sim import Result, SquarePulse, simulate
from fracsync.systems import ChainSlave, DuffingMaster, DuffingSlave, LiuSlave


def _hold(value: float):  # type: ignore[no-untyped-def]
    def ctrl(t, x, y, dqy):  # type: ignore[no-untyped-def]
        return value, {"k": value}

    return ctrl


def _named_plant() -> ChainSlave:
    return ChainSlave(
        f=lambda t, x, xd: -x[0] - x[1],
        n=2,
        order=0.9,
        x0=(0.5, 0.0),
        state_names=("position", "velocity"),
        input_names=("force",),
    )


def test_default_labels_are_x_y_e_u_and_the_systems_defaults() -> None:
    assert DuffingSlave().state_names == ("x1", "x2") and DuffingSlave().input_names == ("u1",)
    assert LiuSlave().input_names == ("u1", "u2", "u3")
    res = simulate(DuffingSlave(), _hold(0.0), master=DuffingMaster(), t_final=0.02, dt=1e-3)
    assert res.state_names == ("x1", "x2") and res.input_names == ("u1",)
    assert res.reference_names == ("y1", "y2") and res.error_names == ("e1", "e2")
    df = res.to_dataframe()
    assert list(df.columns) == ["t", "x1", "x2", "y1", "y2", "e1", "e2", "u1", "k"]


def test_named_states_and_inputs_label_columns_plots_and_files(tmp_path) -> None:  # type: ignore[no-untyped-def]
    ref = SquarePulse(period=0.4, start=0.1)
    res = simulate(_named_plant(), _hold(0.25), reference=ref, t_final=0.2, dt=1e-2)
    assert res.state_names == ("position", "velocity") and res.input_names == ("force",)
    df = res.to_dataframe()
    assert list(df.columns) == [
        "t",
        "position",
        "velocity",
        "position_ref",
        "velocity_ref",
        "position_err",
        "velocity_err",
        "force",
        "k",
    ]
    assert np.array_equal(df["position_err"].to_numpy(), res.e[:, 0])
    assert np.array_equal(df["force"].to_numpy(), res.u[:, 0])
    # the plots are labelled by name
    fig = res.plot()
    assert [ax.get_ylabel() for ax in fig.axes] == ["position", "velocity"]
    fig = res.plot("errors")
    assert [ax.get_ylabel() for ax in fig.axes] == ["position_err", "velocity_err"]
    fig = res.plot("control", parts=[])
    assert fig.axes[0].get_ylabel() == "force"
    fig = res.plot("tracking", component=1)
    assert fig.axes[0].get_ylabel() == "velocity"
    # and saved with it
    res.save(tmp_path)
    back = Result.load(tmp_path / "result.npz")
    assert back.state_names == res.state_names and back.input_names == res.input_names


def test_default_plot_labels_keep_the_papers_math() -> None:
    res = simulate(DuffingSlave(), _hold(0.0), master=DuffingMaster(), t_final=0.02, dt=1e-3)
    fig = res.plot()
    assert [ax.get_ylabel() for ax in fig.axes] == ["$x_{1}$", "$x_{2}$"]
    assert fig.axes[0].get_legend_handles_labels()[1] == ["master $y_{1}$", "slave $x_{1}$"]
    assert res.plot("control").axes[0].get_ylabel() == "$u$"
    with pytest.raises(ValueError, match="kind must be one of 'states'"):
        res.plot("phase")


def test_sampled_plant_labels_its_measurement_and_input() -> None:
    from fracsync.systems import eha_plant

    plant = eha_plant()
    res = simulate(
        plant, _hold(0.0), reference=SquarePulse(), t_final=0.005, dt=1e-3, reference_order=1.0
    )
    assert res.state_names == ("position", "velocity") and res.input_names == ("voltage",)
    assert list(res.to_dataframe().columns)[:3] == ["t", "position", "velocity"]


def test_bad_labels_are_refused_before_the_run() -> None:
    with pytest.raises(ValueError, match="state_names must be 2 distinct non-empty names"):
        ChainSlave(f=lambda t, x, xd: 0.0, state_names=("p",))
    with pytest.raises(ValueError, match="input_names must be 1 distinct"):
        ChainSlave(f=lambda t, x, xd: 0.0, input_names=("a", "b"))
    calls: list[float] = []

    def ctrl(t, x, y, dqy):  # type: ignore[no-untyped-def]
        calls.append(t)
        return 0.0, {}

    plant = SimpleNamespace(
        order=0.8, x0=[1.0], delays=[], rhs=lambda t, x, xd, u: -x, state_names=("a", "b")
    )
    with pytest.raises(ValueError, match=r"plant\.state_names must be 1 distinct"):
        simulate(plant, ctrl, reference=SquarePulse(), t_final=0.1, dt=0.01)
    assert calls == []  # refused before the controller ran
    with pytest.raises(ValueError, match="state_names must be 1 distinct"):
        Result(np.zeros(2), np.zeros((2, 1)), np.zeros((2, 1)), np.zeros((2, 1)), state_names=())
