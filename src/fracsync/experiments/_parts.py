"""Helpers of the reproduction's parts (:mod:`.example1`, :mod:`.example2`): a part's folder,
its base config and its runs' metrics."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..sim import Result
from ._files import shorten
from .closedloop import example_config

__all__ = ["metrics_of", "prepare"]


def metrics_of(results: Mapping[str, Result], prefix: str, settle: float) -> dict[str, dict]:
    """``{name without prefix: metrics}`` of the runs whose name starts with ``prefix``."""
    n = len(prefix)
    return {
        name[n:]: res.metrics(settle_time=settle)
        for name, res in results.items()
        if name.startswith(prefix)
    }


def prepare(
    out: Path, name: str, example: str, t_final: float | None
) -> tuple[Path, dict[str, Any], float]:
    """A part's output folder, its (shortened) base config and settling time."""
    target = out / name
    target.mkdir(parents=True, exist_ok=True)
    base = shorten(example_config(example), t_final)
    return target, base, float(base["run"].get("settle_time", 2.0))
