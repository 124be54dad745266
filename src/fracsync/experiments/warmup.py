"""Fill the kernel cache in the parent before a process pool starts (compile once per machine).

Spawned workers that meet a cold numba cache would each compile the kernels of their first run
(they wait for each other's compile lock, :func:`fracsync._jit.compile_lock`, but the first
message would still come from several of them, and the parent's share of the machine would go
to waiting). :func:`warm_kernels` runs two samples of each distinct kind of closed loop in
this process first, so that the workers only load the cache. With a warm cache it costs the
loading of the kernels and the building of one loop per kind (measured in
``benchmarks/bench_reproduce.py``).
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from .._jit import jit_default, report_compile

__all__ = ["config_kind", "register_loop_config", "warm_kernels"]

#: A study's experiment -> the closed-loop config of one of its points (its parameters).
_LOOP_CONFIGS: dict[str, Callable[[Mapping[str, Any]], Mapping[str, Any]]] = {}


def register_loop_config(
    experiment: str, to_loop: Callable[[Mapping[str, Any]], Mapping[str, Any]]
) -> None:
    """Tell :func:`warm_kernels` how to make the loop of a point of ``experiment``.

    For a study whose points are its own parameters (Table 2: example, kappa, ...), not a
    closed-loop config.
    """
    _LOOP_CONFIGS[experiment] = to_loop


def _shape(value: Any) -> Any:
    """``value`` with its numbers replaced by what can choose a kernel: 0, 1, sign and type."""
    if isinstance(value, Mapping):
        return {str(k): _shape(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_shape(v) for v in value]
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        if value == 0 or value == 1 or not math.isfinite(value):
            return value  # an integer order, no delay, no noise, an infinite bound
        return f"{type(value).__name__}{'-' if value < 0 else '+'}"
    return type(value).__name__


def config_kind(config: Mapping[str, Any]) -> str:
    """A key equal for configs whose runs call the same kernels (its run section left out).

    Numbers count only as zero, one, their sign and their type: the kernels are compiled for
    types and structure, not values, and a zero or a one is where a config can switch one off.
    """
    shaped = _shape({k: v for k, v in config.items() if k != "run"})
    run = config.get("run", {})
    if isinstance(run, Mapping):  # the horizon and the seed choose no kernel; the rest may
        shaped["run"] = _shape({k: v for k, v in run.items() if k not in ("t_final", "seed")})
    return json.dumps(shaped, sort_keys=True, default=str)


def _loop_config(config: Any) -> Mapping[str, Any] | None:
    """The closed-loop config in a sweep point's ``config``: itself, or its ``config`` (compare)."""
    for cfg in (config, config.get("config") if isinstance(config, Mapping) else None):
        if isinstance(cfg, Mapping) and isinstance(cfg.get("run"), Mapping) and "plant" in cfg:
            return cfg
    return None


def warm_kernels(configs: Iterable[Mapping[str, Any]], experiment: str | None = None) -> int:
    """Run two samples of each distinct kind (:func:`config_kind`) of closed-loop ``configs``.

    A config may also be a comparison's point, ``{"config": closed-loop config, ...}``, or a
    point of a study ``experiment`` that :func:`register_loop_config` names. Does
    nothing without the kernels (:func:`fracsync._jit.jit_default` false). A config that is
    not a closed loop, or whose short run fails, is skipped: the real run reports it.
    If kernels compiled, their duration is printed now (:func:`fracsync._jit.report_compile`).
    Returns the number of short runs made.
    """
    if not jit_default():
        return 0
    from .closedloop import run_closed_loop

    seen: set[str] = set()
    n = 0
    to_loop = _LOOP_CONFIGS.get(experiment or "")
    for given in configs:
        try:
            cfg = _loop_config(to_loop(given) if to_loop is not None else given)
        except Exception:  # a bad point: its run reports it
            continue
        if cfg is None:
            continue
        run = cfg["run"]
        kind = config_kind(cfg)
        if kind in seen:
            continue
        seen.add(kind)
        short = copy.deepcopy(dict(cfg))
        try:
            dt = float(run["dt"])
            short["run"]["t_final"] = 2 * dt
            short["run"]["settle_time"] = 0.0
            run_closed_loop(short)
        except Exception:  # an optimisation only: the real run says what is wrong
            continue
        n += 1
    report_compile()  # the workers load what compiled here: its duration is known now
    return n
