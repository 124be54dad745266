"""Compare variants of an experiment over a population, paired by draw: ``fracsync compare``.

A claim such as "type-2 has a smaller steady error than type-1" is a statement about a
population of runs, not about one trajectory. A compare spec (TOML, see ``docs/compare.md``)
names a base experiment, two or more **variants** (nested overrides of its config), a
**population** (draws of initial conditions, delays or any config value, optionally crossed
with a grid, plus one noise/random-delay seed per draw) and the metrics to compare. Every
variant runs on every draw with the *same* drawn values and the *same* seed, so the
comparison is paired; :mod:`fracsync.experiments.paired` gives per metric the mean paired
relative difference ``(m_B - m_A) / m_A``, its 95 % t-interval, the sign counts and a verdict
that names a winner only where the interval excludes 0.

The runs go through the sweep engine (:func:`fracsync.experiments.sweep.run_sweep`): a process
pool or a Dask cluster, resumable (a rerun computes only what is missing), one JSON record per
run. :func:`run_compare` writes::

    DIR/spec.toml      what defines the runs (base, seed, window, variants, population)
    DIR/compare.toml   the whole compare spec, copied
    DIR/runs/          one record per finished run (the sweep's store)
    DIR/summary.csv    one row per run: variant, draw, drawn values, status, metrics
    DIR/pairs.csv      one row per (comparison, stratum, metric, draw): m_A, m_B, d
    DIR/compare.csv    one row per (comparison, stratum, metric): the statistics; its first
                       ten columns are a claims row (claim, metric, population, n,
                       mean_rel_diff, ci_low, ci_high, wins_a, wins_b, verdict)
    DIR/compare.md     the same as a Markdown table
    DIR/variants.csv   one row per (variant, metric): mean, geometric mean, median, range
    DIR/fig_compare.png  paired relative differences with their intervals
    DIR/fig_pareto.png   steady error against effort, per variant (closed-loop bases)

Seeding: draw ``j`` takes its population values from
``default_rng(SeedSequence(root_seed, spawn_key=(j, 0)))`` (parameters in spec order,
components of a box in order) and runs with the seed ``SeedSequence(root_seed, spawn_key=(j,
1))`` (the measurement noise and a random delay come from it). A draw is therefore the same
whatever ``n``, the variants or the grid, and raising ``n`` keeps the finished runs.
"""

from __future__ import annotations

from .point import run_compare_point
from .reader import load_compare_spec
from .run import CompareResult, run_compare
from .spec import (
    CLOSED_LOOP_EXPERIMENT,
    CLOSED_LOOP_METRICS,
    CompareSpec,
    Comparison,
    PopulationParameter,
    describe_knowledge,
)
from .stats import CLAIM_COLUMNS, EXTRA_COLUMNS

__all__ = [
    "CLAIM_COLUMNS",
    "CLOSED_LOOP_EXPERIMENT",
    "CLOSED_LOOP_METRICS",
    "EXTRA_COLUMNS",
    "CompareResult",
    "CompareSpec",
    "Comparison",
    "PopulationParameter",
    "describe_knowledge",
    "load_compare_spec",
    "run_compare",
    "run_compare_point",
]
