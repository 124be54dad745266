"""Sweep specs: validation (ConfigError naming file, key and expectation) and point order."""

from __future__ import annotations

import itertools
from pathlib import Path

import _sweep_helpers  # noqa: F401  (registers "sweep_probe")
import numpy as np
import pytest

from fracsync import ConfigError
from fracsync.experiments import RunOutput, get_experiment, register_experiment
from fracsync.experiments.sweep import load_spec, run_sweep

GOOD = """
experiment = "toy_relaxation"
root_seed = 2024
[base]
t_final = 0.2
[grid]
"tau" = [0.01, 0.05, 0.1]
"order" = [0.6, 0.9]
[random]
n = 2
"noise" = { uniform = [0.0, 0.1] }
[repeat]
seeds = 2
"""


def test_points_follow_the_documented_order(write_spec) -> None:
    spec = load_spec(write_spec(GOOD))
    points = spec.points()
    assert spec.n_runs == len(points) == 3 * 2 * 2 * 2
    assert spec.parameters == ("tau", "order", "noise")
    # random samples: default_rng(root_seed), n draws per parameter in spec order
    noise = np.random.default_rng(2024).uniform(0.0, 0.1, 2).tolist()
    expected = [
        (tau, order, nz, k)
        for tau, order in itertools.product([0.01, 0.05, 0.1], [0.6, 0.9])
        for nz in noise
        for k in range(2)
    ]
    got = [(p.params["tau"], p.params["order"], p.params["noise"], p.repeat) for p in points]
    assert got == expected
    assert [p.index for p in points] == list(range(24))
    assert all(p.config["t_final"] == 0.2 and p.config["lam"] == 1.0 for p in points)
    assert all(p.config["tau"] == p.params["tau"] for p in points)


def test_run_i_seed_is_the_ith_spawned_child(write_spec) -> None:
    points = load_spec(write_spec(GOOD)).points()
    children = np.random.SeedSequence(2024).spawn(len(points))
    for p, child in zip(points, children, strict=True):
        assert np.array_equal(p.seed.generate_state(4), child.generate_state(4))
    assert len({tuple(p.seed.generate_state(2)) for p in points}) == len(points)


def test_run_ids_are_stable_and_unique(write_spec) -> None:
    a = [p.run_id for p in load_spec(write_spec(GOOD)).points()]
    b = [p.run_id for p in load_spec(write_spec(GOOD, "copy.toml")).points()]
    assert a == b and len(set(a)) == len(a)
    changed = load_spec(write_spec(GOOD.replace("t_final = 0.2", "t_final = 0.3"), "c.toml"))
    assert not set(a) & {p.run_id for p in changed.points()}


def test_dict_spec_nested_tables_and_type_coercion() -> None:
    spec = load_spec(
        {
            "experiment": "sweep_probe",
            "root_seed": 1,
            "base": {"sub": {"k": 3}, "n": 4},  # an int for a float parameter is a float
            "grid": {"sub": {"deep": {"m": [1, 2]}}, "weights": [[1.0], [2, 3]]},
            "random": {"n": 3, "x": {"integers": [0, 5]}, "label": {"choice": ["p", "q"]}},
        }
    )
    assert spec.base == {"sub": {"k": 3.0}, "n": 4}
    assert isinstance(spec.base["sub"]["k"], float)
    assert spec.parameters == ("sub.deep.m", "weights", "x", "label")
    pts = spec.points()
    assert len(pts) == 2 * 2 * 3
    assert all(isinstance(p.params["x"], float) and 0 <= p.params["x"] <= 5 for p in pts)
    assert {p.params["label"] for p in pts} <= {"p", "q"}
    assert pts[0].config["sub"] == {"k": 3.0, "deep": {"m": 1}}
    assert spec.text.startswith('experiment = "sweep_probe"')


def test_only_repeats_and_plain_base_runs() -> None:
    spec = load_spec({"experiment": "toy_relaxation", "root_seed": 0, "repeat": {"seeds": 3}})
    assert [(p.index, p.repeat, dict(p.params)) for p in spec.points()] == [
        (0, 0, {}),
        (1, 1, {}),
        (2, 2, {}),
    ]


TOY = 'experiment = "toy_relaxation"\nroot_seed = 1\n'
PROBE = 'experiment = "sweep_probe"\nroot_seed = 1\n'
RND = "[random]\nn = 2\n"
UNI = "noise = { uniform = [0, 1] }\n"

BAD = [
    # (spec text, key named in the message, words of what was expected)
    (TOY + "[grid]\ntaux = [0.1]\n", "grid.taux", "unknown parameter"),
    (TOY + "[base]\nlamda = 2.0\n", "base.lamda", "unknown parameter"),
    (TOY + "[grid]\ntau = []\n", "grid.tau", "non-empty list"),
    (TOY + "[grid]\ntau = 0.1\n", "grid.tau", "non-empty list"),
    (TOY + '[grid]\norder = [0.5, "x"]\n', "grid.order", "a number"),
    (TOY + "[base]\nmemory = 3\n", "base.memory", "a string"),
    ('experiment = "toy_relaxation"\nroot_seed = "seven"\n', "root_seed", "integer >= 0"),
    ('experiment = "toy_relaxation"\n', "root_seed", "integer >= 0"),
    (TOY + "save_trajectories = 1\n", "save_trajectories", "true or false"),
    ('experiment = "no_such_thing"\nroot_seed = 1\n', "experiment", "toy_relaxation"),
    ("root_seed = 1\n", "experiment", "registered experiment"),
    (TOY + "seeds = 2\n", "seeds", "expected one of"),
    (TOY + RND + "noise = { normal = [0, 1] }\n", "random.noise", "unknown distribution"),
    (TOY + "[random]\nnoise = { uniform = [0, 1] }\n", "random.n", "number of samples"),
    (TOY + "[random]\nn = 0\nnoise = { uniform = [0, 1] }\n", "random.n", "integer >= 1"),
    (TOY + RND + "noise = { uniform = [1, 0] }\n", "random.noise", "a <= b"),
    (TOY + RND + "noise = { loguniform = [0, 1] }\n", "random.noise", "0 < a"),
    (TOY + RND + "noise = [0, 1]\n", "random.noise", "distribution table"),
    (TOY + RND + "memory = { uniform = [0, 1] }\n", "random.memory", "a string"),
    (TOY + RND + "memory = { choice = [] }\n", "random.memory", "non-empty list"),
    (TOY + "[grid]\nnoise = [0.1]\n" + RND + UNI, "random.noise", "already swept"),
    (TOY + "[repeat]\nseeds = 0\n", "repeat.seeds", "integer >= 1"),
    (PROBE + "[grid]\nn = [1.5]\n", "grid.n", "an integer"),
    (PROBE + "[random]\nn = 1\n", "random", "n is given"),
    (PROBE + "[grid]\nsub = [1.0]\n", "grid.sub", "table of parameters"),
    (PROBE + '[grid]\n"sub.nope" = [1.0]\n', "grid.sub.nope", "unknown parameter"),
    (PROBE + "[grid]\nweights = [1.0, 2.0]\n", "grid.weights", "a list"),
    (PROBE + "[grid]\nflag = [0, 1]\n", "grid.flag", "a boolean"),
    # a flat [controller] key of fracsync 0.x names its new place
    ('experiment = "example1"\nroot_seed = 1\n[grid]\n"controller.gamma" = [1.0]\n',
     "grid.controller.gamma", "moved to controller.estimator.gamma"),
]  # fmt: skip


@pytest.mark.parametrize(("text", "key", "expected"), BAD)
def test_malformed_spec_names_file_key_and_expectation(
    write_spec, tmp_path: Path, text: str, key: str, expected: str
) -> None:
    path = write_spec(text)
    with pytest.raises(ConfigError) as info:
        run_sweep(path, tmp_path / "out", progress=False, workers=1)
    err = info.value
    assert err.source == str(path) and err.key == key
    assert str(path) in str(err) and repr(key) in str(err) and expected in str(err)
    assert not (tmp_path / "out").exists()


def test_a_late_error_stops_the_sweep_before_any_run(write_spec, tmp_path: Path) -> None:
    log = tmp_path / "runs.log"
    good_part = (
        f'experiment = "_sweep_helpers:toy_hooks"\nroot_seed = 1\n[base]\nlog_path = "{log}"\n'
    )
    res = run_sweep(write_spec(good_part, "good.toml"), tmp_path / "ok", progress=False, workers=1)
    assert res.counts["ok"] == 1, res.rows
    assert len(log.read_text().splitlines()) == 1  # the hook works...
    bad = good_part + "[grid]\nt_final = [0.1]\n[random]\nn = 2\nnoise = { gauss = [0, 1] }\n"
    with pytest.raises(ConfigError, match="unknown distribution"):
        run_sweep(write_spec(bad), tmp_path / "out", progress=False, workers=1)
    assert len(log.read_text().splitlines()) == 1  # ...and nothing ran for the bad spec


def test_unreadable_and_invalid_toml(tmp_path: Path, write_spec) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_spec(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="not valid TOML") as info:
        load_spec(write_spec("experiment = \n"))
    assert info.value.source.endswith("spec.toml")


def test_registry_checks() -> None:
    with pytest.raises(KeyError, match="toy_relaxation"):
        get_experiment("definitely_not_registered")
    with pytest.raises(TypeError, match="must be bool, int"):
        register_experiment("bad_defaults", defaults={"a": {"b": (1, 2)}})
    with pytest.raises(ValueError, match="already registered"):
        register_experiment("toy_relaxation", defaults={})(lambda c, s: RunOutput({}))
    with pytest.raises(TypeError, match="real number"):
        RunOutput(metrics={"m": "x"})
    assert get_experiment("_sweep_helpers:sweep_probe").name == "sweep_probe"
