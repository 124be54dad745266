"""The Caputo stepper: Adams-Bashforth-Moulton PECE with delays and zero-order-held inputs.

(Over 500 lines, kept whole: ``FractionalStepper`` is one class of about 560 lines whose
predictor, corrector, delays, memory and recorder share one state.)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NoReturn

import numpy as np
from numpy.typing import NDArray

from .._errors import SimulationDiverged
from .._jit import resolve_use_jit
from .._validation import (
    as_finite_vector,
    check_allocation,
    check_order,
    check_positive_finite,
    format_bytes,
)
from . import _step_kernels as _sk
from .compiled import CompiledRhs
from .delay import DelayBuffer, DelaySpec
from .fastmemory import FastMemory
from .memory import ExactMemory, Memory

__all__ = ["FractionalStepper", "Solution", "make_memory"]

Array = NDArray[np.float64]
ClosedLoopRhs = Callable[[float, Array, Array, Any], Any]

#: A state whose magnitude exceeds this is reported as diverged (before it overflows).
BLOWUP = 1e150
_BLOWUP2 = BLOWUP * BLOWUP
_F64 = np.dtype(np.float64)
_NDARRAY = np.ndarray
# Attributes of the compiled step that are views of its work array (remade after a copy),
# and the fused step's tables (they hold this process's kernel addresses).
_VIEWS = (
    "_yd_blocks", "_flat", "_H", "_v_y", "_v_fp", "_v_pred", "_v_ynew", "_v_fm", "_y", "_YD",
    "_K", "_P", "_u_now", "_fused_consts",
)  # fmt: skip
# The kernels as globals: one look-up fewer per call than _sk.<name>.
_predict, _predict_rows, _predict_held = _sk.predict, _sk.predict_rows, _sk.predict_held
_correct, _finish, _step = _sk.correct, _sk.finish, _sk.step


@dataclass(frozen=True)
class Solution:
    """A sampled trajectory.

    Attributes
    ----------
    t
        Sample times, shape ``(N + 1,)`` (or fewer if only every k-th sample was kept).
    y
        States, shape ``(len(t), d)``.
    """

    t: Array
    y: Array

    def __len__(self) -> int:
        return int(self.t.shape[0])


def make_memory(
    kind: str, orders: Array, dt: float, *, tol: float | None = None, capacity: int = 1024
) -> Memory:
    """Build the memory backend named ``kind`` (``"exact"`` or ``"fast"``)."""
    if kind == "exact":
        return ExactMemory(orders, dt, capacity=capacity)
    if kind == "fast":
        return FastMemory(orders, dt, tol=1e-10 if tol is None else tol)
    raise ValueError(f"memory must be 'exact' or 'fast', got {kind!r}")


class _Recorder:
    """Keeps every ``every``-th sample (``every = 0`` keeps none), growing geometrically."""

    def __init__(self, d: int, every: int, capacity: int) -> None:
        self.every = every
        self._t = np.empty(capacity if every else 0)
        self._y = np.empty((capacity if every else 0, d))
        self._k = 0

    def add(self, n: int, t: float, y: Array) -> None:
        if not self.every or n % self.every:
            return
        if self._k == self._t.shape[0]:
            cap = max(16, 2 * self._k)
            t_new = np.empty(cap)
            y_new = np.empty((cap, self._y.shape[1]))
            t_new[: self._k] = self._t[: self._k]
            y_new[: self._k] = self._y[: self._k]
            self._t, self._y = t_new, y_new
        self._t[self._k] = t
        self._y[self._k] = y
        self._k += 1

    def solution(self) -> Solution:
        return Solution(self._t[: self._k].copy(), self._y[: self._k].copy())


def _checkformat_bytes(
    d: int, orders: Array, delay: DelayBuffer, memory: str, capacity: int, every: int
) -> None:
    """Refuse, before allocating, a stepper whose arrays would not fit in memory.

    Estimated: the delay ring (``ring x d`` floats), the exact memory's integrand history and
    weights (``capacity x (2 d + 3 w)``, ``w`` = 1 for one order, else ``d``; the fast memory's
    is O(1)), and the kept trajectory (``capacity / keep_every x (d + 1)``).
    """
    w = 1 if np.unique(orders).size == 1 else d
    ring = delay.capacity * d
    mem = capacity * (2 * d + 3 * w) if memory == "exact" else 0
    kept = (capacity // every + 1) * (d + 1) if every else 0
    nbytes = 8.0 * (ring + 2 * mem + kept)  # x2: the weights are computed beside their copy
    hints = []
    if 2 * mem > 0.1 * (ring + 2 * mem + kept):
        hints.append('memory="fast" (O(1) per step instead of the whole history)')
    if every == 1 and kept > 0.1 * (ring + 2 * mem + kept):
        hints.append("keep_every=k > 1 (keep every k-th sample) or 0 (keep none)")
    if ring > 0.1 * (ring + 2 * mem + kept):
        hints.append(f"a shorter delay (the longest is {delay.max_lag:,} samples)")
    hints.append("fewer steps (a shorter horizon or a longer dt)")
    what = (
        f"{capacity:,} steps of {d} state(s): delay ring {format_bytes(8.0 * ring)}, memory "
        f"{format_bytes(16.0 * mem)}, kept trajectory {format_bytes(8.0 * kept)}"
    )
    check_allocation(nbytes, what, hints)


class FractionalStepper:
    r"""Advance ``D^q y = rhs(t, y, y_delayed, u)`` one sample at a time.

    The scheme is the Diethelm-Ford-Freed Adams-Bashforth-Moulton predictor-corrector (PECE)
    for Caputo derivatives of order ``0 < q <= 1`` (one order per state allowed; ``q = 1`` is
    Heun's method for the ordinary ODE), with delays treated as in Bhalekar & Daftardar-Gejji
    (2011). The input ``u`` given to :meth:`step` is held constant over ``[t_n, t_{n+1})``
    (zero-order hold) and integrated exactly: every interval keeps the integrand at its own two
    ends, so an input that jumps at every sample costs no order of accuracy.

    Parameters
    ----------
    rhs
        ``rhs(t, y, y_delayed, u) -> dy`` with ``y`` of shape ``(d,)``, ``y_delayed`` of shape
        ``(len(delays), d)`` (row ``k`` is ``y(t - tau_k)``) and ``u`` whatever was passed to
        :meth:`step`. The arrays passed in are only valid during the call; ``rhs`` must not
        modify them and must be a pure function of its arguments. A
        :class:`~fracsync.fde.CompiledRhs` (a system's ``compiled_rhs()``, or
        :func:`~fracsync.fde.compile_rhs`) makes the whole step one compiled call when
        ``use_jit`` is on; its input ``u`` is then ``None`` (zeros), a number or an array of
        its ``n_inputs`` values.
    order
        Caputo order, a float or one per state, each in (0, 1].
    y0
        Initial state, shape ``(d,)``.
    dt
        Step size (> 0).
    delays
        Each a float ``tau >= dt``, a callable ``tau(t)``, or a
        :class:`~fracsync.fde.TimeVaryingDelay`. Multiples of ``dt`` read stored samples
        exactly; other values interpolate linearly.
    history
        ``None`` (constant history ``y0``), a constant vector, or ``phi(t)`` for ``t <= 0``.
    memory
        ``"exact"`` (full history, O(n) per step) or ``"fast"`` (sum-of-exponentials, O(1)).
    tol
        Tolerance of the fast memory; ignored by the exact one.
    corrector_iterations
        Extra corrector passes (PE(CE)^k); 0 is plain PECE.
    keep_every
        Keep every k-th sample in :attr:`trajectory`; 0 keeps none (bounded memory).
    capacity
        Expected number of steps (storage grows beyond it).
    use_jit
        Run the bookkeeping of a step as compiled kernels (``None``: whenever numba is
        installed, unless ``FRACSYNC_JIT=0``; see :mod:`fracsync._jit`). The trajectory is
        the numpy path's bit for bit: the kernels only fuse element-wise work (and, for a
        :class:`~fracsync.fde.CompiledRhs`, call the compiled rhs), the lag sums stay with
        the memory.

    Examples
    --------
    >>> import numpy as np
    >>> from fracsync import FractionalStepper
    >>> st = FractionalStepper(lambda t, y, yd, u: -y + u, 0.9, [1.0], dt=0.01)
    >>> for _ in range(100):
    ...     y = st.step(0.5 - 0.1 * st.y[0])  # a feedback computed from the current sample
    >>> round(st.t, 12)
    1.0
    """

    def __init__(
        self,
        rhs: ClosedLoopRhs,
        order: float | Sequence[float] | Array,
        y0: Any,
        *,
        dt: float,
        delays: Sequence[DelaySpec] = (),
        history: Any = None,
        memory: str = "exact",
        tol: float | None = None,
        corrector_iterations: int = 0,
        keep_every: int = 1,
        capacity: int = 1024,
        use_jit: bool | None = None,
    ) -> None:
        if not callable(rhs):
            raise ValueError(f"rhs must be callable, got {rhs!r}")
        compiled = rhs if isinstance(rhs, CompiledRhs) else None
        self._dt = check_positive_finite("dt", dt)
        y0a = as_finite_vector("y0", y0)
        if y0a.size == 0:
            raise ValueError("y0 must have at least one component, got an empty array")
        self._d = y0a.shape[0]
        try:
            self._orders = check_order(order, self._d)
        except (TypeError, ValueError) as exc:
            msg = str(exc)
            raise ValueError(
                msg
                if msg.startswith("order")
                else f"order must be numbers in (0, 1], got {order!r}"
            ) from None
        if delays is None:  # no delays
            delays = ()
        if (
            isinstance(delays, (int, float, str))
            or callable(delays)
            or (isinstance(delays, np.ndarray) and delays.ndim != 1)
        ):
            raise ValueError(
                f"delays must be a sequence of delays, e.g. delays=[0.1], got {delays!r}"
            )
        n_iters = _count("corrector_iterations", corrector_iterations)
        every = _count("keep_every", keep_every)
        capacity = _count("capacity", capacity)
        if tol is not None:
            check_positive_finite("tol", tol)
        if compiled is not None:
            if compiled.dim != self._d or compiled.n_delays != len(delays):
                raise ValueError(
                    f"rhs is compiled for {compiled.dim} states and {compiled.n_delays} "
                    f"delays, but y0 has {self._d} and delays {len(delays)}"
                )
            rhs = compiled.python  # the reference, for the numpy path and derivative()
        self._rhs = rhs
        self._compiled_rhs = compiled
        self._y0 = y0a
        self._iters = n_iters
        self._delay = DelayBuffer(list(delays), self._dt, y0a, history, max_steps=capacity)
        _checkformat_bytes(self._d, self._orders, self._delay, memory, capacity, every)
        self._memory = make_memory(memory, self._orders, self._dt, tol=tol, capacity=capacity)
        # The fast memory by its own type: the compiled step uses its kernel view.
        self._fast_memory = self._memory if isinstance(self._memory, FastMemory) else None
        self.memory_kind = memory
        self._B1, self._L1, self._R1 = self._memory.local_weights()
        self._rec = _Recorder(self._d, every, capacity + 1)
        self._n = 0
        self._y = y0a.copy()
        self._yd = self._delay.lookup(0)
        self._has_delays = self._delay.n_delays > 0
        self._fm: Array | None = None  # integrand at t_n from the left (input u_{n-1})
        self._u_prev: Any = _NO_INPUT
        self._rec.add(0, 0.0, y0a)
        self.use_jit = resolve_use_jit(use_jit)
        self._fused = self.use_jit and compiled is not None
        if self.use_jit:
            self._setup_compiled()

    def _setup_compiled(self) -> None:
        """The work array of the compiled step (see :mod:`fracsync.fde._step_kernels`)."""
        d, nd = self._d, self._delay.n_delays
        grid = self._delay.grid_lags() if nd else None
        cap = self._delay.capacity if grid is not None else 0
        view = self._fast_memory.kernel_view() if self._fast_memory is not None else None
        mem_shape = view.state.shape if view is not None else (2, 0, d)
        extra = 2 if self._fused else 0  # the fused step's rows FT and FN
        yd_at, ring_at, extra_at, mem_at, rows = _sk.layout(
            d, nd, cap, mem_shape[0] * mem_shape[1], extra
        )
        V = np.zeros((rows, d))
        V[_sk.Y0], V[_sk.B1], V[_sk.L1], V[_sk.R1] = self._y0, self._B1, self._L1, self._R1
        V[_sk.Y] = self._y0
        for k, value in ((_sk.M_ND, nd), (_sk.M_YD, yd_at), (_sk.M_RING, ring_at)):
            _sk.set_meta(V, k, value)
        if grid is not None:
            lags, hist = grid
            V[_sk.HIST] = hist
            _sk.set_meta(V, _sk.M_CAP, cap)
            _sk.set_meta(V, _sk.M_FUSED, 1)
            for k, lag in enumerate(lags):
                _sk.set_meta(V, _sk.M_LAGS + k, lag)
            V[ring_at] = self._y0  # sample 0 in ring slot 0
        V[yd_at : yd_at + nd] = self._yd
        self._fused_delay = grid is not None
        self._push = self._has_delays and not self._fused_delay
        self._single_fast = view is not None
        if view is not None:
            self._tables = view.tables
            self._ring_len = view.ring
            _sk.set_meta(V, _sk.M_SLOTS, self._ring_len)
            _sk.set_meta(V, _sk.M_MEM, mem_at)
            _sk.set_meta(V, _sk.M_J, mem_shape[1])
            self._fold_every = view.window
            self._horizon_n = math.ceil(view.horizon)
            self._sync_at = self._fold_every
        else:
            self._tables = ()
        if self._fused:
            assert self._compiled_rhs is not None
            width = max(b.kernel.n_inputs for b in self._compiled_rhs.blocks)
            self._U = np.zeros((3, width))  # this input, the last one, zeros
        self._V = V
        self._layout = (yd_at, nd, mem_at, mem_shape, extra_at)
        self._shape = (d,)
        self._keep = self._rec.every
        self._bind_views()

    def _bind_views(self) -> None:
        """The views of the work array ``V`` the compiled step uses (again after a copy).

        Copies (``copy.deepcopy``, pickle) copy each view on its own, so they are dropped by
        :meth:`__getstate__` and made here; the fast memory's state moves back into ``V``.
        """
        V = self._V
        yd_at, nd, mem_at, mem_shape, extra_at = self._layout
        if self._fused_delay or self._fused:
            self._yd_blocks = (V[yd_at : yd_at + nd], V[yd_at + nd : yd_at + 2 * nd])
            self._yd = self._yd_blocks[self._n & 1]
        if self._single_fast:
            assert self._fast_memory is not None
            self._flat = V[mem_at:]  # C-contiguous (2 J, d): the product's right operand
            self._fast_memory.move_state(self._flat.reshape(mem_shape))
        self._H = V[_sk.HP : _sk.HC + 1]  # C-contiguous (2, d): the lag sums' rows
        if self._fused:
            assert self._compiled_rhs is not None
            self._K, self._P = self._compiled_rhs.tables(scratch=nd * self._d)
            self._K[1], self._K[2], self._P[0] = self._iters, extra_at, self._dt
            self._YD = V[yd_at : yd_at + 2 * nd].reshape(2, nd, self._d)
            self._u_now = self._U[0, : self._compiled_rhs.n_inputs]
            fast = (self._tables, self._flat) if self._single_fast else ((), None)
            self._fused_consts: tuple[Any, ...] = (
                V,
                self._K,
                self._P,
                self._U,
                self._YD,
                self._u_now,
                *fast,
                self._H,
            )
        named = {k: V[getattr(_sk, k)] for k in ("Y", "FP", "PRED", "YNEW", "FM")}
        self._v_y, self._v_fp, self._v_pred = named["Y"], named["FP"], named["PRED"]
        self._v_ynew, self._v_fm = named["YNEW"], named["FM"]
        self._y = self._v_y
        if self._fm is not None:
            self._fm = self._v_fm
        # What every compiled step reads, in one attribute.
        self._consts = (V, self._rhs, self._shape, self._v_pred, self._v_ynew, self._v_fm)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        if self.use_jit:
            fused_yd = self._fused_delay or self._fused
            for key in (*_VIEWS, "_consts", "_yd" if fused_yd else ""):
                state.pop(key, None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if self.use_jit:
            self._bind_views()

    # -- state -------------------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Index of the current sample."""
        return self._n

    @property
    def t(self) -> float:
        """Current time ``n * dt``."""
        return self._n * self._dt

    @property
    def y(self) -> Array:
        """Current state (a copy)."""
        return self._y.copy()

    @property
    def dt(self) -> float:
        return self._dt

    @property
    def order(self) -> Array:
        """Caputo order of each state."""
        return self._orders.copy()

    @property
    def trajectory(self) -> Solution:
        """The kept samples so far (see ``keep_every``)."""
        return self._rec.solution()

    @property
    def y_delayed(self) -> Array:
        """Delayed states ``y(t_n - tau_k)`` at the current sample, shape ``(n_delays, d)``."""
        return self._yd.copy()

    def derivative(self, u: Any = None) -> Array:
        """``D^q y(t_n) = rhs(t_n, y_n, y_delayed_n, u)`` at the current sample.

        Reuses the value the last step computed when ``u`` equals the input of that step
        (a master system driven by no input costs no extra evaluation).
        """
        if self._fm is not None and self._same_input(u):
            return self._fm.copy()
        return self._eval(self.t, self._y, self._yd, u)

    def current(self) -> tuple[Array, Array | None]:
        """``(y_n, f_n)`` without copies: the current state and :attr:`last_derivative`.

        For loops that read the state at every sample: the arrays are the stepper's own
        buffers, to be read (copied) before the next step, and not modified.
        """
        return self._y, self._fm

    @property
    def last_derivative(self) -> Array | None:
        """``rhs(t_n, y_n, y_delayed_n, u_{n-1})`` as the last step computed it (a copy).

        ``None`` before the first step. States whose equations do not involve the input (a
        master integrated alongside its slave) read their ``D^q y(t_n)`` here at no cost.
        """
        return None if self._fm is None else self._fm.copy()

    # -- stepping ----------------------------------------------------------------------------
    def _eval(self, t: float, y: Array, yd: Array, u: Any) -> Array:
        return self._checked(self._rhs(t, y, yd, u), t)

    def _checked(self, res: Any, t: float) -> Array:
        """The rhs value ``res`` as a float64 array of shape ``(d,)`` that the stepper owns."""
        try:
            f = np.asarray(res, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                f"rhs must return {self._d} numbers, got {res!r} at t = {t!r}"
            ) from None
        if f.shape != (self._d,):
            # Accept what squeezes to (d,), e.g. (1, d) from ``-y + yd`` with one delay.
            if res is None or np.squeeze(f).shape not in ((self._d,), () if self._d == 1 else 0):
                raise ValueError(f"rhs must return shape ({self._d},), got {f.shape} at t = {t!r}")
            f = f.reshape(self._d)
        if f is res or f.base is not None:
            # The rhs's own array (or a view of it) may be a buffer it reuses: keep a copy.
            f = f.copy()
        return f

    def _same_input(self, u: Any) -> bool:
        """Whether ``u`` equals the input of the last step (so its right-end value is reusable)."""
        prev = self._u_prev
        if prev is _NO_INPUT or prev is _UNCOMPARABLE:
            return False
        if prev is _FUSED_INPUT:  # the fused step keeps the last input itself
            last = self._U[1, : self._u_now.shape[0]]
            probe = np.zeros_like(last)
            try:
                self._write_input(probe, u)
            except ValueError:
                return False
            return bool(np.array_equal(probe, last))
        if u is None or prev is None:
            return u is prev
        if type(u) is float and type(prev) is float:
            return u == prev
        try:
            return bool(np.array_equal(u, prev))
        except Exception:  # an input numpy cannot compare: evaluate afresh
            return False

    def step(self, u: Any = None) -> Array:
        """Advance from ``t_n`` to ``t_{n+1}`` with ``u`` held constant, and return ``y_{n+1}``.

        If ``u`` equals the previous step's input (``None``, numbers, arrays or lists of numbers
        are compared by value, after a copy, so changing an array in place is safe), the rhs
        value at ``t_n`` from the previous step is reused: two rhs calls per step instead of
        three. Other inputs (dicts, objects) are always evaluated afresh.

        Raises
        ------
        SimulationDiverged
            If the new state is not finite (or its Euclidean norm exceeds 1e150). The stepper
            stays at the last finite sample and ``exc.partial`` holds the trajectory.
        """
        if not self.use_jit:
            return self._step_numpy(u)
        if self._fused:
            self._advance_fused(u)
            return self._y.copy()
        # The compiled step: the element-wise work in three kernel calls, the same result.
        # Written for few attribute look-ups: at 4 states the Python around the kernels, not
        # the arithmetic, is what a step costs.
        n = self._n
        n1 = n + 1
        t_next = n1 * self._dt
        V, rhs, shape, v_pred, y_new, v_fm = self._consts
        prev = self._u_prev
        held = self._fm is not None and (
            (u is None and prev is None) if u is None or prev is None else self._same_input(u)
        )
        fp = v_fm if held else self._eval_lean(n * self._dt, self._y, self._yd, u)
        if self._fused_delay:
            yd_next = self._yd_blocks[n1 & 1]  # filled by predict
        elif self._has_delays:
            yd_next = self._delay.lookup(n1)
        else:
            yd_next = self._yd
        if self._single_fast:
            # FastMemory.history's own product (ndarray.dot is np.dot without its dispatch),
            # into rows HP, HC of V.
            self._tables[n % self._ring_len].dot(self._flat, self._H)  # out: positional is faster
            if held:
                _predict_held(V)
            else:
                _predict_rows(V, fp)
        else:
            pred, corr = self._memory.history(n)
            _predict(V, fp, pred, corr)
        # The rhs values are read at once by the kernels and never kept: no copies (the
        # checks are _eval_lean's, inlined).
        f = rhs(t_next, v_pred, yd_next, u)
        if not (type(f) is _NDARRAY and f.dtype is _F64 and f.shape == shape):
            f = self._checked(f, t_next)
        _correct(V, f)
        if self._iters:
            for _ in range(self._iters):
                _correct(V, self._eval_lean(t_next, y_new, yd_next, u))
        f = rhs(t_next, y_new, yd_next, u)
        if not (type(f) is _NDARRAY and f.dtype is _F64 and f.shape == shape):
            f = self._checked(f, t_next)
        if not _finish(V, f):
            self._diverged(y_new.copy(), n1, t_next)
        if self._single_fast:
            # finish wrote the ring slot; the memory counts and folds at multiples of W.
            if n1 == self._sync_at:
                self._sync_memory(n1)
        else:
            self._memory.append(self._v_fp, self._v_fm)
        if self._push:
            self._delay.push(self._v_y)  # delays the kernels do not read
        self._n = n1
        self._yd = yd_next
        self._fm = v_fm
        self._u_prev = None if u is None else _snapshot(u)
        if self._keep:
            self._rec.add(n1, t_next, self._y)
        return self._y.copy()

    def advance(self, u: Any = None) -> None:
        """:meth:`step` without returning the new state (read :attr:`y` when it is needed).

        A loop that needs the state only now and then saves the copy :meth:`step` returns.
        """
        if self._fused:
            self._advance_fused(u)
        else:
            self.step(u)

    def _write_input(self, out: Array, u: Any) -> None:
        """``u`` into ``out`` (the compiled rhs's input): ``None`` is zeros, a number fills."""
        if u is None:
            out.fill(0.0)
            return
        try:
            out[...] = u
        except (TypeError, ValueError):
            raise ValueError(
                f"u must be None, a number or {out.shape[0]} numbers for this compiled rhs, "
                f"got {u!r}"
            ) from None

    def _advance_fused(self, u: Any) -> None:
        """The step with a compiled rhs: the lag sums (BLAS), then one kernel call.

        Written for few attribute look-ups (what every step reads is in ``_fused_consts``):
        the Python around the kernel is most of what a step costs.
        """
        n = self._n
        n1 = n + 1
        V, K, P, U, YD, u_now, tables, flat, H = self._fused_consts
        if tables:
            tables[n % len(tables)].dot(flat, H)  # the fast memory's own product, into V
        else:
            H[0], H[1] = self._memory.history(n)
        if type(u) is float and u_now.shape[0] == 1:
            u_now[0] = u
        else:
            self._write_input(u_now, u)
        if self._push:  # delays the kernel does not read from its ring
            YD[n1 & 1] = self._delay.lookup(n1)
        if not _step(V, K, P, U, YD):
            self._diverged(self._v_ynew.copy(), n1, n1 * self._dt)
        if tables:
            if n1 == self._sync_at:
                self._sync_memory(n1)
        else:
            self._memory.append(self._v_fp, self._v_fm)
        if self._push:
            self._delay.push(self._v_y)
        self._n = n1
        self._yd = self._yd_blocks[n1 & 1]
        if n == 0:
            self._fm = self._v_fm
            self._u_prev = _FUSED_INPUT
        if self._keep:
            self._rec.add(n1, n1 * self._dt, self._y)

    def _step_numpy(self, u: Any) -> Array:
        """:meth:`step` with numpy (the reference)."""
        n, dt = self._n, self._dt
        t_next = (n + 1) * dt
        # Left end of the new interval: the integrand with the *new* input. If the input did not
        # change, it equals the right end of the previous interval already computed.
        if self._fm is not None and self._same_input(u):
            fp = self._fm
        else:
            fp = self._eval(n * dt, self._y, self._yd, u)
        pred, corr = self._memory.history(n)
        yd_next = self._delay.lookup(n + 1) if self._has_delays else self._yd
        base = self._y0 + corr + self._L1 * fp
        y_new = self._y0 + pred + self._B1 * fp
        for _ in range(self._iters + 1):
            y_new = base + self._R1 * self._eval(t_next, y_new, yd_next, u)
        fm = self._eval(t_next, y_new, yd_next, u)
        # One dot product each instead of isfinite/abs/max reductions: NaN fails the comparison,
        # +-inf and |y| > BLOWUP exceed it. (This check was a third of the per-step overhead.)
        if not (y_new @ y_new <= _BLOWUP2 and math.isfinite(fm.sum())):
            self._diverged(y_new, n + 1, t_next)
        self._memory.append(fp, fm)
        if self._has_delays:
            self._delay.push(y_new)
        self._n = n + 1
        self._y = y_new
        self._yd = yd_next
        self._fm = fm
        self._u_prev = _snapshot(u)
        if self._rec.every:
            self._rec.add(n + 1, t_next, y_new)
        return y_new.copy()

    def _diverged(self, y_new: Array, step: int, t_next: float) -> NoReturn:
        """Raise :class:`SimulationDiverged` for the rejected ``y_new`` (nothing was committed)."""
        finite = np.isfinite(y_new)
        with np.errstate(over="ignore"):
            big = bool(y_new @ y_new > _BLOWUP2)
        if not finite.all():
            bad = np.flatnonzero(~finite).tolist()
        elif big:
            bad = [int(np.argmax(np.abs(y_new)))]
        else:
            bad = []  # the state is fine but rhs(t_{n+1}, y_{n+1}) is not
        raise SimulationDiverged(
            f"state became non-finite or exceeded {BLOWUP:g} in component(s) {bad or '(rhs)'}",
            step=step,
            time=t_next,
            partial=self.trajectory,
        )

    def _eval_lean(self, t: float, y: Array, yd: Array, u: Any) -> Array:
        """:meth:`_eval` without the copy, for values a kernel reads at once and never keeps.

        A float64 array of shape ``(d,)`` (what an rhs ending in ``np.array([...])`` returns)
        is passed on as it is; anything else goes through
        :meth:`_eval` (and is copied).
        """
        res = self._rhs(t, y, yd, u)
        # (A strided or read-only array passes too: numba then compiles for it once.)
        if type(res) is _NDARRAY and res.dtype is _F64 and res.shape == self._shape:
            return res
        return self._checked(res, t)

    def _sync_memory(self, n1: int) -> None:
        """Bring the fast memory's count to ``n1`` (it folds) and set the next sync point."""
        assert self._fast_memory is not None
        self._fast_memory.appended(n1)
        w = self._fold_every
        self._sync_at = (n1 // w + 1) * w
        if self._sync_at > self._horizon_n > n1:
            self._sync_at = self._horizon_n  # its warning at the step it is due


def _count(name: str, value: Any) -> int:
    """``value`` as a non-negative integer, or a ValueError naming ``name``."""
    try:
        ok = int(value) == value and value >= 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
    return int(value)


def _snapshot(u: Any) -> Any:
    """A copy of ``u`` that later in-place changes by the caller cannot alter.

    Scalars and ``None`` are immutable; arrays and lists of numbers are copied; anything else
    (dicts, objects) is marked uncomparable so that the next step evaluates the rhs afresh.
    """
    if u is None or isinstance(u, (float, int, complex, np.generic)):
        return u
    if isinstance(u, np.ndarray):
        return u.copy()
    if isinstance(u, (list, tuple)):
        try:
            return np.array(u, dtype=np.float64)
        except (TypeError, ValueError):
            return _UNCOMPARABLE
    return _UNCOMPARABLE


class _NoInput:
    """A sentinel of the last input; copies and pickles of a stepper keep the same object."""

    def __init__(self, name: str) -> None:
        self._name = name

    def __repr__(self) -> str:  # pragma: no cover
        return f"<{self._name}>"

    def __reduce__(self) -> str:
        return self._name  # the module-level name: pickle and deepcopy return this object


_NO_INPUT: Any = _NoInput("_NO_INPUT")
_UNCOMPARABLE: Any = _NoInput("_UNCOMPARABLE")
_FUSED_INPUT: Any = _NoInput("_FUSED_INPUT")  # the last input is row 1 of the fused step's U
