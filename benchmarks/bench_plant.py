"""The plant side of the closed loop against its floor (issue 14), before and after.

Run: ``python benchmarks/bench_plant.py [--repeats 5] [--steps 10000] [--baseline SRC]
[--only ...]``.

Each measurement is a fresh interpreter (imports and kernels loaded from numba's cache are
not counted: every worker runs its task once for 50 steps first), the tasks alternate, and
the medians of ``--repeats`` runs of CPU time (``time.process_time``, BLAS on one thread)
are printed:

``floor``
    ``fracsync.solve`` of Example 1's master-slave pair with ``u = 0``, the right-hand side
    written as a plain Python function of the project's own systems
    (``slave.rhs(t, z[:2], zd[:1, :2], 0.0)`` and ``master.rhs(t, z[2:], zd[1:, 2:])``),
    ``memory="fast"``, as Example 1 runs it (the target of issue 14: the whole closed loop no
    slower than this).
``stepper``
    The same pair in one :class:`~fracsync.fde.FractionalStepper` as ``simulate`` builds it
    (the systems' compiled right-hand sides when they have them), stepped with ``u = 0``:
    the plant's own cost per step.
``loop``
    ``simulate`` of the pair with a controller that returns ``u = 0`` at once: the plant
    and the loop, without a controller.
``example1``
    Example 1's closed loop as ``fracsync reproduce`` runs it (``run_closed_loop``), with
    its own split: ``plant`` is the stepper's share (the loop's ``plant_s``).
``example3``
    Example 3's closed loop (the EHA, RNT2FNN controller): total and ``plant`` share.

Each for the compiled path (numba) and the numpy path (``FRACSYNC_JIT=0``), and with
``--baseline SRC`` also for the ``fracsync`` under ``SRC`` (e.g. ``/work/main/src`` or an
unpacked ``git archive <commit> src``), in the same rotation.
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
TASKS = ("floor", "stepper", "loop", "example1", "example3")


def _pair() -> tuple[Any, Any]:
    from fracsync.experiments.closedloop import build_system, example_config

    cfg = example_config("example1")
    return build_system(cfg["plant"], key="plant"), build_system(cfg["master"], key="master")


def _task(kind: str, steps: int) -> dict[str, Any]:
    """Run one task; returns CPU seconds (and the loop's split where there is one)."""
    import numpy as np

    dt = 1e-3
    if kind in ("floor", "stepper", "loop"):
        slave, master = _pair()
        z0 = np.concatenate([slave.x0, master.x0])
        delays = (*slave.delays, *master.delays)
        if kind == "floor":
            from fracsync import solve

            def rhs(t: float, z: Any, zd: Any) -> Any:
                return np.concatenate(
                    [slave.rhs(t, z[:2], zd[:1, :2], 0.0), master.rhs(t, z[2:], zd[1:, 2:])]
                )

            c0 = time.process_time()
            solve(rhs, 0.98, z0, t_final=steps * dt, dt=dt, delays=delays, memory="fast",
                  keep_every=0)  # fmt: skip
            return {"cpu": time.process_time() - c0}
        if kind == "stepper":
            from fracsync import FractionalStepper
            from fracsync.sim import loop as sim_loop

            rhs, orders, dl, _ = sim_loop._couple(slave.rhs, slave, master, 2)
            make = getattr(slave, "compiled_rhs", None)
            if make is not None and make() is not None:  # as simulate builds it
                from fracsync.fde.compiled import stack_rhs

                rhs = stack_rhs(rhs, [slave.compiled_rhs(), master.compiled_rhs()])
            st = FractionalStepper(rhs, orders, z0, dt=dt, delays=dl, memory="fast",
                                   keep_every=0, capacity=steps)  # fmt: skip
            advance = getattr(st, "advance", st.step)
            c0 = time.process_time()
            for _ in range(steps):
                advance(0.0)
            return {"cpu": time.process_time() - c0}
        from fracsync.sim import simulate

        def zero(t: float, x: Any, y: Any, dqy: Any) -> tuple[float, dict[str, float]]:
            return 0.0, {}

        c0 = time.process_time()
        res = simulate(slave, zero, master=master, t_final=steps * dt, dt=dt, memory="fast")
        return {"cpu": time.process_time() - c0, "plant": res.info["timing"]["plant_s"]}
    import fracsync.sim.loop as loop
    from fracsync.experiments.closedloop import example_config, run_closed_loop

    cfg = example_config(kind)
    cfg["run"]["t_final"] = steps * dt
    loop.time = type("clock", (), {"perf_counter": staticmethod(time.process_time)})  # type: ignore[assignment]
    c0 = time.process_time()
    res = run_closed_loop(cfg)
    cpu = time.process_time() - c0
    m = res.metrics(settle_time=0.0)
    return {
        "cpu": cpu,
        "plant": res.info["timing"]["plant_s"],
        "metrics": {k: m[k] for k in sorted(m) if k.startswith(("mse_", "rms_", "max_"))},
    }


def _worker(kind: str, steps: int) -> None:
    _task(kind, 50)  # imports, weights, kernels from the cache
    print(json.dumps(_task(kind, steps)))


def _run(src: Path, kind: str, steps: int, jit: bool) -> dict[str, Any]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FRACSYNC_")}
    env.update(PYTHONPATH=str(src), FRACSYNC_JIT="1" if jit else "0", FRACSYNC_QUIET_JIT="1")
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--worker", kind, str(steps)],
        env=env,
        cwd=tempfile.gettempdir(),  # no ./src shadowing PYTHONPATH
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        raise SystemExit(f"worker {kind} ({src}, jit={jit}) failed:\n{proc.stderr}")
    return dict(json.loads(proc.stdout.strip().splitlines()[-1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--baseline", type=Path, default=None, help="another checkout's src/")
    ap.add_argument("--only", nargs="+", choices=TASKS, default=list(TASKS))
    ap.add_argument("--no-numpy", action="store_true", help="the compiled path only")
    args = ap.parse_args()
    if args.worker:
        _worker(args.worker[0], int(args.worker[1]))
        return
    trees = {"after": ROOT / "src"}
    if args.baseline is not None:
        trees = {"before": args.baseline.resolve(), **trees}
    paths = [True] if args.no_numpy else [True, False]
    variants = [(tree, jit) for tree in trees for jit in paths]
    runs: dict[tuple[str, str, bool], list[dict[str, Any]]] = {}
    for _ in range(args.repeats):
        for kind in args.only:
            if kind == "floor":  # the solver's Python-rhs path: the same in every variant
                todo = [("after", True)]
            else:
                todo = variants
            for tree, jit in todo:
                runs.setdefault((kind, tree, jit), []).append(
                    _run(trees[tree], kind, args.steps, jit)
                )

    def us(key: tuple[str, str, bool], field: str = "cpu") -> float:
        return statistics.median(r[field] for r in runs[key]) / args.steps * 1e6

    n = args.steps
    print(f"{n} steps, dt = 1e-3, {args.repeats} runs per cell, CPU us per step (medians)")
    names = [f"{t}/{'jit' if j else 'numpy'}" for t, j in variants]
    print(f"{'':28s}" + "".join(f"{c:>16s}" for c in names))
    floor = us(("floor", "after", True)) if "floor" in args.only else None
    if floor is not None:
        print(f"{'floor (solve, Python rhs)':28s}{floor:16.1f}")
    for kind in args.only:
        if kind == "floor":
            continue
        cells = [us((kind, t, j)) for t, j in variants]
        print(f"{kind:28s}" + "".join(f"{c:16.1f}" for c in cells))
        if "plant" in runs[(kind, *variants[0])][0]:
            cells = [us((kind, t, j), "plant") for t, j in variants]
            print(f"{'  of which plant':28s}" + "".join(f"{c:16.1f}" for c in cells))
        if floor is not None and kind != "example3":  # the floor is Example 1's pair
            ratios = [us((kind, t, j)) / floor for t, j in variants]
            print(f"{'  / floor':28s}" + "".join(f"{r:16.2f}" for r in ratios))
        if "metrics" in runs[(kind, *variants[0])][0]:
            for t, j in variants:
                m = runs[(kind, t, j)][0]["metrics"]
                show = ", ".join(f"{k} {v:.10g}" for k, v in m.items() if k.startswith("mse_"))
                print(f"  {t}/{'jit' if j else 'numpy'}: {show}")
    if len(trees) == 2:
        for kind in args.only:
            if kind == "floor":
                continue
            for j in paths:
                b, a = us((kind, "before", j)), us((kind, "after", j))
                tag = "jit" if j else "numpy"
                print(f"speed-up {kind}/{tag}: {b / a:.2f}x (before {b:.1f}, after {a:.1f})")
    for kind in args.only:
        if kind in ("floor", "stepper", "loop") or len(paths) < 2:
            continue
        for tree in trees:
            print(
                f"numpy / jit, {kind} ({tree}): "
                f"{us((kind, tree, False)) / us((kind, tree, True)):.2f}"
            )


if __name__ == "__main__":
    main()
