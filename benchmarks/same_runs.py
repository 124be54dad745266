"""Short runs of the shipped examples, saved to compare two versions of fracsync bit for bit.

A refactoring that must not change the numbers (the nested controller config of issue 15) is
checked by running this script under both versions and comparing the files::

    PYTHONPATH=<old checkout>/src python benchmarks/same_runs.py --out old.npz
    PYTHONPATH=<new checkout>/src python benchmarks/same_runs.py --out new.npz
    python benchmarks/same_runs.py --compare old.npz new.npz

The runs use only names both versions have (``run_example``, the printed preset ``PRINTED``):
Example 1 (2 s), Example 2 (2 s), Example 3 (1 s) as shipped and Example 1 with the printed
preset (1 s). Saved per run: the states, the inputs, every logged part and the metrics. The
comparison is exact (``np.array_equal``, NaN equal to NaN) and meant for two versions on the
same machine and arithmetic path (``FRACSYNC_JIT`` alike).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np


def record(path: str) -> None:
    from fracsync import run_example
    from fracsync.experiments.config import PRINTED

    cases: dict[str, tuple[str, Any, float]] = {
        "ex1": ("example1", {}, 2.0),
        "ex2": ("example2", {}, 2.0),
        "ex3": ("example3", {}, 1.0),
        "ex1_printed": ("example1", PRINTED, 1.0),
    }
    arrays: dict[str, Any] = {}
    for tag, (name, overrides, t_final) in cases.items():
        res = run_example(name, overrides, t_final=t_final)
        arrays[f"{tag}_x"], arrays[f"{tag}_u"] = res.x, res.u
        for key, value in res.parts.items():
            arrays[f"{tag}_part_{key}"] = np.asarray(value)
        m = res.metrics()
        arrays[f"{tag}_metrics"] = np.array([m[k] for k in sorted(m)])
        print(tag, {k: m[k] for k in sorted(m) if k.startswith(("mse", "peak"))})
    np.savez(path, **arrays)
    print(f"wrote {path}")


def compare(a_path: str, b_path: str) -> int:
    a, b = np.load(a_path), np.load(b_path)
    if set(a.files) != set(b.files):
        print("different arrays:", sorted(set(a.files) ^ set(b.files)))
        return 1
    bad = [k for k in a.files if not np.array_equal(a[k], b[k], equal_nan=True)]
    print(f"{len(a.files)} arrays, {len(bad)} differ" + (f": {bad}" if bad else ""))
    return 1 if bad else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="record the runs into this .npz")
    parser.add_argument("--compare", nargs=2, metavar=("A", "B"), help="compare two records")
    args = parser.parse_args()
    if args.compare:
        return compare(*args.compare)
    if not args.out:
        parser.error("give --out FILE.npz or --compare A B")
    record(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
