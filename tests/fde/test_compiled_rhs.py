"""A compiled right-hand side (``CompiledRhs``): the fused step against the numpy path.

The fused step calls the compiled rhs through its C address and does every other operation
of the numpy path in its order, the lag sums staying with the memory's BLAS product; with an
rhs whose compiled and interpreted forms agree (products written as products, no ``x**2``),
the two paths must give the same trajectory bit for bit: every comparison is ``array_equal``.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from fracsync import FractionalStepper, SimulationDiverged, TimeVaryingDelay, solve
from fracsync._jit import jit_available
from fracsync.fde import CompiledRhs, compile_rhs, stack_rhs
from fracsync.fde.compiled import RhsBlock, single_rhs

from ._fde_helpers import assert_same_state, diverge_alike, inputs

pytestmark = pytest.mark.skipif(not jit_available(), reason="numba is not installed")


def _pair(t, x, xd, u, p, dx):  # type: ignore[no-untyped-def]
    """A 4-state Duffing pair with delayed terms and two inputs (on x2 and on y2)."""
    y1, y2, x1, x2 = x[0], x[1], x[2], x[3]
    cos = math.cos(p[0] * t)
    fm = -(y1 * y1 * y1) / 6.25 - y1 - 0.1 * y2 + 0.025 * xd[0, 0] + 62.5 * cos
    fs = -2.2 / 6.25 * (x1 * x1 * x1) - 2.2 / 1.8 * x1 - 0.1 * x2 + 0.022 * xd[-1, 2] + 55.0 * cos
    dx[0] = y2
    dx[1] = fm + u[1]
    dx[2] = x2
    dx[3] = fs - 900.0 * (x1 - y1) - 30.0 * (x2 - y2) + u[0]


def _decay(t, x, xd, u, p, dx):  # type: ignore[no-untyped-def]
    """A block of 2 states: relaxation towards a delayed state, driven by u[0]."""
    dx[0] = -p[0] * x[0] + 0.5 * xd[0, 1] + u[0]
    dx[1] = -x[1] + x[0] * x[0] * 0.01


def _lagged(t, x, xd, u, p, dx):  # type: ignore[no-untyped-def]
    """A block of 2 states without input, reading two delay rows."""
    dx[0] = -p[0] * x[0] + 0.5 * xd[0, 1] - 0.25 * xd[1, 0]
    dx[1] = -x[1] + x[0] * x[0] * 0.01


PAIR = compile_rhs(_pair, dim=4, params=[1.29], n_delays=1, n_inputs=2)
Y0 = [0.3, 0.0, 1.0, -1.0]
CASES = {
    "on-grid delay": {"delays": [0.01]},
    "off-grid delay": {"delays": [0.0137]},
    "time-varying delay": {
        "delays": [TimeVaryingDelay(lambda t: 0.002 + 0.01 * (1 + math.sin(9 * t)) / 2, 0.012)]
    },
    "history function": {"delays": [0.005], "history": lambda s: [0.3 + s, 0.0, 1.0, -1.0 + s]},
    "multi-order": {"order": [0.9, 0.7, 0.98, 0.6], "delays": [0.002]},
    "order one": {"order": 1.0, "delays": [0.002]},
    "PE(CE)^2": {"corrector_iterations": 2, "delays": [0.001]},
    "keep every 3": {"keep_every": 3, "delays": [0.004]},
}


def _steppers(case: dict, memory: str, rhs: CompiledRhs = PAIR) -> list[FractionalStepper]:
    kw = dict(case)
    order = kw.pop("order", 0.92)
    return [
        FractionalStepper(rhs, order, Y0, dt=1e-3, memory=memory, use_jit=jit, **kw)
        for jit in (False, True)
    ]


@pytest.mark.parametrize("memory", ["fast", "exact"])
@pytest.mark.parametrize("case", list(CASES))
def test_fused_step_equals_numpy_bitwise(case: str, memory: str) -> None:
    ref, jit = _steppers(CASES[case], memory)
    assert not ref.use_jit and jit.use_jit and jit._fused
    for k, u in enumerate(inputs(300, dicts=False)):
        assert np.array_equal(ref.step(u), jit.step(u)), k
        if k % 37 == 0:
            assert_same_state(ref, jit)
            for probe in (u, 1.5, None, [0.0, 2.0]):
                assert np.array_equal(ref.derivative(probe), jit.derivative(probe))
    assert_same_state(ref, jit)
    tr, tj = ref.trajectory, jit.trajectory
    assert np.array_equal(tr.t, tj.t) and np.array_equal(tr.y, tj.y)


def test_fused_step_long_run_and_advance() -> None:
    # 5000 steps: many folds of the fast memory, the delay ring wrapped often; advance()
    # is step() without the returned copy.
    ref, jit = _steppers({"delays": [1e-3]}, "fast")
    for k in range(5000):
        u = float(k // 10)
        ref.step(u)
        jit.advance(u)
    assert_same_state(ref, jit)
    y, f = jit.current()
    assert np.array_equal(y, ref.y) and np.array_equal(f, ref.last_derivative)


def test_the_fused_step_runs_the_compiled_rhs_not_the_python_one() -> None:
    # A reference that disagrees with the kernel: the compiled path must follow the kernel.
    def wrong(t, y, yd, u):  # type: ignore[no-untyped-def]
        return np.zeros(4)

    rhs = compile_rhs(_pair, dim=4, params=[1.29], n_delays=1, n_inputs=2, python=wrong)
    ref, jit = _steppers({"delays": [0.002]}, "fast", rhs)
    for _ in range(20):
        ref.step(0.0)
        jit.step(0.0)
    assert np.array_equal(ref.y, Y0) and not np.array_equal(jit.y, Y0)


def test_stacked_blocks_equal_one_kernel_of_the_whole_system() -> None:
    # Two blocks at offsets 0 and 2 with their own delay rows, against the same system as one
    # Python reference; and the fused step of the stack against its numpy path.
    a = compile_rhs(_decay, dim=2, params=[2.0], n_delays=1, n_inputs=1)
    b = compile_rhs(_lagged, dim=2, params=[0.5], n_delays=2, n_inputs=0)

    def whole(t, z, zd, u):  # type: ignore[no-untyped-def]
        out = np.empty(4)
        out[:2] = a.python(t, z[:2], zd[:1, :2], u)
        out[2:] = b.python(t, z[2:], zd[1:, 2:], None)
        return out

    stacked = stack_rhs(whole, [a, b])
    assert [blk.offset for blk in stacked.blocks] == [0, 2]
    assert [blk.delay_offset for blk in stacked.blocks] == [0, 1]
    assert stacked.n_inputs == 1 and stacked.n_delays == 3 and stacked.dim == 4
    steppers = [
        FractionalStepper(stacked, 0.8, [1.0, 0.5, -1.0, 2.0], dt=1e-2,
                          delays=[0.02, 0.03, 0.05], use_jit=jit)
        for jit in (False, True)
    ]  # fmt: skip
    for k in range(300):
        u = math.sin(0.1 * k)
        assert np.array_equal(steppers[0].step(u), steppers[1].step(u))
    assert_same_state(*steppers)


def test_solve_takes_a_compiled_rhs(monkeypatch: pytest.MonkeyPatch) -> None:
    kw = {"t_final": 1.0, "dt": 1e-3, "delays": [1e-3], "memory": "fast"}
    compiled = solve(PAIR, 0.98, Y0, **kw)
    monkeypatch.setenv("FRACSYNC_JIT", "0")
    reference = solve(PAIR, 0.98, Y0, **kw)
    assert np.array_equal(compiled.y, reference.y)
    assert compiled.y.shape == (1001, 4)


@pytest.mark.parametrize("memory", ["fast", "exact"])
def test_fused_step_diverges_like_numpy(memory: str) -> None:
    def blowup(t, x, xd, u, p, dx):  # type: ignore[no-untyped-def]
        dx[0] = x[0] * x[0] + 1.0
        dx[1] = -x[1] + xd[0, 0]

    rhs = compile_rhs(blowup, dim=2, n_delays=1)
    st0, st1 = diverge_alike(
        lambda jit: FractionalStepper(
            rhs, 0.8, [1.0, 0.0], dt=0.01, delays=[0.02], memory=memory, use_jit=jit
        )
    )
    assert_same_state(st0, st1)


def test_a_nan_input_diverges_and_is_never_held() -> None:
    ref, jit = _steppers({"delays": [0.002]}, "fast")
    for st in (ref, jit):
        st.step([0.0, 0.0])
        with pytest.raises(SimulationDiverged):
            st.step([math.nan, 0.0])
        assert st.n == 1
    assert_same_state(ref, jit)


def test_copies_of_a_fused_stepper_continue_like_the_original() -> None:
    # deepcopy (the kernel addresses are this process's: the copy makes its tables again)
    st = _steppers({"delays": [0.002]}, "fast")[1]
    for k in range(70):
        st.step(float(k // 5))
    c = copy.deepcopy(st)
    assert_same_state(st, c)
    for k in range(70, 170):
        assert np.array_equal(st.step(float(k // 5)), c.step(float(k // 5)))
    c.step(5.0)
    assert c.n == st.n + 1


def test_bad_inputs_and_sizes_are_refused_with_a_message() -> None:
    st = _steppers({"delays": [0.002]}, "fast")[1]
    with pytest.raises(ValueError, match="u must be None, a number or 2 numbers"):
        st.step([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="u must be"):
        st.step({"k": 1.0})
    assert st.n == 0
    with pytest.raises(ValueError, match="compiled for 4 states and 1 delays"):
        FractionalStepper(PAIR, 0.9, [1.0, 2.0], dt=0.01, delays=[0.01])
    with pytest.raises(ValueError, match="compiled for 4 states and 1 delays"):
        FractionalStepper(PAIR, 0.9, Y0, dt=0.01)
    with pytest.raises(ValueError, match="params must be a sequence of finite numbers"):
        compile_rhs(_decay, dim=2, params=[math.inf])
    with pytest.raises(ValueError, match="dim must be an integer >= 1"):
        compile_rhs(_decay, dim=0)
    k = PAIR.blocks[0].kernel
    with pytest.raises(ValueError, match="params must be 1 float64 values"):
        CompiledRhs(PAIR.python, [RhsBlock(k, np.zeros(3))], dim=4, n_delays=1)
    with pytest.raises(ValueError, match="cover every state exactly once"):
        CompiledRhs(PAIR.python, [RhsBlock(k, np.zeros(1))] * 2, dim=8, n_delays=1)
    with pytest.raises(ValueError, match="beyond"):
        CompiledRhs(PAIR.python, [RhsBlock(k, np.zeros(1), offset=2)], dim=4, n_delays=1)
    with pytest.raises(ValueError, match="at least one block"):
        CompiledRhs(PAIR.python, [], dim=4, n_delays=1)


def test_a_block_that_takes_no_input_reads_zeros() -> None:
    # PAIR's kernel reads u[0] and u[1]; as a block without input it gets zeros, whatever u.
    blk = PAIR.blocks[0]
    rhs = single_rhs(lambda t, y, yd, u: PAIR.python(t, y, yd, None), blk.kernel, blk.params,
                     takes_input=False)  # fmt: skip
    assert rhs.n_inputs == 0
    a = FractionalStepper(rhs, 0.9, Y0, dt=1e-3, delays=[1e-3], use_jit=True)
    b = FractionalStepper(PAIR, 0.9, Y0, dt=1e-3, delays=[1e-3], use_jit=True)
    for k in range(50):
        a.step(float(k))
        b.step(None)
    assert np.array_equal(a.y, b.y)


def test_no_delays() -> None:
    def relax(t, x, xd, u, p, dx):  # type: ignore[no-untyped-def]
        dx[0] = -p[0] * x[0] + math.cos(t) + u[0]

    rhs = compile_rhs(relax, dim=1, params=[2.0], n_inputs=1)
    ref, jit = (FractionalStepper(rhs, 0.7, [1.0], dt=1e-2, use_jit=j) for j in (False, True))
    for k in range(200):
        assert np.array_equal(ref.step(0.1 * (k // 9)), jit.step(0.1 * (k // 9)))
