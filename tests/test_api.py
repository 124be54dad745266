"""The public face: what a control engineer finds at ``fracsync.`` and that each name works."""

from __future__ import annotations

import doctest

import numpy as np
import pytest

import fracsync
from fracsync import ConfigError


def test_the_top_level_names_are_the_real_objects() -> None:
    from fracsync.experiments import examples
    from fracsync.experiments.compare import run_compare
    from fracsync.experiments.reproduce import reproduce
    from fracsync.systems import catalogue

    assert fracsync.compare is run_compare and fracsync.reproduce is reproduce
    assert fracsync.run_example is examples.run_example
    assert fracsync.load_example is examples.load_example
    assert fracsync.list_systems is catalogue.list_systems
    from fracsync.experiments.deploy import load_controller

    assert fracsync.load_controller is load_controller
    for name in (
        "solve",
        "FractionalStepper",
        "simulate",
        "Result",
        "SynchronizingController",
        "ControllerConfig",
        "get_system",
        "list_systems",
        "list_examples",
        "load_example",
        "run_example",
        "reproduce",
        "compare",
        "load_controller",
    ):
        assert name in fracsync.__all__ and getattr(fracsync, name) is not None


def test_load_example_is_the_shipped_config_and_a_fresh_copy() -> None:
    from fracsync.experiments.closedloop import example_config

    cfg = fracsync.load_example("example2")
    assert cfg == example_config("example2")
    cfg["run"]["t_final"] = -1.0
    assert fracsync.load_example("example2")["run"]["t_final"] == 10.0
    assert set(fracsync.list_examples()) == {"example1", "example2", "example3"}
    with pytest.raises(ConfigError, match="unknown example 'example9'"):
        fracsync.load_example("example9")


def test_run_example_is_the_config_run_with_the_changes() -> None:
    from fracsync.experiments.closedloop import resolve_config, run_closed_loop

    no_up = {"predictor": {"enabled": False}}
    res = fracsync.run_example("example1", {"controller": no_up}, t_final=0.05)
    user = {"experiment": "example1", "run": {"t_final": 0.05}, "controller": no_up}
    ref = run_closed_loop(resolve_config(user))
    assert np.array_equal(res.x, ref.x) and np.array_equal(res.u, ref.u)
    assert res.info["config"]["controller"]["predictor"]["enabled"] is False
    assert res.info["config"]["run"]["t_final"] == 0.05
    # the controller's step follows run.dt, as in a file
    fine = fracsync.run_example("example1", t_final=0.01, dt=5e-4)
    assert fine.info["config"]["controller"]["dt"] == 5e-4 and len(fine) == 21


def test_run_example_refuses_what_a_file_would_refuse() -> None:
    with pytest.raises(ConfigError, match=r"key 'controler': unknown key"):
        fracsync.run_example("example1", {"controler": {"gamma": 1.0}})
    with pytest.raises(ConfigError, match=r"key 'run.t_finale': unknown key"):
        fracsync.run_example("example1", t_finale=1.0)
    with pytest.raises(ConfigError, match=r"key 'controller.predictor.enabled': expected"):
        fracsync.run_example("example1", {"controller": {"predictor": {"enabled": "no"}}})
    with pytest.raises(ConfigError, match="first argument"):
        fracsync.run_example("example1", {"experiment": "example2"})
    with pytest.raises(ConfigError, match="unknown example 'nope'"):
        fracsync.run_example("nope")


def test_the_examples_module_docstrings_run() -> None:
    from fracsync.experiments import examples

    assert doctest.testmod(examples).failed == 0


def test_the_deploy_modules_doctests_pass() -> None:
    from fracsync.experiments import deploy

    result = doctest.testmod(deploy)
    assert result.attempted >= 3 and result.failed == 0


def test_internals_are_out_of_the_packages_all_but_importable() -> None:
    import fracsync.control as control
    import fracsync.sim as sim

    for name in ("PsiInputs", "dynamic_matrix", "predictive_increments", "check_compatible"):
        assert name not in control.__all__ and hasattr(control, name)
    assert control.make_channel_bank is control.channel_bank
    assert "channel_bank" not in control.__all__ and "ChannelBank" in control.__all__
    assert "System" not in sim.__all__ and not hasattr(sim, "System")
    assert {"Plant", "SampledPlant", "MultiSine", "Staircase"} <= set(sim.__all__)
