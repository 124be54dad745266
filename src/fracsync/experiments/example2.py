"""Example 2 (the nonidentical pair of eqs. 52-53, Figs. 9-12) for ``fracsync reproduce``.

Writes ``OUT/example2/``: per-channel metrics of the proposed controller beside the
reconstructed hybrid projective synchronization and the paper's ``sqrt(sum e^2)``
(``channels.csv``), Figs. 9-12 (Figs. 11 and 12 on one y-scale), ``metrics.json`` and
``config.toml``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .._json import dumps
from ..sim import Result
from ._files import shorten as _shorten
from ._files import write_config, write_text_atomic
from ._files import write_csv as _write_csv
from ._parts import prepare as _prepare
from .closedloop import example_config
from .config import printed_preset
from .registry import merge_config

__all__ = ["PAPER_EXAMPLE2_RSS", "plan_example2", "write_example2"]

#: Table 2 of the paper at kappa = 10 (tau = 0.01, Example 2's own delay): sqrt(sum e_i^2).
PAPER_EXAMPLE2_RSS = (3.8893, 3.9253, 17.1248)


def plan_example2(t_final: float | None) -> dict[str, dict[str, Any]]:
    base = _shorten(example_config("example2"), t_final)
    return {
        # the paper's method (Figs. 9-12)
        "example2/rnt2fnn": merge_config(base, printed_preset("example2")),
        "example2/working": base,  # as shipped: the recommended configuration
        "example2/hps": merge_config(base, {"controller": {"kind": "hps"}}),
    }


def write_example2(
    results: Mapping[str, Result], out: Path, t_final: float | None
) -> dict[str, Any]:
    """Example 2: per-channel metrics beside the HPS baseline; Figs. 9-12."""
    from ..viz import (
        error_limits,
        plot_control,
        plot_errors,
        plot_synchronization,
        save_figure,
    )

    target, base, settle = _prepare(out, "example2", "example2", t_final)
    ours = results["example2/rnt2fnn"]
    hps = results["example2/hps"]
    mo, mh = ours.metrics(settle_time=settle), hps.metrics(settle_time=settle)
    mw = results["example2/working"].metrics(settle_time=settle)
    rows = []
    for i in (1, 2, 3):
        rows.append(
            {
                "channel": f"e{i}",
                "mse_rnt2fnn": mo[f"mse_e{i}"],
                "mse_working": mw[f"mse_e{i}"],
                "mse_hps": mh[f"mse_e{i}"],
                "rss_rnt2fnn": mo[f"rss_e{i}"],
                "rss_working": mw[f"rss_e{i}"],
                "rss_hps": mh[f"rss_e{i}"],
                "paper_rss": PAPER_EXAMPLE2_RSS[i - 1],
                "max_after_settle_rnt2fnn": mo[f"max_e{i}"],
                "max_after_settle_working": mw[f"max_e{i}"],
                "max_after_settle_hps": mh[f"max_e{i}"],
            }
        )
    _write_csv(target / "channels.csv", rows, list(rows[0]))
    save_figure(
        plot_synchronization(ours, title="Fig. 9: synchronization, Example 2"), target / "fig09.png"
    )
    save_figure(
        plot_control(ours, parts=[], title="Fig. 10: control signals u1..u3, Example 2"),
        target / "fig10.png",
    )
    # Figs. 11 and 12 are read side by side: one y-scale per component for both
    limits = error_limits([hps, ours], settle)
    save_figure(
        plot_errors(
            hps,
            title="Fig. 11: errors, hybrid projective synchronization "
            "(Wang et al. 2014, reconstructed), Example 2 (same scale as Fig. 12)",
            limits=limits,
        ),
        target / "fig11.png",
    )
    save_figure(
        plot_errors(
            ours,
            title="Fig. 12: errors, proposed method, Example 2 (same scale as Fig. 11)",
            limits=limits,
        ),
        target / "fig12.png",
    )
    metrics = {"rnt2fnn": mo, "working": mw, "hps": mh}
    write_text_atomic(target / "metrics.json", dumps(metrics, indent=2, sort_keys=True))
    write_config(
        target / "config.toml",
        base,
        "# Resolved configuration of Example 2 (rnt2fnn). The choices the paper leaves "
        "open:\n# fracsync/experiments/data/example2.toml",
    )
    return {"target": str(target), "rows": rows, "metrics": metrics, "config": base}
