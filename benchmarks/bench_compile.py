"""First-run compile time of the kernels, with a cold and a warm numba cache (issue 14).

Run: ``python benchmarks/bench_compile.py [--examples example1 example3] [--src SRC]``.

For each example a fresh interpreter runs 10 samples of its closed loop with
``NUMBA_CACHE_DIR`` pointing at an empty directory (every kernel compiles), then another
fresh interpreter does the same with that directory kept (every kernel loads from the
cache). Printed: wall and CPU seconds of each process from its start (imports included),
and for the cold one the CPU seconds numba spent compiling, per module and for the ten
most expensive kernels (from numba's ``numba:compile`` events; the lazily built C kernels of
the systems are timed around their build), and the estimate the first-run message prints
(``fracsync._jit.COMPILE_SECONDS``). ``--src`` times another checkout's ``fracsync``.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def _worker(name: str) -> None:
    w0, c0 = time.perf_counter(), time.process_time()
    from numba.core import event

    per: dict[str, float] = collections.defaultdict(float)
    stack: list[list[Any]] = []

    class Timer(event.Listener):  # exclusive CPU time per kernel
        def on_start(self, ev: Any) -> None:
            stack.append([ev.data["dispatcher"].py_func, time.process_time()])

        def on_end(self, ev: Any) -> None:
            fn, start = stack.pop()
            spent = time.process_time() - start
            per[f"{fn.__module__}.{fn.__qualname__}"] += spent
            if stack:
                stack[-1][1] += spent

    event.register("numba:compile", Timer())
    try:  # the C kernels of the systems are cfuncs: no event; time their build
        from fracsync.fde import compiled

        build = compiled.RhsKernel.cfunc

        def timed(self: Any) -> Any:
            if self._cfunc is not None:
                return self._cfunc
            t = time.process_time()
            out = build(self)
            per[f"{getattr(self.source, '__module__', '?')}.{self.name} (cfunc)"] += (
                time.process_time() - t
            )
            return out

        compiled.RhsKernel.cfunc = timed  # type: ignore[method-assign]
    except ImportError:  # an older checkout
        pass
    from fracsync.experiments.closedloop import example_config, run_closed_loop

    cfg = example_config(name)
    cfg["run"]["t_final"] = 10 * float(cfg["run"].get("dt", 1e-3))
    run_closed_loop(cfg)
    from fracsync import _jit

    out = {"wall": time.perf_counter() - w0, "cpu": time.process_time() - c0, "kernels": per,
           "announced": getattr(_jit, "COMPILE_SECONDS", None)}  # fmt: skip
    print(json.dumps(out))


def _run(src: Path, name: str, cache: str) -> dict[str, Any]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("FRACSYNC_", "NUMBA_"))}
    env.update(PYTHONPATH=str(src), NUMBA_CACHE_DIR=cache, FRACSYNC_QUIET_JIT="1")
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--worker", name],
        env=env,
        cwd=tempfile.gettempdir(),
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        raise SystemExit(f"worker {name} failed:\n{proc.stderr}")
    return dict(json.loads(proc.stdout.strip().splitlines()[-1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--examples", nargs="+", default=["example1", "example3"])
    ap.add_argument("--src", type=Path, default=ROOT / "src")
    args = ap.parse_args()
    if args.worker:
        _worker(args.worker)
        return
    for name in args.examples:
        with tempfile.TemporaryDirectory() as cache:
            cold = _run(args.src, name, cache)
            warm = _run(args.src, name, cache)
        kernels: dict[str, float] = cold["kernels"]
        total = sum(kernels.values())
        print(f"\n{name} ({args.src}): 10 samples in a fresh interpreter")
        print(f"  cold cache: {cold['wall']:.1f} s wall, {cold['cpu']:.1f} s CPU "
              f"(compiling {total:.1f} s CPU)")  # fmt: skip
        print(f"  warm cache: {warm['wall']:.1f} s wall, {warm['cpu']:.1f} s CPU "
              f"(compiling {sum(warm['kernels'].values()):.1f} s CPU)")  # fmt: skip
        if cold.get("announced") is not None:
            print(f"  the first-run message says: about {cold['announced']} s")
        by_module: dict[str, float] = collections.defaultdict(float)
        for key, spent in kernels.items():
            by_module[key.split(" (")[0].rsplit(".", 1)[0]] += spent
        for mod, spent in sorted(by_module.items(), key=lambda kv: -kv[1]):
            if spent >= 0.05:
                print(f"    {spent:6.2f} s  {mod}")
        print("  most expensive kernels:")
        for key, spent in sorted(kernels.items(), key=lambda kv: -kv[1])[:10]:
            print(f"    {spent:6.2f} s  {key}")


if __name__ == "__main__":
    main()
