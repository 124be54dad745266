"""Table 2 of the paper (Remark 3): Examples 1 and 2 repeated for many delays.

``fracsync reproduce table2`` repeats Examples 1 and 2 for the delays of the paper's Table 2:
``tau = kappa * dt`` on every delayed term of master and slave, ``kappa`` in
:data:`TABLE2_KAPPAS`, and a random time-varying delay (the row "0 < kappa < 200"):
``tau(t) = kappa(t) dt`` with ``kappa`` drawn uniformly from the integers 1..199 and held for
0.1 s, from the run's seed (:func:`fracsync.experiments.closedloop.random_delay`). It writes
``OUT/table2/table2.csv`` (the paper's metric ``sqrt(sum e_i^2)`` beside the paper's values),
``table2_mse.csv`` and ``metrics.json`` (MSEs, errors after the settling time, how much of
the horizon reads the history, how far the master moves from its kappa = 1 trajectory),
``spreads.csv`` and ``fig_table2.png``. Two sweeps (experiments ``"table2"`` and
``"table2_master"``, the master alone) into ``OUT/table2/sweep*``, resumed there.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..._atomic import write_text_atomic
from ..._errors import ConfigError
from ..._json import dumps
from ...viz import save_figure
from ...viz.studies import plot_table2
from .._files import write_csv as _write_csv
from ..closedloop import build_closed_loop, example_config, run_closed_loop
from ..config import printed_preset
from ..progress import Progress
from ..registry import RunOutput, merge_config, register_experiment
from ..warmup import register_loop_config
from ._sweeps import run_sweeps

__all__ = [
    "PAPER_TABLE2",
    "SPREAD_COLUMNS",
    "TABLE2_COLUMNS",
    "TABLE2_KAPPAS",
    "check",
    "reproduce_table2",
    "run_table2",
    "run_table2_master",
    "specs",
    "spreads",
    "table2_config",
]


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
        raise ConfigError(
            f"expected kappa >= 1, or 0 for the random delay, got {kappa}", key="kappa"
        )
    try:
        cfg = example_config(name)
    except ConfigError as exc:
        raise ConfigError(str(exc), key="example") from None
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
    # Table 2 reproduces the paper's method: its estimator, psi, NMPC and compensator as printed
    return merge_config(merge_config(cfg, printed_preset(name)), over)


# the parent fills the kernel cache with these loops before a pool starts (compile once)
register_loop_config("table2", table2_config)
register_loop_config("table2_master", table2_config)

#: The closed-loop config's keys that a Table 2 parameter sets.
_TABLE2_KEYS = {
    "run.t_final": "t_final",
    "run.settle_time": "settle_time",
    "run.tau_kappa": "tau_kappa",
    "run.tau_hold": "tau_hold",
    "master.params": "kappa",
    "plant.params": "kappa",
}


def check_table2(
    config: Mapping[str, Any], given: Mapping[str, Any], seed: Any, source: str
) -> None:
    """A Table 2 run's loop built without running it; an error names the Table 2 parameter."""
    from ..compare.reader import SpecReader
    from ._sweeps import check_settle_before_end

    try:
        build_closed_loop(table2_config(config), seed, source=source)
        check_settle_before_end(config)
    except ConfigError as exc:
        key = exc.key or ""
        key = next((v for k, v in _TABLE2_KEYS.items() if key.startswith(k)), key)
        raise ConfigError(SpecReader.bare(exc), source=source, key=key or None) from None


@register_experiment("table2", defaults=_TABLE2_DEFAULTS, check=check_table2)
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
    traj: dict[str, Any] = {"t": res.t, "y": res.y, "e": res.e}
    if "tau_kappa_schedule" in res.info:
        traj["kappa_schedule"] = np.asarray(res.info["tau_kappa_schedule"])
    return RunOutput(metrics=metrics, trajectories=traj)


@register_experiment("table2_master", defaults=_TABLE2_DEFAULTS, check=check_table2)
def run_table2_master(config: dict[str, Any], seed: np.random.SeedSequence) -> RunOutput:
    """The master of a Table 2 run alone (no controller): is it bounded, and where does it go?

    Same parameters and seed as :func:`run_table2` (so the same random delay). Metrics:
    ``max_abs_y`` (over the run, or up to the divergence) and ``diverged_at`` (the time the
    state left the solver's bound, ``nan`` if it did not); trajectories ``t`` and ``y``.
    """
    from ..._errors import SimulationDiverged
    from ...fde import FractionalStepper
    from ..closedloop import build_system, random_delay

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


SPREAD_COLUMNS = [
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
    results, n_runs, n_exec = run_sweeps(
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
    _write_csv(target / "spreads.csv", spread, SPREAD_COLUMNS)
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
    save_figure(plot_table2(rows, mtraj, ks, TABLE2_COLUMNS), target / "fig_table2.png")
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


def specs(t_final: float | None = None) -> list[dict[str, Any]]:
    """The two sweep specs of the study (the masters alone, then the closed loops)."""
    horizon = float(_TABLE2_DEFAULTS["t_final"] if t_final is None else t_final)
    settle = min(float(_TABLE2_DEFAULTS["settle_time"]), 0.5 * horizon)
    return [
        _table2_spec(exp, TABLE2_KAPPAS, horizon, settle) for exp in ("table2_master", "table2")
    ]


def check(t_final: float | None = None) -> None:
    """Build every closed loop of the study without running it (a bad config fails now)."""
    horizon = float(_TABLE2_DEFAULTS["t_final"] if t_final is None else t_final)
    for k in TABLE2_KAPPAS:
        for ex in ("example1", "example2"):
            params = {**_TABLE2_DEFAULTS, "kappa": k, "example": ex, "t_final": horizon}
            build_closed_loop(table2_config(params), source=f"table2 (kappa={k}, {ex})")
