"""Compiled kernels of the fuzzy networks, the rollouts and RLS (the optional ``fast`` extra).

Each kernel does the arithmetic of its numpy counterpart in the same order wherever numpy
does it elementwise (memberships ``exp(-a ((x - m)(x - m)))``, firing ``((mu_1 mu_2) mu_3)
...`` in input order, ``zeta = (f_lower + f_upper) / (total / scale)``); the reductions
(dot products, the firing total, ``P phi``) are plain left-to-right sums instead of BLAS's
blocked ones, so results agree with the numpy path to a few ulps, not to the last bit.

They are compiled by :func:`fracsync._jit.njit` when numba is available and are plain (slow)
Python otherwise; callers use them only when their ``use_jit`` switch is on (which needs
:func:`fracsync._jit.jit_available`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .._jit import njit

__all__ = ["held_rollout", "rls_update", "zeta_one"]

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]


# Inlined into its two callers (small: numba's inlining copies the callee's IR, which costs
# more compile time than a separate function for large callees).
@njit(inline=True)
def _firing(mu: Array, f: Array) -> None:
    """Rule firing into ``f`` (``(2, N^n)``) from memberships ``mu`` (``(2, n, N)``).

    A Kronecker product built in place, last input fastest: rule ``(p_1 .. p_n)`` gets
    ``((mu_1 mu_2) mu_3) ...`` -- the numpy path's products, in its order.
    """
    n, N = mu.shape[1], mu.shape[2]
    for k in range(2):
        for j in range(N):
            f[k, j] = mu[k, 0, j]
        size = N
        for i in range(1, n):
            for a in range(size - 1, -1, -1):  # backwards: nothing is overwritten before use
                v = f[k, a]
                for j in range(N - 1, -1, -1):
                    f[k, a * N + j] = v * mu[k, i, j]
            size *= N


@njit(inline=True)  # compiled into each caller: once, not once more when linked
def zeta_one(
    x: Array,
    m_flat: Array,
    neg_a_flat: Array,
    oml_flat: Array,
    lam_flat: Array,
    z_flat: Array,
    rec: int,
    started: bool,
    sort: bool,
    commit: bool,
    gather: IntArray,
    scale: float,
    work: Array,
    zeta: Array,
) -> float:
    """One sample of :meth:`FuzzyNetwork._zeta_one`: ``zeta`` in place; returns the firing total.

    ``rec`` is 0 (none), 1 (convex) or 2 (paper). The flat arrays are laid out (lower/upper,
    input, MF); ``gather`` only gives the number of rules (its second axis is ``2 M``);
    ``work`` holds at least ``3 K + 2 M`` floats (``K`` flat entries, ``M`` rules), so that
    nothing is allocated. With ``commit`` and a recurrence, the state ``z_flat = lambda mu``
    is updated in place -- unless the total is NaN (then nothing moves, and the caller raises).
    """
    n = x.shape[0]
    K = m_flat.shape[0]
    nN = K // 2
    N = nN // n
    mu = work[:K]
    for q in range(K):
        d = x[(q % nN) // N] - m_flat[q]
        mu[q] = math.exp((d * d) * neg_a_flat[q])
    new = mu
    if rec != 0:
        new = work[K : 2 * K]
        for q in range(K):
            if not started:
                new[q] = mu[q]
            elif rec == 1:
                new[q] = oml_flat[q] * mu[q] + z_flat[q]
            else:
                new[q] = mu[q] + z_flat[q]
    lohi = new
    if sort:
        lohi = work[2 * K : 3 * K]
        for q in range(nN):
            lo, up = new[q], new[nN + q]
            lohi[q] = lo if lo <= up else up
            lohi[nN + q] = up if up >= lo else lo
    M = gather.shape[1] // 2
    f = work[3 * K : 3 * K + 2 * M].reshape((2, M))
    _firing(lohi.reshape((2, n, N)), f)
    tot = 0.0
    for r in range(M):
        s = f[0, r] + f[1, r]
        zeta[r] = s
        tot += s
    if tot > 0.0:
        den = tot / scale
        for r in range(M):
            zeta[r] = zeta[r] / den
    elif tot != 0.0:
        return tot
    if commit and rec != 0:
        for q in range(K):
            z_flat[q] = lam_flat[q] * new[q]
    return tot


@njit
def held_rollout(
    history: Array,
    held: Array,
    theta: Array,
    m: Array,
    neg_a: Array,
    lags: IntArray,
    scale: float,
    out: Array,
    pos: Array,
    mu: Array,
    f: Array,
) -> int:
    """The rollouts of :meth:`HeldInputRollout.run` into ``out`` (shape ``(b, H)``).

    ``m`` is ``(n, N)``, ``neg_a`` ``(2, n, N)`` (minus the membership coefficients);
    ``lags`` are the ``ne`` leading inputs' lags, the other ``nh = n - ne`` inputs are held.
    Work buffers: ``pos`` ``(L + H, ne, 2, N)`` (memberships of every measured or predicted
    value under every lag input), ``mu`` ``(2, n, N)`` and ``f`` ``(2, N^n)`` (the firing).
    Returns 0, or 1 if a firing total is NaN.
    """
    b, H = out.shape
    n, N = m.shape
    ne = lags.shape[0]
    nh = n - ne
    L = history.shape[0]
    M = N**n
    for p in range(L):  # the measured history: shared by every row
        for i in range(ne):
            for k in range(2):
                for j in range(N):
                    d = history[p] - m[i, j]
                    pos[p, i, k, j] = math.exp((d * d) * neg_a[k, i, j])
    for row in range(b):
        for ih in range(nh):  # held inputs: their memberships stay in mu for every step
            for k in range(2):
                for j in range(N):
                    d = held[row, ih] - m[ne + ih, j]
                    mu[k, ne + ih, j] = math.exp((d * d) * neg_a[k, ne + ih, j])
        for step in range(H):
            for i in range(ne):
                pl = L + step - lags[i]
                for k in range(2):
                    for j in range(N):
                        mu[k, i, j] = pos[pl, i, k, j]
            _firing(mu, f)
            tot = 0.0
            for r in range(M):
                tot += f[0, r] + f[1, r]
            acc = 0.0
            if tot > 0.0:
                den = tot / scale
                for r in range(M):
                    acc += ((f[0, r] + f[1, r]) / den) * theta[r]
            elif tot != 0.0:
                return 1
            out[row, step] = acc
            if step < H - 1:
                for i in range(ne):
                    for k in range(2):
                        for j in range(N):
                            d = acc - m[i, j]
                            pos[L + step, i, k, j] = math.exp((d * d) * neg_a[k, i, j])
    return 0


@njit
def rls_update(
    P: Array,
    theta: Array,
    phi: Array,
    target: float,
    rho: float,
    max_trace: float,
    Pphi: Array,
    k: Array,
) -> float:
    """One step of :meth:`RLS.update` in place on ``P`` and ``theta``; returns the error.

    ``max_trace <= 0`` means no bound. If the a-priori error is not finite nothing is changed
    (the caller raises).
    """
    n = theta.shape[0]
    e = 0.0
    for i in range(n):
        e += theta[i] * phi[i]
    e = target - e
    if not math.isfinite(e):
        return e
    den = 0.0
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += P[i, j] * phi[j]
        Pphi[i] = s
        den += phi[i] * s
    den = rho + den
    for i in range(n):
        k[i] = Pphi[i] / den
        theta[i] = theta[i] + k[i] * e
    for i in range(n):
        for j in range(n):
            P[i, j] = P[i, j] - k[i] * Pphi[j]
    if rho != 1.0:
        for i in range(n):
            for j in range(n):
                P[i, j] = P[i, j] / rho
    for i in range(n):  # symmetrise: (P + P^T) / 2, the upper triangle from the old values
        for j in range(i, n):
            v = (P[i, j] + P[j, i]) * 0.5
            P[i, j] = v
            P[j, i] = v
    if max_trace > 0.0:
        tr = 0.0
        for i in range(n):
            tr += P[i, i]
        if tr > max_trace:
            c = max_trace / tr
            for i in range(n):
                for j in range(n):
                    P[i, j] = P[i, j] * c
    return e
