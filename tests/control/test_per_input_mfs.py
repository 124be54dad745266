"""The estimator's MFs given one row per input: equal to the shared form, and refused when wrong."""

from __future__ import annotations

import numpy as np
import pytest

from fracsync.control import ControllerConfig
from fracsync.control.config import ConfigFieldError
from fracsync.control.parts import build_f_network
from fracsync.fuzzy import RNT2FNN

SHARED = {"centers": [-10.0, 0.0, 10.0], "sigma": [5.0, 10.0], "input_sigma": [0.01, 0.1]}


def _config(network: dict[str, object], kind: str = "type2", n: int = 2) -> ControllerConfig:
    net = {**network, "kind": kind, "recurrent_weight": 0.5}
    return ControllerConfig(estimator={"network": net}, state_dim=n)


@pytest.mark.parametrize("kind", ["type2", "type1"])
def test_rows_equal_to_the_shared_partition_give_the_same_regressor(kind: str) -> None:
    rows = {k: [v, v] for k, v in SHARED.items()}
    a = build_f_network(_config(SHARED, kind))
    b = build_f_network(_config(rows, kind))
    rng = np.random.default_rng(3)
    for x in rng.uniform(-15.0, 15.0, size=(20, 2)):  # the recurrent state advances alike
        np.testing.assert_array_equal(a.regressor(x), b.regressor(x))


def test_rows_set_each_inputs_centres_and_widths() -> None:
    rows = {
        "centers": [[-1.0, 0.0, 1.0], [10.0, 20.0, 30.0]],
        "sigma": [[0.5, 1.0], [5.0, 10.0]],
        "input_sigma": [[0.005, 0.025], [0.05, 0.25]],
    }
    net = build_f_network(_config(rows))
    np.testing.assert_array_equal(net.centers, rows["centers"])
    lo, up = net.sigma
    np.testing.assert_array_equal(lo, [[0.5] * 3, [5.0] * 3])
    np.testing.assert_array_equal(up, [[1.0] * 3, [10.0] * 3])
    xs = net.input_sigma
    assert xs is not None
    np.testing.assert_array_equal(np.ravel(xs[0]), [0.005, 0.05])
    np.testing.assert_array_equal(np.ravel(xs[1]), [0.025, 0.25])
    # the same network built directly from the arrays
    ref = RNT2FNN(
        np.asarray(rows["centers"]),
        (lo, up),
        input_sigma=(np.array([0.005, 0.05]), np.array([0.025, 0.25])),
        recurrent_weight=0.5,
    )
    x = np.array([0.3, 17.0])
    np.testing.assert_array_equal(net.regressor(x), ref.regressor(x))
    # a shared entry is repeated for every input beside rows of another entry
    mixed = build_f_network(_config({**SHARED, "centers": rows["centers"]}))
    np.testing.assert_array_equal(mixed.sigma[0], np.full((2, 3), 5.0))


def test_wrong_rows_are_refused_naming_the_field() -> None:
    three = {**SHARED, "centers": [SHARED["centers"]] * 3}
    with pytest.raises(ConfigFieldError, match=r"estimator\.network\.centers has 3 rows"):
        build_f_network(_config(three))
    uneven = {**SHARED, "centers": [[-1.0, 0.0, 1.0], [0.0, 1.0]]}
    with pytest.raises(ConfigFieldError, match=r"estimator\.network\.centers rows must have"):
        _config(uneven)
    bad = {**SHARED, "sigma": [[5.0, 10.0], [10.0, 5.0]]}
    with pytest.raises(ConfigFieldError, match=r"estimator\.network\.sigma\[1\]"):
        _config(bad)


@pytest.mark.parametrize("part", ["printed", "working"])
def test_the_predictors_networks_refuse_rows(part: str) -> None:
    expected = rf"predictor\.{part}\.network\.centers is given one row per input"
    with pytest.raises(ConfigFieldError, match=expected):
        ControllerConfig(predictor={part: {"network": {"centers": [[-1.0, 1.0], [-1.0, 1.0]]}}})
