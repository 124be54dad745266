"""``fracsync setup``: the derivation rules, the command's errors and files that synchronise."""

from __future__ import annotations

import json
import math
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

from fracsync._errors import ConfigError
from fracsync.cli import main
from fracsync.experiments.config import network_preset
from fracsync.experiments.registry import merge_config
from fracsync.experiments.setup import (
    check_gains,
    derive_setup,
    gamma_rule,
    horizon_rule,
    input_ranges,
    partition_rule,
    plant_time_scale,
    setup_text,
    surface_weight_rule,
    write_setup,
)

DATA = Path(__file__).parent / "data"
DOCS = Path(__file__).parents[2] / "docs"


# ---------------------------------------------------------------------------- the rules


def test_partition_covers_the_range_with_the_shipped_width_ratio() -> None:
    centres, sigma, in_sigma = partition_rule(-20.0, 40.0, 4)
    assert centres == pytest.approx((-20.0, 0.0, 20.0, 40.0))
    assert sigma == pytest.approx((10.0, 20.0))  # [d/2, d], d = 20
    assert in_sigma == pytest.approx((0.1, 0.5))  # [d/200, d/40]: the tutorial's values


def test_partition_input_widths_follow_the_noise_when_it_is_larger() -> None:
    _, _, in_sigma = partition_rule(-1.0, 1.0, 3, noise=0.1)
    assert in_sigma == pytest.approx((0.1, 0.3))
    _, _, quiet = partition_rule(-1.0, 1.0, 3, noise=0.0)
    assert quiet == pytest.approx((1 / 200, 1 / 40))


def test_partition_of_a_constant_signal_is_widened() -> None:
    centres, sigma, _ = partition_rule(3.0, 3.0, 3)
    assert centres == pytest.approx((2.0, 3.0, 4.0))
    assert sigma == pytest.approx((0.5, 1.0))


@pytest.mark.parametrize("bad", [(1.0, 0.0, 3), (0.0, math.inf, 3), (0.0, 1.0, 1)])
def test_partition_refuses_bad_input(bad: tuple[float, float, int]) -> None:
    with pytest.raises(ValueError):
        partition_rule(*bad)


def test_input_ranges_are_the_union_of_the_runs_inside_the_window() -> None:
    t = np.linspace(0.0, 1.0, 1001)
    up = np.column_stack([10.0 + t, t])
    down = np.column_stack([-10.0 - 2 * t, 0.5 * t])
    lows, highs = input_ranges([(t, up)], 0.5, 1.0)
    assert lows == pytest.approx([10.505, 0.505]) and highs == pytest.approx([10.995, 0.995])
    # a second run from another state widens each input's range to cover both runs
    lows2, highs2 = input_ranges([(t, up), (t, down)], 0.5, 1.0)
    assert lows2 == pytest.approx([-11.99, 0.2525]) and highs2 == pytest.approx([10.995, 0.995])
    with pytest.raises(ValueError, match="no sample"):
        input_ranges([(t, up)], 2.0, 3.0)
    with pytest.raises(ValueError, match="no run"):
        input_ranges([], 0.0, 1.0)


def test_plant_time_scale_of_a_sinusoid_is_one_over_omega() -> None:
    omega = 3.0
    t = np.linspace(0.0, 10 * 2 * np.pi / omega, 20001)  # whole periods
    y = np.stack([5.0 * np.sin(omega * t), np.full_like(t, 2.0), np.sin(0.5 * t)], axis=1)
    # the fastest moving component sets it; the constant one is ignored
    assert plant_time_scale(t, y) == pytest.approx(1.0 / omega, rel=1e-3)
    assert plant_time_scale(t, np.ones((len(t), 1))) == math.inf


def test_horizon_is_the_error_dynamics_or_the_plant_whichever_is_faster() -> None:
    T, Np, t_err = horizon_rule([900.0, 30.0], 1.0, 1e-3)  # Example 1: eig -15 (double)
    assert t_err == pytest.approx(1 / 15) and T == t_err and Np == 67
    T, Np, _ = horizon_rule([900.0, 30.0], 0.01, 1e-3)  # a plant faster than (7)
    assert T == 0.01 and Np == 10
    assert horizon_rule([300.0], 1e-5, 1e-3)[1] == 1  # never below one sample


def test_gamma_rule_halves_the_best_finite_probe() -> None:
    probes = [(1e6, -2.0), (1e7, -3.0), (1e8, -2.5), (1e9, math.inf)]
    assert gamma_rule(probes) == (5e6, 1e7)
    with pytest.raises(ValueError):
        gamma_rule([(1e6, math.inf)])


def test_check_gains_refuses_what_matignon_refuses() -> None:
    margin, pb = check_gains([300.0], 0.95)
    assert margin == pytest.approx(math.pi - 0.95 * math.pi / 2)
    assert pb == pytest.approx(1 / 600)  # P = H / (2k)
    with pytest.raises(ValueError, match="Matignon"):
        check_gains([900.0, -30.0], 0.98)


# ---------------------------------------------------------------------------- derive_setup


#: Example 1 on the paper's estimator (eq. 40), whose adaptation rate setup searches.
EX1_NETWORK = {"experiment": "example1", **network_preset("example1")}


@pytest.fixture(scope="module")
def example1_setup() -> object:
    return derive_setup(EX1_NETWORK, source="ex1.toml", probe_time=0.4)


def test_with_the_time_delay_estimate_no_rate_is_probed_and_the_loop_is_judged() -> None:
    says: list[str] = []
    res = derive_setup({"experiment": "example1"}, probe_time=0.4, progress=says.append)
    keys = {d.key for d in res.derived}
    assert "controller.estimator.gamma" not in keys  # the time-delay estimate has no rate
    assert "controller.predictor.printed.e_scale" in keys and "controller.feedback.K" in keys
    assert res.signals["probes"] == [] and math.isfinite(res.signals["probe_score"])
    assert any("time-delay estimate" in line for line in says)
    assert not any("adaptation probe" in line for line in says)
    assert res.signals["judged"]  # the derived loop was run and judged
    est = res.user["controller"]["estimator"]
    assert "kind" not in est and "gamma" not in est  # the base's time-delay estimate is kept


def test_example1_setup_derives_every_value_with_a_rule(example1_setup: object) -> None:
    res = example1_setup
    keys = [d.key for d in res.derived]  # type: ignore[attr-defined]
    for key in (
        "controller.feedback.K",
        "controller.estimator.network.centers",
        "controller.estimator.network.sigma",
        "controller.estimator.network.input_sigma",
        "controller.predictor.working.Np",
        "controller.predictor.working.time_constant",
        "controller.compensator.gain",
        "controller.estimator.gamma",
        "controller.predictor.printed.e_scale",
    ):
        assert key in keys
    assert all(d.rule for d in res.derived)  # type: ignore[attr-defined]
    assert res.value("controller.predictor.working.Np") == 67  # type: ignore[attr-defined]
    assert res.value("controller.compensator.gain") == 11.0  # type: ignore[attr-defined]
    # one partition (the default) over the envelope of every input's measured range
    lo, hi = res.signals["envelope"]  # type: ignore[attr-defined]
    centres = res.value("controller.estimator.network.centers")  # type: ignore[attr-defined]
    assert centres[0] == pytest.approx(lo, abs=1e-5) and centres[-1] == pytest.approx(hi, abs=1e-5)
    ranges = res.signals["input_ranges"]  # type: ignore[attr-defined]
    assert lo == min(a for a, _ in ranges) and hi == max(b for _, b in ranges)
    # the probes climbed until one stopped improving or diverged, and gamma is half the best
    probes = res.signals["probes"]  # type: ignore[attr-defined]
    best_score, best = min((s, g) for g, s in probes if math.isfinite(s))
    gamma = res.value("controller.estimator.gamma")  # type: ignore[attr-defined]
    assert gamma == pytest.approx(best / 2, rel=1e-2)
    assert probes[-1][1] > best_score  # stopped on a worse (or diverged) probe


def test_the_written_file_is_valid_toml_with_a_comment_per_derived_value(
    example1_setup: object,
) -> None:
    text = setup_text(example1_setup)  # type: ignore[arg-type]
    data = tomllib.loads(text)
    assert data["experiment"] == "example1"
    lines = text.splitlines()
    for d in example1_setup.derived:  # type: ignore[attr-defined]
        *table, name = d.key.split(".")
        # the key in its own table ([controller.estimator.network] ...), its rule above it
        start = lines.index(f"[{'.'.join(table)}]")
        i = next(k for k in range(start, len(lines)) if lines[k].startswith(f"{name} = "))
        assert lines[i - 1].startswith("#"), d.key
        node = data
        for part in table:
            node = node[part]
        assert node[name] == d.value


def test_a_diverging_time_delay_loop_is_a_config_error_naming_the_kind() -> None:
    # b0 = 0.3 for the Duffing slave's b = 1: |1 - b / b0| > 1, the loop blows up
    cfg = {"experiment": "example1", "controller": {"estimator": {"tde": {"input_gain": 0.3}}}}
    with pytest.raises(ConfigError, match=r"key 'controller\.estimator\.kind': .*diverged") as e:
        derive_setup(cfg, probe_time=0.2)
    assert "input_gain" in str(e.value)


def test_keep_keeps_the_files_value() -> None:
    res = derive_setup(
        merge_config(EX1_NETWORK, {"controller": {"estimator": {"gamma": 1234.0}}}),
        probe_time=0.1,
        max_probes=1,
        keep=["controller.estimator.gamma"],
    )
    assert res.value("controller.estimator.gamma") == 1234.0
    kept = next(d.rule for d in res.derived if d.key == "controller.estimator.gamma")
    assert "kept" in kept


def test_a_smooth_compensator_gets_the_boundary_layer_rule() -> None:
    res = derive_setup(
        merge_config(EX1_NETWORK, {"controller": {"compensator": {"kind": "tanh"}}}),
        probe_time=0.1,
        max_probes=1,
    )
    width = res.value("controller.compensator.width")
    assert width == pytest.approx(8.962e-4, rel=1e-3)  # compare.md, at H = diag(1000, 1)


def test_the_stabilised_probe_covers_drawn_initial_states() -> None:
    base = {"experiment": "example1", "plant": {"params": {"x0": [0.1, 0.0]}}}
    kw = {"probe_time": 0.2, "max_probes": 1}
    alone = derive_setup(base, **kw)
    assert alone.signals["starts"] == 1  # type: ignore[attr-defined]
    assert alone.signals["cover_time"] == pytest.approx(0.2)  # type: ignore[attr-defined]
    drawn = {
        "population": {"plant.params.x0": {"uniform": [[2.0, 3.0], [-1.0, 1.0]]}},
        "root_seed": 101,
        "n": 2,
        "source": "space.toml",
    }
    both = derive_setup(base, initial_states=drawn, **kw)
    assert both.signals["starts"] == 3  # type: ignore[attr-defined]
    lo1, hi1 = alone.signals["envelope"]  # type: ignore[attr-defined]
    lo3, hi3 = both.signals["envelope"]  # type: ignore[attr-defined]
    assert lo3 <= lo1 and hi3 >= hi1 and (lo3, hi3) != (lo1, hi1)
    centers = "controller.estimator.network.centers"
    rule = next(d.rule for d in both.derived if d.key == centers)
    assert "3 initial states" in rule and "space.toml, root seed 101" in rule
    # a shorter stabilised probe than the adaptation probes is refused
    with pytest.raises(ConfigError, match="--cover-time"):
        derive_setup(base, cover_time=0.1, **kw)


def test_a_partition_per_input_covers_each_inputs_range_and_runs(tmp_path: Path) -> None:
    res = derive_setup(
        {"experiment": "example1"}, probe_time=0.2, max_probes=1, partition="per-input"
    )
    ranges = res.signals["input_ranges"]  # type: ignore[attr-defined]
    rows = res.value("controller.estimator.network.centers")  # type: ignore[attr-defined]
    sigma = res.value("controller.estimator.network.sigma")  # type: ignore[attr-defined]
    inputs = res.value("controller.estimator.network.input_sigma")  # type: ignore[attr-defined]
    assert len(rows) == len(ranges) == len(sigma) == len(inputs) == 2
    for (lo, hi), row, (s_lo, s_up) in zip(ranges, rows, sigma, strict=True):
        assert row[0] == pytest.approx(lo, abs=1e-5) and row[-1] == pytest.approx(hi, abs=1e-5)
        d = (hi - lo) / (len(row) - 1)
        assert (s_lo, s_up) == pytest.approx((d / 2, d), rel=1e-5)
    assert ranges[0] != pytest.approx(ranges[1])  # Example 1's states differ in range
    # the written file is read back and runs with one partition per input
    out = tmp_path / "per_input.toml"
    write_setup(res, out)
    data = tomllib.loads(out.read_text())
    assert data["controller"]["estimator"]["network"]["centers"] == rows
    data["run"] = {**data.get("run", {}), "t_final": 0.05}
    short = tmp_path / "short.toml"
    import tomli_w

    short.write_text(tomli_w.dumps(data))
    assert main(["run", str(short), "--out", str(tmp_path / "o"), "--no-figures"]) == 0
    with pytest.raises(ConfigError, match="--partition"):
        derive_setup({"experiment": "example1"}, probe_time=0.2, partition="each")


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"root_seed": -1}, "root_seed"),
        ({"n": 0}, "'n'"),
        ({"population": {}}, "'population'"),
        ({"population": {"plant.params.x9": {"uniform": [0.0, 1.0]}}}, "population.plant"),
        ({"population": {"grid": {"plant.params.order": [0.9]}}}, "population.grid"),
    ],
)
def test_bad_initial_states_are_refused_naming_the_file_and_key(
    change: dict[str, object], key: str
) -> None:
    drawn = {
        "population": {"plant.params.x0": {"uniform": [[0.0, 1.0], [0.0, 1.0]]}},
        "root_seed": 1,
        "n": 1,
        "source": "space.toml",
        **change,
    }
    with pytest.raises(ConfigError, match=key) as info:
        derive_setup({"experiment": "example1"}, initial_states=drawn, probe_time=0.1)
    assert "space.toml" in str(info.value)


# ---------------------------------------------------------------------------- the command


def _setup(cfg: Path, out: Path, *extra: str) -> int:
    return main(["setup", str(cfg), "--out", str(out), "--quiet", *extra])


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (
            "[controller.feedback]\nK = [900.0, -30.0]\n",
            "key 'controller.feedback.K': K violates Matignon",
        ),
        ('[controller]\nkind = "pid"\n', "key 'controller.kind': setup configures the law (6)"),
        ("[controller.estimator]\ngama = 1.0\n", "key 'controller.estimator.gama': unknown key"),
        ("[controller]\ngamma = 1.0\n", "key 'controller.gamma': moved to controller.estimator"),
        ('[reference]\nkind = "sinusoid"\n', "key 'reference.kind'"),
        ("[run\n", "not valid TOML"),
    ],
)
def test_bad_input_is_refused_naming_file_and_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, expected: str
) -> None:
    cfg = tmp_path / "my.toml"
    cfg.write_text('experiment = "example1"\n' + text)
    out = tmp_path / "new.toml"
    assert _setup(cfg, out, "--probe-time", "0.05") == 2
    err = capsys.readouterr().err
    assert "my.toml" in err and expected in err
    assert not out.exists()


def test_command_refuses_to_overwrite_and_bad_flags(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "my.toml"
    cfg.write_text('experiment = "example1"\n')
    out = tmp_path / "new.toml"
    out.write_text("keep me\n")
    assert _setup(cfg, out) == 2
    assert "new.toml: exists; use --force" in capsys.readouterr().err
    assert out.read_text() == "keep me\n"
    assert _setup(cfg, tmp_path / "new.txt") == 2
    assert "expected a file name ending in .toml" in capsys.readouterr().err
    assert _setup(cfg, tmp_path / "x.toml", "--keep", "controller.gama") == 2
    assert "key 'controller.gama'" in capsys.readouterr().err
    assert _setup(cfg, tmp_path / "x.toml", "--keep", "controller.gamma") == 2
    assert "moved to controller.estimator.gamma" in capsys.readouterr().err
    assert _setup(tmp_path / "missing.toml", tmp_path / "y.toml") == 2
    assert "missing.toml: file not found" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["setup", str(cfg), "--out", str(tmp_path / "z.toml"), "--probe-time", "-1"])
    space = tmp_path / "space.toml"
    space.write_text('[population]\n"plant.params.x0" = { uniform = [[0.0, 1.0], [0, 1]] }\n')
    assert _setup(cfg, tmp_path / "p.toml", "--population", str(space)) == 2
    assert "space.toml: key 'tuning': expected a [tuning] table" in capsys.readouterr().err


def _run_written(tmp_path: Path, cfg: Path, t_final: float, settle: float) -> dict[str, float]:
    new = cfg.parent / f"{cfg.stem}_setup.toml"
    assert _setup(cfg, new, "--force") == 0
    data = tomllib.loads(new.read_text())
    data.setdefault("run", {}).update({"t_final": t_final, "settle_time": settle})
    data["run"]["memory"] = "fast"
    data["controller"].setdefault("estimator", {})["memory"] = "fast"
    import tomli_w

    short = cfg.parent / f"{cfg.stem}_short.toml"
    short.write_text(tomli_w.dumps(data))
    out = tmp_path / f"out_{cfg.stem}"
    assert main(["run", str(short), "--out", str(out), "--no-figures"]) == 0
    return json.loads((out / "metrics.json").read_text())


def test_example1_setup_file_runs_and_synchronises(tmp_path: Path) -> None:
    cfg = tmp_path / "ex1.toml"
    cfg.write_text('experiment = "example1"\n[run]\nt_final = 0.5\n')
    m = _run_written(tmp_path, cfg, 1.0, 0.5)
    # states of size 1 to 20; the shipped file reaches max |e1| ~ 0.02 after 2 s
    assert m["max_e1"] < 0.05 and m["max_e2"] < 1.0


@pytest.mark.parametrize(
    "pair",
    [
        pytest.param("tutorial", marks=pytest.mark.slow),
        "lorenz_rossler",  # the pair not in the docs: in the default suite
        pytest.param("example1", marks=pytest.mark.slow),
        pytest.param("example2", marks=pytest.mark.slow),
    ],
)
def test_setup_files_synchronise_every_pair(tmp_path: Path, pair: str) -> None:
    if pair == "tutorial":
        shutil.copy(DOCS / "examples/chen.py", tmp_path / "chen.py")
        text = (DOCS / "tutorial.md").read_text()
        body = text[text.index("<!-- file: my_chen.toml -->") :].split("```toml\n", 1)[1]
        cfg = tmp_path / "my_chen.toml"
        cfg.write_text(body.split("```", 1)[0])
    elif pair == "lorenz_rossler":
        for name in ("lorenz_rossler.py", "lorenz_rossler.toml"):
            shutil.copy(DATA / name, tmp_path / name)
        cfg = tmp_path / "lorenz_rossler.toml"
    else:
        cfg = tmp_path / f"{pair}.toml"
        cfg.write_text(f'experiment = "{pair}"\n')
    m = _run_written(tmp_path, cfg, 5.0, 1.0)
    n = 2 if pair == "example1" else 3
    worst = max(m[f"max_e{i}"] for i in range(1, n + 1))
    # synchronised: states of size 1 to 40, max |e_i| after 1 s below 0.2 (measured: 0.08
    # tutorial, 0.03 Lorenz/Rossler, 0.09 Example 1, 0.015 Example 2)
    assert math.isfinite(worst) and worst < 0.2, m


def test_a_kept_unset_key_stays_unset_and_a_given_compensator_gain_is_kept() -> None:
    res = derive_setup(
        {"experiment": "example1", "controller": {"compensator": {"gain": 30.0}}},
        probe_time=0.1,
        max_probes=1,
        keep=["controller.predictor.working.Np"],
    )
    assert "controller.predictor.working.Np" not in [d.key for d in res.derived]
    working = tomllib.loads(setup_text(res))["controller"]["predictor"]["working"]
    assert "Np" not in working
    assert res.value("controller.compensator.gain") == 30.0


GT_TOML = """# the user's 3-state chain: only K is given, everything else is example1's
[run]
t_final = 1.0
[master]
system = "genesio_tesi:GTMaster"
[plant]
system = "genesio_tesi:GTSlave"
[controller.feedback]
K = [1000.0, 300.0, 30.0]
order = 0.95
"""


def _gt_files(tmp_path: Path, extra: str = "") -> Path:
    data = Path(__file__).parent / "data"
    shutil.copy(data / "genesio_tesi.py", tmp_path / "genesio_tesi.py")
    cfg = tmp_path / "gt.toml"
    cfg.write_text(GT_TOML + extra)
    return cfg


@pytest.mark.reliability(
    tried="a 3-state chain whose file leaves H to the base (example1's 2 x 2 H)",
    happens="run: ConfigError on controller.feedback.H saying the value is the base's; "
    "setup derives H = 1 with its reason",
)
def test_a_base_value_that_does_not_fit_the_plant_is_named_as_the_bases(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = _gt_files(tmp_path)
    assert main(["run", str(cfg), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "key 'controller.feedback.H': must have shape (3, 3)" in err
    assert "comes from the base experiment example1: the file does not set" in err
    res = derive_setup(cfg, probe_time=0.1, max_probes=2)
    (h,) = [d for d in res.derived if d.key == "controller.feedback.H"]
    assert h.value == surface_weight_rule([1000.0, 300.0, 30.0])[0]
    assert h.value[0][0] == 1e7 and "example1's H is (2, 2)" in h.rule
    assert res.user["controller"]["feedback"]["H"] == h.value


def test_the_surface_weight_rule_nears_the_nominal_surface() -> None:
    from fracsync.control import companion_matrix, input_vector, lyapunov_P

    H, h = surface_weight_rule([900.0, 30.0])
    assert h == 1e6 and H == [[1e6, 0.0], [0.0, 1.0]]  # what example1.toml ships
    pb = lyapunov_P(companion_matrix([900.0, 30.0]), np.asarray(H)) @ input_vector(2)
    # s = Pb_1 e1 + Pb_2 e2: the ratio approaches its bound 1 / k2 from above (SPR)
    assert 1 / 30 < pb[1] / pb[0] < 1.001 / 30
    assert surface_weight_rule([1000.0, 300.0, 30.0])[1] == 1e7


def test_a_files_own_h_of_the_wrong_shape_is_the_files_fault(tmp_path: Path) -> None:
    cfg = _gt_files(tmp_path, "H = [[1.0, 0.0], [0.0, 1.0]]\n")
    with pytest.raises(ConfigError, match=r"key 'controller\.feedback\.H': must have shape") as e:
        derive_setup(cfg, probe_time=0.1, max_probes=2)
    assert "base experiment" not in str(e.value)


def test_setup_judges_its_controller_and_exits_5_when_it_is_not_worth_using(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # On this chain the fixed network of f_hat buys nothing over K alone (issue 23's finding):
    # setup says so, writes the file for inspection and exits 5.
    cfg = _gt_files(tmp_path, 'H = 1.0\n[controller.estimator]\nkind = "network"\n')
    out = tmp_path / "gt_setup.toml"
    status = main(["setup", str(cfg), "--out", str(out), "--probe-time", "1.0"])
    err = capsys.readouterr().err
    assert status == 5 and out.is_file()
    # the rate probes go down to where the network does nothing: a tie is said, not failed
    assert "the estimator neither helps nor hurts here" in err
    assert "does not synchronise from start 0" in err  # the 1 s probe's steady window
    assert "is written for inspection" in err
    # the probes went below the first rate (its best was the lowest), and stopped there
    assert "(below the first)" in err


def test_a_weak_gain_is_said_not_to_synchronise(tmp_path: Path) -> None:
    text = GT_TOML.replace("K = [1000.0, 300.0, 30.0]", "K = [8.0, 12.0, 6.0]") + "H = 1.0\n"
    (tmp_path / "weak.toml").write_text(text)
    shutil.copy(Path(__file__).parent / "data" / "genesio_tesi.py", tmp_path)
    res = derive_setup(tmp_path / "weak.toml", probe_time=0.3, max_probes=3)
    assert any("does not synchronise from start 0" in p for p in res.problems)
    judged = res.signals["judged"]
    assert judged["starts"][0]["derived"]["steady_rms"][0] > 0.0


def test_judge_setup_passes_a_controller_whose_estimator_helps() -> None:
    from fracsync.experiments.closedloop import resolve_config
    from fracsync.experiments.setup import judge_setup

    cfg = resolve_config({"experiment": "example1"})
    masters = [np.column_stack([np.sin(np.linspace(0, 20, 500)) * 2.0] * 2)]
    judged, problems = judge_setup([cfg], {}, 1.0, 0.5, 2, masters, "<test>")
    assert judged["mean_score"] < judged["mean_score_estimator_off"] - 0.01
    assert problems == []
