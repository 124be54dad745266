"""Example 3 with the EHA integrated by compiled RK4 against LSODA: metrics and time (issue 14).

Run: ``python benchmarks/example3_integrator.py [--t-final 10] [--baseline [NAME=]SRC ...]
[--workers 2] [--repeats 1] [--no-numpy]``.

The four runs of ``fracsync reproduce example3`` (multi-sine and staircase references, ours
and the PID) are run with the plant integrated by

* ``rk4``: the shipped default: RK4 on 10-us steps, 100-us ones while the piston moves
  freely (``coarse_substeps = 10``), compiled, and the adaptive law on fast memory;
* ``rk4-numpy``: the same RK4 in the interpreter (``FRACSYNC_JIT=0``, which also puts the
  controller on its numpy path);
* ``LSODA``: ``scipy.integrate.solve_ivp`` restarted at every sample, ``rtol = 1e-7`` (the
  reference, and the integrator before issue 14);

and, with ``--baseline [NAME=]SRC`` (repeatable), with the ``fracsync`` under ``SRC`` as it
is (e.g. an unpacked ``git archive 4c0a260 src``, issue 14's baseline, which integrates with
LSODA). Each run is a fresh interpreter (a 20-sample warm-up first: imports, kernels from the
cache), ``--workers`` at a time, all variants of one run interleaved, ``--repeats`` times;
printed are the metrics of ``example3/tracking.csv`` to 4 significant digits, the largest
relative difference of each variant's metrics from LSODA's and from each baseline's, and
the median CPU time per run split into the plant's share
(``Result.info["timing"]["plant_s"]``) and the rest, with the load average before and after.

``--plant-only`` instead records the commanded voltage of each of the four runs and replays
it open loop through ``EHAPlant`` with fixed-step RK4 (``coarse_substeps = 100``) and with the
default (``coarse_substeps = 10``), compiled, interleaved ``--repeats`` times in this process:
the CPU time per sample of ``EHAPlant.step`` alone (median) and the ratio.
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
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("rms_mm", "max_after_settle_mm", "late_rms_mm", "peak_u_V", "saturated_fraction")


def _worker(name: str, method: str, t_final: float) -> None:
    import fracsync.sim.loop as loop
    from fracsync.experiments.closedloop import run_closed_loop
    from fracsync.experiments.example3 import example3_metrics, plan_example3

    def config(tf: float) -> dict[str, Any]:
        cfg = plan_example3(tf)[name]
        if method != "as-is":
            cfg["plant"]["params"]["method"] = method
        return cfg

    run_closed_loop(config(0.02))  # warm-up: imports, kernels from the cache
    loop.time = type("clock", (), {"perf_counter": staticmethod(time.process_time)})  # type: ignore[assignment]
    cfg = config(t_final)
    c0 = time.process_time()
    res = run_closed_loop(cfg)
    cpu = time.process_time() - c0
    m = example3_metrics(res, cfg)
    out = {"cpu": cpu, "plant": res.info["timing"]["plant_s"], "metrics": {k: m[k] for k in KEYS}}
    print(json.dumps(out))


def _plant_only(repeats: int) -> None:
    sys.path.insert(0, str(ROOT / "src"))
    from fracsync.experiments.closedloop import run_closed_loop
    from fracsync.experiments.example3 import plan_example3
    from fracsync.systems.eha import EHAPlant

    def replay(plant: EHAPlant, u: list[float]) -> float:
        plant.reset()
        c0 = time.process_time()
        for v in u:
            plant.step(v)
        return time.process_time() - c0

    plants = {"fixed (100)": EHAPlant(coarse_substeps=100), "default (10)": EHAPlant()}
    print(f"EHAPlant.step, CPU us per sample (median of {repeats}); load {os.getloadavg()[0]:.1f}")
    for name, cfg in plan_example3(10.0).items():
        u = [float(v) for v in run_closed_loop(cfg).u[:-1, 0]]
        for plant in plants.values():
            replay(plant, u[:20])  # compiled from the cache
        times: dict[str, list[float]] = {k: [] for k in plants}
        for _ in range(repeats):
            for k, plant in plants.items():
                times[k].append(replay(plant, u) / len(u) * 1e6)
        med = {k: statistics.median(v) for k, v in times.items()}
        shown = ", ".join(f"{k} {v:.1f}" for k, v in med.items())
        print(f"  {name:26s} {shown}; ratio {med['fixed (100)'] / med['default (10)']:.2f}")
    print(f"load {os.getloadavg()[0]:.1f}")


def _run(src: Path, name: str, method: str, jit: bool, t_final: float) -> dict[str, Any]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FRACSYNC_")}
    env.update(PYTHONPATH=str(src), FRACSYNC_JIT="1" if jit else "0", FRACSYNC_QUIET_JIT="1")
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", name, method, str(t_final)]
    proc = subprocess.run(cmd, env=env, cwd=tempfile.gettempdir(), capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"worker {name} {method} ({src}) failed:\n{proc.stderr}")
    return dict(json.loads(proc.stdout.strip().splitlines()[-1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worker", nargs=3, help=argparse.SUPPRESS)
    ap.add_argument("--t-final", type=float, default=10.0)
    ap.add_argument(
        "--baseline", action="append", default=[], help="[NAME=]SRC: another checkout's src/"
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=1, help="runs per cell (medians)")
    ap.add_argument("--no-numpy", action="store_true", help="skip the rk4-numpy variant")
    ap.add_argument("--plant-only", action="store_true", help="time EHAPlant.step alone")
    args = ap.parse_args()
    if args.worker:
        _worker(args.worker[0], args.worker[1], float(args.worker[2]))
        return
    if args.plant_only:
        _plant_only(args.repeats)
        return
    here = ROOT / "src"
    variants: dict[str, tuple[Path, str, bool]] = {
        "LSODA": (here, "LSODA", True),
        "rk4": (here, "rk4", True),
    }
    if not args.no_numpy:
        variants["rk4-numpy"] = (here, "rk4", False)
    for k, spec in enumerate(args.baseline):
        label, _, path = spec.rpartition("=")
        variants[label or ("baseline" if k == 0 else f"baseline{k + 1}")] = (
            Path(path).resolve(),
            "as-is",
            True,
        )
    sys.path.insert(0, str(here))
    from fracsync.experiments.example3 import plan_example3

    names = list(plan_example3(1.0))
    jobs = [(r, n, v) for r in range(args.repeats) for n in names for v in variants]

    def one(job: tuple[int, str, str]) -> dict[str, Any]:
        src, method, jit = variants[job[2]]
        return _run(src, job[1], method, jit, args.t_final)

    load0 = os.getloadavg()
    with ThreadPoolExecutor(args.workers) as pool:  # each job is its own process
        done = dict(zip(jobs, pool.map(one, jobs), strict=True))
    load1 = os.getloadavg()
    results: dict[tuple[str, str], dict[str, Any]] = {}
    for n in names:
        for v in variants:
            rs = [done[(r, n, v)] for r in range(args.repeats)]
            results[(n, v)] = {
                "cpu": statistics.median(x["cpu"] for x in rs),
                "plant": statistics.median(x["plant"] for x in rs),
                "metrics": rs[0]["metrics"],
            }
    print(
        f"t_final = {args.t_final} s; metrics of example3/tracking.csv; CPU s per run (median "
        f"of {args.repeats}); load average {load0[0]:.1f} before, {load1[0]:.1f} after"
    )
    others = [v for v in variants if variants[v][1] == "as-is"]

    def rel(m: dict[str, float], ref: dict[str, float]) -> float:
        return max(abs(m[k] - ref[k]) / abs(ref[k]) for k in KEYS if ref[k] != 0.0)

    for n in names:
        print(f"\n{n}")
        for v in variants:
            r = results[(n, v)]
            m = r["metrics"]
            shown = "  ".join(f"{k} {m[k]:.4g}" for k in KEYS)
            diffs = "; ".join(
                f"{b} {rel(m, results[(n, b)]['metrics']):.1e}" for b in ("LSODA", *others)
            )
            print(
                f"  {v:10s} {shown}  | max rel. diff. from {diffs} | CPU {r['cpu']:.2f} s "
                f"(plant {r['plant']:.2f} s, rest {r['cpu'] - r['plant']:.2f} s)"
            )
    total = {v: sum(results[(n, v)]["cpu"] for n in names) for v in variants}
    plant = {v: sum(results[(n, v)]["plant"] for n in names) for v in variants}
    shown = ", ".join(f"{v} {total[v]:.1f} (plant {plant[v]:.1f})" for v in variants)
    print(f"\nall four runs, CPU s: {shown}")
    for v in variants:
        if v != "LSODA":
            print(
                f"LSODA / {v}: whole loop {total['LSODA'] / total[v]:.1f}x, "
                f"plant {plant['LSODA'] / plant[v]:.1f}x"
            )
    for b in others:
        print(
            f"{b} / rk4: whole loop {total[b] / total['rk4']:.1f}x, "
            f"plant {plant[b] / plant['rk4']:.1f}x"
        )


if __name__ == "__main__":
    main()
