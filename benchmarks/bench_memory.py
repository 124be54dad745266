"""Cost per step of the exact and the fast (sum-of-exponentials) memory, against run length.

Run: ``python benchmarks/bench_memory.py [--quick] [--exact-max N] [--no-pycaputo] [--numpy]
[--baseline SRC]``.

The system is the paper's Example 1 pair (eqs. 46-47: master and slave Duffing-Holmes, 4 states,
q = 0.98, tau = dt = 1e-3 on the delayed terms), closed by a state feedback inside ``rhs``
(``solve`` with ``keep_every=0``: nothing but the memory grows). Printed:

1. time per step against N for ``memory="exact"`` (up to ``--exact-max``) and ``memory="fast"``
   (up to 10^6), measured side by side (the two memories alternate at each N), with the
   fast/exact ratio and the fast spread (max/min over N);
2. at N = 2 * 10^4 the deviation of fast from exact (max over samples and states, relative to
   max |y|) and, on the 2-state master alone without delay (pycaputo's ``PECE`` has no
   delays), the time of pycaputo 0.10.3 against both memories.

The stepper runs its compiled step when numba is installed (``fracsync._jit``; the same
trajectory bit for bit). ``--numpy`` adds the numpy path (``FRACSYNC_JIT=0``) to the table and
``--baseline SRC`` the ``fracsync`` of another source tree (e.g. ``git archive <commit> src``
unpacked), both measured in the same rotation; the last lines check that they give the same
trajectory.

Times are CPU seconds of this process (``time.process_time``) with BLAS limited to one thread,
which the other jobs on a shared machine disturb less than wall-clock time; the median of
``--repeat`` runs is shown for the shorter runs.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy is imported: a fair single-thread cost

import argparse  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from fracsync import solve  # noqa: E402

Q, DT = 0.98, 1e-3
Y0 = [0.0, 0.0, 1.0, -1.0]


def pair_rhs(t: float, z: np.ndarray, zd: np.ndarray) -> np.ndarray:
    """Eqs. (46)-(47) with ``d(t) = 0.7 sin t`` and ``u = f_m - f_s - 900 e1 - 30 e2``."""
    y1, y2, x1, x2 = z.tolist()
    a, b, c, d = zd[0].tolist()
    cos = math.cos(1.29 * t)
    fm = -(y1**3) / 6.25 - y1 - 0.1 * y2 + 0.025 * a + 0.025 * a * a + 0.01 * b + 62.5 * cos
    fs = (
        -2.2 / 6.25 * x1**3 - 2.2 / 1.8 * x1 - 0.1 * x2 + 0.022 * c + 0.022 * c * c + 0.01 * d
        + 55.0 * cos
    )  # fmt: skip
    u = fm - fs - 900.0 * (x1 - y1) - 30.0 * (x2 - y2)
    return np.array([y2, fm, x2, fs + 0.7 * math.sin(t) + u])


def master_rhs(t: float, y: np.ndarray) -> np.ndarray:
    """Eq. (46) without the delayed terms: a 2-state system pycaputo can solve too."""
    y1, y2 = y.tolist()
    return np.array([y2, -(y1**3) / 6.25 - y1 - 0.1 * y2 + 62.5 * math.cos(1.29 * t)])


WALL: dict[tuple[str, int], list[float]] = {}  # wall-clock seconds of each run, for reference
#: Other solvers timed in the same rotation: label -> (solve, FRACSYNC_JIT value).
PATHS: dict[str, tuple[Callable[..., Any], str]] = {}


def use_numpy(on: bool) -> None:
    """Select the numpy path (``FRACSYNC_JIT=0``) or the default (compiled with numba)."""
    os.environ["FRACSYNC_JIT"] = "0" if on else "1"


def load_baseline(src: str) -> Callable[..., Any]:
    """``solve`` of the ``fracsync`` package under ``src`` (another checkout), renamed.

    The package is copied to a temporary directory as ``fracsync_baseline`` (its modules
    import each other relatively), so both versions live in this process.
    """
    import importlib
    import shutil
    import sys
    import tempfile

    tmp = tempfile.mkdtemp(prefix="bench_memory_")
    shutil.copytree(
        os.path.join(src, "fracsync"),
        os.path.join(tmp, "fracsync_baseline"),
        ignore=shutil.ignore_patterns("__pycache__"),
    )
    sys.path.insert(0, tmp)
    return importlib.import_module("fracsync_baseline").solve


def run_pair(
    memory: str, n_steps: int, keep: int = 0, path: str = "compiled"
) -> tuple[float, np.ndarray]:
    """CPU seconds and states of one run; ``path`` is ``compiled`` or a key of PATHS."""
    solver, jit = PATHS.get(path, (solve, "1"))
    os.environ["FRACSYNC_JIT"] = jit
    w0, t0 = time.perf_counter(), time.process_time()
    sol = solver(
        pair_rhs, Q, Y0, t_final=n_steps * DT, dt=DT, delays=[DT], memory=memory, keep_every=keep
    )
    cpu = time.process_time() - t0
    use_numpy(False)
    if path == "compiled":
        WALL.setdefault((memory, n_steps), []).append(time.perf_counter() - w0)
    return cpu, sol.y


def timed(fn: Callable[[], float], repeat: int) -> float:
    return statistics.median(fn() for _ in range(repeat))


def table(ns: list[int], exact_max: int, repeat: int) -> None:
    head = (
        f"{'N':>9} {'exact us/step':>14} {'fast us/step':>13} {'exact/fast':>11} "
        f"{'fast run, s':>12} {'(wall, s)':>10}"
    )
    for label in PATHS:
        head += f" | {label + ': exact':>15} {'fast':>6} {'exact/fast':>10}"
    print(head)
    fast_per_step = []
    for n in ns:
        reps = repeat if n <= 20000 else 1
        # Alternate the memories (and paths) so that all see the same machine load.
        samples: dict[tuple[str, str], list[float]] = {}
        for _ in range(reps):
            for path in ("compiled", *PATHS):
                for memory in ("fast", "exact"):
                    if memory == "exact" and n > exact_max:
                        continue
                    cpu = run_pair(memory, n, path=path)[0]
                    samples.setdefault((memory, path), []).append(cpu)

        def per_step(memory: str, path: str, samples: dict = samples, n: int = n) -> float:
            got = samples.get((memory, path))
            return statistics.median(got) / n * 1e6 if got else math.nan

        t_fast, t_exact = per_step("fast", "compiled"), per_step("exact", "compiled")
        fast_per_step.append(t_fast)
        wall = statistics.median(WALL[("fast", n)])
        line = (
            f"{n:>9} {t_exact:>14.1f} {t_fast:>13.1f} {t_exact / t_fast:>11.2f} "
            f"{t_fast * n * 1e-6:>12.2f} {wall:>10.2f}"
        )
        for label in PATHS:
            o_fast, o_exact = per_step("fast", label), per_step("exact", label)
            line += f" | {o_exact:>15.1f} {o_fast:>6.1f} {o_exact / o_fast:>10.2f}"
        print(line, flush=True)
    print(
        f"fast per step, max/min over N = {ns[0]}..{ns[-1]}: "
        f"{max(fast_per_step) / min(fast_per_step):.2f}"
    )


def agreement(n: int) -> None:
    """The compiled step against the numpy path (and the baseline) on the pair."""
    PATHS.setdefault("numpy", (solve, "0"))
    for memory in ("fast", "exact"):
        y_c = run_pair(memory, n, keep=1)[1]
        for label in PATHS:
            y_o = run_pair(memory, n, keep=1, path=label)[1]
            same = "bit for bit" if np.array_equal(y_c, y_o) else "NOT bitwise"
            dev = np.max(np.abs(y_c - y_o)) / np.max(np.abs(y_o))
            print(f"N = {n}, {memory}: compiled vs {label} {same} (max deviation {dev:.1e})")


def deviation(n: int) -> None:
    t_e, y_e = run_pair("exact", n, keep=1)
    t_f, y_f = run_pair("fast", n, keep=1)
    dev = np.max(np.abs(y_f - y_e)) / np.max(np.abs(y_e))
    print(
        f"N = {n}: fast vs exact max deviation / max|y| = {dev:.2e} "
        f"(exact {t_e:.2f} s, fast {t_f:.2f} s, ratio {t_e / t_f:.1f})"
    )


def versus_pycaputo(n: int, repeat: int) -> None:
    try:
        from pycaputo.controller import make_fixed_controller
        from pycaputo.derivatives import CaputoDerivative
        from pycaputo.events import StepCompleted
        from pycaputo.fode import caputo
        from pycaputo.stepping import evolve
    except ImportError:
        print("pycaputo not installed: skipped")
        return

    def pyc() -> tuple[float, np.ndarray]:
        method = caputo.PECE(
            ds=(CaputoDerivative(Q),) * 2,
            control=make_fixed_controller(DT, tstart=0.0, nsteps=n),
            source=master_rhs,
            y0=(np.array([0.5, 0.0]),),
            corrector_iterations=1,
        )
        t0 = time.process_time()
        ys = [ev.y for ev in evolve(method, dtinit=DT) if isinstance(ev, StepCompleted)]
        return time.process_time() - t0, np.array(ys)

    def ours(memory: str) -> tuple[float, np.ndarray]:
        t0 = time.process_time()
        sol = solve(lambda t, y, yd: master_rhs(t, y), Q, [0.5, 0.0], t_final=n * DT, dt=DT,
                    memory=memory)  # fmt: skip
        return time.process_time() - t0, sol.y

    t_pc, y_pc = pyc()  # once: it takes tens of seconds
    t_f = timed(lambda: ours("fast")[0], repeat)
    t_e = timed(lambda: ours("exact")[0], repeat)
    y_f, y_e = ours("fast")[1], ours("exact")[1]
    scale = np.max(np.abs(y_e))
    print(
        f"N = {n}, 2-state master (no delay): pycaputo PECE {t_pc:.2f} s, exact {t_e:.2f} s, "
        f"fast {t_f:.2f} s -> fast is {t_pc / t_f:.0f}x pycaputo, {t_e / t_f:.1f}x exact; "
        f"deviation fast-exact {np.max(np.abs(y_f - y_e)) / scale:.1e}, "
        f"fast-pycaputo {np.max(np.abs(y_f - y_pc)) / scale:.1e} (relative to max|y|)"
    )


def nodes_table() -> None:
    """Nodes of the SOE (default window 32, horizon 1e12) and its measured error, per q and tol."""
    from fracsync.fde.fastmemory import HORIZON, WINDOW, kernel_soe

    tols = [1e-4, 1e-6, 1e-8, 1e-10, 1e-12, 1e-14]
    print(f"SOE nodes (window {WINDOW}, horizon {HORIZON:g} samples): nodes / measured error")
    print(f"{'q':>6} " + " ".join(f"{t:>16g}" for t in tols))
    for q in (0.1, 0.3, 0.5, 0.7, 0.9, 0.98, 0.99, 0.999):
        cells = []
        for tol in tols:
            soe = kernel_soe(q, WINDOW + 1.0, HORIZON, tol)
            cells.append(f"{soe.n_nodes:>5d} / {soe.error:8.1e}")
        print(f"{q:>6} " + " ".join(f"{c:>16}" for c in cells))
    print("build time of one SOE (first use; cached after):", end=" ")
    kernel_soe.cache_clear()
    t0 = time.perf_counter()
    kernel_soe(0.98, WINDOW + 1.0, HORIZON, 1e-10)
    print(f"{(time.perf_counter() - t0) * 1e3:.0f} ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N up to 10^5 only")
    parser.add_argument("--exact-max", type=int, default=100000, help="largest N for exact")
    parser.add_argument("--repeat", type=int, default=3, help="runs per N (median) up to 2e4")
    parser.add_argument("--no-pycaputo", action="store_true")
    parser.add_argument("--nodes-only", action="store_true", help="only the SOE node table")
    parser.add_argument(
        "--numpy", action="store_true", help="also time the numpy path (FRACSYNC_JIT=0)"
    )
    parser.add_argument(
        "--baseline",
        metavar="SRC",
        help="also time the fracsync under SRC (e.g. an older checkout's src/)",
    )
    args = parser.parse_args()
    if args.numpy:
        PATHS["numpy"] = (solve, "0")
    if args.baseline:
        PATHS["baseline"] = (load_baseline(args.baseline), "1")
    ns = [1000, 2000, 5000, 10000, 20000, 50000, 100000]
    if not args.quick:
        ns += [300000, 1000000]
    ns += [n for n in (args.exact_max,) if n not in ns and n <= ns[-1]]
    ns.sort()
    nodes_table()
    if args.nodes_only:
        return
    from fracsync._jit import jit_available

    path = "compiled step (numba)" if jit_available() else "numpy step (numba not installed)"
    print(f"Example 1 pair, 4 states, delay 1 sample, q = {Q}, dt = {DT}; CPU time; {path}")
    table(ns, args.exact_max, args.repeat)
    deviation(20000)
    agreement(20000)
    if not args.no_pycaputo:
        versus_pycaputo(20000, args.repeat)


if __name__ == "__main__":
    main()
