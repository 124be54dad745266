"""Feedback design: the companion matrix (8), Matignon's condition and the Lyapunov matrix (37).

The error dynamics (7) are ``D^q e = A e + b (f + d - f_hat) + b u_c + b u_p`` with ``A`` the
companion matrix of the gain ``K``. The linear part is asymptotically stable when every
eigenvalue satisfies Matignon's condition ``|arg(eig(A))| > q pi / 2``; the stability proof of
Section 5 also needs a symmetric positive definite ``P`` with ``A^T P + P A = -H``, which exists
only when ``A`` is Hurwitz (a stronger requirement than Matignon's for ``q < 1``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

__all__ = [
    "check_matignon",
    "companion_matrix",
    "compensator_gain",
    "fractional_step",
    "input_vector",
    "lyapunov_P",
    "matignon_margin",
]

Array = NDArray[np.float64]


def fractional_step(order: float, dt: float) -> float:
    """``c = dt^q / Gamma(1 + q)``: the weight of one sample's held input in the order-``q``
    integral over that sample (the newest weight ``B[1]`` of the held-input ABM rule).

    One sample of an input ``v`` moves the controlled state by ``c v`` (eq. 7): the rule behind
    the compensator's boundary layer, the working predictor's nominal model, the time-delay
    estimate's inversion and ``fracsync setup``'s adaptation grid.
    """
    return float(dt**order / math.gamma(1.0 + order))


def compensator_gain(max_up: float, max_eps: float) -> float:
    """``G = Max_up + Max_eps`` (eq. 44): the compensator outweighs the predictive term's bound
    and the residual's."""
    return float(max_up) + float(max_eps)


def _gain_vector(K: Any, name: str = "K") -> Array:
    try:
        k = np.atleast_1d(np.asarray(K, dtype=np.float64))
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a vector of numbers, got {K!r}") from None
    if k.ndim != 1 or k.shape[0] < 1 or not np.all(np.isfinite(k)):
        raise ValueError(f"{name} must be a non-empty finite vector, got {K!r}")
    return k


def companion_matrix(K: Any) -> Array:
    r"""The matrix ``A`` of eq. (8) for the gain ``K = (k_1, ..., k_n)``.

    Ones on the superdiagonal and ``-K^T`` as the last row, so that ``D^q e = A e`` is the
    error dynamics of the law (6) without the other terms; its characteristic polynomial is
    ``s^n + k_n s^{n-1} + ... + k_1``.

    Examples
    --------
    >>> companion_matrix([900, 30])
    array([[   0.,    1.],
           [-900.,  -30.]])
    """
    k = _gain_vector(K)
    n = k.shape[0]
    A = np.zeros((n, n))
    A[np.arange(n - 1), np.arange(1, n)] = 1.0
    A[-1, :] = -k
    return A


def input_vector(n: int) -> Array:
    """The vector ``b = (0, ..., 0, 1)^T`` of eq. (8)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    b = np.zeros(int(n))
    b[-1] = 1.0
    return b


def _square(name: str, M: Any) -> Array:
    try:
        arr = np.atleast_2d(np.asarray(M, dtype=np.float64))
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a square matrix of numbers, got {M!r}") from None
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1] or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite square matrix, got shape {arr.shape}")
    return arr


def _order(q: Any) -> float:
    try:
        v = float(q)
    except (TypeError, ValueError):
        raise ValueError(f"q must be a number in (0, 1], got {q!r}") from None
    if not (math.isfinite(v) and 0.0 < v <= 1.0):
        raise ValueError(f"q must lie in (0, 1], got {q!r}")
    return v


def matignon_margin(A: Any, q: float) -> float:
    """``min |arg(eig(A))| - q pi / 2`` in radians (positive: Matignon's condition holds)."""
    A = _square("A", A)
    qv = _order(q)
    eig = np.linalg.eigvals(A)
    return float(np.min(np.abs(np.angle(eig)))) - qv * math.pi / 2


def check_matignon(A: Any, q: float, *, name: str = "A") -> float:
    r"""Check Matignon's stability condition ``|arg(eig(A))| > q pi / 2`` (Section 2).

    Parameters
    ----------
    A
        The error-dynamics matrix (e.g. :func:`companion_matrix` of ``K``).
    q
        Caputo order in (0, 1].
    name
        How to call the offending argument in the message (``"K"`` when ``A`` comes from K).

    Returns
    -------
    float
        The margin ``min |arg(eig(A))| - q pi/2`` in radians (> 0).

    Raises
    ------
    ValueError
        Naming the eigenvalue that violates the condition and by how much.
    """
    A = _square("A", A)
    qv = _order(q)
    eig = np.linalg.eigvals(A)
    args = np.abs(np.angle(eig))
    bound = qv * math.pi / 2
    worst = int(np.argmin(args))
    margin = float(args[worst]) - bound
    if not margin > 0.0:
        lam = complex(eig[worst])
        raise ValueError(
            f"{name} violates Matignon's condition |arg(eig(A))| > q*pi/2 for q = {qv:g}: "
            f"eigenvalue {lam.real:.6g}{lam.imag:+.6g}j has |arg| = {args[worst]:.6g} rad "
            f"({math.degrees(args[worst]):.4g} deg) <= {bound:.6g} rad "
            f"({math.degrees(bound):.4g} deg), short by {-margin:.3g} rad "
            f"({math.degrees(-margin):.3g} deg)"
        )
    return margin


def _check_spd(name: str, M: Array, *, rtol: float = 1e-10) -> None:
    scale = max(1.0, float(np.max(np.abs(M))))
    if not np.allclose(M, M.T, rtol=0.0, atol=rtol * scale):
        raise ValueError(f"{name} must be symmetric, got {M!r}")
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise ValueError(
            f"{name} must be positive definite; its eigenvalues are {np.linalg.eigvalsh(M)!r}"
        ) from None


def lyapunov_P(A: Any, H: Any = None) -> Array:
    r"""Solve the Lyapunov equation (37), ``A^T P + P A = -H``, for ``P``.

    Parameters
    ----------
    A
        The (Hurwitz) error-dynamics matrix of eq. (8).
    H
        A symmetric positive definite matrix (a scalar means ``H * I``; default ``I``).

    Returns
    -------
    ndarray
        The symmetric positive definite ``P``.

    Raises
    ------
    ValueError
        If ``H`` is not symmetric positive definite, or the solution ``P`` is not (which happens
        exactly when ``A`` is not Hurwitz: Matignon's condition alone is not enough here).
    """
    A = _square("A", A)
    n = A.shape[0]
    if H is None:
        Hm = np.eye(n)
    elif np.ndim(H) == 0:
        Hm = float(H) * np.eye(n)
    else:
        Hm = _square("H", H)
    if Hm.shape != (n, n):
        raise ValueError(f"H must have shape {(n, n)} to match A, got {Hm.shape}")
    _check_spd("H", Hm)
    # scipy solves a X + X a^H = q; with a = A^T and q = -H this is A^T P + P A = -H.
    P = scipy.linalg.solve_continuous_lyapunov(A.T, -Hm)
    P = 0.5 * (P + P.T)
    if not np.all(np.isfinite(P)):
        raise ValueError("the Lyapunov equation (37) has no solution for this A")
    try:
        np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        raise ValueError(
            "A must be Hurwitz for A^T P + P A = -H (37) to have a positive definite P; "
            f"eig(A) = {np.linalg.eigvals(A)!r}"
        ) from None
    return P
