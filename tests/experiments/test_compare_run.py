"""Running comparisons: verdicts on a toy with a known winner, pairing, resume, closed loops."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fracsync import ConfigError
from fracsync.cli import main as compare_main
from fracsync.experiments.compare import CLAIM_COLUMNS, load_compare_spec, run_compare

# lam = 3 relaxes faster than lam = 1 from the same y0: its RMS is smaller on every draw; the
# noise (drawn from each draw's seed) makes the pairs differ, so the interval has a width.
TOY = """
base = "_sweep_helpers:toy_hooks"
root_seed = 5
name = "toy"
[common]
t_final = 0.3
noise = 0.3
[variants.slow]
lam = 1.0
[variants.fast]
lam = 3.0
[variants.slow_again]
lam = 1.0
[population]
n = 6
y0 = { uniform = [0.5, 2.0] }
[[comparisons]]
a = "slow"
b = "fast"
claim = "a faster relaxation has a smaller RMS"
metrics = ["rms", "noise_rms"]
[[comparisons]]
a = "slow"
b = "slow_again"
claim = "a variant against its copy"
metrics = ["rms"]
"""


def _csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _log_lines(path: Path) -> list[str]:
    return path.read_text().splitlines() if path.exists() else []


def test_toy_with_a_known_winner(write_spec: Any, tmp_path: Path) -> None:
    res = run_compare(write_spec(TOY), tmp_path / "out", workers=1, progress=False)
    by = {(r["claim"], r["metric"]): r for r in res.rows}
    faster = by[("a faster relaxation has a smaller RMS", "rms")]
    assert faster["verdict"] == "B better" and faster["winner"] == "fast"
    assert faster["n"] == 6 and faster["wins_b"] == 6 and faster["wins_a"] == 0
    assert faster["ci_low"] < faster["mean_rel_diff"] < faster["ci_high"] < 0
    # both variants of a draw see the same noise: the noise statistic is identical
    noise = by[("a faster relaxation has a smaller RMS", "noise_rms")]
    assert noise["mean_rel_diff"] == 0.0 and noise["verdict"] == "no difference shown"
    same = by[("a variant against its copy", "rms")]
    assert same["mean_rel_diff"] == 0.0 and (same["ci_low"], same["ci_high"]) == (0.0, 0.0)
    assert same["verdict"] == "no difference shown" and same["ties"] == 6
    # a copy of a variant is the same run: 6 draws x 2 distinct configs
    assert res.n_runs == 12 and res.counts["ok"] == 12
    out = tmp_path / "out"
    for name in ("compare.csv", "pairs.csv", "variants.csv", "summary.csv", "compare.md"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "fig_compare.png").stat().st_size > 0
    rows = _csv(out / "compare.csv")
    assert list(rows[0])[: len(CLAIM_COLUMNS)] == list(CLAIM_COLUMNS)
    assert len(rows) == 3 and rows[0]["population"].startswith("n=6, root_seed=5; y0 ~ U[0.5, 2]")
    assert res.claims()[0] == {k: faster[k] for k in CLAIM_COLUMNS}
    # pairs.csv holds every pair behind the statistics
    pairs = [p for p in _csv(out / "pairs.csv") if p["metric"] == "rms" and p["b"] == "fast"]
    d = np.array([float(p["rel_diff"]) for p in pairs])
    assert len(d) == 6 and float(np.mean(d)) == pytest.approx(faster["mean_rel_diff"], rel=1e-5)
    for p in pairs:
        assert float(p["rel_diff"]) == pytest.approx(
            (float(p["m_b"]) - float(p["m_a"])) / float(p["m_a"]), rel=1e-4
        )
    # the summary: one row per run with its variant, draw and drawn value
    summary = _csv(out / "summary.csv")
    assert {r["variant"] for r in summary} == {"slow", "fast"}
    y0 = {(r["variant"], r["draw"]): r["y0"] for r in summary}
    assert all(y0[("slow", str(j))] == y0[("fast", str(j))] for j in range(6))
    means = {
        r["variant"]: float(r["mean"]) for r in _csv(out / "variants.csv") if r["metric"] == "rms"
    }
    assert means["fast"] < means["slow"] == means["slow_again"]


def test_tuning_score_ranks_the_variants(write_spec: Any, tmp_path: Path) -> None:
    res = run_compare(
        write_spec('score = ["rms", "y_final"]\n' + TOY), tmp_path / "o", workers=1, progress=False
    )
    score = {r["variant"]: r["mean"] for r in res.variants if r["metric"] == "score"}
    mean = {(r["variant"], r["metric"]): r["mean"] for r in res.variants}
    for v in ("slow", "fast"):
        expected = math.log10(mean[(v, "rms")]) + math.log10(mean[(v, "y_final")])
        assert score[v] == pytest.approx(expected, rel=1e-12)
    assert score["fast"] < score["slow"] == score["slow_again"]
    md = (tmp_path / "o" / "compare.md").read_text()
    assert md.index("| fast |") < md.index("| slow |")


def test_resume_recomputes_nothing_finished(write_spec: Any, tmp_path: Path) -> None:
    log = tmp_path / "runs.log"
    text = TOY.replace("noise = 0.3", f'noise = 0.3\nlog_path = "{log}"')
    spec = write_spec(text)
    out = tmp_path / "out"
    first = run_compare(spec, out, workers=1, progress=False, figures=False)
    assert first.n_executed == 12 and len(_log_lines(log)) == 12
    again = run_compare(spec, out, workers=1, progress=False, figures=False)
    assert again.n_executed == 0 and len(_log_lines(log)) == 12
    assert again.rows == first.rows
    # an interrupted comparison: records of unfinished runs are missing; only they are run
    records = sorted((out / "runs").glob("*.json"))
    for rec in records[:3]:
        rec.unlink()
    resumed = run_compare(spec, out, workers=1, progress=False, figures=False)
    assert resumed.n_executed == 3 and len(_log_lines(log)) == 15
    assert resumed.rows == first.rows
    # more draws (the runs change, so --force): only the new draws run
    bigger = write_spec(text.replace("n = 6", "n = 8"), "bigger.toml")
    with pytest.raises(ConfigError, match="differs from the spec"):
        run_compare(bigger, out, workers=1, progress=False, figures=False)
    grown = run_compare(bigger, out, workers=1, progress=False, figures=False, force=True)
    assert grown.n_executed == 4 and len(_log_lines(log)) == 19
    # other metrics or comparisons do not change the runs: no --force, nothing recomputed
    fewer = write_spec(
        text.replace("n = 6", "n = 8").replace(
            'metrics = ["rms", "noise_rms"]', 'metrics = ["y_*"]'
        ),
        "fewer.toml",
    )
    stats = run_compare(fewer, out, workers=1, progress=False, figures=False)
    assert stats.n_executed == 0 and {r["metric"] for r in stats.rows} == {"y_final", "rms"}


def test_a_metric_pattern_matching_nothing_is_refused_after_the_runs(
    write_spec: Any, tmp_path: Path
) -> None:
    spec = write_spec('metrics = ["mse_*"]\n' + TOY.replace('metrics = ["rms", "noise_rms"]', ""))
    with pytest.raises(ConfigError, match=r"key 'metrics': 'mse_\*' matches no metric"):
        run_compare(spec, tmp_path / "out", workers=1, progress=False, figures=False)
    assert len(list((tmp_path / "out" / "runs").glob("*.json"))) == 12  # the runs are kept


@pytest.mark.reliability(
    tried="a compare whose variant B fails (diverges or raises) on every draw",
    happens="each such draw is a loss of B: n counts it, lost_b says how many, A better",
)
def test_failed_runs_are_losses_of_the_side_that_failed(write_spec: Any, tmp_path: Path) -> None:
    # order > 1 makes the toy raise: every run of that variant fails
    text = TOY.replace("[variants.slow_again]\nlam = 1.0", "[variants.slow_again]\norder = 1.5")
    res = run_compare(write_spec(text), tmp_path / "out", workers=1, progress=False)
    assert sorted(p.name for p in (tmp_path / "out").glob("*.png"))  # the panels still draw
    row = next(r for r in res.rows if r["b"] == "slow_again")
    assert row["failed_b"] == 6 and row["lost_b"] == 6 and row["lost_a"] == 0
    assert row["n"] == 6 and row["n_excluded"] == 0 and row["wins_a"] == 6
    assert row["verdict"] == "A better" and row["winner"] == row["a"]
    assert math.isnan(row["mean_rel_diff"])  # no pair where both ran: no size of the effect
    assert res.counts["failed"] == 6


def test_losses_and_the_interval_combine_into_one_verdict() -> None:
    from fracsync.experiments.compare.stats import _with_losses

    assert _with_losses("no difference shown", 2, 0) == "B better"
    assert _with_losses("B better", 0, 1) == "no difference shown"  # conflicting evidence
    assert _with_losses("A better", 0, 1) == "A better"
    assert _with_losses("A better", 1, 1) == "A better"  # both failed somewhere: the interval
    assert _with_losses("no difference shown", 0, 0) == "no difference shown"


CLOSED = """
base = "example1"
root_seed = 4
window = [0.02, 0.05]
metrics = ["win_rms_e1", "win_rms_resid1", "peak_u1", "tv_u1", "win_tv_u1", "sat_share_u1"]
[common.run]
t_final = 0.05
memory = "exact"
u_max = 600.0
[variants.ours]
controller = { predictor.enabled = false }
[variants.ideal]
controller = { kind = "ideal_estimator", predictor.enabled = false }
[variants.smc]
controller = { kind = "sliding_mode" }
[population]
n = 2
"plant.params.x0" = { uniform = [[0.5, 1.0], [-1.0, -0.5]] }
[[comparisons]]
a = "ours"
b = "ideal"
[[comparisons]]
a = "ours"
b = "smc"
"""


def test_closed_loop_metrics_budget_and_residual(write_spec: Any, tmp_path: Path) -> None:
    res = run_compare(write_spec(CLOSED), tmp_path / "out", workers=1, progress=False)
    assert res.counts["ok"] == 6
    runs = {(r["variant"], r["draw"]): r for r in res.runs}
    for (_, _), r in runs.items():
        assert r["peak_u1"] <= 600.0 + 1e-9  # the same budget for everyone
        assert r["sat_share_u1"] > 0  # e1(0) >= 0.5 asks for more than 600 at first
    # the ideal estimator cancels f exactly (no noise): its residual is d(t) = 0.7 sin t
    t = np.arange(0.02, 0.05 + 1e-12, 0.001)
    rms_d = float(np.sqrt(np.mean((0.7 * np.sin(t)) ** 2)))
    for j in (0, 1):
        assert runs[("ideal", j)]["win_rms_resid1"] == pytest.approx(rms_d, rel=1e-9)
        # the shipped time-delay estimate of f + d knows d too: within a sample of the truth
        assert runs[("ours", j)]["win_rms_resid1"] < 0.5 * rms_d
    knows = {r["b"]: r["knows_b"] for r in res.rows}
    assert "exact f" in knows["ideal"] and "sliding mode" in knows["smc"]
    assert {r["u_max_a"] for r in res.rows} == {600.0}
    assert (tmp_path / "out" / "fig_pareto.png").stat().st_size > 0


def test_cli_compare(write_spec: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from fracsync.cli import main

    spec = write_spec(TOY)
    assert (
        main(["compare", str(spec), "--out", str(tmp_path / "o"), "--workers", "1", "--no-figures"])
        == 0
    )
    out = capsys.readouterr().out
    assert "| a faster relaxation has a smaller RMS | all | rms | 6 |" in out
    assert "B better (fast)" in out and "12 runs: 12 ok" in out
    assert not (tmp_path / "o" / "fig_compare.png").exists()
    bad = write_spec("bogus = 1\n" + TOY, "bad.toml")
    assert compare_main(["compare", str(bad), "--out", str(tmp_path / "b"), "--quiet"]) == 2
    assert "key 'bogus'" in capsys.readouterr().err


def test_process_pool_gives_the_same_statistics(write_spec: Any, tmp_path: Path) -> None:
    spec = load_compare_spec(write_spec(TOY))
    serial = run_compare(spec, tmp_path / "a", workers=1, progress=False, figures=False)
    pool = run_compare(spec, tmp_path / "b", workers=2, progress=False, figures=False)
    assert pool.rows == serial.rows


def test_sweep_points_hook_refuses_duplicate_run_ids(tmp_path: Path) -> None:
    from fracsync.experiments.sweep import load_spec, run_sweep

    spec = load_spec({"experiment": "toy_relaxation", "root_seed": 0, "base": {"t_final": 0.1}})
    (p,) = spec.points()
    with pytest.raises(ValueError, match="distinct run_ids"):
        run_sweep(spec, tmp_path / "s", workers=1, progress=False, points=[p, p])
