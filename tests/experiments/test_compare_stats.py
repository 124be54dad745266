"""The statistics of ``fracsync compare``: hand-computed cases, scipy, verdicts, exclusions."""

from __future__ import annotations

import doctest
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from fracsync.experiments import paired
from fracsync.experiments.paired import paired_stats, relative_differences, verdict


def test_hand_computed_case() -> None:
    # d = -0.10, -0.12, -0.08, -0.10: mean -0.1, s = sqrt(0.0008 / 3), t_{0.975, 3} = 3.182446
    a = [1.0, 2.0, 4.0, 5.0]
    b = [0.9, 1.76, 3.68, 4.5]
    s = paired_stats(a, b)
    half = 3.182446305284263 * math.sqrt(0.0008 / 3) / 2.0
    assert s.n == 4 and s.n_excluded == 0
    assert s.mean_rel_diff == pytest.approx(-0.1, abs=1e-12)
    assert s.ci_low == pytest.approx(-0.1 - half, rel=1e-9)
    assert s.ci_high == pytest.approx(-0.1 + half, rel=1e-9)
    assert (s.wins_a, s.wins_b, s.ties) == (0, 4, 0)
    assert s.p_sign == pytest.approx(2 * 0.5**4)  # two-sided, 4 of 4
    assert s.verdict == "B better"
    assert s.mean_a == pytest.approx(3.0) and s.mean_b == pytest.approx(2.71)
    assert s.ratio == pytest.approx((0.9 * 0.88 * 0.92 * 0.9) ** 0.25, rel=1e-12)
    assert paired_stats([1.0, 4.0], [0.02, 0.08]).ratio == pytest.approx(0.02)  # 50 times


def test_interval_that_contains_zero_claims_nothing() -> None:
    s = paired_stats([1.0, 2.0, 4.0], [0.9, 1.7, 3.8])  # all three smaller, but n = 3
    assert s.ci_low < 0 < s.ci_high
    assert s.wins_b == 3 and s.verdict == "no difference shown"


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0.1, 10.0), st.floats(0.1, 10.0)), min_size=2, max_size=30).filter(
        lambda xs: len({round(b / a, 12) for a, b in xs}) > 1
    )
)
def test_matches_scipy(pairs: list[tuple[float, float]]) -> None:
    a = np.array([p[0] for p in pairs])
    b = np.array([p[1] for p in pairs])
    s = paired_stats(a, b)
    d = (b - a) / a
    ci = stats.ttest_1samp(d, 0.0).confidence_interval(0.95)
    assert s.mean_rel_diff == pytest.approx(float(np.mean(d)), rel=1e-10, abs=1e-14)
    assert s.ci_low == pytest.approx(ci.low, rel=1e-8, abs=1e-12)
    assert s.ci_high == pytest.approx(ci.high, rel=1e-8, abs=1e-12)
    decided = np.abs(b - a) > 1e-12 * np.maximum(a, b)
    wins_b, wins_a = int(np.sum(decided & (b < a))), int(np.sum(decided & (a < b)))
    assert (s.wins_a, s.wins_b) == (wins_a, wins_b)
    if wins_a + wins_b:
        assert s.p_sign == pytest.approx(stats.binomtest(wins_b, wins_a + wins_b).pvalue)
    expected = "B better" if ci.high < 0 else "A better" if ci.low > 0 else "no difference shown"
    assert s.verdict == expected


def test_a_variant_against_itself_is_exactly_no_difference() -> None:
    a = [0.3, 1.7, 2.2, 9.0]
    s = paired_stats(a, list(a))
    assert s.mean_rel_diff == 0.0 and s.ci_low == 0.0 and s.ci_high == 0.0
    assert (s.wins_a, s.wins_b, s.ties) == (0, 0, 4) and s.p_sign == 1.0
    assert s.verdict == "no difference shown"


def test_round_off_is_a_tie_not_a_win() -> None:
    a = [1.0, 2.0, 3.0, 4.0]
    b = [1.0 + 1e-15, 2.0 - 4e-16, 3.0, 4.0 * (1 + 1e-9)]
    s = paired_stats(a, b)
    assert (s.wins_a, s.wins_b, s.ties) == (1, 0, 3)  # only the 1e-9 difference counts


def test_higher_is_better_turns_the_verdict_and_the_wins_around() -> None:
    a, b = [1.0, 2.0, 4.0, 5.0], [0.9, 1.76, 3.68, 4.5]
    s = paired_stats(a, b, higher_is_better=True)
    assert s.mean_rel_diff == pytest.approx(-0.1)  # the convention does not change
    assert (s.wins_a, s.wins_b) == (4, 0) and s.verdict == "A better"


def test_exclusions_nonfinite_and_zero_reference() -> None:
    a = [1.0, math.nan, 0.0, 0.0, 2.0, 4.0]
    b = [1.1, 1.0, 0.0, 0.5, math.inf, 4.4]
    d, used = relative_differences(a, b)
    assert used.tolist() == [True, False, True, False, False, True]
    assert d.tolist() == pytest.approx([0.1, 0.0, 0.1])
    s = paired_stats(a, b)
    assert s.n == 3 and s.n_excluded == 3 and s.ties == 1


def test_too_few_pairs_give_no_interval_and_no_verdict() -> None:
    s = paired_stats([1.0], [0.5])
    assert s.n == 1 and math.isnan(s.ci_low) and s.verdict == "no difference shown"
    s = paired_stats([math.nan], [0.5])
    assert s.n == 0 and math.isnan(s.mean_rel_diff) and s.p_sign == 1.0


def test_verdict_and_bad_input() -> None:
    assert verdict(-0.2, -0.01) == "B better"
    assert verdict(0.01, 0.2) == "A better"
    assert verdict(-0.01, 0.2) == "no difference shown"
    assert verdict(math.nan, math.nan) == "no difference shown"
    assert verdict(-0.2, -0.01, higher_is_better=True) == "A better"
    with pytest.raises(ValueError, match="pair up"):
        relative_differences([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="level"):
        paired_stats([1.0, 2.0], [1.0, 2.0], level=95)


def test_docstring_examples() -> None:
    from fracsync.control import saturation

    for mod in (paired, saturation):
        assert doctest.testmod(mod).failed == 0
