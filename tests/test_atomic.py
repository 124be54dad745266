"""Every output file appears whole, with the mode an ordinary open would give it."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from fracsync._atomic import write_text_atomic
from fracsync._json import dumps
from fracsync.sim import Result


@pytest.mark.reliability(
    tried="files written with umask 022 (temp-and-rename, as every output is)",
    happens="mode 0644 as for an ordinary open, not mkstemp's 0600",
)
def test_atomic_files_follow_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        path = write_text_atomic(tmp_path / "a.txt", "x")
        res = Result(t=np.zeros(2), x=np.zeros((2, 1)), y=np.zeros((2, 1)), u=np.zeros((2, 1)))
        npz = res.save(tmp_path)
    finally:
        os.umask(old)
    for p in (path, npz, npz.with_suffix(".json")):
        assert stat.S_IMODE(p.stat().st_mode) == 0o644, p


@pytest.mark.reliability(
    tried="a result or metric that is NaN or infinite written as JSON",
    happens="written as null (strict JSON parsers accept the file)",
)
def test_json_is_strict() -> None:
    import json

    text = dumps({"a": float("nan"), "b": [np.float64(np.inf), 1.5], "c": np.arange(2)})
    assert json.loads(text) == {"a": None, "b": [None, 1.5], "c": [0, 1]}
    assert "NaN" not in text and "Infinity" not in text
