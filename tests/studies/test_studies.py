"""The Table 2 and noise studies (``fracsync reproduce table2`` / ``noise``) on short horizons."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fracsync.experiments import studies
from fracsync.experiments.closedloop import random_delay
from fracsync.experiments.studies import (
    PAPER_TABLE2,
    mean_ci,
    reproduce_noise,
    reproduce_table2,
    run_table2,
    run_table2_master,
    spreads,
    table2_config,
)

COLS = ["ex1_e1", "ex1_e2", "ex2_e1", "ex2_e2", "ex2_e3"]
KAPPAS = [1, 30, 0]


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


# -- spreads ---------------------------------------------------------------------------------


def test_spreads_on_a_hand_made_table() -> None:
    rows = [
        {"kappa": "1", "a": 2.0, "b": 10.0},
        {"kappa": "5", "a": 2.1, "b": 13.0},
        {"kappa": "random", "a": 2.19, "b": 12.0},
    ]
    paper = {"1": (1.0, 4.0), "5": (1.01, 5.0), "random": (1.02, 4.5)}
    a, b = spreads(rows, ["a", "b"], paper=paper)
    assert a["spread"] == pytest.approx(0.095) and b["spread"] == pytest.approx(0.3)
    assert (a["argmin"], a["argmax"], b["argmin"], b["argmax"]) == ("1", "random", "1", "5")
    assert a["paper_spread"] == pytest.approx(0.02) and b["paper_spread"] == pytest.approx(0.25)
    # allowed = max(10 %, the paper's spread)
    assert a["allowed"] == pytest.approx(0.1) and a["ok"]
    assert b["allowed"] == pytest.approx(0.25) and not b["ok"]
    (c,) = spreads(rows, ["a"], tolerance=0.09)
    assert c["allowed"] == 0.09 and not c["ok"] and np.isnan(c["paper_spread"])
    # a run that did not finish is left out of the spread, named, and fails the criterion
    rows[1]["a"] = float("nan")
    (d,) = spreads(rows, ["a"])
    assert d["spread"] == pytest.approx(0.095) and d["n"] == 2 and d["missing"] == "5"
    assert not d["ok"]


def test_paper_table_spreads() -> None:
    # Only Example 2's e2 column of the printed table moves by more than 10 % (3.1560 at 5000).
    rows = [{"kappa": k, **dict(zip(COLS, v, strict=True))} for k, v in PAPER_TABLE2.items()]
    s = {r["column"]: r for r in spreads(rows, COLS, paper=PAPER_TABLE2)}
    assert s["ex2_e2"]["spread"] == pytest.approx((3.9253 - 3.1560) / 3.1560)
    assert s["ex2_e2"]["argmin"] == "5000"
    assert all(s[c]["spread"] < 0.04 for c in COLS if c != "ex2_e2")
    assert all(r["spread"] == pytest.approx(r["paper_spread"]) and r["ok"] for r in s.values())


def test_mean_ci() -> None:
    m, half, sd = mean_ci([1.0, 2.0, 3.0, 4.0])
    assert m == 2.5 and sd == pytest.approx(np.std([1, 2, 3, 4], ddof=1))
    assert half == pytest.approx(3.182446305 * sd / 2)  # t_{0.975, 3}
    assert mean_ci([5.0]) == (5.0, 0.0, 0.0)


def test_table2_config_sets_every_delay() -> None:
    cfg = table2_config({**studies.table2._TABLE2_DEFAULTS, "example": "example2", "kappa": 5000})
    assert cfg["master"]["params"]["tau"] == pytest.approx(5.0)
    assert cfg["plant"]["params"]["tau"] == pytest.approx(5.0)
    assert cfg["run"]["tau_random"] is False
    rnd = table2_config({**studies.table2._TABLE2_DEFAULTS, "kappa": 0})
    assert rnd["run"]["tau_random"] is True and rnd["run"]["tau_kappa"] == [1, 199]


def test_master_alone_bounded_or_not() -> None:
    # Example 2's master is unbounded with tau = 1 s (kappa = 1000): it leaves the solver's
    # bound at t = 6.24 s; with its own tau = 0.01 s it stays on the attractor.
    base = {**studies.table2._TABLE2_DEFAULTS, "example": "example2", "t_final": 6.5}
    seed = np.random.SeedSequence(0)
    long = run_table2_master({**base, "kappa": 1000}, seed)
    assert 6.0 < long.metrics["diverged_at"] < 6.5 and long.metrics["max_abs_y"] > 1e100
    own = run_table2_master({**base, "kappa": 10}, seed)
    assert np.isnan(own.metrics["diverged_at"]) and own.metrics["max_abs_y"] < 10
    assert np.all(np.isfinite(own.trajectories["y"]))
    assert not np.all(np.isfinite(long.trajectories["y"]))


# -- Table 2 ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def table2(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("t2")
    return out, reproduce_table2(out, t_final=0.2, workers=1, kappas=KAPPAS)


def test_table2_files_and_columns(table2: tuple[Path, dict[str, Any]]) -> None:
    out, summary = table2
    d = out / "table2"
    for name in ("table2.csv", "table2_mse.csv", "spreads.csv", "metrics.json", "fig_table2.png"):
        assert (d / name).stat().st_size > 0, name
    rows = _csv(d / "table2.csv")
    assert list(rows[0]) == [
        "kappa",
        *COLS,
        *(f"paper_{c}" for c in COLS),
        "status_ex1",
        "status_ex2",
    ]
    assert [r["kappa"] for r in rows] == ["1", "30", "random"]
    for r in rows:
        assert [float(r[f"paper_{c}"]) for c in COLS] == list(PAPER_TABLE2[r["kappa"]])
        assert all(float(r[c]) > 0 for c in COLS)
        assert r["status_ex1"] == r["status_ex2"] == "ok"
    assert (d / "sweep_master" / "summary.csv").exists() and (d / "sweep" / "summary.csv").exists()
    mse = _csv(d / "table2_mse.csv")
    assert {"mse_ex1_e1", "mse_ex2_e3", "max_ex2_e2", "master_dev_ex2", "master_max_ex2"} <= set(
        mse[0]
    )
    assert float(mse[0]["master_dev_ex1"]) == 0.0  # kappa = 1 is the reference master
    assert float(mse[1]["history_share_ex1"]) == pytest.approx(0.03 / 0.2)
    meta = json.loads((d / "metrics.json").read_text())
    assert meta["t_final"] == 0.2 and len(meta["rows"]) == 3
    # the summary's spreads are those of the written table
    again = spreads(
        summary["rows"], COLS, paper={k: PAPER_TABLE2[k] for k in ("1", "30", "random")}
    )
    assert again == summary["spreads"]
    assert _csv(d / "spreads.csv")[3]["column"] == "ex2_e2"


def test_rss_and_mse_are_the_same_samples(table2: tuple[Path, dict[str, Any]]) -> None:
    # rss^2 = N * mse over the N = 201 samples of 0.2 s
    _, s = table2
    for row, mrow in zip(s["rows"], s["mse_rows"], strict=True):
        for c in COLS:
            assert row[c] ** 2 == pytest.approx(201 * mrow[f"mse_{c}"], rel=1e-9)


def test_random_delay_row_is_reproducible_from_its_seed(
    table2: tuple[Path, dict[str, Any]],
) -> None:
    out, summary = table2
    runs = out / "table2" / "sweep" / "runs"
    recs = [json.loads(p.read_text()) for p in runs.glob("*.json")]
    (rec,) = [r for r in recs if r["params"] == {"kappa": 0, "example": "example1"}]
    seed = np.random.SeedSequence(rec["seed"]["entropy"], spawn_key=rec["seed"]["spawn_key"])
    cfg = table2_config(
        {**studies.table2._TABLE2_DEFAULTS, "kappa": 0, "t_final": 0.2, "settle_time": 0.1}
    )
    expected = random_delay(cfg["run"], seed)[1]
    assert summary["random_kappa_schedules"]["example1"] == expected.tolist()
    assert summary["random_kappa_schedules"]["example2"] != expected.tolist()  # its own seed
    # the run itself, recomputed from the recorded seed, gives the recorded metrics
    params = {**studies.table2._TABLE2_DEFAULTS, "kappa": 0, "t_final": 0.2, "settle_time": 0.1}
    again = run_table2(params, seed)
    assert again.metrics == pytest.approx(rec["metrics"], rel=1e-12)
    np.testing.assert_array_equal(again.trajectories["kappa_schedule"], expected)


def test_table2_rerun_resumes(table2: tuple[Path, dict[str, Any]]) -> None:
    out, summary = table2
    again = reproduce_table2(out, t_final=0.2, workers=1, kappas=KAPPAS)
    assert again["n_executed"] == 0 and again["rows"] == summary["rows"]


# -- noise -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def noise(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("noise")
    return out, reproduce_noise(out, t_final=0.2, workers=1, levels=[0.0, 0.1], seeds=4)


def test_noise_files_and_columns(noise: tuple[Path, dict[str, Any]]) -> None:
    out, _ = noise
    d = out / "noise"
    for name in ("noise.csv", "noise_paired.csv", "summary.json", "fig_noise.png"):
        assert (d / name).stat().st_size > 0, name
    rows = _csv(d / "noise.csv")
    assert list(rows[0])[:5] == [
        "sigma",
        "variant",
        "n_seeds",
        "steady_rms_e1",
        "steady_rms_e1_ci95",
    ]
    assert [(r["sigma"], r["variant"], r["n_seeds"]) for r in rows] == [
        (s, v, n)
        for s, n in (("0", "1"), ("0.1", "4"))
        for v in ("t2_nonsingleton", "t2_singleton", "t1_nonsingleton")
    ]
    assert all(float(r["steady_rms_e1_ci95"]) == 0 for r in rows[:3])  # one noise-free run
    assert all(float(r["steady_rms_e1_ci95"]) > 0 for r in rows[3:])
    paired = _csv(d / "noise_paired.csv")
    assert {"comparison", "mean_diff", "ci95_lo", "ci95_hi", "n_ref_better"} <= set(paired[0])


def test_noise_differences_are_paired_over_seeds(noise: tuple[Path, dict[str, Any]]) -> None:
    out, summary = noise
    with (out / "noise" / "sweep_noisy" / "summary.csv").open() as fh:
        runs = list(csv.DictReader(fh))
    assert len(runs) == 4 and len({r["run_id"] for r in runs}) == 4
    a = np.array([float(r["t2_singleton.steady_rms_e1"]) for r in runs])
    b = np.array([float(r["t2_nonsingleton.steady_rms_e1"]) for r in runs])
    (p,) = [
        p
        for p in summary["paired"]
        if p["sigma"] == 0.1 and p["metric"] == "steady_rms_e1" and "singleton -" in p["comparison"]
    ]
    assert p["mean_diff"] == pytest.approx(float(np.mean(a - b)))
    # the same noise for both variants: the seed-to-seed spread cancels in the difference
    assert np.std(a - b) < 0.1 * np.std(b)


# -- the command line ------------------------------------------------------------------------


def test_cli_reproduce_table2_and_noise(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from fracsync.cli import main

    monkeypatch.setattr(studies.table2, "TABLE2_KAPPAS", (0,))
    monkeypatch.setattr(studies.noise, "NOISE_LEVELS", (0.03,))
    monkeypatch.setattr(studies.noise, "NOISE_SEEDS", 2)
    argv = ["--out", str(tmp_path), "--t-final", "0.1", "--workers", "1", "--quiet"]
    assert main(["reproduce", "table2", *argv]) == 0
    assert main(["reproduce", "noise", *argv]) == 0
    rows = _csv(tmp_path / "table2" / "table2.csv")
    assert [r["kappa"] for r in rows] == ["random"]
    assert json.loads((tmp_path / "table2" / "metrics.json").read_text())["t_final"] == 0.1
    assert _csv(tmp_path / "noise" / "noise.csv")[0]["n_seeds"] == "2"


def test_report_sections(
    table2: tuple[Path, dict[str, Any]], noise: tuple[Path, dict[str, Any]]
) -> None:
    from fracsync.experiments.report import write_report

    path = write_report(table2[0], {"table2": table2[1], "noise": noise[1]}, t_final=0.2)
    text = path.read_text()
    assert "## Table 2" in text and "## Beyond the paper" in text
    assert "| random |" in text and "| ex2_e2 |" in text
    assert "singleton - nonsingleton" in text
