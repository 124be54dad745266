"""The scripts of ``examples/`` run as documented (small, bounded versions)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _module(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_masking_recovers_the_text_without_noise_and_loses_bits_with_it(tmp_path: Path) -> None:
    masking = _module("masking")
    bits = masking.text_bits("ok")
    clean = masking.transmit(bits, settle=2.0)
    assert clean.errors == 0 and masking.bits_text(clean.decided) == "ok"
    noisy = masking.transmit(bits, sigma=0.5, seed=1)
    assert noisy.errors > 0  # the curve has a slope: noise costs bits
    assert masking.main(["--text", "ok", "--sigmas", "0,0.3", "--seeds", "1", "--out",
                         str(tmp_path)]) == 0  # fmt: skip
    assert (tmp_path / "masking.png").stat().st_size > 10_000


def test_manchester_decisions_invert_the_coding() -> None:
    masking = _module("masking")
    bits = np.array([1, 0, 0, 1, 1], dtype=np.uint8)
    m = masking.manchester(bits, 0.1, 20, 7, 7 + 5 * 20 + 3)
    assert np.array_equal(masking.decide(m, 5, 20, 7), bits)
    assert masking.bits_text(masking.text_bits("é!")) == "é!"


def test_the_realtime_loop_runs_bounded_and_reports(tmp_path: Path) -> None:
    import os

    # this tree's fracsync, whatever the working directory
    path = os.pathsep.join(p for p in (str(ROOT / "src"), os.environ.get("PYTHONPATH")) if p)
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "realtime_loop.py"), "--seconds", "0.3"],
        capture_output=True,
        text=True,
        timeout=180,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": path},
    )
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    for what in ("301 samples at 1000 Hz", "deadline misses:", "controller step: median",
                 "jitter of the sampling interval", "synchronisation error e1"):  # fmt: skip
        assert what in out, out
