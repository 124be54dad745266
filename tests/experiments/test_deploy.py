"""``fracsync.load_controller``: the configured controller stepped from measurements only, its
checks, its checkpoints, and the closed loop it gives through ``simulate``."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

import fracsync
from fracsync import ConfigError
from fracsync._state import read_state
from fracsync.experiments.closedloop import build_closed_loop, resolve_config
from fracsync.sim import simulate
from fracsync.sim.deploy import CheckpointError, DeployedController

PRINTED = {"controller": {"predictor": {"kind": "printed"}, "compensator": {"kind": "sign"}}}
#: Example 1 (working predictor), the printed preset, Example 2 (a channel bank), baselines
#: (the HPS keeps a growing, bounded list of past states).
CONFIGS = {
    "example1": {"experiment": "example1"},
    "printed": {"experiment": "example1", **PRINTED},
    "example2": {"experiment": "example2"},
    "sliding_mode": {"experiment": "example1", "controller": {"kind": "sliding_mode"}},
    "hps": {"experiment": "example2", "controller": {"kind": "hps"}},
}


def _inputs(d: int, n: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """A master-like ``y`` (smooth) and a slave ``x`` near it, ``n`` samples of ``d`` states."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    y = np.stack([np.sin((k + 1) * t + k) for k in range(d)], axis=1)
    x = y + 0.05 * np.cos(3 * t)[:, None] + 1e-3 * rng.standard_normal((n, d))
    return x, y


def _run(ctrl: DeployedController, x: np.ndarray, y: np.ndarray, start: int = 0) -> np.ndarray:
    return np.array([ctrl.step((start + n) * 1e-3, x[n], y[n]).copy() for n in range(len(x))])


@pytest.fixture(params=["jit", "numpy"])
def jit_mode(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    if request.param == "numpy":
        monkeypatch.setenv("FRACSYNC_JIT", "0")
    return str(request.param)


@pytest.mark.parametrize("name", list(CONFIGS))
def test_restored_checkpoint_gives_the_next_2000_inputs_bit_for_bit(
    name: str, jit_mode: str, tmp_path: Path
) -> None:
    ctrl = fracsync.load_controller(CONFIGS[name], warm=0)
    d = ctrl.dim
    x, y = _inputs(d, 2400)
    _run(ctrl, x[:400], y[:400])
    path = ctrl.checkpoint(tmp_path / "ctrl.npz")
    after = _run(ctrl, x[400:], y[400:], 400)
    fresh = fracsync.load_controller(CONFIGS[name], warm=0)
    fresh.restore(path)
    assert fresh.samples == 400
    again = _run(fresh, x[400:], y[400:], 400)
    assert after.shape == (2000, ctrl.n_inputs) and np.isfinite(after).all()
    assert np.array_equal(after, again)


@pytest.mark.parametrize("at", [0, 1, 61, 130, 1025])
def test_a_checkpoint_at_any_sample_restores(at: int, tmp_path: Path) -> None:
    # the fast memories fold their ring every W samples: a checkpoint between folds included
    ctrl = fracsync.load_controller("example1", warm=0)
    x, y = _inputs(2, at + 300)
    _run(ctrl, x[:at], y[:at])
    ctrl.checkpoint(tmp_path / "c.npz")
    after = _run(ctrl, x[at:], y[at:], at)
    fresh = fracsync.load_controller("example1", warm=0)
    fresh.restore(tmp_path / "c.npz")
    assert np.array_equal(after, _run(fresh, x[at:], y[at:], at))


def test_reset_and_warm_up_leave_the_inputs_of_a_fresh_controller() -> None:
    x, y = _inputs(2, 300)
    cold = _run(fracsync.load_controller("example1", warm=0), x, y)
    warm = fracsync.load_controller("example1", warm=200)
    assert np.array_equal(cold, _run(warm, x, y))
    warm.reset()
    assert warm.samples == 0 and np.array_equal(cold, _run(warm, x, y))


def test_step_returns_the_plants_inputs_as_a_float_array() -> None:
    one = fracsync.load_controller("example1", warm=0)
    u = one.step(0.0, [1.0, -1.0], [0.0, 0.0])
    assert u.shape == (1,) and u.dtype == np.float64 and not u.flags.writeable
    bank = fracsync.load_controller("example2", warm=0)
    assert bank.step(0.0, [1.2, 2.4, 11.0], [0.1, 4.0, 0.5]).shape == (3,)


def test_the_configured_actuator_limit_is_applied() -> None:
    free = fracsync.load_controller({"experiment": "example1"}, warm=0)
    limited = fracsync.load_controller({"experiment": "example1", "run": {"u_max": 5.0}}, warm=0)
    assert limited.u_max is not None and limited.u_max.tolist() == [5.0]
    x, y = _inputs(2, 50)
    raw, clipped = _run(free, x, y), _run(limited, x, y)
    assert np.abs(raw).max() > 5.0  # the limit acts
    assert np.array_equal(clipped, np.clip(raw, -5.0, 5.0))  # a clip of the same law


@pytest.mark.reliability(
    tried="a deployed controller's step given a state of the wrong length, a non-finite "
    "measurement or time, or text",
    happens="ValueError naming the argument (x, y, dqy or t) and what was expected; the "
    "controller's state is unchanged (its next inputs are a twin's bit for bit)",
)
@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda c: c.step(0.0, [1.0, 2.0, 3.0], [0.0, 0.0]), r"x must have 2 entries"),
        (lambda c: c.step(0.0, [1.0, 2.0], [0.0]), r"y must have 2 entries"),
        (lambda c: c.step(0.0, [1.0, np.nan], [0.0, 0.0]), r"x must be finite"),
        (lambda c: c.step(0.0, [1.0, 2.0], [np.inf, 0.0]), r"y must be finite"),
        (lambda c: c.step(0.0, [1.0, 2.0], [0.0, 0.0], dqy=[1.0]), r"dqy must have 2 entries"),
        (lambda c: c.step(0.0, [1.0, 2.0], [0.0, 0.0], dqy=[0.0, np.nan]), r"dqy must be"),
        (lambda c: c.step(np.nan, [1.0, 2.0], [0.0, 0.0]), r"t must be a finite number"),
        (lambda c: c.step(0.0, "ab", [0.0, 0.0]), r"x must be 2 numbers"),
    ],
)
def test_bad_input_is_refused_by_name_and_changes_nothing(call, match: str) -> None:  # type: ignore[no-untyped-def]
    ctrl = fracsync.load_controller("example1", warm=0)
    twin = fracsync.load_controller("example1", warm=0)
    x, y = _inputs(2, 120)
    _run(ctrl, x[:60], y[:60])
    _run(twin, x[:60], y[:60])
    arrays, scalars, _ = read_state(ctrl._state)
    before = ({k: v.copy() for k, v in arrays.items()}, dict(scalars))
    with pytest.raises(ValueError, match=match):
        call(ctrl)
    arrays, scalars, _ = read_state(ctrl._state)
    assert scalars == before[1]
    assert all(np.array_equal(v, before[0][k], equal_nan=True) for k, v in arrays.items())
    assert np.array_equal(_run(ctrl, x[60:], y[60:], 60), _run(twin, x[60:], y[60:], 60))


@pytest.mark.reliability(
    tried="restoring a controller checkpoint of another configuration, a file that is not "
    "a checkpoint, one cut short, a missing file",
    happens="CheckpointError naming the file and the first config key that differs; the "
    "controller is unchanged",
)
def test_restore_refuses_another_configuration_by_its_key(tmp_path: Path) -> None:
    ctrl = fracsync.load_controller("example1", warm=0)
    path = ctrl.checkpoint(tmp_path / "c.npz")
    other = fracsync.load_controller(
        {"experiment": "example1", "controller": {"estimator": {"gamma": 2.0e6}}}, warm=0
    )
    x, y = _inputs(2, 10)
    before = _run(copy.deepcopy(other), x, y)
    with pytest.raises(CheckpointError, match=r"controller\.estimator\.gamma"):
        other.restore(path)
    assert np.array_equal(_run(other, x, y), before)  # unchanged
    with pytest.raises(CheckpointError, match="not a readable fracsync checkpoint"):
        ctrl.restore(_text(tmp_path))
    with pytest.raises(CheckpointError, match="file not found"):
        ctrl.restore(tmp_path / "missing.npz")
    cut = tmp_path / "cut.npz"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])  # a copy cut short
    with pytest.raises(CheckpointError, match=r"cut\.npz: not a readable fracsync checkpoint"):
        ctrl.restore(cut)
    # the keys that shape only a simulation do not make another controller
    longer = {"experiment": "example1", "run": {"t_final": 60.0, "seed": 3, "noise": 0.1}}
    fracsync.load_controller(longer, warm=0).restore(path)
    with pytest.raises(CheckpointError, match=r"run\.u_max"):
        fracsync.load_controller({"experiment": "example1", "run": {"u_max": 9.0}}).restore(path)


def _text(tmp_path: Path) -> Path:
    p = tmp_path / "notes.npz"
    p.write_text("my notes")
    return p


@pytest.mark.reliability(
    tried="a controller checkpoint written over a file of the user's",
    happens="refused (CheckpointError), the file untouched; a checkpoint replaces only a "
    "checkpoint, atomically",
)
def test_checkpoint_never_replaces_a_file_that_is_not_one(tmp_path: Path) -> None:
    ctrl = fracsync.load_controller("example1", warm=0)
    user = _text(tmp_path)
    with pytest.raises(CheckpointError, match="not a fracsync checkpoint"):
        ctrl.checkpoint(user)
    assert user.read_text() == "my notes"
    first = ctrl.checkpoint(tmp_path / "c.npz")
    ctrl.step(0.0, [1.0, -1.0], [0.0, 0.0])
    ctrl.checkpoint(first)  # a checkpoint is replaced by the next one


def test_a_checkpoint_is_npz_and_json_without_pickle(tmp_path: Path) -> None:
    import json
    import zipfile

    # the network's law: the largest state a controller keeps
    cfg = {"experiment": "example1", "controller": {"estimator": {"kind": "network"}}}
    ctrl = fracsync.load_controller(cfg, warm=0)
    ctrl.step(0.0, [1.0, -1.0], [0.0, 0.0])
    path = ctrl.checkpoint(tmp_path / "c.npz")
    with np.load(path, allow_pickle=False) as npz:  # numpy reads it as an archive of arrays
        assert "controller/_law/_theta" in npz.files
    with zipfile.ZipFile(path) as zf:
        meta = json.loads(zf.read("checkpoint.json"))
    assert meta["samples"] == 1 and meta["fracsync"] == fracsync.__version__
    assert meta["config"]["controller"]["estimator"]["gamma"] == 1.0e6


def test_restore_refuses_another_kernel_mode(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from fracsync._jit import jit_available

    if not jit_available():
        pytest.skip("numba is not installed")
    path = fracsync.load_controller("example1", warm=0).checkpoint(tmp_path / "c.npz")
    monkeypatch.setenv("FRACSYNC_JIT", "0")
    with pytest.raises(CheckpointError, match="FRACSYNC_JIT=0"):
        fracsync.load_controller("example1", warm=0).restore(path)


def test_load_controller_reads_a_file_a_name_or_a_mapping(tmp_path: Path) -> None:
    path = tmp_path / "mine.toml"
    path.write_text('experiment = "example1"\n[run]\nu_max = 50.0\n')
    x, y = _inputs(2, 20)
    from_file = _run(fracsync.load_controller(path, warm=0), x, y)
    from_dict = _run(
        fracsync.load_controller({"experiment": "example1", "run": {"u_max": 50.0}}, warm=0), x, y
    )
    assert np.array_equal(from_file, from_dict) and np.abs(from_file).max() <= 50.0
    with pytest.raises(ConfigError, match=r"mine\.toml: key 'run\.u_mx'"):
        path.write_text("[run]\nu_mx = 5.0\n")
        fracsync.load_controller(path)
    with pytest.raises(ConfigError, match="no such file, and not a shipped example"):
        fracsync.load_controller(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="got int"):
        fracsync.load_controller(3)


def _loop(config: dict, *, exact: bool, t_final: float) -> tuple:  # type: ignore[type-arg]
    run = {**config.get("run", {}), "t_final": t_final}
    cfg = resolve_config({**config, "run": run})
    cl = build_closed_loop(cfg)
    ctrl = fracsync.load_controller({**config, "run": run}, warm=0)
    opts = {k: v for k, v in cl.options.items() if k != "info"}
    res = simulate(
        cl.plant, ctrl.loop_controller(exact_dqy=exact), master=cl.master, **opts
    )  # fmt: skip
    return cl, res


@pytest.mark.parametrize(
    "config",
    [
        {"experiment": "example1"},
        # a law that learns from the applied input, under an actuator limit that clips
        {
            "experiment": "example1",
            "run": {"u_max": 300.0},
            "controller": {"estimator": {"kind": "tde"}},
        },
    ],
    ids=["example1", "tde-under-u_max"],
)
def test_through_simulate_with_the_exact_dqy_it_is_the_configured_loop(config) -> None:
    cl, res = _loop(config, exact=True, t_final=0.5)
    ref = cl.run()
    assert np.array_equal(res.u, ref.u) and np.array_equal(res.x, ref.x)
    if "u_max" in config.get("run", {}):
        assert np.max(np.abs(ref.parts["u_unsat"])) > 300.0  # it did clip


def test_seeing_only_t_x_y_example1_stays_within_1_25_of_the_exact_dqy_run() -> None:
    settle = 2.0

    def steady_rms(res) -> float:  # type: ignore[no-untyped-def]
        e1 = (res.x - res.y)[res.t >= settle, 0]
        return float(np.sqrt(np.mean(e1**2)))

    _, exact = _loop({"experiment": "example1"}, exact=True, t_final=4.0)
    _, online = _loop({"experiment": "example1"}, exact=False, t_final=4.0)
    assert steady_rms(online) <= 1.25 * steady_rms(exact)
    # the controller saw its own estimate: close to the exact D^q y_2 (one sample late)
    err = online.parts["dqy_online"][:, 1] - online.parts["dqy_exact"][:, 1]
    scale = np.sqrt(np.mean(online.parts["dqy_exact"][:, 1] ** 2))
    assert np.sqrt(np.mean(err[online.t >= settle] ** 2)) < 0.01 * scale
    # and the first entry of a chain is y_2 itself
    assert np.array_equal(online.parts["dqy_online"][:, 0], online.y[:, 1])


def test_a_tracking_config_with_a_sampled_plant_is_deployed() -> None:
    # Example 3: the EHA (a sampled plant) tracking a reference, one channel controller
    ctrl = fracsync.load_controller("example3", warm=0)
    assert ctrl.dim == 2 and ctrl.n_inputs == 1
    u = ctrl.step(0.0, [0.06, 0.0], [0.0, 0.0])
    assert u.shape == (1,) and np.isfinite(u).all()


@pytest.mark.parametrize("name", ["example1", "example2"])
def test_a_step_allocates_a_bounded_transient_and_memory_does_not_grow(name: str) -> None:
    import tracemalloc

    ctrl = fracsync.load_controller(name, warm=0)
    x, y = _inputs(ctrl.dim, 3500)
    for n in range(500):
        ctrl.step(n * 1e-3, x[n], y[n])
    peaks = np.zeros(3000, dtype=np.int64)  # before tracing: the record is not the step's
    tracemalloc.start()
    try:
        start = tracemalloc.get_traced_memory()[0]
        for n in range(500, 3500):
            tracemalloc.reset_peak()
            before = tracemalloc.get_traced_memory()[0]
            ctrl.step(n * 1e-3, x[n], y[n])
            peaks[n - 500] = tracemalloc.get_traced_memory()[1] - before
        growth = tracemalloc.get_traced_memory()[0] - start
    finally:
        tracemalloc.stop()
    from fracsync._jit import jit_default

    if jit_default():  # the compiled sample: Python objects only (measured 720-904 B)
        # all but a few samples (the interpreter's own rare work, e.g. a collection inside a
        # step, seen once in a full CI run at 2236 B) stay under 1200 B; none reaches 16 kB
        assert np.quantile(peaks, 0.995) < 1200, np.sort(peaks)[-20:]
        assert max(peaks) < 16384
    assert growth < 1024  # nothing kept per sample (3000 samples)


def test_a_checkpoint_after_an_exact_memory_grew_restores(tmp_path: Path) -> None:
    # estimator.memory = "exact": the adaptive law's history outgrows its first 1024 samples
    cfg = {"experiment": "example1", "controller": {"estimator": {"memory": "exact"}}}
    ctrl = fracsync.load_controller(cfg, warm=0)
    x, y = _inputs(2, 1800)
    _run(ctrl, x[:1300], y[:1300])
    ctrl.checkpoint(tmp_path / "c.npz")
    after = _run(ctrl, x[1300:], y[1300:], 1300)
    fresh = fracsync.load_controller(cfg, warm=0)
    fresh.restore(tmp_path / "c.npz")
    assert np.array_equal(after, _run(fresh, x[1300:], y[1300:], 1300))


def test_a_file_written_by_fracsync_setup_is_deployed(tmp_path: Path) -> None:
    from fracsync.experiments.setup import derive_setup, write_setup

    res = derive_setup({"experiment": "example1"}, probe_time=0.2, max_probes=1)
    out = tmp_path / "setup.toml"
    write_setup(res, out)
    ctrl = fracsync.load_controller(out, warm=0)
    width = res.value("controller.compensator.width")  # type: ignore[attr-defined]
    assert ctrl.config is not None
    assert ctrl.config["controller"]["compensator"]["width"] == width
    x, y = _inputs(2, 50)
    assert np.isfinite(_run(ctrl, x, y)).all()
