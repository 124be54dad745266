"""Example 3 (the hydrostatic actuator, eqs. 54-55, Figs. 13-16) for ``fracsync reproduce``.

Two references (Fig. 15: a multi-sine; Fig. 16: a staircase of varying amplitudes) times two
controllers (ours, eq. 55, and the PID baseline of ``docs/baselines.md``), all from the
shipped ``example3.toml`` through the same config machinery; the PID sees the same units
(its gains are stored converted in ``[baseline.params]``). Writes ``OUT/example3/``:
``tracking.csv`` (mm and V), ``fig13.png`` (the implemented control loop), ``fig14.png`` (the
simulated plant's structure), ``fig15.png``, ``fig16.png``, ``metrics.json`` and
``config.toml``. The paper prints no numbers for Example 3, so nothing is compared with it.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._json import dumps
from ..sim import Result
from ._files import write_text_atomic
from .closedloop import controller_config, example_config

__all__ = [
    "EXAMPLE3_CONTROLLERS",
    "EXAMPLE3_REFERENCES",
    "example3_metrics",
    "plan_example3",
    "write_example3",
]

#: Fig. 16's reference, in the controller's units (5 cm about mid-stroke; see example3.toml):
#: levels 0, 1, 3, 1.5, -0.5, -2.5, -1.5, 0.5 cm, 0.5-s raised-cosine edges every 1.25 s.
STAIRCASE: dict[str, Any] = {
    "kind": "staircase",
    "params": {
        "levels": [0.0, 0.2, 0.6, 0.3, -0.1, -0.5, -0.3, 0.1],
        "times": [0.5, 1.75, 3.0, 4.25, 5.5, 6.75, 8.0],
        "ramp": 0.5,
    },
}

#: ``{name: (figure, description, reference table or None for the config's own)}``.
EXAMPLE3_REFERENCES: dict[str, tuple[str, str, dict[str, Any] | None]] = {
    "multisine": ("fig15", "multi-sine 2.25 cm at 0.2 Hz - 0.75 cm at 0.6 Hz", None),
    "staircase": ("fig16", "steps of 1-2 cm, 0.5 s raised-cosine edges", STAIRCASE),
}

#: ``{name: controller.kind}``: ours (eq. 55) and the PID baseline.
EXAMPLE3_CONTROLLERS: dict[str, str] = {"ours": "channel", "pid": "pid"}


def _base(t_final: float | None) -> dict[str, Any]:
    from ._files import shorten as _shorten

    return _shorten(example_config("example3"), t_final)


def plan_example3(t_final: float | None) -> dict[str, dict[str, Any]]:
    """The four runs ``example3/<reference>/<controller>`` as resolved configs."""
    base = _base(t_final)
    configs: dict[str, dict[str, Any]] = {}
    for ref_name, (_, _, ref) in EXAMPLE3_REFERENCES.items():
        for ctrl_name, kind in EXAMPLE3_CONTROLLERS.items():
            cfg = copy.deepcopy(base)
            if ref is not None:
                cfg["reference"] = copy.deepcopy(ref)  # replace, not merge: other params
            cfg["controller"]["kind"] = kind
            configs[f"example3/{ref_name}/{ctrl_name}"] = cfg
    return configs


def example3_metrics(result: Result, config: Mapping[str, Any]) -> dict[str, float]:
    """Tracking metrics in physical units: mm and the commanded voltage in V.

    ``rms_mm`` over all samples, ``max_after_settle_mm`` and ``late_rms_mm`` after
    ``run.settle_time`` (1 s), ``peak_u_V`` the largest commanded ``|u|`` over the applied
    samples and ``saturated_fraction`` the share of them at or beyond the drive's ``V_max``.
    """
    params = config["plant"].get("params", {})
    scale = np.atleast_1d(np.asarray(params.get("scale", 100.0), dtype=float))[0]
    v_max = float(params.get("V_max", 200.0))
    settle = float(config["run"].get("settle_time", 1.0))
    e_mm = result.e[:, 0] * 1000.0 / scale
    u = result.u[:-1, 0]
    late = result.t >= settle
    if not late.any():
        late = np.ones_like(result.t, dtype=bool)
    return {
        "rms_mm": float(np.sqrt(np.mean(e_mm**2))),
        "max_after_settle_mm": float(np.max(np.abs(e_mm[late]))),
        "late_rms_mm": float(np.sqrt(np.mean(e_mm[late] ** 2))),
        "peak_u_V": float(np.max(np.abs(u))) if u.size else 0.0,
        "saturated_fraction": float(np.mean(np.abs(u) >= v_max * (1 - 1e-12))) if u.size else 0.0,
        "settle_time_s": settle,
    }


#: The columns of ``tracking.csv`` (and of the report's table).
EXAMPLE3_TABLE_COLUMNS = [
    "reference",
    "controller",
    "rms_mm",
    "max_after_settle_mm",
    "late_rms_mm",
    "peak_u_V",
    "saturated_fraction",
]


def write_example3(
    results: Mapping[str, Result], out: Path, t_final: float | None
) -> dict[str, Any]:
    """Write ``out/example3/`` and return the summary for the report."""
    from ..viz import save_figure
    from ..viz.example3 import plot_eha_loop, plot_eha_plant, plot_eha_tracking
    from ._files import write_config
    from ._files import write_csv as _write_csv

    target = out / "example3"
    target.mkdir(parents=True, exist_ok=True)
    configs = plan_example3(t_final)
    base = _base(t_final)
    scale = float(np.atleast_1d(base["plant"]["params"].get("scale", 100.0))[0])
    metrics: dict[str, dict[str, dict[str, float]]] = {}
    rows = []
    for ref_name, (fig, desc, _) in EXAMPLE3_REFERENCES.items():
        metrics[ref_name] = {}
        for ctrl_name in EXAMPLE3_CONTROLLERS:
            key = f"example3/{ref_name}/{ctrl_name}"
            m = example3_metrics(results[key], configs[key])
            metrics[ref_name][ctrl_name] = m
            rows.append({"reference": ref_name, "controller": ctrl_name, **m})
        num = fig[3:]
        save_figure(
            plot_eha_tracking(
                results[f"example3/{ref_name}/ours"],
                results[f"example3/{ref_name}/pid"],
                scale,
                f"Fig. {num}: {desc}, Example 3",
            ),
            target / f"{fig}.png",
        )
    _write_csv(target / "tracking.csv", rows, EXAMPLE3_TABLE_COLUMNS)
    scale = base["plant"]["params"].get("scale")
    save_figure(plot_eha_loop(controller_config(base["controller"]), scale), target / "fig13.png")
    save_figure(plot_eha_plant(), target / "fig14.png")
    write_text_atomic(target / "metrics.json", dumps(metrics, indent=2, sort_keys=True))
    write_config(
        target / "config.toml",
        base,
        "# Resolved configuration of Example 3 (ours, Fig. 15 reference). The PID runs set\n"
        '# controller.kind = "pid"; Fig. 16 replaces [reference] by the staircase of\n'
        "# fracsync.experiments.example3.STAIRCASE. The choices the paper leaves open:\n"
        "# fracsync/experiments/data/example3.toml and docs/example3.md",
    )
    return {
        "target": str(target),
        "rows": rows,
        "metrics": metrics,
        "config": base,
        "staircase": STAIRCASE,
    }
