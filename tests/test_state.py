"""An object's state read out by path and written back in place (``fracsync._state``)."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest

from fracsync._state import StateMismatch, decode_scalar, encode_scalar, read_state, write_state
from fracsync.control.predictor.printed import PredictionInfo as Info  # a named tuple of fracsync's


class Part:
    def __init__(self) -> None:
        self.block = np.zeros(6)
        self.count = 0
        self.cache = {0.98: np.ones(2), "name": "x"}
        self.last: Info | None = None
        self.pair = (1.0, np.zeros(2))
        self.history: list[np.ndarray] = []  # grows, as a delay buffer
        self.fn = np.sum  # code: not state
        self._bind()

    def _bind(self) -> None:
        self.head = self.block[:3]  # a view, left out of the state and bound again

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "head"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind()


def _used() -> Part:
    p = Part()
    p.block[:] = np.arange(6.0)
    p.count = 7
    p.cache[0.98][:] = [3.0, 4.0]
    p.last = Info(0.5, np.array([1.0, 2.0]), np.ones(2), np.zeros(1), 1e-3, 0.25)
    p.pair = (2.0, np.array([5.0, 6.0]))
    p.history.extend([np.ones(2), np.full(2, 2.0)])
    return p


def _saved(p: Part) -> tuple[dict[str, np.ndarray], dict[str, Any], dict[str, str]]:
    arrays, scalars, containers = read_state(p)
    return {k: v.copy() for k, v in arrays.items()}, dict(scalars), dict(containers)


def test_a_state_written_into_a_fresh_object_is_the_used_one() -> None:
    fresh = Part()
    view = fresh.block
    write_state(fresh, *_saved(_used()))
    assert fresh.block is view and fresh.block.tolist() == list(range(6))  # in place
    assert fresh.head.base is fresh.block and fresh.head.tolist() == [0.0, 1.0, 2.0]
    assert fresh.count == 7 and fresh.cache[0.98].tolist() == [3.0, 4.0]
    # None when built, a named tuple saved: rebuilt; a tuple whose scalar differs: rebuilt
    assert isinstance(fresh.last, Info) and fresh.last.e_hat == 0.5
    assert fresh.last.E_free.tolist() == [1.0, 2.0] and fresh.last.u_p == 0.25
    assert fresh.pair[0] == 2.0 and fresh.pair[1].tolist() == [5.0, 6.0]
    assert [h.tolist() for h in fresh.history] == [[1.0, 1.0], [2.0, 2.0]]  # a list that grew
    arrays, scalars, containers = read_state(fresh)
    assert "fn" not in {*arrays, *scalars, *containers} and "head" not in arrays  # code, views


def test_a_state_of_another_layout_is_refused_before_anything_is_written() -> None:
    arrays, scalars, containers = _saved(_used())
    fresh = Part()
    arrays["block"] = arrays["block"].astype(np.float32)
    with pytest.raises(StateMismatch, match="block: saved float32"):
        write_state(fresh, arrays, scalars, containers)
    assert fresh.count == 0 and not fresh.block.any()
    arrays, scalars, containers = _saved(_used())
    del scalars["count"]
    with pytest.raises(StateMismatch, match="here only count"):
        write_state(Part(), arrays, scalars, containers)


def test_scalars_round_trip_exactly_through_json_values() -> None:
    import json

    for v in (0.1, 1 / 3, float("inf"), -0.0, 5, True, None, "s", np.float64(2.5), slice(1, 4)):
        back = decode_scalar(json.loads(json.dumps(encode_scalar(v))))
        assert type(back) is type(v) and encode_scalar(back) == encode_scalar(v)
    nan = decode_scalar(json.loads(json.dumps(encode_scalar(float("nan")))))
    assert nan != nan
    assert copy.deepcopy(Part()).head.base is not None
