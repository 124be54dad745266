r"""Fast memory: sum-of-exponentials (SOE) compression of the Caputo kernel.

The lag sums of :mod:`fracsync.fde.memory` weight the interval at distance ``m`` (in samples) by
integrals of the kernel ``(t_{n+1} - s)^(q-1)`` over that interval. This backend sums the
``W`` to ``2W - 1`` most recent intervals (distances ``2 .. W + 1 + (n mod W)``) exactly, with
the same ``B/L/R`` weights as :class:`~fracsync.fde.memory.ExactMemory`, and everything older
through the approximation

.. math::

    \theta^{q-1} \approx \sum_l w_l e^{-\lambda_l \theta}, \qquad
    n_0 = W + 1 \le \theta \le \Theta,

uniformly to a *relative* error ``tol`` (``theta = (t_{n+1} - s) / h`` in samples, ``Theta``
the horizon). Each exponential turns the old part of the sum into a mode that obeys a
recursion; the window entries are folded into the modes ``W`` at a time (see
:class:`FastMemory`), so a step costs O(W + K) whatever ``n`` is (``K`` nodes).

**Exact integration on each interval.** With ``rho = (t_{j+1} - s) / h`` the interval at
distance ``m`` contributes, per node,

.. math::

    h \, w_l e^{-\lambda_l (m-1)} \int_0^1 e^{-\lambda_l \rho} \, \{1,\ \rho,\ 1-\rho\} \, d\rho
    = h \, w_l e^{-\lambda_l (m-1)} \{\varphi_0, \varphi_L, \varphi_R\}(\lambda_l)

to the rectangle weight ``B`` and the trapezoid weights of the left (``L``) and right (``R``)
ends: the products are integrated in closed form against the same interpolants as the exact
path, so zero-order-held inputs (``fp != fm``) stay exact. The modes of ``fp`` and ``fm`` are
kept apart for that reason. ``lambda_l`` is small (well below 1), where the closed forms
cancel: :func:`_phi` uses series there.

**Building the SOE** is :mod:`fracsync.fde.soe` (:func:`~fracsync.fde.soe.kernel_soe`): it
depends on ``q, n0, Theta, tol`` only, not on ``h``.

**Horizon.** The memory is used by a stepper of unknown length, so the SOE is built once for
a horizon of ``Theta = 10^12`` samples by default: a decade of horizon costs only about
``ln(10) / hx`` (4 to 6) nodes, so there is no need to rebuild in levels. Past the horizon the
oldest part of the memory loses accuracy and a :class:`RuntimeWarning` is issued once.

References
----------
S. Jiang, J. Zhang, Q. Zhang, Z. Zhang, "Fast evaluation of the Caputo fractional derivative
and its applications to fractional diffusion equations", Commun. Comput. Phys. 21 (2017).
D. Baffet, J. S. Hesthaven, "A kernel compression scheme for fractional differential
equations", SIAM J. Numer. Anal. 55 (2017). (The SOE's own references: :mod:`.soe`.)
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from .._validation import check_order, check_positive_finite, check_positive_int
from .soe import KernelSOE, kernel_soe
from .weights import abm_weights

__all__ = ["FastMemory", "FastMemoryView", "KernelSOE", "kernel_soe"]

Array = NDArray[np.float64]

#: Default least number of history intervals summed exactly (distances 2 .. WINDOW + 1 at least).
WINDOW = 32
#: Default horizon of the SOE, in samples.
HORIZON = 1e12


def _phi(z: Array) -> tuple[Array, Array, Array]:
    r"""``int_0^1 e^(-z rho) {1, rho, 1 - rho} d rho`` for ``z >= 0``, without cancellation.

    The closed forms ``(1 - e^-z)/z``, ``(1 - e^-z (1+z))/z^2`` and ``(z - 1 + e^-z)/z^2`` lose
    all digits as ``z -> 0``; below ``z = 1/2`` the Taylor series are used instead (20 terms:
    the first term left out is below 1e-24).
    """
    z = np.asarray(z, dtype=np.float64)
    p0 = np.empty_like(z)
    pl = np.empty_like(z)
    small = z < 0.5
    zs = z[small]
    term = np.ones_like(zs)  # (-z)^k / k!
    s0 = np.zeros_like(zs)
    sl = np.zeros_like(zs)
    for k in range(20):
        s0 += term / (k + 1)
        sl += term / (k + 2)
        term = term * (-zs) / (k + 1)
    p0[small], pl[small] = s0, sl
    zb = z[~small]
    p0[~small] = -np.expm1(-zb) / zb
    pl[~small] = (1.0 - np.exp(-zb) * (1.0 + zb)) / zb**2
    return p0, pl, p0 - pl


@lru_cache(maxsize=32)
def _group_tables(
    q: float, dt: float, w_len: int, tol: float, horizon: float
) -> tuple[tuple[Array, ...], Array, Array]:
    """Read-only weight tables, fold matrix and fold decay of one order (shared, cached).

    Returns ``tables[n mod 2W]`` of shape ``(2, 2J)`` such that ``tables[k] @ state`` is
    ``(pred, corr)`` of ``history(n)``, the fold matrix ``(K, W)`` and ``exp(-lambda W)``.
    """
    soe = kernel_soe(q, w_len + 1.0, horizon, tol)
    ring = 2 * w_len
    lam, wts = soe.exponents, soe.weights
    j_len = ring + lam.shape[0]
    b, left, r = abm_weights(q, dt, ring + 1)
    scale = dt**q / math.gamma(q)
    p0, pl, pr = _phi(lam)
    tables = np.zeros((ring, 2, 2 * j_len))
    k_ring = np.arange(ring)[:, None]  # history(n) with n = k_ring (mod 2W)
    p = k_ring % w_len  # steps since the last fold
    # Slot s holds interval j = n - 2W + ((s - n) mod 2W): distance m = n + 1 - j. It is still
    # exact (not folded) iff j >= n - p - W, i.e. m <= p + W + 1.
    m = ring + 1 - (np.arange(ring)[None, :] - k_ring) % ring
    live = m <= p + w_len + 1
    tables[:, 0, :ring] = np.where(live, b[m], 0.0)  # predictor: B * fp
    tables[:, 1, :ring] = np.where(live, left[m], 0.0)  # corrector: L * fp + R * fm
    tables[:, 1, j_len : j_len + ring] = np.where(live, r[m], 0.0)
    # The modes hold interval j with factor e^(-lambda (c - W - 1 - j)), c = n - p the last
    # fold; it is needed with e^(-lambda (m - 1)) = e^(-lambda (n - j)).
    c = scale * wts * np.exp(-lam * (p + w_len + 1))  # (2W, K)
    tables[:, 0, ring:j_len] = c * p0
    tables[:, 1, ring:j_len] = c * pl
    tables[:, 1, j_len + ring :] = c * pr
    # The fold at count c adds intervals c - 2W + i (i = 0..W-1) with e^(-lambda (W-1-i)).
    fold = np.exp(-np.outer(lam, np.arange(w_len - 1, -1, -1)))  # (K, W)
    decay = np.exp(-lam * w_len)
    for a in (tables, fold, decay):
        a.setflags(write=False)
    return tuple(tables), fold, decay


class _Group:
    """The states of one order: their (shared) tables and their own contiguous state array.

    ``state[c, r, i]``: channel ``c`` (0 = ``fp``, 1 = ``fm``), row ``r`` (ring slots
    ``0 .. 2W-1``, then the ``K`` modes), state ``i`` of the group. Keeping each group in its
    own C-contiguous array makes every per-step product plain BLAS without temporary copies.
    """

    def __init__(
        self,
        q: float,
        dt: float,
        w_len: int,
        tol: float,
        horizon: float,
        cols: NDArray[np.intp],
    ) -> None:
        self.tables, self.fold, decay = _group_tables(q, dt, w_len, tol, horizon)
        ring = 2 * w_len
        k = decay.shape[0]
        j_len = ring + k
        self.cols = cols
        self.size = int(cols.shape[0])
        self.decay = np.ascontiguousarray(np.broadcast_to(decay[:, None], (k, self.size)))
        self.out = [np.zeros((2, self.size)) for _ in range(2)]
        self.tmp = np.zeros((k, self.size))
        self.bind(np.zeros((2, j_len, self.size)))

    def bind(self, state: Array) -> None:
        """Keep the state in ``state`` (C-contiguous ``(2, J, size)``) and make the views."""
        ring, w_len = len(self.tables), len(self.tables) // 2
        self.state = state
        self.flat = state.reshape(state.shape[0] * state.shape[1], self.size)
        self.slot_fp = [state[0, s] for s in range(ring)]
        self.slot_fm = [state[1, s] for s in range(ring)]
        self.modes = [state[c, ring:] for c in range(2)]
        self.entries = [[state[c, a : a + w_len] for c in range(2)] for a in (0, w_len)]

    def __getstate__(self) -> dict[str, object]:
        # The views of state are copied on their own by copy/pickle: remade by bind.
        views = ("flat", "slot_fp", "slot_fm", "modes", "entries")
        return {k: v for k, v in self.__dict__.items() if k not in views}

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self.bind(self.state)

    def fold_in(self, half: int) -> None:
        """Decay the modes by ``W`` steps and add the ``W`` ring entries of ``half``."""
        for mode, entries in zip(self.modes, self.entries[half], strict=True):
            np.dot(self.fold, entries, out=self.tmp)
            np.multiply(mode, self.decay, out=mode)
            np.add(mode, self.tmp, out=mode)


@dataclass(frozen=True)
class FastMemoryView:
    r"""What a compiled step reads and writes of a :class:`FastMemory` whose orders all agree.

    The lag sums of :meth:`FastMemory.history` at step ``n`` are
    ``tables[n % ring] @ flat`` (row 0 ``pred``, row 1 ``corr``), and interval ``n`` goes to
    ring slot ``s = n % ring``: ``state[0, s]`` holds its ``fp``, ``state[1, s]`` its
    ``fm``. A caller that writes the slots itself must then call
    :meth:`FastMemory.appended` with the new count at every multiple of ``window`` (the
    folds) and when the count reaches ``horizon`` (the warning).

    Attributes
    ----------
    tables
        The ``ring`` read-only weight tables, each of shape ``(2, 2 J)``.
    state
        The memory's state, C-contiguous ``(2, J, d)``: ``J = ring + K`` rows per channel
        (the ring slots, then the ``K`` exponential modes).
    flat
        ``state`` as ``(2 J, d)`` (a view), the right operand of the product.
    ring
        ``2 W``: the number of ring slots and of tables.
    window
        ``W``.
    horizon
        The horizon in steps.
    """

    tables: tuple[Array, ...]
    state: Array
    flat: Array
    ring: int
    window: int
    horizon: float


class FastMemory:
    r"""Lag sums in O(1) work and memory per step: exact window plus exponential modes.

    Implements the :class:`~fracsync.fde.memory.Memory` protocol (see the module docstring for
    the method).

    Per state the memory holds a ring of the last ``2W`` intervals' ``fp`` and ``fm`` and
    ``K`` modes of each. Every ``W`` steps the ``W`` oldest ring entries are folded into the
    modes at once (one small matrix product: the decay of each entry to a common reference
    time), so the exact part covers distances ``2 .. W + 1 + (n mod W)``. :meth:`history` is a
    single matrix product of that table with one of ``2W`` precomputed weight tables (indexed
    by ``n mod 2W``: ring position and phase of the fold), and :meth:`append` writes one ring
    slot. Nothing is allocated per step. States are grouped by order, one table per group.

    Parameters
    ----------
    orders
        One Caputo order per state, each in (0, 1]. States of equal order share one SOE; ``q = 1``
        is the exact running sum (one mode that does not decay).
    dt
        Step ``h``.
    tol
        Relative accuracy of the kernel beyond the window: every weight ``B[m], L[m], R[m]``
        with ``m > W + 1`` is reproduced to relative error ``tol``, so the history sums are
        off by at most ``tol * sum_m B[m] |f|  <=  tol * t^q / Gamma(q + 1) * max |f|``.
    window
        ``W``: at least the ``W`` most recent history intervals are summed exactly.
    horizon
        Number of steps up to which the accuracy is guaranteed (default ``1e12``).

    Attributes
    ----------
    soe
        The :class:`KernelSOE` of each distinct order (a dict keyed by order).
    n_nodes
        Largest number of nodes over the orders.

    Notes
    -----
    The arrays returned by :meth:`history` are internal buffers, valid until the next-but-one
    call (two are alternated, as :class:`~fracsync.fde.delay.DelayBuffer` does).

    Examples
    --------
    >>> from fracsync.fde.fastmemory import FastMemory
    >>> from fracsync.fde.memory import ExactMemory
    >>> rng = np.random.default_rng(0)
    >>> fast, exact = FastMemory([0.7], 0.01), ExactMemory([0.7], 0.01)
    >>> for n in range(500):
    ...     f = rng.standard_normal(1)
    ...     for mem in (fast, exact):
    ...         mem.append(f, f)
    >>> bool(abs(fast.history(500)[0] - exact.history(500)[0])[0] < 1e-11)
    True
    """

    def __init__(
        self,
        orders: Array,
        dt: float,
        *,
        tol: float = 1e-10,
        window: int = WINDOW,
        horizon: float = HORIZON,
    ) -> None:
        self._orders = check_order(orders, int(np.size(orders)), name="orders")
        check_positive_int("window", window)
        self._dt = check_positive_finite("dt", dt)
        d = self._d = self._orders.shape[0]
        w_len = self._W = int(window)
        self._R = 2 * w_len  # W entries always exact, W more waiting to be folded
        n0 = float(w_len + 1)  # smallest theta the modes are read at
        if not float(horizon) > n0:
            raise ValueError(f"horizon must exceed window + 1 = {n0:g}, got {horizon!r}")
        self._horizon = float(horizon)
        distinct = np.unique(self._orders)
        self.soe = {float(q): kernel_soe(float(q), n0, self._horizon, tol) for q in distinct}
        self.n_nodes = max(s.n_nodes for s in self.soe.values())
        self._groups = [
            _Group(q, self._dt, w_len, float(tol), self._horizon, np.flatnonzero(self._orders == q))
            for q in self.soe
        ]
        self._single = len(self._groups) == 1
        self._flip = 0
        self._n = 0
        if not self._single:
            # Group outputs side by side, then put back into the caller's state order.
            perm = np.concatenate([g.cols for g in self._groups])
            self._inv = np.argsort(perm)
            self._cat = np.zeros((2, d))
            self._res = [np.zeros((2, d)) for _ in range(2)]
        self._make_views()
        b1 = np.empty(d)
        l1 = np.empty(d)
        r1 = np.empty(d)
        for i, q in enumerate(self._orders):
            bb, ll, rr = abm_weights(float(q), self._dt, 1)
            b1[i], l1[i], r1[i] = bb[1], ll[1], rr[1]
        self._local = (b1, l1, r1)

    def _make_views(self) -> None:
        """The ``(pred, corr)`` row views of the output buffers that :meth:`history` returns."""
        outs = self._groups[0].out if self._single else self._res
        self._views = [(o[0], o[1]) for o in outs]

    def __getstate__(self) -> dict[str, object]:
        # Views are copied on their own by copy/pickle: remade after.
        return {k: v for k, v in self.__dict__.items() if k != "_views"}

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._make_views()

    @property
    def window(self) -> int:
        """Least number of history intervals summed exactly."""
        return self._W

    @property
    def horizon(self) -> float:
        """Number of steps up to which the tolerance is guaranteed."""
        return self._horizon

    def local_weights(self) -> tuple[Array, Array, Array]:
        """Per-state weights ``(B[1], L[1], R[1])`` of the current interval."""
        return self._local

    def history(self, n: int) -> tuple[Array, Array]:
        """Lag sums ``(pred, corr)`` over intervals ``0 .. n-1`` for computing ``y_{n+1}``."""
        if n != self._n:
            raise ValueError(f"history({n}) called after {self._n} intervals were appended")
        k = n % self._R
        flip = self._flip
        self._flip ^= 1
        # np.dot: for these tiny shapes it has half the call overhead of np.matmul.
        if self._single:
            g = self._groups[0]
            np.dot(g.tables[k], g.flat, out=g.out[flip])
        else:
            for g in self._groups:
                np.dot(g.tables[k], g.flat, out=g.out[flip])
            np.concatenate([g.out[flip] for g in self._groups], axis=1, out=self._cat)
            np.take(self._cat, self._inv, axis=1, out=self._res[flip])
        return self._views[flip]

    def kernel_view(self) -> FastMemoryView | None:
        """The :class:`FastMemoryView` of the memory if all orders agree, else ``None``.

        The view holds the current state array: take it again after :meth:`move_state` (or
        after a copy of the memory, whose state is a new array).
        """
        if not self._single:
            return None
        g = self._groups[0]
        return FastMemoryView(g.tables, g.state, g.flat, self._R, self._W, self._horizon)

    def move_state(self, dst: Array) -> None:
        """Keep the one group's state in ``dst`` from now on (its current values copied).

        ``dst`` must be a C-contiguous array of the state's shape ``(2, J, d)``, e.g. rows of
        the stepper's work array, so that a compiled step reads and writes the memory in its
        own array. Only for a single group (all orders equal).
        """
        g = self._groups[0]
        if not (self._single and dst.shape == g.state.shape and dst.flags.c_contiguous):
            raise ValueError(f"move_state needs one group and a C array of {g.state.shape}")
        dst[...] = g.state
        g.bind(dst)

    def append(self, fp: Array, fm_next: Array) -> None:
        """Record interval ``n``: its left value ``fp[n]`` and right value ``fm[n+1]``."""
        s = self._n % self._R
        if self._single:
            g = self._groups[0]
            g.slot_fp[s][...] = fp
            g.slot_fm[s][...] = fm_next
        else:
            for g in self._groups:
                np.take(fp, g.cols, out=g.slot_fp[s])
                np.take(fm_next, g.cols, out=g.slot_fm[s])
        self.appended()

    def appended(self, n: int | None = None) -> None:
        """Count the intervals whose ring slots were written: one, or all up to ``n``.

        Folds and the horizon check happen here, so a caller that writes the slots itself
        (the stepper's compiled path) calls it with ``n`` at every multiple of ``W``.
        """
        old = self._n
        self._n = old + 1 if n is None else int(n)
        if self._n % self._W == 0:
            # Intervals c-2W .. c-W-1 (c = n) leave the window: slots c mod 2W .. + W - 1.
            half = (self._n // self._W) % 2
            for g in self._groups:
                g.fold_in(half)
        if old < self._horizon <= self._n:
            warnings.warn(
                f"FastMemory passed its horizon of {self._horizon:g} steps: the oldest memory "
                "is no longer within tol (build it with a larger horizon)",
                RuntimeWarning,
                stacklevel=3,
            )
