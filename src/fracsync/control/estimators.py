r"""The time-delay estimate (TDE) of a plant's unknown part, from what the plant did.

The controlled state ``x_c`` of eq. (4) (the last state of a chain, or a channel's state)
obeys ``D^q x_c = f + d + b u`` with ``u`` held over each sample. Whatever ``f + d`` is, over
``[t_{k-1}, t_k)`` the measured ``x_c`` moved as if the held input

.. math::  v_{k-1}: \quad x_c(t_k) = x_c(t_0) + \sum_{j=0}^{k-1} B[k - j] \, v_j

had driven it (the held-input ABM weights ``B``, :mod:`fracsync.fde.integrator`; ``v_j`` the
held-equivalent ``D^q x_c`` of interval ``j``). So

.. math::  \widehat{(f + d)}_k = v_{k-1} - b_0 u_{k-1}

estimates ``f + d`` one sample late, from the measured states and the *applied* input only
(time-delay estimation; Youcef-Toumi & Ito 1990 for ``q = 1``). ``v_{k-1}`` is
:meth:`~fracsync.fde.integrator.HeldInputIntegrator.step_to` (the inverse of the held step: exact
memory O(k), fast memory O(1) per sample). The inversion divides by ``B[1] = dt^q / Gamma(1 +
q)``, so measurement noise of size ``sigma`` comes out about ``sigma / B[1]`` (10^3 sigma at
``dt = 1e-3``): a first-order low-pass (``time_constant``) trades lag for noise.

The estimate belongs to the interval ``[t_{k-1}, t_k)``; it is applied over ``[t_k, t_{k+1})``.
With ``extrapolate`` the value :meth:`TimeDelayEstimator.update` returns is the linear
extrapolation one sample ahead, ``2 F_k - F_{k-1}`` (an error of order ``dt^2`` in place of
``dt`` for a smooth ``f + d``; white noise on it grows by ``sqrt(5)``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .._validation import check_nonnegative, check_positive_finite, check_scalar_order
from .design import fractional_step

__all__ = ["TimeDelayEstimator", "newest_weight"]

Array = NDArray[np.float64]


def newest_weight(order: float, dt: float) -> float:
    """``B[1] = dt^q / Gamma(1 + q)``: the weight of the newest held input in its integral
    (:func:`fracsync.control.design.fractional_step`)."""
    return fractional_step(order, dt)


class TimeDelayEstimator:
    r"""The TDE of ``f + d`` in ``D^q x_c = f + d + b u`` (module docstring).

    Parameters
    ----------
    order
        ``q`` of the controlled state, in ``(0, 1]``.
    dt
        The sample time.
    input_gain
        The nominal input gain ``b0`` (> 0).
    time_constant
        ``T_f >= 0`` of the first-order low-pass on the estimate (0: none).
    memory
        ``"exact"`` or ``"fast"``: the inverted integral's memory.
    extrapolate
        Return the estimate extrapolated one sample ahead (module docstring);
        :attr:`estimate` stays the interval's.

    Notes
    -----
    Per sample ``k``, in order: :meth:`update` with the measured ``x_c(t_k)`` (returns the
    estimate, 0 at ``k = 0``: nothing has been seen yet), then :meth:`applied` with the input
    the plant is given over ``[t_k, t_{k+1})``. Until :meth:`applied` is called for a sample,
    the input is taken as 0.

    Examples
    --------
    A plant ``D^q x = 3 + u`` with ``u = -1`` held: from the second sample on the estimate is
    the unknown 3, to round-off.

    >>> from fracsync.fde.integrator import HeldInputIntegrator
    >>> plant = HeldInputIntegrator(0.9, [0.5], dt=0.01)
    >>> tde = TimeDelayEstimator(0.9, 0.01)
    >>> x = 0.5
    >>> for k in range(5):
    ...     est = tde.update(x)
    ...     tde.applied(-1.0)
    ...     x = float(plant.step([3.0 - 1.0])[0])
    >>> round(est, 9)
    3.0
    """

    def __init__(
        self,
        order: float,
        dt: float,
        *,
        input_gain: float = 1.0,
        time_constant: float = 0.0,
        memory: str = "fast",
        extrapolate: bool = False,
    ) -> None:
        self.order = check_scalar_order(order)
        self.dt = check_positive_finite("dt", dt)
        self.input_gain = check_positive_finite("input_gain", input_gain)
        tf = check_nonnegative("time_constant", time_constant)
        self.time_constant = tf
        self._alpha = self.dt / (tf + self.dt)
        self.memory = memory
        self.extrapolate = bool(extrapolate)
        self.reset()

    def reset(self) -> None:
        """Back to before the first sample."""
        from ..fde.integrator import HeldInputIntegrator

        # the deviation x_c - x_c(t_0), so the integrator is built before x_c(t_0) is known
        self._integ = HeldInputIntegrator(self.order, [0.0], dt=self.dt, memory=self.memory)
        self._x0 = math.nan
        self._y = np.zeros(1)
        self._u = 0.0
        self._raw = 0.0
        self._est = 0.0
        self._k = 0

    @property
    def ready(self) -> bool:
        """Whether an estimate exists (from the second sample on)."""
        return self._k >= 2

    @property
    def raw(self) -> float:
        """The last unfiltered estimate ``v_{k-1} - b0 u_{k-1}`` (0 before :attr:`ready`)."""
        return self._raw

    @property
    def estimate(self) -> float:
        """The last (filtered) estimate, as :meth:`update` returned it."""
        return self._est

    def update(self, x_c: float) -> float:
        """Take the measured ``x_c(t_k)``; return the estimate of ``f + d`` over the last sample
        (with ``extrapolate``: over the next one).

        Raises ``ValueError`` for a non-finite ``x_c``.
        """
        xv = float(x_c)
        if not math.isfinite(xv):
            raise ValueError(f"x_c must be finite, got {x_c!r}")
        k = self._k
        self._k = k + 1
        if k == 0:
            self._x0 = xv
            return self._est
        self._y[0] = xv - self._x0
        v = float(self._integ.step_to(self._y)[0])
        raw = v - self.input_gain * self._u
        self._raw = raw
        self._u = 0.0  # until applied() says what the next interval's input is
        prev = self._est
        if k == 1:
            self._est = raw  # the filter starts at the first estimate
            return raw
        self._est += self._alpha * (raw - self._est)
        if self.extrapolate:
            return 2.0 * self._est - prev
        return self._est

    def applied(self, u: float) -> None:
        """The input the plant is given over ``[t_k, t_{k+1})`` (after any actuator limit)."""
        self._u = float(u)
