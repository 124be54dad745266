"""Sweeps never lose or mix work: trajectories verified, provenance checked, limits enforced."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fracsync import ConfigError
from fracsync.cli import main as sweep_main
from fracsync.experiments.sweep import SweepError, load_spec, provenance, run_sweep

SPEC = """
experiment = "_sweep_helpers:toy_hooks"
root_seed = 3
save_trajectories = {save}
{extra}
[base]
t_final = 0.05
{base}
[grid]
lam = [0.5, 1.0, 1.5]
"""


def _spec(write_spec, save: bool = True, extra: str = "", base: str = "") -> Path:
    return write_spec(SPEC.format(save=str(save).lower(), extra=extra, base=base))


def _records(out: Path) -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text()) for p in (out / "runs").glob("*.json")}


@pytest.mark.reliability(
    tried="a sweep rerun with save_trajectories = true after one without (--force)",
    happens="the runs are computed again and their .npz written; records carry size and SHA-256",
)
def test_trajectories_are_part_of_a_record(write_spec, tmp_path: Path) -> None:
    out = tmp_path / "out"
    first = run_sweep(_spec(write_spec, save=False), out, workers=1, progress=False)
    assert first.n_executed == 3 and not list((out / "runs").glob("*.npz"))
    # Asking for trajectories afterwards computes the runs again, this time keeping them.
    again = run_sweep(_spec(write_spec, save=True), out, workers=1, progress=False, force=True)
    assert again.n_executed == 3 and len(list((out / "runs").glob("*.npz"))) == 3
    for rec in _records(out).values():
        info = rec["trajectories"]
        assert info["bytes"] == (out / "runs" / info["file"]).stat().st_size
        assert len(info["sha256"]) == 64
    assert run_sweep(_spec(write_spec), out, workers=1, progress=False).n_executed == 0


@pytest.mark.reliability(
    tried="a deleted, or same-size damaged, trajectory file before a resume",
    happens="that run counts as unfinished and is computed again",
)
def test_a_deleted_or_damaged_trajectory_file_is_noticed(write_spec, tmp_path: Path) -> None:
    out = tmp_path / "out"
    run_sweep(_spec(write_spec), out, workers=1, progress=False)
    npz = sorted((out / "runs").glob("*.npz"))
    npz[0].unlink()
    data = bytearray(npz[1].read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte, same size
    npz[1].write_bytes(bytes(data))
    res = run_sweep(_spec(write_spec), out, workers=1, progress=False)
    assert res.n_executed == 2 and res.counts["ok"] == 3
    assert all(p.exists() for p in npz)


@pytest.mark.reliability(
    tried="a sweep record that lacks fields",
    happens="that run is computed again; the sweep does not crash",
)
def test_a_record_missing_fields_is_computed_again(write_spec, tmp_path: Path) -> None:
    out = tmp_path / "out"
    run_sweep(_spec(write_spec), out, workers=1, progress=False)
    path = sorted((out / "runs").glob("*.json"))[0]
    rec = json.loads(path.read_text())
    del rec["metrics"], rec["elapsed_s"]
    path.write_text(json.dumps(rec))
    res = run_sweep(_spec(write_spec), out, workers=1, progress=False)
    assert res.n_executed == 1 and res.counts["ok"] == 3


@pytest.mark.reliability(
    tried="resuming a sweep under another fracsync version, arithmetic path or numpy",
    happens="refused, naming both environments; --force computes those runs again",
)
def test_records_say_what_produced_them_and_a_mixed_resume_is_refused(
    write_spec, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    run_sweep(_spec(write_spec), out, workers=1, progress=False)
    recs = _records(out)
    assert all(r["provenance"] == provenance() for r in recs.values())
    assert set(provenance()) == {"fracsync", "path", "numpy"}
    path = out / "runs" / f"{sorted(recs)[0]}.json"
    rec = json.loads(path.read_text())
    rec["provenance"] = {**rec["provenance"], "path": "other", "fracsync": "0.0.1"}
    path.write_text(json.dumps(rec))
    with pytest.raises(ConfigError, match=r"1 finished run\(s\) .* fracsync 0\.0\.1 on the other"):
        run_sweep(_spec(write_spec), out, workers=1, progress=False)
    res = run_sweep(_spec(write_spec), out, workers=1, progress=False, force=True)
    assert res.n_executed == 1
    assert all(r["provenance"] == provenance() for r in _records(out).values())


@pytest.mark.reliability(
    tried="a run longer than --timeout",
    happens="stopped and recorded timed_out; the sweep goes on",
)
@pytest.mark.parametrize("workers", [1, 2])
def test_a_run_longer_than_the_timeout_is_timed_out(
    write_spec, tmp_path: Path, workers: int
) -> None:
    spec = _spec(write_spec, base="sleep = 5.0")
    res = run_sweep(spec, tmp_path / "out", workers=workers, progress=False, timeout=0.5)
    assert res.counts["timed_out"] == 3
    assert all(r["error"] == "longer than the timeout of 0.5 s" for r in res.rows)
    again = run_sweep(spec, tmp_path / "out", workers=1, progress=False, retry_failed=True)
    assert again.n_executed == 3  # retry_failed runs them again (here without a timeout)


@pytest.mark.reliability(
    tried="a run whose metric is beyond the spec's metric_bound (e.g. MSE 1.5e8)",
    happens="recorded flagged with the metric named, not ok",
)
def test_a_metric_beyond_the_bound_is_flagged(write_spec, tmp_path: Path) -> None:
    res = run_sweep(
        _spec(write_spec, extra="metric_bound = 0.9"), tmp_path / "out", workers=1, progress=False
    )
    flagged = [r for r in res.rows if r["status"] == "flagged"]
    assert flagged and res.counts["ok"] + len(flagged) == 3
    assert all("is beyond the bound 0.9" in r["error"] for r in flagged)
    with pytest.raises(ConfigError, match=r"metric_bound.*expected a positive number"):
        load_spec(_spec(write_spec, extra="metric_bound = -1.0"))


@pytest.mark.reliability(
    tried="random.n = 1e8 in a sweep spec",
    happens="refused when the spec is read, naming random.n, before any point is built",
)
def test_too_many_runs_are_refused_before_anything_is_built(write_spec) -> None:
    path = write_spec(
        'experiment = "toy_relaxation"\nroot_seed = 0\n'
        "[random]\nn = 100000000\nlam = { uniform = [0.5, 2.0] }\n"
    )
    with pytest.raises(ConfigError, match=r"key 'random.n': the sweep has 100,000,000 runs"):
        load_spec(path)


@pytest.mark.reliability(
    tried="a non-UTF-8 spec, a folder as spec, --out pointing at a file",
    happens="one-line errors, exit 2",
)
def test_unreadable_specs_and_outputs_are_clear_errors(
    write_spec, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    binary = tmp_path / "spec.toml"
    binary.write_bytes(b"experiment = \xff\xfe\n")
    assert sweep_main(["sweep", str(binary), "--out", str(tmp_path / "o")]) == 2
    assert "not UTF-8 text" in capsys.readouterr().err
    assert sweep_main(["sweep", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "cannot read the sweep spec" in capsys.readouterr().err
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    assert sweep_main(["sweep", str(_spec(write_spec)), "--out", str(a_file)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


@pytest.mark.reliability(
    tried="--scheduler at an address where no Dask scheduler listens",
    happens="SweepError saying it cannot reach it (exit 1), after a 10 s timeout",
)
def test_an_unreachable_scheduler_is_a_clear_error(write_spec, tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    with pytest.raises(
        SweepError, match=r"cannot reach the Dask scheduler at 'tcp://127\.0\.0\.1:9'"
    ):
        run_sweep(_spec(write_spec), tmp_path / "out", scheduler="tcp://127.0.0.1:9")


@pytest.mark.reliability(
    tried="a sweep of example1 with grid gamma = -1 or NaN, order = 1.5, t_final = -1, "
    "run.settle_time = 100 in [base], or a [random] range of negative gammas",
    happens="refused before the first run (exit 2), naming the file, the spec's key and the "
    "value, as fracsync run and compare refuse them; no run is made",
)
@pytest.mark.parametrize(
    ("table", "key", "value"),
    [
        (
            "[grid.controller.estimator]\ngamma = [1e6, -1.0]",
            "grid.controller.estimator.gamma",
            "-1.0",
        ),
        ("[grid.controller.estimator]\ngamma = [nan]", "grid.controller.estimator.gamma", "nan"),
        ("[grid.controller.feedback]\norder = [1.5]", "grid.controller.feedback.order", "1.5"),
        ("[grid.run]\nt_final = [0.05, -1.0]", "grid.run.t_final", "-1.0"),
        ("[base.run]\nsettle_time = 100.0", "base.run.settle_time", "100.0"),
        (
            "[random]\nn = 2\n[random.controller.estimator]\ngamma = { uniform = [-5.0, -1.0] }",
            "random.controller.estimator.gamma",
            "-",
        ),
    ],
)
def test_every_value_of_a_sweep_is_checked_before_the_first_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], table: str, key: str, value: str
) -> None:
    spec = tmp_path / "spec.toml"
    base = "" if table.startswith("[base") else "[base.run]\nt_final = 0.05\n"
    spec.write_text(f'experiment = "example1"\nroot_seed = 0\n{base}{table}\n')
    out = tmp_path / "out"
    assert sweep_main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"spec.toml: key '{key}': value {value}" in err, err
    assert not out.exists()


@pytest.mark.reliability(
    tried="save_trajectories = true in a sweep of example1 (or of an experiment that returns "
    "no arrays)",
    happens="each run's t, x, y, e, u saved in its .npz (it saved none: the records said "
    "file null); an experiment that returns none has its runs failed, saying so",
)
def test_every_experiment_saves_its_trajectories_or_says_it_cannot(tmp_path: Path) -> None:
    import numpy as np

    from fracsync.experiments import RunOutput, register_experiment

    spec = {
        "experiment": "example1",
        "root_seed": 0,
        "save_trajectories": True,
        "base": {"run": {"t_final": 0.02, "settle_time": 0.01}},
        "grid": {"controller": {"estimator": {"gamma": [1e6, 2e6]}}},
    }
    res = run_sweep(spec, tmp_path / "ex1", workers=1, progress=False)
    assert res.counts["ok"] == 2
    for rec in _records(tmp_path / "ex1").values():
        with np.load(tmp_path / "ex1" / "runs" / rec["trajectories"]["file"]) as npz:
            assert sorted(npz.files) == ["e", "t", "u", "x", "y"]
            assert npz["t"].shape == (21,) and npz["e"].shape == (21, 2)

    @register_experiment("no_arrays", defaults={"a": 1.0})
    def no_arrays(config: dict, seed: np.random.SeedSequence) -> RunOutput:
        return RunOutput(metrics={"a": config["a"]})

    spec = {"experiment": "no_arrays", "root_seed": 0, "save_trajectories": True}
    res = run_sweep(spec, tmp_path / "none", workers=1, progress=False)
    assert res.counts["failed"] == 1
    (rec,) = _records(tmp_path / "none").values()
    assert "returned no trajectories but the spec asks for them" in rec["error"]


@pytest.mark.parametrize(
    ("experiment", "table", "key", "value"),
    [
        ("table2", "[grid]\nkappa = [1, -3]", "grid.kappa", "-3"),
        ("table2", "[base]\nt_final = -1.0", "base.t_final", "-1.0"),
        ("table2_master", "[base]\nsettle_time = 50.0", "base.settle_time", "50.0"),
        ("noise_example1", "[grid]\nnoise = [0.0, -0.1]", "grid.noise", "-0.1"),
    ],
)
def test_the_studies_values_are_checked_before_the_first_run(
    tmp_path: Path, experiment: str, table: str, key: str, value: str
) -> None:
    text = f'experiment = "{experiment}"\nroot_seed = 0\n{table}\n'
    (tmp_path / "spec.toml").write_text(text)
    with pytest.raises(ConfigError) as info:
        load_spec(tmp_path / "spec.toml")
    assert f"spec.toml: key '{key}': value {value}" in str(info.value)
