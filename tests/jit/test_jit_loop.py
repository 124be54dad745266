"""The compiled path in the real closed loops: ``u_p`` and the MSEs against the numpy path.

The loop amplifies round-off: the step response divides prediction differences by ``du``
and the increments solve with a small ``R``. The tolerance on ``u_p`` is therefore not a
fixed number but measured: the numpy loop is run a second time with one ulp added to one
rollout prediction per sample (an error of the kind the kernels make, whose own sums and
``exp`` differ from numpy's in the last bits), and the compiled loop must stay within ten
times that spread. The MSEs are checked to 1e-9 relative (Example 1) as the issue asks.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

pytest.importorskip("numba")

from fracsync._jit import jit_available
from fracsync.experiments.closedloop import build_controller, build_system, example_config
from fracsync.sim import simulate

pytestmark = pytest.mark.skipif(not jit_available(), reason="FRACSYNC_NO_JIT is set")


def _loop(name: str, t_final: float, mode: str, monkeypatch: Any) -> Any:
    monkeypatch.setenv("FRACSYNC_JIT", "1" if mode == "jit" else "0")
    cfg = example_config(name)
    cfg["controller"]["predictor"] = "printed"  # the printed NMPC's paths (its own test below)
    master = build_system(cfg["master"], key="master")
    plant = build_system(cfg["plant"], key="plant")
    ctrl = build_controller(cfg["controller"], master, plant)
    channels = getattr(ctrl, "controllers", [ctrl])
    for c in channels:
        assert c.nmpc.use_jit == (mode == "jit") and c.f_network.use_jit == (mode == "jit")
        if mode == "ulp":
            run = c.nmpc._rollout.run

            def nudged(h: Any, held: Any, th: Any, run: Any = run) -> Any:
                Y = run(h, held, th)
                Y[-1, -1] = np.nextafter(Y[-1, -1], np.inf)
                return Y

            c.nmpc._rollout.run = nudged
    return simulate(plant, ctrl, master=master, t_final=t_final, dt=1e-3)


def test_example1_u_p_and_mse(monkeypatch: Any) -> None:
    ref, jit, ulp = (_loop("example1", 1.0, m, monkeypatch) for m in ("numpy", "jit", "ulp"))
    u_ref, u_jit, u_ulp = (np.asarray(r.parts["u_p"]) for r in (ref, jit, ulp))
    spread = float(np.max(np.abs(u_ulp - u_ref)))
    assert 0.0 < spread < 1e-5  # one ulp is visible, and stays small
    assert float(np.max(np.abs(u_jit - u_ref))) <= 10.0 * spread
    assert np.ptp(u_ref) > 10.0  # u_p really moves (both saturation bounds)
    m_ref, m_jit = ref.metrics(settle_time=0.0), jit.metrics(settle_time=0.0)
    for key in ("mse_e1", "mse_e2"):
        assert abs(m_jit[key] - m_ref[key]) <= 1e-9 * abs(m_ref[key]), key


def test_example2_mse(monkeypatch: Any) -> None:
    # Three channels, gamma = 3e7: round-off grows faster; the same one-ulp yardstick.
    ref, jit, ulp = (_loop("example2", 0.5, m, monkeypatch) for m in ("numpy", "jit", "ulp"))
    m_ref, m_jit, m_ulp = (r.metrics(settle_time=0.0) for r in (ref, jit, ulp))
    keys = [k for k in m_ref if k.startswith("mse_")]
    assert len(keys) == 3
    rel_jit = max(abs(m_jit[k] - m_ref[k]) / abs(m_ref[k]) for k in keys)
    rel_ulp = max(abs(m_ulp[k] - m_ref[k]) / abs(m_ref[k]) for k in keys)
    assert 0.0 < rel_ulp and rel_jit <= max(10.0 * rel_ulp, 1e-12)
    assert rel_jit <= 1e-6
