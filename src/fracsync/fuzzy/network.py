"""The recurrent non-singleton interval type-2 fuzzy neural network of Section 3 (eqs. 10-17).

Layers, for inputs ``x_1 .. x_n`` with ``N`` Gaussian MFs each:

1. fuzzification (eqs. 10-11) and membership (eq. 12): ``g = exp(-a (x_i - m_i^j)^2)`` for
   the lower and the upper membership, ``a`` set by the fuzzifier
   (:func:`~fracsync.fuzzy.membership.membership_coefficients`);
2. recurrence (eq. 12): ``mu(t) = (1 - lambda) g(t) + lambda mu(t-1)`` (``"convex"``, the
   default, stays in ``[0, 1]``), ``mu(t) = lambda mu(t-1) + g(t)`` (``"paper"``, bounded by
   ``1 / (1 - lambda)``) or ``mu = g`` (``"none"``);
3. rules (eqs. 13-14) over the full grid, ``M = N^n``, product t-norm;
4. Nie-Tan type reduction and output (eqs. 15-17): ``f = theta^T zeta``.

Rule order
    Rule ``l`` is the ``l``-th tuple of ``itertools.product(range(N), repeat=n)``: the MF index
    of the *last* input varies fastest, so ``l = sum_i p_i N^(n-1-i)``. :attr:`rules` lists
    the tuples.

Normalisation of ``zeta``
    ``normalization="nie-tan"`` (default): ``zeta_l = (lower_l + upper_l) / sum_k (lower_k +
    upper_k)``, which sums to 1 (Nie & Tan 2008; PyIT2FLS's ``NT_algorithm``).
    ``normalization="paper"``: half of that, as eqs. (15)-(17) give; it only rescales
    ``theta`` (docs/method.md, "Where the paper is ambiguous or wrong").

No rule fires
    When every firing degree is 0 (an input so far from every centre that the Gaussians
    underflow), ``zeta`` is the zero vector and :meth:`predict` returns 0 -- never NaN. This is
    also what PyIT2FLS's Nie-Tan reducer returns, and it leaves a learner without excitation
    instead of pulling every parameter. ``zeta`` therefore sums to 1 (or 1/2) whenever some
    rule fires, and to 0 otherwise.

State
    The recurrent memberships are the only state. After construction or :meth:`reset`, the
    first call sees ``mu(t-1) = g(t)`` in the convex form and ``mu(t-1) = 0`` in the paper's
    form, so in both it returns the non-recurrent memberships. :meth:`regressor` and
    :meth:`predict` advance the state; :meth:`peek` does not; :meth:`snapshot` and
    :meth:`restore` save and put back the state (for a predictive controller that rolls the
    model forward and rewinds). ``theta`` is not part of the state.

Batches
    A 2-D input of shape ``(T, n)`` is a *sequence* of ``T`` samples in time order: the result
    is what ``T`` successive one-sample calls would return (row ``t`` of the output), and the
    state ends where those calls would leave it. For a network without recurrence the samples
    are independent and the evaluation is fully vectorised; with recurrence only the
    recurrence itself runs in time order (a first-order linear filter,
    :func:`scipy.signal.lfilter`).

(Over 500 lines, kept whole: ``FuzzyNetwork`` is one class of about 430 lines whose forms of
eqs. (10)-(17), batch paths and kernel view share its arrays; RNT2FNN and RNT1FNN are thin.)
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .._jit import resolve_use_jit
from . import _kernels
from .membership import Fuzzification, membership_coefficients

__all__ = [
    "RNT1FNN",
    "RNT2FNN",
    "FuzzyEvaluation",
    "FuzzyNetwork",
    "NetworkKernelView",
    "Recurrence",
    "RecurrentState",
    "SampleKernelView",
    "nie_tan",
    "rule_firing",
]

Array = NDArray[np.float64]
Recurrence = Literal["none", "convex", "paper"]
Normalization = Literal["nie-tan", "paper"]

_LO, _UP = 0, 1  # index of the lower / upper membership along the leading axis
_CHUNK = 4096  # samples per block of a long sequence (working set in cache)


# -- building blocks (also usable on their own) ---------------------------------------------------
def rule_firing(mu: Array) -> Array:
    """Firing degrees of the full rule grid under the product t-norm (eq. 14).

    Parameters
    ----------
    mu
        Memberships of shape ``(..., n, N)``: input ``i``, MF ``j``. Leading axes broadcast
        (e.g. ``(2, n, N)`` for lower and upper, or ``(T, 2, n, N)``).

    Returns
    -------
    Array
        Shape ``(..., N**n)``; entry ``l`` is ``prod_i mu[..., i, p_i]`` with ``(p_1..p_n)`` the
        ``l``-th tuple of ``itertools.product(range(N), repeat=n)`` (last input fastest).
    """
    mu = np.asarray(mu, dtype=np.float64)
    lead, n = mu.shape[:-2], mu.shape[-2]
    f = mu[..., 0, :]
    for i in range(1, n):
        # Kronecker product along the last axis: a loop over inputs, never over rules.
        f = (f[..., :, None] * mu[..., i, None, :]).reshape(*lead, -1)
    return np.array(f, dtype=np.float64, copy=True)


def nie_tan(lower: Array, upper: Array, *, normalization: Normalization = "nie-tan") -> Array:
    """Nie-Tan regressor from firing intervals (eqs. 15-17).

    ``zeta_l = (lower_l + upper_l) / sum_k (lower_k + upper_k)``, so that the crisp output of
    rules with consequents ``w`` is ``w @ zeta`` (Nie & Tan 2008). With
    ``normalization="paper"`` the result is halved, as eqs. (15)-(17) print it.

    Parameters
    ----------
    lower, upper
        Lower and upper firing degrees, shape ``(..., M)``, ``0 <= lower <= upper``.
    normalization
        ``"nie-tan"`` (sums to 1) or ``"paper"`` (sums to 1/2).

    Returns
    -------
    Array
        ``zeta`` of shape ``(..., M)``; the zero vector where no rule fires.
    """
    scale = _scale(normalization)
    s = np.asarray(lower, dtype=np.float64) + np.asarray(upper, dtype=np.float64)
    tot = s.sum(axis=-1, keepdims=True)
    # Divide by tot / scale (tot may be subnormal: s * scale or 1 / tot would lose it).
    return np.divide(s, tot / scale, out=np.zeros_like(s), where=tot > 0)


def _scale(normalization: str) -> float:
    if normalization == "nie-tan":
        return 1.0
    if normalization == "paper":
        return 0.5
    raise ValueError(f"normalization must be 'nie-tan' or 'paper', got {normalization!r}")


# -- results and state --------------------------------------------------------------------------
@dataclass(frozen=True)
class FuzzyEvaluation:
    """Every layer of one evaluation (leading axis ``T`` for a sequence).

    Attributes
    ----------
    lower, upper
        Memberships after the recurrence (eq. 12), shape ``(n, N)``.
    firing_lower, firing_upper
        Firing degrees (eq. 14), shape ``(M,)``.
    zeta
        The regressor (eq. 17), shape ``(M,)``.
    """

    lower: Array
    upper: Array
    firing_lower: Array
    firing_upper: Array
    zeta: Array


class SampleKernelView(NamedTuple):
    """What a compiled caller needs to evaluate ``zeta`` of one sample, recurrence included,
    and to learn ``theta`` (:meth:`FuzzyNetwork.sample_view`).

    The evaluation is :func:`fracsync.fuzzy._kernels.zeta_one`'s: its arguments are ``x,
    m_flat, neg_a_flat, oml_flat, lam_flat, z_flat, recurrence, started[0] != 0, sort,
    commit, gather, scale, work, zeta`` (``work`` of ``3 K + 2 M`` floats, ``K =
    m_flat.size``; ``zeta`` of ``M``). A caller that commits a sample of a recurrent network
    sets ``started[0] = 1``, as :meth:`FuzzyNetwork.regressor` does.

    Attributes
    ----------
    m_flat, neg_a_flat, oml_flat, lam_flat
        The antecedents (flat ``(lower/upper, input, MF)``; see :class:`NetworkKernelView`), the
        recurrent weights ``lambda`` and ``1 - lambda`` (read).
    gather
        The rule layer's gather, ``(n, 2 M)`` (read).
    scale
        Nie-Tan's normalisation scale.
    recurrence
        0 (none), 1 (convex) or 2 (the paper's eq. 12).
    sort
        Whether the lower and upper recurrences are re-ordered per MF.
    z_flat
        The recurrent state ``lambda mu(t-1)`` (written on commit).
    started
        ``[1.0]`` once ``z_flat`` holds a sample, else ``[0.0]`` (written).
    theta
        The consequents' own array (a caller that learns them writes it).
    """

    m_flat: Array
    neg_a_flat: Array
    oml_flat: Array
    lam_flat: Array
    gather: NDArray[np.intp]
    scale: float
    recurrence: int
    sort: bool
    z_flat: Array
    started: Array
    theta: Array


class NetworkKernelView(NamedTuple):
    """The arrays a compiled kernel needs to evaluate a stateless network (:meth:`kernel_view`).

    Flat entries are laid out ``(lower/upper, input, MF)``: the membership of entry ``q`` is
    ``exp(((x_i - m_flat[q]) (x_i - m_flat[q])) * neg_a_flat[q])`` with ``i`` the entry's input;
    the lower (upper) firing of rule ``r`` is the product over inputs ``i`` of the memberships
    at ``gather[i, r]`` (``gather[i, M + r]``), in input order, and ``zeta = (lower + upper) /
    (total / scale)`` (eq. 16 with Nie-Tan's ``scale = 1``, the paper's ``0.5``). The arrays
    are the network's own (read them, do not write them).
    """

    m_flat: Array
    neg_a_flat: Array
    gather: NDArray[np.intp]
    scale: float


@dataclass(frozen=True)
class RecurrentState:
    """Opaque copy of a network's recurrent memberships (from :meth:`FuzzyNetwork.snapshot`)."""

    z: Array | None  # lambda * mu(t-1) per (lower/upper, input, MF); None: not started
    shape: tuple[int, int]


# -- argument checks ----------------------------------------------------------------------------
def _finite_array(name: str, value: Any) -> Array:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric, got {value!r}") from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def _pair(name: str, value: Any) -> tuple[Any, Any]:
    if isinstance(value, (tuple, list)) and len(value) == 2:
        return value[0], value[1]
    if isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == 2:
        return value[0], value[1]
    raise ValueError(f"{name} must be a (lower, upper) pair, got {value!r}")


def _widths(name: str, value: Any, shape: tuple[int, ...], per: str) -> tuple[Array, Array]:
    """A (lower, upper) pair of positive widths, each a scalar or of ``shape``."""
    out = []
    for k, part in zip(("lower", "upper"), _pair(name, value), strict=True):
        arr = _finite_array(f"{name} ({k})", part)
        if arr.shape not in ((), shape):
            raise ValueError(
                f"{name} ({k}) must be a float or an array of shape {shape} ({per}), "
                f"got shape {arr.shape}"
            )
        if np.any(arr <= 0.0):
            raise ValueError(f"{name} ({k}) must be positive, got {part!r}")
        out.append(np.broadcast_to(arr, shape).copy())
    lo, up = out
    if np.any(lo > up):
        raise ValueError(f"{name}: the lower width exceeds the upper width")
    return lo, up


def _recurrent_weights(value: Any, shape: tuple[int, int], recurrence: str) -> Array:
    """Recurrent weights as an array ``(2, n, N)`` (lower, upper), each in ``[0, 1)``."""
    if isinstance(value, tuple):
        parts = _pair("recurrent_weight", value)
    else:
        arr = _finite_array("recurrent_weight", value)
        if arr.shape == (2, *shape):
            parts = (arr[0], arr[1])
        else:
            parts = (arr, arr)
    out = []
    for part in parts:
        arr = _finite_array("recurrent_weight", part)
        if arr.shape not in ((), shape):
            raise ValueError(
                f"recurrent_weight must be a float, an array shaped like centers {shape}, or a "
                f"(lower, upper) pair of those, got shape {arr.shape}"
            )
        out.append(np.broadcast_to(arr, shape))
    lam = np.stack(out)
    if recurrence == "none":
        if np.any(lam != 0.0):
            raise ValueError("recurrent_weight must be 0 with recurrence='none'")
    elif np.any(lam < 0.0) or np.any(lam >= 1.0):
        # Convex form: outside [0, 1) it leaves [0, 1]; paper form: diverges for lambda >= 1.
        raise ValueError(
            f"recurrent_weight must lie in [0, 1) with recurrence={recurrence!r}, "
            f"got values in [{lam.min():g}, {lam.max():g}]"
        )
    return lam


# -- the network --------------------------------------------------------------------------------
class FuzzyNetwork:
    """Recurrent non-singleton interval type-2 fuzzy neural network (Section 3, eqs. 10-17).

    Use :class:`RNT2FNN` or :class:`RNT1FNN`; this base holds the shared engine (see the
    module docstring for rule order, normalisation, state and batches).
    """

    def __init__(
        self,
        centers: Array,
        sigma_lower: Array,
        sigma_upper: Array,
        input_sigma: tuple[Array, Array] | None,
        recurrence: str,
        recurrent_weight: Array,
        fuzzification: str,
        normalization: str,
    ) -> None:
        n, N = centers.shape
        self._n, self._N, self._M = n, N, N**n
        self._m = centers
        self._sigma = (sigma_lower, sigma_upper)
        self._input_sigma = input_sigma
        self._recurrence = recurrence
        self._fuzzification = fuzzification
        self._normalization = normalization
        self._scale = _scale(normalization)
        a_lo, a_up = membership_coefficients(
            sigma_lower,
            sigma_upper,
            None if input_sigma is None else (input_sigma[0], input_sigma[1]),
            fuzzification,  # type: ignore[arg-type]
        )
        self._neg_a = -np.stack([a_lo, a_up])  # (2, n, N)
        self._lam = recurrent_weight  # (2, n, N)
        # Separate lower/upper weights can cross the two recurrences: then re-order per MF.
        self._sort = recurrence != "none" and bool(np.any(self._lam[_LO] != self._lam[_UP]))
        self._theta = np.zeros(self._M)
        # The one-sample path works on flat (2 * n * N,) buffers laid out as (lower/upper, input,
        # MF), allocated once; every view it needs is built here, so a call allocates only zeta.
        K = 2 * n * N
        self._rep = np.tile(np.repeat(np.arange(n), N), 2)  # input index of each flat entry
        self._m_flat = np.tile(centers.reshape(-1), 2)
        self._neg_a_flat = self._neg_a.reshape(-1).copy()
        self._lam_flat = self._lam.reshape(-1).copy()
        self._oml_flat = 1.0 - self._lam_flat
        self._g = np.empty(K)
        # The state is z = lambda * mu(t-1) (valid when self._started): the one term of eq. (12)
        # the next step needs, and exactly lfilter's initial condition in _filter.
        self._z = np.zeros((2, n, N))
        self._mu_new = np.empty(K)
        self._ord = np.empty((2, n, N))
        # Rule layer as one gather and n - 1 products of contiguous rows: row i of
        # lohi[gather] holds input i's membership in every rule, lower rules then upper rules.
        # (Broadcast outer products on tiny 3-D views cost several times more per call.)
        rules = self.rules
        self._gather = np.empty((n, 2 * self._M), dtype=np.intp)
        for k in (_LO, _UP):
            cols = slice(k * self._M, (k + 1) * self._M)
            self._gather[:, cols] = k * n * N + np.arange(n)[:, None] * N + rules.T
        self._fire = np.empty(2 * self._M)
        self._work = np.empty(3 * K + 2 * self._M)  # the compiled path's (_kernels.zeta_one)
        self._ones = np.ones(self._M)
        self._flag = np.zeros(1)  # [started]: an array, so that a compiled caller can set it
        self._rec_code = {"none": 0, "convex": 1, "paper": 2}[recurrence]
        self._use_jit = resolve_use_jit(None)
        self._bind_views()

    def _bind_views(self) -> None:
        """The views of the one-sample buffers (again after a copy: pickling and deepcopy copy
        a view as an array of its own, and the recurrent state would then fork)."""
        n, N, M = self._n, self._N, self._M
        self._z_flat = self._z.reshape(-1)
        if self._recurrence == "none":
            self._lohi = self._g
        elif self._sort:
            self._lohi = self._ord.reshape(-1)
            new = self._mu_new.reshape(2, n, N)
            lohi = self._ord
            self._sort_args = (new[_LO], new[_UP], lohi[_LO], lohi[_UP])
        else:
            self._lohi = self._mu_new
        self._fire_lo, self._fire_up = self._fire[:M], self._fire[M:]

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind_views()

    @property
    def _started(self) -> bool:
        """Whether the recurrent state ``z`` holds a previous sample's memberships."""
        return bool(self._flag[0])

    @_started.setter
    def _started(self, value: bool) -> None:
        self._flag[0] = 1.0 if value else 0.0

    # -- description ---------------------------------------------------------------------------
    @property
    def use_jit(self) -> bool:
        """Whether one-sample evaluations use the compiled kernel (the ``fast`` extra).

        Default: :func:`fracsync._jit.jit_default` (on when numba is installed, off with
        ``FRACSYNC_JIT=0``). Settable (``None`` means that default);
        the kernel agrees with the numpy path to a few ulps (its firing total is a plain sum).
        """
        return self._use_jit

    @use_jit.setter
    def use_jit(self, value: bool | None) -> None:
        self._use_jit = resolve_use_jit(value)

    @property
    def recurrence(self) -> str:
        """``"none"``, ``"convex"`` or ``"paper"`` (fixed at construction)."""
        return self._recurrence

    @property
    def fuzzification(self) -> str:
        """``"exact"`` or ``"paper"`` (fixed at construction)."""
        return self._fuzzification

    @property
    def normalization(self) -> str:
        """``"nie-tan"`` or ``"paper"`` (fixed at construction)."""
        return self._normalization

    @property
    def n_inputs(self) -> int:
        """Number of inputs ``n``."""
        return self._n

    @property
    def n_mfs(self) -> int:
        """MFs per input ``N``."""
        return self._N

    @property
    def n_rules(self) -> int:
        """Number of rules ``M = N**n`` (the length of ``theta`` and ``zeta``)."""
        return self._M

    @property
    def centers(self) -> Array:
        """MF centres, shape ``(n, N)``."""
        return self._m.copy()

    @property
    def sigma(self) -> tuple[Array, Array]:
        """Antecedent widths ``(lower, upper)``, each of shape ``(n, N)``."""
        return self._sigma[0].copy(), self._sigma[1].copy()

    @property
    def input_sigma(self) -> tuple[Array, Array] | None:
        """Input-set widths ``(lower, upper)``, each of shape ``(n, 1)``; ``None``: singleton."""
        if self._input_sigma is None:
            return None
        return self._input_sigma[0].copy(), self._input_sigma[1].copy()

    @property
    def effective_sigma(self) -> tuple[Array, Array]:
        """Widths ``(lower, upper)`` of the fuzzified Gaussians ``g`` (shape ``(n, N)``).

        ``g = exp(-(x - m)^2 / (2 sigma_eff^2))``; for the exact non-singleton form
        ``sigma_eff^2 = sigma_x^2 + sigma^2``.
        """
        lo, up = np.sqrt(-0.5 / self._neg_a)
        return lo, up

    @property
    def recurrent_weight(self) -> tuple[Array, Array]:
        """Recurrent weights ``(lower, upper)``, each of shape ``(n, N)``."""
        return self._lam[_LO].copy(), self._lam[_UP].copy()

    @property
    def rules(self) -> NDArray[np.intp]:
        """MF index of every input in every rule, shape ``(M, n)`` (last input fastest)."""
        return np.array(list(itertools.product(range(self._N), repeat=self._n)), dtype=np.intp)

    @property
    def theta(self) -> Array:
        """Consequent parameters ``w^1 .. w^M`` (eq. 17), shape ``(M,)`` (a copy)."""
        return self._theta.copy()

    @theta.setter
    def theta(self, value: Any) -> None:
        if (
            type(value) is np.ndarray
            and value.dtype == np.float64
            and value.shape == (self._M,)
            and math.isfinite(float(value.sum()))  # inf or NaN anywhere makes the sum so
        ):
            # The controllers set theta every sample: copied into the network's own array
            # (never handed out: the getter copies), without the general checks.
            np.copyto(self._theta, value)
            return
        arr = _finite_array("theta", value)
        if arr.shape != (self._M,):
            raise ValueError(f"theta must have shape ({self._M},), got shape {arr.shape}")
        self._theta[...] = arr  # in place: a sample_view() holds this array

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(n_inputs={self._n}, n_mfs={self._N}, n_rules={self._M}, "
            f"recurrence={self.recurrence!r}, fuzzification={self.fuzzification!r}, "
            f"singleton={self._input_sigma is None})"
        )

    # -- state ---------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the recurrent memberships (``theta`` is kept)."""
        self._started = False

    def snapshot(self) -> RecurrentState:
        """A copy of the recurrent state, for :meth:`restore`. ``theta`` is not included."""
        return RecurrentState(self._z.copy() if self._started else None, (self._n, self._N))

    def restore(self, snap: RecurrentState) -> None:
        """Put back a state from :meth:`snapshot` (of a network with the same shape).

        The snapshot is copied, so it can be restored any number of times.
        """
        if not isinstance(snap, RecurrentState) or snap.shape != (self._n, self._N):
            raise ValueError(
                f"snap must be a RecurrentState of a network with shape {(self._n, self._N)}"
            )
        if snap.z is None:
            self._started = False
        else:
            self._z[...] = snap.z
            self._started = True

    def kernel_view(self) -> NetworkKernelView:
        """The network's antecedent arrays for a compiled kernel (:class:`NetworkKernelView`).

        Meaningful for a stateless network (:attr:`is_stateless`: the output depends on the
        input only), whose evaluation the view describes completely.

        Raises
        ------
        ValueError
            If the network is recurrent (its state is not part of the view).
        """
        if not self.is_stateless:
            raise ValueError("kernel_view describes a stateless network (no recurrence)")
        return NetworkKernelView(self._m_flat, self._neg_a_flat, self._gather, float(self._scale))

    @property
    def is_stateless(self) -> bool:
        """Whether the output depends on the input only, as this class evaluates it.

        True for ``recurrence="none"`` and for every recurrent form with all weights 0 (then
        ``mu(t) = g(t)`` exactly, in the convex as in the paper's form, and the lower/upper
        memberships need no re-ordering). A subclass that overrides the evaluation
        (``regressor``) is not assumed to be (:attr:`base_evaluation`): the compiled views and
        :class:`~fracsync.fuzzy.rollout.HeldInputRollout` reproduce this class's arithmetic
        only.
        """
        if not self.base_evaluation:
            return False
        if self.recurrence == "none":
            return True
        lo, up = self.recurrent_weight
        return bool(np.all(lo == 0.0) and np.all(up == 0.0))

    @property
    def base_evaluation(self) -> bool:
        """Whether a sample is evaluated by :class:`FuzzyNetwork`'s own code: ``False`` for a
        subclass that overrides :meth:`regressor` (or its one-sample evaluation), which no
        compiled view describes (:meth:`sample_view`, :attr:`is_stateless`)."""
        cls = type(self)
        return cls.regressor is FuzzyNetwork.regressor and cls._zeta_one is FuzzyNetwork._zeta_one

    def sample_view(self) -> SampleKernelView | None:
        """The network's arrays for a compiled one-sample evaluation (:class:`SampleKernelView`).

        The arrays are the network's own: the state a caller writes through them (``z_flat``,
        ``started``, ``theta``) is what :meth:`regressor`, :meth:`snapshot` and :attr:`theta`
        then see. ``None`` for a subclass that evaluates a sample otherwise (its own
        :meth:`regressor`): the view would not describe it.
        """
        if not self.base_evaluation:
            return None
        return SampleKernelView(
            self._m_flat, self._neg_a_flat, self._oml_flat, self._lam_flat, self._gather,
            float(self._scale), self._rec_code, self._sort, self._z_flat, self._flag,
            self._theta,
        )  # fmt: skip

    # -- evaluation ----------------------------------------------------------------------------
    def regressor(self, x: Any) -> Array:
        """The regressor ``zeta(x)`` of eq. (17), advancing the recurrent state.

        Parameters
        ----------
        x
            One sample, shape ``(n,)``, or a sequence, shape ``(T, n)`` (module docstring).

        Returns
        -------
        Array
            Shape ``(M,)`` or ``(T, M)``.
        """
        xa = _as_input(x)
        if xa.shape == (self._n,):
            return self._zeta_one(xa, commit=True)
        return self._sequence(xa, commit=True).zeta

    def peek(self, x: Any) -> Array:
        """The regressor the next :meth:`regressor` call would return, without advancing."""
        xa = _as_input(x)
        if xa.shape == (self._n,):
            return self._zeta_one(xa, commit=False)
        return self._sequence(xa, commit=False).zeta

    def predict(self, x: Any) -> float:
        """The output ``f = theta^T zeta(x)`` (eq. 17) for one sample, advancing the state.

        For a sequence use ``net.regressor(X) @ net.theta``.
        """
        xa = _as_input(x)
        if xa.shape != (self._n,):
            raise ValueError(
                f"x must have shape ({self._n},) for predict, got shape {xa.shape}; "
                "for a sequence use regressor(X) @ theta"
            )
        return float(self._theta @ self._zeta_one(xa, commit=True))

    def evaluate(self, x: Any, *, advance: bool = True) -> FuzzyEvaluation:
        """Every layer for one sample or a sequence (slower than :meth:`regressor`)."""
        xa = _as_input(x)
        if xa.shape == (self._n,):
            ev = self._sequence(xa[None, :], commit=advance)
            return FuzzyEvaluation(*(np.asarray(a[0]) for a in _fields(ev)))
        return self._sequence(xa, commit=advance)

    def memberships(self, x: Any) -> tuple[Array, Array]:
        """Fuzzified memberships ``g`` (eqs. 10-12 without the recurrence), no state change.

        Returns ``(lower, upper)``, each of shape ``(..., n, N)`` for ``x`` of shape ``(..., n)``.
        """
        xa = _as_input(x)
        if xa.ndim < 1 or xa.shape[-1] != self._n:
            raise ValueError(f"x must have shape (..., {self._n}), got shape {xa.shape}")
        with np.errstate(over="ignore"):
            d = xa[..., :, None] - self._m
            g = np.exp(self._neg_a * (d * d)[..., None, :, :])
        return g[..., _LO, :, :], g[..., _UP, :, :]

    # -- engines -------------------------------------------------------------------------------
    def _zeta_one(self, x: Array, commit: bool) -> Array:
        if self._use_jit:
            zeta = np.empty(self._M)  # returned: the caller may keep it
            tot = _kernels.zeta_one(
                x,
                self._m_flat,
                self._neg_a_flat,
                self._oml_flat,
                self._lam_flat,
                self._z_flat,
                self._rec_code,
                self._started,
                self._sort,
                commit,
                self._gather,
                self._scale,
                self._work,
                zeta,
            )
            if not (tot > 0.0 or tot == 0.0):  # NaN: the kernel moved no state
                raise ValueError(f"x must be finite, got {x!r}")
            if commit and self._rec_code:
                self._started = True
            return zeta
        # Inputs beyond ~1e154 in magnitude overflow d^2 to inf (numpy warns; the membership is
        # then exactly 0, as it should be): an errstate guard would cost more than the rest.
        g = self._g
        np.subtract(x[self._rep], self._m_flat, out=g)
        np.multiply(g, g, out=g)
        np.multiply(g, self._neg_a_flat, out=g)
        np.exp(g, out=g)  # fuzzified memberships (eqs. 10-12 without recurrence)
        rec = self._recurrence
        if rec != "none":
            new = self._mu_new
            if not self._started:
                np.copyto(new, g)
            elif rec == "convex":
                np.multiply(self._oml_flat, g, out=new)
                np.add(new, self._z_flat, out=new)
            else:
                np.add(g, self._z_flat, out=new)
            if self._sort:
                lo, up, out_lo, out_up = self._sort_args
                np.minimum(lo, up, out=out_lo)
                np.maximum(lo, up, out=out_up)
        G = self._lohi[self._gather]  # (n, 2M)
        if self._n == 1:
            zeta = np.add(G[0, : self._M], G[0, self._M :])
        else:
            fire = self._fire
            np.multiply(G[0], G[1], out=fire)
            for i in range(2, self._n):
                np.multiply(fire, G[i], out=fire)
            zeta = np.add(self._fire_lo, self._fire_up)
        tot = float(np.dot(zeta, self._ones))
        if tot > 0.0:
            # Divide (not multiply by 1/tot): tot may be subnormal, and 1/tot then overflows.
            np.divide(zeta, tot / self._scale, out=zeta)
        elif tot != 0.0:  # NaN: refuse before the state moves
            raise ValueError(f"x must be finite, got {x!r}")
        if commit and rec != "none":
            np.multiply(self._lam_flat, self._mu_new, out=self._z_flat)
            self._started = True
        return zeta

    def _sequence(self, x: Array, commit: bool) -> FuzzyEvaluation:
        if x.ndim != 2 or x.shape[1] != self._n:
            raise ValueError(
                f"x must have shape ({self._n},) or (T, {self._n}), got shape {x.shape}"
            )
        if np.isnan(x).any():
            raise ValueError("x must not contain NaN")
        T = x.shape[0]
        if T <= _CHUNK:
            return self._block(x, commit)
        # Long sequences go in chunks that stay in cache (about 3x faster at T = 1e5 than one
        # pass over fresh arrays); the recurrent state carries from chunk to chunk.
        snap = None if commit else self.snapshot()
        parts = [self._block(x[k : k + _CHUNK], True) for k in range(0, T, _CHUNK)]
        if snap is not None:
            self.restore(snap)
        return FuzzyEvaluation(
            *(np.concatenate(arrs) for arrs in zip(*map(_fields, parts), strict=True))
        )

    def _block(self, x: Array, commit: bool) -> FuzzyEvaluation:
        # Samples on the last axis: every elementwise loop then runs over T contiguous values
        # instead of over the tiny (n, N) or (N,) axes.
        with np.errstate(over="ignore"):  # |x| > 1e154: d^2 = inf, membership 0 (correct)
            d = x.T[:, None, :] - self._m[:, :, None]  # (n, N, T)
            g = np.exp(self._neg_a[..., None] * (d * d))  # (2, n, N, T)
        mu = g
        last: Array | None = None
        if self.recurrence != "none" and x.shape[0] > 0:
            mu = self._filter(g)
            last = mu[..., -1]
        if self._sort:
            mu = np.stack([np.minimum(mu[_LO], mu[_UP]), np.maximum(mu[_LO], mu[_UP])])
        f = mu[:, 0]  # (2, N, T)
        for i in range(1, self._n):
            # Kronecker product over the rule axis (last input fastest).
            f = (f[:, :, None, :] * mu[:, i, None, :, :]).reshape(2, -1, x.shape[0])
        s = f[_LO] + f[_UP]  # (M, T)
        tot = s.sum(axis=0) / self._scale
        zeta = np.divide(s, tot, out=np.zeros_like(s), where=tot > 0)
        if commit and last is not None:
            self._z[...] = self._lam * last
            self._started = True
        return FuzzyEvaluation(
            np.moveaxis(mu[_LO], -1, 0),
            np.moveaxis(mu[_UP], -1, 0),
            f[_LO].T,
            f[_UP].T,
            np.ascontiguousarray(zeta.T),
        )

    def _filter(self, g: Array) -> Array:
        """Run the recurrence of eq. (12) along the time axis of ``g`` (shape ``(2, n, N, T)``)."""
        T = g.shape[-1]
        flat_g = g.reshape(-1, T)
        lam = self._lam.reshape(-1)
        z = self._z.reshape(-1) if self._started else None
        out = np.empty_like(flat_g)
        for value in np.unique(lam):
            rows = np.flatnonzero(lam == value)
            gr = flat_g[rows]
            if z is not None:
                zi = z[rows]
            elif self.recurrence == "convex":
                zi = value * gr[:, 0]  # the first call sees mu(t-1) = g(t), i.e. returns g
            else:
                zi = np.zeros(rows.shape[0])
            b = [1.0 - value] if self.recurrence == "convex" else [1.0]
            # Transposed direct form: y[t] = b0 g[t] + z[t], z[t+1] = lambda y[t].
            from scipy.signal import lfilter  # here: importing scipy.signal costs about 1-2 s

            out[rows] = lfilter(b, [1.0, -value], gr, axis=-1, zi=zi[:, None])[0]
        return out.reshape(g.shape)


def _as_input(x: Any) -> Array:
    try:
        return np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"x must be numeric, got {x!r}") from None


def _fields(ev: FuzzyEvaluation) -> tuple[Array, ...]:
    return (ev.lower, ev.upper, ev.firing_lower, ev.firing_upper, ev.zeta)


_MAX_RULES = 2**20


def _centers(value: Any) -> Array:
    arr = _finite_array("centers", value)
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"centers must have shape (n_inputs, n_mfs), got shape {arr.shape}")
    if arr.shape[1] ** arr.shape[0] > _MAX_RULES:
        raise ValueError(
            f"centers: {arr.shape[1]} MFs on {arr.shape[0]} inputs make "
            f"{arr.shape[1] ** arr.shape[0]} rules (the full grid), more than {_MAX_RULES}"
        )
    return arr


def _options(recurrence: str, fuzzification: str, normalization: str) -> None:
    if recurrence not in ("none", "convex", "paper"):
        raise ValueError(f"recurrence must be 'none', 'convex' or 'paper', got {recurrence!r}")
    if fuzzification not in ("exact", "paper"):
        raise ValueError(f"fuzzification must be 'exact' or 'paper', got {fuzzification!r}")
    _scale(normalization)


class RNT2FNN(FuzzyNetwork):
    r"""Recurrent non-singleton interval type-2 fuzzy neural network (Section 3, eqs. 10-17).

    Parameters
    ----------
    centers
        MF centres ``m_i^j``, shape ``(n_inputs, n_mfs)``.
    sigma
        Antecedent width interval ``(sigma_lower, sigma_upper)``: a pair of floats or of arrays
        shaped like ``centers``; ``0 < lower <= upper``.
    input_sigma
        Width interval ``(sigma_x_lower, sigma_x_upper)`` of the non-singleton input sets
        (eq. 10): a pair of floats or of arrays of shape ``(n_inputs,)``. ``None``: singleton.
    recurrence
        ``"convex"`` (default), ``"paper"`` (eq. 12 as printed) or ``"none"``.
    recurrent_weight
        ``lambda_i^j`` in ``[0, 1)``: a float, an array shaped like ``centers``, or a tuple
        ``(lower, upper)`` of those (an array of shape ``(2, n_inputs, n_mfs)`` also works).
        Must be 0 with ``recurrence="none"``. If lower and upper weights differ, the two
        recurrences can cross; the memberships are then ordered per MF after each step.
    fuzzification
        ``"exact"`` sup-product (default) or ``"paper"`` (eqs. 11-12 as printed); ignored for
        singleton inputs (both reduce to the antecedent MF).
    normalization
        ``"nie-tan"`` (``zeta`` sums to 1, default) or ``"paper"`` (sums to 1/2).

    Examples
    --------
    Example 1 of the paper (centres with the lost minus sign restored: the printed
    ``[10, 0, 10]`` reads ``[-10, 0, 10]``):

    >>> import numpy as np
    >>> net = RNT2FNN([[-10, 0, 10], [-10, 0, 10]], (5.0, 10.0), input_sigma=(0.01, 0.1))
    >>> net.n_rules
    9
    >>> zeta = net.regressor([1.0, -2.0])
    >>> round(float(zeta.sum()), 12)
    1.0
    >>> net.theta = np.arange(9.0)
    >>> f = net.predict([1.0, -2.0])
    """

    def __init__(
        self,
        centers: Any,
        sigma: Any,
        *,
        input_sigma: Any = None,
        recurrence: Recurrence = "convex",
        recurrent_weight: Any = 0.0,
        fuzzification: Fuzzification = "exact",
        normalization: Normalization = "nie-tan",
    ) -> None:
        m = _centers(centers)
        _options(recurrence, fuzzification, normalization)
        shape = (m.shape[0], m.shape[1])
        s_lo, s_up = _widths("sigma", sigma, shape, "like centers")
        sx = None
        if input_sigma is not None:
            lo, up = _widths("input_sigma", input_sigma, (shape[0],), "one per input")
            sx = (lo[:, None], up[:, None])
        lam = _recurrent_weights(recurrent_weight, shape, recurrence)
        super().__init__(m, s_lo, s_up, sx, recurrence, lam, fuzzification, normalization)


class RNT1FNN(FuzzyNetwork):
    """Recurrent non-singleton type-1 fuzzy neural network: :class:`RNT2FNN` with point widths.

    The same engine with ``sigma_lower = sigma_upper`` and ``sigma_x_lower = sigma_x_upper``,
    so ``zeta`` is the usual normalised firing ``F_l / sum_k F_k``.

    Parameters
    ----------
    centers
        Shape ``(n_inputs, n_mfs)``.
    sigma
        One width per MF: a float or an array shaped like ``centers``.
    input_sigma
        Width of the Gaussian input sets, a float or one per input; ``None``: singleton.
    recurrence, recurrent_weight, fuzzification, normalization
        As for :class:`RNT2FNN` (``recurrent_weight`` without the lower/upper pair).
    """

    def __init__(
        self,
        centers: Any,
        sigma: Any,
        *,
        input_sigma: Any = None,
        recurrence: Recurrence = "convex",
        recurrent_weight: Any = 0.0,
        fuzzification: Fuzzification = "exact",
        normalization: Normalization = "nie-tan",
    ) -> None:
        m = _centers(centers)
        _options(recurrence, fuzzification, normalization)
        shape = (m.shape[0], m.shape[1])
        s, _ = _widths("sigma", (sigma, sigma), shape, "like centers")
        sx = None
        if input_sigma is not None:
            v, _ = _widths("input_sigma", (input_sigma, input_sigma), (shape[0],), "one per input")
            sx = (v[:, None], v[:, None].copy())
        if isinstance(recurrent_weight, tuple):
            raise ValueError("recurrent_weight of a type-1 network is one value per MF, not a pair")
        lam = _recurrent_weights(recurrent_weight, shape, recurrence)
        super().__init__(m, s, s.copy(), sx, recurrence, lam, fuzzification, normalization)
