"""fracsync: robust predictive synchronization of uncertain fractional-order time-delay systems.

The places to start, all importable from here:

- the solver: :func:`solve` (a whole trajectory) and :class:`FractionalStepper` (one sample
  at a time, zero-order-held inputs), :class:`TimeVaryingDelay`;
- the systems: :func:`get_system` and :func:`list_systems` (the catalogue by name);
- the controller: :class:`SynchronizingController` built from a :class:`ControllerConfig`;
- the closed loop: :func:`simulate` returns a :class:`Result` (``.metrics()``,
  ``.to_dataframe()``, ``.plot()``, ``.save()``);
- the paper's examples: :func:`list_examples`, :func:`load_example` (the shipped config as a
  dict), :func:`run_example` (run one, with any value changed), :func:`reproduce` (the
  tables and figures into a folder) and :func:`compare` (variants over a paired population);
- a real loop: :func:`load_controller` (an experiment's controller, ``u = ctrl.step(t, x,
  y)`` from measurements only, with checkpoints; ``docs/deploy.md``).

The layers, from the bottom up (each imports only those below it): :mod:`fracsync.fde`,
:mod:`fracsync.systems`, :mod:`fracsync.fuzzy`, :mod:`fracsync.control`, :mod:`fracsync.viz`,
:mod:`fracsync.sim`, :mod:`fracsync.experiments` and :mod:`fracsync.cli`
(``docs/architecture.md``). The names load lazily: ``import fracsync`` imports none of numpy,
scipy or numba until one of them is used.
"""

from typing import TYPE_CHECKING

from ._errors import ConfigError, SimulationDiverged, SimulationError
from ._lazy import lazy_exports

__version__ = "0.1.0"

_EXPORTS = {
    "FractionalStepper": ".fde",
    "Solution": ".fde",
    "TimeVaryingDelay": ".fde",
    "solve": ".fde",
    "get_system": ".systems",
    "list_systems": ".systems",
    "ControllerConfig": ".control",
    "SynchronizingController": ".control",
    "Result": ".sim",
    "simulate": ".sim",
    "list_examples": ".experiments.examples",
    "load_example": ".experiments.examples",
    "run_example": ".experiments.examples",
    "reproduce": ".experiments.reproduce",
    "compare": ".experiments.compare:run_compare",
    "load_controller": ".experiments.deploy",
}
__all__ = [
    "ConfigError",
    "ControllerConfig",
    "FractionalStepper",
    "Result",
    "SimulationDiverged",
    "SimulationError",
    "Solution",
    "SynchronizingController",
    "TimeVaryingDelay",
    "__version__",
    "compare",
    "get_system",
    "list_examples",
    "list_systems",
    "load_controller",
    "load_example",
    "reproduce",
    "run_example",
    "simulate",
    "solve",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:
    from .control import ControllerConfig, SynchronizingController
    from .experiments.compare import run_compare as compare
    from .experiments.deploy import load_controller
    from .experiments.examples import list_examples, load_example, run_example
    from .experiments.reproduce import reproduce
    from .fde import FractionalStepper, Solution, TimeVaryingDelay, solve
    from .sim import Result, simulate
    from .systems import get_system, list_systems
