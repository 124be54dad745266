"""The equations of the shipped systems, shared by their Python ``rhs`` and their kernels.

Each system's right-hand side is written once, as a function of numbers (``duffing_second``,
``wang``, ``liu``). The Python ``rhs`` of the dataclass calls it on numpy floats (so a state
that grows past 1e154 becomes ``inf`` and the stepper reports
:class:`~fracsync.SimulationDiverged`, where Python floats would raise ``OverflowError``);
the C kernels below (:class:`~fracsync.fde.compiled.RhsKernel`, compiled by numba on first
use and cached) call the same function compiled, so the two paths give the same numbers
bit for bit (``tests/systems/test_compiled_rhs.py``). Squares are written ``x * x``: numba
turns ``x ** 2`` into a product where the interpreter calls ``pow``, and the two differ in the
last bit for about 1 value in 1000; ``x ** 3.0`` is ``pow`` on both sides.

The kernels' parameter vectors are in the order of the dataclass fields they come from
(``params()`` of each system). Everything the kernels inline lives in this file, because
numba's cache is invalidated by the kernel's own file only.

The generic forms (:class:`~fracsync.systems.ChainSlave` and its kin) wrap user functions;
:func:`chain_kernel` and :func:`channel_kernel` compile them when they are numba functions
(once per process: they are made at run time and not cached).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import lru_cache
from typing import Any

import numpy as np

from .._jit import jit_available, jitable, njit
from ..fde.compiled import RhsKernel

carray: Any = None
if jit_available():  # numba is imported only when the kernels are on
    from numba import carray

__all__ = [
    "DUFFING_MASTER",
    "DUFFING_SLAVE",
    "LIU_SLAVE",
    "WANG_MASTER",
    "chain_kernel",
    "channel_kernel",
    "duffing_second",
    "liu",
    "wang",
]


# -- the equations ------------------------------------------------------------------------------
@jitable
def duffing_second(
    t: float,
    x1: float,
    x2: float,
    x1d: float,
    x2d: float,
    a3: float,
    a1: float,
    c: float,
    b1: float,
    b2: float,
    b3: float,
    F: float,
    omega: float,
) -> float:
    """The second equation of (46)/(47) without ``d`` and ``u``."""
    return (
        -a3 * x1**3.0
        - a1 * x1
        - c * x2
        + b1 * x1d
        + b2 * (x1d * x1d)
        + b3 * x2d
        + F * math.cos(omega * t)
    )


@jitable
def wang(
    t: float,
    y1: float,
    y2: float,
    y3: float,
    y1d: float,
    y2d: float,
    a: float,
    b: float,
    c: float,
    A1: float,
    A2: float,
    A3: float,
    w1: float,
    w2: float,
    w3: float,
) -> tuple[float, float, float]:
    """Eq. (52) with its disturbance ``d^m``."""
    return (
        (y3 - a * y1 + y1 * y2d) + A1 * math.cos(w1 * t),
        (c - b * y2 - y1d * y1d) + A2 * math.cos(w2 * t),
        (-y1d - y3) + A3 * math.sin(w3 * t),
    )


@jitable
def liu(
    x1: float, x2: float, x3: float, x1d: float, x3d: float, a: float, b: float, c: float, h: float
) -> tuple[float, float, float]:
    """The unknown functions ``F_i`` of eq. (53) (without ``d^s`` and ``u``)."""
    return (a * (x2 - x1), b * x1d - x1 * x3, -c * x3d + h * (x1 * x1))


@jitable(inline=True)
def liu_disturbance(
    t: float, A1: float, A2: float, A3: float, w1: float, w2: float, w3: float
) -> tuple[float, float, float]:
    """``d^s`` of eq. (53)."""
    return (A1 * math.sin(w1 * t), A2 * math.sin(w2 * t), A3 * math.cos(w3 * t))


# -- the C kernels (numba only) ---------------------------------------------------------------
def _duffing_master_c(t: float, xp: Any, xdp: Any, up: Any, pp: Any, dxp: Any) -> None:
    x, xd, p, dx = carray(xp, 2), carray(xdp, 2), carray(pp, 8), carray(dxp, 2)
    dx[0] = x[1]
    dx[1] = duffing_second(
        t, x[0], x[1], xd[0], xd[1], p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7]
    )


def _duffing_slave_c(t: float, xp: Any, xdp: Any, up: Any, pp: Any, dxp: Any) -> None:
    x, xd, u = carray(xp, 2), carray(xdp, 2), carray(up, 1)
    p, dx = carray(pp, 10), carray(dxp, 2)
    dx[0] = x[1]
    f = duffing_second(t, x[0], x[1], xd[0], xd[1], p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7])
    dx[1] = f + p[8] * math.sin(p[9] * t) + u[0]


def _wang_master_c(t: float, xp: Any, xdp: Any, up: Any, pp: Any, dxp: Any) -> None:
    x, xd, p, dx = carray(xp, 3), carray(xdp, 3), carray(pp, 9), carray(dxp, 3)
    dx[0], dx[1], dx[2] = wang(
        t, x[0], x[1], x[2], xd[0], xd[1], p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8]
    )


def _liu_slave_c(t: float, xp: Any, xdp: Any, up: Any, pp: Any, dxp: Any) -> None:
    x, xd, u = carray(xp, 3), carray(xdp, 3), carray(up, 3)
    p, dx = carray(pp, 10), carray(dxp, 3)
    F1, F2, F3 = liu(x[0], x[1], x[2], xd[0], xd[2], p[0], p[1], p[2], p[3])
    d1, d2, d3 = liu_disturbance(t, p[4], p[5], p[6], p[7], p[8], p[9])
    dx[0] = F1 + d1 + u[0]
    dx[1] = F2 + d2 + u[1]
    dx[2] = F3 + d3 + u[2]


DUFFING_MASTER = RhsKernel(_duffing_master_c, dim=2, n_delays=1, n_inputs=0, n_params=8)
DUFFING_SLAVE = RhsKernel(_duffing_slave_c, dim=2, n_delays=1, n_inputs=1, n_params=10)
WANG_MASTER = RhsKernel(_wang_master_c, dim=3, n_delays=1, n_inputs=0, n_params=9)
LIU_SLAVE = RhsKernel(_liu_slave_c, dim=3, n_delays=1, n_inputs=3, n_params=10)


# -- the generic forms, from user functions ----------------------------------------------------
@lru_cache(maxsize=64)  # one compiled kernel per set of functions, not one per call
def chain_kernel(
    f: Callable[..., Any],
    n: int,
    n_delays: int,
    *,
    takes_input: bool,
    d: Callable[..., Any] | None = None,
    known: Callable[..., Any] | None = None,
) -> RhsKernel:
    """The kernel of a chain of integrators whose last equation is ``f + u + d + known``.

    The sums are in the order of :meth:`ChainSlave.rhs` (``f``, ``u``, ``d``, ``known``);
    a master (``takes_input=False``) has ``g + d``.
    """
    nu = 1 if takes_input else 0
    has_d, has_known = d is not None, known is not None
    d_fn: Any = d if has_d else _zero_t
    k_fn: Any = known if has_known else _zero_txy

    def build() -> Any:
        from numba import cfunc

        from ..fde.compiled import _c_signature

        def c_rhs(t: float, xp: Any, xdp: Any, up: Any, pp: Any, dxp: Any) -> None:
            x, xd, dx = carray(xp, n), carray(xdp, (n_delays, n)), carray(dxp, n)
            for i in range(n - 1):
                dx[i] = x[i + 1]
            top = f(t, x, xd)
            if takes_input:
                top += carray(up, 1)[0]
            if has_d:
                top += d_fn(t)
            if has_known:
                top += k_fn(t, x, xd)
            dx[n - 1] = top

        return cfunc(_c_signature())(c_rhs)

    return RhsKernel(
        None, build=build, dim=n, n_delays=n_delays, n_inputs=nu, n_params=0, cache=False,
        name=f"chain({getattr(f, '__qualname__', f)})",
    )  # fmt: skip


@lru_cache(maxsize=64)
def channel_kernel(
    F: Callable[..., Any],
    dim: int,
    n_delays: int,
    *,
    takes_input: bool,
    d: Callable[..., Any] | None = None,
    known: Callable[..., Any] | None = None,
) -> RhsKernel:
    """The kernel of ``D^q x = F + u + d + known`` (one input per state), in that order."""
    nu = dim if takes_input else 0
    has_d, has_known = d is not None, known is not None
    d_fn: Any = d if has_d else _zeros_t
    k_fn: Any = known if has_known else _zeros_txy

    def build() -> Any:
        from numba import cfunc

        from ..fde.compiled import _c_signature

        def c_rhs(t: float, xp: Any, xdp: Any, up: Any, pp: Any, dxp: Any) -> None:
            x, xd, dx = carray(xp, dim), carray(xdp, (n_delays, dim)), carray(dxp, dim)
            out = F(t, x, xd)
            for i in range(dim):
                dx[i] = out[i]
            if takes_input:
                u = carray(up, dim)
                for i in range(dim):
                    dx[i] = dx[i] + u[i]
            if has_d:
                dd = d_fn(t)
                for i in range(dim):
                    dx[i] = dx[i] + dd[i]
            if has_known:
                kk = k_fn(t, x, xd)
                for i in range(dim):
                    dx[i] = dx[i] + kk[i]

        return cfunc(_c_signature())(c_rhs)

    return RhsKernel(
        None, build=build, dim=dim, n_delays=n_delays, n_inputs=nu, n_params=0, cache=False,
        name=f"channels({getattr(F, '__qualname__', F)})",
    )  # fmt: skip


# Stand-ins for absent parts (never called: the flags above are compile-time constants).
@njit
def _zero_t(t: float) -> float:  # pragma: no cover
    return 0.0


@njit
def _zero_txy(t: float, x: Any, xd: Any) -> float:  # pragma: no cover
    return 0.0


@njit
def _zeros_t(t: float) -> Any:  # pragma: no cover
    return np.zeros(1)


@njit
def _zeros_txy(t: float, x: Any, xd: Any) -> Any:  # pragma: no cover
    return np.zeros(1)
