"""The report's headline lines: one verdict per claim, read from the claims rows."""

from __future__ import annotations

from typing import Any

import pytest

from fracsync.experiments.report.claims import HEADLINES, Headline, headline_lines


def _row(h: Headline, metric: str, winner: str, d: float = -0.05) -> dict[str, Any]:
    return {
        "spec": h.spec,
        "a": h.a,
        "b": h.b,
        "metric": metric,
        "stratum": "all",
        "winner": winner,
        "mean_rel_diff": d,
        "ci_low": d - 0.01,
        "ci_high": d + 0.01,
        "wins_b": 9,
        "wins_a": 3,
        "n": 12,
        "population": "pop",
        "window": "[2, 10]",
    }


def _lines(rows: list[dict[str, Any]]) -> list[str]:
    return [ln for ln in headline_lines({"rows": rows}) if ln.startswith("- **")]


@pytest.mark.parametrize("h", HEADLINES, ids=lambda h: f"{h.spec}:{h.a}-{h.b}")
def test_each_headline_reads_its_own_rows(h: Headline) -> None:
    other = h.b if h.paper_side == h.a else h.a
    for winners, paper, ours in (
        ([h.paper_side] * len(h.metrics), "Reproduced", "Holds"),
        ([other] + [""] * (len(h.metrics) - 1), "Not reproduced", "Does not hold"),
        ([""] * len(h.metrics), "Not shown", "Not shown"),
    ):
        rows = [_row(h, m, w) for m, w in zip(h.metrics, winners, strict=True)]
        (line,) = _lines(rows)
        assert line.startswith(f"- **{ours if h.ours else paper}.** {h.claim}")
        assert "-5.0 % [-6.0, -4.0] %" in line and "lower in 9 of 12 draws" in line


def test_a_headline_without_rows_is_left_out_and_strata_are_ignored() -> None:
    h = HEADLINES[0]
    assert _lines([]) == []
    stratum = {**_row(h, h.metrics[0], h.paper_side), "stratum": "run.noise=0.1"}
    assert _lines([stratum]) == []


def test_the_up_claims_test_the_printed_and_the_working_term_separately() -> None:
    up = [h for h in HEADLINES if "u_p" in h.claim or "predictive term" in h.claim]
    assert {(h.a, h.b, h.ours) for h in up} == {
        ("t2_noup_sign", "t2_printed", False),
        ("t2_noup", "t2_shipped", True),
    }


def test_tiny_differences_keep_their_digits() -> None:
    h = HEADLINES[0]
    row = {**_row(h, h.metrics[0], h.b), "mean_rel_diff": -1.9e-5, "ci_low": -2.6e-5}
    row["ci_high"] = -1.3e-5
    (line,) = _lines([row])
    assert "-0.0019 % [-0.0026, -0.0013] %" in line


def test_the_reasons_behind_a_baseline_win_are_read_from_their_rows() -> None:
    from fracsync.experiments.report.claims import WHYS

    w = WHYS[0]
    row = {
        **_row(HEADLINES[0], w.metric, ""),
        "spec": w.spec,
        "a": w.a,
        "b": w.b,
        "mean_rel_diff": -0.29,
        "ci_low": -0.6,
        "ci_high": 0.01,
    }
    lines = [ln for ln in headline_lines({"rows": [row]}) if ln.startswith("- ")]
    d = "-29.0 % [-60.0, +1.0] %"
    assert lines == ["- " + w.text.format(d=d, verdict="no difference shown") + w.closed]
    row.update(winner=w.b, ci_high=-0.1)
    (line,) = [ln for ln in headline_lines({"rows": [row]}) if ln.startswith("- ")]
    assert line.endswith(w.open) and w.closed not in line


def test_the_printed_bound_is_judged_from_the_residuals_of_both_estimators() -> None:
    from fracsync.experiments.report.claims import BOUND_ROW

    spec, a, b, metric = BOUND_ROW
    row = {**_row(HEADLINES[0], metric, b, d=-0.98), "spec": spec, "a": a, "b": b}
    assert not [ln for ln in headline_lines({"rows": [row]}) if "Max_eps" in ln]  # no means
    row.update(mean_a=17.5, mean_b=0.26)
    (line,) = [ln for ln in headline_lines({"rows": [row]}) if "Max_eps" in ln]
    assert "does not hold for Example 1" in line and "RMS of 17.5" in line
    assert "it is 0.26, within it in RMS" in line
    row.update(mean_a=0.5)
    (line,) = [ln for ln in headline_lines({"rows": [row]}) if "Max_eps" in ln]
    assert "holds in RMS for Example 1" in line
