"""Paired comparison of two variants over a population: the statistics of ``fracsync compare``.

For draws ``i = 1 .. n`` of a population (seeded initial conditions, noise seeds, delays, ...)
both variants ``A`` (the reference) and ``B`` are run on the same draw and give ``m_A,i`` and
``m_B,i`` of a metric. The **paired relative difference** is

    d_i = (m_B,i - m_A,i) / m_A,i

(``d_i = -0.1``: B's metric is 10 % smaller than A's on that draw). Reported: the mean of
``d_i``, its 95 % Student-t interval ``mean ± t_{0.975, n-1} s / sqrt(n)``, how many draws
each variant wins (the other ties), and the two-sided sign test ``binomtest(wins_B,
wins_A + wins_B, 1/2)`` (ties dropped; values within a relative ``1e-12`` of each other, i.e.
round-off, are ties). The **verdict** claims a winner only where the interval
excludes 0: for a metric where lower is better (errors, effort) ``"B better"`` if the
interval lies below 0, ``"A better"`` if above, else ``"no difference shown"``; the other way
round for a metric where higher is better.

Pairs where either value is not finite (a failed or diverged run) are left out and counted,
as are pairs with ``m_A = 0 != m_B`` (no relative difference); ``m_A = m_B = 0`` is ``d = 0``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._validation import check_finite, expected

__all__ = [
    "TIE_RTOL",
    "VERDICTS",
    "PairedStats",
    "paired_stats",
    "relative_differences",
    "verdict",
]

#: The possible verdicts.
VERDICTS = ("A better", "B better", "no difference shown")

#: Pairs whose values differ by at most this relative amount are ties in the sign count.
TIE_RTOL = 1e-12

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PairedStats:
    """The paired comparison of one metric (see the module docstring).

    Attributes
    ----------
    n
        Pairs used (both values finite, relative difference defined).
    mean_rel_diff
        Mean of ``d_i = (m_B - m_A) / m_A`` (a fraction, not a percentage).
    ci_low, ci_high
        The Student-t interval of the mean at ``level`` (``nan`` for ``n < 2``).
    wins_a, wins_b, ties
        Pairs in which A is better, B is better, neither (by the metric's direction).
    p_sign
        Two-sided sign-test p-value (1 without a decided pair).
    verdict
        One of :data:`VERDICTS`.
    mean_a, mean_b
        Means of the metric over the pairs used.
    ratio
        The geometric mean of ``m_B / m_A`` over the pairs used where both are positive (the
        typical factor: 0.02 is "B 50 times smaller"); ``nan`` without such a pair.
    n_excluded
        Pairs left out (a value not finite, or ``m_A = 0 != m_B``).
    level
        The confidence level.
    higher_is_better
        The metric's direction.
    """

    n: int
    mean_rel_diff: float
    ci_low: float
    ci_high: float
    wins_a: int
    wins_b: int
    ties: int
    p_sign: float
    verdict: str
    mean_a: float
    mean_b: float
    ratio: float
    n_excluded: int
    level: float
    higher_is_better: bool


def relative_differences(a: Sequence[float], b: Sequence[float]) -> tuple[Array, NDArray[np.bool_]]:
    """``(d, used)``: ``d_i = (b_i - a_i) / a_i`` on the pairs ``used`` (a boolean mask).

    A pair is used when both values are finite and ``a_i != 0``, or ``a_i = b_i = 0`` (then
    ``d_i = 0``).
    """
    av = np.asarray(a, dtype=np.float64).reshape(-1)
    bv = np.asarray(b, dtype=np.float64).reshape(-1)
    if av.shape != bv.shape:
        raise ValueError(f"a and b must pair up, got {av.size} and {bv.size} values")
    finite = np.isfinite(av) & np.isfinite(bv)
    both_zero = finite & (av == 0.0) & (bv == 0.0)
    used = finite & ((av != 0.0) | both_zero)
    d = np.zeros(int(np.sum(used)))
    ok = used & ~both_zero
    d[ok[used]] = (bv[ok] - av[ok]) / av[ok]
    return d, used


def verdict(ci_low: float, ci_high: float, *, higher_is_better: bool = False) -> str:
    """The verdict of an interval of ``(m_B - m_A) / m_A``: a winner only if it excludes 0."""
    if not (math.isfinite(ci_low) and math.isfinite(ci_high)):
        return VERDICTS[2]
    if ci_high < 0.0:
        return VERDICTS[0] if higher_is_better else VERDICTS[1]
    if ci_low > 0.0:
        return VERDICTS[1] if higher_is_better else VERDICTS[0]
    return VERDICTS[2]


def paired_stats(
    a: Sequence[float],
    b: Sequence[float],
    *,
    higher_is_better: bool = False,
    level: float = 0.95,
) -> PairedStats:
    """Compare B with A over paired draws (module docstring: convention and verdict).

    Parameters
    ----------
    a, b
        The metric of variant A (the reference) and of variant B, one value per draw, in the
        same order.
    higher_is_better
        The metric's direction (default: lower is better, as for errors and effort).
    level
        Confidence level of the interval.

    Returns
    -------
    PairedStats

    Examples
    --------
    >>> from fracsync.experiments.paired import paired_stats
    >>> s = paired_stats([1.0, 2.0, 4.0, 5.0], [0.9, 1.76, 3.68, 4.5])  # B 10, 12, 8, 10 % smaller
    >>> round(s.mean_rel_diff, 4), (round(s.ci_low, 3), round(s.ci_high, 3)), s.wins_b, s.verdict
    (-0.1, (-0.126, -0.074), 4, 'B better')
    >>> paired_stats([1.0, 2.0, 4.0], [0.9, 1.7, 3.8]).verdict  # -10, -15, -5 %: n too small
    'no difference shown'
    """
    from scipy import stats

    if not (0.0 < check_finite("level", level) < 1.0):
        raise expected("level", "a number in (0, 1)", level)
    d, used = relative_differences(a, b)
    av = np.asarray(a, dtype=np.float64).reshape(-1)[used]
    bv = np.asarray(b, dtype=np.float64).reshape(-1)[used]
    n = int(d.size)
    # round-off is no win: a relative 1e-12 (two runs of the same law in another order)
    decided_mask = np.abs(bv - av) > TIE_RTOL * np.maximum(np.abs(av), np.abs(bv))
    if higher_is_better:
        wins_a, wins_b = (
            int(np.sum(decided_mask & (av > bv))),
            int(np.sum(decided_mask & (bv > av))),
        )
    else:
        wins_a, wins_b = (
            int(np.sum(decided_mask & (av < bv))),
            int(np.sum(decided_mask & (bv < av))),
        )
    ties = n - wins_a - wins_b
    decided = wins_a + wins_b
    p_sign = float(stats.binomtest(wins_b, decided, 0.5).pvalue) if decided else 1.0
    mean = float(np.mean(d)) if n else math.nan
    pos = (av > 0) & (bv > 0)
    ratio = float(np.exp(np.mean(np.log(bv[pos] / av[pos])))) if np.any(pos) else math.nan
    lo = hi = math.nan
    if n >= 2:
        half = float(stats.t.ppf(0.5 + level / 2.0, n - 1) * np.std(d, ddof=1) / math.sqrt(n))
        lo, hi = mean - half, mean + half
    return PairedStats(
        n=n,
        mean_rel_diff=mean,
        ci_low=lo,
        ci_high=hi,
        wins_a=wins_a,
        wins_b=wins_b,
        ties=ties,
        p_sign=p_sign,
        verdict=verdict(lo, hi, higher_is_better=higher_is_better),
        mean_a=float(np.mean(av)) if n else math.nan,
        mean_b=float(np.mean(bv)) if n else math.nan,
        ratio=ratio,
        n_excluded=int(used.size - n),
        level=float(level),
        higher_is_better=bool(higher_is_better),
    )
