"""What Example 1's loop would cost with no Python at all: its compiled work per sample (issue 14).

Run: ``python benchmarks/bench_kernel_floor.py [--repeats 5] [--samples 3000]``.

In one process, interleaved ``--repeats`` times (CPU time, medians; the machine is shared):

``floor``
    ``fracsync.solve`` of the master-slave pair with ``u = 0`` and a plain Python rhs (the
    floor of ``bench_closed_loop.py``: the target of issue 14).
``loop``
    Example 1's closed loop as ``fracsync reproduce`` runs it (compiled path).
``kernels``
    The same loop's compiled work alone, each kernel called from a compiled loop (no Python,
    no dispatch): the working predictor's ``working_sample`` replayed on the inputs and states
    recorded in a real run (the gate, the RLS and the rollouts as they happened), the
    controller's ``controller_terms`` and ``controller_law`` and the plant's stepper kernel with
    its fast memory's product (``np.dot`` inside numba), each from a state recorded mid-run and
    restored before every call. ``kernels / floor`` is what a loop compiled as a whole (plant
    and controller in one kernel over many samples) could reach at best.

Printed: microseconds per sample and the ratios, with the share of the loop that is Python
(``1 - kernels / loop``).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fracsync.control._kernels as K
from bench_closed_loop import _example1, _floor
from fracsync.experiments.closedloop import build_closed_loop, example_config
from fracsync.fde import _step_kernels as SK
from fracsync.fde.stepper import FractionalStepper
from fracsync.sim import simulate


@numba.njit(cache=False)
def _replay_working(E: Any, UC: Any, UR: Any, FB: Any, fb: Any, ib: Any) -> int:
    s = 0
    for i in range(E.shape[0]):
        fb[:] = FB[i]
        s += K.working_sample(E[i], UC[i], UR[i], fb, ib)
    return s


@numba.njit(cache=False)
def _repeat_terms(n: int, x: Any, y: Any, cf: Any, ci: Any, z: Any, st: Any, th: Any) -> int:
    s = 0
    for _ in range(n):
        s += K.controller_terms(x, y, 0.1, 0.0, cf, ci, z, st, th)
    return s


@numba.njit(cache=False)
def _repeat_law(
    n: int, ring: int, cf: Any, ci: Any, thn: Any, tab: Any, flat: Any, th: Any, state: Any
) -> int:
    s = 0
    for i in range(n):
        s += K.controller_law(0.2, 0.1, 0.0, i % ring, cf, ci, thn, tab, flat, th, state)
    return s


@numba.njit(cache=False)
def _repeat_plant(
    n: int, V0: Any, V: Any, Kt: Any, P: Any, U: Any, YD: Any, tables: Any, flat: Any, H: Any
) -> int:
    s = 0
    for i in range(n):
        V[:] = V0
        np.dot(tables[i % tables.shape[0]], flat, H)
        s += SK.step(V, Kt, P, U, YD)
    return s


def _recorded(samples: int) -> dict[str, Any]:
    """Run Example 1, recording working_sample's inputs and states; keep the parts' arrays."""
    b = build_closed_loop(example_config("example1"))
    ctl = b.controller
    assert ctl._fused is not None, "the compiled sample is off (FRACSYNC_JIT=0?)"
    nm = ctl.nmpc
    steppers: list[Any] = []
    init = FractionalStepper.__init__

    def keep(self: Any, *a: Any, **k: Any) -> None:
        init(self, *a, **k)
        steppers.append(self)

    rec: dict[str, list[Any]] = {"E": [], "UC": [], "UR": [], "FB": []}
    advance = nm.advance

    def recording(e: Any, u_c: float, u_rest: float) -> float:
        if len(rec["E"]) < samples:
            rec["E"].append(e.copy())
            rec["UC"].append(float(u_c))
            rec["UR"].append(float(u_rest))
            rec["FB"].append(nm._kb.copy())
        return advance(e, u_c, u_rest)

    FractionalStepper.__init__ = keep  # type: ignore[method-assign]
    nm.advance = recording  # the controller takes it when simulate resets it
    try:
        simulate(b.plant, ctl, master=b.master, t_final=10.0, dt=1e-3, memory="fast")
    finally:
        FractionalStepper.__init__ = init  # type: ignore[method-assign]
        del nm.advance
    assert ctl._fused is not None and len(rec["E"]) == samples
    terms, _, law_args, _law = ctl._fused
    at = int(nm._ki[K.WI_OFF + K.WB_KF]) + K.WK_ACTIVE  # the gate, in the float block
    st = steppers[-1]
    V, Kt, P, U, YD, _u, tables, flat, H = st._fused_consts
    return {
        "working": (
            np.array(rec["E"]),
            np.array(rec["UC"]),
            np.array(rec["UR"]),
            np.array(rec["FB"]),
            nm._kb.copy(),
            nm._ki,
        ),
        "terms": terms,
        "law": (ctl._ring, *law_args),
        "plant": (V.copy(), V, Kt, P, U, YD, np.stack(tables), flat, H),
        "x": st.y[:2].copy(),
        "y": st.y[2:].copy(),
        "active": float(np.mean(np.array(rec["FB"])[:, at])),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--samples", type=int, default=3000, help="working_sample replays")
    ap.add_argument("--steps", type=int, default=10000, help="samples of the loop and floor")
    args = ap.parse_args()
    r = _recorded(args.samples)
    E, UC, UR, FB, fb, ib = r["working"]
    n = E.shape[0]
    x, y = r["x"], r["y"]
    plant = r["plant"]
    # compile and warm every cell once
    _replay_working(E[:2], UC[:2], UR[:2], FB[:2], fb, ib)
    _repeat_terms(1, x, y, *r["terms"])
    _repeat_law(1, *r["law"])
    _repeat_plant(1, *plant)
    _floor(50)
    _example1("working", 50)
    N = 20000
    labels = {
        "working": "working_sample",
        "terms": "controller_terms",
        "law": "controller_law",
        "plant": "plant step + memory product",
    }
    cells: dict[str, list[float]] = {k: [] for k in ("floor", "loop", *labels)}
    for _ in range(args.repeats):
        cells["floor"].append(_floor(args.steps)["cpu"] / args.steps)
        cells["loop"].append(_example1("working", args.steps)["cpu"] / args.steps)
        c0 = time.process_time()
        _replay_working(E, UC, UR, FB, fb, ib)
        cells["working"].append((time.process_time() - c0) / n)
        c0 = time.process_time()
        _repeat_terms(N, x, y, *r["terms"])
        cells["terms"].append((time.process_time() - c0) / N)
        c0 = time.process_time()
        _repeat_law(N, *r["law"])
        cells["law"].append((time.process_time() - c0) / N)
        c0 = time.process_time()
        _repeat_plant(N, *plant)
        cells["plant"].append((time.process_time() - c0) / N)
    med = {k: statistics.median(v) * 1e6 for k, v in cells.items()}
    kern = med["working"] + med["terms"] + med["law"] + med["plant"]
    print(
        f"Example 1, CPU us per sample, medians of {args.repeats} interleaved repeats "
        f"(working_sample replayed on {n} recorded samples, gate open in "
        f"{100 * r['active']:.0f} % of them)"
    )
    for k in ("floor", "loop"):
        print(f"  {k:<34}{med[k]:8.1f}")
    print(f"  {'kernels (sum)':<34}{kern:8.1f}")
    for k, label in labels.items():
        print(f"    {label:<32}{med[k]:8.1f}")
    print(f"  loop / floor{med['loop'] / med['floor']:30.2f}")
    print(f"  kernels / floor{kern / med['floor']:27.2f}")
    print(f"  Python's share of the loop{1 - kern / med['loop']:16.0%}")


if __name__ == "__main__":
    main()
