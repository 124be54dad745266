"""Experiments: registered runnable studies and sweeps over their parameters.

An experiment is a callable ``run(config, seed) -> RunOutput`` registered by name with
:func:`register_experiment`; :func:`fracsync.experiments.sweep.run_sweep` runs it over a grid
and/or random samples of its parameters (see ``docs/sweeps.md``). Names load lazily, so the
command line starts without importing numpy.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

_EXPORTS = {
    "Experiment": ".registry",
    "RunOutput": ".registry",
    "get_experiment": ".registry",
    "list_experiments": ".registry",
    "register_experiment": ".registry",
}
__all__ = [
    "Experiment",
    "RunOutput",
    "get_experiment",
    "list_experiments",
    "register_experiment",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:
    from .registry import (
        Experiment,
        RunOutput,
        get_experiment,
        list_experiments,
        register_experiment,
    )
