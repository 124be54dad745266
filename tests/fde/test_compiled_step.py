"""The stepper's compiled step (``use_jit=True``) against its numpy path, which is the reference.

The kernels only fuse element-wise work and leave the lag sums to the memories, so the two
paths must agree bit for bit: every comparison here is ``array_equal``.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from fracsync import FractionalStepper, SimulationDiverged, TimeVaryingDelay, solve
from fracsync._jit import jit_available
from fracsync.fde.fastmemory import FastMemory

from ._fde_helpers import assert_same_state, diverge_alike, inputs

pytestmark = pytest.mark.skipif(not jit_available(), reason="numba is not installed")


def _pair(t, y, yd, u):
    """A 4-state Duffing pair with a delayed term and a held input (as in bench_memory)."""
    y1, y2, x1, x2 = y.tolist()
    a, c = (float(yd[0, 0]), float(yd[-1, 2])) if yd.shape[0] else (y1, x1)
    cos = math.cos(1.29 * t)
    fm = -(y1**3) / 6.25 - y1 - 0.1 * y2 + 0.025 * a + 62.5 * cos
    fs = -2.2 / 6.25 * x1**3 - 2.2 / 1.8 * x1 - 0.1 * x2 + 0.022 * c + 55.0 * cos
    v = 0.0 if u is None else float(u["k"]) if isinstance(u, dict) else float(np.sum(u))
    return np.array([y2, fm, x2, fs - 900.0 * (x1 - y1) - 30.0 * (x2 - y2) + v])


Y0 = [0.3, 0.0, 1.0, -1.0]
CASES = {
    "no delay": {},
    "on-grid delay": {"delays": [0.01]},
    "two on-grid delays": {"delays": [0.01, 0.003]},
    "off-grid delay": {"delays": [0.0137]},
    "time-varying delay": {
        "delays": [TimeVaryingDelay(lambda t: 0.002 + 0.01 * (1 + math.sin(9 * t)) / 2, 0.012)]
    },
    "bare callable delay": {"delays": [lambda t: 0.004 + 0.002 * math.cos(t)]},
    "history function": {"delays": [0.005], "history": lambda s: [0.3 + s, 0.0, 1.0, -1.0 + s]},
    "multi-order": {"order": [0.9, 0.7, 0.98, 0.6], "delays": [0.002]},
    "order one": {"order": 1.0, "delays": [0.002]},
    "mixed with order one": {"order": [1.0, 0.8, 1.0, 0.95], "delays": [0.003]},
    "PE(CE)^2": {"corrector_iterations": 2, "delays": [0.001]},
    "keep every 3": {"keep_every": 3, "delays": [0.004]},
}


def _pair_of(case: dict, memory: str):
    kw = dict(case)
    order = kw.pop("order", 0.92)
    return [
        FractionalStepper(_pair, order, Y0, dt=1e-3, memory=memory, use_jit=jit, **kw)
        for jit in (False, True)
    ]


@pytest.mark.parametrize("memory", ["fast", "exact"])
@pytest.mark.parametrize("case", list(CASES))
def test_compiled_step_equals_numpy_bitwise(case: str, memory: str) -> None:
    ref, jit = _pair_of(CASES[case], memory)
    assert not ref.use_jit and jit.use_jit
    for k, u in enumerate(inputs(300)):
        a, b = ref.step(u), jit.step(u)
        assert np.array_equal(a, b), k
        if k % 37 == 0:
            assert_same_state(ref, jit)
            for probe in (u, 1.5, None):
                assert np.array_equal(ref.derivative(probe), jit.derivative(probe))
    assert_same_state(ref, jit)
    tr, tj = ref.trajectory, jit.trajectory
    assert np.array_equal(tr.t, tj.t) and np.array_equal(tr.y, tj.y)
    b.fill(np.nan)  # the returned state is the caller's copy
    assert np.all(np.isfinite(jit.y))


def test_compiled_step_long_run_crosses_many_folds() -> None:
    # 5000 steps: about 150 folds of the fast memory's window, the delay ring wrapped often.
    ref, jit = (
        FractionalStepper(_pair, 0.98, Y0, dt=1e-3, delays=[1e-3], memory="fast", use_jit=j)
        for j in (False, True)
    )
    for _ in range(5000):
        ref.step(None)
        jit.step(None)
    assert_same_state(ref, jit)
    assert np.array_equal(ref.trajectory.y, jit.trajectory.y)
    assert jit._memory._n == 5000 // 32 * 32  # counted up to the last fold


def test_solve_with_and_without_jit_env(monkeypatch: pytest.MonkeyPatch) -> None:
    def rhs(t, y, yd):
        return _pair(t, y, yd, None)

    kw = {"t_final": 2.0, "dt": 1e-3, "delays": [1e-3], "memory": "fast", "keep_every": 1}
    compiled = solve(rhs, 0.98, Y0, **kw)
    monkeypatch.setenv("FRACSYNC_JIT", "0")
    reference = solve(rhs, 0.98, Y0, **kw)
    assert np.array_equal(compiled.y, reference.y)


@pytest.mark.parametrize("memory", ["fast", "exact"])
def test_compiled_step_diverges_like_numpy(memory: str) -> None:
    def blowup(t, y, yd, u):
        return np.array([y[0] * y[0] + 1.0, -y[1] + yd[0, 0]])

    st0, st1 = diverge_alike(
        lambda jit: FractionalStepper(
            blowup, 0.8, [1.0, 0.0], dt=0.01, delays=[0.02], memory=memory, use_jit=jit
        )
    )
    assert_same_state(st0, st1)


def test_compiled_step_non_finite_rhs_at_the_new_sample() -> None:
    # The state is finite, the rhs at it is not: rejected, '(rhs)' in the message.
    calls = [0]

    def rhs(t, y, yd, u):
        calls[0] += 1  # calls 1-3 in step 1, then 2k and 2k + 1: 13 is step 6's last
        return np.array([math.nan if calls[0] == 13 else -y[0]])

    for jit in (False, True):
        calls[0] = 0
        st = FractionalStepper(rhs, 0.7, [1.0], dt=0.01, use_jit=jit)
        with pytest.raises(SimulationDiverged, match=r"\(rhs\)") as info:
            for _ in range(100):
                st.step()
        assert info.value.step == 6 and st.n == 5


def test_rhs_that_reuses_its_output_buffer_or_returns_its_argument() -> None:
    buf = np.empty(2)

    def reuse(t, y, yd, u):
        buf[0] = -y[0] + yd[0, 1]
        buf[1] = -0.5 * y[1] + u
        return buf

    def identity(t, y, yd, u):
        return y  # the stepper's own buffer: it must not be kept either

    for rhs in (reuse, identity):
        ref, jit = (
            FractionalStepper(rhs, [0.8, 0.6], [1.0, 2.0], dt=0.01, delays=[0.02], use_jit=j)
            for j in (False, True)
        )
        for k in range(200):
            u = float(k // 10)
            assert np.array_equal(ref.step(u), jit.step(u))
        assert_same_state(ref, jit)


@pytest.mark.parametrize(
    "ret",
    [
        lambda y: [-y[0], -y[1]],  # a list
        lambda y: (-y).reshape(1, 2),  # (1, d), squeezed
        lambda y: np.array([-1, 2]),  # integers
        lambda y: (-y)[::1].astype(np.float32),  # another dtype
        lambda y: np.stack([-y, y], axis=1)[:, 0],  # strided float64 (d,)
    ],
)
def test_rhs_return_types_are_accepted_like_numpy(ret) -> None:
    ref, jit = (
        FractionalStepper(lambda t, y, yd, u: ret(y), 0.9, [1.0, 2.0], dt=0.01, use_jit=j)
        for j in (False, True)
    )
    for _ in range(50):
        assert np.array_equal(ref.step(), jit.step())


def test_rhs_errors_leave_the_compiled_stepper_unchanged() -> None:
    calls = {"countdown": 0}

    def rhs(t, y, yd, u):
        if calls["countdown"] > 0:
            calls["countdown"] -= 1
            if calls["countdown"] == 0:
                raise RuntimeError("boom")
        return -y + 0.1 * yd[0] + u

    ref = FractionalStepper(rhs, 0.9, [1.0, 2.0], dt=0.01, delays=[0.01], use_jit=False)
    jit = FractionalStepper(rhs, 0.9, [1.0, 2.0], dt=0.01, delays=[0.01], use_jit=True)
    for k in range(60):
        u = float(k // 2)
        ref.step(u)
        if k in (30, 40, 50):  # the rhs fails at its 1st, 2nd or 3rd call of the step
            calls["countdown"] = (k - 20) // 10
            with pytest.raises(RuntimeError):
                jit.step(u)
            assert jit.n == k
        jit.step(u)
    assert_same_state(ref, jit)
    for bad in (lambda y: [1.0], lambda y: None):  # and a wrong shape: the numpy message
        st = FractionalStepper(lambda t, y, yd, u, b=bad: b(y), 0.9, [1.0, 2.0], dt=0.01)
        with pytest.raises(ValueError, match="rhs must return"):
            st.step()
        assert st.n == 0


def test_fast_memory_appended_up_to_n_equals_append() -> None:
    # What the compiled path does: write the ring slots, count them at multiples of W.
    q, dt, w = 0.8, 0.01, 4
    rng = np.random.default_rng(5)
    a = FastMemory(np.array([q, q]), dt, window=w, horizon=50)
    b = FastMemory(np.array([q, q]), dt, window=w, horizon=50)
    view = b.kernel_view()
    state = view.state
    assert view.ring == 2 * w and view.window == w and view.horizon == 50
    assert np.array_equal(view.flat, state.reshape(-1, 2)) and view.flat.base is not None
    caught = []
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        for n in range(60):
            fp, fm = rng.normal(size=2), rng.normal(size=2)
            if n % w == 0:
                assert np.array_equal(a.history(n)[1], b.history(n)[1])
            a.append(fp, fm)
            state[0, n % (2 * w)], state[1, n % (2 * w)] = fp, fm
            if (n + 1) % w == 0 or n + 1 == 50:
                b.appended(n + 1)
            caught.append(len(rec))
    assert caught[48] == 0 and caught[49] == 2  # both warn when interval 50 is counted
    assert FastMemory(np.array([q, 0.5]), dt).kernel_view() is None


def test_fast_memory_move_state_keeps_working_in_the_new_buffer() -> None:
    rng = np.random.default_rng(9)
    a = FastMemory(np.array([0.7, 0.7, 0.7]), 1e-2, window=4)
    b = FastMemory(np.array([0.7, 0.7, 0.7]), 1e-2, window=4)
    for _ in range(10):
        f = rng.normal(size=3)
        a.append(f, -f)
        b.append(f, -f)
    state = b.kernel_view().state
    work = np.full((5 + state.shape[0] * state.shape[1], 3), np.nan)
    dst = work[5:].reshape(state.shape)
    b.move_state(dst)
    view = b.kernel_view()
    assert view.state is dst and np.shares_memory(view.flat, dst)
    for n in range(10, 40):  # folds happen in the new buffer
        assert np.array_equal(a.history(n)[1], b.history(n)[1])
        f = rng.normal(size=3)
        a.append(f, 2 * f)
        b.append(f, 2 * f)
    assert np.all(np.isnan(work[:5]))  # nothing outside dst was written
    with pytest.raises(ValueError, match="move_state"):
        FastMemory(np.array([0.7, 0.5]), 1e-2).move_state(np.zeros((2, 3, 2)))
    with pytest.raises(ValueError, match="move_state"):
        b.move_state(np.zeros((2, 3, 3)))


def _picklable_rhs(t, y, yd, u):
    return -y + 0.1 * yd[0] + (0.0 if u is None else u)


@pytest.mark.parametrize("jit", [False, True])
@pytest.mark.parametrize("memory", ["fast", "exact"])
@pytest.mark.parametrize("order", [0.8, (0.8, 0.6)])
@pytest.mark.parametrize("delays", [(0.02,), (0.015,)])
@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_a_copied_stepper_continues_like_the_original(jit, memory, order, delays, how) -> None:
    # The work array's views (and the fast memory's) are remade after a copy, not copied.
    import copy
    import pickle

    st = FractionalStepper(
        _picklable_rhs, order, [1.0, 2.0], dt=0.01, delays=delays, memory=memory, use_jit=jit
    )
    for k in range(70):
        st.step(float(k // 5))
    c = copy.deepcopy(st) if how == "deepcopy" else pickle.loads(pickle.dumps(st))
    assert_same_state(st, c)
    for k in range(70, 170):
        assert np.array_equal(st.step(float(k // 5)), c.step(float(k // 5)))
    assert_same_state(st, c)
    for _ in range(10):
        c.step(5.0)  # the copy is independent
    assert c.n == st.n + 10 and st.n == 170
