"""Example 1's closed loop against its floor, compiled and numpy, and against a baseline (issue 14).

Run: ``python benchmarks/bench_closed_loop.py [--repeats 3] [--t-final 10] [--baseline SRC]
[--predictors working printed] [--estimators network composite tde] [--no-numpy] [--reproduce-all]
[--reproduce-all-only]``.

Cells, each run in a fresh interpreter (imports and kernels loaded from numba's cache are not
counted: every worker first runs its task for 50 samples), alternating between cells and
trees so that every cell sees the same machine state; printed are the medians over
``--repeats`` of the CPU time (``time.process_time``: the machine is shared, time spent
descheduled is not the code's), per step, and the ratios of those medians:

``floor``
    ``fracsync.solve`` of Example 1's master-slave pair with ``u = 0``, the right-hand side a
    plain Python function of the project's own systems (``slave.rhs(t, z[:2], zd[:1, :2],
    0.0)``, ``master.rhs(t, z[2:], zd[1:, 2:])``), ``memory="fast"`` as Example 1 runs: the
    target of issue 14 is the whole closed loop no slower than this.
``example1/<predictor>``
    Example 1's closed loop as ``fracsync reproduce`` runs it (``run_closed_loop``) with
    ``controller.predictor`` set (``working``: the shipped default; ``printed``: eq. 51, the
    paper's tables), split into the plant (the loop's ``plant_s``), ``f_hat``, the adaptive
    law, ``u_p`` (the whole predictive term), ``compiled`` (the controller's samples taken in
    one compiled call, all its parts at once: the three before are then 0) and the rest (the
    loop, ``u_c``, the glue). ``example1/<predictor>/<kind>`` (``--estimators``, beside
    ``network``, the shipped one) sets ``controller.estimator.kind``: ``composite`` and ``tde``
    estimate ``f + d`` from the measured last state (the TDE) and run the parts path.

Each for the compiled path and the numpy path (``FRACSYNC_JIT=0``; ``--no-numpy`` skips it:
the working predictor's numpy path takes about 10 s CPU per 10 s run), for the working tree and,
with ``--baseline SRC``, for the ``fracsync`` under ``SRC`` (e.g. an unpacked
``git archive <commit> src``). Printed: per cell, the medians and their ratios to the floor,
numpy/compiled, and baseline/after; the metrics of the first run of each variant, so that a
speed-up that changed the numbers shows.

Under each ratio of medians, ``paired``: the median and range over the repeats of the ratio
of the two runs of one repeat, which ran seconds apart (on a shared machine whose speed
swings over minutes, the paired ratio is the steadier number).

``--reproduce-all`` also times ``fracsync reproduce all --workers 2`` (wall time and the CPU
time of all its processes, ``--repeats`` times alternating with the baseline, each into a
fresh directory, so that no run cache is reused); it takes several minutes per run.
``--reproduce-all-only`` times only that; ``--side-by-side`` runs the trees' reproductions at the
same time (each with its 2 workers) instead of one after the other, so that both see the same
machine load and the whole takes half the wall time. Before the first timed run each tree does
``reproduce all --t-final 0.05`` once, so that both start with numba's kernel cache filled
(a fresh checkout would otherwise compile in its first timed run). Printed: the medians,
their ratio, the load average around each run and, from the progress lines, the seconds at
which each part finished in the last run of each tree.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PARTS = ("plant", "f_hat", "law", "u_p", "compiled", "other")
WARMUP = 50


def _floor(steps: int) -> dict[str, Any]:
    import numpy as np

    from fracsync import solve
    from fracsync.experiments.closedloop import build_system, example_config

    cfg = example_config("example1")
    slave = build_system(cfg["plant"], key="plant")
    master = build_system(cfg["master"], key="master")
    z0 = np.concatenate([slave.x0, master.x0])
    delays = (*slave.delays, *master.delays)

    def rhs(t: float, z: Any, zd: Any) -> Any:
        return np.concatenate(
            [slave.rhs(t, z[:2], zd[:1, :2], 0.0), master.rhs(t, z[2:], zd[1:, 2:])]
        )

    c0 = time.process_time()
    solve(rhs, 0.98, z0, t_final=steps * 1e-3, dt=1e-3, delays=delays, memory="fast",
          keep_every=0)  # fmt: skip
    return {"cpu": time.process_time() - c0}


def _example1(predictor: str, steps: int, estimator: str = "network") -> dict[str, Any]:
    import fracsync.sim.loop as loop
    from fracsync.experiments.closedloop import example_config, run_closed_loop

    cfg = example_config("example1")
    cfg["controller"]["predictor"]["kind"] = predictor
    if estimator != "network":
        cfg["controller"]["estimator"]["kind"] = estimator
    cfg["run"]["t_final"] = steps * float(cfg["run"].get("dt", 1e-3))
    # the loop's and the controller's timers read CPU time during the benchmark
    clock = type("clock", (), {"perf_counter": staticmethod(time.process_time)})
    loop.time = clock  # type: ignore[assignment]
    try:
        import fracsync.control.synchronizing as sync

        sync.time = clock  # type: ignore[assignment]
    except ImportError:  # pragma: no cover - another layout
        pass
    c0 = time.process_time()
    res = run_closed_loop(cfg)
    cpu = time.process_time() - c0
    tm = res.info["timing"]
    parts = tm.get("controller_parts_s", {})
    split = {
        "plant": tm["plant_s"],
        "f_hat": parts.get("fhat_s", 0.0),
        "law": parts.get("adaptive_law_s", 0.0),
        "u_p": parts.get("nmpc_s", 0.0),
        "compiled": parts.get("compiled_s", 0.0),  # all parts in one call (then the rest are 0)
    }
    split["other"] = cpu - sum(split.values())
    m = res.metrics(settle_time=0.0)
    return {"cpu": cpu, "split": split, "metrics": {k: m[k] for k in sorted(m) if "mse" in k}}


def _task(cell: str, steps: int) -> dict[str, Any]:
    if cell == "floor":
        return _floor(steps)
    _, predictor, *kind = cell.split("/")
    return _example1(predictor, steps, *kind)


def _worker(cell: str, steps: int) -> None:
    _task(cell, WARMUP)  # imports, kernels from the cache, first-call costs
    print(json.dumps(_task(cell, steps)))


def _run(src: Path, cell: str, steps: int, jit: bool) -> dict[str, Any]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FRACSYNC_")}
    env.update(PYTHONPATH=str(src), FRACSYNC_JIT="1" if jit else "0", FRACSYNC_QUIET_JIT="1")
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--worker", cell, str(steps)],
        env=env,
        cwd=tempfile.gettempdir(),  # so that no ./src shadows PYTHONPATH
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        raise SystemExit(f"worker {cell} failed ({src}):\n{proc.stderr}")
    return dict(json.loads(proc.stdout.strip().splitlines()[-1]))


def _reproduce_all(src: Path, t_final: float | None = None) -> dict[str, Any]:
    """Wall and CPU seconds of ``fracsync reproduce all`` (the process and the workers it
    waited for, from ``os.wait4``, so that two reproductions may run at once), the load average
    before and after, and its progress lines (one per finished part)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("FRACSYNC_")}
    env.update(PYTHONPATH=str(src), FRACSYNC_QUIET_JIT="1")
    extra = [] if t_final is None else ["--t-final", str(t_final)]
    with tempfile.TemporaryDirectory() as out, tempfile.TemporaryFile("w+") as err:
        load0 = os.getloadavg()[0]
        w0 = time.perf_counter()
        proc = subprocess.Popen(
            [sys.executable, "-m", "fracsync", "reproduce", "all", "--workers", "2", "--out",
             out, *extra],
            env=env, cwd=tempfile.gettempdir(), stdout=subprocess.DEVNULL, stderr=err,
        )  # fmt: skip
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        wall = time.perf_counter() - w0
        err.seek(0)
        stderr = err.read()
    if proc.returncode != 0:
        raise SystemExit(f"reproduce all failed ({src}):\n{stderr[-2000:]}")
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    cpu = usage.ru_utime + usage.ru_stime
    return {"wall": wall, "cpu": cpu, "load": (load0, os.getloadavg()[0]), "lines": lines}


def _fmt(v: float | None, width: int = 12, prec: int = 1) -> str:
    return f"{'-':>{width}s}" if v is None else f"{v:{width}.{prec}f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worker", nargs=2, metavar=("CELL", "STEPS"), help=argparse.SUPPRESS)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--t-final", type=float, default=10.0, help="seconds simulated (dt = 1e-3)")
    ap.add_argument("--predictors", nargs="+", default=["working", "printed"])
    ap.add_argument("--estimators", nargs="+", default=["network"], help="estimator kinds")
    ap.add_argument("--baseline", type=Path, default=None, help="another checkout's src/")
    ap.add_argument("--no-numpy", action="store_true", help="skip the numpy path")
    ap.add_argument("--reproduce-all", action="store_true", help="also time reproduce all")
    ap.add_argument("--reproduce-all-only", action="store_true", help="time only reproduce all")
    ap.add_argument("--side-by-side", action="store_true", help="the trees' reproductions at once")
    args = ap.parse_args()
    if args.worker:
        _worker(args.worker[0], int(args.worker[1]))
        return
    if args.reproduce_all_only:
        trees = {"after": ROOT / "src"}
        if args.baseline is not None:
            trees = {"baseline": args.baseline.resolve(), **trees}
        _time_reproduce_all(trees, args.repeats, args.side_by_side)
        return
    steps = round(args.t_final / 1e-3)
    trees = {"after": ROOT / "src"}
    if args.baseline is not None:
        trees = {"baseline": args.baseline.resolve(), **trees}
    modes = (True,) if args.no_numpy else (True, False)
    cells = [
        f"example1/{p}" + ("" if k == "network" else f"/{k}")
        for p in args.predictors
        for k in args.estimators
    ]
    runs: dict[tuple[str, str, bool], list[dict[str, Any]]] = {}
    for _ in range(args.repeats):
        # the floor is the solver's Python-rhs path: one tree, compiled kernels
        runs.setdefault(("after", "floor", True), []).append(
            _run(trees["after"], "floor", steps, True)
        )
        for cell in cells:
            for jit in modes:
                for tree, src in trees.items():
                    runs.setdefault((tree, cell, jit), []).append(_run(src, cell, steps, jit))

    def us(key: tuple[str, str, bool], part: str | None = None) -> float:
        vals = [r["cpu"] if part is None else r["split"][part] for r in runs[key]]
        return statistics.median(vals) / steps * 1e6

    def paired(a: tuple[str, str, bool], b: tuple[str, str, bool]) -> str:
        # Repeat i of a over repeat i of b (seconds apart): the machine's slow swings cancel.
        q = [x["cpu"] / y["cpu"] for x, y in zip(runs[a], runs[b], strict=True)]
        return f"{statistics.median(q):16.2f}  [{min(q):.2f}, {max(q):.2f}]"

    floor = us(("after", "floor", True))
    print(f"Example 1, {steps} steps, dt = 1e-3, {args.repeats} runs per cell, "
          "CPU us per step (medians), each cell in a fresh interpreter")  # fmt: skip
    print(f"{'floor (solve, Python rhs, u = 0)':36s}{floor:12.1f}")
    cols = [(tree, jit) for jit in modes for tree in trees]
    head = "".join(f"{tree + ('/jit' if jit else '/numpy'):>16s}" for tree, jit in cols)
    for cell in cells:
        print(f"\n{cell:36s}{head}")
        for part in (None, *PARTS):
            label = "total" if part is None else f"  {part}"
            vals = "".join(f"{us((t, cell, j), part):16.1f}" for t, j in cols)
            print(f"{label:36s}{vals}")
        ratios = "".join(f"{us((t, cell, j)) / floor:16.2f}" for t, j in cols)
        print(f"{'total / floor':36s}{ratios}")
        for t, j in cols:
            label = f"  paired, {t}/{'jit' if j else 'numpy'}"
            print(f"{label:36s}{paired((t, cell, j), ('after', 'floor', True))}")
        for tree in trees:
            if not args.no_numpy:
                r = us((tree, cell, False)) / us((tree, cell, True))
                print(f"{'numpy / jit (' + tree + ')':36s}{r:16.2f}")
        if "baseline" in trees:
            for jit in modes:
                r = us(("baseline", cell, jit)) / us(("after", cell, jit))
                print(f"{'baseline / after (' + ('jit' if jit else 'numpy') + ')':36s}{r:16.2f}")
                pair = paired(("baseline", cell, jit), ("after", cell, jit))
                print(f"{'  paired per repeat':36s}{pair}")
        for (tree, c, jit), rs in runs.items():
            if c == cell:
                mets = ", ".join(f"{k} {v:.10g}" for k, v in rs[0]["metrics"].items())
                print(f"  {tree}/{'jit' if jit else 'numpy'}: {mets}")
    if args.reproduce_all:
        _time_reproduce_all(trees, args.repeats, args.side_by_side)


def _time_reproduce_all(trees: dict[str, Path], repeats: int, side_by_side: bool) -> None:
    from concurrent.futures import ThreadPoolExecutor

    def each(t_final: float | None) -> dict[str, dict[str, Any]]:
        if not side_by_side:
            return {tree: _reproduce_all(src, t_final) for tree, src in trees.items()}
        with ThreadPoolExecutor(len(trees)) as pool:  # each reproduction is its own process
            futures = {
                tree: pool.submit(_reproduce_all, src, t_final) for tree, src in trees.items()
            }
            return {tree: f.result() for tree, f in futures.items()}

    each(0.05)  # numba's kernel cache filled in every tree alike
    rep: dict[str, list[dict[str, Any]]] = {t: [] for t in trees}
    for _ in range(repeats):
        for tree, r in each(None).items():
            rep[tree].append(r)
            print(
                f"  {tree}: wall {r['wall']:.1f} s, CPU {r['cpu']:.1f} s, load average "
                f"{r['load'][0]:.1f} -> {r['load'][1]:.1f}",
                flush=True,
            )
    print(f"\nreproduce all --workers 2 ({repeats} runs per tree, medians)")
    for key in ("wall", "cpu"):
        vals = {t: statistics.median(r[key] for r in rs) for t, rs in rep.items()}
        line = "".join(f"{t} {v:9.1f} s  " for t, v in vals.items())
        if "baseline" in vals:
            line += f"baseline / after {vals['baseline'] / vals['after']:.2f}"
        print(f"  {key:5s} {line}")
    for tree, rs in rep.items():
        print(f"\n{tree}, last run, progress lines:")
        for ln in rs[-1]["lines"]:
            print(f"    {ln}")


if __name__ == "__main__":
    main()
