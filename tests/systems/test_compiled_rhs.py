"""The shipped systems' compiled right-hand sides against their Python ``rhs``, and divergence.

Each system writes its equations once (``fracsync.systems._equations``); the Python ``rhs``
runs them on numpy floats, the kernel compiled. The kernels are called here directly through
their C address (``ctypes``), so the comparison does not go through the stepper; then the
steppers of both paths, and a diverging Duffing slave.
"""

from __future__ import annotations

import ctypes
import math
import subprocess
import sys

import numpy as np
import pytest

from fracsync import FractionalStepper, SimulationDiverged
from fracsync._jit import jit_available
from fracsync.fde import CompiledRhs
from fracsync.sim import CallableReference, simulate
from fracsync.systems import (
    ChainMaster,
    ChainSlave,
    ChannelMaster,
    ChannelSlave,
    DuffingMaster,
    DuffingSlave,
    LiuSlave,
    WangMaster,
)

needs_numba = pytest.mark.skipif(not jit_available(), reason="numba is not installed")
SHIPPED = [DuffingMaster(), DuffingSlave(), WangMaster(), LiuSlave()]
_P = ctypes.POINTER(ctypes.c_double)
_CFUNC = ctypes.CFUNCTYPE(None, ctypes.c_double, _P, _P, _P, _P, _P)


def _call_kernel(c: CompiledRhs, t: float, x, xd, u) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The C function of a one-block CompiledRhs, called through ctypes."""
    (block,) = c.blocks
    fn = _CFUNC(block.kernel.address)
    x, xd = np.ascontiguousarray(x, float), np.ascontiguousarray(xd, float)
    u = np.ascontiguousarray(np.broadcast_to(u, (max(block.kernel.n_inputs, 1),)), float)
    p, out = np.ascontiguousarray(block.params), np.empty(block.dim)
    fn(t, *(a.ctypes.data_as(_P) for a in (x, xd, u, p, out)))
    return out


@needs_numba
@pytest.mark.parametrize("system", SHIPPED, ids=lambda s: type(s).__name__)
def test_kernels_equal_the_python_rhs_bitwise(system) -> None:  # type: ignore[no-untyped-def]
    c = system.compiled_rhs()
    assert isinstance(c, CompiledRhs) and c.python == system.rhs
    assert (c.dim, c.n_delays) == (system.dim, len(system.delays))
    rng = np.random.default_rng(1)
    d, nu = system.dim, c.n_inputs
    for k in range(2000):
        scale = 10.0 ** rng.uniform(-3, 30 if k % 2 else 3)  # up to far beyond the attractor
        x = rng.standard_normal(d) * scale
        xd = rng.standard_normal((1, d)) * scale
        u = rng.standard_normal(nu) * 100.0 if nu else None
        t = rng.uniform(0.0, 50.0)
        with np.errstate(over="ignore", invalid="ignore"):
            ref = np.asarray(system.rhs(t, x, xd, u), dtype=float)
        got = _call_kernel(c, t, x, xd, 0.0 if u is None else u)
        assert np.array_equal(ref, got, equal_nan=True), (k, ref, got)


@needs_numba
@pytest.mark.parametrize(
    ("slave", "master", "u"),
    [
        (DuffingSlave(), DuffingMaster(), lambda k: math.sin(0.01 * k) * 50.0),
        (LiuSlave(), WangMaster(), lambda k: np.array([1.0, -2.0, 0.5]) * (k // 10)),
    ],
    ids=["example1", "example2"],
)
@pytest.mark.parametrize("memory", ["fast", "exact"])
def test_a_pair_steps_alike_on_both_paths(slave, master, u, memory) -> None:  # type: ignore[no-untyped-def]
    # The pair as simulate stacks it: the compiled stepper equals the numpy one bit for bit.
    from fracsync.fde import stack_rhs
    from fracsync.sim.loop import _couple

    rhs, orders, delays, _ = _couple(slave.rhs, slave, master, slave.dim)
    stacked = stack_rhs(rhs, [slave.compiled_rhs(), master.compiled_rhs()])
    z0 = np.concatenate([slave.x0, master.x0])
    ref, jit = (
        FractionalStepper(stacked, orders, z0, dt=1e-3, delays=delays, memory=memory, use_jit=j)
        for j in (False, True)
    )
    for k in range(2000):
        assert np.array_equal(ref.step(u(k)), jit.step(u(k))), k
    assert np.array_equal(ref.last_derivative, jit.last_derivative)


def _blowup_slave() -> DuffingSlave:
    # a3 < 0: the cubic pushes outwards and the state escapes in finite time; x1^3 passes
    # 1.8e308 (x1 > 5.6e102) before |x| reaches the stepper's 1e150.
    return DuffingSlave(a3=-1.0, x0=(2.0, 0.0))


@pytest.mark.parametrize("jit", [False, pytest.param(True, marks=needs_numba)])
def test_a_diverging_duffing_slave_raises_simulation_diverged(jit: bool) -> None:
    slave = _blowup_slave()
    rhs = slave.compiled_rhs() if jit else slave.rhs
    st = FractionalStepper(rhs, slave.order, slave.x0, dt=1e-3, delays=slave.delays,
                           use_jit=jit)  # fmt: skip
    with pytest.raises(SimulationDiverged) as info, np.errstate(over="ignore", invalid="ignore"):
        for _ in range(100_000):
            st.step(0.0)
    exc = info.value
    assert exc.step == st.n + 1 and exc.time == pytest.approx(exc.step * 1e-3)
    assert exc.step > 100  # it escaped on its own, not at once
    part = exc.partial
    assert part.y.shape == (exc.step, 2) and np.all(np.isfinite(part.y))
    assert np.abs(part.y[-1, 0]) > 1e30  # the last finite sample is already far out


@pytest.mark.reliability(
    tried="a Duffing slave driven past |x1| = 5.6e102 (where Python floats overflow at x1**3)",
    happens="SimulationDiverged with the step, time and partial result, on both paths",
)
@pytest.mark.parametrize("jit", ["0", pytest.param("1", marks=needs_numba)])
def test_a_diverging_duffing_slave_in_the_loop(jit: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # Through simulate (the plant's compiled rhs when jit = 1): SimulationDiverged with the
    # step, the time and the partial result, never an OverflowError.
    monkeypatch.setenv("FRACSYNC_JIT", jit)
    ref = CallableReference(lambda t: np.zeros_like(t))
    with pytest.raises(SimulationDiverged) as info:
        simulate(_blowup_slave(), lambda t, x, y, dqy: (0.0, {}), reference=ref,
                 t_final=100.0, dt=1e-3)  # fmt: skip
    exc = info.value
    assert exc.partial.x.shape[0] == exc.step and np.all(np.isfinite(exc.partial.x))
    assert exc.time == pytest.approx(exc.step * 1e-3)


def test_shipped_systems_compute_in_numpy_floats() -> None:
    # Python floats would raise OverflowError at x1**3 for x1 > 5.6e102.
    s = DuffingSlave()
    x, xd = np.array([1e103, 0.0]), np.zeros((1, 2))
    with np.errstate(over="ignore"):
        dx = s.rhs(0.0, x, xd, 0.0)
        dm = DuffingMaster().rhs(0.0, x, xd)
        dl = LiuSlave().rhs(0.0, np.array([1e200, 1.0, 1e200]), np.zeros((1, 3)), None)
        dw = WangMaster().rhs(0.0, np.ones(3), np.array([[1e200, 1.0, 1.0]]))
    assert dx[1] == -math.inf and dm[1] == -math.inf
    assert dl[1] == -math.inf and dl[2] == math.inf and dw[1] == -math.inf


# -- the generic forms ------------------------------------------------------------------------
def _numba_forms():  # type: ignore[no-untyped-def]
    from numba import njit

    @njit
    def g(t, y, yd):  # type: ignore[no-untyped-def]
        return -y[0] - 0.2 * y[1] + 0.1 * yd[0, 0] + math.cos(t)

    @njit
    def d(t):  # type: ignore[no-untyped-def]
        return 0.3 * math.sin(2.0 * t)

    @njit
    def known(t, x, xd):  # type: ignore[no-untyped-def]
        return -0.5 * x[1]

    @njit
    def F(t, x, xd):  # type: ignore[no-untyped-def]
        return np.array([-x[0] + xd[0, 1], -2.0 * x[1] + x[0] * x[0] * 0.01])

    @njit
    def dv(t):  # type: ignore[no-untyped-def]
        return np.array([0.1 * math.cos(t), -0.2])

    return [
        ChainMaster(g, n=2, delays=(0.01,), x0=(1.0, 0.0), d=d),
        ChainSlave(g, n=2, delays=(0.01,), x0=(0.5, 0.5), d=d, known_part=known),
        ChainSlave(g, n=2, delays=(0.01,), x0=(0.5, 0.5)),
        ChannelMaster(F, dim=2, delays=(0.01,), x0=(1.0, 2.0), d=dv),
        ChannelSlave(F, dim=2, delays=(0.01,), x0=(1.0, 2.0), d=dv, known_part=F),
    ]


@needs_numba
def test_generic_forms_compile_numba_functions_and_agree() -> None:
    for system in _numba_forms():
        c = system.compiled_rhs()
        assert c is not None, system
        assert c is not None and system.compiled_rhs().blocks[0].kernel is c.blocks[0].kernel
        ref, jit = (
            FractionalStepper(c, system.order, system.x0, dt=1e-3, delays=system.delays,
                              use_jit=j)
            for j in (False, True)
        )  # fmt: skip
        for k in range(300):
            u = None if c.n_inputs == 0 else 0.5 * (k // 7)
            assert np.array_equal(ref.step(u), jit.step(u)), (system, k)


def test_generic_forms_with_python_functions_have_no_compiled_rhs() -> None:
    assert ChainSlave(lambda t, x, xd: -x[0]).compiled_rhs() is None
    assert ChannelMaster(lambda t, x, xd: -x, dim=2).compiled_rhs() is None


def test_without_numba_no_system_has_a_compiled_rhs_and_the_loop_runs() -> None:
    code = (
        "import numpy as np\n"
        "from fracsync.systems import DuffingSlave, DuffingMaster, LiuSlave\n"
        "from fracsync.sim import simulate\n"
        "assert DuffingSlave().compiled_rhs() is None and LiuSlave().compiled_rhs() is None\n"
        "r = simulate(DuffingSlave(), lambda t, x, y, dqy: (0.0, {}), master=DuffingMaster(),"
        " t_final=0.1, dt=1e-3)\n"
        "print(r.x[-1].tolist())\n"
    )
    env = {"FRACSYNC_NO_JIT": "1", "PATH": ""}
    import os

    env["PYTHONPATH"] = os.environ.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    here = simulate(
        DuffingSlave(), lambda t, x, y, dqy: (0.0, {}), master=DuffingMaster(), t_final=0.1,
        dt=1e-3,
    )  # fmt: skip
    assert eval(out.stdout.strip()) == here.x[-1].tolist()  # the same numbers with numba


@needs_numba
def test_a_pickled_fused_stepper_of_a_shipped_system_continues_alike() -> None:
    # The kernel is pickled by name and compiled (loaded) again; the tables are remade.
    import pickle

    s = DuffingSlave()
    st = FractionalStepper(s.compiled_rhs(), s.order, s.x0, dt=1e-3, delays=s.delays,
                           memory="fast", use_jit=True)  # fmt: skip
    for k in range(100):
        st.step(float(k // 10))
    c = pickle.loads(pickle.dumps(st))
    assert c._fused and np.array_equal(c.y, st.y)
    for k in range(100, 300):
        assert np.array_equal(c.step(float(k // 10)), st.step(float(k // 10)))
    assert np.array_equal(c.derivative(29.0), st.derivative(29.0))
