"""Caputo numerics: product-integration weights, memory backends, delays, the stepper, ``solve``.

This layer knows nothing of fuzzy systems, controllers or files. Its names load lazily: a
model that only needs :class:`TimeVaryingDelay` does not import the stepper's compiled kernels.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

_EXPORTS = {
    "CompiledRhs": ".compiled",
    "ExactMemory": ".memory",
    "FastMemory": ".fastmemory",
    "FractionalStepper": ".stepper",
    "Solution": ".stepper",
    "TimeVaryingDelay": ".delay",
    "abm_weights": ".weights",
    "compile_rhs": ".compiled",
    "make_memory": ".stepper",
    "solve": "._solve",
    "stack_rhs": ".compiled",
}
__all__ = [
    "CompiledRhs",
    "ExactMemory",
    "FastMemory",
    "FractionalStepper",
    "Solution",
    "TimeVaryingDelay",
    "abm_weights",
    "compile_rhs",
    "make_memory",
    "solve",
    "stack_rhs",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:
    from ._solve import solve
    from .compiled import CompiledRhs, compile_rhs, stack_rhs
    from .delay import TimeVaryingDelay
    from .fastmemory import FastMemory
    from .memory import ExactMemory
    from .stepper import FractionalStepper, Solution, make_memory
    from .weights import abm_weights
