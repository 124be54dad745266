"""Reference signals for tracking, with the Caputo derivatives the control law needs.

For a chain-of-integrators plant of dimension ``n`` the tracking error is
``e = x - y`` with ``y = [r, D^q r, ..., (D^q)^{n-1} r]`` (eq. 5) and the law (6) needs
``D^q y_n = (D^q)^n r``. A reference therefore tabulates, on the simulation grid, both the
vector ``y`` and its componentwise Caputo derivative ``D^q y`` (by the L1 scheme,
:func:`caputo_l1`, unless it is a set-point sequence whose derivatives are zero).

The signals: :class:`Sinusoid`, :class:`SquarePulse` (Fig. 7), and for Example 3 a smooth
:class:`MultiSine` and a :class:`Staircase` whose edges are raised-cosine ramps (so that its
Caputo derivatives exist: a jump has one that is singular at the edge);
:class:`CallableReference` wraps any vectorised ``r(t)``. Config kinds: ``"sinusoid"``,
``"square"``, ``"multisine"``, ``"staircase"`` and ``"module:function"`` (see
:func:`fracsync.experiments.closedloop.build_reference`).
"""

from __future__ import annotations

import inspect
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from .._validation import check_choice, check_finite, check_positive_finite, finite_tuple

__all__ = [
    "CallableReference",
    "MultiSine",
    "Reference",
    "Sinusoid",
    "SquarePulse",
    "Staircase",
    "caputo_l1",
    "is_reference_function",
    "reference_function",
]

_DERIVATIVES = ("numeric", "setpoint")

Array = NDArray[np.float64]


_MARK = "__fracsync_reference_function__"

F = TypeVar("F", bound=Callable[..., object])


def reference_function(func: F) -> F:
    """Mark ``func`` (a vectorised ``r(t)``) as a reference a config may name (a decorator).

    ``[reference] kind = "module:func"`` then uses ``CallableReference(func, **params)``; an
    unmarked callable (``"os:system"``, ``"numpy:sin"``) is refused before it is called.

    Examples
    --------
    >>> import numpy as np
    >>> from fracsync.sim import reference_function
    >>> @reference_function
    ... def ramp(t):
    ...     return np.minimum(t, 1.0)
    """
    setattr(func, _MARK, True)
    return func


def is_reference_function(obj: object) -> bool:
    """Whether ``obj`` is a callable marked with :func:`reference_function`."""
    return callable(obj) and inspect.getattr_static(obj, _MARK, False) is True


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
        if check_choice("derivatives", self.derivatives, _DERIVATIVES) == "setpoint":
            y = np.zeros((t.shape[0], dim))
            y[:, 0] = r
            return y, np.zeros_like(y)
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
        check_positive_finite("period", self.period)
        if not 0.0 < check_finite("duty", self.duty) < 1.0:
            raise ValueError(f"duty must be a number in (0, 1), got {self.duty!r}")
        check_choice("derivatives", self.derivatives, _DERIVATIVES)

    def value(self, t: Array) -> Array:
        phase = np.mod(np.asarray(t, dtype=np.float64) - self.start, self.period)
        on = (np.asarray(t) >= self.start) & (phase < self.duty * self.period)
        return np.where(on, self.high, self.low)

    def tabulate(self, t: Array, order: float, dim: int) -> tuple[Array, Array]:
        return CallableReference(self.value, self.derivatives).tabulate(t, order, dim)


@dataclass(frozen=True)
class MultiSine:
    """``r(t) = offset + sum_k amplitudes[k] sin(2 pi frequencies[k] t + phases[k])``.

    Parameters
    ----------
    amplitudes, frequencies
        One entry per component (same length; frequencies in Hz, > 0).
    phases
        Radians, one per component (default all 0: ``r(0) = offset``, so a plant at rest at
        ``offset`` starts on the reference).
    offset
        Constant added.
    """

    amplitudes: Sequence[float] = (1.0,)
    frequencies: Sequence[float] = (0.5,)
    phases: Sequence[float] | None = None
    offset: float = 0.0

    def __post_init__(self) -> None:
        amp = finite_tuple("amplitudes", self.amplitudes)
        freq = finite_tuple("frequencies", self.frequencies)
        if len(freq) != len(amp):
            raise ValueError(
                f"amplitudes and frequencies need the same length, got {len(amp)} and {len(freq)}"
            )
        if any(f <= 0.0 for f in freq):
            raise ValueError(f"frequencies must be positive, got {self.frequencies!r}")
        n = len(amp)
        ph = (0.0,) * n if self.phases is None else finite_tuple("phases", self.phases, n)
        object.__setattr__(self, "amplitudes", amp)
        object.__setattr__(self, "frequencies", freq)
        object.__setattr__(self, "phases", ph)
        object.__setattr__(self, "offset", check_finite("offset", self.offset))

    @property
    def peak(self) -> float:
        """An upper bound of ``|r - offset|`` (the sum of the amplitudes' magnitudes)."""
        return float(sum(abs(a) for a in self.amplitudes))

    def value(self, t: Array) -> Array:
        """``r(t)`` for an array of times."""
        ts = np.asarray(t, dtype=np.float64)
        out = np.full_like(ts, self.offset)
        for a, f, p in zip(self.amplitudes, self.frequencies, self.phases, strict=True):  # type: ignore[arg-type]
            out += a * np.sin(2.0 * math.pi * f * ts + p)
        return out

    def tabulate(self, t: Array, order: float, dim: int) -> tuple[Array, Array]:
        return CallableReference(self.value).tabulate(t, order, dim)


@dataclass(frozen=True)
class Staircase:
    """Piecewise-constant levels joined by raised-cosine ramps.

    ``r = levels[0]`` before ``times[0]``; at ``times[k]`` a ramp of duration ``ramp`` moves
    from ``levels[k]`` to ``levels[k + 1]`` along
    ``levels[k] + (levels[k+1] - levels[k]) (1 - cos(pi s / ramp)) / 2``, ``0 <= s <= ramp``:
    continuous with a continuous first derivative, so the Caputo derivatives the control law
    feeds forward exist and stay bounded (``|dr/dt| <= pi |step| / (2 ramp)``).

    Parameters
    ----------
    levels
        The ``m + 1`` levels.
    times
        The ``m`` increasing start times of the ramps (each ramp ends before the next starts).
    ramp
        Ramp duration (> 0).
    derivatives
        ``"numeric"`` (L1 scheme; default) or ``"setpoint"`` (treat the signal as a set-point
        sequence: derivatives zero).
    """

    levels: Sequence[float] = (0.0, 1.0)
    times: Sequence[float] = (1.0,)
    ramp: float = 0.2
    derivatives: Literal["numeric", "setpoint"] = "numeric"

    def __post_init__(self) -> None:
        lv = finite_tuple("levels", self.levels)
        tm = finite_tuple("times", self.times, allow_empty=True)
        if len(lv) != len(tm) + 1:
            raise ValueError(f"levels needs one entry more than times, got {len(lv)} and {len(tm)}")
        ramp = check_positive_finite("ramp", self.ramp)
        if any(b - a < ramp for a, b in itertools.pairwise(tm)):
            raise ValueError("times must increase by at least ramp (ramps may not overlap)")
        check_choice("derivatives", self.derivatives, _DERIVATIVES)
        object.__setattr__(self, "levels", lv)
        object.__setattr__(self, "times", tm)
        object.__setattr__(self, "ramp", ramp)

    def value(self, t: Array) -> Array:
        """``r(t)`` for an array of times."""
        ts = np.asarray(t, dtype=np.float64)
        lv = self.levels
        out = np.full_like(ts, lv[0])
        for k, t0 in enumerate(self.times):
            s = np.clip((ts - t0) / self.ramp, 0.0, 1.0)
            out += (lv[k + 1] - lv[k]) * 0.5 * (1.0 - np.cos(math.pi * s))
        return out

    def tabulate(self, t: Array, order: float, dim: int) -> tuple[Array, Array]:
        return CallableReference(self.value, self.derivatives).tabulate(t, order, dim)
