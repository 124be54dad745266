"""The predictive term over populations: no u_p, the printed u_p, the working u_p, the oracle.

Run: ``python benchmarks/predictive_population.py [--set heldout|tuning] [--only ex1,ex3,tutorial]
[--workers 2] [--json OUT.json]``; ``--effort 1,2,4`` and ``--max-up 10,20,30`` add the
trade-off rows of the working u_p (Example 1); ``--figure PATH`` draws the skill and u_p of the
working predictor against time for the paper's initial condition; ``--residual`` measures the
residual ``f + d - f_hat`` of Example 1 without u_p; ``--extra JSON`` adds named variants.

The commands behind the numbers of docs/method.md ("The working predictive term")::

    python benchmarks/predictive_population.py --only ex1,tutorial --effort 1,4 --max-up 20,30
    python benchmarks/predictive_population.py --only ex3 --variants no_up,printed,working \
        --extra '{"working_gain_lags5": {"predictor": {"working":
        {"input_gain": 0.0112, "lags_e": 5, "lags_u": 5}}}}'
    python benchmarks/predictive_population.py --set tuning --only ex1 \
        --variants no_up,working,oracle --effort 1,4,8 --extra '{"Np33": {"predictor":
        {"working": {"Np": 33}}}, "Np134": {"predictor": {"working": {"Np": 134}}}, "lags_e1":
        {"predictor": {"working": {"lags_e": 1}}}, "lags_u2": {"predictor": {"working":
        {"lags_u": 2}}}, "Nc3": {"predictor": {"working": {"Nc": 3}}}, "window50": {"predictor":
        {"working": {"skill_window": 50}}}, "window400": {"predictor": {"working":
        {"skill_window": 400}}}}'
    python benchmarks/predictive_population.py --set tuning --only ex3,tutorial \
        --variants no_up,printed,working
    python benchmarks/predictive_population.py --residual
    python benchmarks/predictive_population.py --figure docs/figures/predictive_skill.png

(about 6, 12, 9, 11 minutes on two cores.)

Populations (seeded, documented; docs/method.md, "The working predictive term"):

* Example 1: the slave's initial state ``(x1(0), x2(0))`` drawn uniformly from ``[-2, 2]^2``
  (the master starts at ``(0, 0)`` as printed), 10 s, ``dt = 1e-3``. The *tuning* set (12 ICs,
  seed 1201) chose the structure and ``predictor.working.effort``; the *held-out* set (seed
  1202: the paper's ``(1, -1)`` and 15 drawn ICs) gives the reported numbers.
* Example 3: the shipped multi-sine and staircase, with white sensor noise of 1 um (2e-5 in the
  controller's 5-cm units) on position and speed, noise seeds 1-6 (tuning: 101-104). Without
  noise the run is one trajectory whose RMS moves by 2 % for a 1 mV change of the voltage
  (the Coulomb friction's stick-slip), so only a population says anything.
* The tutorial's plant (docs/tutorial.md: delayed Chen slave, Lu master, one controller per
  channel, the tutorial's configuration): the slave's initial state ``(-9, -5, 14) + U(-3,
  3)^3`` (seed 2202; tuning 2201), 3 s, ``memory = "fast"``; the tutorial's own IC first.

Metrics: the RMS of ``e_1`` over ``[2, 10]`` s (Example 1), of the position error over the
whole run in mm (Example 3, the ``rms_mm`` of ``example3/tracking.csv``), of all three errors
over ``[1, 3]`` s (tutorial); the share of samples after the settling time with ``u_p`` at a
bound; the RMS of ``u_p`` and of its sample-to-sample change (chatter); the RMS of ``u``;
``psi``'s one-step skill against persistence after settling, ``1 - mse(psi)/mse(persistence)``
of its own output (``e_n`` for the working ``psi``, ``e_1`` for the printed one). Paired
statistics against no ``u_p`` per IC: mean relative difference of the RMS with its 95 %
t-interval, the number of ICs improved, the worst IC.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from fracsync.control.config import (
    CompensatorConfig,
    EstimatorConfig,
    FeedbackConfig,
    NetworkSpec,
    PredictorConfig,
)
from fracsync.experiments.closedloop import (
    build_controller,
    build_reference,
    build_system,
    example_config,
)
from fracsync.experiments.example3 import STAIRCASE
from fracsync.experiments.registry import merge_config
from fracsync.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
SEEDS = {"tuning": 1201, "heldout": 1202}
N_DRAWN = {"tuning": 12, "heldout": 15}
EX3_SEEDS = {"tuning": (101, 102, 103, 104), "heldout": (1, 2, 3, 4, 5, 6)}
EX3_NOISE = 2e-5  # 1 um in the controller's units of 5 cm
TUT_SEEDS = {"tuning": 2201, "heldout": 2202}
TUT_X0 = (-9.0, -5.0, 14.0)

#: Controller overrides of the variants (Example 1 and 3; the tutorial uses the same names).
VARIANTS: dict[str, dict[str, Any]] = {
    "no_up": {"predictor": {"enabled": False}},
    "printed": {"predictor": {"kind": "printed"}},
    "working": {"predictor": {"kind": "working"}},
    "oracle": {"kind": "oracle_up"},
}


def example1_ics(which: str) -> list[tuple[float, float]]:
    """The initial conditions of Example 1's population ``which`` (module docstring)."""
    rng = np.random.default_rng(SEEDS[which])
    drawn = [
        (round(float(a), 4), round(float(b), 4)) for a, b in rng.uniform(-2, 2, (N_DRAWN[which], 2))
    ]
    return ([(1.0, -1.0)] if which == "heldout" else []) + drawn


def tutorial_ics(which: str) -> list[tuple[float, float, float]]:
    rng = np.random.default_rng(TUT_SEEDS[which])
    drawn = [
        tuple(round(float(v), 4) for v in np.add(TUT_X0, d)) for d in rng.uniform(-3, 3, (12, 3))
    ]
    return ([TUT_X0] if which == "heldout" else []) + drawn  # type: ignore[return-value]


class Recorder:
    """Wraps a controller; records ``psi``'s a-priori prediction of its output at every sample."""

    def __init__(self, ctrl: Any) -> None:
        self.ctrl = ctrl
        self.e_hat: list[list[float]] = []

    def _nmpcs(self) -> list[Any]:
        cs = getattr(self.ctrl, "controllers", [self.ctrl])
        return [getattr(c, "nmpc", None) for c in cs]

    def reset(self) -> None:
        self.ctrl.reset()
        self.e_hat = []

    def __call__(self, t: float, x: Any, y: Any, dqy: Any) -> Any:
        out = self.ctrl(t, x, y, dqy)
        self.e_hat.append(
            [
                math.nan if m is None or m.last is None else float(m.last.e_hat)
                for m in self._nmpcs()
            ]
        )
        return out


def _skill(e_hat: np.ndarray, target: np.ndarray, late: np.ndarray) -> float:
    """``1 - mse(psi) / mse(persistence)`` of the one-step predictions over ``late`` samples."""
    m = late[1:] & np.isfinite(e_hat[1:])
    if not m.any():
        return math.nan
    err = target[1:][m] - e_hat[1:][m]
    per = np.diff(target)[m]
    return 1.0 - float(np.mean(err**2) / np.mean(per**2))


def _summary(
    res: Any, rec: Recorder, settle: float, max_up: float, psi_out: list[int]
) -> dict[str, Any]:
    late = res.t >= settle
    up = np.asarray(res.parts["u_p"]).reshape(res.t.shape[0], -1)
    u = np.asarray(res.u).reshape(res.t.shape[0], -1)
    eh = np.asarray(rec.e_hat, dtype=float).reshape(-1, up.shape[1])
    eh = np.vstack([eh, np.full((res.t.shape[0] - eh.shape[0], eh.shape[1]), np.nan)])
    skills = [_skill(eh[:, i], res.e[:, psi_out[i]], late) for i in range(up.shape[1])]
    return {
        "sat": float(np.mean(np.abs(up[late]) >= max_up * (1 - 1e-12))),
        "up_rms": float(np.sqrt(np.mean(up[late] ** 2))),
        "up_chatter": float(np.sqrt(np.mean(np.diff(up[late], axis=0) ** 2))),
        "u_rms": float(np.sqrt(np.mean(u[:-1][late[:-1]] ** 2))),
        "u_chatter": float(np.sqrt(np.mean(np.diff(u[:-1][late[:-1]], axis=0) ** 2))),
        "skill": float(np.nanmean(skills)) if np.isfinite(skills).any() else math.nan,
    }


def _psi_output(ctrl_cfg: dict[str, Any], n: int) -> int:
    # the working psi predicts e_n (where u acts), the printed one e_1
    return n - 1 if ctrl_cfg["predictor"]["kind"] == "working" else 0


def run_example1(job: tuple[tuple[float, float], str, dict[str, Any]]) -> dict[str, Any]:
    ic, name, ctrl = job
    cfg = copy.deepcopy(example_config("example1"))
    cfg["plant"]["params"]["x0"] = list(ic)
    cfg["controller"] = merge_config(cfg["controller"], ctrl)
    master = build_system(cfg["master"], key="master")
    plant = build_system(cfg["plant"], key="plant")
    rec = Recorder(build_controller(cfg["controller"], master, plant))
    res = simulate(plant, rec, master=master, t_final=10.0, dt=1e-3, memory="fast")
    late = res.t >= 2.0
    out = {"ic": ic, "variant": name, "rms": float(np.sqrt(np.mean(res.e[late, 0] ** 2)))}
    out.update(
        _summary(
            res,
            rec,
            2.0,
            float(cfg["controller"]["predictor"]["max_up"]),
            [_psi_output(cfg["controller"], 2)],
        )
    )
    return out


def run_example3(job: tuple[tuple[str, int], str, dict[str, Any]]) -> dict[str, Any]:
    (ref, seed), name, ctrl = job
    cfg = copy.deepcopy(example_config("example3"))
    if ref == "staircase":
        cfg["reference"] = copy.deepcopy(STAIRCASE)
    cfg["controller"] = merge_config(cfg["controller"], ctrl)
    plant = build_system(cfg["plant"], key="plant")
    rec = Recorder(build_controller(cfg["controller"], None, plant))
    res = simulate(
        plant,
        rec,
        reference=build_reference(cfg["reference"]),
        t_final=10.0,
        dt=1e-3,
        memory="exact",
        noise=EX3_NOISE,
        seed=seed,
    )
    scale = float(cfg["plant"]["params"]["scale"])
    out = {
        "ic": (ref, seed),
        "variant": name,
        "rms": float(np.sqrt(np.mean(res.e[:, 0] ** 2))) * 1e3 / scale,
    }
    out.update(_summary(res, rec, 1.0, float(cfg["controller"]["predictor"]["max_up"]), [0]))
    return out


def tutorial_config(**changes: Any) -> Any:
    """The tutorial's per-channel configuration (docs/tutorial.md, section 2)."""
    from fracsync.control import ControllerConfig

    cfg = ControllerConfig(
        feedback=FeedbackConfig(K=(300.0,), order=0.95, H=1.0),
        dt=1e-3,
        estimator=EstimatorConfig(
            network=NetworkSpec(
                centers=(-20.0, 0.0, 20.0),
                sigma=(10.0, 20.0),
                input_sigma=(0.1, 0.5),
                recurrent_weight=0.95,
            ),
            gamma=1e9,
        ),
        compensator=CompensatorConfig(max_eps=1.0),
        predictor=PredictorConfig(max_up=10.0),
    )
    return cfg.replace(**changes)  # nested changes: estimator={"gamma": ...}


def run_tutorial(job: tuple[tuple[float, float, float], str, dict[str, Any]]) -> dict[str, Any]:
    x0, name, ctrl = job
    sys.path.insert(0, str(ROOT / "docs" / "examples"))
    from chen import ChenSlave, LuMaster

    from fracsync.control import make_channel_bank

    slave, master = ChenSlave(x0=tuple(x0)), LuMaster()
    changes = {k: v for k, v in ctrl.items() if k != "kind"}
    if ctrl.get("kind") == "oracle_up":
        raise ValueError("the tutorial plant has no oracle (its f is not exposed)")
    rec = Recorder(make_channel_bank(master, slave, tutorial_config(**changes)))
    res = simulate(slave, rec, master=master, t_final=3.0, dt=1e-3, memory="fast")
    late = res.t >= 1.0
    out = {"ic": x0, "variant": name, "rms": float(np.sqrt(np.mean(res.e[late] ** 2)))}
    out.update(_summary(res, rec, 1.0, 10.0, [0, 1, 2]))
    return out


def paired(rows: list[dict[str, Any]], base: str = "no_up") -> dict[str, dict[str, float]]:
    """Per variant: paired relative differences of ``rms`` against ``base`` (in %)."""
    from scipy import stats

    by: dict[str, dict[Any, dict[str, Any]]] = {}
    for r in rows:
        by.setdefault(r["variant"], {})[tuple(np.ravel(r["ic"]).tolist())] = r
    ref = by[base]
    out: dict[str, dict[str, float]] = {}
    for name, runs in by.items():
        keys = [k for k in ref if k in runs]
        d = np.array([100.0 * (runs[k]["rms"] / ref[k]["rms"] - 1.0) for k in keys])
        n = d.size
        half = (
            float(stats.t.ppf(0.975, n - 1) * d.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
        )
        out[name] = {
            "n": n,
            "mean_rms": float(np.mean([runs[k]["rms"] for k in keys])),
            "mean_diff_pct": float(d.mean()),
            "ci_lo": float(d.mean() - half),
            "ci_hi": float(d.mean() + half),
            "improved": int(np.sum(d < 0)),
            "worst_pct": float(d.max()),
            **{
                k: float(np.nanmean([runs[i][k] for i in keys]))
                for k in ("sat", "up_rms", "up_chatter", "u_rms", "u_chatter", "skill")
            },
        }
    return out


def _print(title: str, stats_: dict[str, dict[str, float]], oracle: str | None = None) -> None:
    print(f"\n## {title}")
    hdr = (
        "variant",
        "n",
        "mean rms",
        "diff %",
        "95% CI",
        "improved",
        "worst %",
        "share",
        "sat",
        "up rms",
        "up chat",
        "u rms",
        "u chat",
        "skill",
    )
    print(" | ".join(hdr))
    o = stats_.get(oracle or "", {}).get("mean_diff_pct")
    for name, s in stats_.items():
        share = "" if not o else f"{s['mean_diff_pct'] / o:.2f}"
        print(
            f"{name} | {s['n']} | {s['mean_rms']:.5g} | {s['mean_diff_pct']:+.2f} | "
            f"[{s['ci_lo']:+.2f}, {s['ci_hi']:+.2f}] | {s['improved']}/{s['n']} | "
            f"{s['worst_pct']:+.2f} | {share} | {s['sat']:.3f} | {s['up_rms']:.3g} | "
            f"{s['up_chatter']:.3g} | {s['u_rms']:.4g} | {s['u_chatter']:.3g} | {s['skill']:.3f}"
        )


def figure(path: str) -> None:
    """Skill and u_p against time, the working predictor, Example 1 at the paper's IC."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cfg = example_config("example1")
    master = build_system(cfg["master"], key="master")
    plant = build_system(cfg["plant"], key="plant")
    ctrl = build_controller(cfg["controller"], master, plant)
    log: list[tuple[float, float, float]] = []

    def logged(t: float, x: Any, y: Any, dqy: Any) -> Any:
        out = ctrl(t, x, y, dqy)
        info = ctrl.nmpc.last
        log.append((t, info.skill, float(info.active)))
        return out

    logged.reset = ctrl.reset  # type: ignore[attr-defined]
    res = simulate(plant, logged, master=master, t_final=10.0, dt=1e-3, memory="fast")
    L = np.array(log)
    up = np.asarray(res.parts["u_p"]).reshape(-1)
    fig = plt.figure(figsize=(8, 8))
    gs = fig.add_gridspec(4, 1, height_ratios=(1, 1, 1, 0.9), hspace=0.45)
    ax = [fig.add_subplot(gs[0])]
    ax += [fig.add_subplot(gs[i], sharex=ax[0]) for i in (1, 2)]
    closed = L[:, 2] == 0
    ax[0].plot(L[:, 0], L[:, 1], lw=0.8)
    ax[0].axhline(0.0, color="k", lw=0.6)
    ax[0].fill_between(L[:, 0], -0.2, 1.0, where=closed, color="0.8", label="gate closed")
    ax[0].set_ylim(-0.2, 1.02)
    ax[0].set_ylabel("skill of psi")
    ax[0].set_title(
        "skill = 1 - mse(psi) / mse(persistence), one step of e_2, window 0.1 s", fontsize=8
    )
    ax[0].legend(loc="lower right", fontsize=8)
    ax[1].plot(res.t, up, lw=0.6)
    ax[1].set_ylabel("u_p")
    for b in (10.0, -10.0):
        ax[1].axhline(b, color="r", lw=0.5, ls="--")
    ax[2].plot(res.t, res.e[:, 0], lw=0.6)
    ax[2].set_ylabel("e_1")
    ax[2].set_ylim(-0.04, 0.04)
    ax[2].set_xlabel("t (s)")
    z = fig.add_subplot(gs[3])
    m = L[:, 0] <= 0.3
    z.plot(L[m, 0], L[m, 1], lw=0.9, label="skill")
    z.plot(res.t[res.t <= 0.3], up[res.t <= 0.3] / 10.0, lw=0.9, label="u_p / 10")
    z.fill_between(L[m, 0], -1.05, 1.05, where=closed[m], color="0.8")
    z.set_ylim(-1.05, 1.05)
    z.set_xlabel("t (s), the first 0.3 s")
    z.legend(loc="lower right", fontsize=8)
    fig.suptitle("Working predictive term, Example 1 at the paper's IC", fontsize=10)
    late = L[:, 0] >= 2.0
    opened = float(L[np.flatnonzero(L[:, 2] == 1)[0], 0])
    print(
        f"gate opens at {opened:.3f} s; closed in {100 * np.mean(closed[late]):.1f} % of the "
        f"samples after 2 s"
    )
    fig.savefig(path, dpi=90)
    print(f"wrote {path}")


def residual() -> None:
    """The residual r = f + d - f_hat of Example 1 at the paper's IC without u_p."""
    cfg = example_config("example1")
    cfg["controller"]["predictor"]["enabled"] = False
    master = build_system(cfg["master"], key="master")
    plant = build_system(cfg["plant"], key="plant")
    ctrl = build_controller(cfg["controller"], master, plant)
    res = simulate(plant, ctrl, master=master, t_final=10.0, dt=1e-3, memory="fast")
    xd = np.vstack([res.x[:1], res.x[:-1]])  # tau = dt: x(t - tau) is the previous sample
    f = np.array([plant.f(t, x, d[None, :]) for t, x, d in zip(res.t, res.x, xd, strict=True)])
    r = f + np.array([plant.disturbance(t)[0] for t in res.t]) + res.parts["u_fhat"].reshape(-1)
    late = res.t >= 2.0
    spec = np.abs(np.fft.rfft(r[late] - r[late].mean())) ** 2
    freq = np.fft.rfftfreq(int(late.sum()), 1e-3)
    share = float(spec[freq < 1.0].sum() / spec.sum())
    print(
        f"residual after 2 s: RMS {np.sqrt(np.mean(r[late] ** 2)):.3g}, RMS of its change per "
        f"sample {np.sqrt(np.mean(np.diff(r[late]) ** 2)):.3g}, power below 1 Hz {share:.2f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", choices=("heldout", "tuning"), default="heldout")
    ap.add_argument("--only", default="ex1,ex3,tutorial")
    ap.add_argument("--variants", default="no_up,printed,working,oracle")
    ap.add_argument("--effort", default="", help="extra working rows with this effort")
    ap.add_argument(
        "--max-up", default="", help="extra rows (no_up, working, oracle) at these Max_up"
    )
    ap.add_argument(
        "--extra", default="", help='more variants as JSON: {"name": {controller overrides}}'
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", default="")
    ap.add_argument("--figure", default="")
    ap.add_argument("--residual", action="store_true", help="Example 1's residual f + d - f_hat")
    args = ap.parse_args()
    if args.residual:
        residual()
        return
    if args.figure:
        figure(args.figure)
        return
    names = args.variants.split(",")
    only = args.only.split(",")
    variants = {n: VARIANTS[n] for n in names}
    for w in filter(None, args.effort.split(",")):
        variants[f"working_effort{w}"] = {
            "predictor": {"kind": "working", "working": {"effort": float(w)}}
        }
    if args.extra:
        variants.update(json.loads(args.extra))
    results: dict[str, Any] = {"set": args.set}
    t0 = time.time()
    with ProcessPoolExecutor(args.workers) as ex:
        if "ex1" in only:
            ics = example1_ics(args.set)
            jobs = [(ic, n, v) for ic in ics for n, v in variants.items()]

            def limit(mu: str) -> dict[str, Any]:
                return {"predictor": {"max_up": float(mu)}}

            for mu in filter(None, args.max_up.split(",")):
                for n in ("no_up", "working", "oracle"):
                    jobs += [
                        (ic, f"{n}_maxup{mu}", merge_config(VARIANTS[n], limit(mu))) for ic in ics
                    ]
            rows = list(ex.map(run_example1, jobs))
            results["ex1_rows"] = rows
            st = paired(rows)

            def limit(mu: str) -> dict[str, Any]:
                return {"predictor": {"max_up": float(mu)}}

            for mu in filter(None, args.max_up.split(",")):
                sub = [r for r in rows if r["variant"].endswith(f"_maxup{mu}")]
                st.update({k: v for k, v in paired(sub, f"no_up_maxup{mu}").items()})
            results["ex1"] = st
            _print(
                f"Example 1, {args.set} ICs ({len(ics)}), RMS of e1 over [2, 10] s", st, "oracle"
            )
        if "ex3" in only:
            v3 = {n: v for n, v in variants.items() if n != "oracle"}
            for ref in ("multisine", "staircase"):
                jobs3 = [((ref, s), n, v) for s in EX3_SEEDS[args.set] for n, v in v3.items()]
                rows = list(ex.map(run_example3, jobs3))
                results[f"ex3_{ref}_rows"] = rows
                results[f"ex3_{ref}"] = paired(rows)
                _print(
                    f"Example 3 {ref}, noise seeds {EX3_SEEDS[args.set]}, RMS (mm)",
                    results[f"ex3_{ref}"],
                )
        if "tutorial" in only:
            vt = {n: v for n, v in variants.items() if n != "oracle"}
            jobst = [(x0, n, v) for x0 in tutorial_ics(args.set) for n, v in vt.items()]
            rows = list(ex.map(run_tutorial, jobst))
            results["tutorial_rows"] = rows
            results["tutorial"] = paired(rows)
            _print("Tutorial plant, RMS of e1..e3 over [1, 3] s", results["tutorial"])
    print(f"\n({time.time() - t0:.0f} s)")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1, default=str))


if __name__ == "__main__":
    main()
