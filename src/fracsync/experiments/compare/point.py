"""One closed-loop run of a comparison and every metric of it (the registered experiment).

Registered as ``compare_closed_loop`` when :mod:`fracsync.experiments.compare` is imported
(a compare spec with a closed-loop base names it
``fracsync.experiments.compare:compare_closed_loop``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..registry import RunOutput, register_experiment
from .spec import CLOSED_LOOP_EXPERIMENT

__all__ = ["run_compare_point"]


@register_experiment(CLOSED_LOOP_EXPERIMENT, defaults={"window": [0.0, 1.0]})
def run_compare_point(config: dict[str, Any], seed: np.random.SeedSequence) -> RunOutput:
    """One closed-loop run of a comparison and every metric of it.

    Parameters
    ----------
    config
        ``{"config": resolved closed-loop config, "window": [t0, t1],
        "save_trajectories": bool}``.
    seed
        The draw's seed (noise, random delay).

    Returns
    -------
    RunOutput
        ``Result.metrics(settle_time=t0)`` (``mse_ei``, ``rss_ei``, ``max_ei``,
        ``steady_rms_ei``, ... over the whole run or after ``t0``), the window's
        ``win_rms_ei``, ``win_max_ei``, the effort ``peak_ui``, ``rms_ui``, ``tv_ui``,
        ``win_peak_ui``, ``win_rms_ui``, ``win_tv_ui``, the estimator residual
        ``win_rms_residi``, ``win_max_residi`` where the plant exposes its unknown part and the
        controller logs its estimate, and ``sat_share_ui`` (share of applied samples at the
        limit) under a finite ``run.u_max``.
    """
    from ...sim.metrics import (
        effort_metrics,
        estimate_from_parts,
        residual_metrics,
        unknown_along,
        window_error_metrics,
    )
    from ..closedloop import build_closed_loop

    cfg = config["config"]
    t0, t1 = (float(v) for v in config["window"])
    loop = build_closed_loop(cfg, seed)
    res = loop.run()
    metrics = res.metrics(settle_time=t0)
    metrics.update(window_error_metrics(res.t, res.e, window=(t0, t1)))
    metrics.update(effort_metrics(res.t, res.u, window=(t0, t1)))
    fhat = estimate_from_parts(res.parts)
    if fhat is not None:
        truth = unknown_along(loop.plant, res.t, res.x)
        if truth is not None and truth.shape[1] == np.reshape(fhat, (len(res), -1)).shape[1]:
            resid = truth - np.reshape(fhat, (len(res), -1))
            metrics.update(residual_metrics(res.t, resid, window=(t0, t1)))
    if "u_unsat" in res.parts:
        asked = np.reshape(res.parts["u_unsat"], (len(res), -1))[:-1]
        applied = res.u[:-1]
        for i in range(applied.shape[1]):
            metrics[f"sat_share_u{i + 1}"] = float(np.mean(asked[:, i] != applied[:, i]))
    traj: dict[str, Any] = {}
    if config.get("save_trajectories", False):
        traj = {"t": res.t, "e": res.e, "u": res.u}
    return RunOutput(metrics=metrics, trajectories=traj)
