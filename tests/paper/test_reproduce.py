"""``fracsync reproduce all`` on a shortened horizon writes every file and every table."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from fracsync.cli import main

FILES = {
    "example1": ["table1.csv", "ablation.csv", "tracking.csv", "metrics.json", "config.toml"]
    + [f"fig{n:02d}.png" for n in (4, 5, 6, 7)],
    "table1": ["table1.csv", "metrics.csv", "fig08.png"],
    "example2": ["channels.csv", "metrics.json", "config.toml"]
    + [f"fig{n:02d}.png" for n in (9, 10, 11, 12)],
}


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("repro")
    assert main(["reproduce", "all", "--out", str(out), "--t-final", "0.3", "--quiet"]) == 0
    return out


def test_every_file_exists(reproduced: Path) -> None:
    missing = [
        f"{d}/{f}" for d, names in FILES.items() for f in names if not (reproduced / d / f).exists()
    ]
    assert not missing
    assert (reproduced / "report.md").exists()


def test_table1_rows_and_columns(reproduced: Path) -> None:
    with (reproduced / "table1" / "table1.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["method"] for r in rows] == ["sliding_mode", "rnt1fnn", "rnt2fnn"]
    assert list(rows[0]) == ["method", "mse_e1", "mse_e2", "paper_mse_e1", "paper_mse_e2"]
    assert float(rows[2]["paper_mse_e1"]) == 0.0031 and float(rows[2]["paper_mse_e2"]) == 1.2897
    assert all(float(r["mse_e1"]) > 0 for r in rows)


def test_report_holds_every_table(reproduced: Path) -> None:
    text = (reproduced / "report.md").read_text()
    for heading in ("## Example 1", "## Table 1", "## Example 2", "## Known errata"):
        assert heading in text
    assert "| sliding_mode |" in text and "| rnt2fnn |" in text and "| e3 |" in text
    assert "shortened to 0.3 s" in text


def test_claims_csv_holds_every_comparison_of_the_report(reproduced: Path) -> None:
    from fracsync.experiments.claims import CLAIM_SPECS, CLAIMS_COLUMNS

    with (reproduced / "claims" / "claims.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == list(CLAIMS_COLUMNS)
    assert {r["spec"] for r in rows} == set(CLAIM_SPECS)
    for r in rows:
        lo, hi = float(r["ci_low"]), float(r["ci_high"])
        mean = float(r["mean_rel_diff"])
        assert lo <= mean <= hi or not (lo == lo)  # the interval holds the mean (or is nan)
        # a winner only where the interval excludes 0
        assert (r["winner"] != "") == (lo > 0 or hi < 0), r
    text = (reproduced / "report.md").read_text()
    first = text.index("## ")
    assert text[first:].startswith("## What reproduces and what does not")
    for claim in ("RNT2FNN is more effective", "sliding mode of Lin & Lee", "u_p"):
        assert claim in text.split("## Example 1", 1)[0]


def test_the_report_ranks_nothing_from_single_runs(reproduced: Path) -> None:
    text = (reproduced / "report.md").read_text()
    for phrase in ("Smaller MSE", "has the lower RMS", "are no worse on", "are better on"):
        assert phrase not in text, phrase
    assert "table2_windows.csv" in text  # Table 2's e2 under scrutiny
