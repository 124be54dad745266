"""Reference signals for tracking, with the Caputo derivatives the control law needs.

For a chain-of-integrators plant of dimension ``n`` the tracking error is
``e = x - y`` with ``y = [r, D^q r, ..., (D^q)^{n-1} r]`` (eq. 5) and the law (6) needs
``D^q y_n = (D^q)^n r``. A reference therefore tabulates, on the simulation grid, both the
vector ``y`` and its componentwise Caputo derivative ``D^q y``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "CallableReference",
    "Reference",
    "Sinusoid",
    "SquarePulse",
    "caputo_l1",
]

Array = NDArray[np.float64]


class Reference(Protocol):
    """Anything that can tabulate ``y`` and ``D^q y`` on a uniform grid."""

    def tabulate(self, t: Array, order: float, dim: int) -> tuple[Array, Array]:
        """Return ``(Y, DY)`` of shape ``(len(t), dim)``: ``Y[:, k] = (D^q)^k r``."""
        ...


def caputo_l1(values: Array, dt: float, order: float) -> Array:
    r"""Caputo derivative of uniformly sampled values by the L1 scheme.

    ``D^q c(t_n) ~ h^{-q} / Gamma(2-q) * sum_{j<n} b_{n-1-j} (c_{j+1} - c_j)`` with
    ``b_k = (k+1)^{1-q} - k^{1-q}``, of order ``2 - q`` for smooth ``c``; evaluated for all ``n``
    at once by FFT convolution (O(N log N)). For ``q = 1`` it is the second-order centred
    difference (``numpy.gradient``).

    Parameters
    ----------
    values
        Samples ``c(t_0), ..., c(t_N)``.
    dt
        Grid step.
    order
        ``q`` in (0, 1].
    """
    c = np.asarray(values, dtype=np.float64)
    if order == 1.0:
        return np.gradient(c, dt, edge_order=2)
    n = c.shape[0]
    k = np.arange(n - 1, dtype=np.float64)
    b = (k + 1.0) ** (1.0 - order) - k ** (1.0 - order)
    diffs = np.diff(c)
    out = np.zeros_like(c)
    from scipy.signal import fftconvolve  # here: importing scipy.signal costs about 1-2 s

    out[1:] = fftconvolve(diffs, b)[: n - 1] * dt ** (-order) / math.gamma(2.0 - order)
    return out


def _chain(values: Array, t: Array, order: float, dim: int) -> tuple[Array, Array]:
    """Stack ``(D^q)^k r`` for ``k < dim`` and their derivatives, by repeated L1."""
    dt = float(t[1] - t[0]) if t.shape[0] > 1 else 1.0
    comps = [np.asarray(values, dtype=np.float64)]
    for _ in range(dim):
        comps.append(caputo_l1(comps[-1], dt, order))
    return np.column_stack(comps[:dim]), np.column_stack(comps[1 : dim + 1])


@dataclass(frozen=True)
class CallableReference:
    """A reference ``r(t)`` given by a vectorised callable; derivatives by the L1 scheme.

    Parameters
    ----------
    func
        ``r(t)`` accepting an array of times.
    derivatives
        ``"numeric"`` (L1 scheme, repeated for sequential derivatives) or ``"setpoint"``
        (treat ``r`` as a piecewise set-point: all derivatives zero).
    """

    func: Callable[[Array], Array]
    derivatives: Literal["numeric", "setpoint"] = "numeric"

    def tabulate(self, t: Array, order: float, dim: int) -> tuple[Array, Array]:
        r = np.asarray(self.func(t), dtype=np.float64)
        if r.shape != t.shape:
            raise ValueError(f"reference function must return shape {t.shape}, got {r.shape}")
        if not np.all(np.isfinite(r)):
            raise ValueError("reference function returned non-finite values")
        if self.derivatives == "setpoint":
            y = np.zeros((t.shape[0], dim))
            y[:, 0] = r
            return y, np.zeros_like(y)
        if self.derivatives != "numeric":
            raise ValueError(
                f"derivatives must be 'numeric' or 'setpoint', got {self.derivatives!r}"
            )
        return _chain(r, t, order, dim)


@dataclass(frozen=True)
class Sinusoid:
    """``r(t) = offset + amplitude * sin(2 pi frequency t + phase)``.

    Its Caputo derivatives from ``t = 0`` are not the shifted sines of the Weyl derivative
    (they carry a decaying transient); they are computed by the L1 scheme.
    """

    amplitude: float = 1.0
    frequency: float = 0.5
    phase: float = 0.0
    offset: float = 0.0

    def tabulate(self, t: Array, order: float, dim: int) -> tuple[Array, Array]:
        w = 2.0 * math.pi * self.frequency
        return CallableReference(
            lambda s: self.offset + self.amplitude * np.sin(w * s + self.phase)
        ).tabulate(t, order, dim)


@dataclass(frozen=True)
class SquarePulse:
    """A periodic square pulse between ``low`` and ``high`` (Fig. 7).

    The pulse starts at ``low`` and is ``high`` on ``[start + k*period, start + k*period +
    duty*period)``. Its Caputo derivative is singular at every edge, so by default it is
    tracked as a set-point sequence (``derivatives="setpoint"``: ``y = [r, 0, ...]``,
    ``D^q y = 0``), which is what a square reference means in practice.
    """

    low: float = 0.0
    high: float = 1.0
    period: float = 4.0
    duty: float = 0.5
    start: float = 1.0
    derivatives: Literal["numeric", "setpoint"] = "setpoint"

    def __post_init__(self) -> None:
        if not (self.period > 0 and 0 < self.duty < 1):
            raise ValueError("SquarePulse needs period > 0 and 0 < duty < 1")

    def value(self, t: Array) -> Array:
        phase = np.mod(np.asarray(t, dtype=np.float64) - self.start, self.period)
        on = (np.asarray(t) >= self.start) & (phase < self.duty * self.period)
        return np.where(on, self.high, self.low)

    def tabulate(self, t: Array, order: float, dim: int) -> tuple[Array, Array]:
        return CallableReference(self.value, self.derivatives).tabulate(t, order, dim)
