"""The parent fills the kernel cache before a pool starts (issue 28: compile once per machine)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from fracsync.experiments.closedloop import example_config
from fracsync.experiments.registry import merge_config
from fracsync.experiments.warmup import config_kind, warm_kernels

SRC = Path(__file__).resolve().parents[2] / "src"


def test_config_kind_ignores_values_but_not_what_can_switch_a_kernel() -> None:
    base = example_config("example1")
    kind = config_kind(base)
    # the horizon, the seed and ordinary values call the same kernels
    assert config_kind(merge_config(base, {"run": {"t_final": 3.0, "seed": 7}})) == kind
    assert config_kind(merge_config(base, {"controller": {"estimator": {"gamma": 5.0}}})) == kind
    # a string option, a zero, a one (an integer order) may not
    assert config_kind(merge_config(base, {"run": {"memory": "exact"}})) != kind
    assert config_kind(merge_config(base, {"run": {"noise": 0.1}})) != kind
    assert config_kind(merge_config(base, {"plant": {"params": {"order": 1.0}}})) != kind


def test_warm_kernels_runs_one_short_loop_per_kind_and_skips_what_is_not_a_loop() -> None:
    base = example_config("example1")
    other = merge_config(base, {"run": {"t_final": 5.0}})  # the same kind
    assert warm_kernels([base, other, {"not": "a loop"}]) == (1 if _jit_on() else 0)


def test_warm_kernels_makes_a_study_point_a_loop() -> None:
    # Table 2's points are its parameters; the study names the loop they make
    import fracsync.experiments.studies.table2  # noqa: F401 - registers its loop config

    params = {"example": "example1", "kappa": 2, "t_final": 1.0, "settle_time": 0.5,
              "tau_kappa": [1, 5], "tau_hold": 0.1}  # fmt: skip
    other = {**params, "kappa": 3}  # the same kind of loop
    assert warm_kernels([params, other], "table2") == (1 if _jit_on() else 0)
    assert warm_kernels([params], "another") == 0  # not a loop config itself


def _jit_on() -> bool:
    from fracsync._jit import jit_default

    return jit_default()


@pytest.mark.slow
def test_a_pool_on_a_cold_cache_compiles_and_announces_once(tmp_path: Path) -> None:
    pytest.importorskip("numba")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("FRACSYNC_", "NUMBA_"))}
    env.update(NUMBA_CACHE_DIR=str(tmp_path / "cache"), PYTHONPATH=str(SRC))
    cmd = [sys.executable, "-m", "fracsync", "reproduce", "example1", "--t-final", "0.02",
           "--workers", "2", "--out", str(tmp_path / "out")]  # fmt: skip
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("compiling kernels") == 1, proc.stderr
    assert proc.stderr.count("kernels compiled in") == 1, proc.stderr


def test_example_config_is_built_once_and_copied() -> None:
    first = example_config("example1")
    first["run"]["t_final"] = -1.0  # a caller's change stays its own
    first["controller"]["estimator"]["gamma"] = -1.0
    again = example_config("example1")
    assert again["run"]["t_final"] == 10.0
    assert again["controller"]["estimator"]["gamma"] == 1.0e6


def test_the_claims_run_every_spec_on_one_pool(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    # one pool for the five specs (each on its own pool started its workers five times)
    import contextlib

    from fracsync.experiments import claims, pool

    opened: list[int] = []

    @contextlib.contextmanager
    def counting_pool(n: int):  # type: ignore[no-untyped-def]
        opened.append(n)
        yield pool.SerialExecutor()

    monkeypatch.setattr(pool, "local_pool", counting_pool)
    summary = claims.run_claims(tmp_path, t_final=0.02, workers=2)
    assert opened == [2]
    assert summary["n_executed"] == summary["n_runs"] - _shared_runs(claims) > 0
    assert (tmp_path / "claims" / "claims.csv").is_file()
    for name in claims.CLAIM_SPECS:  # each spec's figures are there
        assert (tmp_path / "claims" / name / "fig_compare.png").is_file()
        assert (tmp_path / "claims" / name / "fig_pareto.png").is_file()
    opened.clear()  # a rerun finds every run done: no pool at all
    again = claims.run_claims(tmp_path, t_final=0.02, workers=2)
    assert opened == [] and again["n_executed"] == 0


def _shared_runs(claims) -> int:  # type: ignore[no-untyped-def]
    """Runs of the short claims that an earlier spec holds too (the same run id)."""
    from fracsync.experiments.compare import load_compare_spec

    seen: set[str] = set()
    shared = 0
    for name in claims.CLAIM_SPECS:
        ids = {p.run_id for p in load_compare_spec(claims.claim_spec(name, 0.02)).points()}
        shared += len(ids & seen)
        seen |= ids
    return shared


@pytest.mark.slow
def test_a_run_two_claim_specs_hold_is_computed_once_with_the_same_numbers(
    tmp_path: Path, monkeypatch
) -> None:  # type: ignore[no-untyped-def]
    import csv

    from fracsync.experiments import claims

    assert _shared_runs(claims) > 0  # ex1_types, ex1_baselines, ex1_compensator share runs
    shared = claims.run_claims(tmp_path / "shared", t_final=0.02, workers=1)
    monkeypatch.setattr(claims, "_share_finished", lambda *a: 0)
    alone = claims.run_claims(tmp_path / "alone", t_final=0.02, workers=1)
    assert alone["n_executed"] == alone["n_runs"] == shared["n_runs"]
    assert shared["n_executed"] == shared["n_runs"] - _shared_runs(claims)

    def table(root: Path, *parts: str) -> list[dict[str, str]]:
        with (root.joinpath("claims", *parts)).open() as fh:
            return list(csv.DictReader(fh))

    assert table(tmp_path / "shared", "claims.csv") == table(tmp_path / "alone", "claims.csv")
    for name in claims.CLAIM_SPECS:  # every run's row and metric, bit for bit
        for f in ("pairs.csv", "variants.csv", "compare.csv"):
            assert table(tmp_path / "shared", name, f) == table(tmp_path / "alone", name, f)
