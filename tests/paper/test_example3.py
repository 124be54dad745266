"""Example 3 (the hydrostatic actuator): config, factory, references, reproduce target."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from fracsync import ConfigError
from fracsync.experiments.closedloop import (
    build_reference,
    build_system,
    example_config,
    resolve_config,
    run_closed_loop,
)
from fracsync.experiments.example3 import example3_metrics, plan_example3
from fracsync.experiments.reproduce import reproduce
from fracsync.sim import MultiSine, Staircase
from fracsync.systems import eha_plant
from fracsync.systems.eha import EHAPlant

FILES = [
    "tracking.csv",
    "fig13.png",
    "fig14.png",
    "fig15.png",
    "fig16.png",
    "metrics.json",
    "config.toml",
]


def test_factory_builds_the_scaled_plant_and_checks_keys() -> None:
    p = eha_plant(scale=20.0, F_c=0.0, method="rk4", substeps=50)
    assert isinstance(p.plant, EHAPlant)
    assert p.plant.params.F_c == 0.0 and p.plant.method == "rk4"
    assert p.reset().tolist() == [0.0, 0.0]  # mid-stroke is the origin
    for _ in range(50):
        y = p.step(50.0)
    assert y[0] > 0.0
    assert y[0] == pytest.approx(20.0 * (p.plant.state[0] - 0.06))
    with pytest.raises(ValueError, match=r"unknown EHA parameter.*Fc.*expected any of: D_p"):
        eha_plant(Fc=1.0)
    with pytest.raises(ConfigError, match=r"plant\.params"):
        build_system({"system": "eha", "params": {"nonsense": 1}})
    with pytest.raises(ConfigError, match="V_max must be a positive"):
        build_system({"system": "eha", "params": {"V_max": -1.0}})


def test_staircase_is_c1_with_bounded_derivatives() -> None:
    st = Staircase(levels=(0.0, 2.0, -1.0), times=(1.0, 3.0), ramp=0.5)
    t = np.arange(0.0, 5.0 + 1e-9, 1e-3)
    r = st.value(t)
    assert r[0] == 0.0 and r[t.searchsorted(2.0)] == 2.0 and r[-1] == -1.0
    slope = np.diff(r) / 1e-3
    assert np.max(np.abs(slope)) <= math.pi * 3.0 / (2 * 0.5) * (1 + 1e-3)
    # no jump in the slope (C^1): it changes by at most pi^2 |step| / (2 ramp^2) dt per sample
    assert np.max(np.abs(np.diff(slope))) <= math.pi**2 * 3.0 / (2 * 0.25) * 1e-3 * 1.01
    _, D = st.tabulate(t, 0.98, 2)
    assert np.all(np.isfinite(D)) and np.max(np.abs(D[:, 0])) < 12.0
    with pytest.raises(ValueError, match="overlap"):
        Staircase(levels=(0.0, 1.0, 2.0), times=(1.0, 1.1), ramp=0.5)
    ms = MultiSine(amplitudes=(0.45, -0.15), frequencies=(0.2, 0.6))
    v = ms.value(np.array([0.0, 1e-4]))
    assert v[0] == 0.0 and abs(v[1]) < 1e-8  # starts at rest on the reference
    with pytest.raises(ConfigError, match=r"reference\.params"):
        build_reference({"kind": "multisine", "params": {"amplitudes": [1.0], "frequencies": []}})


def test_config_loads_and_runs_a_short_horizon() -> None:
    cfg = resolve_config({"experiment": "example3", "run": {"t_final": 0.2}})
    assert cfg["plant"]["system"] == "eha" and cfg["controller"]["kind"] == "channel"
    # eq. 55's compensator exactly: s = e H / (2K), u_c = -100 tanh(s / width) = -100 tanh(e/10)
    fb, uc = cfg["controller"]["feedback"], cfg["controller"]["compensator"]
    assert fb["K"] == [1000.0] and uc["gain"] == 100.0
    assert fb["H"] / (2 * fb["K"][0]) / uc["width"] == pytest.approx(1 / 10)
    res = run_closed_loop(cfg)
    assert res.x.shape == (201, 2) and np.all(np.isfinite(res.u))
    m = example3_metrics(res, cfg)
    assert 0.0 < m["rms_mm"] < 2.0 and m["peak_u_V"] < 200.0


@pytest.mark.parametrize("name", ["example3/staircase/ours", "example3/multisine/pid"])
def test_shipped_integrator_and_memory_give_the_references_metrics(name: str) -> None:
    """The shipped speed choices against their references in the closed loop (2 s, through
    stick-slip and reversals): RK4 with free-motion coarse steps against solve_ivp (LSODA),
    and the adaptive law's fast memory against the exact one, all metrics to a relative
    2e-4 (3 significant digits need 5e-4; measured over 10 s: 6e-6 and 3e-9)."""
    from fracsync.experiments.example3 import EXAMPLE3_TABLE_COLUMNS

    shipped = plan_example3(2.0)[name]
    assert shipped["plant"]["params"]["method"] == "rk4"
    assert shipped["controller"]["estimator"]["memory"] == "fast"
    reference = plan_example3(2.0)[name]
    reference["plant"]["params"]["method"] = "LSODA"
    reference["controller"]["estimator"]["memory"] = "exact"
    got = example3_metrics(run_closed_loop(shipped), shipped)
    ref = example3_metrics(run_closed_loop(reference), reference)
    for key in EXAMPLE3_TABLE_COLUMNS[2:]:
        assert got[key] == pytest.approx(ref[key], rel=2e-4, abs=1e-12), key


def test_another_reference_kind_does_not_inherit_the_base_params() -> None:
    staircase = {"levels": [0.0, 0.2], "times": [0.05], "ramp": 0.05}
    cfg = resolve_config(
        {
            "experiment": "example3",
            "run": {"t_final": 0.1},
            "reference": {"kind": "staircase", "params": staircase},
        }
    )
    assert cfg["reference"]["params"] == staircase
    assert run_closed_loop(cfg).y[-1, 0] == pytest.approx(0.2)
    same = resolve_config({"experiment": "example3", "reference": {"params": {"offset": 0.1}}})
    assert same["reference"]["params"]["amplitudes"] == [0.45, -0.15]  # same kind: merged


def test_pid_sees_the_same_units() -> None:
    base = example_config("example3")
    scale = base["plant"]["params"]["scale"]
    from fracsync.control.baselines import PIDParameters

    tuned = PIDParameters()
    assert base["baseline"]["params"]["Kp"] == pytest.approx(tuned.Kp / scale)
    assert base["baseline"]["params"]["Ki"] == pytest.approx(tuned.Ki / scale)
    assert base["baseline"]["params"]["Kd"] == tuned.Kd
    kinds = {k: c["controller"]["kind"] for k, c in plan_example3(1.0).items()}
    assert kinds == {
        "example3/multisine/ours": "channel",
        "example3/multisine/pid": "pid",
        "example3/staircase/ours": "channel",
        "example3/staircase/pid": "pid",
    }


def test_units_keep_the_pid_margin_rule() -> None:
    """The linear part of eq. 55 in the shipped units keeps GM >= 2 / PM >= 30 deg; cm fails."""
    from fracsync.systems.eha import EHAParameters, linearize

    A, b = linearize(EHAParameters().without_friction())
    w = np.logspace(0, 3.5, 6000)
    s = 1j * w
    G = np.array([np.linalg.solve(si * np.eye(5) - A, b)[0] for si in s])

    def gain_margin(scale: float) -> float:
        L = (1000.0 + 10.0) * scale * G * np.exp(-s * 1e-3 / 2)
        ph = np.unwrap(np.angle(L))
        i180 = np.flatnonzero(np.diff(np.sign(ph + np.pi)))
        return float(min(1 / np.abs(L[i]) for i in i180))

    scale = example_config("example3")["plant"]["params"]["scale"]
    assert gain_margin(scale) >= 2.0
    assert gain_margin(100.0) < 1.0  # centimetres: linearly unstable without friction


@pytest.fixture(scope="module")
def short_reproduction(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ex3")
    reproduce("example3", out, t_final=0.6, workers=2)
    return out / "example3"


def test_every_output_file_exists(short_reproduction: Path) -> None:
    missing = [f for f in FILES if not (short_reproduction / f).exists()]
    assert not missing
    with (short_reproduction / "tracking.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["reference"], r["controller"]) for r in rows] == [
        ("multisine", "ours"),
        ("multisine", "pid"),
        ("staircase", "ours"),
        ("staircase", "pid"),
    ]
    for r in rows:
        assert float(r["peak_u_V"]) <= 200.0 and 0.0 <= float(r["saturated_fraction"]) <= 1.0
    metrics = json.loads((short_reproduction / "metrics.json").read_text())
    assert set(metrics) == {"multisine", "staircase"}
    assert 'system = "eha"' in (short_reproduction / "config.toml").read_text()


@pytest.mark.slow
def test_full_horizon_ours_beats_the_pid(tmp_path: Path) -> None:
    """10 s: ours has a lower RMS error than the PID on both references, inside +-200 V."""
    reproduce("example3", tmp_path, t_final=None, workers=2)
    metrics = json.loads((tmp_path / "example3" / "metrics.json").read_text())
    for ref in ("multisine", "staircase"):
        ours, pid = metrics[ref]["ours"], metrics[ref]["pid"]
        assert ours["rms_mm"] < pid["rms_mm"], ref
        assert ours["peak_u_V"] < 200.0 and ours["saturated_fraction"] == 0.0


@pytest.mark.slow
def test_projection_stops_the_parameter_drift() -> None:
    """20 s of the multi-sine: with theta_radius the error does not grow (without: +28 %)."""
    from fracsync.experiments.registry import merge_config

    cfg = merge_config(example_config("example3"), {"run": {"t_final": 20.0}})
    res = run_closed_loop(cfg)
    e = res.e[:, 0]

    def window_rms(a: float, b: float) -> float:
        m = (res.t >= a) & (res.t < b)
        return float(np.sqrt(np.mean(e[m] ** 2)))

    assert window_rms(16.0, 20.0) <= 1.15 * window_rms(4.0, 8.0)
    assert np.max(np.abs(res.u[:-1, 0])) < 200.0
