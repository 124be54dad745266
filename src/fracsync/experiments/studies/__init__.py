"""Studies run through the sweep engine: the paper's Table 2 (delays) and a noise study.

Each study is a module (:mod:`.table2`, :mod:`.noise`) with its registered experiments, a
``reproduce_*`` function that runs its sweeps into ``OUT/<study>/`` and writes its tables and
figure, ``specs(t_final)`` and ``check(t_final)``. Rerunning resumes (finished runs are kept
when the same fracsync version and arithmetic path computed them). See ``docs/studies.md``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

from ..progress import Progress
from ..sweep import load_spec
from . import noise, table2
from ._sweeps import mean_ci, run_sweeps
from .noise import NOISE_LEVELS, NOISE_METRICS, NOISE_VARIANTS, reproduce_noise, run_noise
from .table2 import (
    PAPER_TABLE2,
    TABLE2_COLUMNS,
    TABLE2_KAPPAS,
    reproduce_table2,
    run_table2,
    run_table2_master,
    spreads,
    table2_config,
)

__all__ = [
    "NOISE_LEVELS",
    "NOISE_METRICS",
    "NOISE_VARIANTS",
    "PAPER_TABLE2",
    "STUDIES",
    "TABLE2_COLUMNS",
    "TABLE2_KAPPAS",
    "check_study",
    "mean_ci",
    "reproduce_noise",
    "reproduce_table2",
    "run_noise",
    "run_study",
    "run_sweeps",
    "run_table2",
    "run_table2_master",
    "spreads",
    "table2_config",
]

#: The studies by ``fracsync reproduce`` target name.
STUDIES: dict[str, Callable[..., dict[str, Any]]] = {
    "table2": reproduce_table2,
    "noise": reproduce_noise,
}

_MODULES = {"table2": table2, "noise": noise}


def run_study(
    name: str,
    out: str | os.PathLike[str],
    *,
    t_final: float | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
    force: bool = False,
) -> dict[str, Any]:
    """Run the study ``name`` (a key of :data:`STUDIES`) into ``out/<name>``; its summary."""
    summary = STUDIES[name](out, t_final=t_final, workers=workers, progress=progress, force=force)
    if progress is not None:
        reused = not summary.get("n_executed", 0)
        progress.finish(name, str(summary["target"]), "reused" if reused else "")
    return summary


def check_study(name: str, t_final: float | None = None) -> None:
    """Check study ``name``: its sweep specs and every closed loop, without running any."""
    if name not in _MODULES:
        raise ValueError(f"unknown study {name!r}; available: {', '.join(_MODULES)}")
    for spec in _MODULES[name].specs(t_final):
        load_spec(spec)
    _MODULES[name].check(t_final)
