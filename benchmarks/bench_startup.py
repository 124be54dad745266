"""Start-up of the command line: ``fracsync --help`` and ``fracsync list`` (issue 11's target).

Run: ``python benchmarks/bench_startup.py [--repeats 15]``.

Each command runs in a fresh interpreter ``--repeats`` times, the commands interleaved with a
bare ``python -c pass`` (the interpreter's own start-up, the floor) so that all see the same
machine load; it prints the median wall time of each and its excess over the floor. The
target is under 0.5 s for ``--help`` and ``list``. For reference it also times importing
``fracsync.experiments.closedloop`` (what ``fracsync run`` needs before it can check a file).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

COMMANDS: dict[str, list[str]] = {
    "python -c pass": [sys.executable, "-c", "pass"],
    "fracsync --help": [sys.executable, "-m", "fracsync", "--help"],
    "fracsync list": [sys.executable, "-m", "fracsync", "list"],
    "import closedloop": [sys.executable, "-c", "import fracsync.experiments.closedloop"],
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    times: dict[str, list[float]] = {name: [] for name in COMMANDS}
    for _ in range(args.repeats):
        for name, cmd in COMMANDS.items():
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            times[name].append(time.perf_counter() - t0)
    floor = statistics.median(times["python -c pass"])
    print(f"{'command':<20s} {'median s':>9s} {'over floor':>11s}  (repeats: {args.repeats})")
    for name, ts in times.items():
        med = statistics.median(ts)
        print(f"{name:<20s} {med:9.3f} {med - floor:11.3f}")


if __name__ == "__main__":
    main()
