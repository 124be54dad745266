"""Running a comparison: every variant on every draw through the sweep engine, then its files.

See :mod:`fracsync.experiments.compare` for what :func:`run_compare` writes.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..._atomic import write_text_atomic
from ..store import COMPARE, output_folder
from .reader import load_compare_spec
from .spec import _RUN_KEYS, CompareSpec
from .stats import CLAIM_COLUMNS, EXTRA_COLUMNS, VARIANT_COLUMNS, markdown, statistics, variant_rows

__all__ = ["CompareResult", "run_compare"]


@dataclass(frozen=True)
class CompareResult:
    """What :func:`run_compare` did.

    Attributes
    ----------
    out_dir
        The output directory.
    rows
        ``compare.csv``: one dict per (comparison, stratum, metric).
    pairs
        ``pairs.csv``: one dict per (comparison, stratum, metric, draw).
    variants
        ``variants.csv``: one dict per (variant, metric) over every draw and stratum: mean,
        geometric mean, median, min, max (and the tuning ``score`` of the spec).
    runs
        The sweep's summary rows (one per run).
    n_runs, n_executed
        Runs of the comparison, and those computed by this call.
    counts
        Finished runs by status.
    """

    out_dir: Path
    rows: list[dict[str, Any]]
    pairs: list[dict[str, Any]]
    variants: list[dict[str, Any]]
    runs: list[dict[str, Any]]
    n_runs: int
    n_executed: int
    counts: Mapping[str, int]

    def claims(self, stratum: str = "all") -> list[dict[str, Any]]:
        """The rows of ``stratum`` reduced to the claims columns (:data:`CLAIM_COLUMNS`)."""
        return [{k: r[k] for k in CLAIM_COLUMNS} for r in self.rows if r["stratum"] == stratum]

    def to_dataframe(self) -> Any:
        """``compare.csv`` as a :class:`pandas.DataFrame` (needs ``fracsync[data]``)."""
        try:
            import pandas as pd
        except ImportError as exc:
            raise ImportError("to_dataframe needs pandas: pip install 'fracsync[data]'") from exc
        return pd.DataFrame(list(self.rows))


def run_compare(
    spec: str | os.PathLike[str] | Mapping[str, Any] | CompareSpec,
    out_dir: str | os.PathLike[str],
    *,
    executor: Any = None,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk_size: int | None = None,
    progress: bool = True,
    force: bool = False,
    retry_failed: bool = False,
    figures: bool = True,
    timeout: float | None = None,
    on_run: Callable[[int, int], None] | None = None,
    recompute: bool = False,
) -> CompareResult:
    """Run every variant on every draw (what is not finished yet) and compare them.

    Parameters
    ----------
    spec
        A compare spec: a TOML file, a dict with its content, or a :class:`CompareSpec`.
    out_dir
        Output directory; rerunning into it resumes (finished runs are not recomputed).
    executor, workers, scheduler, chunk_size, progress, retry_failed, timeout, on_run, recompute
        As for :func:`fracsync.experiments.sweep.run_sweep`.
    force
        Continue in a directory whose saved ``spec.toml`` (the part of the spec that defines
        the runs) differs: runs whose config and draw are unchanged are kept. Changing only
        the metrics or the comparisons needs no ``force``.
    figures
        Draw ``fig_compare.png`` and ``fig_pareto.png`` (needs matplotlib).

    Returns
    -------
    CompareResult

    Raises
    ------
    ConfigError
        For a malformed spec (before any run), or a metric pattern that matches no metric the
        runs returned (after them: rerunning with a corrected spec computes nothing again).
    """
    import tomli_w

    from ..sweep import SweepSpec, run_sweep

    if not isinstance(spec, CompareSpec):
        spec = load_compare_spec(spec)
    out = Path(out_dir)
    with output_folder(out, COMPARE, force=force):
        run_raw = {k: spec.raw[k] for k in _RUN_KEYS if k in spec.raw}
        sweep_spec = SweepSpec(
            experiment=spec.experiment,
            root_seed=spec.root_seed,
            base={},
            grid=(),
            random=(),
            n_random=0,
            repeats=1,
            save_trajectories=spec.save_trajectories,
            source=spec.source,
            raw=run_raw,
            text=tomli_w.dumps(run_raw),
            # a run that bursts is a result of the comparison (it counts against its variant),
            # not a run to set aside: no metric bound
            metric_bound=math.inf,
        )
        points = spec.points()
        res = run_sweep(
            sweep_spec,
            out,
            executor=executor,
            workers=workers,
            scheduler=scheduler,
            chunk_size=chunk_size,
            progress=progress,
            force=force,
            retry_failed=retry_failed,
            points=points,
            timeout=timeout,
            on_run=on_run,
            recompute=recompute,
        )
        write_text_atomic(out / "compare.toml", spec.text)
        records = _records(out / "runs", spec.run_ids().values())
        rows, pairs = statistics(spec, records)
        per_variant = variant_rows(spec, records)
        from .._files import md_table, write_csv

        write_csv(out / "compare.csv", rows, [*CLAIM_COLUMNS, *EXTRA_COLUMNS])
        pair_cols = ["claim", "a", "b", "stratum", "metric", "draw", "m_a", "m_b", "rel_diff"]
        write_csv(out / "pairs.csv", pairs, pair_cols)
        write_csv(out / "variants.csv", per_variant, list(VARIANT_COLUMNS))
        write_text_atomic(out / "compare.md", markdown(spec, rows, per_variant, md_table) + "\n")
        if figures and rows:
            from ...viz.compare import plot_compare, plot_pareto

            plot_compare(spec, rows, pairs, out / "fig_compare.png")
            if spec.closed_loop:
                plot_pareto(spec, res.rows, out / "fig_pareto.png")
    return CompareResult(
        out, rows, pairs, per_variant, res.rows, res.n_runs, res.n_executed, res.counts
    )


def _records(runs_dir: Path, run_ids: Any) -> dict[str, dict[str, Any]]:
    """The finished runs' records (status and metrics) by run id."""
    out = {}
    for rid in dict.fromkeys(run_ids):
        path = runs_dir / f"{rid}.json"
        try:
            rec = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        out[rid] = {"status": rec.get("status"), "metrics": dict(rec.get("metrics") or {})}
    return out
