"""``solve``: a whole trajectory of a delayed Caputo system in one call."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import check_callable, check_finite, check_positive_finite, expected
from .delay import DelaySpec
from .stepper import FractionalStepper, Solution

__all__ = ["solve"]

Array = NDArray[np.float64]


def solve(
    rhs: Callable[[float, Array, Array], Any],
    order: float | Sequence[float] | Array,
    y0: Any,
    *,
    t_final: float,
    dt: float,
    delays: Sequence[DelaySpec] = (),
    history: Any = None,
    memory: str = "exact",
    tol: float | None = None,
    corrector_iterations: int = 0,
    keep_every: int = 1,
) -> Solution:
    r"""Solve ``D^q y(t) = rhs(t, y(t), y_delayed)`` on ``[0, t_final]`` (Caputo, ``0 < q <= 1``).

    A thin loop over :class:`FractionalStepper` (same scheme, same arguments); see there.

    Parameters
    ----------
    rhs
        ``rhs(t, y, y_delayed) -> dy``; ``y_delayed[k] = y(t - tau_k)``.
    order
        A float or one per state, each in (0, 1]. ``q = 1`` reduces to the ordinary ODE.
    y0
        Initial state, shape ``(d,)``.
    t_final
        End time, ``>= dt``; the run has ``N = round(t_final / dt)`` steps.
    dt
        Step size.
    delays, history, memory, tol, corrector_iterations, keep_every
        As for :class:`FractionalStepper`.

    Returns
    -------
    Solution
        ``.t`` of shape ``(N + 1,)`` and ``.y`` of shape ``(N + 1, d)`` (fewer rows with
        ``keep_every > 1``).

    Raises
    ------
    ValueError
        For an invalid argument (the message names it).
    SimulationDiverged
        If the state becomes non-finite; ``exc.partial`` holds the trajectory up to there.

    Examples
    --------
    >>> from fracsync import solve
    >>> sol = solve(lambda t, y, yd: -y, 0.6, [1.0], t_final=10.0, dt=1e-3)
    >>> abs(sol.y[-1, 0] - 0.12011304499569668) < 1e-5
    True
    """
    check_callable("rhs", rhs)
    h = check_positive_finite("dt", dt)
    tf = check_finite("t_final", t_final)
    if tf < h * (1 - 1e-12):
        raise expected("t_final", f"finite and >= dt = {h!r}", t_final)
    n_steps = round(tf / h)

    def closed(t: float, y: Array, yd: Array, u: Any) -> Any:
        return rhs(t, y, yd)

    stepper = FractionalStepper(
        closed,
        order,
        y0,
        dt=h,
        delays=delays,
        history=history,
        memory=memory,
        tol=tol,
        corrector_iterations=corrector_iterations,
        keep_every=keep_every,
        capacity=n_steps,
    )
    for _ in range(n_steps):
        stepper.step(None)
    return stepper.trajectory
