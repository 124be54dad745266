"""Delayed-state lookup for the stepper (Bhalekar & Daftardar-Gejji, 2011).

With ``tau >= dt`` the delayed value ``y(t_{n+1} - tau)`` needed by the corrector of step ``n``
depends on samples ``0 .. n`` only, which are already known: no extra predictor is needed.
Delays that are whole multiples of ``dt`` read a stored sample exactly; others interpolate
linearly between the two neighbouring samples. Before ``t = 0`` the history function is used.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import check_callable, check_positive_finite

__all__ = ["DelayBuffer", "DelaySpec", "TimeVaryingDelay"]

Array = NDArray[np.float64]

#: Relative slack when deciding that ``tau / dt`` is a whole number or that ``tau >= dt``.
_GRID_RTOL = 1e-9


@dataclass(frozen=True)
class TimeVaryingDelay:
    """A time-varying delay ``tau(t)`` with a known bound.

    Parameters
    ----------
    func
        ``tau(t) -> float``; it must satisfy ``dt <= tau(t) <= max_delay`` at every step.
    max_delay
        The bound, which sizes the delay buffer (so memory stays bounded).
    """

    func: Callable[[float], float]
    max_delay: float

    def __post_init__(self) -> None:
        check_callable("TimeVaryingDelay.func", self.func)
        check_positive_finite("TimeVaryingDelay.max_delay", self.max_delay)


DelaySpec = float | Callable[[float], float] | TimeVaryingDelay


class DelayBuffer:
    """Past samples of ``y`` and the history function, read at ``t - tau_k``.

    The samples live in a ring whose length covers the largest delay; an unbounded
    time-varying delay (a bare callable) makes the ring grow instead.

    Parameters
    ----------
    delays
        Each a float ``tau >= dt``, a callable ``tau(t)``, or a :class:`TimeVaryingDelay`.
    dt
        Step size.
    y0
        Initial state, sample 0.
    history
        ``None`` (constant history ``y0``), a constant vector, or ``phi(t)`` for ``t <= 0``.
    """

    def __init__(
        self,
        delays: Sequence[DelaySpec],
        dt: float,
        y0: Array,
        history: Any = None,
        max_steps: int | None = None,
    ) -> None:
        self._dt = dt
        self._d = y0.shape[0]
        self._hist_const: Array | None = None
        self._hist_func: Callable[[float], Any] | None = None
        if history is None:
            self._hist_const = y0.copy()
        elif callable(history):
            self._hist_func = history
            self._check_history(history(0.0), "history(0.0)")
        else:
            self._hist_const = self._check_history(history, "history")
        self._fixed: list[tuple[int, int, float]] = []  # (slot, whole part, fraction)
        self._varying: list[tuple[int, Callable[[float], float], float]] = []  # (slot, f, bound)
        max_lag = 1
        unbounded = False
        for k, tau in enumerate(delays):
            if isinstance(tau, TimeVaryingDelay):
                self._varying.append((k, tau.func, float(tau.max_delay)))
                if tau.max_delay < dt * (1 - _GRID_RTOL):
                    raise ValueError(
                        f"delays[{k}]: max_delay {tau.max_delay!r} is below dt = {dt!r}"
                    )
                max_lag = max(max_lag, math.ceil(tau.max_delay / dt) + 1)
            elif callable(tau):
                self._varying.append((k, tau, math.inf))
                unbounded = True
            else:
                try:
                    v = float(tau)
                except (TypeError, ValueError):
                    raise ValueError(
                        f"delays[{k}] must be a number, a callable or a TimeVaryingDelay, "
                        f"got {tau!r}"
                    ) from None
                self._check_tau(k, v)
                kappa = v / dt
                whole = round(kappa)
                if abs(kappa - whole) <= _GRID_RTOL * max(1.0, kappa):
                    self._fixed.append((k, int(whole), 0.0))
                else:
                    whole = math.floor(kappa)
                    self._fixed.append((k, int(whole), kappa - whole))
                max_lag = max(max_lag, math.ceil(kappa) + 1)
        self.n_delays = len(delays)
        full = max_lag + 2
        if unbounded:
            self._cap, self._grow_to = 1024, math.inf
        elif max_steps is not None and max_steps + 3 < full:
            # A delay longer than the run: samples older than t = 0 come from the history,
            # so the ring needs the run's length only (it grows if the run goes on).
            self._cap, self._grow_to = max_steps + 3, float(full)
        else:
            self._cap, self._grow_to = full, float(full)
        self._grows = self._cap < self._grow_to
        self.max_lag = max_lag
        self._ring = np.empty((self._cap, self._d))
        self._ring[0] = y0
        self._n = 0  # index of the newest stored sample
        # Two output buffers, alternated, so the caller may hold one step's value while the
        # next one is filled.
        self._out = [np.empty((self.n_delays, self._d)) for _ in range(2)]
        self._flip = 0

    def _check_tau(self, k: int, tau: float) -> None:
        if not math.isfinite(tau):
            raise ValueError(f"delays[{k}] must be finite, got {tau!r}")
        if tau < self._dt * (1 - _GRID_RTOL):
            raise ValueError(
                f"delays[{k}] = {tau!r} is shorter than dt = {self._dt!r}; "
                "the scheme needs tau >= dt"
            )

    def _check_history(self, value: Any, what: str) -> Array:
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"history: {what} must be {self._d} numbers, got {value!r}") from None
        if arr.shape == () and self._d == 1:
            arr = arr.reshape(1)  # a scalar history of a scalar system, like y0
        if arr.shape != (self._d,):
            raise ValueError(f"history: {what} must have shape ({self._d},), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"history: {what} must be finite, got {arr!r}")
        return arr

    def grid_lags(self) -> tuple[list[int], Array] | None:
        """``(lags, history)`` if every delay is a fixed whole number of samples, else ``None``.

        Then ``y(t_n - tau_k)`` is sample ``n - lags[k]``, or the constant ``history`` before
        ``t = 0``: what the stepper's compiled path reads without calling :meth:`lookup`.
        """
        if self._varying or self._hist_const is None or self._grows:
            return None
        lags = [0] * self.n_delays
        for slot, whole, frac in self._fixed:
            if frac != 0.0:
                return None
            lags[slot] = whole
        return lags, self._hist_const

    @property
    def capacity(self) -> int:
        """Length of the ring of past samples."""
        return self._cap

    def _history(self, s: float) -> Array:
        if self._hist_const is not None:
            return self._hist_const
        assert self._hist_func is not None
        return self._check_history(self._hist_func(s), f"history({s!r})")

    def push(self, y: Array) -> None:
        """Store the next sample."""
        n = self._n + 1
        if self._grows and n >= self._cap:
            cap = int(min(2 * self._cap, self._grow_to))
            ring = np.empty((cap, self._d))
            ring[: self._cap] = self._ring  # no wrap-around has happened while growing
            self._ring, self._cap = ring, cap
            self._grows = cap < self._grow_to
        self._ring[n % self._cap] = y
        self._n = n

    def _read(self, x: float, s: float) -> Array:
        """Value at fractional sample index ``x`` (time ``s``); needs ``x <= newest``."""
        if x < 0.0:
            return self._history(s)
        i = math.floor(x)
        w = x - i
        a = self._ring[i % self._cap]
        if w <= _GRID_RTOL:
            return a
        return (1.0 - w) * a + w * self._ring[(i + 1) % self._cap]

    def lookup(self, n_next: int) -> Array:
        """Delayed states ``y(t_{n_next} - tau_k)``, shape ``(n_delays, d)``.

        Valid while sample ``n_next - 1`` is the newest stored one.
        """
        out = self._out[self._flip]
        self._flip ^= 1
        t = n_next * self._dt
        cap = self._cap
        for slot, whole, frac in self._fixed:
            idx = n_next - whole
            if frac == 0.0:
                out[slot] = (
                    self._ring[idx % cap] if idx >= 0 else self._history(t - whole * self._dt)
                )
            else:
                x = idx - frac
                out[slot] = self._read(x, t - (whole + frac) * self._dt)
        for slot, func, bound in self._varying:
            tau = float(func(t))
            self._check_tau(slot, tau)
            if tau > bound * (1 + _GRID_RTOL):
                raise ValueError(
                    f"delays[{slot}]: tau({t!r}) = {tau!r} exceeds its max_delay {bound!r}"
                )
            kappa = tau / self._dt
            whole = round(kappa)
            if abs(kappa - whole) <= _GRID_RTOL * max(1.0, kappa):
                kappa = float(whole)
            out[slot] = self._read(n_next - kappa, t - tau)
        return out
