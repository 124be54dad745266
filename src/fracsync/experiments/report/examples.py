"""The report's sections of Examples 1 and 2, Table 1 and the baselines."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ._md import choices, md_table

__all__ = ["baselines_section", "example1_section", "example2_section", "table1_section"]


_T2_T1_KEYS = ("mse_e1", "mse_e2", "max_e1", "steady_rms_e1", "steady_rms_e2")


def _type2_vs_type1(m: Mapping[str, Mapping[str, float]]) -> str:
    """Which network wins on which metric (lower is better), from the measured numbers."""
    t2, t1 = m.get("rnt2fnn"), m.get("rnt1fnn")
    if t2 is None or t1 is None:
        return ""
    keys = [k for k in _T2_T1_KEYS if k in t2 and k in t1]
    won = [f"`{k}` ({t2[k]:.4g} vs {t1[k]:.4g})" for k in keys if t2[k] <= t1[k]]
    lost = [f"`{k}` ({t2[k]:.4g} vs {t1[k]:.4g})" for k in keys if t2[k] > t1[k]]
    text = "RNT2FNN against RNT1FNN (lower is better): the type-2 networks are no worse on " + (
        ", ".join(won) or "none of them"
    )
    if lost:
        text += "; the type-1 networks are better on " + ", ".join(lost)
    ideal = m.get("ideal_f")
    if ideal is not None and "mse_e2" in ideal:
        text += (
            f". With the exact f (`ideal_f`) MSE(e2) is {ideal['mse_e2']:.4g} and max |e1| "
            f"after the settling time {ideal.get('max_e1', float('nan')):.3g}: a lower "
            "whole-run MSE(e2) does not mean a better estimate"
        )
    return (
        text + ". The whole-run MSEs are dominated by the first 0.1 s, the transient of the linear "
        'error dynamics (docs/method.md, "What Table 1\'s MSEs measure"); `max_e1` and '
        "`steady_rms` measure "
        "the estimator after it. With theta(0) = 0 and MFs symmetric about u_p = 0, the "
        "type-1 psi cannot learn u_p's effect (its step response is exactly zero, "
        "docs/method.md, start-up), so its u_p stays 0."
    )


def example1_section(s: Mapping[str, Any]) -> list[str]:
    out = ["## Example 1 (Duffing-Holmes, eqs. 46-51)", ""]
    t_end = s["config"]["run"]["t_final"]
    out += [
        f"Table 1, proposed columns (MSE over all samples of {t_end:g} s, initial error included):",
        "",
    ]
    out += [md_table(s["table1"], ["method", "mse_e1", "mse_e2", "paper_mse_e1", "paper_mse_e2"])]
    m = s["metrics"]
    ratio = m["fhat_zero"]["max_e1"] / max(m["rnt2fnn"]["max_e1"], 1e-300)
    out += [
        "",
        "Ablation (`example1/ablation.csv`; `max_e1` is max |e1| after the settling "
        "time, `steady_rms` the RMS after it — the steady-state error of each variant):",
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
        f"max |e1| after the settling time: {m['rnt2fnn']['max_e1']:.4g} with the "
        f"estimator, {m['fhat_zero']['max_e1']:.4g} with f_hat = 0 ({ratio:.1f}x).",
        "",
        _type2_vs_type1(m),
        "",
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
                "H",
                "gamma",
                "f_recurrent_weight",
                "Q",
                "R",
                "Nc",
                "du_min",
                "psi_e_scale",
                "psi_sigma",
                "psi_input_sigma",
                "memory",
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
        _verdict(
            {k: (m["rnt2fnn"][f"mse_{k}"], m["sliding_mode"][f"mse_{k}"]) for k in ("e1", "e2")},
            "MSE",
            "the sliding-mode baseline",
        ),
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
                "rss_hps",
                "paper_rss",
                "max_after_settle_rnt2fnn",
                "max_after_settle_hps",
            ],
        )
    ]
    out += [
        "",
        "`rss` is the paper's Table 2 metric sqrt(sum e^2) (the paper's row kappa = 10, "
        "tau = 0.01, is given as `paper_rss`). The HPS baseline (Wang et al. 2014, "
        "reconstructed) cancels the slave's nominal dynamics, which it is given exactly; the "
        "proposed controller learns them. Figures: `example2/fig09.png` .. `fig12.png`.",
        "",
        _verdict(
            {r["channel"]: (r["rss_rnt2fnn"], r["rss_hps"]) for r in s["rows"]},
            "sqrt(sum e^2)",
            "HPS",
        )
        + " Where HPS wins it is because it is given the slave's equations exactly and cancels "
        "them, while the proposed controller must learn them online.",
        "",
        "Choices where the paper is silent (`example2/config.toml`):",
        "",
    ]
    out += [
        choices(
            s["config"], ["K", "H", "gamma", "f_recurrent_weight", "f_centers", "f_sigma", "memory"]
        )
    ]
    return out


def _verdict(pairs: Mapping[str, tuple[float, float]], metric: str, other: str) -> str:
    """One sentence per metric: which of ours and ``other`` is smaller (honestly, either way)."""
    parts = []
    for name, (ours, theirs) in pairs.items():
        who = "ours" if ours < theirs else (other if theirs < ours else "neither (a tie)")
        parts.append(f"{name}: {who} ({ours:.4g} vs {theirs:.4g})")
    return f"Smaller {metric}, ours vs {other}: " + "; ".join(parts) + "."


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
