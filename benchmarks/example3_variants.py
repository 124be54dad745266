"""The Example 3 variants quoted in docs/example3.md (Results), measured in one run.

Run: ``python benchmarks/example3_variants.py [--workers 2]``.

For both references (multi-sine, staircase): ours (eq. 55, example3.toml), the PID, ours
without ``u_p``, ours with the round-off-decided start of ``u_p`` (``step_tol = 0``), ours
without the projection (``theta_radius`` unset), and ours and the PID without Coulomb
friction (``F_c = F_s = 0``), 10 s; then 20 s of the multi-sine for ours and the PID. The
error RMS is also given per 2-s window (4-s for the 20-s runs). Metrics are those of
``example3/tracking.csv`` (mm, V).
"""

from __future__ import annotations

import argparse
import copy
import json
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from fracsync.experiments.closedloop import example_config, run_closed_loop
from fracsync.experiments.example3 import STAIRCASE, example3_metrics
from fracsync.experiments.registry import merge_config


def _config(
    ref: str,
    kind: str = "channel",
    ctrl: dict[str, Any] | None = None,
    plant: dict[str, Any] | None = None,
    t_final: float = 10.0,
) -> dict[str, Any]:
    c = copy.deepcopy(example_config("example3"))
    if ref == "staircase":
        c["reference"] = copy.deepcopy(STAIRCASE)
    c["controller"]["kind"] = kind
    c["run"]["t_final"] = t_final
    c["controller"] = merge_config(c["controller"], ctrl or {})
    c["plant"]["params"].update(plant or {})
    return c


def _run(item: tuple[str, dict[str, Any]]) -> tuple[str, dict[str, Any]]:
    name, c = item
    res = run_closed_loop(c)
    out: dict[str, Any] = {k: round(v, 4) for k, v in example3_metrics(res, c).items()}
    scale = float(c["plant"]["params"]["scale"])
    e, t = res.e[:, 0] * 1000.0 / scale, res.t
    width = 4.0 if c["run"]["t_final"] > 10.0 else 2.0
    out[f"rms_per_{width:g}s"] = [
        round(float(np.sqrt(np.mean(e[(t >= a) & (t < a + width)] ** 2))), 3)
        for a in np.arange(0.0, c["run"]["t_final"], width)
    ]
    return name, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    no_coulomb = {"F_c": 0.0, "F_s": 0.0}
    jobs: list[tuple[str, dict[str, Any]]] = []
    for ref in ("multisine", "staircase"):
        jobs += [
            (f"{ref}/ours", _config(ref)),
            (f"{ref}/pid", _config(ref, "pid")),
            (f"{ref}/ours_no_up", _config(ref, ctrl={"predictor": {"enabled": False}})),
            (
                f"{ref}/ours_step_tol_0",
                _config(ref, ctrl={"predictor": {"printed": {"step_tol": 0.0}}}),
            ),
            (f"{ref}/ours_no_projection", _config(ref, ctrl={"estimator": {"theta_radius": None}})),
            (f"{ref}/ours_no_coulomb", _config(ref, plant=no_coulomb)),
            (f"{ref}/pid_no_coulomb", _config(ref, "pid", plant=no_coulomb)),
        ]
    jobs += [
        ("multisine_20s/ours", _config("multisine", t_final=20.0)),
        ("multisine_20s/pid", _config("multisine", "pid", t_final=20.0)),
    ]
    with ProcessPoolExecutor(args.workers) as pool:
        for name, out in pool.map(_run, jobs):
            print(name, json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
