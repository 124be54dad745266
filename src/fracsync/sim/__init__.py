"""The closed loop ``simulate(...) -> Result``, reference signals, noise, metrics.

Knows nothing of the command line or files other than a result's own ``save``.
"""

from .loop import Controller, Plant, SampledPlant, simulate
from .metrics import control_metrics, error_metrics
from .references import (
    CallableReference,
    MultiSine,
    Reference,
    Sinusoid,
    SquarePulse,
    Staircase,
    caputo_l1,
    is_reference_function,
    reference_function,
)
from .result import Result

__all__ = [
    "CallableReference",
    "Controller",
    "MultiSine",
    "Plant",
    "Reference",
    "Result",
    "SampledPlant",
    "Sinusoid",
    "SquarePulse",
    "Staircase",
    "caputo_l1",
    "control_metrics",
    "error_metrics",
    "is_reference_function",
    "reference_function",
    "simulate",
]
