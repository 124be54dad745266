"""The paper's closed loops with and without the compiled kernels (issue 5, the ``fast`` extra).

Run: ``python benchmarks/bench_jit.py [--repeats 3] [--t-final 10] [--examples ...]``.

For each example it runs the whole closed loop ``--repeats`` times per variant, each run in a
fresh interpreter, the variants alternating, and prints the median wall and CPU seconds per
run and the CPU time per step of each part (``plant``, ``f_hat``, ``law`` (eq. 40),
``psi+RLS``, ``NMPC`` (the rest of the predictive controller), ``other`` (the loop and glue);
see ``bench_closed_loop.py``, whose timers this reads the same way, as CPU time).

Variants:

* ``numpy``: ``FRACSYNC_NO_JIT=1``, the reference path;
* ``jit``: ``FRACSYNC_JIT=1``, the numba kernels. Each worker first runs a 10-step loop so
  that importing numba and loading the kernels from its cache is not counted; that warm-up
  is reported (``import+warm-up``, both variants), and once per example a worker with an
  empty cache (``NUMBA_CACHE_DIR`` in a fresh directory) reports it with the full compile.

The last line per example is the largest relative difference of the MSEs between the variants.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PARTS = ("plant", "f_hat", "law", "psi+RLS", "NMPC", "other")


def _worker(name: str, t_final: float) -> None:
    """Warm up, then one timed closed-loop run in this interpreter; prints a JSON line."""
    w0 = time.perf_counter()
    import fracsync.control.predictor.printed as pred
    import fracsync.control.synchronizing as sync
    import fracsync.sim.loop as loop
    from fracsync._jit import jit_default
    from fracsync.experiments.closedloop import example_config, run_closed_loop

    cfg = example_config(name)
    cfg["run"]["t_final"] = 10 * float(cfg["run"].get("dt", 1e-3))
    run_closed_loop(cfg)  # the first calls load (or compile) the kernels
    warm = time.perf_counter() - w0
    cpu_clock = types.SimpleNamespace(perf_counter=time.process_time)
    for mod in (loop, sync, pred):
        if hasattr(mod, "time"):
            mod.time = cpu_clock  # type: ignore[attr-defined]
    cfg = example_config(name)
    cfg["run"]["t_final"] = t_final
    w0, c0 = time.perf_counter(), time.process_time()
    res = run_closed_loop(cfg)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    tm = res.info["timing"]
    parts = tm.get("controller_parts_s", {})
    psi = parts.get("psi_rls_s", 0.0)
    split = {
        "plant": tm["plant_s"],
        "f_hat": parts.get("fhat_s", 0.0),
        "law": parts.get("adaptive_law_s", 0.0),
        "psi+RLS": psi,
        "NMPC": parts.get("nmpc_s", 0.0) - psi,
    }
    split["other"] = cpu - sum(split.values())
    m = res.metrics(settle_time=0.0)
    out = {
        "jit": jit_default(),
        "warm": warm,
        "wall": wall,
        "cpu": cpu,
        "steps": tm["steps"],
        "split": split,
        "mse": {k: m[k] for k in sorted(m) if k.startswith("mse_")},
    }
    print(json.dumps(out))


def _run(name: str, t_final: float, jit: bool, cache_dir: str | None = None) -> dict[str, Any]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FRACSYNC_")}
    env["FRACSYNC_JIT" if jit else "FRACSYNC_NO_JIT"] = "1"
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    proc = subprocess.run(
        [sys.executable, __file__, "--worker", name, str(t_final)],
        env=env,
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        raise SystemExit(f"worker failed for {name} (jit={jit}):\n{proc.stderr}")
    out = dict(json.loads(proc.stdout.strip().splitlines()[-1]))
    if out["jit"] != jit:
        raise SystemExit(f"worker for jit={jit} ran with jit={out['jit']} (is numba installed?)")
    return out


def _per_step(runs: list[dict[str, Any]], part: str) -> float:
    return statistics.median(r["split"][part] for r in runs) / runs[0]["steps"] * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worker", nargs=2, metavar=("NAME", "T_FINAL"), help=argparse.SUPPRESS)
    ap.add_argument("--examples", nargs="+", default=["example1", "example2"])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--t-final", type=float, default=10.0, help="seconds simulated")
    ap.add_argument("--no-compile", action="store_true", help="skip the empty-cache worker")
    args = ap.parse_args()
    if args.worker:
        _worker(args.worker[0], float(args.worker[1]))
        return
    print(f"t_final = {args.t_final} s, {args.repeats} runs per variant, medians")
    for name in args.examples:
        compile_s = None
        if not args.no_compile:
            with tempfile.TemporaryDirectory() as tmp:
                compile_s = _run(name, 0.01, True, cache_dir=tmp)["warm"]
        runs: dict[str, list[dict[str, Any]]] = {"numpy": [], "jit": []}
        for _ in range(args.repeats):
            for variant in ("numpy", "jit"):  # alternate: the same machine state
                runs[variant].append(_run(name, args.t_final, variant == "jit"))
        a, b = runs["numpy"], runs["jit"]
        print(f"\n{name}: {a[0]['steps']} steps")
        print(f"{'':22s}{'numpy':>10s}{'jit':>10s}{'ratio':>8s}")
        for key, label in (("wall", "wall s/run"), ("cpu", "CPU s/run")):
            va = statistics.median(r[key] for r in a)
            vb = statistics.median(r[key] for r in b)
            print(f"{label:22s}{va:10.2f}{vb:10.2f}{va / vb:8.2f}")
        for part in PARTS:
            pa, pb = _per_step(a, part), _per_step(b, part)
            ratio = f"{pa / pb:8.2f}" if pb > 0 else ""
            print(f"{'CPU us/step ' + part:22s}{pa:10.1f}{pb:10.1f}{ratio}")
        warm_a = statistics.median(r["warm"] for r in a)
        warm_b = statistics.median(r["warm"] for r in b)
        print(f"{'import+warm-up s':22s}{warm_a:10.2f}{warm_b:10.2f}   (10 steps, cached kernels)")
        if compile_s is not None:
            print(f"{'compile s (no cache)':22s}{'':10s}{compile_s:10.2f}")
        mse_a, mse_b = a[0]["mse"], b[0]["mse"]
        rel = max(abs(mse_b[k] - mse_a[k]) / abs(mse_a[k]) for k in mse_a)
        print(f"{'max rel. diff. MSE':22s}{rel:10.1e}   ({', '.join(sorted(mse_a))})")


if __name__ == "__main__":
    main()
