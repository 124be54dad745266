"""Compiled kernels of :meth:`FractionalStepper.step` (the optional ``fast`` extra).

A step of the stepper is a handful of operations on vectors of length ``d`` (4 in the
paper's examples) around two calls of the user's rhs. With numpy each of them is a ufunc
call of about a microsecond, which made the bookkeeping cost several times the memory's own
work. Here the work between two rhs calls is one kernel call:

* :func:`predict` -- ``fp`` stored, the predictor ``(y0 + pred) + B1 fp`` and the corrector's
  base ``(y0 + corr) + L1 fp``, and (on-grid delays with a constant history) the delayed
  states of the new sample read from the ring;
* :func:`correct` -- ``y_{n+1} = base + R1 f``;
* :func:`finish` -- the divergence check and, if it passes, the commit: ``fm`` and
  ``y_{n+1}`` stored, the fast memory's ring slot written, the sample pushed into the delay
  ring, ``n`` advanced.

The kernels do the numpy path's element-wise operations in its order (no FMA contraction,
``fastmath`` is off), and the lag sums themselves stay with the memory backends (BLAS), so
the compiled path gives the numpy path's trajectory **bit for bit**. The divergence check
sums left to right where numpy's dot product is BLAS's; it only decides whether to raise.

Everything a step touches with ``d`` columns lives in one C-contiguous array ``V`` (rows
named below) and every integer in ``I``, because numba's dispatch costs about 0.15 us per
argument.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .._jit import njit

__all__ = ["correct", "finish", "predict", "predict_held", "predict_rows"]

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

# Rows of V (HP, HC: the fast memory's lag sums, adjacent so that one product fills both).
Y0, B1, L1, R1, Y, FP, PRED, BASE, YNEW, FM, HIST, HP, HC = range(13)
N_ROWS = 13  # then two blocks of n_delays rows (delayed states, alternating), then the ring
# Entries of I.
I_N, I_ND, I_YD, I_RING, I_CAP, I_FUSED, I_SLOTS = range(7)
I_LAGS = 7  # then one lag (in samples) per delay

#: The square of the stepper's BLOWUP (1e150).
_BLOWUP2 = 1e300


@njit
def predict(V: Array, fp: Array, pred: Array, corr: Array, I: IntArray) -> None:
    """Store ``fp``, compute the predictor and the corrector's base; read the delayed states.

    The delayed states of sample ``n + 1`` go to block ``(n + 1) mod 2`` (only if
    ``I[I_FUSED]``: every delay a whole number of samples, constant history).
    """
    d = V.shape[1]
    for i in range(d):
        f = fp[i]
        V[FP, i] = f
        V[PRED, i] = (V[Y0, i] + pred[i]) + V[B1, i] * f
        V[BASE, i] = (V[Y0, i] + corr[i]) + V[L1, i] * f
    _delayed(V, I)


@njit
def predict_rows(V: Array, fp: Array, I: IntArray) -> None:
    """:func:`predict` with the lag sums in rows ``HP`` and ``HC`` of ``V`` (fewer arguments)."""
    d = V.shape[1]
    for i in range(d):
        f = fp[i]
        V[FP, i] = f
        V[PRED, i] = (V[Y0, i] + V[HP, i]) + V[B1, i] * f
        V[BASE, i] = (V[Y0, i] + V[HC, i]) + V[L1, i] * f
    _delayed(V, I)


@njit
def predict_held(V: Array, I: IntArray) -> None:
    """:func:`predict_rows` with ``fp`` the last step's ``fm`` (row ``FM``): the input is held."""
    d = V.shape[1]
    for i in range(d):
        f = V[FM, i]
        V[FP, i] = f
        V[PRED, i] = (V[Y0, i] + V[HP, i]) + V[B1, i] * f
        V[BASE, i] = (V[Y0, i] + V[HC, i]) + V[L1, i] * f
    _delayed(V, I)


@njit
def _delayed(V: Array, I: IntArray) -> None:
    d = V.shape[1]
    if I[I_FUSED]:
        n1 = I[I_N] + 1
        nd = I[I_ND]
        out = I[I_YD] + (n1 & 1) * nd
        ring, cap = I[I_RING], I[I_CAP]
        for k in range(nd):
            idx = n1 - I[I_LAGS + k]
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
def finish(V: Array, fm: Array, slots: Array, I: IntArray) -> bool:
    """Check ``y_{n+1}`` and ``fm``; if both are fine, commit the step and return ``True``.

    ``False`` (nothing changed) if ``|y_{n+1}|^2 > 1e300``, ``y_{n+1}`` has a NaN, or ``fm``
    is not finite. ``slots`` is the fast memory's state ``(2, J, d)`` when ``I[I_SLOTS]``
    (its ring length ``2W``) is positive, and is not touched otherwise.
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
    n = I[I_N]
    m = I[I_SLOTS]
    if m > 0:
        s = n % m
        for i in range(d):
            slots[0, s, i] = V[FP, i]
            slots[1, s, i] = V[FM, i]
    if I[I_FUSED]:
        dst = I[I_RING] + (n + 1) % I[I_CAP]
        for i in range(d):
            V[dst, i] = V[Y, i]
    I[I_N] = n + 1
    return True
