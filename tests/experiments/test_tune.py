"""``fracsync tune``: the space file, the command's errors, pruning, resuming after a kill."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
import tomllib
from pathlib import Path

import pytest

from fracsync.cli import main
from fracsync.experiments.tune import PENALTY, load_space, run_tune

SRC = Path(__file__).parents[2] / "src"

SPACE = """\
trials = 3
metrics = ["win_rms_e*"]
window = [0.1, 0.2]
t_final = 0.2

[tuning]
root_seed = 101
n = 2

[heldout]
root_seed = 2
n = 3

[population]
"plant.params.x0" = {{ uniform = [[-0.5, 0.5], [-1.0, 1.0]] }}

[params]
{params}
"""


def _files(
    tmp_path: Path, params: str = '"controller.estimator.gamma" = { loguniform = [1e5, 3e6] }'
):
    cfg = tmp_path / "ex1.toml"
    # the network's adaptation rate is what these tests tune (the shipped estimator of
    # Example 1 is the time-delay estimate, which has no gamma)
    cfg.write_text(
        'experiment = "example1"\n[controller.estimator]\nkind = "network"\n'
        "[controller.feedback]\nH = [[1000.0, 0.0], [0.0, 1.0]]\n"
    )
    space = tmp_path / "space.toml"
    space.write_text(SPACE.format(params=params))
    return cfg, space


# ---------------------------------------------------------------------------- the space file


@pytest.mark.parametrize(
    ("change", "key", "expected"),
    [
        ({"trails": 3}, "trails", "unknown key"),
        ({"params": {}}, "params", "at least one parameter"),
        (
            {"params": {"controller.estimator.gamma": {"normal": [0, 1]}}},
            "params.controller.estimator.gamma",
            "exactly one of uniform",
        ),
        (
            {"params": {"controller.estimator.gamma": {"loguniform": [0.0, 1.0]}}},
            "params.controller.estimator.gamma.loguniform",
            "0 < lo <= hi",
        ),
        (
            {"params": {"controller.estimator.gamma": {"uniform": [2.0, 1.0]}}},
            "params.controller.estimator.gamma.uniform",
            "lo <= hi",
        ),
        (
            {"params": {"controller.predictor.printed.Np": {"integers": [1.5, 3]}}},
            "params.controller.predictor.printed.Np.integers",
            "lo <= hi",
        ),
        (
            {"params": {"controller.predictor.printed.Np": {"integers": [1, 3], "scale": True}}},
            "params.controller.predictor.printed.Np.scale",
            "a factor",
        ),
        ({"heldout": {"root_seed": 101}}, "heldout.root_seed", "must differ"),
        ({"tuning": {"n": 1}}, "n", "integer >= 2"),
        ({"window": [2.0, 1.0]}, "window", "0 <= t0 < t1"),
        ({"metrics": "win_rms_e1"}, "metrics", "a list of metric names"),
    ],
)
def test_a_bad_space_names_the_key(change: dict, key: str, expected: str) -> None:
    raw = {"params": {"controller.estimator.gamma": {"loguniform": [1e5, 1e6]}}, **change}
    with pytest.raises(ValueError) as info:
        load_space(raw)
    assert f"key '{key}'" in str(info.value) and expected in str(info.value)


def test_nested_and_dotted_parameter_tables_read_alike() -> None:
    dotted = load_space({"params": {"controller.estimator.gamma": {"loguniform": [1.0, 2.0]}}})
    nested = load_space(
        {"params": {"controller": {"estimator": {"gamma": {"loguniform": [1.0, 2.0]}}}}}
    )
    assert dotted.params == nested.params


@pytest.mark.parametrize(
    ("params", "expected"),
    [
        (
            '"controller.estimator.gama" = { loguniform = [1.0, 2.0] }',
            "key 'params.controller.estimator.gama': not a key",
        ),
        ('"controller.feedback.K" = { loguniform = [1.0, 2.0] }', "scale = true"),
        (
            '"controller.estimator.gamma" = { loguniform = [1.0, 2.0], scale = true }',
            "scales a list",
        ),
        ('"controller.predictor.enabled" = { uniform = [0.0, 1.0] }', "choice = [true, false]"),
        (
            '"controller.wp_effort" = { uniform = [1.0, 4.0] }',
            "key 'params.controller.wp_effort': moved to controller.predictor.working.effort",
        ),
    ],
)
def test_the_command_refuses_a_space_that_does_not_fit_the_config(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], params: str, expected: str
) -> None:
    cfg, space = _files(tmp_path, params)
    out = tmp_path / "out"
    assert main(["tune", str(cfg), "--space", str(space), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "space.toml" in err and expected in err
    assert not (out / "study.db").exists()


@pytest.mark.parametrize(
    ("config", "params", "expected"),
    [
        ("", '"controller.estimator.gamma" = { loguniform = [1e5, 3e6] }', "kind is 'tde'"),
        ("", '"controller.estimator.network.sigma" = { loguniform = [0.5, 2.0], scale = true }',
         "no adaptation rate or network"),
        ('[controller.estimator]\nkind = "network"\n',
         '"controller.estimator.tde.time_constant" = { uniform = [0.0, 0.01] }',
         "reads no time-delay estimate"),
        ("[controller.estimator]\nenabled = false\n",
         '"controller.estimator.gamma" = { loguniform = [1e5, 3e6] }', "enabled is false"),
    ],
)  # fmt: skip
def test_a_parameter_the_estimator_never_reads_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], config: str, params: str, expected: str
) -> None:
    # Example 1 ships the time-delay estimate: a search over the network's rate would run the
    # same loop in every trial
    cfg, space = _files(tmp_path, params)
    cfg.write_text('experiment = "example1"\n' + config)
    out = tmp_path / "out"
    assert main(["tune", str(cfg), "--space", str(space), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "space.toml" in err and "has no effect" in err and expected in err, err
    assert not out.exists() or not (out / "study.db").exists()
    # searching the kind too makes the rate meaningful again
    both = params + '\n"controller.estimator.kind" = { choice = ["tde", "network"] }'
    _, space2 = _files(tmp_path, both)
    from fracsync.experiments.config import resolve_config
    from fracsync.experiments.tune import _check_params, load_space

    _check_params(load_space(space2), resolve_config({"experiment": "example1"}))


def test_a_missing_file_and_a_missing_optuna_are_clear(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg, space = _files(tmp_path)
    args = ["tune", str(cfg), "--space", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]
    assert main(args) == 2
    assert "nope.toml: file not found" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "optuna", None)  # import optuna now raises ImportError
    assert main(["tune", str(cfg), "--space", str(space), "--out", str(tmp_path / "o")]) == 1
    assert "pip install 'fracsync[tune]'" in capsys.readouterr().err


# ---------------------------------------------------------------------------- a study


def test_a_small_study_writes_a_tuned_file_with_its_record(tmp_path: Path) -> None:
    cfg, space = _files(tmp_path)
    res = run_tune(cfg, space, tmp_path / "out", workers=1)
    assert res.n_complete == 3 and res.n_pruned == 0
    # the untuned file's values are the first trial: the best can only be as good or better
    assert res.untuned_score >= res.best_score
    text = (tmp_path / "out/tuned.toml").read_text()
    data = tomllib.loads(text)
    assert data["controller"]["estimator"]["gamma"] == res.best["controller.estimator.gamma"]
    for words in (
        "Search space",
        "loguniform [100000.0, 3000000.0]",
        "Budget: 3 trials",
        "root_seed 101, 2 draws",
        "Held-out verdict (root_seed 2, 3 draws",
        "win_rms_e1: untuned",
    ):
        assert words in text, words
    assert [r["n"] for r in res.heldout_rows] == [3, 3]  # win_rms_e1, win_rms_e2
    # the tuned file runs as it is
    assert (
        main(
            [
                "run",
                str(tmp_path / "out/tuned.toml"),
                "--out",
                str(tmp_path / "run"),
                "--no-figures",
            ]
        )
        == 0
    )
    # rerunning the same study computes nothing
    again = run_tune(cfg, space, tmp_path / "out", workers=1)
    assert again.n_computed == 0 and again.best == res.best
    # another space in the same folder is refused unless forced
    space.write_text(space.read_text().replace("3e6", "4e6"))
    with pytest.raises(ValueError, match="another config or space"):
        run_tune(cfg, space, tmp_path / "out", workers=1)


def test_gains_outside_the_matignon_region_are_pruned_without_running(tmp_path: Path) -> None:
    cfg, space = _files(
        tmp_path, '"controller.feedback.K" = { uniform = [-2.0, -0.5], scale = true }'
    )
    with pytest.raises(ValueError, match="every one was pruned"):
        run_tune(cfg, space, tmp_path / "out", workers=1, trials=2)
    assert not (tmp_path / "out/trials").exists()  # no run was made
    assert PENALTY > 100  # a failed trial's score is worse than any error's log


def _complete(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(db, timeout=1.0) as con:
            return con.execute("SELECT COUNT(*) FROM trials WHERE state = 'COMPLETE'").fetchone()[0]
    except sqlite3.Error:
        return 0


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_study_resumes_without_recomputing_a_finished_trial(
    tmp_path: Path, sig: signal.Signals
) -> None:
    cfg, space = _files(tmp_path)
    space.write_text(space.read_text().replace("trials = 3", "trials = 40"))
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    cmd = [
        sys.executable,
        "-m",
        "fracsync",
        "tune",
        str(cfg),
        "--space",
        str(space),
        "--out",
        str(out),
        "--workers",
        "1",
        "--quiet",
    ]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while _complete(out / "study.db") < 3 and time.monotonic() < deadline:
            assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
            time.sleep(0.05)
        os.kill(proc.pid, sig)
    finally:
        status = proc.wait()
    # SIGTERM is handled as Ctrl-C: the command stops cleanly with status 143, in one line
    assert status == (143 if sig == signal.SIGTERM else -signal.SIGKILL)
    if sig == signal.SIGTERM:
        assert proc.stderr is not None
        assert proc.stderr.read().decode().splitlines() == [
            f"fracsync tune: terminated; rerun the same command to resume in {out}"
        ]
    with sqlite3.connect(out / "study.db") as con:
        finished = con.execute("SELECT number FROM trials WHERE state = 'COMPLETE'").fetchall()
    assert 3 <= len(finished) < 40, "the study was not killed midway"
    runs = sorted((out / "trials").glob("*/runs/*.json"))
    before = {p: p.stat().st_mtime_ns for p in runs}
    res = run_tune(cfg, space, out, workers=1, trials=len(finished) + 1)
    # the budget was already (almost) spent: at most the one trial in flight and one more ran
    assert res.n_complete == len(finished) + 1
    assert res.n_computed <= 2 * 2 + 2 * 3  # two trials of 2 draws at most, the held-out pairs
    for p, mtime in before.items():
        assert p.stat().st_mtime_ns == mtime, f"{p} was computed again"
    text = textwrap.dedent((out / "trials.csv").read_text())
    assert text.count("COMPLETE") == res.n_complete


def test_a_trial_whose_runs_diverge_scores_the_penalty_and_the_file_says_so(
    tmp_path: Path,
) -> None:
    cfg, space = _files(tmp_path, '"controller.estimator.gamma" = { loguniform = [1e12, 1e13] }')
    res = run_tune(cfg, space, tmp_path / "out", workers=1, trials=1)
    assert res.best_score == PENALTY
    assert "nothing was found that runs" in res.verdict[0]
    text = (tmp_path / "out/tuned.toml").read_text()
    assert "nothing was found" in text and "of which 1 with a failed or diverged run" in text


def test_a_scaled_parameter_scales_rows_of_mfs_entry_by_entry() -> None:
    from fracsync.experiments.tune import TuneParameter

    p = TuneParameter("controller.estimator.network.sigma", "loguniform", (0.5, 2.0), True)
    assert p.apply(2.0, [[1.0, 2.0], [3.0, 4.0]]) == [[2.0, 4.0], [6.0, 8.0]]
    assert p.apply(0.5, [1.0, 3.0]) == [0.5, 1.5]


# ---------------------------------------------------------------- resuming is the same search


def _interrupt_at(monkeypatch: pytest.MonkeyPatch, call: int) -> None:
    """Ctrl-C when the ``call``-th trial (counted from 1) starts its runs."""
    from fracsync.experiments import compare

    real, calls = compare.run_compare, [0]

    def run_compare(*args: object, **kwargs: object) -> object:
        calls[0] += 1
        if calls[0] == call:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(compare, "run_compare", run_compare)


def _finished(out: Path) -> list[tuple[dict, float, bool]]:
    import optuna

    study = optuna.load_study(study_name="fracsync-tune", storage=f"sqlite:///{out}/study.db")
    return [
        (t.params, t.value, bool(t.user_attrs.get("untuned")))
        for t in study.get_trials(deepcopy=False)
        if t.state.name == "COMPLETE"
    ]


@pytest.mark.reliability(
    tried="fracsync tune interrupted (Ctrl-C) at its first or fourth trial, then resumed",
    happens="the same study as without the interruption: the same trials, values and best "
    "(each trial's sampler seeded from the seed and its place, not restarted)",
)
@pytest.mark.parametrize("call", [1, 4])
def test_an_interrupted_study_resumes_into_the_uninterrupted_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, call: int
) -> None:
    cfg, space = _files(tmp_path)
    whole = run_tune(cfg, space, tmp_path / "whole", workers=1, trials=7)
    with monkeypatch.context() as m:
        _interrupt_at(m, call)
        with pytest.raises(KeyboardInterrupt):
            run_tune(cfg, space, tmp_path / "cut", workers=1, trials=7)
    resumed = run_tune(cfg, space, tmp_path / "cut", workers=1, trials=7)
    assert _finished(tmp_path / "cut") == _finished(tmp_path / "whole")
    # no proposal repeated (a restarted sampler proposes its first trials again)
    gammas = [p["controller.estimator.gamma"] for p, _, _ in _finished(tmp_path / "whole")]
    assert len(set(gammas)) == len(gammas) == 7
    assert (resumed.best, resumed.best_score, resumed.untuned_score) == (
        whole.best,
        whole.best_score,
        whole.untuned_score,
    )


@pytest.mark.reliability(
    tried="Ctrl-C in fracsync tune during a trial, then the same command again",
    happens="exit 130 with one line (no Optuna traceback); the rerun names the trial it "
    "enqueues again by its number in trials.csv",
)
def test_an_interrupt_is_one_line_and_the_rerun_numbers_the_trial_as_trials_csv(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capfd: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    cfg, space = _files(tmp_path)
    out = tmp_path / "out"
    args = ["tune", str(cfg), "--space", str(space), "--out", str(out), "--workers", "1"]
    with monkeypatch.context() as m:
        _interrupt_at(m, 3)
        assert main([*args, "--quiet"]) == 130
    err = capfd.readouterr().err
    # Optuna's handler may hold another stream than this test's: its records are checked too
    assert not [r.getMessage() for r in caplog.records if r.name.startswith("optuna")]
    assert err.splitlines() == [
        f"fracsync tune: interrupted; rerun the same command to resume in {out}"
    ]
    assert main(args) == 0
    err = capfd.readouterr().err
    failed = [
        row.split(",")[0]
        for row in (out / "trials.csv").read_text().splitlines()
        if ",FAIL," in row
    ]
    assert failed == ["2"]
    assert "tune: trial 2 was interrupted; enqueued again" in err, err


def test_a_best_value_at_an_edge_of_its_range_is_said() -> None:
    from fracsync.experiments.tune import TuneParameter, TuneSpace, edge_notes

    gamma = TuneParameter("controller.estimator.gamma", "loguniform", (1e4, 1e8))
    assert gamma.at_edge(1.1e4) == "lower" and gamma.at_edge(0.95e8) == "upper"
    assert gamma.at_edge(1e6) is None  # the middle on the log scale
    k = TuneParameter("controller.feedback.K", "uniform", (0.3, 3.0), scale=True)
    assert k.at_edge(2.98) == "upper" and k.at_edge(1.0) is None
    n = TuneParameter("controller.predictor.working.Nc", "integers", (1, 5))
    assert n.at_edge(1) == "lower" and n.at_edge(3) is None and n.at_edge(5) == "upper"
    assert TuneParameter("x", "choice", ("a", "b")).at_edge("a") is None
    sp = TuneSpace(params=(gamma, k), population={}, source="dir/space.toml")
    notes = edge_notes(sp, {"controller.estimator.gamma": 1.2e4, "controller.feedback.K": 2.98})
    assert len(notes) == 2
    assert notes[1].startswith(
        "controller.feedback.K: the best factor 2.98 sits at the upper edge of its range [0.3, 3.0]"
    )
    assert "widen the range in space.toml" in notes[0]


def test_the_tuned_file_and_the_log_say_a_value_sits_at_an_edge(tmp_path: Path) -> None:
    # an integer range of two values: whichever is best sits at an edge
    cfg, space = _files(tmp_path, '"controller.predictor.working.Nc" = { integers = [1, 2] }')
    said: list[str] = []
    res = run_tune(cfg, space, tmp_path / "out", workers=1, say=said.append)
    assert len(res.at_edge) == 1 and res.at_edge[0].startswith("controller.predictor.working.Nc")
    text = (tmp_path / "out/tuned.toml").read_text()
    assert "# At an edge of the search space:" in text and res.at_edge[0][:40] in text
    assert any(line.startswith("tune: note: controller.predictor.working.Nc") for line in said)
