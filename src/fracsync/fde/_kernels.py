"""Compiled kernel of the held-input integrator's fast-memory step (the optional ``fast`` extra).

:func:`held_fast_step` is :meth:`HeldInputIntegrator.step_scaled` with ``memory="fast"``
for one group of states (one order): ``u = c u_in``, the corrector's lag sum from the
sum-of-exponentials memory (row 1 of ``tables[n mod 2W] @ state``) and
``y = ((y0 + corr) + L1 u) + R1 u`` -- the numpy path's operations in its order, except
that the lag sum runs left to right (numpy's is BLAS's), so ``y`` agrees to round-off; then
``u`` into the interval's ring slot (as ``fp`` and ``fm``). The rest of the memory's
bookkeeping (the count, the folds) stays with :class:`~fracsync.fde.fastmemory.FastMemory`
(:meth:`~fracsync.fde.fastmemory.FastMemory.appended`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .._jit import njit

__all__ = ["held_fast_invert", "held_fast_step"]

Array = NDArray[np.float64]


@njit(inline=True)
def _lag_sum(table: Array, flat: Array, out: Array) -> None:
    """``out = table @ flat``, each entry summed over ``j`` in ascending order; ``j`` outside,
    so that the ``d`` sums advance together along ``flat``'s rows (not one latency-bound sum
    at a time)."""
    for i in range(out.shape[0]):
        out[i] = 0.0
    for j in range(table.shape[0]):
        t = table[j]
        for i in range(out.shape[0]):
            out[i] += t * flat[j, i]


@njit(inline=True)  # compiled into each caller: once, not once more when linked
def held_fast_step(
    u: Array,
    c: float,
    uu: Array,
    y0: Array,
    table: Array,
    flat: Array,
    L1: Array,
    R1: Array,
    y: Array,
    state: Array,
    slot: int,
) -> bool:
    """``uu = c u``, ``y`` and ring slot ``slot`` of ``state``, in place; ``False`` (and ``y``
    and ``state`` untouched) if ``uu`` is not finite.

    ``table`` is row 1 (the corrector's weights, ``2J``) of ``tables[n mod 2W]`` of the
    memory's group, ``state`` its state (``(2, J, d)``), ``flat`` the same as ``(2J, d)`` and
    ``slot = n mod 2W``.
    """
    d = u.shape[0]
    tot = 0.0
    for i in range(d):
        uu[i] = u[i] * c
        tot += uu[i]
    if not math.isfinite(tot):  # one reduction; the exact test only if it is not finite
        for i in range(d):
            if not math.isfinite(uu[i]):
                return False
    _lag_sum(table, flat, y)
    for i in range(d):
        v = y0[i] + y[i]
        v = v + L1[i] * uu[i]
        y[i] = v + R1[i] * uu[i]
    for i in range(d):  # interval n: fp[n] = fm[n+1] = u (the input is held)
        state[0, slot, i] = uu[i]
        state[1, slot, i] = uu[i]
    return True


@njit(inline=True)
def held_fast_invert(
    target: Array,
    uu: Array,
    y0: Array,
    table: Array,
    flat: Array,
    L1: Array,
    R1: Array,
    y: Array,
    state: Array,
    slot: int,
) -> bool:
    """The inverse of :func:`held_fast_step`: the held input ``uu`` that takes the integrator
    to ``target``, then the step with it, in place; ``False`` (and ``y`` and ``state``
    untouched) if ``target`` or the input is not finite.

    ``uu = (target - (y0 + corr)) / (L1 + R1)`` with the corrector's lag sum ``corr``
    (summed as :func:`held_fast_step` sums it), ``y = ((y0 + corr) + L1 uu) + R1 uu`` and
    ``uu`` into ring slot ``slot`` (as ``fp`` and ``fm``).
    """
    d = target.shape[0]
    _lag_sum(table, flat, uu)  # into uu first: y is kept until the check has passed
    tot = 0.0
    for i in range(d):
        uu[i] = y0[i] + uu[i]  # the base y0 + corr
        tot += (target[i] - uu[i]) / (L1[i] + R1[i])
    if not math.isfinite(tot):
        return False
    for i in range(d):
        base = uu[i]
        v = (target[i] - base) / (L1[i] + R1[i])
        uu[i] = v
        w = base + L1[i] * v
        y[i] = w + R1[i] * v
    for i in range(d):  # interval n: fp[n] = fm[n+1] = uu (the input is held)
        state[0, slot, i] = uu[i]
        state[1, slot, i] = uu[i]
    return True
