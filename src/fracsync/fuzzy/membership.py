"""Interval type-2 Gaussian membership functions and the fuzzifiers of Section 3 (eqs. 10-12).

Every membership used by the network is a Gaussian of the distance to a centre,
``exp(-a (x - m)^2)``, with a coefficient ``a = 1 / (2 sigma_eff^2)`` that depends only on the
widths. The fuzzifier decides ``sigma_eff``:

- **singleton** input: ``sigma_eff = sigma`` (the antecedent width itself);
- **non-singleton, exact** (default): the sup-product of a Gaussian input set of width
  ``sigma_x`` centred at the measurement and the antecedent Gaussian is
  ``sup_z exp(-(z-x)^2/(2 sigma_x^2)) exp(-(z-m)^2/(2 sigma^2))
  = exp(-(x-m)^2 / (2 (sigma_x^2 + sigma^2)))``, so ``sigma_eff^2 = sigma_x^2 + sigma^2``;
- **non-singleton, paper**: eqs. (11)-(12) as printed evaluate only the antecedent factor at
  the maximiser ``x_bar = (sigma^2 x + sigma_x^2 m) / (sigma_x^2 + sigma^2)``, which gives
  ``a = sigma^2 / (2 (sigma_x^2 + sigma^2)^2)``. That value is not monotone in ``sigma``
  (it peaks at ``sigma = sigma_x``), so the "upper" membership can fall below the "lower" one;
  the two are put back in order per MF (docs/fuzzy.md).

Upper memberships use the upper widths of both the input set and the antecedent, lower
memberships the lower ones: the sup-product is increasing in each factor, so this is the
footprint of uncertainty of the composed set.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Fuzzification",
    "IntervalGaussianMF",
    "gaussian",
    "membership_coefficients",
]

Array = NDArray[np.float64]
Fuzzification = Literal["exact", "paper"]


def gaussian(x: ArrayLike, center: ArrayLike, sigma: ArrayLike) -> Array:
    """Gaussian membership ``exp(-(x - center)^2 / (2 sigma^2))`` (eq. 10), broadcast."""
    d = np.asarray(x, dtype=np.float64) - np.asarray(center, dtype=np.float64)
    s = np.asarray(sigma, dtype=np.float64)
    return np.asarray(np.exp(-0.5 * (d / s) ** 2), dtype=np.float64)


@dataclass(frozen=True)
class IntervalGaussianMF:
    """Gaussian interval type-2 MF with uncertain width ``sigma in [sigma_lower, sigma_upper]``.

    The upper MF is the Gaussian of width ``sigma_upper`` and the lower one that of width
    ``sigma_lower`` (eq. 10 for the input sets; the antecedents of eq. 12 without the
    fuzzifier). A type-1 MF is the case ``sigma_lower == sigma_upper``. Arrays broadcast, so
    one object may hold all MFs of a network.

    Parameters
    ----------
    center
        Centre(s) ``m``.
    sigma_lower, sigma_upper
        Width bounds, ``0 < sigma_lower <= sigma_upper``.

    Examples
    --------
    >>> mf = IntervalGaussianMF(0.0, 1.0, 2.0)
    >>> lo, up = mf(1.0)
    >>> bool(lo < up)
    True
    """

    center: Any
    sigma_lower: Any
    sigma_upper: Any

    def __post_init__(self) -> None:
        m = np.asarray(self.center, dtype=np.float64)
        lo = np.asarray(self.sigma_lower, dtype=np.float64)
        up = np.asarray(self.sigma_upper, dtype=np.float64)
        if not np.all(np.isfinite(m)):
            raise ValueError(f"center must be finite, got {self.center!r}")
        for name, s in (("sigma_lower", lo), ("sigma_upper", up)):
            if not np.all(np.isfinite(s)) or np.any(s <= 0.0):
                raise ValueError(f"{name} must be positive and finite, got {s!r}")
        if np.any(lo > up):
            raise ValueError("sigma_lower must not exceed sigma_upper")
        object.__setattr__(self, "center", m)
        object.__setattr__(self, "sigma_lower", lo)
        object.__setattr__(self, "sigma_upper", up)

    @classmethod
    def type1(cls, center: Any, sigma: Any) -> IntervalGaussianMF:
        """The type-1 Gaussian of width ``sigma`` as a degenerate interval MF."""
        return cls(center, sigma, sigma)

    def lower(self, x: ArrayLike) -> Array:
        """Lower membership at ``x``."""
        return gaussian(x, self.center, self.sigma_lower)

    def upper(self, x: ArrayLike) -> Array:
        """Upper membership at ``x``."""
        return gaussian(x, self.center, self.sigma_upper)

    def __call__(self, x: ArrayLike) -> tuple[Array, Array]:
        """``(lower, upper)`` memberships at ``x``; ``0 < lower <= upper <= 1``."""
        return self.lower(x), self.upper(x)


def membership_coefficients(
    sigma_lower: Array,
    sigma_upper: Array,
    input_sigma: tuple[Array, Array] | None,
    fuzzification: Fuzzification = "exact",
) -> tuple[Array, Array]:
    """Coefficients ``a`` of the fuzzified memberships ``exp(-a (x - m)^2)`` (eqs. 10-12).

    Parameters
    ----------
    sigma_lower, sigma_upper
        Antecedent width bounds, arrays of the same shape.
    input_sigma
        ``None`` for singleton inputs, else ``(sigma_x_lower, sigma_x_upper)`` broadcastable to
        the antecedent arrays.
    fuzzification
        ``"exact"`` (sup-product, ``a = 1 / (2 (sigma_x^2 + sigma^2))``) or ``"paper"``
        (eqs. 11-12 as printed, ``a = sigma^2 / (2 (sigma_x^2 + sigma^2)^2)``, then ordered).

    Returns
    -------
    a_lower, a_upper
        With ``a_lower >= a_upper`` elementwise, so that the lower membership never exceeds
        the upper one.
    """
    if input_sigma is None:
        return 0.5 / sigma_lower**2, 0.5 / sigma_upper**2
    sx_lo, sx_up = input_sigma
    v_lo = sx_lo**2 + sigma_lower**2
    v_up = sx_up**2 + sigma_upper**2
    if fuzzification == "exact":
        return 0.5 / v_lo, 0.5 / v_up
    if fuzzification == "paper":
        a_lo = 0.5 * sigma_lower**2 / v_lo**2
        a_up = 0.5 * sigma_upper**2 / v_up**2
        # Eq. (12) may invert the pair when sigma < sigma_x: keep lower <= upper per MF.
        return np.maximum(a_lo, a_up), np.minimum(a_lo, a_up)
    raise ValueError(f"fuzzification must be 'exact' or 'paper', got {fuzzification!r}")
