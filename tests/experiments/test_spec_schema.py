"""The spec files' structure (sweep, compare, tune space) is checked by pydantic models.

Unknown keys, values of the wrong type and tables where a value belongs are refused naming
the file, the key path and what was expected; the readers then check values and config paths.
"""

from __future__ import annotations

from typing import Any

import pytest

from fracsync._errors import ConfigError
from fracsync.experiments._schema import (
    CompareFile,
    SpaceFile,
    SweepFile,
    check_compare_file,
    check_space_file,
    check_sweep_file,
)


@pytest.mark.parametrize(
    ("check", "raw", "key", "expected"),
    [
        (check_sweep_file, {"experiment": 3}, "experiment", "a registered experiment"),
        (check_sweep_file, {"root_seed": "1"}, "root_seed", "an integer >= 0"),
        (check_sweep_file, {"root_seed": True}, "root_seed", "an integer >= 0"),
        (check_sweep_file, {"save_trajectories": 1}, "save_trajectories", "true or false"),
        (check_sweep_file, {"metric_bound": "big"}, "metric_bound", "a positive number"),
        (check_sweep_file, {"grid": [1, 2]}, "grid", "a table"),
        (check_sweep_file, {"repeat": {"seed": 2}}, "repeat.seed", "expected one of: seeds"),
        (check_sweep_file, {"repeat": {"seeds": 1.5}}, "repeat.seeds", "an integer >= 1"),
        (check_sweep_file, {"grids": {}}, "grids", "unknown key; expected one of: base"),
        (check_compare_file, {"metrics": "win_rms_e1"}, "metrics", "metric names or patterns"),
        (check_compare_file, {"level": "0.9"}, "level", "a number in (0, 1)"),
        (check_compare_file, {"variants": 1}, "variants", "a table"),
        (check_compare_file, {"comparisons": {"a": "x"}}, "comparisons", "array of tables"),
        (check_compare_file, {"base": ["example1"]}, "base", "registered experiment"),
        (check_space_file, {"tuning": {"seed": 1}}, "tuning.seed", "expected one of: n, root"),
        (check_space_file, {"heldout": {"n": "12"}}, "heldout.n", "an integer >= 2"),
        (check_space_file, {"window": [0, "1"]}, "window", "[t0, t1]"),
        (check_space_file, {"t_final": True}, "t_final", "a positive number of seconds"),
        (check_space_file, {"params": [1]}, "params", "at least one parameter"),
    ],
)
def test_a_bad_spec_file_names_the_file_the_key_and_what_was_expected(
    check: Any, raw: dict[str, Any], key: str, expected: str
) -> None:
    with pytest.raises(ConfigError) as info:
        check(raw, "my.toml")
    err = info.value
    assert err.source == "my.toml" and err.key == key, str(err)
    assert expected in str(err), str(err)


def test_good_spec_files_pass_with_integers_read_as_numbers() -> None:
    sweep = {"experiment": "toy", "root_seed": 1, "metric_bound": 10, "repeat": {"seeds": 2}}
    assert check_sweep_file(sweep, "s.toml")["metric_bound"] == 10.0
    compare = {"base": "example1", "root_seed": 2, "window": [2, 10], "level": 0.9}
    assert check_compare_file(compare, "c.toml")["window"] == [2.0, 10.0]
    space = {"trials": 3, "tuning": {"root_seed": 101, "n": 2}, "params": {"x": {}}}
    assert check_space_file(space, "t.toml")["tuning"] == {"root_seed": 101, "n": 2}


@pytest.mark.parametrize("model", [SweepFile, CompareFile, SpaceFile])
def test_every_model_forbids_unknown_keys(model: Any) -> None:
    assert model.model_config.get("extra") == "forbid"
