r"""The Riemann-Liouville integral of a zero-order-held input: ``D^q y = u``, ``u`` held.

When the right-hand side is the held input itself (the adaptive law (40) is such an equation),
the integrand is constant on every sample interval and the ABM scheme of
:class:`~fracsync.fde.FractionalStepper` needs no predictor, corrector or right-hand-side calls:
its ZOH-exact corrector weights of an interval sum to the rectangle weight, ``L[m] + R[m] =
B[m]`` (:mod:`fracsync.fde.weights`), so

.. math::  y_{n+1} = y_0 + \sum_{j=0}^{n} B[n+1-j] \, u_j

which is the exact integral of order ``q`` of the piecewise-constant input.
:class:`HeldInputIntegrator` computes exactly this.

``memory="exact"`` evaluates the sum as written (one matrix-vector product per step, O(n)); its
numbers equal the stepper's up to round-off (the stepper sums ``L`` and ``R`` separately).
``memory="fast"`` reads the sum from :class:`~fracsync.fde.fastmemory.FastMemory` (O(1) per
step) and repeats the stepper's own arithmetic on it, so it returns the stepper's numbers with
the same memory to the last bit.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .._jit import resolve_use_jit
from .._validation import (
    as_finite_vector,
    check_choice,
    check_order,
    check_positive_finite,
    check_positive_int,
)
from . import _kernels
from .fastmemory import FastMemory, FastMemoryView
from .weights import abm_weights

__all__ = ["HeldInputIntegrator", "HeldStepView"]

Array = NDArray[np.float64]


class HeldStepView(NamedTuple):
    """What a compiled caller reads and writes to take :meth:`HeldInputIntegrator.step_scaled`
    itself (:meth:`HeldInputIntegrator.kernel_view`): the arguments of
    :func:`fracsync.fde._kernels.held_fast_step` at step ``n``, which are ``u, c, uu, y0,
    tables[n % ring], flat, L1, R1, y, state, n % ring``. After each step so taken the caller
    calls :meth:`HeldInputIntegrator.count_step` (the count and the memory's folds).

    Attributes
    ----------
    uu
        The held input's buffer (written).
    y0, L1, R1
        The initial value and the last interval's corrector weights (read).
    tables
        The corrector's row of the memory's ``ring`` weight tables, stacked: shape ``(ring, 2 J)``
        (a read-only copy; the step reads no other row).
    flat, state
        The memory's state, ``(2 J, d)`` and ``(2, J, d)`` views of one array (written).
    y
        ``y_n``: the integrator's own buffer, which :meth:`~HeldInputIntegrator.step_scaled`
        returns (written).
    ring
        The number of ring slots.
    """

    uu: Array
    y0: Array
    tables: Array
    flat: Array
    L1: Array
    R1: Array
    y: Array
    state: Array
    ring: int


class HeldInputIntegrator:
    r"""Integrate ``D^q y = u`` with ``u`` held constant over each sample (``y(0) = y0``).

    Parameters
    ----------
    order
        ``q`` in (0, 1], a float or one per component.
    y0
        Initial value, shape ``(d,)``.
    dt
        Sample time.
    memory
        ``"exact"`` (the full sum, O(n) per step) or ``"fast"`` (sum-of-exponentials, O(1)).
    tol
        Tolerance of the fast memory (default ``1e-10``, as the stepper's); ignored by ``exact``.
    capacity
        Expected number of steps (storage doubles beyond it).
    use_jit
        With ``memory="fast"`` and one order: the step in one compiled call
        (:func:`fracsync.fde._kernels.held_fast_step`; ``None``:
        :func:`fracsync._jit.jit_default`: on when numba is installed, off with ``FRACSYNC_JIT=0``).
        Agrees with the numpy path to round-off.

    Examples
    --------
    A constant input integrates to ``u t^q / Gamma(q + 1)``:

    >>> import math
    >>> integ = HeldInputIntegrator(0.5, [0.0], dt=0.01)
    >>> for _ in range(100):
    ...     y = integ.step([2.0])
    >>> bool(abs(y[0] - 2.0 / math.gamma(1.5)) < 1e-12)
    True
    """

    def __init__(
        self,
        order: Any,
        y0: Any,
        *,
        dt: float,
        memory: str = "exact",
        tol: float | None = None,
        capacity: int = 1024,
        use_jit: bool | None = None,
    ) -> None:
        self._dt = check_positive_finite("dt", dt)
        self._y0 = as_finite_vector("y0", y0)
        d = self._d = self._y0.shape[0]
        if d == 0:
            raise ValueError("y0 must have at least one component, got an empty array")
        self._orders = check_order(order, d)
        self._uniform = bool(np.all(self._orders == self._orders[0]))
        check_choice("memory", memory, ("exact", "fast"))
        check_positive_int("capacity", capacity)
        if tol is not None:
            check_positive_finite("tol", tol)
        self.memory_kind = memory
        self._n = 0
        self._y = self._y0.copy()
        self._u = np.empty(d)
        self._fast: FastMemory | None = None
        self._view: FastMemoryView | None = None
        self._compiled = False
        if memory == "fast":
            self._fast = FastMemory(self._orders, self._dt, tol=1e-10 if tol is None else tol)
            _, self._L1, self._R1 = self._fast.local_weights()
            self._cap = 0
            # The kernel reads the memory's tables and state through its kernel view and
            # writes the ring slot; the bookkeeping (count, folds) is FastMemory.appended's.
            self._compiled = resolve_use_jit(use_jit) and self._fast.kernel_view() is not None
            self._bind_view()
        else:
            self._cap = 0
            self._U = np.empty((0, d))
            self._grow(max(int(capacity), 16))

    def _bind_view(self) -> None:
        if self._compiled:
            assert self._fast is not None
            self._view = self._fast.kernel_view()

    def __getstate__(self) -> dict[str, Any]:
        # The view's arrays are the memory's: a copy must take them from the copied memory.
        return {k: v for k, v in self.__dict__.items() if k != "_view"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._view = None
        self._bind_view()

    def _grow(self, cap: int) -> None:
        # Reversed weights: Brev[cap - m] holds distance m (1 .. cap), so the sum over
        # u_0 .. u_n is the contiguous product Brev[cap - n - 1 : cap] @ U[: n + 1].
        if self._uniform:
            b = abm_weights(float(self._orders[0]), self._dt, cap)[0]
        else:
            b = np.stack([abm_weights(float(q), self._dt, cap)[0] for q in self._orders], axis=1)
        self._Brev = np.ascontiguousarray(b[:0:-1])
        U = np.empty((cap, self._d))
        U[: self._n] = self._U[: self._n]
        self._U, self._cap = U, cap

    @property
    def n(self) -> int:
        """Number of steps taken."""
        return self._n

    def kernel_view(self) -> HeldStepView | None:
        """The arrays a compiled caller needs to take the step itself (:class:`HeldStepView`).

        ``None`` unless the step is compiled (``memory="fast"``, one order, numba). The
        view's arrays are this integrator's own; after each step a caller takes through them it
        must call :meth:`count_step`.
        """
        view = self._view
        if view is None:
            return None
        tables = np.stack([table[1] for table in view.tables])
        tables.setflags(write=False)
        return HeldStepView(
            self._u, self._y0, tables, view.flat, self._L1, self._R1, self._y, view.state,
            view.ring,
        )  # fmt: skip

    def count_step(self) -> Array:
        """Record one step taken through :meth:`kernel_view`; return ``y_{n+1}`` (the buffer).

        The same bookkeeping as :meth:`step_scaled` after its kernel call: the step count and
        the memory's (its folds at every multiple of its window).
        """
        if self._view is None or self._fast is None:
            raise RuntimeError("count_step is for steps taken through kernel_view()")
        self._fast.appended()
        self._n += 1
        return self._y

    @property
    def t(self) -> float:
        """Current time ``n * dt``."""
        return self._n * self._dt

    @property
    def dt(self) -> float:
        return self._dt

    @property
    def order(self) -> Array:
        """The order of each component."""
        return self._orders.copy()

    @property
    def y(self) -> Array:
        """Current value ``y_n`` (a copy)."""
        return self._y.copy()

    def step(self, u: Any) -> Array:
        """Hold ``u`` (shape ``(d,)``) over ``[t_n, t_{n+1})`` and return ``y_{n+1}`` (a copy)."""
        ua = np.asarray(u, dtype=np.float64)
        if ua.shape != (self._d,):
            raise ValueError(f"u must have shape ({self._d},), got shape {ua.shape}")
        return self.step_scaled(ua, 1.0).copy()

    def step_to(self, y_next: Any) -> Array:
        r"""The held input that takes ``y_n`` to ``y_next``; take that step and return it.

        The inverse of :meth:`step`: the ``v_n`` with

        .. math::  y_{n+1} = y_0 + \sum_{j=0}^{n-1} B[n+1-j] \, v_j + B[1] \, v_n

        (``B[1] = L[1] + R[1]`` on the fast memory), the earlier ``v_j`` being the inputs of the
        steps taken before. Fed the samples of a measured signal (``y0`` its first sample), the
        returned values are its *held-equivalent* Caputo derivative: the piecewise-constant
        ``D^q y`` that reproduces every sample exactly, one interval behind the last sample
        (``v_n`` acts on ``[t_n, t_{n+1})``). This is the time-delay estimate of the right-hand
        side used by the estimators of :mod:`fracsync.control`.

        Parameters
        ----------
        y_next
            The value ``y_{n+1}`` to reach, shape ``(d,)``, finite.

        Returns
        -------
        numpy.ndarray
            ``v_n``, shape ``(d,)``: an internal buffer, overwritten by the next step (copy it
            to keep it). After the step :attr:`y` is ``y_next`` up to round-off (the forward
            step's arithmetic on ``v_n``).

        Raises
        ------
        ValueError
            ``y_next`` of another shape, or not finite (the integrator is then unchanged).
        """
        ya = y_next if type(y_next) is np.ndarray else np.asarray(y_next, dtype=np.float64)
        if ya.shape != (self._d,) or ya.dtype != np.float64:
            ya = np.asarray(ya, dtype=np.float64)
            if ya.shape != (self._d,):
                raise ValueError(f"y_next must have shape ({self._d},), got shape {ya.shape}")
        n = self._n
        mem, view, v = self._fast, self._view, self._u
        if view is not None:
            assert mem is not None
            slot = n % view.ring
            ok = _kernels.held_fast_invert(
                ya, v, self._y0, view.tables[slot][1], view.flat, self._L1, self._R1, self._y,
                view.state, slot,
            )  # fmt: skip
            if not ok:
                raise ValueError(f"y_next must be finite, got {ya!r}")
            mem.appended()
            self._n = n + 1
            return v
        if not math.isfinite(float(ya.sum())):
            raise ValueError(f"y_next must be finite, got {ya!r}")
        y = self._y
        if mem is not None:
            _, corr = mem.history(n)
            np.add(self._y0, corr, out=y)  # the base y0 + corr (y is rewritten below)
            np.subtract(ya, y, out=v)
            v /= self._L1 + self._R1
            y += self._L1 * v
            y += self._R1 * v
            mem.append(v, v)
        else:
            if n >= self._cap:
                self._grow(2 * self._cap)
            W = self._Brev[self._cap - n - 1 : self._cap]  # W[-1] = B[1], the new interval's
            U = self._U
            if self._uniform:
                np.dot(W[:-1], U[:n], out=v)
            else:
                np.einsum("jd,jd->d", W[:-1], U[:n], out=v)
            np.subtract(ya, v, out=v)
            v -= self._y0
            v /= W[-1]
            U[n] = v
            if self._uniform:
                np.dot(W, U[: n + 1], out=y)
            else:
                np.einsum("jd,jd->d", W, U[: n + 1], out=y)
            y += self._y0
        self._n = n + 1
        return v

    def step_scaled(self, u: Array, c: float) -> Array:
        """Advance with the held input ``c * u``; return ``y_{n+1}`` (an internal buffer).

        ``u`` must be a float array of shape ``(d,)`` (not checked beyond what numpy does). The
        product is formed in place and ``u`` is not kept, so the caller need not build the
        input; the returned array is overwritten by the next step.
        """
        n = self._n
        mem = self._fast
        view = self._view
        if view is not None:
            assert mem is not None
            slot = n % view.ring
            ok = _kernels.held_fast_step(
                u, c, self._u, self._y0, view.tables[slot][1], view.flat, self._L1,
                self._R1, self._y, view.state, slot,
            )  # fmt: skip
            if not ok:
                raise ValueError(f"the held input must be finite, got {self._u!r}")
            mem.appended()  # the kernel wrote the ring slot
            self._n = n + 1
            return self._y
        if mem is not None:
            uu = self._u
        else:
            if n >= self._cap:
                self._grow(2 * self._cap)
            uu = self._U[n]  # written in place; overwritten again if this step is refused
        np.multiply(u, c, out=uu)
        # One reduction instead of isfinite().all(); the exact test only if the sum overflows.
        if not math.isfinite(float(uu.sum())) and not np.all(np.isfinite(uu)):
            raise ValueError(f"the held input must be finite, got {uu!r}")
        y = self._y
        if mem is not None:
            # Exactly the stepper's corrector for rhs = u (fp = fm = u):
            # y0 + corr + L1 fp + R1 f(t_{n+1}), corr = sum of L fp + R fm over past intervals.
            _, corr = mem.history(n)
            np.add(self._y0, corr, out=y)
            y += self._L1 * uu
            y += self._R1 * uu
            mem.append(uu, uu)
        else:
            W = self._Brev[self._cap - n - 1 : self._cap]
            if self._uniform:
                np.dot(W, self._U[: n + 1], out=y)
            else:
                np.einsum("jd,jd->d", W, self._U[: n + 1], out=y)
            y += self._y0
        self._n = n + 1
        return y
