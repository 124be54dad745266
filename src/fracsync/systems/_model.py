"""The one ``__post_init__`` of the models: every field checked and normalised by its name.

A model is a frozen dataclass deriving from :class:`Model`; it declares its fields and
nothing else (no ``__post_init__`` of its own). The field's name says what it is:

=====================  ======================================================================
``order``              the Caputo order, a number in ``(0, 1]``
``tau``                one delay: a positive number or a :class:`~fracsync.fde.TimeVaryingDelay`
``delays``             a sequence of those (one number is one delay)
``n``, ``dim``         the number of states, an integer ``>= 1``
``x0``                 the initial state, ``dim`` finite numbers (``None``: zeros)
in ``functions``       the model's functions (callable)
in ``optional``        optional functions (callable or ``None``)
``state_names``        ``dim`` distinct labels (``None``: ``x1 .. xn``)
``input_names``        ``n_inputs`` labels of a slave's inputs (``None``: ``u1 .. um``)
in ``triples``         three finite numbers (Example 2's disturbance amplitudes, frequencies)
any other name         a finite coefficient (a float)
=====================  ======================================================================

Fields are checked in declaration order, so ``x0`` (declared after ``n``/``dim``) is checked
against the normalised dimension. The labels name the columns of
:meth:`fracsync.sim.Result.to_dataframe` and the axes of :meth:`fracsync.sim.Result.plot`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from .._validation import (
    check_callable,
    check_finite,
    check_positive_finite,
    check_positive_int,
    check_scalar_order,
    expected,
    finite_tuple,
    names_tuple,
)
from ..fde import TimeVaryingDelay

__all__ = ["Model", "check_delay", "check_delays", "check_x0"]


def check_delay(value: Any, name: str = "tau") -> Any:
    """A positive finite float, or a :class:`~fracsync.fde.TimeVaryingDelay` (kept as is)."""
    if isinstance(value, TimeVaryingDelay):
        return value
    try:
        return check_positive_finite(name, value)
    except ValueError:
        raise expected(name, "a positive finite number or a TimeVaryingDelay", value) from None


def check_delays(value: Any, name: str = "delays") -> tuple[Any, ...]:
    """A tuple of delays (:func:`check_delay`); one number is one delay."""
    if isinstance(value, (int, float, TimeVaryingDelay)):
        value = (value,)
    try:
        items = tuple(value)
    except TypeError:
        raise expected(name, "a sequence of positive numbers", value) from None
    return tuple(check_delay(tau, name) for tau in items)


def check_x0(value: Any, dim: int, name: str = "x0") -> tuple[float, ...]:
    """``dim`` finite numbers as a tuple of floats (``None``: zeros)."""
    if value is None:
        return (0.0,) * dim
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise expected(name, f"a finite vector of length {dim}", value) from None
    if arr.shape != (dim,) or not np.all(np.isfinite(arr)):
        raise expected(name, f"a finite vector of length {dim}", value)
    return tuple(float(v) for v in arr)


def _state_names(model: Any, name: str, value: Any) -> tuple[str, ...]:
    return names_tuple(name, value, int(model.dim), lambda i: f"x{i}")


def _input_names(model: Any, name: str, value: Any) -> tuple[str, ...]:
    return names_tuple(name, value, int(model.n_inputs), lambda i: f"u{i}")


_CHECKS: dict[str, Callable[[Any, str, Any], Any]] = {
    "order": lambda m, name, v: check_scalar_order(v, name),
    "tau": lambda m, name, v: check_delay(v, name),
    "delays": lambda m, name, v: check_delays(v, name),
    "n": lambda m, name, v: check_positive_int(name, v),
    "dim": lambda m, name, v: check_positive_int(name, v),
    "x0": lambda m, name, v: check_x0(v, int(m.dim), name),
    "state_names": _state_names,
    "input_names": _input_names,
}


class Model:
    """Base of the models: a ``__post_init__`` that checks every field by its name.

    See the module's table. A subclass names its function fields in ``functions`` and
    ``optional`` and its three-number fields in ``triples``.
    """

    functions: ClassVar[tuple[str, ...]] = ()
    optional: ClassVar[tuple[str, ...]] = ()
    triples: ClassVar[tuple[str, ...]] = ()

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            check = _CHECKS.get(f.name)
            if f.name in self.functions or f.name in self.optional:
                check_callable(f.name, value, optional=f.name in self.optional)
            elif check is not None:
                value = check(self, f.name, value)
            elif f.name in self.triples:
                value = finite_tuple(f.name, value, 3)
            else:
                value = check_finite(f.name, value)
            object.__setattr__(self, f.name, value)
