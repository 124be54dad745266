"""Experiment configs: resolution against the shipped base, and errors that name file and key."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fracsync import ConfigError
from fracsync.cli import main
from fracsync.control import ControllerConfig
from fracsync.control.config import MOVED
from fracsync.experiments.closedloop import (
    _controller_fields,
    build_closed_loop,
    build_controller,
    build_system,
    example_config,
    load_toml,
    resolve_config,
    run_closed_loop,
)
from fracsync.experiments.config import network_preset
from fracsync.experiments.registry import merge_config, set_path

DATA = Path(__file__).parent / "data"


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "exp.toml"
    p.write_text(text)
    return p


def test_example1_config_holds_the_papers_numbers() -> None:
    cfg = example_config("example1")
    c = cfg["controller"]
    net, printed = c["estimator"]["network"], c["predictor"]["printed"]
    assert c["feedback"]["K"] == [900.0, 30.0] and c["predictor"]["max_up"] == 10.0
    assert c["compensator"]["max_eps"] == 1.0
    assert net["centers"] == [-10.0, 0.0, 10.0]  # the printed [10, 0, 10] lost a sign
    assert net["sigma"] == [5.0, 10.0] and net["input_sigma"] == [0.01, 0.1]
    assert printed["Np"] == 10 and printed["p0"] == 100.0 and printed["e_lags"] == [1, 2]
    assert cfg["run"]["dt"] == 1e-3 and cfg["run"]["t_final"] == 10.0
    assert cfg["plant"]["params"]["x0"] == [1.0, -1.0]


def test_overrides_merge_and_convert(tmp_path: Path) -> None:
    text = 'experiment = "example1"\n[run]\nt_final = 1\n[controller.estimator]\ngamma = 5\n'
    p = _write(tmp_path, text)
    cfg = resolve_config(load_toml(p), source=str(p))
    assert cfg["run"]["t_final"] == 1.0 and isinstance(cfg["run"]["t_final"], float)
    assert cfg["controller"]["estimator"]["gamma"] == 5.0
    assert cfg["controller"]["estimator"]["memory"] == "fast"  # the rest of the table is kept
    assert cfg["controller"]["feedback"]["K"] == [900.0, 30.0]


@pytest.mark.parametrize(
    ("text", "key", "expect"),
    [
        ("[run]\nt_finale = 1.0\n", "run.t_finale", "unknown key"),
        ("[run]\nt_final = 'ten'\n", "run.t_final", "expected a number"),
        ("[controller.predictor]\nenabled = 1\n", "controller.predictor.enabled", "boolean"),
        ("[controller]\nwhat = 1\n", "controller.what", "unknown key"),
        (
            "[controller.estimator.network]\nsigmas = [1.0, 2.0]\n",
            "controller.estimator.network.sigmas",
            "unknown key; expected one of: centers, fuzzification, fuzzifier, input_sigma",
        ),
        (
            "[controller.predictor.printed]\nNp = 2.5\n",
            "controller.predictor.printed.Np",
            "expected an integer",
        ),
        ("[controller]\nfeedback = 3\n", "controller.feedback", "expected a table"),
        ("[controller]\ngamma = 1.0\n", "controller.gamma", "moved to controller.estimator.gamma"),
        ("[controller]\nuse_up = false\n", "controller.use_up", "to controller.predictor.enabled"),
        (
            "[controller]\nnetwork = 'type1'\n",
            "controller.network",
            "moved to controller.estimator.network.kind and "
            "controller.predictor.printed.network.kind and "
            "controller.predictor.working.network.kind",
        ),
        (
            "[controller]\ncompensator = 'sign'\n",
            "controller.compensator",
            "moved to controller.compensator.kind",
        ),
        ("[controller]\nwp_effort = 1.0\n", "controller.wp_effort", "predictor.working.effort"),
        ("experiment = 'example9'\n", "experiment", "unknown example"),
        ("run = 3\n", "run", "expected a table"),
    ],
)
def test_bad_config_names_file_key_and_expectation(
    tmp_path: Path, text: str, key: str, expect: str
) -> None:
    p = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        resolve_config(load_toml(p), source=str(p))
    msg = str(info.value)
    assert str(p) in msg and repr(key) in msg and expect in msg


def test_toml_syntax_error_names_the_file(tmp_path: Path) -> None:
    p = _write(tmp_path, "[run\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_toml(p)


def test_bad_system_parameter_and_bad_gain_are_config_errors() -> None:
    with pytest.raises(ConfigError, match=r"plant\.params"):
        build_system({"system": "duffing_slave", "params": {"nope": 1}}, key="plant")
    cfg = example_config("example1")
    master = build_system(cfg["master"], key="master")
    plant = build_system(cfg["plant"])
    for changes, key, what in (
        ({"feedback": {"K": [-1.0, 1.0]}}, "controller.feedback.K", "violates Matignon's"),
        ({"predictor": {"printed": {"Np": 0}}}, "controller.predictor.printed.Np", "must be"),
        ({"predictor": {"max_up": 0.0}}, "controller.predictor.max_up", "must be a positive"),
        ({"feedback": {"H": [[1.0, 0.0], [0.0, -1.0]]}}, "controller.feedback.H", "positive"),
        ({"gamma": 1.0}, "controller.gamma", "moved to controller.estimator.gamma"),
        # unset by default (None: any type passes the file check), checked when it is built
        ({"predictor": {"working": {"Np": 2.5}}}, "controller.predictor.working.Np", "integer"),
    ):
        bad = merge_config(cfg["controller"], changes)
        with pytest.raises(ConfigError) as info:
            build_controller(bad, master, plant, source="exp.toml")
        assert str(info.value).startswith(f"exp.toml: key '{key}': ") and what in str(info.value)


def test_dimension_mismatch_between_master_slave_and_controller() -> None:
    cfg = example_config("example1")
    master = build_system({"system": "example2_master"}, key="master")
    plant = build_system(cfg["plant"])
    with pytest.raises(ConfigError, match="states"):
        build_controller(cfg["controller"], master, plant)


def test_user_system_by_module_attribute(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    mod = tmp_path / "myplant.py"
    mod.write_text(
        "import numpy as np\n"
        "from dataclasses import dataclass\n"
        "@dataclass(frozen=True)\n"
        "class Plant:\n"
        "    gain: float = 1.0\n"
        "    order: float = 0.98\n"
        "    delays: tuple = (0.001,)\n"
        "    x0: tuple = (1.0, -1.0)\n"
        "    dim: int = 2\n"
        "    structure: str = 'chain'\n"
        "    def rhs(self, t, x, xd, u=None):\n"
        "        return np.array([x[1], -self.gain * x[0] + (0.0 if u is None else float(u))])\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    text = (
        "[run]\nt_final = 0.2\n[plant]\nsystem = 'myplant:Plant'\n[plant.params]\ngain = 2.0\n"
        "[controller.predictor]\nenabled = false\n"
    )
    p = _write(tmp_path, text)
    cfg = resolve_config(load_toml(p), source=str(p))
    res = run_closed_loop(cfg)
    assert res.x.shape == (201, 2) and np.all(np.isfinite(res.x))


def test_cli_run_writes_outputs_and_reports_bad_files(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    good = _write(tmp_path, "[run]\nt_final = 0.05\n")
    out = tmp_path / "out"
    assert main(["run", str(good), "--out", str(out), "--no-figures"]) == 0
    for name in ("result.npz", "result.json", "metrics.json", "config.toml"):
        assert (out / name).exists()
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller.feedback]\nK = 'fast'\n")
    assert main(["run", str(bad), "--out", str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "controller.feedback.K" in err
    # a check made when the run starts (Matignon's condition) names the file and the key too
    bad.write_text("[controller.feedback]\nK = [900.0, -30.0]\n")
    assert main(["run", str(bad), "--out", str(tmp_path / "o3")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml: key 'controller.feedback.K': violates Matignon's condition" in err
    assert not (tmp_path / "o3").exists()


def test_controller_follows_run_dt_and_refuses_a_different_one(tmp_path: Path) -> None:
    p = _write(tmp_path, "[run]\ndt = 0.0005\n")
    cfg = resolve_config(load_toml(p), source=str(p))
    assert cfg["controller"]["dt"] == 0.0005
    p = _write(tmp_path, "[run]\ndt = 0.0005\n[controller]\ndt = 0.001\n")
    with pytest.raises(ConfigError, match=r"controller\.dt"):
        resolve_config(load_toml(p), source=str(p))


def test_scalar_weight_where_the_base_has_a_matrix(tmp_path: Path) -> None:
    p = _write(tmp_path, "[controller.feedback]\nH = 5.0\n")
    assert resolve_config(load_toml(p), source=str(p))["controller"]["feedback"]["H"] == 5.0


def test_printed_forms_of_the_network_from_a_file(tmp_path: Path) -> None:
    text = (
        "[run]\nt_final = 0.05\n[controller.estimator.network]\nfuzzification = 'paper'\n"
        "recurrence = 'paper'\nnormalization = 'paper'\n"
    )
    p = _write(tmp_path, text)
    cfg = resolve_config(load_toml(p), source=str(p))
    res = run_closed_loop(cfg)
    assert np.all(np.isfinite(res.x))
    p = _write(tmp_path, "[controller.estimator.network]\nrecurrence = 'sometimes'\n")
    with pytest.raises(ConfigError, match=r"controller\.estimator\.network\.recurrence"):
        run_closed_loop(resolve_config(load_toml(p), source=str(p)))


def test_user_module_next_to_the_config_is_importable(tmp_path: Path) -> None:
    sub = tmp_path / "exp"
    sub.mkdir()
    (sub / "nextdoor.py").write_text(
        "from fracsync.systems import DuffingSlave, system_factory\n"
        "@system_factory\n"
        "def make(**kw):\n"
        "    return DuffingSlave(**kw)\n"
    )
    p = sub / "exp.toml"
    p.write_text(
        "[run]\nt_final = 0.02\n[plant]\nsystem = 'nextdoor:make'\n"
        "[controller.predictor]\nenabled = false\n"
    )
    cfg = resolve_config(load_toml(p), source=str(p))
    assert run_closed_loop(cfg, source=str(p)).x.shape == (21, 2)


def _nested(flat: dict[str, Any]) -> dict[str, Any]:
    """A 0.x flat [controller] table in today's layout, by MOVED (independent of the loader)."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        for path in MOVED[key].split(" and ") if key in MOVED else [key]:
            set_path(out, path, value)
    return out


@pytest.mark.parametrize("name", ["example1", "example2", "example3"])
def test_shipped_controllers_are_the_0x_ones_field_for_field(name: str) -> None:
    """example_config -> resolve -> ControllerConfig gives 0.x's controller of each example,
    once the paper's estimator is put back (0.x shipped the network; examples 1 and 2 now ship
    the time-delay estimate, and the network preset restores what they had, field for field)."""
    old = tomllib.loads((DATA / "controller_0x.toml").read_text())[name]
    assert not set(old) - set(MOVED) - {"kind", "dt", "channel", "state_dim"}
    resolved = resolve_config({"experiment": name, **network_preset(name)})["controller"]
    resolved["estimator"].pop("tde")  # the time-delay estimate's settings: unused by a network
    assert resolved["kind"] == old.pop("kind")
    new_cfg = ControllerConfig.from_dict(_controller_fields(dict(resolved, kind=None)))
    old_cfg = ControllerConfig.from_dict(_controller_fields(_nested(old)))
    assert new_cfg == old_cfg
    # and the old table itself is refused, naming a new place
    with pytest.raises(ConfigError, match=r"moved to controller\."):
        resolve_config({"experiment": name, "controller": old})


def test_old_flat_names_are_refused_in_python_naming_the_new_place() -> None:
    with pytest.raises(ValueError, match=r"^gamma: moved to estimator\.gamma$"):
        ControllerConfig(gamma=1.0)  # type: ignore[call-arg]
    with pytest.raises(ValueError, match=r"^use_up: moved to predictor\.enabled$"):
        ControllerConfig().replace(use_up=False)
    with pytest.raises(ValueError, match=r"^wp_horizon: moved to predictor\.working\.Np$"):
        ControllerConfig.from_dict({"wp_horizon": 5})
    with pytest.raises(ValueError, match=r"^compensator: moved to compensator\.kind"):
        ControllerConfig(compensator="sign")  # type: ignore[arg-type]
    assert set(MOVED) >= {"K", "gamma", "f_centers", "uc_width", "psi_e_scale", "wp_effort"}


def test_every_controller_field_is_a_key_of_the_file_with_its_type(tmp_path: Path) -> None:
    """The file's [controller] schema is the dataclass tree: each default passes at its key,
    and a value of another type is refused naming that key."""
    from fracsync.control.config import declared_defaults
    from fracsync.experiments._schema import check_file
    from fracsync.experiments.registry import iter_leaves

    leaves = list(iter_leaves(declared_defaults()))
    assert len(leaves) > 50
    for path, default in leaves:
        if default is None:
            continue
        over: dict[str, Any] = {}
        set_path(over, path, default)
        assert check_file({"controller": over}, "f.toml") == {"controller": over}, path
        wrong = "text" if not isinstance(default, str) else 1.5
        set_path(over, path, wrong)
        with pytest.raises(ConfigError, match=rf"^f\.toml: key 'controller\.{path}': expected "):
            check_file({"controller": over}, "f.toml")


@pytest.mark.reliability(
    tried='plant.system = "os:system" with params.command = "touch FILE" (or builtins:eval, an '
    "unmarked function, a class that is no model) in a config",
    happens="ConfigError on plant.system (exit 2) while the config is checked: nothing named is "
    "called, no command runs; a model class, a model instance or a function marked "
    "@system_factory is accepted",
)
@pytest.mark.parametrize("name", ["os:system", "builtins:eval", "shady:make", "shady:Touch"])
def test_a_config_calls_only_models_and_marked_factories(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    from fracsync.cli import main

    touched = tmp_path / "touched"
    (tmp_path / "shady.py").write_text(
        "from pathlib import Path\n"
        "def make(**kw):\n"
        f"    Path({str(touched)!r}).touch()\n"
        "class Touch:\n"
        "    def __init__(self, **kw):\n"
        f"        Path({str(touched)!r}).touch()\n"
    )
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        f"[run]\nt_final = 0.02\n[plant]\nsystem = {name!r}\n"
        f"[plant.params]\ncommand = 'touch {touched}'\n"
    )
    assert main(["run", str(cfg), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert f"c.toml: key 'plant.system': {name!r} is a" in err and "not called" in err, err
    assert not touched.exists() and not (tmp_path / "out").exists()


def test_a_reference_function_of_a_config_must_be_marked(tmp_path: Path) -> None:
    (tmp_path / "refs.py").write_text(
        "import numpy as np\n"
        "from fracsync.sim import reference_function\n"
        "@reference_function\n"
        "def zero(t):\n"
        "    return np.zeros_like(t)\n"
        "def plain(t):\n"
        "    raise AssertionError('called')\n"
    )
    cfg = tmp_path / "c.toml"
    for kind, ok in (("refs:zero", True), ("refs:plain", False), ("os:system", False)):
        cfg.write_text(f"[run]\nt_final = 0.02\n[reference]\nkind = {kind!r}\n")
        resolved = resolve_config(load_toml(cfg), source=str(cfg))
        if ok:
            assert build_closed_loop(resolved, source=str(cfg)).reference is not None
            continue
        with pytest.raises(ConfigError, match=r"key 'reference\.kind'.*not called"):
            build_closed_loop(resolved, source=str(cfg))
