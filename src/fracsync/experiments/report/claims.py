"""The report's first lines and its claims section, generated from ``claims/claims.csv``.

Every comparative sentence here is a row of a comparison over a held-out population of seeded
initial states (paired by draw, every loop at the same control budget): the mean paired
relative difference, its 95 % t-interval and the sign counts, and a verdict that names a
winner only where the interval excludes 0. Where the paper's claim does not reproduce, the
first lines say so.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ..claims import find
from ._md import md_table

__all__ = [
    "HEADLINES",
    "RECOMMENDED",
    "WHYS",
    "Headline",
    "Why",
    "claims_section",
    "headline_lines",
]

#: Readable names of the compare specs' variants.
LABELS: dict[str, str] = {
    "t2_noup": "the type-2 loop (RNT2FNN) without u_p",
    "t1_noup": "the type-1 loop (RNT1FNN) without u_p",
    "t2_shipped": "the type-2 loop with the working u_p (as shipped)",
    "t1_shipped": "the type-1 loop as shipped (working u_p)",
    "t2_printed": "the type-2 loop as printed (the paper's u_p and sign compensator)",
    "t2_noup_sign": "the type-2 loop with the sign compensator, without u_p",
    "t1_printed": "the type-1 loop as printed",
    "t2_singleton_noup": "the type-2 loop with a singleton fuzzifier, without u_p",
    "ours": "ours (the recommended configuration as shipped: the time-delay estimate)",
    "ours_off": "ours with the estimator off (f_hat = 0)",
    "ours_noise": "ours (as shipped), noise 0.01",
    "smc_tuned_noise": "the sliding mode (tuned), noise 0.01",
    "net": "the paper's estimator (eq. 40, the RNT2FNN learning from s) in ours' loop",
    "net_tuned": "the paper's estimator (eq. 40), gains tuned on the tuning population",
    "net_ideal": "the paper's loop with the exact f (ideal estimator)",
    "smc_tuned": "the sliding mode of Lin & Lee (reconstructed, tuned)",
    "smc_default": "the sliding mode (default gains)",
    "ideal": "ours with the exact f (ideal estimator)",
    "sign": "the sign compensator (eq. 44)",
    "tanh": "a tanh compensator (boundary layer by rule)",
    "ours_shipped": "ours (as shipped: the time-delay estimate)",
    "ours_printed": "the paper's method as printed (network, printed u_p, sign compensator)",
    "ours_noup": "ours without u_p",
    "hps_tuned": "the HPS of Wang et al. (exact equations, tuned)",
    "hps_shipped": "the HPS (as shipped)",
    "ideal_tuned": "ours with the exact F (tuned)",
}


def _label(name: str) -> str:
    return LABELS.get(name, f"`{name}`")


@dataclass(frozen=True)
class Headline:
    """A claim of the paper and the comparison that tests it.

    ``paper_side`` is the variant (``a`` or ``b`` of the comparison) the paper says is better;
    ``ours`` marks a claim of fracsync's own (a correction of the paper), stated as holding or
    not rather than as reproduced.
    """

    claim: str
    spec: str
    a: str
    b: str
    paper_side: str
    metrics: tuple[str, ...] = ("win_rms_e1", "win_rms_e2")
    ours: bool = False


#: The paper's claims tested on the held-out populations, in the order the report states them.
HEADLINES: tuple[Headline, ...] = (
    Headline(
        "The RNT2FNN is more effective than the RNT1FNN (Section 6, Table 1).",
        "ex1_types",
        "t2_noup",
        "t1_noup",
        "t2_noup",
    ),
    Headline(
        "The non-singleton fuzzifier works better than the singleton one when the inputs are "
        "corrupted by noise (Section 3).",
        "ex1_noise",
        "t2_noup",
        "t2_singleton_noup",
        "t2_noup",
    ),
    Headline(
        "The proposed method gives better results than the sliding mode of Lin & Lee "
        "(Table 1, Fig. 8).",
        "ex1_baselines",
        "net_tuned",
        "smc_tuned",
        "net_tuned",
    ),
    Headline(
        "The predictive term u_p, the paper's contribution, improves the synchronization "
        "(Section 4).",
        "ex1_types",
        "t2_noup_sign",
        "t2_printed",
        "t2_printed",
    ),
    Headline(
        "fracsync's working predictive term (its default; not the paper's structure: a "
        "first-order model of the error increments under the whole input) improves the "
        "steady synchronization over no u_p.",
        "ex1_types",
        "t2_noup",
        "t2_shipped",
        "t2_shipped",
        ours=True,
    ),
    Headline(
        "The proposed controller synchronizes Example 2 well beside the hybrid projective "
        "synchronization of Wang et al. (Figs. 11-12).",
        "ex2_baselines",
        "net_tuned",
        "hps_tuned",
        "net_tuned",
        ("win_rms_e1", "win_rms_e2", "win_rms_e3"),
    ),
)

#: fracsync's recommended configuration against what a user would pick instead: the report's
#: first lines (the shipped examples 1 and 2 estimate f + d by time delay, not by eq. 40).
RECOMMENDED: tuple[Headline, ...] = (
    Headline(
        "Example 1: the recommended configuration (the time-delay estimate of f + d from the "
        "measured states and the applied input, H = diag(1e6, 1)) has a lower steady error "
        "than the tuned sliding mode of Lin & Lee at |u| <= 1000.",
        "ex1_baselines",
        "smc_tuned",
        "ours",
        "ours",
        ours=True,
    ),
    Headline(
        "Example 1: the time-delay estimate has a lower steady error than the paper's "
        "estimator (eq. 40) in the same loop.",
        "ex1_baselines",
        "net",
        "ours",
        "ours",
        ours=True,
    ),
    Headline(
        "Example 1: the estimator lowers the steady error (on against off).",
        "ex1_baselines",
        "ours_off",
        "ours",
        "ours",
        ours=True,
    ),
    Headline(
        "Example 1 under measurement noise (sigma = 0.01 on both slave states): the "
        "recommended configuration has a lower steady error than the tuned sliding mode.",
        "ex1_baselines",
        "smc_tuned_noise",
        "ours_noise",
        "ours_noise",
        ours=True,
    ),
    Headline(
        "Example 2: the recommended configuration (the time-delay estimate per channel, "
        "Example 1's settings) has a lower steady error than the HPS of Wang et al. given the "
        "slave's exact equations.",
        "ex2_baselines",
        "hps_tuned",
        "ours_shipped",
        "ours_shipped",
        ("win_rms_e1", "win_rms_e2", "win_rms_e3"),
        ours=True,
    ),
)


def _p(x: float) -> str:
    """A percentage to 0.1, or to two significant digits below 0.05 (not "-0.0")."""
    return f"{x:+.2g}" if 0.0 < abs(x) < 0.05 else f"{x:+.1f}"


def _pct(row: Mapping[str, Any]) -> str:
    d, lo, hi = (100 * float(row[k]) for k in ("mean_rel_diff", "ci_low", "ci_high"))
    return f"{_p(d)} % [{_p(lo)}, {_p(hi)}] %"


def _metric_name(metric: str) -> str:
    for prefix, words in (
        ("win_rms_e", "steady RMS of e"),
        ("win_max_e", "steady max |e"),
        ("win_rms_resid", "steady RMS of the estimator residual, channel "),
        ("peak_u", "peak |u"),
        ("rms_u", "RMS of u"),
        ("win_tv_u", "steady total variation of u"),
    ):
        if metric.startswith(prefix):
            i = metric[len(prefix) :]
            return f"{words}{i}{'|' if '|' in words else ''}"
    return f"`{metric}`"


def _status(rows: Sequence[Mapping[str, Any]], side: str, ours: bool = False) -> str:
    """``reproduced`` (every metric for the paper's side), ``not reproduced`` (any metric for
    the other side), else ``not shown``; for fracsync's own claims ``holds`` / ``does not
    hold``."""
    winners = [r.get("winner", "") for r in rows]
    if any(w and w != side for w in winners):
        return "Does not hold" if ours else "Not reproduced"
    if winners and all(w == side for w in winners):
        return "Holds" if ours else "Reproduced"
    return "Not shown"


def _headline_rows(rows: Sequence[Mapping[str, Any]], headlines: Sequence[Headline]) -> list[str]:
    """One line per headline whose comparison is in ``rows``: its status and its intervals."""
    out = []
    for h in headlines:
        found = [r for m in h.metrics if (r := find(rows, h.spec, h.a, h.b, m)) is not None]
        if not found:
            continue
        status = _status(found, h.paper_side, h.ours)
        first = found[0]
        parts = []
        for r in found:
            what = f"lower for {_label(r['winner'])}" if r.get("winner") else "no difference shown"
            parts.append(
                f"{_metric_name(r['metric'])} {what} ({_label(h.b)} against {_label(h.a)}: "
                f"{_pct(r)}{_ratio(r)}; lower in {r['wins_b']} of {r['n']} draws)"
            )
        out.append(
            f"- **{status}.** {h.claim} Over {first['n']} held-out draws "
            f"({first['population']}; window {first['window']} s): " + "; ".join(parts) + "."
        )
    return out


def _ratio(row: Mapping[str, Any]) -> str:
    """``, geometric-mean ratio X`` (B over A, per draw), or nothing where there is none."""
    try:
        x = float(row.get("ratio", ""))
    except (TypeError, ValueError):
        return ""
    return f", geometric-mean ratio {x:.3g}" if x == x and x > 0 else ""


def headline_lines(summary: Mapping[str, Any]) -> list[str]:
    """The report's first lines: each of the paper's claims, reproduced or not, measured."""
    rows = summary["rows"]
    out = ["## What reproduces and what does not", ""]
    if summary.get("t_final") is not None:
        out += [
            f"(Shortened to {summary['t_final']:g} s and a few draws: a smoke run of the "
            "machinery; the verdicts below say nothing about the method.)",
            "",
        ]
    recommended = _headline_rows(rows, RECOMMENDED)
    if recommended:
        out += [
            "What fracsync's recommended configuration (the shipped examples 1 and 2) changes "
            "against what a user would pick instead, measured like for like:",
            "",
            *recommended,
            "",
            "The paper's claims:",
            "",
        ]
    out += _headline_rows(rows, HEADLINES)
    out += _why_lines(rows)
    out += _bound_line(rows)
    out += [
        "",
        "Relative differences are `(m_B - m_A) / m_A` per draw, paired (the same initial states, "
        "noise and delay for both), with their 95 % t-interval; a winner is named only where "
        "the interval excludes 0. Every comparison of the report is in `claims/claims.csv` "
        "and below (section 'Comparisons over held-out populations').",
        "",
    ]
    return out


@dataclass(frozen=True)
class Why:
    """Where a baseline wins: the comparison that says why, and the sentence it supports.

    ``text`` is formatted with ``{d}`` (the comparison's interval) and ``{verdict}``;
    ``closed`` is appended when the baseline (``b``) is not shown to be better, ``open``
    when it is.
    """

    spec: str
    a: str
    b: str
    metric: str
    text: str
    closed: str = ""
    open: str = ""


#: The measured reasons behind the headlines a baseline wins.
WHYS: tuple[Why, ...] = (
    Why(
        "ex1_baselines",
        "net_ideal",
        "smc_tuned",
        "win_rms_e1",
        "Why the sliding mode wins against the paper's method in Example 1: given the exact f, "
        "the paper's loop against the sliding mode (which learns f) is {d} on the steady RMS "
        "of e1 ({verdict}).",
        " So the gap above is the network's estimate of f, not the law, the compensator or u_p.",
        " The exact f closes only part of the gap above.",
    ),
    Why(
        "ex2_baselines",
        "ideal_tuned",
        "hps_tuned",
        "win_rms_e1",
        "In Example 2 with the exact F for both, the HPS against ours is {d} on the steady RMS "
        "of e1 ({verdict}).",
    ),
)


#: The comparison whose residual metric says whether eq. (44)'s printed bound holds.
BOUND_ROW = ("ex1_baselines", "net", "ours", "win_rms_resid1")


def _bound_line(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Whether the printed ``Max_eps = 1`` bounds Example 1's residual, for either estimator."""
    r = find(rows, *BOUND_ROW)
    if r is None or "mean_a" not in r or "mean_b" not in r:
        return []
    net, tde = float(r["mean_a"]), float(r["mean_b"])
    verdict = "does not hold" if net > 1.0 else "holds in RMS"
    tail = "within it in RMS" if tde <= 1.0 else "above it too"
    return [
        f"- The printed Max_eps = 1 (eq. 44: u_c = -(Max_up + Max_eps) sign(s) assumes "
        f"|f + d - f_hat| <= Max_eps) {verdict} for Example 1 with the paper's estimator: its "
        f"residual keeps a steady RMS of {net:.3g} over the draws (mean of the per-draw RMS). "
        f"With the time-delay estimate it is {tde:.3g}, {tail} ({_pct(r)} against the "
        f"network)."
    ]


def _why_lines(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    out = []
    for w in WHYS:
        r = find(rows, w.spec, w.a, w.b, w.metric)
        if r is None:
            continue
        verdict = f"lower for {_label(r['winner'])}" if r.get("winner") else "no difference shown"
        tail = w.open if r.get("winner") == w.b else w.closed
        out.append("- " + w.text.format(d=_pct(r), verdict=verdict) + tail)
    return out


#: Metrics the claims section tabulates for every comparison.
_SECTION_METRICS = ("win_rms_e", "win_max_e1", "peak_u", "win_tv_u")


def claims_section(summary: Mapping[str, Any]) -> list[str]:
    """Every comparison, per spec: steady errors and effort, with intervals and verdicts."""
    out = ["## Comparisons over held-out populations", ""]
    out += [
        "Runs of the shipped compare specs (`fracsync/experiments/data/compare/`; gains chosen "
        "on separate tuning populations, see each spec's header), `claims/<spec>/` for every "
        "run and figure. B against A: mean paired relative difference with its 95 % interval, "
        "draws where B is lower (`wins_b`) and higher (`wins_a`).",
        "",
    ]
    for spec, rows in summary["by_spec"].items():
        rows = [r for r in rows if r.get("stratum", "all") == "all"]
        keep = [r for r in rows if str(r["metric"]).startswith(_SECTION_METRICS)]
        if not keep:
            continue
        out += [f"### `{spec}`", "", f"Population: {keep[0]['population']}.", ""]
        table = [
            {
                "claim": r["claim"],
                "metric": r["metric"],
                "B vs A": _pct(r),
                "wins_b": r["wins_b"],
                "wins_a": r["wins_a"],
                "ratio": r["ratio"],
                "verdict": r["winner"] or "no difference shown",
            }
            for r in keep
        ]
        cols = ["claim", "metric", "B vs A", "wins_b", "wins_a", "ratio", "verdict"]
        out += [md_table(table, cols)]
        knows = {(r["a"], r.get("knows_a", "")) for r in keep} | {
            (r["b"], r.get("knows_b", "")) for r in keep
        }
        out += ["", "What each knows of the plant:", ""]
        out += [f"- `{name}`: {what}" for name, what in sorted(knows) if what]
        out.append("")
    return out
