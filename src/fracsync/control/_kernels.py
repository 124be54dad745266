"""Compiled kernels of the predictive controller's fast path (the optional ``fast`` extra).

:func:`psi_rls_step` is step 1 of :meth:`PredictiveController.step` for a stateless fuzzy
``psi`` learnt by RLS: the regressor of the measured data, the a-priori prediction and the
RLS update, in one call. :func:`nmpc_fast_step` is steps 2-4: shift the measured error into
the history, both rollouts (:func:`fracsync.fuzzy._kernels.held_rollout`), the step
response (24), ``G`` (27), the Cholesky factor of ``G^T Q G + R`` and the increments ``dU``
(31). Numpy spends about a microsecond per call on these few-element arrays; here each part
is one call. The arithmetic is the numpy path's except for the order of the sums in the
dot and matrix products and in the Cholesky factorisation (plain loops instead of
BLAS/LAPACK), so the results agree to round-off (times the conditioning of
``G^T Q G + R`` for ``dU``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .._jit import njit
from ..fuzzy._kernels import held_rollout, rls_update, zeta_one

__all__ = ["nmpc_fast_step", "psi_rls_step"]

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]


@njit
def _factor(g: Array, q: float, Qm: Array, Rm: Array, W: Array, chol: Array) -> int:
    """``W = G^T Q`` and the upper Cholesky factor ``U`` of ``W G + R`` (``U^T U``), in place.

    ``q > 0`` is a scalar weight ``q I`` (else ``Qm``). Returns 0, or the order of the first
    non-positive pivot (as LAPACK's ``info``).
    """
    Nc, Np = W.shape
    G = np.zeros((Np, Nc))
    for k in range(Np):
        for j in range(min(k + 1, Nc)):
            G[k, j] = g[k - j]
    for j in range(Nc):
        for k in range(Np):
            if q > 0.0:
                W[j, k] = q * G[k, j]
            else:
                s = 0.0
                for i in range(Np):
                    s += Qm[k, i] * G[i, j]
                W[j, k] = s
    for i in range(Nc):  # the upper triangle of M = W G + R, then U row by row
        for j in range(i, Nc):
            s = 0.0
            for k in range(Np):
                s += W[i, k] * G[k, j]
            chol[i, j] = s + Rm[i, j]
    for i in range(Nc):
        s = chol[i, i]
        for k in range(i):
            s -= chol[k, i] * chol[k, i]
        if not s > 0.0:
            return i + 1
        d = math.sqrt(s)
        chol[i, i] = d
        for j in range(i + 1, Nc):
            t = chol[i, j]
            for k in range(i):
                t -= chol[k, i] * chol[k, j]
            chol[i, j] = t / d
        for j in range(i):
            chol[i, j] = 0.0
    return 0


@njit
def nmpc_fast_step(
    buf: Array,
    L: int,
    Lh: int,
    iuc: int,
    tail: IntArray,
    use_up: bool,
    e: float,
    u_c: float,
    du: float,
    new_g: bool,
    step_tol: float,
    theta: Array,
    m: Array,
    neg_a: Array,
    lags: IntArray,
    scale: float,
    out: Array,
    pos: Array,
    held: Array,
    q: float,
    Qm: Array,
    Rm: Array,
    W: Array,
    chol: Array,
    g: Array,
    dU: Array,
) -> int:
    """Steps 2-4 of the fast path; ``E_free`` is left in ``out[0]``, ``dU`` in ``dU``.

    ``buf`` is the controller's buffer ``[e(t-L+1) .. e(t) | predictions | u_c | u_p]``;
    the rollouts read its last ``Lh`` errors and the held inputs at ``tail``. With ``new_g``
    the step response (coefficients at the ``step_tol`` round-off floor set to 0) is written
    to ``g`` and ``W``, ``chol`` are refactored; otherwise the
    previous ones are used. Returns 0, 1 (a NaN firing total) or ``2 + info`` (not SPD).
    """
    for i in range(L - 1):  # 2. shift in e(t) and u_c(t)
        buf[i] = buf[i + 1]
    buf[L - 1] = e
    buf[iuc] = u_c
    nh = tail.shape[0]
    for i in range(nh):
        held[0, i] = buf[tail[i]]
        held[1, i] = held[0, i]
    if use_up:
        held[1, nh - 1] += du
    b = 2 if new_g else 1
    flag = held_rollout(buf[L - Lh : L], held[:b], theta, m, neg_a, lags, scale, out[:b], pos)
    if flag:
        return 1
    Nc, Np = W.shape
    if new_g:
        inv = 1.0 / du
        floor = 0.0
        for k in range(Np):  # the round-off floor of the differences (PredictiveController)
            floor = max(floor, abs(out[0, k]), abs(out[1, k]))
        floor *= step_tol
        for k in range(Np):
            diff = out[1, k] - out[0, k]
            g[k] = 0.0 if step_tol > 0.0 and abs(diff) <= floor else diff * inv
        info = _factor(g, q, Qm, Rm, W, chol)
        if info:
            return 2 + info
    for j in range(Nc):  # rhs = -(W E_free), then U^T y = rhs, U dU = y
        s = 0.0
        for k in range(Np):
            s += W[j, k] * out[0, k]
        dU[j] = -s
    for i in range(Nc):
        s = dU[i]
        for k in range(i):
            s -= chol[k, i] * dU[k]
        dU[i] = s / chol[i, i]
    for i in range(Nc - 1, -1, -1):
        s = dU[i]
        for k in range(i + 1, Nc):
            s -= chol[i, k] * dU[k]
        dU[i] = s / chol[i, i]
    return 0


@njit
def psi_rls_step(
    buf: Array,
    idx: IntArray,
    m_flat: Array,
    neg_a_flat: Array,
    gather: IntArray,
    scale: float,
    theta: Array,
    learn: bool,
    target: float,
    P: Array,
    theta_rls: Array,
    rho: float,
    max_trace: float,
    Pphi: Array,
    k: Array,
) -> tuple[float, int]:
    """Step 1 for a stateless ``psi``: ``(e_hat, flag)``; with ``learn``, RLS in place.

    ``psi``'s input is ``buf[idx]``; without recurrent state its memberships are the
    fuzzified ones (the recurrent forms with zero weights give the same numbers), so no
    state is read or written. ``theta`` is the controller's (for ``e_hat``); ``P``,
    ``theta_rls`` and the work buffers are the learner's (:func:`rls_update`). ``flag`` is 0,
    1 (the firing total is NaN) or 2 (the RLS error is not finite; nothing was changed).
    """
    x = np.empty(idx.shape[0])
    for i in range(idx.shape[0]):
        x[i] = buf[idx[i]]
    empty = np.empty(0)
    zeta, tot = zeta_one(
        x, m_flat, neg_a_flat, empty, empty, empty, 0, False, False, False, gather, scale
    )
    if not (tot > 0.0 or tot == 0.0):
        return 0.0, 1
    e_hat = 0.0
    for r in range(zeta.shape[0]):
        e_hat += zeta[r] * theta[r]
    if learn:
        e = rls_update(P, theta_rls, zeta, target, rho, max_trace, Pphi, k)
        if not math.isfinite(e):
            return e_hat, 2
    return e_hat, 0
