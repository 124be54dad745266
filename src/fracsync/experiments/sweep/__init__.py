"""Parameter sweeps: one experiment run per point of a grid and/or random samples.

A sweep is described by a small TOML spec (see ``docs/sweeps.md``): an experiment, a root seed,
overrides of its defaults, a grid (cartesian product, in spec order, last key varying fastest),
optional random samples crossed with every grid point, and optional repeats. :func:`run_sweep`
runs every point through any :class:`concurrent.futures.Executor` and writes::

    DIR/spec.toml          the spec, copied (a rerun with a different spec is refused)
    DIR/runs/<run_id>.json one record per finished run (status, error, metrics, timing)
    DIR/runs/<run_id>.npz  its trajectories, when ``save_trajectories = true``
    DIR/summary.csv        one row per finished run: parameters, status, error, metrics
    DIR/timing.csv         wall time, host and process of each run (kept out of the summary)

Every file is written atomically (a temporary file in the same directory, then
:func:`os.replace`), so a killed sweep leaves only complete records and rerunning the same
command skips them. Run ``i`` (points in their deterministic order, repeats innermost) draws its
random streams from ``numpy.random.SeedSequence(root_seed).spawn(n_runs)[i]``, so the summary
does not depend on the executor, the number of workers or the chunking.

The package's modules: :mod:`.spec` (the spec and its points), :mod:`.run` (the driver and
the workers' side), :mod:`.records` (records, summary, resume checks).
"""

from ..pool import SerialExecutor
from .records import STATUSES, SweepResult
from .run import SweepError, provenance, run_sweep
from .spec import (
    DISTRIBUTIONS,
    MAX_RUNS,
    METRIC_BOUND,
    Distribution,
    RunPoint,
    SweepSpec,
    load_spec,
)

__all__ = [
    "DISTRIBUTIONS",
    "MAX_RUNS",
    "METRIC_BOUND",
    "STATUSES",
    "Distribution",
    "RunPoint",
    "SerialExecutor",
    "SweepError",
    "SweepResult",
    "SweepSpec",
    "load_spec",
    "provenance",
    "run_sweep",
]
