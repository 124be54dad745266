"""What the studies share: their sweeps, resumed and stamped, and a mean with its interval."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..._atomic import write_text_atomic
from ..._errors import ConfigError
from ..progress import Progress, run_counter
from ..sweep import SweepResult, load_spec, run_sweep

__all__ = ["mean_ci", "run_sweeps"]


def check_settle_before_end(config: Mapping[str, Any]) -> None:
    """A study's ``settle_time`` must lie before its ``t_final`` (ConfigError on the key)."""
    if not float(config["settle_time"]) < float(config["t_final"]):
        raise ConfigError(
            f"expected a settling time before t_final = {config['t_final']!r}, got "
            f"{config['settle_time']!r}",
            key="settle_time",
        )


def mean_ci(values: Sequence[float], level: float = 0.95) -> tuple[float, float, float]:
    """Mean and the half-width of its Student-t confidence interval: ``(mean, half, std)``.

    One value gives a half-width of 0 (a deterministic run, e.g. without noise).
    """
    from scipy import stats

    x = np.asarray(values, dtype=float)
    n = x.size
    if n == 0:
        return math.nan, math.nan, math.nan
    mean = float(np.mean(x))
    if n == 1:
        return mean, 0.0, 0.0
    sd = float(np.std(x, ddof=1))
    half = float(stats.t.ppf(0.5 + level / 2, n - 1) * sd / math.sqrt(n))
    return mean, half, sd


#: The stamp of a study's folder: which fracsync and arithmetic path computed its runs.
_STAMP = ".fracsync-stamp.json"


def run_sweeps(
    study: str,
    target: Path,
    specs: Sequence[tuple[str, Mapping[str, Any], int | None]],
    *,
    workers: int | None,
    progress: Progress | None,
    force: bool,
) -> tuple[dict[str, SweepResult], int, int]:
    """Run a study's sweeps into ``target/<name>``, resuming, with one progress total.

    The finished runs of a folder are kept only if the same fracsync version and arithmetic
    path computed them (a stamp records both) and ``force`` is off; otherwise every run is
    computed again (each record replaced as it is written, nothing deleted first), so a
    study never mixes releases or paths.
    """
    from ... import __version__
    from ..._jit import jit_default

    target.mkdir(parents=True, exist_ok=True)
    stamp = {"fracsync": __version__, "path": "compiled" if jit_default() else "numpy"}
    stamp_file = target / _STAMP
    try:
        old = json.loads(stamp_file.read_text())
    except (OSError, ValueError):
        old = None
    recompute = force or old != stamp
    if recompute:
        write_text_atomic(stamp_file, json.dumps(stamp, indent=2) + "\n")
    loaded = [(name, load_spec(dict(spec)), chunk) for name, spec, chunk in specs]
    total = sum(len(sp.points()) for _, sp, _ in loaded)
    if progress is not None:
        progress.start(study, total)
    results: dict[str, SweepResult] = {}
    n_runs = n_exec = 0
    for name, spec, chunk in loaded:
        on_run = run_counter(progress, study)
        res = run_sweep(
            spec,
            target / name,
            workers=workers,
            progress=False,
            force=True,
            chunk_size=chunk,
            on_run=on_run,
            recompute=recompute,
        )
        results[name] = res
        n_runs, n_exec = n_runs + res.n_runs, n_exec + res.n_executed
    return results, n_runs, n_exec
