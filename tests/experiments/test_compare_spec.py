"""Compare specs: what they mean (draws, seeds, configs) and how bad ones are refused."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fracsync import ConfigError
from fracsync.experiments.compare import load_compare_spec

TOY = """
base = "toy_relaxation"
root_seed = 3
[common]
t_final = 0.2
noise = 0.5
[variants.slow]
lam = 1.0
[variants.fast]
lam = 3.0
[population]
n = 4
y0 = { uniform = [0.5, 2.0] }
"""

EX1 = """
base = "example1"
root_seed = 1
window = [0.02, 0.05]
[common.run]
t_final = 0.05
[common.controller]
estimator.kind = "network"
feedback.H = [[1000.0, 0.0], [0.0, 1.0]]
[variants.t2]
controller = { predictor.enabled = false }
[variants.t1]
controller = { predictor.enabled = false, estimator.network.kind = "type1" }
[population]
n = 2
"plant.params.x0" = { uniform = [[-0.5, 0.5], [-1.0, 1.0]] }
"""


def _refused(write_spec: Any, text: str, key: str, *expected: str) -> None:
    path = write_spec(text)
    with pytest.raises(ConfigError) as info:
        load_compare_spec(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: key {key!r}: "), msg
    for part in expected:
        assert re.search(part, msg), (part, msg)


def test_toy_spec_draws_and_seeds(write_spec: Any) -> None:
    spec = load_compare_spec(write_spec(TOY))
    assert spec.experiment == "fracsync.experiments.toy:toy_relaxation" and not spec.closed_loop
    assert [c.claim for c in spec.comparisons] == ["fast vs slow"]
    points = spec.points()
    assert len(points) == 8
    # draws outer, variants inner; the same drawn value and the same seed for both variants
    for j in range(4):
        a, b = points[2 * j], points[2 * j + 1]
        assert (a.params["variant"], b.params["variant"]) == ("slow", "fast")
        assert a.params["y0"] == b.params["y0"] == a.config["y0"] == spec.draw(j)["y0"]
        assert a.seed.spawn_key == b.seed.spawn_key == (j, 1)
        assert a.config["lam"] == 1.0 and b.config["lam"] == 3.0 and a.config["t_final"] == 0.2
    # a draw depends on (root_seed, j) only
    rng = np.random.default_rng(np.random.SeedSequence(3, spawn_key=(2, 0)))
    assert spec.draw(2)["y0"] == float(rng.uniform(0.5, 2.0))
    bigger = load_compare_spec(write_spec(TOY.replace("n = 4", "n = 9"), "big.toml"))
    assert [bigger.draw(j) for j in range(4)] == [spec.draw(j) for j in range(4)]
    assert {p.run_id for p in points} <= {p.run_id for p in bigger.points()}


def test_identical_variants_share_their_runs(write_spec: Any) -> None:
    spec = load_compare_spec(write_spec(TOY.replace("lam = 3.0", "lam = 1.0")))
    assert len(spec.points()) == 4
    ids = spec.run_ids()
    assert all(ids[(0, "slow", j)] == ids[(0, "fast", j)] for j in range(4))


def test_closed_loop_spec_resolves_variants_and_states_knowledge(write_spec: Any) -> None:
    text = (
        EX1
        + """
[variants.smc]
controller = { kind = "sliding_mode" }
run = { u_max = 900.0 }
[variants.hps_like]
knows = "what I say"
label = "mine"
controller = { kind = "ideal_estimator" }
"""
    )
    spec = load_compare_spec(write_spec(text))
    assert spec.closed_loop and spec.window == (0.02, 0.05)
    cfg = spec.run_config("t1", 1, {})
    assert cfg["window"] == [0.02, 0.05]
    assert cfg["config"]["controller"]["estimator"]["network"]["kind"] == "type1"
    assert cfg["config"]["plant"]["params"]["x0"] == spec.draw(1)["plant.params.x0"]
    assert cfg["config"]["master"]["params"]["x0"] == [0.0, 0.0]  # not drawn: the base's
    assert "learned online" in spec.knows["t2"]
    assert "fuzzy sliding mode" in spec.knows["smc"] and "|u| <= 900.0" in spec.knows["smc"]
    assert spec.knows["hps_like"] == "what I say" and spec.labels["hps_like"] == "mine"
    assert "plant.params.x0 ~ U[-0.5, 0.5] x [-1, 1]" in spec.describe_population()


def test_default_window_and_grid_strata(write_spec: Any) -> None:
    text = (
        EX1.replace("window = [0.02, 0.05]\n", "")
        + '[population.grid]\n"run.noise" = [0.0, 0.01]\n'
    )
    # the default window is [run.settle_time, run.t_final]: 2 s is after this horizon
    _refused(write_spec, text, "window", "settle_time", "expected window")
    spec = load_compare_spec(
        write_spec(text.replace("t_final = 0.05", "t_final = 0.05\nsettle_time = 0.03"))
    )
    assert spec.window == (0.03, 0.05)
    assert spec.strata == [{"run.noise": 0.0}, {"run.noise": 0.01}]
    assert len(spec.points()) == 2 * 2 * 2
    assert spec.run_config("t2", 0, {"run.noise": 0.01})["config"]["run"]["noise"] == 0.01


@pytest.mark.parametrize(
    ("text", "key", "expected"),
    [
        ("bogus = 1\n" + TOY, "bogus", ["unknown key; expected one of: base, common, comparisons"]),
        (TOY.replace('base = "toy_relaxation"', ""), "base", ["expected an example"]),
        (TOY.replace("root_seed = 3", "root_seed = -1"), "root_seed", ["integer >= 0"]),
        (TOY.replace('base = "toy_relaxation"', 'base = "nope"'), "base", ["unknown experiment"]),
        (TOY.replace("lam = 3.0", "lamb = 3.0"), "variants.fast.lamb", ["unknown parameter"]),
        (TOY.replace("lam = 3.0", 'lam = "x"'), "variants.fast.lam", ["expected a number"]),
        (TOY.replace("t_final = 0.2", "t_final = true"), "common.t_final", ["a number"]),
        (TOY.replace("n = 4", "n = 0"), "population.n", ["integer >= 1"]),
        (
            TOY.replace("uniform = [0.5, 2.0]", "normal = [0, 1]"),
            "population.y0",
            ["one distribution"],
        ),
        (TOY.replace("uniform = [0.5, 2.0]", "uniform = [2.0, 0.5]"), "population.y0", ["a <= b"]),
        (TOY.replace("y0 = {", "y9 = {"), "population.y9", ["unknown parameter 'y9'"]),
        (
            TOY.replace("lam = 3.0", "lam = 3.0\ny0 = 1.0"),
            "variants.fast.y0",
            ["drawn by the population"],
        ),
        ("window = [0.0, 0.1]\n" + TOY, "window", ["only a closed-loop base"]),
        (
            TOY + '[[comparisons]]\na = "slow"\nb = "quick"\n',
            "comparisons[0].b",
            ["expected the name of a variant"],
        ),
        (
            TOY + '[[comparisons]]\na = "slow"\nb = "fast"\nc = 1\n',
            "comparisons[0].c",
            ["unknown key"],
        ),
        ("metrics = []\n" + TOY, "metrics", ["at least one"]),
        ("level = 95\n" + TOY, "level", ["in \\(0, 1\\)"]),
        (TOY.replace("[variants.fast]\nlam = 3.0\n", ""), "variants", ["at least two variants"]),
        (TOY + "[variants.odd]\nknows = 3\n", "variants.odd.knows", ["expected a string"]),
    ],
)
def test_bad_toy_specs_are_refused(
    write_spec: Any, text: str, key: str, expected: list[str]
) -> None:
    _refused(write_spec, text, key, *expected)


@pytest.mark.parametrize(
    ("text", "key", "expected"),
    [
        (
            EX1.replace('network.kind = "type1"', 'netwrk.kind = "type1"'),
            "variants.t1.controller.estimator.netwrk",
            ["unknown key; expected one of"],
        ),
        (EX1.replace("t_final = 0.05", "t_final = 1"), "window", []),  # int -> float is fine
        (
            EX1.replace("window = [0.02, 0.05]", "window = [0.02, 0.5]"),
            "window",
            ["after the horizon"],
        ),
        (EX1.replace("window = [0.02, 0.05]", "window = [0.05, 0.02]"), "window", ["t0 < t1"]),
        (
            EX1.replace("[[-0.5, 0.5], [-1.0, 1.0]]", "[[-0.5, 0.5]]"),
            "population.plant.params.x0",
            ["a box", "2 pairs"],
        ),
        (
            EX1.replace('"plant.params.x0"', '"plant.params.x9"'),
            "population.plant.params.x9",
            ["unknown parameter"],
        ),
        (
            EX1 + "[variants.bad]\ncontroller = { feedback.K = [-900.0, 30.0] }\n",
            "variants.bad.controller.feedback.K",
            ["Matignon|Hurwitz|positive|eig"],
        ),
        (
            EX1 + "[variants.bad]\nrun = { u_max = -1.0 }\n",
            "variants.bad.run.u_max",
            ["u_max must be > 0"],
        ),
        (
            EX1
            + '[variants.bad]\ncontroller = { kind = "sliding_mode" }\n'
            + 'baseline = { model = "none" }\n',
            "variants.bad.baseline.model",
            ["only the model-based baseline"],
        ),
        (
            EX1.replace("[common.run]", "[common.runn]"),
            "common.runn",
            ["unknown key"],
        ),
    ],
)
def test_bad_closed_loop_specs_are_refused(
    write_spec: Any, text: str, key: str, expected: list[str]
) -> None:
    if not expected:  # a spec that must load
        load_compare_spec(write_spec(text.replace("window = [0.02, 0.05]", "window = [0.02, 0.5]")))
        return
    _refused(write_spec, text, key, *expected)


def test_unreadable_files_and_the_base_file(write_spec: Any, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_compare_spec(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_compare_spec(write_spec("base = \n"))
    (tmp_path / "loop.toml").write_text('experiment = "example1"\n[run]\nt_final = 0.05\n')
    spec = load_compare_spec(write_spec(EX1.replace('"example1"', '"loop.toml"')))
    assert spec.closed_loop and spec.run_config("t2", 0, {})["config"]["run"]["t_final"] == 0.05
    _refused(write_spec, EX1.replace('"example1"', '"nothere.toml"'), "base", "file not found")


def test_the_shipped_specs_load(monkeypatch: pytest.MonkeyPatch) -> None:
    from importlib import resources

    root = Path(__file__).resolve().parents[2]
    monkeypatch.syspath_prepend(str(root / "docs" / "examples"))
    folder = resources.files("fracsync.experiments").joinpath("data", "compare")
    paths = [Path(str(p)) for p in folder.iterdir() if p.name.endswith(".toml")]
    paths.append(root / "docs" / "examples" / "compare_tutorial_compensator.toml")
    assert len(paths) >= 7
    for path in paths:
        spec = load_compare_spec(path)
        assert spec.closed_loop and spec.window is not None and spec.n >= 6, path
        text = path.read_text()
        assert "fracsync compare" in text.split("\n\n")[0], f"{path}: no command in its header"
        # held-out and tuning populations are different draws of the same kind
        assert spec.root_seed == (101 if "tuning" in path.name else 2), path


@pytest.mark.reliability(
    tried="a compare spec whose [population.grid] has gamma = -1 as its second stratum",
    happens="refused when the spec is read (every variant built on every stratum and draw), "
    "naming the grid's key and the value; only the first stratum was built",
)
def test_every_stratum_and_draw_is_built_before_any_run() -> None:
    spec = {
        "base": "example1",
        "root_seed": 0,
        "window": [0.01, 0.05],
        "common": {"run": {"t_final": 0.05}},
        "variants": {"a": {}},
        "population": {"n": 2, "grid": {"controller.estimator.gamma": [1e6, -1.0]}},
        "comparisons": [{"a": "a", "b": "a"}],
    }
    with pytest.raises(ConfigError) as info:
        load_compare_spec(spec)
    assert "key 'population.grid.controller.estimator.gamma': value -1.0: must be" in str(
        info.value
    )
