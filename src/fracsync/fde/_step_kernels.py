"""Compiled kernels of :meth:`FractionalStepper.step` (the optional ``fast`` extra).

A step of the stepper is a handful of operations on vectors of length ``d`` (4 in the
paper's examples) around two calls of the user's rhs. With numpy each of them is a ufunc
call of about a microsecond, which made the bookkeeping cost several times the memory's own
work. Here the work between two rhs calls is one kernel call:

* :func:`predict` (and :func:`predict_rows`, :func:`predict_held`) -- ``fp`` stored, the
  predictor ``(y0 + pred) + B1 fp`` and the corrector's base ``(y0 + corr) + L1 fp``, and
  (on-grid delays with a constant history) the delayed states of the new sample read from
  the ring;
* :func:`correct` -- ``y_{n+1} = base + R1 f``;
* :func:`finish` -- the divergence check and, if it passes, the commit: ``fm`` and
  ``y_{n+1}`` stored, the fast memory's ring slot written, the sample pushed into the delay
  ring, ``n`` advanced;
* :func:`step` -- for a :class:`~fracsync.fde.CompiledRhs`, the whole step in one call: the
  three above with the rhs called between them through its C address (see below).

The kernels do the numpy path's element-wise operations in its order (no FMA contraction,
``fastmath`` is off), and the lag sums themselves stay with the memory backends (BLAS), so
the compiled path gives the numpy path's trajectory **bit for bit**. The divergence check
sums left to right where numpy's dot product is BLAS's; it only decides whether to raise.

**Layout.** numba's dispatch costs about 0.15 us per argument, as much as a kernel's work,
so everything a step touches lives in one C-contiguous ``(rows, d)`` array ``V``: the named
rows below, then a few rows of integers stored as floats (exact below 2^53; read with
:func:`_meta`), the two alternating blocks of delayed states, the delay ring and the fast
memory's state ``(2, J, d)`` (:meth:`~fracsync.fde.fastmemory.FastMemory.move_state`).

**The fused step** (:func:`step`) does, for a compiled rhs, every operation of the numpy
path in its order: the left-end value ``fp`` (or the last step's ``fm`` if the input is
held), the predictor, the rhs at the predictor, the corrector (``corrector_iterations + 1``
times), the rhs at the corrected state, the check and the commit. The lag sums are not
computed here: the stepper puts them in rows ``HP``, ``HC`` first, with numpy's BLAS, as the
numpy path does; so the trajectory is the numpy path's bit for bit whenever the compiled
rhs computes what its Python reference computes. Its arguments (few: dispatch costs per
argument):

``V``
    The work array, with two more rows at ``K[2]``: ``FT`` (rhs values) and ``FN`` (the
    candidate ``fm``).
``K``
    Integers: ``K[0]`` blocks, ``K[1]`` corrector iterations, ``K[2]`` the row ``FT``,
    ``K[3]`` the start of the scratch in ``P``, then eight per block from ``K[4]``
    (:meth:`~fracsync.fde.CompiledRhs.tables`).
``P``
    ``P[0] = dt``, then the blocks' parameters, then ``n_delays * d`` values of scratch (a
    block's delayed states, made contiguous).
``U``
    ``(3, m)``: row 0 the input of this step (written by the stepper), row 1 that of the last
    step, row 2 zeros (what a block that takes no input reads); ``m`` is the largest
    ``n_inputs`` of the blocks' kernels.
``YD``
    ``(2, n_delays, d)``, rows of ``V``: the delayed states at ``t_n`` (block ``n mod 2``)
    and at ``t_{n+1}`` (block ``(n + 1) mod 2``, filled here from the delay ring when every
    delay is a whole number of samples with a constant history, else by the stepper
    beforehand).

Everything a compiled kernel calls lives in this one file: numba's cache is invalidated by
the file of the kernel only, so a helper edited in another module would leave stale machine
code behind.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._jit import jit_available, jitable, njit

intrinsic: Any = None
if jit_available():  # only the fused step needs numba's extension API
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic

__all__ = [
    "correct",
    "finish",
    "layout",
    "predict",
    "predict_held",
    "predict_rows",
    "set_meta",
    "step",
]

Array = NDArray[np.float64]

# Named rows of V (HP, HC: the fast memory's lag sums, adjacent so that one product fills both).
Y0, B1, L1, R1, Y, FP, PRED, BASE, YNEW, FM, HIST, HP, HC = range(13)
META = 13  # first row of the integers
# The integers, in row-major order from row META.
M_N, M_ND, M_YD, M_RING, M_CAP, M_FUSED, M_SLOTS, M_MEM, M_J = range(9)
M_LAGS = 9  # then one lag (in samples) per delay

#: The square of the stepper's BLOWUP (1e150).
_BLOWUP2 = 1e300


def layout(
    d: int, n_delays: int, ring: int, mem_rows: int, extra: int = 0
) -> tuple[int, int, int, int, int]:
    """Row offsets ``(yd, ring, extra, mem, total)`` of ``V`` for ``d`` states.

    ``ring`` rows of delay ring (0 if the kernels do not read the delays), ``extra`` rows of
    scratch (those of :func:`step`) and ``mem_rows`` rows of fast-memory state (``2 J``, or
    0), which come last.
    """
    meta_rows = -(-(M_LAGS + n_delays) // d)
    yd = META + meta_rows
    ring_at = yd + 2 * n_delays
    extra_at = ring_at + ring
    mem = extra_at + extra
    return yd, ring_at, extra_at, mem, mem + mem_rows


# jitable, not njit: an njit function called with a constant k is compiled once per constant,
# and inlining it (about 20 call sites in step) costs more compile time than the call.
@jitable
def _meta(V: Array, k: int) -> int:
    d = V.shape[1]
    return int(V[META + k // d, k % d])


@jitable
def _set_meta(V: Array, k: int, value: int) -> None:
    d = V.shape[1]
    V[META + k // d, k % d] = value


@njit(inline=True)
def predict(V: Array, fp: Array, pred: Array, corr: Array) -> None:
    """Store ``fp``, compute the predictor and the corrector's base; read the delayed states.

    The delayed states of sample ``n + 1`` go to block ``(n + 1) mod 2`` (only if every
    delay is a whole number of samples and the history is constant).
    """
    d = V.shape[1]
    for i in range(d):
        f = fp[i]
        V[FP, i] = f
        V[PRED, i] = (V[Y0, i] + pred[i]) + V[B1, i] * f
        V[BASE, i] = (V[Y0, i] + corr[i]) + V[L1, i] * f
    _delayed(V)


# Two argument-light forms of predict (numba's dispatch costs per argument; the body inlines).
@njit
def predict_rows(V: Array, fp: Array) -> None:
    """:func:`predict` with the lag sums in rows ``HP`` and ``HC`` of ``V``."""
    predict(V, fp, V[HP], V[HC])


@njit
def predict_held(V: Array) -> None:
    """:func:`predict_rows` with ``fp`` the last step's ``fm`` (row ``FM``): the input is held."""
    predict(V, V[FM], V[HP], V[HC])


@njit(inline=True)
def _delayed(V: Array) -> None:
    d = V.shape[1]
    if _meta(V, M_FUSED):
        n1 = _meta(V, M_N) + 1
        nd = _meta(V, M_ND)
        out = _meta(V, M_YD) + (n1 & 1) * nd
        ring, cap = _meta(V, M_RING), _meta(V, M_CAP)
        for k in range(nd):
            idx = n1 - _meta(V, M_LAGS + k)
            src = ring + idx % cap if idx >= 0 else HIST
            for i in range(d):
                V[out + k, i] = V[src, i]


@njit(inline=True)
def correct(V: Array, f: Array) -> None:
    """``y_{n+1} = base + R1 f`` into row ``YNEW``."""
    d = V.shape[1]
    for i in range(d):
        V[YNEW, i] = V[BASE, i] + V[R1, i] * f[i]


@njit(inline=True)
def finish(V: Array, fm: Array) -> bool:
    """Check ``y_{n+1}`` and ``fm``; if both are fine, commit the step and return ``True``.

    ``False`` (nothing changed) if ``|y_{n+1}|^2 > 1e300``, ``y_{n+1}`` has a NaN, or ``fm``
    is not finite. The fast memory's ring slot is written if its ring length (``M_SLOTS``)
    is positive.
    """
    d = V.shape[1]
    ss = 0.0
    tot = 0.0
    for i in range(d):
        v = V[YNEW, i]
        ss += v * v
        tot += fm[i]
    if not (ss <= _BLOWUP2 and math.isfinite(tot)):
        return False
    for i in range(d):
        V[FM, i] = fm[i]
        V[Y, i] = V[YNEW, i]
    n = _meta(V, M_N)
    m = _meta(V, M_SLOTS)
    if m > 0:
        row = _meta(V, M_MEM) + n % m  # state[0, s] = fp, state[1, s] = fm
        row_fm = row + _meta(V, M_J)
        for i in range(d):
            V[row, i] = V[FP, i]
            V[row_fm, i] = V[FM, i]
    if _meta(V, M_FUSED):
        dst = _meta(V, M_RING) + (n + 1) % _meta(V, M_CAP)
        for i in range(d):
            V[dst, i] = V[Y, i]
    _set_meta(V, M_N, n + 1)
    return True


# -- the fused step's call of a compiled rhs ---------------------------------------------------
def _call_typing(
    typingctx: Any, addr: Any, t: Any, x: Any, xd: Any, u: Any, p: Any, dx: Any
) -> Any:
    """``_call(addr, t, x, x_delayed, u, params, dx)``: the C function at ``addr`` called with
    ``t`` and the data pointers of the five arrays (a numba intrinsic: typing and code)."""
    arrays = (x, xd, u, p, dx)
    if not isinstance(addr, types.Integer) or not all(
        isinstance(a, types.Array) and a.dtype == types.float64 for a in arrays
    ):
        return None
    sig = types.void(addr, t, *arrays)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        dbl = ir.DoubleType()
        fnty = ir.FunctionType(ir.VoidType(), [dbl] + [dbl.as_pointer()] * 5)
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        tv = context.cast(builder, args[1], signature.args[1], types.float64)
        ptrs = [
            context.make_array(ty)(context, builder, val).data
            for ty, val in zip(signature.args[2:], args[2:], strict=True)
        ]
        builder.call(fn, [tv, *ptrs])
        return context.get_dummy_value()

    return sig, codegen


_call: Any = intrinsic(_call_typing) if intrinsic is not None else None


@njit
def _eval(V: Array, K: Any, P: Array, U: Array, t: float, src: Any, xd: Array, dst: Any) -> None:
    """``V[dst] = rhs(t, V[src], xd, U[0])``, block by block (a block without input reads
    ``U[2]``, zeros; a block's own delayed states are copied to the scratch at ``P[K[3]:]``)."""
    d = V.shape[1]
    for b in range(K[0]):
        row = 4 + 8 * b
        off, dim, r0, nd = K[row + 1], K[row + 2], K[row + 3], K[row + 4]
        u = U[0] if K[row + 5] else U[2]
        p = P[K[row + 6] : K[row + 6] + K[row + 7]]
        if off == 0 and dim == d and r0 == 0 and nd == xd.shape[0]:
            _call(K[row], t, V[src], xd, u, p, V[dst])  # every state, every delay: no copy
        else:  # the block's rows and columns, contiguous
            k = s0 = K[3]
            for r in range(nd):
                for i in range(dim):
                    P[k] = xd[r0 + r, off + i]
                    k += 1
            _call(K[row], t, V[src, off : off + dim], P[s0:k], u, p, V[dst, off : off + dim])


# -- the fused step -------------------------------------------------------------------------------
@njit
def step(V: Array, K: Any, P: Array, U: Array, YD: Array) -> bool:
    """One step; ``False`` (nothing committed) if the new state or its rhs is not finite."""
    d = V.shape[1]
    n = _meta(V, M_N)
    dt = P[0]
    t0 = n * dt
    t1 = (n + 1) * dt
    ft = K[2]
    fn = ft + 1
    # The rows as run-time integers: a constant argument would compile _eval once per value.
    y_, fp_, pred_, ynew_ = np.intp(Y), np.intp(FP), np.intp(PRED), np.intp(YNEW)
    # The left end: the last right end if the input did not change (the numpy path's
    # _same_input: equal values; a NaN is never equal), else the rhs with the new input.
    held = n > 0
    if held:
        for j in range(U.shape[1]):
            if not U[0, j] == U[1, j]:
                held = False
                break
    if held:
        for i in range(d):
            V[FP, i] = V[FM, i]
    else:
        _eval(V, K, P, U, t0, y_, YD[n & 1], fp_)
    yd1 = YD[(n + 1) & 1]
    predict(V, V[FP], V[HP], V[HC])  # also reads the new delayed states
    _eval(V, K, P, U, t1, pred_, yd1, ft)
    correct(V, V[ft])
    for _ in range(K[1]):
        _eval(V, K, P, U, t1, ynew_, yd1, ft)
        correct(V, V[ft])
    _eval(V, K, P, U, t1, ynew_, yd1, fn)
    if not finish(V, V[fn]):
        return False
    for j in range(U.shape[1]):
        U[1, j] = U[0, j]
    return True


def set_meta(V: Array, k: int, value: int) -> None:
    """Write integer ``k`` of ``V`` (from Python, at set-up)."""
    d = V.shape[1]
    V[META + k // d, k % d] = value
