"""Shared helpers for the solver tests: fitted orders and closed-form solutions."""

from __future__ import annotations

from collections.abc import Sequence
from math import floor, gamma
from typing import Any

import numpy as np
from numpy.typing import NDArray


def fitted_order(dts: Sequence[float], errs: Sequence[float]) -> float:
    """Least-squares slope of ``log(err)`` against ``log(dt)``."""
    e = np.asarray(errs, dtype=np.float64)
    assert np.all(e > 0) and np.all(np.isfinite(e)), errs
    return float(np.polyfit(np.log(np.asarray(dts)), np.log(e), 1)[0])


def assert_order(dts: Sequence[float], errs: Sequence[float], expected: float) -> float:
    """Check the fitted order is at least ``expected - 0.25`` (as pycaputo does) and not
    implausibly high (``< expected + 0.5``: that would mean the errors are not what we think)."""
    order = fitted_order(dts, errs)
    print(f"fitted order {order:.3f} (expected {expected:.3f})")  # shown with pytest -s
    assert expected - 0.25 < order < expected + 0.5, (order, expected, list(errs))
    return order


def ml(z: NDArray[np.float64] | float, alpha: float, beta: float = 1.0) -> NDArray[np.float64]:
    """Real Mittag-Leffler function ``E_{alpha,beta}(z)`` for real ``z``."""
    from pymittagleffler import mittag_leffler

    return np.real(mittag_leffler(np.asarray(z, dtype=np.complex128), alpha, beta))


def pure_delay(t: NDArray[np.float64], q: float, b: float, tau: float, phi0: float) -> NDArray:
    """``D^q y = b y(t - tau)``, ``y = phi0`` on ``[-tau, 0]`` (reference/test-problems.md)."""
    t = np.asarray(t, dtype=np.float64)
    y = np.ones_like(t)
    for k in range(1, floor(float(t.max()) / tau) + 2):
        y += b**k * np.maximum(t - (k - 1) * tau, 0.0) ** (k * q) / gamma(k * q + 1)
    return phi0 * y


def diverge_alike(make: Any) -> Any:
    """Step ``make(use_jit)`` for both paths until SimulationDiverged; check they agree.

    Returns the compiled stepper after the check: the same step, time, message and partial
    trajectory, and both left at their last finite sample.
    """
    import pytest

    from fracsync import SimulationDiverged

    results = []
    for jit in (False, True):
        st = make(jit)
        with pytest.raises(SimulationDiverged) as info, np.errstate(over="ignore"):
            for _ in range(10_000):
                st.step(None)
        exc = info.value
        results.append((exc.step, exc.time, exc.partial, st, str(exc)))
    (s0, t0, p0, st0, m0), (s1, t1, p1, st1, m1) = results
    assert (s0, t0, m0) == (s1, t1, m1)
    assert np.array_equal(p0.t, p1.t) and np.array_equal(p0.y, p1.y)
    assert st0.n == st1.n == s0 - 1  # both stay at the last finite sample
    assert_same_state(st0, st1)
    assert np.all(np.isfinite(st1.y))
    return st0, st1


def assert_same_state(ref: Any, jit: Any) -> None:
    """Two steppers at the same sample with the same state, delays and last derivative."""
    assert ref.n == jit.n and ref.t == jit.t
    assert np.array_equal(ref.y, jit.y)
    assert np.array_equal(ref.y_delayed, jit.y_delayed)
    a, b = ref.last_derivative, jit.last_derivative
    assert (a is None and b is None) or np.array_equal(a, b)


def inputs(n: int, *, dicts: bool = True) -> list[Any]:
    """Inputs that are held, change, are None, floats, lists, arrays changed in place, numpy
    floats and (``dicts``) dicts, which are uncomparable and always evaluated afresh."""
    arr = np.array([0.5, -0.5])
    out: list[Any] = []
    for k in range(n):
        phase = (k // 7) % 6
        if phase == 0:
            out.append(None)
        elif phase == 1:
            out.append(0.25 * (k // 3))  # held for 3 steps, then changes
        elif phase == 2:
            out.append([0.1, float(k // 4)])
        elif phase == 3:
            arr[0] = float(k // 2)  # the same array object, changed in place
            out.append(arr)
        elif phase == 4 and dicts:
            out.append({"k": k // 5})
        else:
            out.append(np.float64(0.5))
    return out
