"""The switch between the numpy path and the compiled kernels (``fracsync._jit``).

Run in fresh interpreters: the switch is read from the environment once per process.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

_PROBE = """
import json
from fracsync._jit import jit_available, jit_default
from fracsync.fuzzy import RLS, RNT2FNN
from fracsync.fuzzy import _kernels
from fracsync.control import ControllerConfig
from fracsync.control.parts import build_psi_network
from fracsync.control.predictor.printed import PredictiveController
import os


def objects():
    nmpc = PredictiveController(build_psi_network(ControllerConfig()), Np=4)
    return [RLS(2).use_jit, RNT2FNN([[0.0, 1.0]], (0.5, 1.0)).use_jit, nmpc.use_jit,
            nmpc._rollout.use_jit, nmpc.learner.use_jit, nmpc.model.use_jit]


default = objects()
os.environ["FRACSYNC_JIT"] = "0"  # jit_default reads it on every call
try:
    RLS(2, use_jit=True)
    forced = True
except ValueError:
    forced = False
print(json.dumps({
    "available": jit_available(),
    "default": jit_default(),
    "plain": _kernels.zeta_one is _kernels.zeta_one.py_func,
    "objects": default,
    "opted_out": objects(),
    "forced": forced,
}))
"""


def _probe(**env: str) -> dict[str, object]:
    import json

    full = {k: v for k, v in os.environ.items() if not k.startswith("FRACSYNC_")}
    full.update(env)
    out = subprocess.run(
        [sys.executable, "-c", _PROBE], env=full, capture_output=True, text=True, check=True
    )
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def test_no_jit_gives_the_numpy_path_even_when_opted_in() -> None:
    got = _probe(FRACSYNC_NO_JIT="1")
    assert got["available"] is False and got["default"] is False
    assert got["plain"] is True  # the kernels are the undecorated Python functions
    assert got["objects"] == got["opted_out"] == [False] * 6
    assert got["forced"] is False  # use_jit=True is refused, not silently ignored


def test_the_kernels_are_on_when_available_and_opt_out() -> None:
    pytest.importorskip("numba")
    got = _probe()
    assert got["available"] is True and got["plain"] is False
    assert got["objects"] == [True] * 6  # numba installed: the compiled path by default
    assert got["default"] is False and got["opted_out"] == [False] * 6  # FRACSYNC_JIT=0
    assert got["forced"] is True


_NO_NUMBA = """
import sys, warnings
sys.modules["numba"] = None  # as on an interpreter without numba wheels: import fails
warnings.simplefilter("always")
with warnings.catch_warnings(record=True) as caught:
    from fracsync import solve
    sol = solve(lambda t, y, yd: -y, 0.5, [1.0], t_final=0.01, dt=1e-3)
    from fracsync.fuzzy import RLS
    RLS(2)
msgs = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
print(len(msgs), msgs[0] if msgs else "")
"""


def test_without_numba_one_warning_and_the_numpy_path() -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FRACSYNC_")}
    out = subprocess.run(
        [sys.executable, "-c", _NO_NUMBA], env=env, capture_output=True, text=True, check=True
    )
    count, _, message = out.stdout.strip().partition(" ")
    assert count == "1", out.stdout + out.stderr  # once per process, not per kernel
    assert "numba is not installed" in message and "numpy path" in message


_COMPILE = """
import numpy as np
from fracsync import _jit
from fracsync.fde.integrator import HeldInputIntegrator
from fracsync.systems import DuffingSlave
integ = HeldInputIntegrator(0.9, np.zeros(2), dt=1e-3, memory="fast", use_jit=True)
integ.step_scaled(np.ones(2), 1.0)
DuffingSlave().compiled_rhs().blocks[0].kernel.address  # a C kernel too
print("done", _jit.compiles())
"""


def test_a_cold_cache_is_announced_once_and_a_warm_one_not_at_all(tmp_path) -> None:  # type: ignore[no-untyped-def]
    pytest.importorskip("numba")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("FRACSYNC_", "NUMBA_"))}
    env["NUMBA_CACHE_DIR"] = str(tmp_path)

    def run(**extra: str) -> str:
        out = subprocess.run([sys.executable, "-c", _COMPILE], env={**env, **extra},
                             capture_output=True, text=True, check=True)  # fmt: skip
        assert out.stdout.startswith("done")
        return out.stderr

    cold = run()
    assert cold.count("fracsync: compiling kernels (first run on this machine)") == 1, cold
    assert "cached afterwards" in cold
    # and, once, how long it took (at exit here), a real duration
    (line,) = [ln for ln in cold.splitlines() if "kernels compiled in" in ln]
    assert 0.0 < float(line.split(" in ")[1].removesuffix(" s")) < 600.0, line
    assert "compiling kernels" not in run()  # the kernels now load from the cache
    quiet_dir = tmp_path / "quiet"
    assert "compiling" not in run(NUMBA_CACHE_DIR=str(quiet_dir), FRACSYNC_QUIET_JIT="1")


def test_the_cache_key_covers_every_file_with_kernels(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from fracsync._jit import kernel_files_stamp

    (tmp_path / "sub").mkdir()
    (tmp_path / "a.py").write_text("@njit\ndef f(): pass\n")
    (tmp_path / "b.py").write_text("def g(): pass\n")
    (tmp_path / "sub" / "c.py").write_text("h = jitable(lambda: 0)\n")
    (tmp_path / "d.txt").write_text("njit\n")
    stamp = kernel_files_stamp(str(tmp_path))
    assert [s[0] for s in stamp] == ["a.py", os.path.join("sub", "c.py")]
    os.utime(tmp_path / "sub" / "c.py", (1.0, 1.0))  # a helper's file is edited
    assert kernel_files_stamp(str(tmp_path)) != stamp
    # the package's own: the kernels' files and the files whose code they compile in
    names = {s[0] for s in kernel_files_stamp()}
    for f in ("control/_kernels.py", "fde/_kernels.py", "fuzzy/_kernels.py"):
        assert f.replace("/", os.sep) in names
    assert "sim/loop.py".replace("/", os.sep) not in names


def test_a_kernel_recompiles_when_another_kernel_file_changes(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # numba alone keys a kernel's cache on its own file: controller_law, which compiles in
    # held_fast_step from fde/_kernels.py, would keep stale machine code after an edit there.
    pytest.importorskip("numba")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("FRACSYNC_", "NUMBA_"))}
    env["NUMBA_CACHE_DIR"] = str(tmp_path)
    edited = "import fracsync._jit as j\nj._KERNEL_FILES = (('fde/_kernels.py', 1.0, 1),)\n"

    def run(prefix: str = "") -> str:
        out = subprocess.run([sys.executable, "-c", prefix + _COMPILE], env=env,
                             capture_output=True, text=True, check=True)  # fmt: skip
        assert out.stdout.startswith("done")
        return out.stderr

    assert "compiling kernels" in run()
    assert "compiling kernels" not in run()  # warm
    assert "compiling kernels" in run(edited)  # another stamp: the cached code is not used
    assert "compiling kernels" not in run(edited)


def test_processes_starting_together_on_a_cold_cache_compile_each_kernel_once(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # Two processes at once on a cold cache: the compile lock makes one wait for a kernel the
    # other compiles and load it, so between them they compile what one process alone does
    # (they may share the work, each announcing its part; a pool's driver fills the cache
    # before its workers start, so they announce nothing: tests/experiments/test_warmup.py).
    pytest.importorskip("numba")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("FRACSYNC_", "NUMBA_"))}
    cmd = [sys.executable, "-c", _COMPILE]
    pipes = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True}
    alone = subprocess.run(
        cmd, env={**env, "NUMBA_CACHE_DIR": str(tmp_path / "alone")}, timeout=300, **pipes
    )
    assert alone.returncode == 0, alone.stderr
    n_alone = int(alone.stdout.split()[1])
    assert n_alone > 0 and alone.stderr.count("compiling kernels") == 1
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "together")
    procs = [subprocess.Popen(cmd, env=env, **pipes) for _ in range(2)]  # type: ignore[call-overload]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    counts = [int(out.split()[1]) for out, _ in outs]
    assert sum(counts) == n_alone, (counts, n_alone)  # no kernel compiled twice
    stderr = "".join(err for _, err in outs)
    assert 1 <= stderr.count("compiling kernels") <= 2, stderr
    assert stderr.count("compiling kernels") == sum(c > 0 for c in counts), stderr
    assert (tmp_path / "together" / "fracsync-compile.lock").exists()
