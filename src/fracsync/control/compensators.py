r"""The robust compensator ``u_c`` of eq. (44) and its smooth variants.

With ``s = e^T P b``, eq. (44) is ``u_c = -(Max_up + Max_eps) sign(s)``: it dominates the worst
predictive term and the approximation error in the bound (43), so that ``D^q V <= -e^T H e/2``.
The sign function chatters; Example 3 uses ``u_c = -100 tanh(e/10)`` instead, which trades the
exact bound for a boundary layer of width ``~ width`` around ``s = 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .._validation import check_choice, check_nonnegative, check_positive_finite
from .design import compensator_gain, fractional_step

__all__ = ["SignCompensator", "SmoothCompensator", "boundary_layer"]

Array = NDArray[np.float64]


def boundary_layer(
    pb_n: float, gain: float, order: float, dt: float, loop_gain: float = 0.5
) -> float:
    r"""The width ``w`` giving ``-gain phi(s / w)`` the one-sample loop gain ``loop_gain`` on ``s``.

    One sample of ``u_c = +-gain`` moves the last error state by ``gain c`` with
    ``c = dt^q / Gamma(1 + q)`` and ``s = e^T P b`` by ``(P b)_n`` times that, so

    .. math:: w = |(P b)_n| \, c \, G / \text{loop\_gain}.

    With the default ``1/2`` the smooth law does not alternate from sample to sample (it starts
    at 1): the rule of ``ControllerConfig.compensator.width`` unset. With ``1`` it is the layer
    over which one sample of the sign law averages out (the working predictor's model of it).
    """
    c = fractional_step(order, dt)
    return abs(float(pb_n)) * c * float(gain) / float(loop_gain)


def _surface_weights(P: Any, b: Any) -> tuple[Array, Array, Array]:
    try:
        Pm = np.atleast_2d(np.asarray(P, dtype=np.float64))
        bv = np.atleast_1d(np.asarray(b, dtype=np.float64))
    except (TypeError, ValueError):
        raise ValueError("P and b must be numeric arrays") from None
    n = bv.shape[0]
    if bv.ndim != 1 or not np.all(np.isfinite(bv)):
        raise ValueError(f"b must be a finite vector, got {b!r}")
    if Pm.shape != (n, n) or not np.all(np.isfinite(Pm)):
        raise ValueError(f"P must be a finite ({n}, {n}) matrix to match b, got shape {Pm.shape}")
    Pm.setflags(write=False)
    bv.setflags(write=False)
    c = Pm @ bv
    c.setflags(write=False)
    return Pm, bv, c


@dataclass(frozen=True, eq=False)
class _SurfaceCompensator:
    """What both compensators share: the surface ``s = e^T P b`` and the gain (their bound)."""

    P: Array
    b: Array
    gain: float

    def __post_init__(self) -> None:
        P, b, c = _surface_weights(self.P, self.b)
        object.__setattr__(self, "P", P)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "gain", check_positive_finite("gain", self.gain))
        object.__setattr__(self, "_c", c)

    @property
    def bound(self) -> float:
        """``max |u_c|``."""
        return self.gain

    def surface(self, e: Any) -> float:
        """``s = e^T P b``, the quantity that also drives the adaptive law (40)."""
        return float(np.dot(self._c, e))  # type: ignore[attr-defined]


@dataclass(frozen=True, eq=False)
class SignCompensator(_SurfaceCompensator):
    r"""``u_c = -gain * sign(e^T P b)``, eq. (44) (eq. 50 in Example 1: gain 11).

    Parameters
    ----------
    P
        The Lyapunov matrix of eq. (37).
    b
        The input vector of eq. (8).
    gain
        ``Max_up + Max_eps`` (> 0); see :meth:`from_bounds`.
    """

    @classmethod
    def from_bounds(cls, P: Any, b: Any, max_up: float, max_eps: float) -> SignCompensator:
        """The compensator of eq. (44): ``gain = Max_up + Max_eps``."""
        up, eps = check_positive_finite("max_up", max_up), check_nonnegative("max_eps", max_eps)
        return cls(P, b, compensator_gain(up, eps))

    def __call__(self, e: Any) -> float:
        s = float(np.dot(self._c, e))  # type: ignore[attr-defined]
        return -self.gain * ((s > 0.0) - (s < 0.0))


@dataclass(frozen=True, eq=False)
class SmoothCompensator(_SurfaceCompensator):
    r"""A chattering-free form of eq. (44): ``u_c = -gain * phi(e^T P b / width)``.

    ``phi`` is ``tanh`` (Example 3: ``-100 tanh(e/10)``, i.e. gain 100, width 10, with
    ``P = b = [1]``) or the saturation ``clip(., -1, 1)`` (a linear boundary layer). Outside
    the layer ``|s| >> width`` it equals the sign compensator; inside it the bound (45) no
    longer holds exactly and the error converges to a neighbourhood of size ``~ width``.

    Parameters
    ----------
    P, b, gain
        As for :class:`SignCompensator`.
    width
        Boundary-layer width (> 0), in units of ``s = e^T P b``.
    shape
        ``"tanh"`` or ``"saturation"``.
    """

    width: float = 1.0
    shape: Literal["tanh", "saturation"] = "tanh"

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "width", check_positive_finite("width", self.width))
        check_choice("shape", self.shape, ("tanh", "saturation"))
        object.__setattr__(self, "_scale", 1.0 / self.width)

    def __call__(self, e: Any) -> float:
        r = float(np.dot(self._c, e)) * self._scale  # type: ignore[attr-defined]
        if self.shape == "tanh":
            return -self.gain * math.tanh(r)
        return -self.gain * min(1.0, max(-1.0, r))
