r"""Multi-step predictions of a stateless fuzzy network fed back its own output.

A predictive controller rolls its model forward: with inputs
``z(k) = [s(k - l_1), ..., s(k - l_r), h_1, ..., h_m]`` (lags of one scalar signal first, then
inputs held constant over the horizon), the prediction ``y(k) = theta^T zeta(z(k))`` becomes
``s(k)`` for the later steps. :class:`HeldInputRollout` computes such rollouts for a batch of
held-input values at once (the NMPC's free and stepped responses) for an
:class:`~fracsync.fuzzy.network.FuzzyNetwork` **without recurrent state**
(``recurrence="none"`` or all recurrent weights 0), where a rollout needs no
snapshot/restore.

It returns **the network's own numbers, to the last bit**: the predictive controller's
step response divides differences of predictions by a small probing step and its increments
solve a system weighted by a small ``R``, which amplifies a one-ulp difference in a prediction
about a million times in ``u_p`` -- so anything but the same arithmetic would be visible. Every
floating-point operation of :meth:`FuzzyNetwork.regressor` is therefore kept, in the same order
(memberships ``exp(-a ((x - m)(x - m)))``, firing ``((mu_1 mu_2) mu_3) ...`` in input order,
``zeta = (f_lower + f_upper) / (1^T (f_lower + f_upper))`` with the same BLAS dot products,
``y = zeta^T theta``); what goes is the overhead around them:

* the held inputs' memberships are computed once per rollout, and each predicted value's
  memberships once (``s(k)`` is input 1 at step ``k + 1``, input 2 at step ``k + 2``, ...);
* all rows of the batch go through each elementwise operation together; the rule layer is one
  gather from a flat pool of memberships and ``n - 1`` products of contiguous rows (broadcast
  outer products on tiny arrays cost several times more per call);
* no snapshot/restore, no input validation, no allocation in the horizon loop.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .._jit import resolve_use_jit
from . import _kernels
from .membership import membership_coefficients
from .network import FuzzyNetwork

__all__ = ["HeldInputRollout", "RolloutKernelView", "is_stateless"]

Array = NDArray[np.float64]

_K = 2  # lower and upper membership


class RolloutKernelView(NamedTuple):
    """The arrays of the compiled rollout (:meth:`HeldInputRollout.kernel_view`).

    ``m`` and ``neg_a`` are the network's centres ``(n, N)`` and negated membership
    coefficients ``(2, n, N)`` (lower, upper), ``lags`` the lags of the leading inputs,
    ``scale`` the normalisation factor; ``out`` ``(max_batch, H)`` receives the rollouts and
    ``pos`` is the kernel's work array of memberships per position.
    """

    m: Array
    neg_a: Array
    lags: NDArray[np.intp]
    scale: float
    out: Array
    pos: Array


def is_stateless(network: Any) -> bool:
    """Whether ``network`` is a :class:`FuzzyNetwork` whose output depends on the input only
    (:attr:`FuzzyNetwork.is_stateless`; ``False`` for anything else)."""
    return isinstance(network, FuzzyNetwork) and network.is_stateless


class HeldInputRollout:
    r"""Batched rollouts ``y(t+1) .. y(t+H)`` of a stateless fuzzy network (module docstring).

    Parameters
    ----------
    network
        A stateless :class:`~fracsync.fuzzy.network.FuzzyNetwork` (:func:`is_stateless`) with
        ``len(lags) + n_held`` inputs. Its structure (centres, widths, fuzzification,
        normalisation) is read here, once; ``theta`` is passed to :meth:`run`.
    lags
        The positive lags ``l_1 .. l_r`` of the leading inputs (distinct).
    n_held
        Number of trailing inputs held over the horizon.
    horizon
        Number of steps ``H``.
    max_batch
        Largest number of rollouts per :meth:`run` call.
    use_jit
        Use the compiled kernel (:func:`fracsync.fuzzy._kernels.held_rollout`; ``None``: when
        :func:`fracsync._jit.jit_default`: on when numba is installed, off with ``FRACSYNC_JIT=0``).
        It agrees with the numpy path to a few ulps,
        not to the last bit (its sums run left to right, numpy's dot products are BLAS's).

    Examples
    --------
    >>> import numpy as np
    >>> from fracsync.fuzzy import RNT2FNN
    >>> net = RNT2FNN([[-1, 1], [-1, 1], [-5, 5]], (0.5, 1.0), recurrence="none")
    >>> roll = HeldInputRollout(net, lags=(1, 2), n_held=1, horizon=3)
    >>> theta = np.linspace(-1.0, 1.0, 8)
    >>> Y = roll.run(np.array([0.1, 0.2]), np.array([[2.0]]), theta)
    >>> y1 = net.regressor([0.2, 0.1, 2.0]).dot(theta)  # z(t+1) = [s(t), s(t-1), h]
    >>> y2 = net.regressor([y1, 0.2, 2.0]).dot(theta)
    >>> bool(Y[0, 0] == y1 and Y[0, 1] == y2)
    True
    """

    def __init__(
        self,
        network: FuzzyNetwork,
        lags: Sequence[int],
        n_held: int,
        horizon: int,
        *,
        max_batch: int = 2,
        use_jit: bool | None = None,
    ) -> None:
        if not is_stateless(network):
            raise ValueError("network must be a FuzzyNetwork without recurrent state")
        lg = tuple(int(v) for v in lags)
        if any(v < 1 for v in lg) or len(set(lg)) != len(lg):
            raise ValueError(f"lags must be distinct positive integers, got {lags!r}")
        n, N = network.n_inputs, network.n_mfs
        if len(lg) + n_held != n:
            raise ValueError(f"network has {n} inputs, not len(lags) + n_held = {len(lg) + n_held}")
        if horizon < 1 or max_batch < 1:
            raise ValueError("horizon and max_batch must be >= 1")
        self._lags, self._nh, self._H, self._Bmax = lg, int(n_held), int(horizon), int(max_batch)
        ne, nh, H, B = len(lg), self._nh, self._H, self._Bmax
        self._ne = ne
        L = self._L = max(lg, default=0)
        self._M = M = N**n
        sig_lo, sig_up = network.sigma
        # The coefficients exactly as the network computes them (same function, same inputs).
        a_lo, a_up = membership_coefficients(
            sig_lo,
            sig_up,
            network.input_sigma,
            network.fuzzification,  # type: ignore[arg-type]
        )
        neg_a = -np.stack([a_lo, a_up])  # (K, n, N)
        m = network.centers  # (n, N)
        self._scale = 0.5 if network.normalization == "paper" else 1.0
        # A flat pool of memberships: per position p (L measured values, then the predictions)
        # a block (row, lag input, lower/upper, MF) of B * F entries, then the held inputs'
        # memberships (row, lower/upper, held input, MF).
        F = self._F = ne * _K * N
        P = L + H
        self._m_e = np.ascontiguousarray(np.broadcast_to(m[:ne, None, :], (ne, _K, N))).ravel()
        self._na_e = np.ascontiguousarray(neg_a[:, :ne].transpose(1, 0, 2)).ravel()
        self._na_rows = np.tile(self._na_e, B)  # for the (row, entry) block of a position
        self._m_h = m[ne:]
        self._na_h = neg_a[:, ne:]
        held_base = P * B * F
        self._pool = np.empty(held_base + B * _K * nh * N)
        self._pos = self._pool[:held_base].reshape(P, B, F)
        self._gh = self._pool[held_base:].reshape(B, _K, nh, N)
        self._ones = np.ones(M)
        self._out = np.zeros((B, H))
        self._Z = np.empty((B, M))
        rules = network.rules  # (M, n), last input fastest
        # Per batch size b and step j: the gather index (n, 2bM) of every rule's factor,
        # column (k * b + r) * M + l for lower/upper k, row r, rule l (lower rules first, so
        # that lower + upper is one sum of two contiguous halves).
        self._plan: list[list[Array]] = []
        self._fire: list[Array] = []
        self._views: list[Any] = []
        self.use_jit = resolve_use_jit(use_jit)
        if self.use_jit:
            # The kernel's inputs, contiguous, built once.
            self._k_m = np.ascontiguousarray(m, dtype=np.float64)
            self._k_neg_a = np.ascontiguousarray(neg_a, dtype=np.float64)
            self._k_lags = np.asarray(lg, dtype=np.intp)
            self._k_pos = np.empty((P, ne, _K, N))
            self._k_mu = np.empty((_K, n, N))
            self._k_f = np.empty((_K, M))
        for b in range(1, B + 1):
            k_ = np.arange(_K)[:, None, None]
            r_ = np.arange(b)[None, :, None]
            steps = []
            for j in range(H):
                idx = np.empty((n, _K, b, M), dtype=np.intp)
                for i in range(n):
                    p_ = rules[:, i][None, None, :]
                    if i < ne:
                        pos = L + j - lg[i]
                        idx[i] = pos * B * F + r_ * F + (i * _K + k_) * N + p_
                    else:
                        idx[i] = held_base + r_ * (_K * nh * N) + (k_ * nh + i - ne) * N + p_
                steps.append(idx.reshape(n, _K * b * M))
            self._plan.append(steps)
            fire = np.empty(b * _K * M)
            self._fire.append(fire)
            # Views used by run() for this batch size, built once.
            Z = self._Z[:b]
            self._views.append(
                (
                    fire[: b * M],
                    fire[b * M :],
                    Z.reshape(-1),
                    list(Z),
                    list(self._out[:b]),
                    [
                        (list(self._pos[L + j, :b]), self._pos[L + j, :b].reshape(-1))
                        for j in range(H)
                    ],
                )
            )

    @property
    def horizon(self) -> int:
        return self._H

    def kernel_view(self) -> RolloutKernelView:
        """The compiled kernel's arrays (:class:`RolloutKernelView`); needs ``use_jit``."""
        if not self.use_jit:
            raise ValueError("kernel_view needs a rollout built with use_jit")
        return RolloutKernelView(
            self._k_m, self._k_neg_a, self._k_lags, self._scale, self._out, self._k_pos
        )

    @property
    def n_history(self) -> int:
        """Number of measured values :meth:`run` needs, ``max(lags)``."""
        return self._L

    def run(self, history: Array, held: Array, theta: Array) -> Array:
        """Roll ``b = len(held)`` rollouts forward ``H`` steps.

        Parameters
        ----------
        history
            The measured ``s(t - L + 1) .. s(t)``, ``L = max(lags)`` (oldest first).
        held
            The held inputs, shape ``(b, n_held)``, ``1 <= b <= max_batch``.
        theta
            The consequent parameters, shape ``(N^n,)``.

        Returns
        -------
        Array
            ``y(t+1) .. y(t+H)`` per rollout, shape ``(b, H)``: an internal buffer, valid
            until the next call.

        Raises
        ------
        FloatingPointError
            If a firing total is NaN (non-finite inputs or theta): the loop treats it
            as a divergence.
        """
        b = held.shape[0]
        if self.use_jit:
            out = self._out[:b]
            flag = _kernels.held_rollout(
                history,
                held,
                theta,
                self._k_m,
                self._k_neg_a,
                self._k_lags,
                self._scale,
                out,
                self._k_pos,
                self._k_mu,
                self._k_f,
            )
            if flag:
                raise FloatingPointError("a firing total is NaN (non-finite inputs or theta)")
            return out
        steps, fire = self._plan[b - 1], self._fire[b - 1]
        L, H, ne, nh, F = self._L, self._H, self._ne, self._nh, self._F
        sub, mult, exp, add, div = np.subtract, np.multiply, np.exp, np.add, np.divide
        m_e, na_e, na_rows = self._m_e, self._na_e, self._na_rows[: b * F]
        if nh:  # held inputs: memberships once per call
            gh = self._gh[:b]
            sub(held[:, None, :, None], self._m_h, gh)
            mult(gh, gh, gh)
            mult(gh, self._na_h, gh)
            exp(gh, gh)
        pos = self._pos
        if L:  # the measured history: the same for every row
            h = pos[:L, 0]
            sub(history[:, None], m_e, h)
            mult(h, h, h)
            mult(h, na_e, h)
            exp(h, h)
            for r in range(1, b):
                pos[:L, r] = h
        ones, scale = self._ones, self._scale
        pool = self._pool
        lower, upper, Zflat, zs, outs, dsts = self._views[b - 1]
        n = self._ne + nh
        rb = range(b)
        last = H - 1
        for j in range(H):
            # Rule layer: ((mu_1 mu_2) mu_3) ... in input order, lower and upper, all rows.
            # (Fancy indexing allocates G, but costs a third of take(..., out=G).)
            G = pool[steps[j]]
            if n > 1:
                mult(G[0], G[1], fire)
                for i in range(2, n):
                    mult(fire, G[i], fire)
            else:
                np.copyto(fire, G[0])
            add(lower, upper, Zflat)
            for r in rb:
                z = zs[r]
                tot = float(z.dot(ones))
                if tot > 0.0:
                    div(z, tot / scale, z)
                elif tot != 0.0:
                    raise FloatingPointError(
                        f"the firing total is {tot} (non-finite inputs or theta)"
                    )
                outs[r][j] = z.dot(theta)
            if j < last and ne:
                # Memberships of the new predictions under every lag input.
                dst_rows, dst = dsts[j]
                for r in rb:
                    sub(outs[r][j], m_e, dst_rows[r])
                mult(dst, dst, dst)
                mult(dst, na_rows, dst)
                exp(dst, dst)
        return self._out[:b]
