"""Experiments registered for the sweep tests (importable by spawned and Dask workers)."""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from fracsync.experiments import RunOutput, register_experiment
from fracsync.experiments.toy import TOY_DEFAULTS, toy_relaxation

PROBE_DEFAULTS: dict[str, Any] = {
    "n": 3,
    "x": 1.5,
    "flag": False,
    "label": "a",
    "weights": [1.0, 2.0],
    "sub": {"k": 2.0, "deep": {"m": 1}},
}


@register_experiment("sweep_probe", defaults=PROBE_DEFAULTS)
def probe(config: dict[str, Any], seed: np.random.SeedSequence) -> RunOutput:
    """Echoes its parameters, one draw of its seed, and the worker's BLAS thread variables."""
    threads = {
        name: float(os.environ.get(name, "nan"))
        for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    }
    return RunOutput(
        metrics={
            "value": config["n"] * config["x"] + config["sub"]["k"] * config["sub"]["deep"]["m"],
            "draw": float(np.random.default_rng(seed).random()),
            "weights_sum": sum(config["weights"]),
            **threads,
        }
    )


#: The toy experiment with two test hooks: wall-clock seconds to sleep per run (to interrupt
#: a sweep midway, to outlast a timeout), and a file to which each finished execution appends
#: "<pid> <spawn key>" (to count executions across processes).
HOOK_DEFAULTS: dict[str, Any] = {**TOY_DEFAULTS, "sleep": 0.0, "log_path": ""}


@register_experiment("toy_hooks", defaults=HOOK_DEFAULTS)
def toy_hooks(config: dict[str, Any], seed: np.random.SeedSequence) -> RunOutput:
    """:func:`fracsync.experiments.toy.toy_relaxation`, then the hooks."""
    plain = {k: v for k, v in config.items() if k not in ("sleep", "log_path")}
    out = toy_relaxation(plain, seed)
    if config["sleep"] > 0:
        time.sleep(config["sleep"])
    if config["log_path"]:
        key = ",".join(map(str, seed.spawn_key))
        # One write on an O_APPEND descriptor: lines from concurrent processes do not interleave.
        fd = os.open(config["log_path"], os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, f"{os.getpid()} {key}\n".encode())
        finally:
            os.close(fd)
    return out


def subprocess_env() -> dict[str, str]:
    """The environment for a ``python -m fracsync ...`` subprocess that can import this module."""
    here = os.path.dirname(os.path.abspath(__file__))
    path = os.environ.get("PYTHONPATH", "")
    return {**os.environ, "PYTHONPATH": here + (os.pathsep + path if path else "")}
