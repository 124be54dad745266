"""Example 1 (the Duffing-Holmes pair, eqs. 46-51, Figs. 4-8) and Table 1, for ``reproduce``.

``example1`` writes ``OUT/example1/``: Table 1's proposed columns beside the paper's
(``table1.csv``), the ablation over the controller's parts (``ablation.csv``), Table 2's
``sqrt(sum e^2)`` recomputed over windows (``table2_windows.csv``), the square-pulse tracking of
Fig. 7 (``tracking.csv``), Figs. 4-7, ``metrics.json`` and ``config.toml``. ``table1`` writes
``OUT/table1/``: Table 1 complete with the reconstructed sliding-mode baseline, and Fig. 8.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._json import dumps
from ..sim import Result
from ._files import shorten as _shorten
from ._files import write_config, write_text_atomic
from ._files import write_csv as _write_csv
from ._parts import metrics_of as _metrics
from ._parts import prepare as _prepare
from .closedloop import example_config
from .config import PRINTED, every_network, network_preset, printed_preset
from .registry import merge_config

__all__ = [
    "EXAMPLE1_SQUARE",
    "EXAMPLE1_VARIANTS",
    "PAPER_TABLE1",
    "PAPER_TABLE2_EXAMPLE1",
    "PRINTED",
    "Variant",
    "plan_example1",
    "plan_table1",
    "table2_windows",
    "write_example1",
    "write_table1",
]

#: Table 1 of the paper: MSE of e1 and e2 in Example 1.
PAPER_TABLE1: dict[str, tuple[float, float]] = {
    "sliding_mode": (2500.0, 1900.0),
    "rnt1fnn": (0.0044, 1.2902),
    "rnt2fnn": (0.0031, 1.2897),
}


@dataclass(frozen=True)
class Variant:
    """A named change of a base config (``overrides`` is a nested dict merged into it)."""

    name: str
    description: str
    overrides: Mapping[str, Any] = field(default_factory=dict)

    def config(self, base: Mapping[str, Any]) -> dict[str, Any]:
        return merge_config(base, self.overrides)


#: The paper's method as printed on Example 1 (its estimator, psi, NMPC and sign compensator).
_PRINTED1 = printed_preset("example1")
#: The paper's estimator (eq. 40) in Example 1's recommended configuration.
_NETWORK1 = network_preset("example1")

EXAMPLE1_VARIANTS: tuple[Variant, ...] = (
    Variant(
        "rnt2fnn",
        "the paper's method as printed: RNT2FNN f_hat + u_c + the printed u_p (eq. 49)",
        _PRINTED1,
    ),
    Variant(
        "rnt1fnn",
        "the same with type-1 networks (RNT1FNN), widths at the interval midpoints",
        merge_config(_PRINTED1, {"controller": every_network(kind="type1")}),
    ),
    Variant(
        "working",
        "fracsync's recommended configuration (the shipped default): the time-delay estimate "
        "of f + d, H = diag(1e6, 1), the working predictive term, a smooth compensator with its "
        "boundary layer by rule",
    ),
    Variant(
        "network",
        "the same with the paper's estimator (eq. 40: the RNT2FNN learning from s alone, "
        "H = diag(1000, 1)) in place of the time-delay estimate",
        _NETWORK1,
    ),
    Variant(
        "oracle_up",
        "u_p = -clip(f + d - f_hat, Max_up) from the plant's exact f and d: the best a "
        "predictive term within the bound can do (a reference)",
        {"controller": {"kind": "oracle_up"}},
    ),
    Variant(
        "singleton",
        "the network estimator with a singleton fuzzifier instead of non-singleton",
        merge_config(_NETWORK1, {"controller": every_network(fuzzifier="singleton")}),
    ),
    Variant(
        "no_recurrence",
        "the network estimator with memberships without recurrence (lambda = 0)",
        merge_config(
            _NETWORK1, {"controller": {"estimator": {"network": {"recurrent_weight": 0.0}}}}
        ),
    ),
    Variant(
        "no_up",
        "without any predictive term (u_p = 0)",
        {"controller": {"predictor": {"enabled": False}}},
    ),
    Variant(
        "no_uc", "without the compensator u_c", {"controller": {"compensator": {"enabled": False}}}
    ),
    Variant(
        "fhat_zero",
        "without the estimator (f_hat = 0)",
        {"controller": {"estimator": {"enabled": False}}},
    ),
    Variant(
        "ideal_f",
        "the plant's exact f in place of f_hat (ideal estimator, a reference)",
        {"controller": {"kind": "ideal_estimator"}},
    ),
    Variant(
        "sign_uc",
        "the sign compensator of eq. (44) instead of the smooth one",
        {"controller": {"compensator": {"kind": "sign"}}},
    ),
)

#: Fig. 7: the slave tracks a square pulse (as a set-point sequence) with the same controller.
EXAMPLE1_SQUARE = Variant(
    "square_pulse",
    "tracking of a square pulse between 0 and 2 with period 4 s (Fig. 7), the printed method",
    {
        **_PRINTED1,
        "reference": {
            "kind": "square",
            "params": {"low": 0.0, "high": 2.0, "period": 4.0, "duty": 0.5, "start": 1.0},
        },
    },
)


def _table1_rows(metrics: Mapping[str, Mapping[str, float]], names: Sequence[str]) -> list[dict]:
    rows = []
    for name in names:
        pe1, pe2 = PAPER_TABLE1.get(name, (None, None))  # fracsync's extra rows: no paper value
        rows.append(
            {
                "method": name,
                "mse_e1": metrics[name]["mse_e1"],
                "mse_e2": metrics[name]["mse_e2"],
                "paper_mse_e1": pe1,
                "paper_mse_e2": pe2,
            }
        )
    return rows


_TABLE1_COLS = ["method", "mse_e1", "mse_e2", "paper_mse_e1", "paper_mse_e2"]
_ABLATION_COLS = [
    "variant",
    "description",
    "mse_e1",
    "mse_e2",
    "max_e1",
    "steady_rms_e1",
    "steady_rms_e2",
    "iae_e1",
    "energy_u1",
    "peak_u1",
]


def plan_example1(t_final: float | None) -> dict[str, dict[str, Any]]:
    base = _shorten(example_config("example1"), t_final)
    configs = {f"example1/{v.name}": v.config(base) for v in EXAMPLE1_VARIANTS}
    configs[f"example1/{EXAMPLE1_SQUARE.name}"] = EXAMPLE1_SQUARE.config(base)
    return configs


def write_example1(
    results: Mapping[str, Result], out: Path, t_final: float | None
) -> dict[str, Any]:
    """Example 1: Table 1 (proposed columns), the ablation, the square pulse, Figs. 4-7."""
    from ..viz import plot_control, plot_errors, plot_synchronization, plot_tracking, save_figure

    target, base, settle = _prepare(out, "example1", "example1", t_final)
    metrics = _metrics(results, "example1/", settle)
    table1 = _table1_rows(metrics, ("rnt2fnn", "rnt1fnn", "working", "oracle_up"))
    _write_csv(target / "table1.csv", table1, _TABLE1_COLS)
    ablation = [
        {"variant": v.name, "description": v.description, **metrics[v.name]}
        for v in EXAMPLE1_VARIANTS
    ]
    _write_csv(target / "ablation.csv", ablation, _ABLATION_COLS)
    windows = table2_windows(results["example1/rnt2fnn"])
    _write_csv(
        target / "table2_windows.csv",
        windows,
        ["samples", "rss_e1", "rss_e2", "paper_rss_e1", "paper_rss_e2"],
    )
    sq = metrics[EXAMPLE1_SQUARE.name]
    tracking = [{"reference": "square_pulse", "description": EXAMPLE1_SQUARE.description, **sq}]
    _write_csv(
        target / "tracking.csv",
        tracking,
        ["reference", "description", "mse_e1", "rss_e1", "iae_e1", "steady_rms_e1", "peak_u1"],
    )
    main = results["example1/rnt2fnn"]
    end = float(main.t[-1])
    save_figure(
        plot_synchronization(main, title="Fig. 4: synchronization, Example 1"), target / "fig04.png"
    )
    save_figure(
        plot_errors(main, title="Fig. 5: errors e = x - y, Example 1", zoom=(settle, end)),
        target / "fig05.png",
    )
    save_figure(
        plot_control(main, parts=["u_fhat", "u_c", "u_p"], title="Fig. 6: control, Example 1"),
        target / "fig06.png",
    )
    save_figure(
        plot_tracking(
            results[f"example1/{EXAMPLE1_SQUARE.name}"],
            title="Fig. 7: square-pulse tracking, Example 1",
        ),
        target / "fig07.png",
    )
    write_text_atomic(target / "metrics.json", dumps(metrics, indent=2, sort_keys=True))
    write_config(
        target / "config.toml",
        base,
        "# Resolved configuration of Example 1 (rnt2fnn); variants change the keys named in\n"
        "# ablation.csv. The choices the paper leaves open:\n"
        "# fracsync/experiments/data/example1.toml",
    )
    return {
        "target": str(target),
        "metrics": metrics,
        "table1": table1,
        "ablation": ablation,
        "tracking": tracking,
        "table2_windows": windows,
        "config": base,
    }


#: Table 2 of the paper at kappa = 1 (Example 1's own delay, the same run as Table 1's).
PAPER_TABLE2_EXAMPLE1 = (1.7049, 7.6933)

#: Start times of the windows over which Table 2's ``sqrt(sum e^2)`` is recomputed.
_WINDOW_STARTS = (0.0, 0.01, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0)


def table2_windows(result: Result) -> list[dict[str, Any]]:
    """Table 2's ``sqrt(sum e_i^2)`` of Example 1 over ``t >= t0`` and on every 10th sample.

    The hypothesis to test: that the paper left out the initial transient, or summed over
    10^3 samples (the ``dt = 0.01`` grid) rather than 10^4.
    """
    e, t = result.e, result.t
    rows = []
    for t0 in _WINDOW_STARTS:
        m = t >= t0
        rows.append(
            {
                "samples": f"t >= {t0:g} s",
                "rss_e1": float(np.sqrt(np.sum(e[m, 0] ** 2))),
                "rss_e2": float(np.sqrt(np.sum(e[m, 1] ** 2))),
            }
        )
    for t0 in (0.0, 0.1):
        m = t[::10] >= t0
        rows.append(
            {
                "samples": f"every 10th sample, t >= {t0:g} s",
                "rss_e1": float(np.sqrt(np.sum(e[::10, 0][m] ** 2))),
                "rss_e2": float(np.sqrt(np.sum(e[::10, 1][m] ** 2))),
            }
        )
    pe1, pe2 = PAPER_TABLE2_EXAMPLE1
    for row in rows:
        row["paper_rss_e1"], row["paper_rss_e2"] = pe1, pe2
    return rows


def plan_table1(t_final: float | None) -> dict[str, dict[str, Any]]:
    base = _shorten(example_config("example1"), t_final)
    configs = {f"example1/{v.name}": v.config(base) for v in EXAMPLE1_VARIANTS[:2]}
    configs["table1/sliding_mode"] = merge_config(base, {"controller": {"kind": "sliding_mode"}})
    return configs


def write_table1(results: Mapping[str, Result], out: Path, t_final: float | None) -> dict[str, Any]:
    """Table 1 complete (sliding mode, RNT1FNN, RNT2FNN) and Fig. 8."""
    from ..viz import plot_comparison, save_figure

    target, _, settle = _prepare(out, "table1", "example1", t_final)
    metrics = {
        "sliding_mode": results["table1/sliding_mode"].metrics(settle_time=settle),
        "rnt1fnn": results["example1/rnt1fnn"].metrics(settle_time=settle),
        "rnt2fnn": results["example1/rnt2fnn"].metrics(settle_time=settle),
    }
    rows = _table1_rows(metrics, ("sliding_mode", "rnt1fnn", "rnt2fnn"))
    _write_csv(target / "table1.csv", rows, _TABLE1_COLS)
    extra = [{"method": k, **v} for k, v in metrics.items()]
    _write_csv(
        target / "metrics.csv",
        extra,
        [
            "method",
            "mse_e1",
            "mse_e2",
            "rss_e1",
            "rss_e2",
            "max_e1",
            "steady_rms_e1",
            "peak_u1",
            "energy_u1",
        ],
    )
    save_figure(
        plot_comparison(
            {
                "(a) sliding mode (Lin & Lee 2011, reconstructed)": results["table1/sliding_mode"],
                "(b) proposed (RNT2FNN)": results["example1/rnt2fnn"],
            },
            title="Fig. 8: synchronization errors, Example 1",
        ),
        target / "fig08.png",
    )
    return {"target": str(target), "rows": rows, "metrics": metrics}
