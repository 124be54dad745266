"""The compiled path in the real closed loops: ``u_p`` and the MSEs against the numpy path.

The two paths agree to round-off, not bit for bit (the kernels' sums and ``exp`` differ from
numpy's in the last bits, by an amount that depends on the CPU's vector units and the library
versions), and the loop amplifies round-off: the step response divides prediction differences
by ``du`` and the increments solve with a small ``R``. So the checks are bounds that hold on any
CPU, stated against the size of the signals: over the first second of Example 1, ``u_p``
differs by at most ``1e-4`` of its bound ``Max_up`` and the MSEs by ``1e-6`` relative (measured
differences: ``u_p`` about 2e-7 absolute, MSEs about 1e-12 relative, on AVX2 and AVX-512
machines alike); Example 2 (three channels, ``gamma = 3e7``) over half a second, MSEs to
``1e-6`` relative. A real defect of a kernel (a wrong sign, a missed term) moves these by
orders of magnitude more. Example 3: its plant's two paths are bitwise (shown under the
plain-Python PID); with our controller its metrics agree to ``1e-4`` relative over 2 s
(measured 6e-9).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

pytest.importorskip("numba")

from _examples import network_example
from fracsync._jit import jit_available
from fracsync.experiments.closedloop import build_controller, build_system, example_config
from fracsync.sim import simulate

pytestmark = pytest.mark.skipif(not jit_available(), reason="FRACSYNC_NO_JIT is set")


def _loop(name: str, t_final: float, mode: str, monkeypatch: Any) -> Any:
    monkeypatch.setenv("FRACSYNC_JIT", "1" if mode == "jit" else "0")
    cfg = network_example(name)  # the network's kernels
    cfg["controller"]["predictor"]["kind"] = (
        "printed"  # the printed NMPC's paths (its own test below)
    )
    master = build_system(cfg["master"], key="master")
    plant = build_system(cfg["plant"], key="plant")
    ctrl = build_controller(cfg["controller"], master, plant)
    for c in getattr(ctrl, "controllers", [ctrl]):
        assert c.nmpc.use_jit == (mode == "jit") and c.f_network.use_jit == (mode == "jit")
    return simulate(plant, ctrl, master=master, t_final=t_final, dt=1e-3)


def _rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


def test_example1_u_p_and_mse(monkeypatch: Any) -> None:
    ref, jit = (_loop("example1", 1.0, m, monkeypatch) for m in ("numpy", "jit"))
    u_ref, u_jit = (np.asarray(r.parts["u_p"]) for r in (ref, jit))
    max_up = float(network_example("example1")["controller"]["predictor"]["max_up"])
    assert np.ptp(u_ref) > 0.1 * max_up  # u_p really moves, so the bound below means something
    assert float(np.max(np.abs(u_jit - u_ref))) <= 1e-4 * max_up
    m_ref, m_jit = ref.metrics(settle_time=0.0), jit.metrics(settle_time=0.0)
    for key in ("mse_e1", "mse_e2"):
        assert _rel(m_jit[key], m_ref[key]) <= 1e-6, key


def test_example2_mse(monkeypatch: Any) -> None:
    ref, jit = (_loop("example2", 0.5, m, monkeypatch) for m in ("numpy", "jit"))
    m_ref, m_jit = (r.metrics(settle_time=0.0) for r in (ref, jit))
    keys = [k for k in m_ref if k.startswith("mse_")]
    assert len(keys) == 3
    assert max(_rel(m_jit[k], m_ref[k]) for k in keys) <= 1e-6


def _example3(kind: str, t_final: float, jit: bool, monkeypatch: Any) -> Any:
    from fracsync.experiments.closedloop import run_closed_loop
    from fracsync.experiments.example3 import example3_metrics

    monkeypatch.setenv("FRACSYNC_JIT", "1" if jit else "0")
    cfg = example_config("example3")
    cfg["run"]["t_final"] = t_final
    cfg["controller"]["kind"] = kind
    res = run_closed_loop(cfg)
    return res, example3_metrics(res, cfg)


def test_example3_plant_paths_are_bitwise_under_the_pid(monkeypatch: Any) -> None:
    # The PID is plain Python: the whole loop differs only in the EHA's RK4, compiled or
    # interpreted, which promise the same numbers.
    (a, _), (b, _) = (_example3("pid", 1.0, j, monkeypatch) for j in (False, True))
    assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u)


def test_example3_metrics_agree_between_the_paths(monkeypatch: Any) -> None:
    # Ours: the controller's kernels agree with its numpy path to round-off, which the
    # adaptive loop (stick-slip, NMPC) amplifies over time: measured 6e-9 relative at 2 s
    # and 1.4e-3 at 10 s (the peak voltage; benchmarks/example3_integrator.py). A fixed
    # tolerance, 1e-4 at 2 s, not a yardstick that depends on the CPU.
    _, ma = _example3("channel", 2.0, False, monkeypatch)
    _, mb = _example3("channel", 2.0, True, monkeypatch)
    for key in ("rms_mm", "late_rms_mm", "max_after_settle_mm", "peak_u_V"):
        assert abs(mb[key] - ma[key]) <= 1e-4 * abs(ma[key]), (key, ma[key], mb[key])
