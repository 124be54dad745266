"""The fractional-order Duffing-Holmes time-delay pair of Example 1 (eqs. 46 and 47).

Both compute in numpy floats (a state that overflows becomes ``inf``, which the stepper
reports as :class:`~fracsync.SimulationDiverged`) and have a compiled right-hand side
(:meth:`DuffingMaster.compiled_rhs`), the same equation compiled
(:mod:`fracsync.systems._equations`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .._jit import jit_available
from ..fde import TimeVaryingDelay
from ..fde.compiled import CompiledRhs, single_rhs
from . import _equations as eq
from ._model import Model
from .base import Array, Structure, _chain_rhs, _input_scalar

__all__ = ["DuffingMaster", "DuffingSlave"]

_second = eq.duffing_second  # the equation run by the interpreter
_COEFFICIENTS = ("a3", "a1", "c", "b1", "b2", "b3", "F", "omega")


def _duffing(p: Any, t: float, x: Array, x_delayed: Array) -> Any:
    """The second equation of (46)/(47) without ``d`` and ``u``, with ``p``'s coefficients.

    In numpy floats (the entries of ``x``): no ``OverflowError`` on the way to divergence.
    """
    xd = x_delayed[0]
    return _second(t, x[0], x[1], xd[0], xd[1], p.a3, p.a1, p.c, p.b1, p.b2, p.b3, p.F, p.omega)


@dataclass(frozen=True)
class DuffingMaster(Model):
    r"""Duffing-Holmes master with delay, eq. (46) (Lin and Lee, 2011).

    .. math::

        D^q y_1 &= y_2 \\
        D^q y_2 &= -a_3 y_1^3 - a_1 y_1 - c\, y_2 + b_1 y_1(t-\tau) + b_2 y_1^2(t-\tau)
                   + b_3 y_2(t-\tau) + F \cos(\omega t)

    Parameters
    ----------
    a3, a1, c, b1, b2, b3, F, omega
        Coefficients; the defaults are the paper's (``a3 = 1/2.5^2``, ``a1 = 1``, ``c = 0.1``,
        ``b1 = b2 = 0.025``, ``b3 = 0.01``, ``F = 62.5``, ``omega = 1.29``).
    tau
        The delay (paper: 0.001), or a :class:`~fracsync.fde.TimeVaryingDelay`.
    order
        Caputo order ``q`` (paper: 0.98).
    x0
        Initial state ``(y1(0), y2(0))`` (paper: ``(0, 0)``).
    state_names
        Labels of the states (default ``x1, x2``).
    """

    a3: float = 1.0 / 2.5**2
    a1: float = 1.0
    c: float = 0.1
    b1: float = 0.025
    b2: float = 0.025
    b3: float = 0.01
    F: float = 62.5
    omega: float = 1.29
    tau: float | TimeVaryingDelay = 0.001
    order: float = 0.98
    x0: tuple[float, ...] = (0.0, 0.0)
    state_names: tuple[str, ...] | None = None

    structure: ClassVar[Structure] = "chain"
    dim: ClassVar[int] = 2

    @property
    def delays(self) -> tuple[Any, ...]:
        return (self.tau,)

    def g(self, t: float, y: Array, y_delayed: Array) -> Any:
        """The right-hand side of the last equation (``D^q y_2``), a numpy float."""
        return _duffing(self, t, y, y_delayed)

    def disturbance(self, t: float) -> Array:
        """The master has none (the forcing ``F cos(omega t)`` is part of ``g``)."""
        return np.zeros(1)

    def rhs(self, t: float, x: Array, x_delayed: Array, u: Any = None) -> Array:
        return _chain_rhs(x, self.g(t, x, x_delayed))

    def params(self) -> tuple[float, ...]:
        """The coefficients in the kernel's order: ``a3, a1, c, b1, b2, b3, F, omega``."""
        return tuple(getattr(self, k) for k in _COEFFICIENTS)

    def compiled_rhs(self) -> CompiledRhs | None:
        """:meth:`rhs` as a :class:`~fracsync.fde.CompiledRhs` (``None`` without numba)."""
        if not jit_available():
            return None
        return single_rhs(self.rhs, eq.DUFFING_MASTER, self.params(), takes_input=False)


@dataclass(frozen=True)
class DuffingSlave(Model):
    r"""Duffing-Holmes slave with delay and disturbance, eq. (47).

    .. math::

        D^q x_1 &= x_2 \\
        D^q x_2 &= -a_3 x_1^3 - a_1 x_1 - c\, x_2 + b_1 x_1(t-\tau) + b_2 x_1^2(t-\tau)
                   + b_3 x_2(t-\tau) + F \cos(\omega t) + d(t) + u(t)

    with ``d(t) = d_amp sin(d_freq t)``. Rewritten as eq. (48), ``D^q x_2 = f + u`` where the
    controller treats everything but ``u`` as unknown; :meth:`unknown` returns the part without
    the disturbance and :meth:`disturbance` returns ``d(t)``.

    Parameters
    ----------
    a3, a1, c, b1, b2, b3, F, omega
        Coefficients; defaults are the paper's (``a3 = 2.2/2.5^2``, ``a1 = 2.2/1.8``,
        ``c = 0.1``, ``b1 = b2 = 0.022``, ``b3 = 0.01``, ``F = 55``, ``omega = 1.29``).
    d_amp, d_freq
        The disturbance ``d(t) = d_amp sin(d_freq t)`` (paper: 0.7 and 1).
    tau, order
        Delay (0.001; or a :class:`~fracsync.fde.TimeVaryingDelay`) and Caputo order (0.98).
    x0
        Initial state ``(x1(0), x2(0))`` (paper: ``(1, -1)``).
    state_names, input_names
        Labels of the states (default ``x1, x2``) and of the input (default ``u1``).
    """

    a3: float = 2.2 / 2.5**2
    a1: float = 2.2 / 1.8
    c: float = 0.1
    b1: float = 0.022
    b2: float = 0.022
    b3: float = 0.01
    F: float = 55.0
    omega: float = 1.29
    d_amp: float = 0.7
    d_freq: float = 1.0
    tau: float | TimeVaryingDelay = 0.001
    order: float = 0.98
    x0: tuple[float, ...] = (1.0, -1.0)
    state_names: tuple[str, ...] | None = None
    input_names: tuple[str, ...] | None = None

    structure: ClassVar[Structure] = "chain"
    dim: ClassVar[int] = 2
    n_inputs: ClassVar[int] = 1

    @property
    def delays(self) -> tuple[Any, ...]:
        return (self.tau,)

    def f(self, t: float, x: Array, x_delayed: Array) -> Any:
        """The unknown function ``f`` of eq. (4) (without ``d``), a numpy float."""
        return _duffing(self, t, x, x_delayed)

    def unknown(self, t: float, x: Array, x_delayed: Array) -> Array:
        return np.array([self.f(t, x, x_delayed)])

    def known(self, t: float, x: Array, x_delayed: Array) -> Array:
        """No part of eq. (47) is assumed known (eq. 48)."""
        return np.zeros(1)

    def disturbance(self, t: float) -> Array:
        return np.array([self.d_amp * math.sin(self.d_freq * t)])

    def rhs(self, t: float, x: Array, x_delayed: Array, u: Any = None) -> Array:
        top = self.f(t, x, x_delayed) + self.d_amp * math.sin(self.d_freq * t) + _input_scalar(u)
        return _chain_rhs(x, top)

    def params(self) -> tuple[float, ...]:
        """The kernel's parameters: the coefficients of :class:`DuffingMaster`, then
        ``d_amp, d_freq``."""
        return (*(getattr(self, k) for k in _COEFFICIENTS), self.d_amp, self.d_freq)

    def compiled_rhs(self) -> CompiledRhs | None:
        """:meth:`rhs` as a :class:`~fracsync.fde.CompiledRhs` (``None`` without numba)."""
        if not jit_available():
            return None
        return single_rhs(self.rhs, eq.DUFFING_SLAVE, self.params())
