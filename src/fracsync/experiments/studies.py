"""Studies run through the sweep engine: the paper's Table 2 (delays) and a noise study.

``fracsync reproduce table2`` repeats Examples 1 and 2 for the delays of the paper's Table 2
(Remark 3): ``tau = kappa * dt`` on every delayed term of master and slave, ``kappa`` in
:data:`TABLE2_KAPPAS`, and a random time-varying delay (the row "0 < kappa < 200"):
``tau(t) = kappa(t) dt`` with ``kappa`` drawn uniformly from the integers 1..199 and held for
0.1 s, from the run's seed (:func:`fracsync.experiments.closedloop.random_delay`). It writes
``OUT/table2/table2.csv`` (the paper's metric ``sqrt(sum e_i^2)`` beside the paper's values),
``table2_mse.csv`` and ``metrics.json`` (MSEs, errors after the settling time, how much of
the horizon reads the history, how far the master moves from its kappa = 1 trajectory),
``spreads.csv`` and ``fig_table2.png``.

``fracsync reproduce noise`` runs Example 1 under white measurement noise on the slave states
(``run.noise``) for the levels of :data:`NOISE_LEVELS`, with many seeds per level, and compares
non-singleton against singleton fuzzification and type-2 against type-1 networks. Every
variant of one seed sees the *same* noise sequence (one sweep run simulates all variants with
the run's seed), so the differences are paired. It writes ``OUT/noise/noise.csv`` (mean and
95 % confidence interval per level and variant), ``noise_paired.csv`` (paired differences per
level) and ``fig_noise.png``.

Both go through :func:`fracsync.experiments.sweep.run_sweep` (experiments ``"table2"``,
``"table2_master"`` -- the master alone -- and ``"noise_example1"``, registered here) into
``OUT/<study>/sweep*``; rerunning the same command resumes there (delete the directory to
recompute after changing the code). See ``docs/studies.md``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ConfigError
from .._json import dumps
from ._files import md_table, write_text_atomic
from ._files import write_csv as _write_csv
from .closedloop import example_config, run_closed_loop
from .progress import Progress
from .registry import RunOutput, merge_config, register_experiment
from .sweep import SweepResult, load_spec, run_sweep

__all__ = [
    "NOISE_LEVELS",
    "NOISE_VARIANTS",
    "PAPER_TABLE2",
    "STUDIES",
    "TABLE2_COLUMNS",
    "TABLE2_KAPPAS",
    "check_study",
    "mean_ci",
    "noise_section",
    "reproduce_noise",
    "reproduce_table2",
    "run_noise",
    "run_study",
    "run_table2",
    "run_table2_master",
    "spreads",
    "table2_config",
    "table2_section",
]

# -- Table 2 ---------------------------------------------------------------------------------

#: The fixed delays of Table 2, ``tau = kappa * dt``; ``0`` marks the random-delay row.
TABLE2_KAPPAS: tuple[int, ...] = (1, 2, 5, 10, 30, 100, 200, 1000, 5000, 20000, 0)

#: The metric columns of Table 2: (example, error component).
TABLE2_COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("ex1_e1", "example1", 1),
    ("ex1_e2", "example1", 2),
    ("ex2_e1", "example2", 1),
    ("ex2_e2", "example2", 2),
    ("ex2_e3", "example2", 3),
)

#: Table 2 of the paper, ``sqrt(sum_{t=1}^{10/t_s} e_i^2(t))``, by kappa ("random": 0 < kappa
#: < 200): ex1_e1, ex1_e2, ex2_e1, ex2_e2, ex2_e3 (copied as printed).
PAPER_TABLE2: dict[str, tuple[float, float, float, float, float]] = {
    "1": (1.7049, 7.6933, 3.8890, 3.9240, 17.1124),
    "2": (1.7030, 7.6757, 3.8902, 3.9252, 17.1195),
    "5": (1.7026, 7.6763, 3.8886, 3.9253, 17.1244),
    "10": (1.7034, 7.6668, 3.8893, 3.9253, 17.1248),
    "30": (1.7074, 7.6834, 3.8883, 3.9241, 17.1248),
    "100": (1.7039, 7.6776, 3.8884, 3.9209, 17.1250),
    "200": (1.7381, 7.7387, 3.8882, 3.9173, 17.1248),
    "1000": (1.6835, 7.7350, 3.8896, 3.9136, 17.1255),
    "5000": (1.7052, 7.6846, 3.9062, 3.1560, 17.1279),
    "20000": (1.7052, 7.6795, 3.8933, 3.3710, 17.1247),
    "random": (1.7047, 7.6695, 3.8916, 3.3710, 17.1247),
}

#: The criterion of the study: every column's spread within max(10 %, the paper's spread).
SPREAD_TOLERANCE = 0.10

_TABLE2_DEFAULTS: dict[str, Any] = {
    "example": "example1",
    "kappa": 1,
    "t_final": 10.0,
    "settle_time": 2.0,
    "tau_kappa": [1, 199],
    "tau_hold": 0.1,
}


def _label(kappa: int) -> str:
    return "random" if kappa == 0 else str(kappa)


def table2_config(params: Mapping[str, Any]) -> dict[str, Any]:
    """The closed-loop config of one Table 2 run (``params`` as the ``"table2"`` experiment's).

    ``kappa >= 1`` sets ``tau = kappa * dt`` on master and plant; ``kappa = 0`` the random
    delay of :func:`fracsync.experiments.closedloop.random_delay` (``tau_kappa``,
    ``tau_hold``). Everything else is the example's own config.
    """
    name = str(params["example"])
    kappa = int(params["kappa"])
    if kappa < 0:
        raise ConfigError(f"expected kappa >= 1, or 0 for the random delay, got {kappa}")
    cfg = example_config(name)
    dt = float(cfg["run"]["dt"])
    run: dict[str, Any] = {
        "t_final": float(params["t_final"]),
        "settle_time": float(params["settle_time"]),
    }
    over: dict[str, Any] = {"run": run}
    if kappa == 0:
        run.update(
            tau_random=True,
            tau_kappa=list(params["tau_kappa"]),
            tau_hold=float(params["tau_hold"]),
        )
    else:
        tau = kappa * dt
        over["master"] = {"params": {"tau": tau}}
        over["plant"] = {"params": {"tau": tau}}
    return merge_config(cfg, over)


@register_experiment("table2", defaults=_TABLE2_DEFAULTS)
def run_table2(config: dict[str, Any], seed: np.random.SeedSequence) -> RunOutput:
    """One cell row of Table 2: ``config["example"]`` with delay ``config["kappa"]``.

    Returns the error metrics (``rss_ei``, ``mse_ei``, ``max_ei``, ``steady_rms_ei``) and, as
    trajectories, ``t``, the master state ``y``, the error ``e`` and (random delay) the
    ``kappa`` schedule.
    """
    cfg = table2_config(config)
    res = run_closed_loop(cfg, seed)
    m = res.metrics(settle_time=float(cfg["run"]["settle_time"]))
    keep = ("rss_e", "mse_e", "max_e", "steady_rms_e")
    metrics = {k: v for k, v in m.items() if k.startswith(keep)}
    traj: dict[str, Any] = {}
    if "tau_kappa_schedule" in res.info:
        traj["kappa_schedule"] = np.asarray(res.info["tau_kappa_schedule"])
    return RunOutput(metrics=metrics, trajectories=traj)


@register_experiment("table2_master", defaults=_TABLE2_DEFAULTS)
def run_table2_master(config: dict[str, Any], seed: np.random.SeedSequence) -> RunOutput:
    """The master of a Table 2 run alone (no controller): is it bounded, and where does it go?

    Same parameters and seed as :func:`run_table2` (so the same random delay). Metrics:
    ``max_abs_y`` (over the run, or up to the divergence) and ``diverged_at`` (the time the
    state left the solver's bound, ``nan`` if it did not); trajectories ``t`` and ``y``.
    """
    from .._errors import SimulationDiverged
    from ..fde import FractionalStepper
    from .closedloop import build_system, random_delay

    cfg = table2_config(config)
    run = cfg["run"]
    section = dict(cfg["master"])
    if run.get("tau_random", False):
        tau, _ = random_delay(run, seed)
        section["params"] = {**dict(section.get("params", {})), "tau": tau}
    master = build_system(section, key="master")
    dt, n = float(run["dt"]), round(float(run["t_final"]) / float(run["dt"]))
    y0 = np.asarray(master.x0, dtype=np.float64)
    stepper = FractionalStepper(
        lambda t, y, yd, u: master.rhs(t, y, yd, None),
        master.order,
        y0,
        dt=dt,
        delays=tuple(master.delays),
        history=getattr(master, "history", None),
        memory=str(run.get("memory", "exact")),
        keep_every=0,
        capacity=n,
    )
    ys = np.full((n + 1, y0.shape[0]), np.nan)
    ys[0] = y0
    diverged_at = math.nan
    try:
        for k in range(1, n + 1):
            stepper.step(None)
            ys[k] = stepper.y
    except (SimulationDiverged, OverflowError, FloatingPointError):
        diverged_at = k * dt
    finite = ys[np.all(np.isfinite(ys), axis=1)]
    metrics = {"max_abs_y": float(np.max(np.abs(finite))), "diverged_at": diverged_at}
    return RunOutput(metrics=metrics, trajectories={"t": np.arange(n + 1) * dt, "y": ys})


def spreads(
    rows: Sequence[Mapping[str, Any]],
    columns: Sequence[str],
    *,
    paper: Mapping[str, Sequence[float]] | None = None,
    tolerance: float = SPREAD_TOLERANCE,
) -> list[dict[str, Any]]:
    """Spread ``(max - min) / min`` of each column over the rows, against the criterion.

    Parameters
    ----------
    rows
        One mapping per kappa with a value for each of ``columns``; a non-finite value (a run
        that diverged) is left out of the spread and named in ``missing``.
    columns
        The metric columns.
    paper
        The paper's table, ``{kappa: values in the order of columns}``; its spread per
        column raises the allowed spread where it is larger than ``tolerance``.
    tolerance
        The allowed spread otherwise (0.10).

    Returns
    -------
    list of dict
        ``column, n, min, max, argmin, argmax, spread, paper_spread, allowed, missing, ok``
        per column (``argmin``/``argmax``/``missing`` are ``kappa`` labels of the rows;
        ``ok`` needs every row finite and the spread within ``allowed``).
    """
    out = []
    for j, col in enumerate(columns):
        labels = [str(r.get("kappa", i)) for i, r in enumerate(rows)]
        allv = np.array([float(r[col]) for r in rows], dtype=float)
        good = np.isfinite(allv)
        vals = allv[good]
        kept = [lab for lab, g in zip(labels, good, strict=True) if g]
        missing = [lab for lab, g in zip(labels, good, strict=True) if not g]
        if vals.size:
            lo, hi = float(np.min(vals)), float(np.max(vals))
            spread = (hi - lo) / lo if lo > 0 else math.inf
            argmin, argmax = kept[int(np.argmin(vals))], kept[int(np.argmax(vals))]
        else:
            lo = hi = spread = math.nan
            argmin = argmax = ""
        p_spread = math.nan
        if paper is not None:
            pv = np.array([v[j] for v in paper.values()], dtype=float)
            p_spread = float((pv.max() - pv.min()) / pv.min())
        allowed = max(tolerance, p_spread) if not math.isnan(p_spread) else tolerance
        out.append(
            {
                "column": col,
                "n": int(vals.size),
                "min": lo,
                "max": hi,
                "argmin": argmin,
                "argmax": argmax,
                "spread": spread,
                "paper_spread": p_spread,
                "allowed": allowed,
                "missing": " ".join(missing),
                "ok": bool(not missing and spread <= allowed),
            }
        )
    return out


_SPREAD_COLS = [
    "column",
    "n",
    "min",
    "max",
    "argmin",
    "argmax",
    "spread",
    "paper_spread",
    "allowed",
    "missing",
    "ok",
]


def reproduce_table2(
    out: str | os.PathLike[str],
    *,
    t_final: float | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
    kappas: Sequence[int] | None = None,
    force: bool = False,
) -> dict[str, Any]:
    """Table 2 of the paper through the sweep engine, into ``out/table2``.

    Two sweeps over the same grid (kappa x example) and seeds: the masters alone
    (``table2/sweep_master``: bounded or not, how far a delay moves them) and the closed
    loops (``table2/sweep``). A closed loop that diverges is reported as such (``nan`` in
    the table, its status beside it), not dropped silently.

    Parameters
    ----------
    out
        The output directory (``table2/`` is made in it).
    t_final
        Shorter horizon than the paper's 10 s (then the numbers are not comparable).
    workers
        Worker processes of the sweeps (default: the usable CPUs; 1 runs in this process).
    progress
        Where to report the runs done (a :class:`~fracsync.experiments.progress.Progress`).
    kappas
        Subset of :data:`TABLE2_KAPPAS` (for tests; 0 is the random-delay row).
    force
        Compute every run again (the finished ones are discarded).

    Returns
    -------
    dict
        ``rows`` (table2.csv), ``mse_rows`` (table2_mse.csv), ``spreads`` (all rows),
        ``spreads_bounded`` (rows whose closed loops finished), ``ok`` (every column
        finite and within its allowed spread), the horizon, the random delay schedules and
        the sweeps' counts.
    """
    target = Path(out) / "table2"
    ks = tuple(TABLE2_KAPPAS if kappas is None else kappas)
    horizon = float(_TABLE2_DEFAULTS["t_final"] if t_final is None else t_final)
    settle = min(float(_TABLE2_DEFAULTS["settle_time"]), 0.5 * horizon)
    specs = [
        (name, _table2_spec(exp, ks, horizon, settle), None)
        for name, exp in (("sweep_master", "table2_master"), ("sweep", "table2"))
    ]
    results, n_runs, n_exec = _run_sweeps(
        "table2", target, specs, workers=workers, progress=progress, force=force
    )
    recs = {(int(r["kappa"]), str(r["example"])): r for r in results["sweep"].rows}
    mrecs = {(int(r["kappa"]), str(r["example"])): r for r in results["sweep_master"].rows}
    traj = _load_trajectories(target / "sweep", results["sweep"].rows)
    mtraj = _load_trajectories(target / "sweep_master", results["sweep_master"].rows)
    rows: list[dict[str, Any]] = []
    mse_rows: list[dict[str, Any]] = []
    for k in ks:
        lab = _label(k)
        row: dict[str, Any] = {"kappa": lab}
        mrow: dict[str, Any] = {"kappa": lab, "tau": k * 1e-3 if k else "random"}
        for col, ex, i in TABLE2_COLUMNS:
            r = recs[(k, ex)]
            ok = r["status"] == "ok"
            row[col] = r[f"rss_e{i}"] if ok else math.nan
            mrow[f"mse_{col}"] = r[f"mse_e{i}"] if ok else math.nan
            mrow[f"max_{col}"] = r[f"max_e{i}"] if ok else math.nan
        for col, pv in zip((c for c, _, _ in TABLE2_COLUMNS), PAPER_TABLE2[lab], strict=True):
            row[f"paper_{col}"] = pv
        for ex, short in (("example1", "ex1"), ("example2", "ex2")):
            r = recs[(k, ex)]
            row[f"status_{short}"] = "ok" if r["status"] == "ok" else _status(r)
            dt = float(example_config(ex)["run"]["dt"])
            # share of the horizon on which the delayed terms read the (constant) history
            mrow[f"history_share_{short}"] = min(1.0, k * dt / horizon) if k else math.nan
            mr = mrecs[(k, ex)]
            mrow[f"master_max_{short}"] = mr["max_abs_y"]
            mrow[f"master_diverged_at_{short}"] = mr["diverged_at"]
            mrow[f"master_dev_{short}"] = _master_deviation(mtraj, ex, k, ks)
        rows.append(row)
        mse_rows.append(mrow)
    cols = [c for c, _, _ in TABLE2_COLUMNS]
    table_cols = ["kappa", *cols, *(f"paper_{c}" for c in cols), "status_ex1", "status_ex2"]
    _write_csv(target / "table2.csv", rows, table_cols)
    mse_cols = [
        "kappa",
        *(f"mse_{c}" for c in cols),
        *(f"max_{c}" for c in cols),
        "history_share_ex1",
        "history_share_ex2",
        "master_max_ex1",
        "master_max_ex2",
        "master_diverged_at_ex1",
        "master_diverged_at_ex2",
        "master_dev_ex1",
        "master_dev_ex2",
    ]
    _write_csv(target / "table2_mse.csv", mse_rows, mse_cols)
    paper = PAPER_TABLE2 if kappas is None else _paper_subset(ks)
    spread = spreads(rows, cols, paper=paper)
    _write_csv(target / "spreads.csv", spread, _SPREAD_COLS)
    schedules = {
        ex: traj[(0, ex)]["kappa_schedule"].tolist()
        for ex in ("example1", "example2")
        if (0, ex) in traj and "kappa_schedule" in traj[(0, ex)]
    }
    summary: dict[str, Any] = {
        "target": str(target),
        "t_final": horizon,
        "paper_horizon": t_final is None,
        "rows": rows,
        "mse_rows": mse_rows,
        "spreads": spread,
        "ok": all(s["ok"] for s in spread),
        "random_kappa_schedules": schedules,
        "tau_hold": _TABLE2_DEFAULTS["tau_hold"],
        "n_runs": n_runs,
        "n_executed": n_exec,
        "sweeps": [str(target / name) for name in results],
    }
    write_text_atomic(target / "metrics.json", dumps(summary, indent=2))
    _plot_table2(rows, mtraj, ks, target / "fig_table2.png")
    return summary


def _status(rec: Mapping[str, Any]) -> str:
    """A short status of a run that did not finish (for the table)."""
    err = str(rec.get("error", ""))
    if rec["status"] == "diverged" and "t = " in err:
        return f"diverged at t = {err.rsplit('t = ', 1)[1].rstrip(')')} s"
    return f"{rec['status']}: {err.split(':', 1)[0]}"


def _paper_subset(ks: Sequence[int]) -> dict[str, tuple[float, ...]]:
    return {_label(k): PAPER_TABLE2[_label(k)] for k in ks}


def _load_trajectories(
    sweep_dir: Path, rows: Sequence[Mapping[str, Any]]
) -> dict[tuple[int, str], dict[str, np.ndarray]]:
    out = {}
    for r in rows:
        path = sweep_dir / "runs" / f"{r['run_id']}.npz"
        if path.exists():
            with np.load(path) as data:
                out[(int(r["kappa"]), str(r["example"]))] = {k: data[k] for k in data.files}
    return out


def _master_deviation(
    traj: Mapping[tuple[int, str], Mapping[str, np.ndarray]], ex: str, k: int, ks: Sequence[int]
) -> float:
    """max_t |y(t) - y_ref(t)| / max_t |y_ref(t)|, y_ref the master at the smallest kappa.

    Over the samples where both are finite (a diverging master counts until it diverges).
    """
    fixed = [kk for kk in ks if kk > 0]
    if not fixed or (k, ex) not in traj or (min(fixed), ex) not in traj:
        return math.nan
    y = traj[(k, ex)]["y"]
    ref = traj[(min(fixed), ex)]["y"]
    both = np.all(np.isfinite(y), axis=1) & np.all(np.isfinite(ref), axis=1)
    scale = max(float(np.max(np.abs(ref[both]))), 1e-300)
    return float(np.max(np.abs(y[both] - ref[both])) / scale)


def _plot_table2(
    rows: Sequence[Mapping[str, Any]],
    mtraj: Mapping[tuple[int, str], Mapping[str, np.ndarray]],
    ks: Sequence[int],
    path: Path,
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..viz import save_figure

    fixed = [(k, r) for k, r in zip(ks, rows, strict=True) if k > 0]
    rand = [r for k, r in zip(ks, rows, strict=True) if k == 0]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    xs = [k for k, _ in fixed]
    # Ours and the paper's differ in scale (the metric's sample count, docs/studies.md): each
    # column is shown relative to its own first row, which is what the spread criterion uses.
    for ax, (col, ex, i) in zip(axes.flat, TABLE2_COLUMNS, strict=False):
        for key, style, name in ((col, "o-", "fracsync"), (f"paper_{col}", "s--", "paper")):
            ref = float(fixed[0][1][key]) if fixed else math.nan
            ys = [100 * (float(r[key]) / ref - 1) for _, r in fixed]
            ax.plot(xs, ys, style, label=f"{name} (kappa = {xs[0]}: {ref:.4g})" if xs else name)
            if rand:
                ax.axhline(
                    100 * (float(rand[0][key]) / ref - 1),
                    ls=":",
                    lw=1,
                    color="C0" if name == "fracsync" else "C1",
                    label=f"{name}, random",
                )
        ax.axhspan(-10, 10, color="0.85", alpha=0.4, lw=0)
        bad = [k for k, r in fixed if not np.isfinite(r[col])]
        for k in bad:
            ax.axvline(k, color="C3", lw=0.8, alpha=0.6)
        if xs:
            ax.set_xscale("log")
        ax.set_xlabel(r"$\kappa$ ($\tau = \kappa\, t_s$)")
        ax.set_ylabel("change from the first row [%]")
        title = f"{ex}: $\\sqrt{{\\sum e_{i}^2}}$"
        ax.set_title(title + (" (red: did not finish)" if bad else ""), fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    ax = axes.flat[5]
    # the master alone: where a long delay changes (or unbounds) its trajectory
    for k in [kk for kk in (1, 10, 200, 1000, 5000, 20000) if kk in ks]:
        if (k, "example2") in mtraj:
            d = mtraj[(k, "example2")]
            ax.semilogy(d["t"], np.abs(d["y"][:, 0]) + 1e-6, lw=0.8, label=rf"$\kappa$ = {k}")
    ax.set_ylim(1e-3, 1e12)
    ax.set_xlabel("t [s]")
    ax.set_title("Example 2 master alone: $|y_1|$", fontsize=10)
    ax.grid(alpha=0.3)
    if ax.lines:
        ax.legend(fontsize=7)
    fig.suptitle("Table 2: delay effect on the synchronization (the paper's metric)")
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


# -- noise -----------------------------------------------------------------------------------

#: Standard deviations of the measurement noise on each slave state.
NOISE_LEVELS: tuple[float, ...] = (0.0, 0.01, 0.03, 0.1, 0.3)

#: The variants compared, as controller overrides of Example 1 (the first is the paper's).
NOISE_VARIANTS: dict[str, dict[str, Any]] = {
    "t2_nonsingleton": {},
    "t2_singleton": {"fuzzifier": "singleton"},
    "t1_nonsingleton": {"network": "type1"},
}

#: Paired comparisons reported: (name, variant, reference); the difference is variant - ref.
NOISE_COMPARISONS: tuple[tuple[str, str, str], ...] = (
    ("singleton - nonsingleton (type-2)", "t2_singleton", "t2_nonsingleton"),
    ("type1 - type2 (non-singleton)", "t1_nonsingleton", "t2_nonsingleton"),
)

#: Metrics kept per variant; the first is the headline one.
NOISE_METRICS: tuple[str, ...] = (
    "steady_rms_e1",
    "steady_rms_e2",
    "mse_e1",
    "mse_e2",
    "max_e1",
    "energy_u1",
)

#: Horizon of the noise study (s), shorter than the paper's 10 s to stay within minutes.
NOISE_T_FINAL = 2.0
NOISE_SEEDS = 20

_NOISE_DEFAULTS: dict[str, Any] = {
    "t_final": NOISE_T_FINAL,
    "settle_time": 1.0,
    "noise": 0.0,
    "variants": list(NOISE_VARIANTS),
}


@register_experiment("noise_example1", defaults=_NOISE_DEFAULTS)
def run_noise(config: dict[str, Any], seed: np.random.SeedSequence) -> RunOutput:
    """Example 1 with measurement noise ``config["noise"]``, every variant on the same noise.

    Returns ``<variant>.<metric>`` for each variant of ``config["variants"]`` (names of
    :data:`NOISE_VARIANTS`) and metric of :data:`NOISE_METRICS`.
    """
    base = example_config("example1")
    run = {
        "t_final": float(config["t_final"]),
        "settle_time": float(config["settle_time"]),
        "noise": float(config["noise"]),
    }
    base = merge_config(base, {"run": run})
    metrics: dict[str, float] = {}
    for name in config["variants"]:
        if name not in NOISE_VARIANTS:
            raise ConfigError(
                f"unknown variant {name!r}; expected one of: {', '.join(NOISE_VARIANTS)}",
                key="variants",
            )
        cfg = merge_config(base, {"controller": NOISE_VARIANTS[name]})
        # The same seed for every variant: the same noise sequence, hence paired results.
        m = run_closed_loop(cfg, seed).metrics(settle_time=run["settle_time"])
        metrics.update({f"{name}.{k}": m[k] for k in NOISE_METRICS})
    return RunOutput(metrics=metrics)


def mean_ci(values: Sequence[float], level: float = 0.95) -> tuple[float, float, float]:
    """Mean and the half-width of its Student-t confidence interval: ``(mean, half, std)``.

    One value gives a half-width of 0 (a deterministic run, e.g. without noise).
    """
    from scipy import stats

    x = np.asarray(values, dtype=float)
    n = x.size
    if n == 0:
        return math.nan, math.nan, math.nan
    mean = float(np.mean(x))
    if n == 1:
        return mean, 0.0, 0.0
    sd = float(np.std(x, ddof=1))
    half = float(stats.t.ppf(0.5 + level / 2, n - 1) * sd / math.sqrt(n))
    return mean, half, sd


def reproduce_noise(
    out: str | os.PathLike[str],
    *,
    t_final: float | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
    levels: Sequence[float] | None = None,
    seeds: int | None = None,
    force: bool = False,
) -> dict[str, Any]:
    """The noise study of Example 1 through the sweep engine, into ``out/noise``.

    Parameters
    ----------
    out
        The output directory (``noise/`` is made in it).
    t_final
        Horizon (default :data:`NOISE_T_FINAL`); the settling time is ``min(1, t_final / 2)``.
    workers
        Worker processes of the sweeps.
    progress
        Where to report the runs done (a :class:`~fracsync.experiments.progress.Progress`).
    levels, seeds
        Noise levels (default :data:`NOISE_LEVELS`) and seeds per noisy level (default
        :data:`NOISE_SEEDS`; a level 0 is deterministic and run once).
    force
        Compute every run again (the finished ones are discarded).

    Returns
    -------
    dict
        ``rows`` (noise.csv), ``paired`` (noise_paired.csv), the horizon, seeds and levels.
    """
    target = Path(out) / "noise"
    lv = tuple(float(v) for v in (NOISE_LEVELS if levels is None else levels))
    n_seeds = NOISE_SEEDS if seeds is None else int(seeds)
    horizon = float(NOISE_T_FINAL if t_final is None else t_final)
    settle = min(float(_NOISE_DEFAULTS["settle_time"]), 0.5 * horizon)
    specs = [
        (f"sweep_{name}", _noise_spec(horizon, settle, values, reps), 1)
        for name, values, reps in _noise_sweeps(lv, n_seeds)
    ]
    # small chunks (1): runs take seconds, and the tail of the sweep is then short
    results, n_runs, n_exec = _run_sweeps(
        "noise", target, specs, workers=workers, progress=progress, force=force
    )
    rows_by_level: dict[float, list[dict[str, Any]]] = {}
    for res in results.values():
        bad = [r for r in res.rows if r["status"] != "ok"]
        if bad:
            raise RuntimeError(
                f"{len(bad)} noise run(s) failed, e.g. noise={bad[0]['noise']}: {bad[0]['error']}"
            )
        for r in res.rows:
            rows_by_level.setdefault(float(r["noise"]), []).append(r)
    table: list[dict[str, Any]] = []
    paired: list[dict[str, Any]] = []
    for level in lv:
        runs = rows_by_level[level]
        for variant in NOISE_VARIANTS:
            row: dict[str, Any] = {"sigma": level, "variant": variant, "n_seeds": len(runs)}
            for m in NOISE_METRICS:
                mean, half, _ = mean_ci([r[f"{variant}.{m}"] for r in runs])
                row[m] = mean
                row[f"{m}_ci95"] = half
            table.append(row)
        for label, var, ref in NOISE_COMPARISONS:
            for m in NOISE_METRICS[:3]:
                a = np.array([r[f"{var}.{m}"] for r in runs])
                b = np.array([r[f"{ref}.{m}"] for r in runs])
                d = a - b
                mean, half, _ = mean_ci(d)
                ref_mean = float(np.mean(b))
                paired.append(
                    {
                        "sigma": level,
                        "comparison": label,
                        "metric": m,
                        "n_seeds": d.size,
                        "mean_diff": mean,
                        "ci95_lo": mean - half,
                        "ci95_hi": mean + half,
                        "rel_diff": mean / ref_mean if ref_mean else math.nan,
                        "n_ref_better": int(np.sum(d > 0)),
                        "n_ties": int(np.sum(d == 0)),
                        "significant": bool(d.size > 1 and (mean - half > 0 or mean + half < 0)),
                    }
                )
    cols = ["sigma", "variant", "n_seeds"]
    for m in NOISE_METRICS:
        cols += [m, f"{m}_ci95"]
    _write_csv(target / "noise.csv", table, cols)
    _write_csv(target / "noise_paired.csv", paired, list(paired[0]) if paired else [])
    summary: dict[str, Any] = {
        "target": str(target),
        "t_final": horizon,
        "settle_time": settle,
        "levels": list(lv),
        "seeds": n_seeds,
        "variants": {k: v for k, v in NOISE_VARIANTS.items()},
        "rows": table,
        "paired": paired,
        "n_runs": n_runs,
        "n_executed": n_exec,
    }
    write_text_atomic(target / "summary.json", dumps(summary, indent=2))
    _plot_noise(table, target / "fig_noise.png", horizon)
    return summary


def _plot_noise(rows: Sequence[Mapping[str, Any]], path: Path, horizon: float) -> None:
    from ..viz import plot_metric_vs, save_figure

    levels = sorted({float(r["sigma"]) for r in rows})
    # log x needs positive levels: sigma = 0 is shown at a tenth of the smallest level
    pos = [v for v in levels if v > 0]
    x0 = 0.1 * min(pos) if pos else 1.0
    xs = [v if v > 0 else x0 for v in levels]
    series, bands = {}, {}
    m = NOISE_METRICS[0]
    for variant in NOISE_VARIANTS:
        by = {float(r["sigma"]): r for r in rows if r["variant"] == variant}
        mean = [by[v][m] for v in levels]
        half = [by[v][f"{m}_ci95"] for v in levels]
        series[variant] = mean
        bands[variant] = (
            [a - b for a, b in zip(mean, half, strict=True)],
            [a + b for a, b in zip(mean, half, strict=True)],
        )
    fig = plot_metric_vs(
        xs,
        series,
        xlabel=r"measurement noise $\sigma$ (leftmost point: $\sigma$ = 0)",
        ylabel=r"RMS of $e_1$ after settling",
        logx=bool(pos),
        bands=bands,
        title=f"Example 1 under measurement noise ({horizon:g} s, mean ± 95% CI over seeds)",
    )
    fig.axes[0].set_yscale("log")
    save_figure(fig, path)
    import matplotlib.pyplot as plt

    plt.close(fig)


# -- files and report ------------------------------------------------------------------------


def _md_table(rows: Sequence[Mapping[str, Any]], cols: Sequence[str]) -> list[str]:
    """:func:`md_table` as report lines."""
    return md_table(rows, cols).split("\n")


def _finding_lines(summary: Mapping[str, Any]) -> list[str]:
    """Sentences on what the table shows, from its numbers (unfinished runs, the masters)."""
    out = []
    for ex, short in (("Example 1", "ex1"), ("Example 2", "ex2")):
        bad = [r for r in summary["rows"] if r[f"status_{short}"] != "ok"]
        if not bad:
            continue
        by = {m["kappa"]: m for m in summary["mse_rows"]}
        parts = []
        for r in bad:
            m = by[r["kappa"]]
            at = m[f"master_diverged_at_{short}"]
            grow = (
                f"the master alone diverges at t = {at:g} s"
                if isinstance(at, float) and math.isfinite(at)
                else f"the master alone reaches max |y| = {m[f'master_max_{short}']:.3g}"
            )
            parts.append(f"kappa = {r['kappa']} ({r[f'status_{short}']}; {grow})")
        out.append(
            f"- {ex}: the closed loop does not finish for " + ", ".join(parts) + ". The "
            "master itself is unbounded there, so there is nothing bounded to synchronize "
            "to; the paper's finite values for these rows cannot come from the printed master "
            "with a constant history (see docs/studies.md)."
        )
    return out


def table2_section(summary: Mapping[str, Any]) -> list[str]:
    """Markdown lines of the Table 2 section of ``report.md``."""
    cols = [c for c, _, _ in TABLE2_COLUMNS]
    out = ["## Table 2 (delay effect, Remark 3)", ""]
    horizon = float(summary["t_final"])
    out += [
        f"`sqrt(sum e_i^2)` over every sample of {horizon:g} s (`table2/table2.csv`); the "
        "paper's values in the `paper_*` columns. Rows: tau = kappa * 0.001 s on every "
        "delayed term of master and slave; `random`: tau(t) = kappa(t) * 0.001 s, kappa "
        f"uniform on the integers 1..199, a new draw every {summary['tau_hold']:g} s, from "
        "the run's seed. `nan`: the run did not finish (its status is given).",
        "",
    ]
    paired_cols = ["kappa"]
    for c in cols:
        paired_cols += [c, f"paper_{c}"]
    out += _md_table(summary["rows"], [*paired_cols, "status_ex1", "status_ex2"])
    out += [
        "",
        "Spread (max - min) / min of each column over the finished rows (random row "
        "included), against max(10 %, the paper's own spread of that column); `ok` needs "
        "every row finished (`table2/spreads.csv`):",
        "",
    ]
    out += _md_table(summary["spreads"], _SPREAD_COLS)
    failing = [s["column"] for s in summary["spreads"] if not s["ok"]]
    out += [""]
    if failing:
        out += [f"Not within the criterion: {', '.join(failing)}.", ""]
    else:
        out += ["Every column is within its allowed spread.", ""]
    out += _finding_lines(summary)
    out += [
        "",
        "The paper's metric is not the MSE of Table 1 over the same samples (its e1 values "
        "match about 10^3 samples, not 10^4); the MSEs, the max |e| after the settling time, "
        "the share of the horizon on which the delayed terms read the constant history and "
        "the master alone (its max |y|, when it diverges, its deviation from the "
        "smallest-delay master, max |y - y_ref| / max |y_ref|) are in `table2/table2_mse.csv`:",
        "",
    ]
    out += _md_table(
        summary["mse_rows"],
        [
            "kappa",
            "mse_ex1_e1",
            "mse_ex1_e2",
            "mse_ex2_e1",
            "mse_ex2_e2",
            "mse_ex2_e3",
            "history_share_ex1",
            "master_dev_ex1",
            "master_dev_ex2",
            "master_max_ex2",
            "master_diverged_at_ex2",
        ],
    )
    out += ["", "Figure: `table2/fig_table2.png`."]
    return out


def noise_section(summary: Mapping[str, Any]) -> list[str]:
    """Markdown lines of the noise-study section of ``report.md``."""
    m = NOISE_METRICS[0]
    out = ["## Beyond the paper: Example 1 under measurement noise", ""]
    out += [
        f"White Gaussian noise of standard deviation sigma on each measured slave state, "
        f"{summary['seeds']} seeds per noisy level (sigma = 0 is deterministic: one run), "
        f"horizon {summary['t_final']:g} s (shorter than the paper's 10 s to keep the study "
        f"within minutes), metrics after t = {summary['settle_time']:g} s. Every variant of "
        "a seed sees the same noise sequence, so differences are paired. Mean ± 95 % CI "
        "(Student t) over seeds (`noise/noise.csv`):",
        "",
    ]
    rows = [
        {
            "sigma": r["sigma"],
            "variant": r["variant"],
            "n": r["n_seeds"],
            f"{m} (mean ± CI)": f"{r[m]:.4g} ± {r[f'{m}_ci95']:.2g}",
            "mse_e1 (mean ± CI)": f"{r['mse_e1']:.4g} ± {r['mse_e1_ci95']:.2g}",
        }
        for r in summary["rows"]
    ]
    out += _md_table(rows, list(rows[0]) if rows else [])
    out += [
        "",
        f"Paired differences of `{m}` (variant - reference; > 0: the reference, i.e. the "
        "paper's non-singleton type-2 choice, is better) (`noise/noise_paired.csv`):",
        "",
    ]
    prow = [
        {
            "sigma": p["sigma"],
            "comparison": p["comparison"],
            "mean diff [95% CI]": f"{p['mean_diff']:.3g} [{p['ci95_lo']:.3g}, {p['ci95_hi']:.3g}]",
            "relative": f"{100 * p['rel_diff']:+.2f} %",
            "ref better": f"{p['n_ref_better']}/{p['n_seeds']}",
            "significant": "yes" if p["significant"] else "no",
        }
        for p in summary["paired"]
        if p["metric"] == m
    ]
    out += _md_table(prow, list(prow[0]) if prow else [])
    out += [""]
    for label, _, _ in NOISE_COMPARISONS:
        ps = [q for q in summary["paired"] if q["metric"] == m and q["comparison"] == label]
        noisy = [q for q in ps if q["n_seeds"] > 1]
        if not noisy:
            continue
        sig = [q for q in noisy if q["significant"]]
        favour = sum(q["mean_diff"] > 0 for q in sig)
        rel = max(abs(q["rel_diff"]) for q in noisy)
        out.append(
            f"- {label}: significant at {len(sig)} of {len(noisy)} noisy levels "
            f"({favour} in favour of the reference), largest relative difference "
            f"{100 * rel:.2g} %."
        )
    out += ["", "Figure: `noise/fig_noise.png`; discussion in docs/studies.md."]
    return out


#: The studies by ``fracsync reproduce`` target name.
STUDIES: dict[str, Callable[..., dict[str, Any]]] = {
    "table2": reproduce_table2,
    "noise": reproduce_noise,
}


def run_study(
    name: str,
    out: str | os.PathLike[str],
    *,
    t_final: float | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
    force: bool = False,
) -> dict[str, Any]:
    """Run the study ``name`` (a key of :data:`STUDIES`) into ``out/<name>``; its summary."""
    summary = STUDIES[name](out, t_final=t_final, workers=workers, progress=progress, force=force)
    if progress is not None:
        reused = not summary.get("n_executed", 0)
        progress.finish(name, str(summary["target"]), "reused" if reused else "")
    return summary


def check_study(name: str, t_final: float | None = None) -> None:
    """Build every closed loop of study ``name`` without running it (a bad config fails now)."""
    from .closedloop import build_closed_loop

    if name not in STUDIES:
        raise ValueError(f"unknown study {name!r}; available: {', '.join(STUDIES)}")
    for spec in _study_specs(name, t_final):
        load_spec(spec)  # the spec itself
    if name == "table2":
        horizon = float(_TABLE2_DEFAULTS["t_final"] if t_final is None else t_final)
        for k in TABLE2_KAPPAS:
            for ex in ("example1", "example2"):
                params = {**_TABLE2_DEFAULTS, "kappa": k, "example": ex, "t_final": horizon}
                build_closed_loop(table2_config(params), source=f"table2 (kappa={k}, {ex})")
    else:
        base = example_config("example1")
        for variant, over in NOISE_VARIANTS.items():
            cfg = merge_config(base, {"controller": over})
            build_closed_loop(cfg, source=f"noise (variant {variant})")


def _study_specs(name: str, t_final: float | None) -> list[dict[str, Any]]:
    if name == "table2":
        horizon = float(_TABLE2_DEFAULTS["t_final"] if t_final is None else t_final)
        settle = min(float(_TABLE2_DEFAULTS["settle_time"]), 0.5 * horizon)
        return [
            _table2_spec(exp, TABLE2_KAPPAS, horizon, settle) for exp in ("table2_master", "table2")
        ]
    horizon = float(NOISE_T_FINAL if t_final is None else t_final)
    settle = min(float(_NOISE_DEFAULTS["settle_time"]), 0.5 * horizon)
    return [
        _noise_spec(horizon, settle, values, reps)
        for _, values, reps in _noise_sweeps(NOISE_LEVELS, NOISE_SEEDS)
    ]


def _table2_spec(
    experiment: str, kappas: Sequence[int], horizon: float, settle: float
) -> dict[str, Any]:
    return {
        "experiment": f"fracsync.experiments.studies:{experiment}",
        "root_seed": 2,
        "save_trajectories": True,
        "base": {"t_final": horizon, "settle_time": settle},
        # kappa outermost: consecutive runs alternate between the (unequally costly) examples
        "grid": {"kappa": list(kappas), "example": ["example1", "example2"]},
    }


def _noise_sweeps(levels: Sequence[float], n_seeds: int) -> list[tuple[str, list[float], int]]:
    """``(name, levels, seeds)`` of the noise sweeps: level 0 once, the noisy ones seeded."""
    sweeps = []
    if any(v == 0 for v in levels):
        sweeps.append(("clean", [0.0], 1))
    noisy = [float(v) for v in levels if v > 0]
    if noisy:
        sweeps.append(("noisy", noisy, n_seeds))
    return sweeps


def _noise_spec(
    horizon: float, settle: float, values: Sequence[float], reps: int
) -> dict[str, Any]:
    return {
        "experiment": "fracsync.experiments.studies:noise_example1",
        "root_seed": 7,
        "base": {"t_final": horizon, "settle_time": settle},
        "grid": {"noise": list(values)},
        "repeat": {"seeds": reps},
    }


#: The stamp of a study's folder: which fracsync and arithmetic path computed its runs.
_STAMP = ".fracsync-stamp.json"


def _run_sweeps(
    study: str,
    target: Path,
    specs: Sequence[tuple[str, Mapping[str, Any], int | None]],
    *,
    workers: int | None,
    progress: Progress | None,
    force: bool,
) -> tuple[dict[str, SweepResult], int, int]:
    """Run a study's sweeps into ``target/<name>``, resuming, with one progress total.

    The finished runs of a folder are kept only if the same fracsync version and arithmetic
    path computed them (a stamp records both) and ``force`` is off; otherwise they are
    discarded first, so a study never mixes releases or paths.
    """
    import shutil

    from .. import __version__
    from .._jit import jit_default

    target.mkdir(parents=True, exist_ok=True)
    stamp = {"fracsync": __version__, "path": "compiled" if jit_default() else "numpy"}
    stamp_file = target / _STAMP
    try:
        old = json.loads(stamp_file.read_text())
    except (OSError, ValueError):
        old = None
    if force or old != stamp:
        for name, _, _ in specs:
            shutil.rmtree(target / name, ignore_errors=True)
        write_text_atomic(stamp_file, json.dumps(stamp, indent=2) + "\n")
    loaded = [(name, load_spec(dict(spec)), chunk) for name, spec, chunk in specs]
    total = sum(len(sp.points()) for _, sp, _ in loaded)
    if progress is not None:
        progress.start(study, total)
    results: dict[str, SweepResult] = {}
    n_runs = n_exec = 0
    for name, spec, chunk in loaded:
        seen = [0]

        def on_run(done: int, _total: int, seen: list[int] = seen) -> None:
            if progress is not None and done > seen[0]:
                progress.advance(study, done - seen[0])
            seen[0] = max(seen[0], done)

        res = run_sweep(
            spec,
            target / name,
            workers=workers,
            progress=False,
            force=True,
            chunk_size=chunk,
            on_run=on_run,
        )
        results[name] = res
        n_runs, n_exec = n_runs + res.n_runs, n_exec + res.n_executed
    return results, n_runs, n_exec
