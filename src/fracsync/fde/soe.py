r"""The sum-of-exponentials (SOE) approximation of the Caputo kernel that :mod:`.fastmemory` uses.

:func:`kernel_soe` returns ``theta^(q-1) ~ sum_l w_l exp(-lambda_l theta)`` on
``n0 <= theta <= Theta`` to a relative error ``tol`` (a :class:`KernelSOE`).

**Building the SOE** (all in samples, so it depends on ``q, n0, Theta, tol`` only, not on
``h``). From ``theta^(q-1) = 1/Gamma(1-q) int_0^inf s^(-q) e^(-s theta) ds`` and ``s = e^x``,

1. the trapezoidal rule in ``x`` on the *whole line*, step ``hx``. By Poisson summation its
   relative error is ``~ 2 |Gamma(1-q+2 pi i/hx)| / Gamma(1-q)`` for *every* ``theta``
   (scale invariance), so ``hx`` follows from ``tol`` (McLean 2018; Beylkin & Monzon 2010);
2. nodes with ``e^(-s n0)`` negligible are dropped (checked at ``theta = n0``, the worst case);
3. the infinite geometric tail of nodes with ``s * Theta < 1e-20`` is summed in closed form
   into one node at ``s = 0`` (a running sum). For ``q -> 1`` the weight ``s^(-q)`` decays
   so slowly towards ``s = 0`` that a truncated rule would need thousands of nodes there;
4. that zero node and all nodes with ``s <= C / Theta`` (where ``e^(-s theta)`` is a
   low-degree polynomial for ``theta <= Theta``) are replaced by the ``K``-point Gauss rule of
   their discrete measure (Lanczos with reorthogonalisation, Golub-Welsch). Nodes stay real
   and positive, weights positive: the recursion is stable and the sums do not cancel.
   ``C`` and ``K`` are chosen to minimise the node count.

The result is verified on a dense grid of ``theta`` and rebuilt with a finer ``hx`` if it
misses ``tol``. This is a reimplementation from the papers' mathematics (Jiang, Zhang, Zhang &
Zhang 2017 split the kernel the same way, using Gauss-Jacobi and Gauss-Legendre quadrature on
dyadic intervals instead of steps 1-4).

References
----------
Jiang, Zhang, Zhang & Zhang (2017), as in :mod:`.fastmemory`, and
W. McLean, "Exponential sum approximations for t^(-beta)", in Contemporary Computational
Mathematics, Springer (2018).
G. Beylkin, L. Monzon, "Approximation by exponential sums revisited", Appl. Comput. Harmon.
Anal. 28 (2010).
G. H. Golub, J. H. Welsch, "Calculation of Gauss quadrature rules", Math. Comp. 23 (1969).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy.special import gammaln, loggamma

from .._validation import check_scalar_order

__all__ = ["TOL_MIN", "KernelSOE", "kernel_soe"]

Array = NDArray[np.float64]

#: Smallest tolerance accepted: below it double-precision rounding dominates the check.
TOL_MIN = 1e-14

# Cluster boundaries C (nodes with s <= C / horizon are Gauss-compressed) tried when building.
_CLUSTER_C = (0.25, 1.0, 4.0, 16.0, 64.0, 256.0)
# Nodes with s * horizon below this are summed in closed form into the zero node.
_TAIL_DELTA = 1e-20
# e^(-s * n0) is exactly zero in double precision beyond this.
_S_N0_MAX = 800.0
_K_MAX = 40


@dataclass(frozen=True)
class KernelSOE:
    r"""A sum of exponentials ``theta^(q-1) ~ sum_l weights[l] * exp(-exponents[l] * theta)``.

    Attributes
    ----------
    order
        Caputo order ``q`` in (0, 1].
    lower, upper
        The range of ``theta`` (in samples) on which the relative error is bounded.
    tol
        The requested relative tolerance.
    exponents, weights
        Nodes ``lambda_l >= 0`` and weights ``w_l > 0`` (read-only).
    error
        The relative error measured on a dense grid of ``[lower, upper]``.
    """

    order: float
    lower: float
    upper: float
    tol: float
    exponents: Array
    weights: Array
    error: float

    @property
    def n_nodes(self) -> int:
        """Number of exponentials."""
        return int(self.exponents.shape[0])

    def __call__(self, theta: Array | float) -> Array:
        """Evaluate the sum at ``theta`` (any shape)."""
        th = np.asarray(theta, dtype=np.float64)
        out = np.exp(-np.multiply.outer(th, self.exponents)) @ self.weights
        return np.asarray(out, dtype=np.float64)


def _trapezoid_error(q: float, hx: float) -> float:
    """Relative error of the whole-line trapezoidal rule with step ``hx`` (Poisson summation)."""
    omega = 2.0 * math.pi / hx
    a = 1.0 - q
    ks = np.arange(1, 4)
    return float(2.0 * np.sum(np.exp(loggamma(a - 1j * ks * omega).real - gammaln(a))))


def _trapezoid_step(q: float, eps: float) -> float:
    """Largest step ``hx`` whose trapezoid error is at most ``eps`` (bisection)."""
    lo, hi = 1e-3, 4.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _trapezoid_error(q, mid) > eps:
            hi = mid
        else:
            lo = mid
    return lo


def _lanczos_jacobi(t: Array, w: Array, k: int) -> tuple[Array, Array]:
    """Jacobi matrix (diagonal, off-diagonal) of the discrete measure ``sum w_i delta(t_i)``.

    Lanczos on ``diag(t)`` started from ``sqrt(w)``, with full reorthogonalisation (twice is
    enough), which is the stable way to get the recurrence of a discrete measure.
    """
    n = t.shape[0]
    k = min(k, n)
    q_basis = np.zeros((n, k))
    alpha = np.zeros(k)
    beta = np.zeros(max(k - 1, 0))
    q_basis[:, 0] = np.sqrt(w / w.sum())
    for i in range(k):
        z = t * q_basis[:, i]
        alpha[i] = q_basis[:, i] @ z
        for _ in range(2):
            z -= q_basis[:, : i + 1] @ (q_basis[:, : i + 1].T @ z)
        if i + 1 < k:
            nz = float(np.linalg.norm(z))
            if nz <= 1e-300:  # the measure has only i + 1 points
                return alpha[: i + 1], beta[:i]
            beta[i] = nz
            q_basis[:, i + 1] = z / nz
    return alpha, beta


def _gauss_rule(alpha: Array, beta: Array, k: int, mass: float) -> tuple[Array, Array]:
    """``k``-point Gauss rule from the leading ``k x k`` Jacobi matrix (Golub-Welsch)."""
    jac = np.diag(alpha[:k]) + np.diag(beta[: k - 1], 1) + np.diag(beta[: k - 1], -1)
    nodes, vecs = np.linalg.eigh(jac)
    return nodes, mass * vecs[0] ** 2


def _build(q: float, lower: float, upper: float, eps_trap: float, tol: float) -> KernelSOE:
    """One SOE with the trapezoid error budget ``eps_trap`` (see the module docstring)."""
    hx = _trapezoid_step(q, eps_trap)
    scale = math.exp(-gammaln(1.0 - q))  # 1 / Gamma(1 - q)
    x_lo = math.log(_TAIL_DELTA / upper)
    x_hi = math.log(_S_N0_MAX / lower)
    x = np.arange(math.floor(x_lo / hx), math.ceil(x_hi / hx) + 1) * hx
    s = np.exp(x)
    w = hx * scale * np.exp((1.0 - q) * x)
    # Step 3: nodes x[0] - hx, x[0] - 2hx, ... summed as a geometric series at s = 0.
    w_zero = hx * scale * math.exp((1.0 - q) * (x[0] - hx)) / -math.expm1(-(1.0 - q) * hx)
    # Step 2: drop the largest exponents whose summed share at theta = lower is below budget.
    share = w * np.exp(-s * lower) * lower ** (1.0 - q)
    tail = np.cumsum(share[::-1])[::-1]
    keep = tail > tol / 8.0
    s, w = s[keep], w[keep]

    theta = np.geomspace(lower, upper, 1500)
    ref = theta ** (q - 1.0)
    best: tuple[int, float, Array, Array] | None = None
    for c in _CLUSTER_C:
        sc = c / upper
        cl = s <= sc
        tc = np.concatenate(([0.0], s[cl] / sc))  # scaled to [0, 1] for the Lanczos step
        wc = np.concatenate(([w_zero], w[cl]))
        exact = np.exp(-np.outer(theta, tc * sc)) @ wc
        alpha, beta = _lanczos_jacobi(tc, wc, _K_MAX)
        for k in range(1, alpha.shape[0] + 1):
            tn, wn = _gauss_rule(alpha, beta, k, float(wc.sum()))
            approx = np.exp(-np.outer(theta, tn * sc)) @ wn
            if np.max(np.abs(approx - exact) / ref) <= tol / 4.0:
                break
        else:
            continue
        lam = np.concatenate((np.maximum(tn, 0.0) * sc, s[~cl]))
        ww = np.concatenate((wn, w[~cl]))
        if best is None or lam.shape[0] < best[0]:
            best = (lam.shape[0], c, lam, ww)
    if best is None:  # pragma: no cover - the tail cluster always compresses
        raise RuntimeError(f"could not compress the SOE tail for q = {q}")
    _, _, lam, ww = best
    order = np.argsort(lam)
    lam, ww = lam[order], ww[order]
    # Verify on a denser grid (with both ends) than the one used for the choices.
    check = np.concatenate((np.geomspace(lower, upper, 6000), np.linspace(lower, lower + 4, 41)))
    approx = np.exp(-np.outer(check, lam)) @ ww
    err = float(np.max(np.abs(approx * check ** (1.0 - q) - 1.0)))
    for a in (lam, ww):
        a.setflags(write=False)
    return KernelSOE(q, lower, upper, tol, lam, ww, err)


@lru_cache(maxsize=128)
def kernel_soe(order: float, lower: float, upper: float, tol: float) -> KernelSOE:
    r"""Sum of exponentials for ``theta^(q-1)`` on ``[lower, upper]`` to relative error ``tol``.

    Parameters
    ----------
    order
        ``q`` in (0, 1]; ``q = 1`` gives the exact one-term sum ``1 = exp(-0 * theta)``.
    lower, upper
        ``0 < lower < upper``: the range of ``theta``.
    tol
        Relative tolerance, in ``[1e-14, 0.1]``.

    Returns
    -------
    KernelSOE
        Positive nodes and weights; ``.error <= tol`` as measured on a dense grid.

    Raises
    ------
    ValueError
        For arguments out of range.

    Examples
    --------
    >>> soe = kernel_soe(0.5, 33.0, 1e12, 1e-10)
    >>> soe.error <= 1e-10 and soe.n_nodes < 80
    True
    """
    q, lo, hi, eps = check_scalar_order(order), float(lower), float(upper), float(tol)
    if not (0.0 < lo < hi < math.inf):
        raise ValueError(f"need 0 < lower < upper < inf, got {lower!r}, {upper!r}")
    if not (TOL_MIN <= eps <= 0.1):
        raise ValueError(f"tol must lie in [{TOL_MIN:g}, 0.1], got {tol!r}")
    if q == 1.0:
        one = np.array([0.0]), np.array([1.0])
        for a in one:
            a.setflags(write=False)
        return KernelSOE(q, lo, hi, eps, one[0], one[1], 0.0)
    eps_trap = eps / 2.0
    for _ in range(6):
        soe = _build(q, lo, hi, eps_trap, eps)
        if soe.error <= eps:
            return soe
        eps_trap /= 4.0
    raise RuntimeError(  # pragma: no cover - the budgets leave a factor of 2 to spare
        f"SOE for q = {q} missed tol = {eps:g} (measured {soe.error:.3g})"
    )
