"""Experiment configs: resolution against the shipped base, and errors that name file and key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fracsync import ConfigError
from fracsync.cli import main
from fracsync.experiments.closedloop import (
    build_controller,
    build_system,
    example_config,
    load_toml,
    resolve_config,
    run_closed_loop,
)


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "exp.toml"
    p.write_text(text)
    return p


def test_example1_config_holds_the_papers_numbers() -> None:
    cfg = example_config("example1")
    c = cfg["controller"]
    assert c["K"] == [900.0, 30.0] and c["max_up"] == 10.0 and c["max_eps"] == 1.0
    assert c["f_centers"] == [-10.0, 0.0, 10.0]  # the printed [10, 0, 10] lost a sign
    assert c["f_sigma"] == [5.0, 10.0] and c["f_input_sigma"] == [0.01, 0.1]
    assert c["Np"] == 10 and c["p0"] == 100.0 and c["psi_e_lags"] == [1, 2]
    assert cfg["run"]["dt"] == 1e-3 and cfg["run"]["t_final"] == 10.0
    assert cfg["plant"]["params"]["x0"] == [1.0, -1.0]


def test_overrides_merge_and_convert(tmp_path: Path) -> None:
    p = _write(tmp_path, 'experiment = "example1"\n[run]\nt_final = 1\n[controller]\ngamma = 5\n')
    cfg = resolve_config(load_toml(p), source=str(p))
    assert cfg["run"]["t_final"] == 1.0 and isinstance(cfg["run"]["t_final"], float)
    assert cfg["controller"]["gamma"] == 5.0
    assert cfg["controller"]["K"] == [900.0, 30.0]


@pytest.mark.parametrize(
    ("text", "key", "expect"),
    [
        ("[run]\nt_finale = 1.0\n", "run.t_finale", "unknown key"),
        ("[run]\nt_final = 'ten'\n", "run.t_final", "expected a number"),
        ("[controller]\nuse_up = 1\n", "controller.use_up", "boolean"),
        ("[controller]\nwhat = 1\n", "controller.what", "unknown key"),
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
    bad = dict(cfg["controller"], K=[-1.0, 1.0])
    with pytest.raises(ConfigError, match=r"Matignon|arg"):
        build_controller(bad, master, plant)
    with pytest.raises(ConfigError, match="Np"):
        build_controller(dict(cfg["controller"], Np=0), master, plant)
    with pytest.raises(ConfigError, match="max_up"):
        build_controller(dict(cfg["controller"], max_up=0.0), master, plant)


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
        "[controller]\nuse_up = false\n"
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
    bad.write_text("[controller]\nK = 'fast'\n")
    assert main(["run", str(bad), "--out", str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "controller.K" in err


def test_controller_follows_run_dt_and_refuses_a_different_one(tmp_path: Path) -> None:
    p = _write(tmp_path, "[run]\ndt = 0.0005\n")
    cfg = resolve_config(load_toml(p), source=str(p))
    assert cfg["controller"]["dt"] == 0.0005
    p = _write(tmp_path, "[run]\ndt = 0.0005\n[controller]\ndt = 0.001\n")
    with pytest.raises(ConfigError, match=r"controller\.dt"):
        resolve_config(load_toml(p), source=str(p))


def test_scalar_weight_where_the_base_has_a_matrix(tmp_path: Path) -> None:
    p = _write(tmp_path, "[controller]\nH = 5.0\n")
    assert resolve_config(load_toml(p), source=str(p))["controller"]["H"] == 5.0


def test_printed_forms_of_the_network_from_a_file(tmp_path: Path) -> None:
    text = (
        "[run]\nt_final = 0.05\n[controller]\nfuzzification = 'paper'\nrecurrence = 'paper'\n"
        "normalization = 'paper'\n"
    )
    p = _write(tmp_path, text)
    cfg = resolve_config(load_toml(p), source=str(p))
    res = run_closed_loop(cfg)
    assert np.all(np.isfinite(res.x))
    p = _write(tmp_path, "[controller]\nrecurrence = 'sometimes'\n")
    with pytest.raises(ConfigError, match="recurrence"):
        run_closed_loop(resolve_config(load_toml(p), source=str(p)))


def test_user_module_next_to_the_config_is_importable(tmp_path: Path) -> None:
    sub = tmp_path / "exp"
    sub.mkdir()
    (sub / "nextdoor.py").write_text(
        "from fracsync.systems import DuffingSlave\n"
        "def make(**kw):\n"
        "    return DuffingSlave(**kw)\n"
    )
    p = sub / "exp.toml"
    p.write_text(
        "[run]\nt_final = 0.02\n[plant]\nsystem = 'nextdoor:make'\n[controller]\nuse_up = false\n"
    )
    cfg = resolve_config(load_toml(p), source=str(p))
    assert run_closed_loop(cfg, source=str(p)).x.shape == (21, 2)
