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
  ring, ``n`` advanced.

The kernels do the numpy path's element-wise operations in its order (no FMA contraction,
``fastmath`` is off), and the lag sums themselves stay with the memory backends (BLAS), so
the compiled path gives the numpy path's trajectory **bit for bit**. The divergence check
sums left to right where numpy's dot product is BLAS's; it only decides whether to raise.

**Layout.** numba's dispatch costs about 0.15 us per argument, as much as a kernel's work,
so everything a step touches lives in one C-contiguous ``(rows, d)`` array ``V``: the named
rows below, then a few rows of integers stored as floats (exact below 2^53; read with
:func:`_meta`), the two alternating blocks of delayed states, the delay ring and the fast
memory's state ``(2, J, d)`` (:meth:`~fracsync.fde.fastmemory.FastMemory.move_state`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .._jit import njit

__all__ = [
    "correct",
    "finish",
    "layout",
    "predict",
    "predict_held",
    "predict_rows",
    "set_meta",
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


def layout(d: int, n_delays: int, ring: int, mem_rows: int) -> tuple[int, int, int, int]:
    """Row offsets ``(yd, ring, mem, total)`` of ``V`` for ``d`` states.

    ``ring`` rows of delay ring (0 if the kernels do not read the delays) and ``mem_rows``
    rows of fast-memory state (``2 J``, or 0).
    """
    meta_rows = -(-(M_LAGS + n_delays) // d)
    yd = META + meta_rows
    ring_at = yd + 2 * n_delays
    mem = ring_at + ring
    return yd, ring_at, mem, mem + mem_rows


@njit
def _meta(V: Array, k: int) -> int:
    d = V.shape[1]
    return int(V[META + k // d, k % d])


@njit
def _set_meta(V: Array, k: int, value: int) -> None:
    d = V.shape[1]
    V[META + k // d, k % d] = value


@njit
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


@njit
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


@njit
def correct(V: Array, f: Array) -> None:
    """``y_{n+1} = base + R1 f`` into row ``YNEW``."""
    d = V.shape[1]
    for i in range(d):
        V[YNEW, i] = V[BASE, i] + V[R1, i] * f[i]


@njit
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


#: Write integer ``k`` of ``V`` (from Python, at set-up).
set_meta = _set_meta
