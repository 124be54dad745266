"""The report's sections of Examples 1 and 2, Table 1 and the baselines."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ._md import choices, md_table

__all__ = ["baselines_section", "example1_section", "example2_section", "table1_section"]


#: The working predictive term's choices (docs/method.md, "The working predictive term").
_WORKING_KEYS = (
    "compensator.kind",
    "compensator.width",
    "predictor.kind",
    *(
        f"predictor.working.{k}"
        for k in (
            "lags_e",
            "lags_u",
            "Np",
            "time_constant",
            "input_gain",
            "Nc",
            "effort",
            "skill_window",
            "p0",
            "forgetting",
        )
    ),
)


def _what_the_mse_measures(m: Mapping[str, Mapping[str, float]]) -> str:
    """What the whole-run MSE is made of (measured on these runs), and where rankings are."""
    text = (
        "The whole-run MSEs are set by the first tenth of a second, the transient of the "
        'linear error dynamics (docs/method.md, "What Table 1\'s MSEs measure"): they do not '
        "rank estimators"
    )
    ideal = m.get("ideal_f")
    if ideal is not None and "mse_e2" in ideal:
        text += (
            f" (the loop with the exact f, `ideal_f`, has MSE(e2) = {ideal['mse_e2']:.4g} and "
            f"max |e1| after the settling time {ideal.get('max_e1', float('nan')):.3g})"
        )
    return (
        text + ". `max_e1` and `steady_rms` measure the loop after it. These rows are single "
        "runs; which variant is better is answered over held-out populations in 'What "
        "reproduces and what does not'."
    )


def _table2_windows(s: Mapping[str, Any]) -> list[str]:
    """Table 2's Example 1 columns against ours over several windows: which one matches?"""
    rows = s.get("table2_windows")
    if not rows:
        return []
    pe1, pe2 = rows[0]["paper_rss_e1"], rows[0]["paper_rss_e2"]
    near1 = min(rows, key=lambda r: abs(r["rss_e1"] / pe1 - 1))
    near2 = min(rows, key=lambda r: abs(r["rss_e2"] / pe2 - 1))
    out = [
        "Table 2's Example 1 columns (kappa = 1, this run) are `sqrt(sum e_i^2)`; the paper "
        f"gives {pe1:g} and {pe2:g}. Ours over every sample and over later windows "
        "(`example1/table2_windows.csv`), to test whether the paper left out the initial "
        "transient or summed on a coarser grid:",
        "",
        md_table(rows, ["samples", "rss_e1", "rss_e2", "paper_rss_e1", "paper_rss_e2"]),
        "",
    ]
    if near1["samples"] == near2["samples"]:
        out.append(
            f"Both columns come closest over {near1['samples']} ({near1['rss_e1']:.4g}, "
            f"{near1['rss_e2']:.4g})."
        )
    else:
        out.append(
            f"No one window reproduces both columns: e1 comes closest over {near1['samples']} "
            f"({near1['rss_e1']:.4g}), e2 over {near2['samples']} ({near2['rss_e2']:.4g}). Over "
            f"every sample ours is {rows[0]['rss_e1']:.4g} and {rows[0]['rss_e2']:.4g}: the "
            "paper's e2 is not this metric of this loop, whatever transient it left out."
        )
    return [*out, ""]


def example1_section(s: Mapping[str, Any]) -> list[str]:
    out = ["## Example 1 (Duffing-Holmes, eqs. 46-51)", ""]
    t_end = s["config"]["run"]["t_final"]
    out += [
        f"Table 1, proposed columns: the MSE over all samples of {t_end:g} s, the initial "
        "error included, a metric dominated by the transient (single runs at the paper's initial "
        "state). `rnt2fnn` and `rnt1fnn` are the paper's method as printed (its u_p and sign "
        "compensator; `rnt1fnn` has u_p = 0 since a symmetric type-1 psi has no step "
        "response); `working` is fracsync's recommended configuration as shipped (the "
        "time-delay estimate of f + d in place of the network, H = diag(1e6, 1), the working "
        "u_p, a smooth compensator by rule); `oracle_up` the recommended loop with u_p from the "
        "exact residual, clipped to the same bound (a reference, not a controller):",
        "",
    ]
    out += [md_table(s["table1"], ["method", "mse_e1", "mse_e2", "paper_mse_e1", "paper_mse_e2"])]
    m = s["metrics"]
    ratio = m["fhat_zero"]["max_e1"] / max(m["working"]["max_e1"], 1e-300)
    out += [
        "",
        "Ablation (`example1/ablation.csv`; `max_e1` is max |e1| after the settling "
        "time, `steady_rms` the RMS after it — the steady-state error of each variant). "
        "`rnt2fnn` and `rnt1fnn` are the paper's method as printed; `working` is fracsync's "
        "recommended configuration as shipped, and every row below it changes one part of "
        "`working` (`network`: the paper's estimator in its place; `singleton` and "
        "`no_recurrence` change that network). Single runs at the paper's initial state: the "
        "population verdicts are in 'Comparisons over held-out populations'.",
        "",
    ]
    out += [
        md_table(
            s["ablation"],
            ["variant", "mse_e1", "mse_e2", "max_e1", "steady_rms_e1", "steady_rms_e2", "peak_u1"],
        )
    ]
    out += [
        "",
        f"max |e1| after the settling time (recommended configuration): "
        f"{m['working']['max_e1']:.4g} with the estimator, {m['fhat_zero']['max_e1']:.4g} with "
        f"f_hat = 0 ({ratio:.1f}x).",
        "",
        _what_the_mse_measures(m),
        "",
        *_table2_windows(s),
        "Fig. 7, square-pulse tracking (set-point sequence, `example1/tracking.csv`):",
        "",
    ]
    out += [
        md_table(
            s["tracking"], ["reference", "mse_e1", "rss_e1", "iae_e1", "steady_rms_e1", "peak_u1"]
        )
    ]
    out += [
        "",
        "Figures: `example1/fig04.png` (synchronization), `fig05.png` (errors), "
        "`fig06.png` (control and its parts), `fig07.png` (square pulse).",
        "",
        "Choices where the paper is silent (`example1/config.toml`):",
        "",
    ]
    out += [
        choices(
            s["config"],
            [
                "feedback.H",
                "estimator.gamma",
                "estimator.network.recurrent_weight",
                "predictor.printed.Q",
                "predictor.printed.R",
                "predictor.printed.Nc",
                "predictor.printed.du_min",
                "predictor.printed.e_scale",
                "predictor.printed.network.sigma",
                "predictor.printed.network.input_sigma",
                "estimator.memory",
                *_WORKING_KEYS,
            ],
        )
    ]
    return out


def table1_section(s: Mapping[str, Any]) -> list[str]:
    out = ["## Table 1 (Example 1, MSE) and Fig. 8", ""]
    out += [md_table(s["rows"], ["method", "mse_e1", "mse_e2", "paper_mse_e1", "paper_mse_e2"])]
    m = s["metrics"]
    out += [
        "",
        "Beyond MSE (`table1/metrics.csv`): max |e1| after the settling time "
        f"{m['sliding_mode']['max_e1']:.3g} (sliding mode) vs {m['rnt2fnn']['max_e1']:.3g} "
        "(proposed); peak |u| "
        f"{m['sliding_mode']['peak_u1']:.4g} vs {m['rnt2fnn']['peak_u1']:.4g}.",
        "Single runs at the paper's initial state; the comparison over a held-out population "
        "at an equal control budget is in 'What reproduces and what does not'.",
        "The sliding-mode baseline is our reconstruction of Lin & Lee (2011) "
        "(`docs/baselines.md`: what is from the source and what was reconstructed, and its "
        "tuned parameters). Fig. 8: `table1/fig08.png`.",
    ]
    return out


def example2_section(s: Mapping[str, Any]) -> list[str]:
    out = ["## Example 2 (eqs. 52-53, per-channel control)", ""]
    out += [
        md_table(
            s["rows"],
            [
                "channel",
                "mse_rnt2fnn",
                "mse_hps",
                "rss_rnt2fnn",
                "rss_working",
                "rss_hps",
                "paper_rss",
                "max_after_settle_rnt2fnn",
                "max_after_settle_working",
                "max_after_settle_hps",
            ],
        )
    ]
    out += [
        "",
        "`rnt2fnn` is the paper's method as printed (its u_p and sign compensator), `working` "
        "fracsync's recommended configuration as shipped (the working u_p, a smooth "
        "compensator by rule). "
        "`rss` is the paper's Table 2 metric sqrt(sum e^2) (the paper's row kappa = 10, "
        "tau = 0.01, is given as `paper_rss`). The HPS baseline (Wang et al. 2014, "
        "reconstructed) cancels the slave's nominal dynamics, which it is given exactly; the "
        "proposed controller learns them. Figures: `example2/fig09.png` .. `fig12.png`.",
        "",
        "Single runs at the paper's initial state, and at different control budgets (ours "
        "is not limited here, the HPS has |u| <= 1000). The comparison over a held-out "
        "population at an equal budget, with each given the same knowledge, is in 'What "
        "reproduces and what does not' and 'Comparisons over held-out populations'.",
        "",
        "Choices where the paper is silent (`example2/config.toml`):",
        "",
    ]
    out += [
        choices(
            s["config"],
            [
                "feedback.K",
                "feedback.H",
                "estimator.gamma",
                "estimator.network.recurrent_weight",
                "estimator.network.centers",
                "estimator.network.sigma",
                "estimator.memory",
                *_WORKING_KEYS,
            ],
        )
    ]
    return out


def baselines_section(summaries: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """The parameters every baseline ran with (its tuned defaults and any config override)."""
    import dataclasses

    from ...control import baselines as bl

    used: list[tuple[str, str, Any, dict[str, Any]]] = []
    if "table1" in summaries:
        used.append(("sliding_mode", "Lin & Lee (2011), Example 1", bl.LinLeeParameters, {}))
    if "example2" in summaries:
        used.append(("hps", "Wang et al. (2014), Example 2", bl.HPSParameters, {}))
    if "example3" in summaries:
        cfg = summaries["example3"].get("config", {})
        over = dict(cfg.get("baseline", {}).get("params", {}))
        used.append(
            ("pid", "PID, Example 3 (gains in the controller's units)", bl.PIDParameters, over)
        )
    if not used:
        return []
    out = [
        "## Baselines and the parameters they ran with",
        "",
        "Tuned as honestly as ours (searches and selection rules: `docs/baselines.md`, "
        "`docs/example3.md`); never weakened to lose.",
        "",
    ]
    for kind, title, cls, over in used:
        par = cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in over.items()})
        vals = ", ".join(f"`{f.name}` = {getattr(par, f.name)!r}" for f in dataclasses.fields(par))
        out.append(f"- **{kind}** ({title}): {vals}")
    return out
