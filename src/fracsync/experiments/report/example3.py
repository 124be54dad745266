"""The report's section of Example 3 (the hydrostatic actuator)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..example3 import EXAMPLE3_TABLE_COLUMNS as _COLS
from ._md import choices, md_table

__all__ = ["example3_section"]


def example3_section(s: Mapping[str, Any]) -> list[str]:
    """The report's section: ours beside the PID, per reference."""
    out = ["## Example 3 (hydrostatic actuator, eqs. 54-55, Figs. 13-16)", ""]
    out += [
        "The paper prints no numbers for Example 3 (only Figs. 15-16), so there is nothing to "
        "compare with; ours (eq. 55) is shown beside the PID baseline of `docs/baselines.md`, "
        "run through the same config on the same references and in the same units. Errors in "
        "mm, `max_after_settle_mm` after 1 s, `peak_u_V` the largest commanded |u|, "
        "`saturated_fraction` the share of samples at the +-200 V limit "
        "(`example3/tracking.csv`):",
        "",
    ]
    out += [md_table(s["rows"], _COLS)]
    out += [
        "",
        "One run per reference (the plant starts at rest; no population is drawn), so these "
        "are measurements of the two loops on these two signals, not a ranking.",
    ]
    scale = s["config"]["plant"]["params"].get("scale")
    out += [
        "",
        f"Units: the controller sees the position in 1/{scale:g} m about mid-stroke; the "
        "paper gives none, and the 1000 of eq. 55 multiplies e, so the unit is the loop gain. "
        "It is chosen by the PID's own rule (gain margin >= 2, phase margin >= 30 deg on the "
        "frictionless linearised loop); centimetres would fail it (docs/example3.md).",
        "Figures: `example3/fig13.png` (the implemented loop; the paper's Fig. 13 is a "
        "photograph), `fig14.png` (the simulated plant's structure; the paper's is a "
        "mechanical drawing), `fig15.png`, `fig16.png`.",
        "",
        "Choices where the paper is silent (`example3/config.toml`):",
        "",
    ]
    out += [
        choices(
            s["config"],
            [
                "feedback.K",
                "feedback.H",
                "estimator.gamma",
                "estimator.theta_radius",
                "estimator.network.recurrent_weight",
                "estimator.network.centers",
                "estimator.network.sigma",
                "compensator.gain",
                "compensator.width",
                "predictor.enabled",
                "predictor.max_up",
                "predictor.printed.e_scale",
                "predictor.kind",
                "predictor.working.time_constant",
                "predictor.working.input_gain",
            ],
        )
    ]
    return out
