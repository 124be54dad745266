"""Diagnostic: how Example 1's NMPC start-up depends on round-off (numpy vs compiled path).

Run: ``python benchmarks/startup_sensitivity.py [type1|type2] [--t-final T] [--step-tol TOL]``.

With theta(0) = 0 and the symmetric u_p MFs of Example 1, a type-1 error model's step response
is zero in exact arithmetic; without the round-off floor (``--step-tol 0``, the printed method)
the first u_p is of the order of round-off and its sign is decided by it. The script runs
Example 1 twice, on the numpy path (``FRACSYNC_JIT=0``) and on the compiled one (needs numba),
and prints the first sample where u_p differs by more than 1e-6, the u_p values around it,
and both runs' MSEs. With the default ``step_tol`` (1e-12) the two agree (docs/method.md).
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from fracsync.experiments.closedloop import example_config, run_closed_loop
from fracsync.experiments.config import every_network
from fracsync.experiments.registry import merge_config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("network", nargs="?", default="type1", choices=["type1", "type2"])
    parser.add_argument("--t-final", type=float, default=10.0)
    parser.add_argument("--step-tol", type=float, default=None, help="default: the config's")
    args = parser.parse_args()
    ctrl = every_network(kind=args.network)
    if args.step_tol is not None:
        ctrl["predictor"]["printed"]["step_tol"] = args.step_tol
    over = {"run": {"t_final": args.t_final}, "controller": ctrl}
    runs = {}
    for jit in ("0", "1"):
        os.environ["FRACSYNC_JIT"] = jit  # read when the controller is built
        runs[jit] = run_closed_loop(merge_config(example_config("example1"), over))
    up0, up1 = runs["0"].parts["u_p"], runs["1"].parts["u_p"]
    diff = np.abs(up0 - up1) > 1e-6
    if diff.any():
        i = int(np.argmax(diff))
        print(f"{args.network}: u_p first differs by > 1e-6 at sample {i}")
        print("  numpy:", up0[max(i - 2, 0) : i + 3])
        print("  jit:  ", up1[max(i - 2, 0) : i + 3])
    else:
        print(f"{args.network}: u_p agrees to 1e-6 on every sample")
    for name, res in (("numpy", runs["0"]), ("jit", runs["1"])):
        m = res.metrics()
        print(f"  {name:5s} MSE(e1) = {m['mse_e1']:.10g}  MSE(e2) = {m['mse_e2']:.10g}")


if __name__ == "__main__":
    main()
