"""The first minutes (issue 28): a cold and a warm ``fracsync run``, and ``reproduce all``.

Run: ``python benchmarks/bench_first_minutes.py --before REV [--after REV] [--repeats 3]
[--reproduce]``.

``--before`` (a commit of this repository, e.g. the commit before a change) and ``--after``
(default: this working tree) are exported with ``git archive`` into a temporary folder, and
each job runs in a fresh interpreter once per tree and repeat, the trees interleaved so that
both see the same machine load:

* ``cold run``: ``fracsync run example1.toml --out D`` with ``NUMBA_CACHE_DIR`` an empty
  folder (every kernel compiles);
* ``warm run``: the same with that tree's cache filled (its kernels load);
* ``reproduce all`` (with ``--reproduce``; minutes): ``reproduce all --workers 2`` into an
  empty folder on the warm cache (filled first by a shortened ``reproduce all``, so that every
  kernel it needs is cached).

Printed: the median wall seconds of each job per tree, and the compile messages the job
printed (their count: the target is one). Targets (a quiet two-core machine): cold <= 8 s,
warm <= 2 s, ``reproduce all`` <= 60 s.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "src" / "fracsync" / "experiments" / "data" / "example1.toml"


def _export(rev: str, dest: Path) -> Path:
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev, "src"], check=True, capture_output=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest / "src"


def _time(src: Path, args: list[str], cache: Path, cwd: Path) -> tuple[float, int]:
    """Wall seconds of ``python -m fracsync ARGS`` and the compile messages it printed."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("FRACSYNC_", "NUMBA_"))}
    env.update(PYTHONPATH=str(src), NUMBA_CACHE_DIR=str(cache))
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "fracsync", *args], env=env, cwd=cwd, capture_output=True, text=True
    )
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{args} failed with {src}:\n{proc.stderr}")
    return wall, proc.stderr.count("compiling kernels")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", required=True, help="the commit to compare with")
    ap.add_argument("--after", help="the commit to time (default: this working tree)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--reproduce", action="store_true", help="also time reproduce all")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="fracsync-bench-") as tmp:
        base = Path(tmp)
        (base / "before").mkdir()
        this = ROOT / "src"
        if args.after:
            (base / "after").mkdir()
            this = _export(args.after, base / "after")
        trees = {"before": _export(args.before, base / "before"), "this": this}
        jobs = ["cold run", "warm run"] + (["reproduce all"] if args.reproduce else [])
        times: dict[tuple[str, str], list[float]] = {(j, t): [] for j in jobs for t in trees}
        messages = {(j, t): 0 for j in jobs for t in trees}
        for rep in range(args.repeats):
            for tree, src in trees.items():
                warm = base / f"cache-{tree}"
                for job in jobs:
                    out = base / f"out-{tree}-{job.replace(' ', '-')}-{rep}"
                    if job == "cold run":
                        cache = base / f"cold-{tree}-{rep}"
                        cmd = ["run", str(CONFIG), "--out", str(out)]
                    elif job == "warm run":
                        if rep == 0:  # fill this tree's cache first
                            fill = ["run", str(CONFIG), "--out", f"{out}-fill"]
                            _time(src, fill, warm, base)
                            if args.reproduce:
                                fill = ["reproduce", "all", "--t-final", "0.05", "--workers",
                                        "2", "--out", f"{out}-fill-all"]  # fmt: skip
                                _time(src, fill, warm, base)
                        cache, cmd = warm, ["run", str(CONFIG), "--out", str(out)]
                    else:
                        cache, cmd = warm, ["reproduce", "all", "--workers", "2", "--out", str(out)]
                    wall, n_msg = _time(src, cmd, cache, base)
                    times[job, tree].append(wall)
                    messages[job, tree] = max(messages[job, tree], n_msg)
                    print(f"  {rep} {tree:6s} {job:14s} {wall:7.2f} s", file=sys.stderr)
        print(f"median wall seconds over {args.repeats} repeats (before = {args.before})")
        print(f"{'job':<16s} {'before':>8s} {'this':>8s}   compile messages (before, this)")
        for job in jobs:
            b, t = (statistics.median(times[job, tree]) for tree in trees)
            n_b, n_t = messages[job, "before"], messages[job, "this"]
            print(f"{job:<16s} {b:8.2f} {t:8.2f}   {n_b}, {n_t}")


if __name__ == "__main__":
    main()
