"""fracsync: robust predictive synchronization of uncertain fractional-order time-delay systems.

The layers, from the bottom up (each imports only those below it):

- :mod:`fracsync.fde` -- Caputo solver with delays and zero-order-held inputs;
- :mod:`fracsync.systems` -- master and slave models;
- :mod:`fracsync.fuzzy` -- the recurrent non-singleton type-2 fuzzy neural network;
- :mod:`fracsync.control` -- feedback design, compensators, the predictive controller;
- :mod:`fracsync.sim` -- the closed loop and its metrics;
- :mod:`fracsync.experiments` -- the paper's examples, ``reproduce`` and sweeps;
- :mod:`fracsync.viz` and :mod:`fracsync.cli`.

The names below are the places to start; they load lazily (``import fracsync`` imports none of
numpy, scipy or numba until one of them is used).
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
    "get_system",
    "list_systems",
    "simulate",
    "solve",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:
    from .control import ControllerConfig, SynchronizingController
    from .fde import FractionalStepper, Solution, TimeVaryingDelay, solve
    from .sim import Result, simulate
    from .systems import get_system, list_systems
