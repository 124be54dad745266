"""Compiled kernels of the predictive controller's fast path (the optional ``fast`` extra).

:func:`psi_rls_step` is step 1 of :meth:`PredictiveController.step` for a stateless fuzzy
``psi`` learnt by RLS: the regressor of the measured data, the a-priori prediction and the
RLS update, in one call. :func:`nmpc_fast_step` is steps 2-4: shift the measured error into
the history, both rollouts (:func:`fracsync.fuzzy._kernels.held_rollout`), the step
response (24), ``G`` (27), the Cholesky factor of ``G^T Q G + R`` and the increments ``dU``
(31). Both work on the controller's float and int blocks (:func:`nmpc_layout`: constants,
state and work buffers, built once, so that a sample allocates nothing). Numpy spends about a
microsecond per call on these few-element arrays; here each part is one call. The arithmetic
is the numpy path's except for the order of the sums in the dot and matrix products and in
the Cholesky factorisation (plain loops instead of BLAS/LAPACK), so the results agree to
round-off (times the conditioning of
``G^T Q G + R`` for ``dU``).

(Over 500 lines: the package's compiled kernels, each the mirror of a numpy method named in
its docstring, kept in one module so that numba compiles and caches them together.)
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .._jit import njit
from ..fde._kernels import held_fast_step
from ..fuzzy._kernels import held_rollout, rls_update, zeta_one

__all__ = [
    "controller_law",
    "controller_layout",
    "controller_terms",
    "nmpc_fast_step",
    "nmpc_layout",
    "psi_rls_step",
    "working_layout",
    "working_sample",
    "working_work_size",
]

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]


@njit
def _factor(g: Array, q: float, Qm: Array, Rm: Array, W: Array, chol: Array, G: Array) -> int:
    """``G`` (27) from ``g``, ``W = G^T Q`` and the upper Cholesky factor ``U`` of ``W G + R``
    (``U^T U``), in place.

    ``q > 0`` is a scalar weight ``q I`` (else ``Qm``). Returns 0, or the order of the first
    non-positive pivot (as LAPACK's ``info``).
    """
    Nc, Np = W.shape
    for k in range(Np):
        for j in range(Nc):
            G[k, j] = g[k - j] if j <= k else 0.0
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


# The printed NMPC's compiled steps 2-4 (:func:`nmpc_fast_step`). Its float block ``fb``: the
# scalars (NP_*), then the parts NB_* (sizes from :func:`nmpc_layout`); its int block ``ib``:
# the sizes and switches (NI_*), the offsets of the parts (part ``k`` is ``fb[ib[NI_OFF + k] :
# ib[NI_OFF + k + 1]]``), then the buffer indices of the held inputs and the lags of psi's
# leading inputs.
# The blocks also serve step 1 (:func:`psi_rls_step`): its input, ``zeta`` and work buffer are
# parts NB_PX..NB_PWORK, and ``ib`` ends with psi's input indices into the buffer and its
# ``gather``. psi's memberships are stored once, in the network's flat layout (lower/upper,
# input, MF): the rollouts read the centres as its first half, ``(n, N)``, and the negated
# coefficients as ``(2, n, N)``.
NP_STEP_TOL, NP_Q, NP_SCALE = range(3)  # step_tol, q (-1: the matrix Q), psi's Nie-Tan scale
NP_N = 3
(NB_QM, NB_RM, NB_W, NB_CHOL, NB_G, NB_DU, NB_GM, NB_HELD, NB_OUT, NB_POS, NB_MU, NB_F,
 NB_MF, NB_NEGA, NB_PX, NB_PZETA, NB_PWORK) = range(17)  # fmt: skip
NI_L, NI_LH, NI_IUC, NI_UP, NI_NP, NI_NC, NI_N, NI_NMF, NI_NE, NI_P = range(10)
NI_OFF = 10
NI_TAIL = NI_OFF + 18  # 17 parts: 18 offsets


def nmpc_layout(Np: int, Nc: int, n: int, N: int, ne: int, P: int) -> list[int]:
    """The sizes of the parts ``NB_*`` of the printed NMPC's float block (:func:`nmpc_fast_step`,
    :func:`psi_rls_step`), which follow its ``NP_N`` scalars: ``Q`` (``Np x Np``), ``R``
    (``Nc x Nc``), ``W = G^T Q``, the Cholesky factor, the step response ``g``, the increments
    ``dU``, ``G`` (27), the held inputs of the two rollouts (``2 x nh``), the rollouts ``(2,
    Np)`` (``E_free`` first), the rollout's work buffers (memberships per position ``(P, ne, 2,
    N)``, ``(2, n, N)`` and the firing ``(2, N^n)``), psi's flat centres and negated
    coefficients (``2 n N`` each), and step 1's input (``n``), ``zeta`` (``N^n``) and work
    buffer."""
    M, nmu = N**n, 2 * n * N
    return [
        Np * Np, Nc * Nc, Nc * Np, Nc * Nc, Np, Nc, Np * Nc, 2 * (n - ne), 2 * Np,
        P * ne * 2 * N, 2 * n * N, 2 * M, nmu, nmu, n, M, 3 * nmu + 2 * M,
    ]  # fmt: skip


@njit
def nmpc_fast_step(
    buf: Array, e: float, u_c: float, du: float, new_g: bool, theta: Array, fb: Array, ib: IntArray
) -> int:
    """Steps 2-4 of the fast path (:meth:`PredictiveController._predict`): ``E_free`` is left
    in the first row of the part ``NB_OUT``, the increments in ``NB_DU``.

    ``buf`` is the controller's buffer ``[e(t-L+1) .. e(t) | predictions | u_c | u_p]``;
    the rollouts (:func:`~fracsync.fuzzy._kernels.held_rollout`) read its last ``Lh``
    errors and the held inputs at the indices ``ib[NI_TAIL:]``. With ``new_g`` the step
    response (coefficients at the ``step_tol`` round-off floor set to 0) is written to ``g``,
    and ``W`` and the Cholesky factor are refactored; otherwise the previous ones are used.
    ``fb`` and ``ib`` are the blocks of :func:`nmpc_layout` (the controller's own arrays,
    built once). Returns 0, 1 (a NaN firing total) or ``2 + info`` (not SPD).
    """
    o = ib[NI_OFF:NI_TAIL]
    L, Lh, iuc, use_up = ib[NI_L], ib[NI_LH], ib[NI_IUC], ib[NI_UP] != 0
    Np, Nc, n, N, ne, P = ib[NI_NP], ib[NI_NC], ib[NI_N], ib[NI_NMF], ib[NI_NE], ib[NI_P]
    nh = n - ne
    tail = ib[NI_TAIL : NI_TAIL + nh]
    lags = ib[NI_TAIL + nh : NI_TAIL + nh + ne]
    step_tol, q, scale = fb[NP_STEP_TOL], fb[NP_Q], fb[NP_SCALE]
    Qm = fb[o[NB_QM] : o[NB_QM + 1]].reshape((Np, Np))
    Rm = fb[o[NB_RM] : o[NB_RM + 1]].reshape((Nc, Nc))
    W = fb[o[NB_W] : o[NB_W + 1]].reshape((Nc, Np))
    chol = fb[o[NB_CHOL] : o[NB_CHOL + 1]].reshape((Nc, Nc))
    g = fb[o[NB_G] : o[NB_G + 1]]
    dU = fb[o[NB_DU] : o[NB_DU + 1]]
    held = fb[o[NB_HELD] : o[NB_HELD + 1]].reshape((2, nh))
    out = fb[o[NB_OUT] : o[NB_OUT + 1]].reshape((2, Np))
    for i in range(L - 1):  # 2. shift in e(t) and u_c(t)
        buf[i] = buf[i + 1]
    buf[L - 1] = e
    buf[iuc] = u_c
    for i in range(nh):
        held[0, i] = buf[tail[i]]
        held[1, i] = held[0, i]
    if use_up:
        held[1, nh - 1] += du
    b = 2 if new_g else 1
    flag = held_rollout(
        buf[L - Lh : L], held[:b], theta, fb[o[NB_MF] : o[NB_MF] + n * N].reshape((n, N)),
        fb[o[NB_NEGA] : o[NB_NEGA + 1]].reshape((2, n, N)), lags, scale, out[:b],
        fb[o[NB_POS] : o[NB_POS + 1]].reshape((P, ne, 2, N)),
        fb[o[NB_MU] : o[NB_MU + 1]].reshape((2, n, N)),
        fb[o[NB_F] : o[NB_F + 1]].reshape((2, N**n)),
    )  # fmt: skip
    if flag:
        return 1
    if new_g:
        inv = 1.0 / du
        floor = 0.0
        for k in range(Np):  # the round-off floor of the differences (PredictiveController)
            floor = max(floor, abs(out[0, k]), abs(out[1, k]))
        floor *= step_tol
        for k in range(Np):
            diff = out[1, k] - out[0, k]
            g[k] = 0.0 if step_tol > 0.0 and abs(diff) <= floor else diff * inv
        GM = fb[o[NB_GM] : o[NB_GM + 1]].reshape((Np, Nc))
        info = _factor(g, q, Qm, Rm, W, chol, GM)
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
    target: float,
    learn: bool,
    theta: Array,
    fb: Array,
    ib: IntArray,
    P: Array,
    theta_rls: Array,
    rho: float,
    max_trace: float,
    Pphi: Array,
    k: Array,
) -> tuple[float, int]:
    """Step 1 for a stateless ``psi``: ``(e_hat, flag)``; with ``learn``, RLS in place.

    ``psi``'s input is ``buf`` at the indices that end ``ib`` (the blocks of
    :func:`nmpc_layout`, which hold psi's flat memberships, ``gather`` and scale, and the work
    buffers); without recurrent state its memberships are the fuzzified ones (the recurrent
    forms with zero weights give the same numbers), so no state is read or written. ``theta``
    is the controller's (for ``e_hat``); ``P``, ``theta_rls`` and the work buffers ``Pphi``,
    ``k`` are the learner's (:func:`rls_update`). ``flag`` is 0, 1 (the firing total is NaN)
    or 2 (the RLS error is not finite; nothing was changed).
    """
    o = ib[NI_OFF:NI_TAIL]
    n, N, ne = ib[NI_N], ib[NI_NMF], ib[NI_NE]
    M = N**n
    base = NI_TAIL + (n - ne) + ne  # after the held inputs' indices and the lags
    idx = ib[base : base + n]
    gather = ib[base + n : base + n + n * 2 * M].reshape((n, 2 * M))
    x = fb[o[NB_PX] : o[NB_PX + 1]]
    for i in range(n):
        x[i] = buf[idx[i]]
    empty = fb[0:0]
    zeta = fb[o[NB_PZETA] : o[NB_PZETA + 1]]
    tot = zeta_one(
        x, fb[o[NB_MF] : o[NB_MF + 1]], fb[o[NB_NEGA] : o[NB_NEGA + 1]], empty, empty, empty,
        0, False, False, False, gather, fb[NP_SCALE], fb[o[NB_PWORK] : o[NB_PWORK + 1]], zeta,
    )  # fmt: skip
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


# -- the working predictor (fracsync.control.predictor.working) ------------------------------
# Layout of the float state ``kf`` of :func:`working_sample`.
WK_K = 0  # samples seen
WK_HAS_PHI = 1  # a regressor for the next prediction exists
WK_UPREV = 2  # the applied u(t-1)
WK_UP = 3  # the applied u_p(t-1)
WK_UCPREV = 4  # u_c of the last sample
WK_MSE = 5  # mse of psi, mse of persistence (2 entries)
WK_NSCORED = 7  # predictions scored
WK_EHAT = 8  # the last a-priori prediction of e_n
WK_ACTIVE = 9  # the gate at the last sample
WK_MSES = 10  # mse of the smoothed predictor (the noise floor's reference)
WK_EBAR = 11  # the exponentially smoothed e_n
WK_NF = 12

# Layout of ``ipar``: n, na, nb, Np, Nc, M, skill_window, compensator code; of ``par``: c, s_y,
# s_u, s_e, max_up, du, decay, 1 / skill_window, forgetting, u_c gain, u_c width.


def working_work_size(n: int, na: int, nb: int, Np: int, Nc: int, M: int, nmu: int) -> int:
    """Length of the work buffer of :func:`working_sample`."""
    p = 1 + na + (n - 1) + nb
    return 3 * n + 1 + na + nb + 2 * M * p + nmu + M + Np + Np * Nc + Nc * Nc + Nc


@njit(inline=True)
def _zeta_into(
    x: Array, m_flat: Array, neg_a: Array, gather: IntArray, scale: float, mu: Array, zeta: Array
) -> float:
    """The Nie-Tan regressor of a stateless network (``FuzzyNetwork._zeta_one``'s arithmetic).

    Memberships ``exp(((x - m)(x - m)) * -a)`` per flat entry (lower/upper, input, MF), firing
    by the products in input order, ``zeta = (lower + upper) / (total / scale)``. Returns the
    total (NaN: not finite; 0: no rule fires and ``zeta = 0``).
    """
    K = m_flat.shape[0]
    nz = x.shape[0]
    M = zeta.shape[0]
    tot = 0.0
    if nz == 1:  # psi's one input: no index arithmetic (integer divisions cost more than exp)
        x0 = x[0]
        for q in range(K):
            d = x0 - m_flat[q]
            mu[q] = math.exp((d * d) * neg_a[q])
        for r in range(M):
            zeta[r] = mu[gather[0, r]] + mu[gather[0, M + r]]
            tot += zeta[r]
    else:
        nN = K // 2
        N = nN // nz
        for q in range(K):
            d = x[(q % nN) // N] - m_flat[q]
            mu[q] = math.exp((d * d) * neg_a[q])
        for r in range(M):
            lo = mu[gather[0, r]]
            up = mu[gather[0, M + r]]
            for i in range(1, nz):
                lo *= mu[gather[i, r]]
                up *= mu[gather[i, M + r]]
            zeta[r] = lo + up
            tot += zeta[r]
    if tot > 0.0:
        den = tot / scale
        for r in range(M):
            zeta[r] = zeta[r] / den
    elif tot == 0.0:
        for r in range(M):
            zeta[r] = 0.0
    return tot


@njit
def _working_phi(
    dyl: Array,
    dE: Array,
    dul: Array,
    y: float,
    sy: float,
    su: float,
    se: float,
    m_flat: Array,
    neg_a: Array,
    gather: IntArray,
    scale: float,
    x1: Array,
    mu: Array,
    zeta: Array,
    Phi: Array,
) -> float:
    """``kron(zeta(y / s_e), phi)`` into ``Phi``; returns the firing total."""
    x1[0] = y / se
    tot = _zeta_into(x1, m_flat, neg_a, gather, scale, mu, zeta)
    na, nb, n1 = dyl.shape[0], dul.shape[0], dE.shape[0] - 1
    p = 1 + na + n1 + nb
    for r in range(zeta.shape[0]):
        z = zeta[r]
        b = r * p
        Phi[b] = z * 1.0
        for i in range(na):
            Phi[b + 1 + i] = z * (dyl[i] / sy)
        for i in range(n1):
            Phi[b + 1 + na + i] = z * (dE[i] / sy)
        for i in range(nb):
            Phi[b + 1 + na + n1 + i] = z * (dul[i] / su)
    return tot


@njit(inline=True)
def _surface(Pb: Array, e: Array) -> float:
    """``s = e^T P b``, summed left to right (numpy's order for these short vectors)."""
    s = 0.0
    for i in range(e.shape[0]):
        s += Pb[i] * e[i]
    return s


@njit(inline=True)
def _shaped(code: int, gain: float, r: float) -> float:
    """``-gain * phi(r)`` of a compensator: ``phi`` is sign (1), tanh (2) or the saturation
    (3); 0 is no compensator (the codes of ``working._UC_CODES``)."""
    if code == 0:
        return 0.0
    if code == 1:
        return -gain * (1.0 if r > 0.0 else (-1.0 if r < 0.0 else 0.0))
    if code == 2:
        return -gain * math.tanh(r)
    return -gain * min(1.0, max(-1.0, r))


@njit(inline=True)
def _uc_law(code: int, gain: float, width: float, Pb: Array, e: Array) -> float:
    """The rollout's model of ``u_c`` (``CompensatorModel``): a sign compensator by its
    average over the boundary layer ``width``, i.e. the saturation."""
    if code == 0:
        return 0.0
    return _shaped(2 if code == 2 else 3, gain, _surface(Pb, e) / width)


@njit
def _working_rollout(
    e0: Array,
    dE0: Array,
    dyl0: Array,
    dul0: Array,
    du0: float,
    uc0: float,
    theta: Array,
    par: Array,
    ucode: int,
    K: Array,
    Pb: Array,
    m_flat: Array,
    neg_a: Array,
    gather: IntArray,
    scale: float,
    e: Array,
    dE: Array,
    dyl: Array,
    dul: Array,
    x1: Array,
    mu: Array,
    zeta: Array,
    Phi: Array,
    out: Array,
) -> float:
    """``e_1(t+1 .. t+Np)`` into ``out`` (``WorkingPredictiveController._rollout``)."""
    n = e0.shape[0]
    na, nb = dyl0.shape[0], dul0.shape[0]
    c, sy, su, se = par[0], par[1], par[2], par[3]
    for i in range(n):
        e[i] = e0[i]
        dE[i] = dE0[i]
    for i in range(na):
        dyl[i] = dyl0[i]
    dul[0] = du0
    for i in range(1, nb):
        dul[i] = dul0[i - 1]
    uc_prev = uc0
    bad = 0.0
    p = 1 + na + (n - 1) + nb
    ph = Phi[:p]  # phi itself: kron(zeta, phi) . theta is summed rule by rule below
    for k in range(out.shape[0]):
        # _working_phi's products and the dot product's order, without storing kron(zeta, phi)
        x1[0] = e[n - 1] / se
        tot = _zeta_into(x1, m_flat, neg_a, gather, scale, mu, zeta)
        if not (tot >= 0.0):
            bad = tot
        ph[0] = 1.0
        for i in range(na):
            ph[1 + i] = dyl[i] / sy
        for i in range(n - 1):
            ph[1 + na + i] = dE[i] / sy
        for i in range(nb):
            ph[n + na + i] = dul[i] / su
        acc = 0.0
        for r in range(zeta.shape[0]):
            z = zeta[r]
            b = r * p
            for i in range(p):
                acc += (z * ph[i]) * theta[b + i]
        dy = sy * acc
        for i in range(n - 1):  # the kinematics of (5), from the old increments
            dE[i] = dE[i] + c * dE[i + 1]
        dE[n - 1] = dy
        for i in range(n):
            e[i] += dE[i]
        out[k] = e[0]
        for i in range(na - 1, 0, -1):
            dyl[i] = dyl[i - 1]
        dyl[0] = dy
        u_c = _uc_law(ucode, par[9], par[10], Pb, e)
        du = 0.0
        for i in range(n):
            du -= K[i] * dE[i]
        du = du + (u_c - uc_prev)
        uc_prev = u_c
        for i in range(nb - 1, 0, -1):
            dul[i] = dul[i - 1]
        dul[0] = du
    return bad


# Layout of the int block ``ib`` of :func:`working_sample`: the sizes
# (``WI_NPAR`` entries), the number of memberships, the offsets of the parts of the float block
# ``fb`` (part ``k`` of :func:`working_layout` is ``fb[ib[WI_OFF + k] : ib[WI_OFF + k + 1]]``),
# then the antecedents' ``gather`` (``2 M`` entries: one input).
WI_NPAR = 8
WI_NMU = 8
WI_OFF = 9
WI_GATHER = WI_OFF + 15
(WB_KF, WB_PAR, WB_K, WB_PB, WB_SLL, WB_SL1, WB_MF, WB_NEGA,
 WB_KV, WB_P, WB_WORK, WB_EF, WB_G, WB_DU) = range(14)  # fmt: skip
WP_SCALE = 11  # ``par``: the last entry is the antecedents' normalisation scale
WP_NPAR = 12


def working_layout(n: int, na: int, nb: int, Np: int, Nc: int, M: int, nmu: int) -> list[int]:
    """The sizes of the parts ``WB_*`` of the float block of :func:`working_sample`."""
    p = 1 + na + (n - 1) + nb
    Mp = M * p
    return [
        WK_NF,  # kf: the float state (WK_* indices)
        WP_NPAR,  # par
        n,  # K
        n,  # P b
        Nc * Nc,  # S L^T L + R I
        Nc,  # S L^T 1
        nmu,  # the antecedents' centres (flat)
        nmu,  # their negated coefficients (flat)
        2 * Mp + na + nb + 2 * n,  # kv: theta | Phi | dyl | dul | e | dE
        Mp * Mp,  # the RLS covariance
        working_work_size(n, na, nb, Np, Nc, M, nmu),
        Np,  # E_free
        Np,  # g
        Nc,  # dU
    ]


@njit
def working_sample(ev: Array, u_c: float, u_rest: float, fb: Array, ib: IntArray) -> int:
    """One sample of :meth:`WorkingPredictiveController.step`; ``u_p`` is left in ``kf``.

    ``fb`` is the controller's float block (parts ``WB_*`` of :func:`working_layout`): ``kf``
    the float state (``WK_*`` indices), ``par`` (``c, s_y, s_u, s_e, Max_up, du, decay, 1 /
    skill_window, forgetting, u_c gain, u_c width, scale``), ``K``, ``P b``, ``SLL`` and ``SL1``
    the constant parts of the normal equations, the antecedents' flat centres and negated
    coefficients (:class:`~fracsync.fuzzy.network.NetworkKernelView`), ``kv`` the vectors
    ``theta | Phi | dyl | dul | e | dE``, the RLS covariance ``P``, a work buffer of
    :func:`working_work_size`, and ``Ef``, ``g``, ``dU``, which receive the free response, the
    step response and the increments when the gate is open. ``ib`` (``WI_*``) holds the sizes
    ``n, na, nb, Np, Nc, M, skill_window``, the compensator's code, the offsets of the parts
    and the antecedents' ``gather``. Returns 0, 1 if a prediction or the RLS error is not
    finite (the state may have moved), or 2 if ``ev``, ``u_c`` or ``u_rest`` is not finite
    (nothing moved).
    """
    ok = math.isfinite(u_c) and math.isfinite(u_rest)
    for i in range(ev.shape[0]):
        ok = ok and math.isfinite(ev[i])
    if not ok:
        return 2
    ipar = ib
    Nc_, M_ = ib[4], ib[5]
    kf = fb[ib[WI_OFF + WB_KF] : ib[WI_OFF + WB_KF + 1]]
    kv = fb[ib[WI_OFF + WB_KV] : ib[WI_OFF + WB_KV + 1]]
    Pf = fb[ib[WI_OFF + WB_P] : ib[WI_OFF + WB_P + 1]]
    Mp_ = int(math.sqrt(Pf.shape[0]) + 0.5)
    P = Pf.reshape((Mp_, Mp_))
    par = fb[ib[WI_OFF + WB_PAR] : ib[WI_OFF + WB_PAR + 1]]
    K = fb[ib[WI_OFF + WB_K] : ib[WI_OFF + WB_K + 1]]
    Pb = fb[ib[WI_OFF + WB_PB] : ib[WI_OFF + WB_PB + 1]]
    SLL = fb[ib[WI_OFF + WB_SLL] : ib[WI_OFF + WB_SLL + 1]].reshape((Nc_, Nc_))
    SL1 = fb[ib[WI_OFF + WB_SL1] : ib[WI_OFF + WB_SL1 + 1]]
    m_flat = fb[ib[WI_OFF + WB_MF] : ib[WI_OFF + WB_MF + 1]]
    neg_a = fb[ib[WI_OFF + WB_NEGA] : ib[WI_OFF + WB_NEGA + 1]]
    gather = ib[WI_GATHER : WI_GATHER + 2 * M_].reshape((1, 2 * M_))
    scale = par[WP_SCALE]
    work = fb[ib[WI_OFF + WB_WORK] : ib[WI_OFF + WB_WORK + 1]]
    Ef = fb[ib[WI_OFF + WB_EF] : ib[WI_OFF + WB_EF + 1]]
    g = fb[ib[WI_OFF + WB_G] : ib[WI_OFF + WB_G + 1]]
    dU = fb[ib[WI_OFF + WB_DU] : ib[WI_OFF + WB_DU + 1]]
    n, na, nb, Np, Nc, M, win, ucode = (
        ipar[0],
        ipar[1],
        ipar[2],
        ipar[3],
        ipar[4],
        ipar[5],
        ipar[6],
        ipar[7],
    )
    p = 1 + na + (n - 1) + nb
    Mp = M * p
    sy, su, se = par[1], par[2], par[3]
    theta = kv[:Mp]
    Phi = kv[Mp : 2 * Mp]
    o = 2 * Mp
    dyl = kv[o : o + na]
    o += na
    dul = kv[o : o + nb]
    o += nb
    e = kv[o : o + n]
    o += n
    dE = kv[o : o + n]
    # work buffers
    w = 0
    we = work[w : w + n]
    w += n
    wdE = work[w : w + n]
    w += n
    wdyl = work[w : w + na]
    w += na
    wdul = work[w : w + nb]
    w += nb
    wPhi = work[w : w + Mp]
    w += Mp
    Pphi = work[w : w + Mp]
    w += Mp
    nmu = m_flat.shape[0]
    mu = work[w : w + nmu]
    w += nmu
    zeta = work[w : w + M]
    w += M
    Es = work[w : w + Np]
    w += Np
    G = work[w : w + Np * Nc].reshape((Np, Nc))
    w += Np * Nc
    Mx = work[w : w + Nc * Nc].reshape((Nc, Nc))
    w += Nc * Nc
    rhs = work[w : w + Nc]
    w += Nc
    newE = work[w : w + n]
    w += n
    x1 = work[w : w + 1]
    k = int(kf[WK_K])
    kvec = wPhi  # RLS gain vector (wPhi is free outside the rollouts)
    # 1. score and learn (eqs. 19-20)
    if k > 0:
        for i in range(n):
            newE[i] = ev[i] - e[i]
        dy = newE[n - 1]
        if kf[WK_HAS_PHI] != 0.0:
            acc = 0.0
            for i in range(Mp):
                acc += Phi[i] * theta[i]
            e_hat = e[n - 1] + sy * acc
            kf[WK_EHAT] = e_hat
            err = ev[n - 1] - e_hat
            a = par[7]
            errs = ev[n - 1] - kf[WK_EBAR]
            kf[WK_MSE] += a * (err * err - kf[WK_MSE])
            kf[WK_MSE + 1] += a * (dy * dy - kf[WK_MSE + 1])
            kf[WK_MSES] += a * (errs * errs - kf[WK_MSES])
            kf[WK_NSCORED] += 1.0
            r = rls_update(P, theta, Phi, dy / sy, par[8], -1.0, Pphi, kvec)
            if not math.isfinite(r):
                return 1
        kf[WK_EBAR] += par[7] * (ev[n - 1] - kf[WK_EBAR])
        for i in range(na - 1, 0, -1):
            dyl[i] = dyl[i - 1]
        dyl[0] = dy
    else:
        for i in range(n):
            newE[i] = 0.0
        kf[WK_EBAR] = ev[n - 1]
    for i in range(n):
        dE[i] = newE[i]
        e[i] = ev[i]
    ready = k >= max(na, nb)
    active = (
        ready and kf[WK_NSCORED] >= win and kf[WK_MSE] < kf[WK_MSE + 1] and kf[WK_MSE] < kf[WK_MSES]
    )
    # 2.-4. the NMPC while the gate is open
    u_p_prev = kf[WK_UP]
    du_held = (u_rest + u_p_prev - kf[WK_UPREV]) if k > 0 else 0.0
    u_p = par[6] * u_p_prev
    if active:
        du = par[5]
        for r in range(2):  # the free response (into Ef) and the stepped one (into Es)
            out = Ef if r == 0 else Es
            bad = _working_rollout(e, dE, dyl, dul, du_held + r * du, u_c, theta, par, ucode,
                                   K, Pb, m_flat, neg_a, gather, scale, we, wdE, wdyl, wdul,
                                   x1, mu, zeta, wPhi, out)  # fmt: skip
            if bad != 0.0:
                return 1
        for i in range(Np):
            g[i] = (Es[i] - Ef[i]) / du
        for i in range(Np):
            for j in range(Nc):
                G[i, j] = g[i - j] if i >= j else 0.0
        for a_ in range(Nc):  # G^T G + S L^T L + R I and -(G^T E_free + S L^T 1 u_p)
            s = 0.0
            for i in range(Np):
                s += G[i, a_] * Ef[i]
            rhs[a_] = -(s + SL1[a_] * u_p_prev)
            for b_ in range(Nc):
                s = 0.0
                for i in range(Np):
                    s += G[i, a_] * G[i, b_]
                Mx[a_, b_] = s + SLL[a_, b_]
        for i in range(Nc):  # Cholesky (SPD: R > 0) and the two triangular solves
            s = Mx[i, i]
            for q in range(i):
                s -= Mx[i, q] * Mx[i, q]
            if not s > 0.0:
                return 1
            d = math.sqrt(s)
            Mx[i, i] = d
            for j in range(i + 1, Nc):
                t = Mx[j, i]
                for q in range(i):
                    t -= Mx[j, q] * Mx[i, q]
                Mx[j, i] = t / d
        for i in range(Nc):
            s = rhs[i]
            for q in range(i):
                s -= Mx[i, q] * dU[q]
            dU[i] = s / Mx[i, i]
        for i in range(Nc - 1, -1, -1):
            s = dU[i]
            for q in range(i + 1, Nc):
                s -= Mx[q, i] * dU[q]
            dU[i] = s / Mx[i, i]
        u_p = min(par[4], max(-par[4], u_p_prev + dU[0]))
    # 5. the regressor of the next prediction, with the applied input
    u = u_rest + u_p
    du_t = (u - kf[WK_UPREV]) if k > 0 else 0.0
    for i in range(nb - 1, 0, -1):
        dul[i] = dul[i - 1]
    dul[0] = du_t
    if ready:
        tot = _working_phi(
            dyl, dE, dul, e[n - 1], sy, su, se, m_flat, neg_a, gather, scale, x1, mu, zeta, Phi
        )
        if not (tot >= 0.0):
            return 1
    kf[WK_HAS_PHI] = 1.0 if ready else 0.0
    kf[WK_UPREV] = u
    kf[WK_UP] = u_p
    kf[WK_UCPREV] = u_c
    kf[WK_ACTIVE] = 1.0 if active else 0.0
    kf[WK_K] = k + 1.0
    return 0


# -- the controller's sample: controller_terms, working_sample, controller_law -------------------
# ``cf``, the controller's float block: the outputs (CO_*), the scalars (CS_*), then the parts
# CB_* (sizes from :func:`controller_layout`); ``ci``, its int block: the sizes and switches
# (CI_*), the offsets of the parts of ``cf`` (part ``k`` is ``cf[ci[CI_OFF + k] : ci[CI_OFF + k
# + 1]]``), then the estimator's ``gather`` (``n_in`` rows of ``2 M``).
CO_U, CO_FHAT, CO_FB, CO_UC, CO_UP, CO_UREST = range(6)  # u, -f_hat, u_fb, u_c, u_p, u_rest
CS_GAMMA, CS_GAIN, CS_SCALE, CS_NSCALE = range(6, 10)  # gamma, u_c gain, 1 / width, Nie-Tan
CS_FHAT0 = 10  # the part of f_hat given from outside (the time-delay estimate; else 0)
# the composite law: gamma_p, B_1, normalised (1/0), the TDE, whether eps acts this sample (1/0)
CS_GP, CS_B1, CS_NORM, CS_TDE, CS_READY = range(11, 16)
CS_N = 16
(CB_K, CB_PB, CB_E, CB_MF, CB_NEGA, CB_OML, CB_LAM, CB_WORK, CB_ZETA, CB_UU, CB_Y0, CB_L1,
 CB_R1, CB_ZPREV, CB_UIN) = range(15)  # fmt: skip
CI_N, CI_CH, CI_UC, CI_NET, CI_LAW, CI_NIN, CI_M, CI_REC, CI_SORT, CI_COMP = range(10)
CI_OFF = 10
CI_GATHER = CI_OFF + 16  # 15 parts: 16 offsets


def controller_layout(n: int, n_mu: int, M: int) -> list[int]:
    """The sizes of the parts ``CB_*`` of the controller's float block (:func:`controller_terms`,
    :func:`controller_law`), which follow its ``CS_N`` outputs and scalars: ``K``, ``P b``
    (the surface of the compensator and of the law) and ``e`` (``n`` each), the estimator's
    ``m``, ``-a``, ``1 - lambda``, ``lambda`` (``n_mu`` flat memberships each), its work buffer
    and ``zeta`` (``M`` rules), the law's held input, ``theta(0)``, ``L1`` and ``R1``, and the
    composite law's ``zeta_{k-1}`` and input (``M`` each)."""
    return [n, n, n, n_mu, n_mu, n_mu, n_mu, 3 * n_mu + 2 * M, M, M, M, M, M, M, M]


@njit
def controller_terms(
    x: Array,
    y: Array,
    dqy: float,
    f_known: float,
    cf: Array,
    ci: IntArray,
    z_flat: Array,
    started: Array,
    theta: Array,
) -> int:
    """The terms of eq. (6) before ``u_p`` (:meth:`SynchronizingController.step`), in place.

    In the order of the numpy path: ``e = x - y`` (eq. 5; or its entry ``ci[CI_CH] >= 0``),
    ``u_fb = -K^T e``, ``f_hat = cf[CS_FHAT0] + theta^T zeta(x)`` (``cf[CS_FHAT0]``: the
    time-delay estimate of ``estimator.kind = "tde"``, else 0; eq. 17, the estimator's
    recurrent state advanced: :func:`~fracsync.fuzzy._kernels.zeta_one` on the network's
    :class:`~fracsync.fuzzy.network.SampleKernelView`), ``u_c`` (eq. 44) and ``u_rest``, the
    input without ``u_p``, into ``cf[CO_*]``. Returns 0, or 3 if ``zeta`` is not finite (``x``
    is not; nothing moved).

    The working predictor's :func:`working_sample` is called between this kernel and
    :func:`controller_law` rather than from either: linked into a caller, numba optimises a
    kernel's code again with it (one kernel calling the others added 50-60 % to Example 1's
    cold compile, ``benchmarks/bench_compile.py``).
    """
    n, ch = ci[CI_N], ci[CI_CH]
    o = ci[CI_OFF:CI_GATHER]
    K = cf[o[CB_K] : o[CB_K + 1]]
    Pb = cf[o[CB_PB] : o[CB_PB + 1]]
    e = cf[o[CB_E] : o[CB_E + 1]]
    if ch < 0:
        for i in range(n):
            e[i] = x[i] - y[i]
    else:
        e[0] = x[ch] - y[ch]
    acc = 0.0
    for i in range(n):
        acc += K[i] * e[i]
    u_fb = -acc
    f_hat = cf[CS_FHAT0]
    if ci[CI_NET] != 0:
        M = ci[CI_M]
        gather = ci[CI_GATHER : CI_GATHER + ci[CI_NIN] * 2 * M].reshape((ci[CI_NIN], 2 * M))
        rec = ci[CI_REC]
        zeta = cf[o[CB_ZETA] : o[CB_ZETA + 1]]
        tot = zeta_one(
            x, cf[o[CB_MF] : o[CB_MF + 1]], cf[o[CB_NEGA] : o[CB_NEGA + 1]],
            cf[o[CB_OML] : o[CB_OML + 1]], cf[o[CB_LAM] : o[CB_LAM + 1]], z_flat, rec,
            started[0] != 0.0, ci[CI_SORT] != 0, True, gather, cf[CS_NSCALE],
            cf[o[CB_WORK] : o[CB_WORK + 1]], zeta,
        )  # fmt: skip
        if not (tot > 0.0 or tot == 0.0):
            return 3
        if rec != 0:
            started[0] = 1.0
        for r in range(M):
            f_hat += zeta[r] * theta[r]
    # u_c of SignCompensator (sign of s) or SmoothCompensator (phi(s / width), as s * scale)
    code, s = ci[CI_UC], _surface(Pb, e)
    u_c = _shaped(code, cf[CS_GAIN], s if code == 1 else s * cf[CS_SCALE])
    cf[CO_UC] = u_c
    cf[CO_UREST] = -f_hat + u_fb + dqy + u_c - f_known  # eq. (6) without u_p
    cf[CO_FHAT] = -f_hat
    cf[CO_FB] = u_fb
    return 0


@njit
def controller_law(
    u_p: float,
    dqy: float,
    f_known: float,
    slot: int,
    cf: Array,
    ci: IntArray,
    theta_net: Array,
    tables: Array,
    flat: Array,
    theta: Array,
    state: Array,
) -> int:
    """The rest of :meth:`SynchronizingController.step` after :func:`controller_terms` and
    ``u_p``: one step of the adaptive law (40), ``D^q theta = gamma s zeta`` with ``s = e^T P
    b`` (:func:`~fracsync.fde._kernels.held_fast_step` on the law's
    :class:`~fracsync.fde.integrator.HeldStepView`, ring slot ``slot``; the new ``theta`` also
    copied into the network's ``theta_net``), and ``u`` (eq. 6) into ``cf[CO_U]``.

    With ``ci[CI_COMP]`` the composite law's step instead
    (:meth:`~fracsync.control.SynchronizingController._composite_step`, the same operations):
    the held input ``gamma s zeta_k + g eps zeta_{k-1}``, ``eps = TDE - theta^T zeta_{k-1}``, the
    prediction term only where ``cf[CS_READY]`` is set, then ``zeta_{k-1} = zeta_k``.

    Returns 0; 4 if ``s`` is not finite or 5 if the law's input is not (the law did not move).
    """
    o = ci[CI_OFF:CI_GATHER]
    if ci[CI_LAW] != 0:
        s = _surface(cf[o[CB_PB] : o[CB_PB + 1]], cf[o[CB_E] : o[CB_E + 1]])
        if not math.isfinite(s):
            return 4
        zeta = cf[o[CB_ZETA] : o[CB_ZETA + 1]]
        held, c = zeta, cf[CS_GAMMA] * s
        if ci[CI_COMP] != 0:
            held = cf[o[CB_UIN] : o[CB_UIN + 1]]
            zp = cf[o[CB_ZPREV] : o[CB_ZPREV + 1]]
            for r in range(held.shape[0]):
                held[r] = zeta[r] * c
            if cf[CS_READY] != 0.0:
                acc = 0.0
                for r in range(zp.shape[0]):
                    acc += theta[r] * zp[r]
                eps = cf[CS_TDE] - acc
                gp = cf[CS_GP]
                if cf[CS_NORM] != 0.0:
                    zz = 0.0
                    for r in range(zp.shape[0]):
                        zz += zp[r] * zp[r]
                    gp = gp / (1.0 + cf[CS_B1] * gp * zz)
                k = gp * eps
                for r in range(held.shape[0]):
                    held[r] += k * zp[r]
            for r in range(zp.shape[0]):
                zp[r] = zeta[r]
            c = 1.0
        ok = held_fast_step(
            held, c, cf[o[CB_UU] : o[CB_UU + 1]],
            cf[o[CB_Y0] : o[CB_Y0 + 1]], tables[slot], flat, cf[o[CB_L1] : o[CB_L1 + 1]],
            cf[o[CB_R1] : o[CB_R1 + 1]], theta, state, slot,
        )  # fmt: skip
        if not ok:
            return 5
        for r in range(theta.shape[0]):
            theta_net[r] = theta[r]
    cf[CO_U] = cf[CO_FHAT] + cf[CO_FB] + dqy + cf[CO_UC] + u_p - f_known  # (-f_hat) + ...
    cf[CO_UP] = u_p
    return 0
