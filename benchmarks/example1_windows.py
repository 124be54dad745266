"""Diagnostic: where in time Example 1's MSE(e2) is made, per network (type-2 vs type-1).

Run: ``python benchmarks/example1_windows.py [--t-final T]``.

For the proposed loop (RNT2FNN), the same without ``u_p``, the RNT1FNN loop and the ideal
estimator (the plant's exact ``f``, ``controller.kind = "ideal_estimator"``), prints the whole
run's MSEs and each time window's contribution to MSE(e2) (the sum of ``e2^2`` over the window
divided by the number of samples of the run, so the windows add up to the MSE), with the max
of ``|e1|`` after 2 s. The first 50 ms are the transient of the linear error dynamics.
"""

from __future__ import annotations

import argparse

import numpy as np

from fracsync.experiments.closedloop import example_config, run_closed_loop
from fracsync.experiments.config import every_network
from fracsync.experiments.registry import merge_config

LOOPS = {
    "rnt2fnn": {},
    "rnt2fnn_no_up": {"predictor": {"enabled": False}},
    "rnt1fnn": every_network(kind="type1"),
    "ideal_f": {"kind": "ideal_estimator"},
}
WINDOWS = ((0.0, 0.05), (0.05, 0.5), (0.5, 2.0), (2.0, np.inf))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-final", type=float, default=10.0)
    args = parser.parse_args()
    head = "  ".join(f"[{a:g}, {b:g})" for a, b in WINDOWS)
    cols = f"{'loop':15s} {'MSE(e1)':>10s} {'MSE(e2)':>9s} {'max|e1|>2s':>10s}"
    print(f"{cols}   e2 by window: {head}")
    for name, ctrl in LOOPS.items():
        over = {"run": {"t_final": args.t_final}, "controller": ctrl}
        res = run_closed_loop(merge_config(example_config("example1"), over))
        t, e = res.t, res.e
        m = res.metrics(settle_time=2.0)
        parts = [float(np.sum(e[(t >= a) & (t < b), 1] ** 2)) / t.size for a, b in WINDOWS]
        cells = "  ".join(f"{p:.4g}" for p in parts)
        print(f"{name:15s} {m['mse_e1']:10.6g} {m['mse_e2']:9.5g} {m['max_e1']:10.4g}   {cells}")


if __name__ == "__main__":
    main()
