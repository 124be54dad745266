"""The nonidentical pair of Example 2: the master (52) and the Liu time-delay slave (53).

Both are ``"channels"`` systems: every state has its own input, so each channel is controlled
as a chain of length one (``n = 1``) with its own controller. Both compute in numpy floats and
have a compiled right-hand side (``compiled_rhs()``), the same equations compiled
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
from .base import Array, Structure, _input_vector

__all__ = ["LiuSlave", "WangMaster"]

_wang = eq.wang  # the equations run by the interpreter
_liu = eq.liu
_liu_disturbance = eq.liu_disturbance


@dataclass(frozen=True)
class WangMaster(Model):
    r"""The time-delay master of Example 2, eq. (52) (Wang et al. 2014).

    .. math::

        D^q y_1 &= y_3 - a y_1 + y_1 y_2(t-\tau) + d^m_1(t) \\
        D^q y_2 &= c - b y_2 - y_1^2(t-\tau) + d^m_2(t) \\
        D^q y_3 &= -y_1(t-\tau) - y_3 + d^m_3(t)

    with ``d^m = (A_1 cos(w_1 t), A_2 cos(w_2 t), A_3 sin(w_3 t))``.

    Parameters
    ----------
    a, b, c
        Coefficients (paper: 3, 0.1, 1).
    dist_amp, dist_freq
        ``(A_1, A_2, A_3)`` (paper: 0.1, 0.2, 0.1) and ``(w_1, w_2, w_3)`` (10, 20, 10).
    tau, order
        Delay (0.01; or a :class:`~fracsync.fde.TimeVaryingDelay`) and Caputo order (0.92).
    x0
        Initial state (paper: ``(0.1, 4, 0.5)``).
    state_names
        Labels of the states (default ``x1 .. x3``).
    """

    a: float = 3.0
    b: float = 0.1
    c: float = 1.0
    dist_amp: tuple[float, float, float] = (0.1, 0.2, 0.1)
    dist_freq: tuple[float, float, float] = (10.0, 20.0, 10.0)
    tau: float | TimeVaryingDelay = 0.01
    order: float = 0.92
    x0: tuple[float, ...] = (0.1, 4.0, 0.5)
    state_names: tuple[str, ...] | None = None

    structure: ClassVar[Structure] = "channels"
    dim: ClassVar[int] = 3
    triples: ClassVar[tuple[str, ...]] = ("dist_amp", "dist_freq")

    @property
    def delays(self) -> tuple[Any, ...]:
        return (self.tau,)

    def disturbance(self, t: float) -> Array:
        (A1, A2, A3), (w1, w2, w3) = self.dist_amp, self.dist_freq
        return np.array([A1 * math.cos(w1 * t), A2 * math.cos(w2 * t), A3 * math.sin(w3 * t)])

    def rhs(self, t: float, x: Array, x_delayed: Array, u: Any = None) -> Array:
        xd = x_delayed[0]
        return np.array(_wang(t, x[0], x[1], x[2], xd[0], xd[1], *self.params()))

    def params(self) -> tuple[float, ...]:
        """The kernel's parameters: ``a, b, c``, then ``dist_amp`` and ``dist_freq``."""
        return (self.a, self.b, self.c, *self.dist_amp, *self.dist_freq)

    def compiled_rhs(self) -> CompiledRhs | None:
        """:meth:`rhs` as a :class:`~fracsync.fde.CompiledRhs` (``None`` without numba)."""
        if not jit_available():
            return None
        return single_rhs(self.rhs, eq.WANG_MASTER, self.params(), takes_input=False)


@dataclass(frozen=True)
class LiuSlave(Model):
    r"""The Liu fractional-order time-delay slave of Example 2, eq. (53) (Wang et al. 2014).

    .. math::

        D^q x_1 &= a (x_2 - x_1) + d^s_1(t) + u_1 \\
        D^q x_2 &= b x_1(t-\tau) - x_1 x_3 + d^s_2(t) + u_2 \\
        D^q x_3 &= -c x_3(t-\tau) + h x_1^2 + d^s_3(t) + u_3

    with ``d^s = (A_1 sin(w_1 t), A_2 sin(w_2 t), A_3 cos(w_3 t))``.

    Parameters
    ----------
    a, b, c, h
        Coefficients (paper: 10, 40, 2.5, 4).
    dist_amp, dist_freq
        ``(A_1, A_2, A_3)`` (paper: 0.1, -0.3, -0.5) and ``(w_1, w_2, w_3)`` (20, 10, 10).
    tau, order
        Delay (0.01; or a :class:`~fracsync.fde.TimeVaryingDelay`) and Caputo order (0.92).
    x0
        Initial state (paper: ``(1.2, 2.4, 11)``).
    state_names, input_names
        Labels of the states (default ``x1 .. x3``) and inputs (default ``u1 .. u3``).
    """

    a: float = 10.0
    b: float = 40.0
    c: float = 2.5
    h: float = 4.0
    dist_amp: tuple[float, float, float] = (0.1, -0.3, -0.5)
    dist_freq: tuple[float, float, float] = (20.0, 10.0, 10.0)
    tau: float | TimeVaryingDelay = 0.01
    order: float = 0.92
    x0: tuple[float, ...] = (1.2, 2.4, 11.0)
    state_names: tuple[str, ...] | None = None
    input_names: tuple[str, ...] | None = None

    structure: ClassVar[Structure] = "channels"
    dim: ClassVar[int] = 3
    triples: ClassVar[tuple[str, ...]] = ("dist_amp", "dist_freq")
    n_inputs: ClassVar[int] = 3

    @property
    def delays(self) -> tuple[Any, ...]:
        return (self.tau,)

    def unknown(self, t: float, x: Array, x_delayed: Array) -> Array:
        """The per-channel unknown functions ``F_i(x, x(t - tau))`` (without ``d^s``)."""
        xd = x_delayed[0]
        return np.array(_liu(x[0], x[1], x[2], xd[0], xd[2], self.a, self.b, self.c, self.h))

    def known(self, t: float, x: Array, x_delayed: Array) -> Array:
        return np.zeros(3)

    def disturbance(self, t: float) -> Array:
        return np.array(_liu_disturbance(t, *self.dist_amp, *self.dist_freq))

    def rhs(self, t: float, x: Array, x_delayed: Array, u: Any = None) -> Array:
        return self.unknown(t, x, x_delayed) + self.disturbance(t) + _input_vector(u, 3)

    def params(self) -> tuple[float, ...]:
        """The kernel's parameters: ``a, b, c, h``, then ``dist_amp`` and ``dist_freq``."""
        return (self.a, self.b, self.c, self.h, *self.dist_amp, *self.dist_freq)

    def compiled_rhs(self) -> CompiledRhs | None:
        """:meth:`rhs` as a :class:`~fracsync.fde.CompiledRhs` (``None`` without numba)."""
        if not jit_available():
            return None
        return single_rhs(self.rhs, eq.LIU_SLAVE, self.params())
