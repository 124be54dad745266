"""The deployed controller (``fracsync.load_controller``): its step's latency and the loop it gives.

Run: ``python benchmarks/bench_deploy.py [--config example1] [--samples 10000] [--t-final 10]``.

1. *Latency*: a closed loop of the config through ``simulate`` (the exact D^q y) records the
   measurements ``(t, x, y)``; a controller from ``load_controller`` then steps through them
   and every call of ``step`` is timed (``perf_counter``, wall time: what a real-time loop
   sees, descheduling included). Printed: the first call, the median, p99 and the maximum, the
   CPU time per step (``process_time``: without the time spent descheduled), and the same for
   the wrapped controller's own call on the same samples (with the exact D^q y), interleaved
   in blocks of 500 so that both meet the same load; then the best of 5 x 5000 calls of each
   on one steady sample (``timeit``: the least a call costs here). Print ``uptime`` beside
   it: on a shared machine the load changes every number.
2. *Synchronisation*: the config through ``simulate`` with the controller seeing only
   ``(t, x, y)`` (D^q y estimated online) against the run that gives it the exact D^q y: the
   steady RMS of e_1 (after ``run.settle_time``) of both, their ratio (target <= 1.25), and
   the error of the online D^q y against the exact one.
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np

import fracsync
from fracsync.experiments.closedloop import build_closed_loop, resolve_config
from fracsync.sim import simulate


def _loop(config: dict, exact: bool):  # type: ignore[no-untyped-def, type-arg]
    cl = build_closed_loop(resolve_config(config))
    ctrl = fracsync.load_controller(config)
    opts = {k: v for k, v in cl.options.items() if k != "info"}
    ref = {"master": cl.master} if cl.master is not None else {"reference": cl.reference}
    return simulate(cl.plant, ctrl.loop_controller(exact_dqy=exact), **ref, **opts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="example1", help="a shipped example or a TOML file")
    ap.add_argument("--printed", action="store_true", help="the printed preset (eq. 51, sign)")
    ap.add_argument("--t-final", type=float, default=10.0)
    args = ap.parse_args()
    config: dict = {"experiment": args.config} if not args.config.endswith(".toml") else {}  # type: ignore[type-arg]
    if args.config.endswith(".toml"):
        from fracsync.experiments.config import load_toml

        config = load_toml(args.config)
    config = {**config, "run": {**config.get("run", {}), "t_final": args.t_final}}
    if args.printed:
        config["controller"] = {"predictor": {"kind": "printed"}, "compensator": {"kind": "sign"}}

    exact = _loop(config, exact=True)
    t0 = time.perf_counter()
    ctrl = fracsync.load_controller(config)
    load_s = time.perf_counter() - t0
    inner = copy.deepcopy(ctrl.controller)
    t, x, y = exact.t, exact.x, exact.y
    dq = exact.parts["dqy_exact"]
    n = len(t)
    lat = np.empty(n)
    raw = np.empty(n)
    perf, cpu = time.perf_counter, time.process_time
    block = 500
    cpu_step = cpu_raw = 0.0
    for start in range(0, n, block):  # interleaved: both meet the same load
        c0 = cpu()
        for k in range(start, min(n, start + block)):
            a = perf()
            ctrl.step(float(t[k]), x[k], y[k])
            lat[k] = perf() - a
        c1 = cpu()
        for k in range(start, min(n, start + block)):
            a = perf()
            inner(float(t[k]), x[k], y[k], dq[k])
            raw[k] = perf() - a
        cpu_step, cpu_raw = cpu_step + c1 - c0, cpu_raw + cpu() - c1
    us = lat * 1e6
    print(f"{args.config}{' (printed)' if args.printed else ''}: {n} samples")
    print(f"load_controller: {load_s:.2f} s (warm-up included)")
    print(
        f"step: first {us[0]:.1f} us, median {np.median(us):.1f} us, p99 "
        f"{np.percentile(us, 99):.1f} us, max {us.max():.1f} us; CPU {cpu_step / n * 1e6:.1f} "
        "us per step (timers included)"
    )
    ru = raw * 1e6
    print(
        f"the wrapped controller's call (exact D^q y): median {np.median(ru):.1f} us, p99 "
        f"{np.percentile(ru, 99):.1f} us; CPU {cpu_raw / n * 1e6:.1f} us per call"
    )

    # the least a call costs here: best of 5 x 5000 calls on one steady sample (copies)
    import timeit

    k = n // 2
    probe, bare = copy.deepcopy(ctrl), copy.deepcopy(inner)
    tk, xk, yk, dk = float(t[k]), x[k].copy(), y[k].copy(), dq[k].copy()
    best = {
        name: min(timeit.repeat(fn, number=5000, repeat=5)) / 5000 * 1e6
        for name, fn in (
            ("step", lambda: probe.step(tk, xk, yk)),
            ("wrapped", lambda: bare(tk, xk, yk, dk)),
        )
    }
    print(
        f"best of 5 x 5000 calls: step {best['step']:.1f} us, the wrapped call "
        f"{best['wrapped']:.1f} us (the wrapper's share {best['step'] - best['wrapped']:.1f} us)"
    )

    online = _loop(config, exact=False)
    settle = float(resolve_config(config)["run"].get("settle_time", 2.0))

    def rms(res) -> float:  # type: ignore[no-untyped-def]
        e1 = (res.x - res.y)[res.t >= settle, 0]
        return float(np.sqrt(np.mean(e1**2)))

    r_exact, r_online = rms(exact), rms(online)
    print(
        f"steady RMS e1 (t >= {settle} s): exact D^q y {r_exact:.6g}, online {r_online:.6g}, "
        f"ratio {r_online / r_exact:.4f} (target <= 1.25)"
    )
    m = online.t >= settle
    err = online.parts["dqy_online"] - online.parts["dqy_exact"]
    scale = np.sqrt(np.mean(online.parts["dqy_exact"][m] ** 2, axis=0))
    for i in range(err.shape[1]):
        e = err[m, i]
        print(
            f"D^q y_{i + 1}: online - exact RMS {np.sqrt(np.mean(e**2)):.3g}, max "
            f"{np.abs(e).max():.3g} (RMS of D^q y_{i + 1}: {scale[i]:.3g})"
        )


if __name__ == "__main__":
    main()
