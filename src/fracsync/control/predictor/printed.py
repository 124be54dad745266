r"""The nonlinear model-based predictive controller ``u_p`` of Section 4 (eqs. 18-35).

A linear-in-parameters model ``psi`` of the scalar tracking error,

.. math::  \hat e(t) = \theta^T \zeta(z(t)), \qquad
           z(t) = [e(t-l_1), \dots, e(t-l_r), u_c(t-1), u_p(t-1)]     \qquad (9), (51)

is trained online by RLS (eqs. 19-20) on the observed ``e``. At every sample the controller

1. rolls the model forward ``Np`` steps with ``u_c`` and ``u_p`` held at their last values,
   feeding its own predictions back in place of the future errors: the free response
   ``E_free`` (eqs. 22, 29);
2. repeats the rollout with ``u_p`` stepped by ``du`` (eq. 25) to get the step-response
   coefficients ``g_i = (e_step(t+i+1) - e_free(t+i+1)) / du`` (eq. 24), where ``du`` follows
   Remark 1 (eq. 34): the magnitude of the previous second increment, never below ``du_min``;
3. builds the lower-triangular Toeplitz dynamic matrix ``G`` (eq. 27; ``Np x Nc``, entry
   ``(k, j) = g_{k-j}``; the paper's last row ``g_{Np-1}, g_{Np-1}, ...`` is a misprint for
   ``g_{Np-1}, g_{Np-2}, ..., g_{Np-Nc}``) and minimises ``J = E^T Q E + dU^T R dU`` (30) with
   ``E = G dU + E_free`` (26). Setting the gradient (31) to zero gives
   ``dU = -(G^T Q G + R)^{-1} G^T Q E_free``: eq. (32) as printed drops the minus sign.
4. applies ``u_p(t) = u_p(t-1) + dU[0]`` (33), saturated on both sides, ``|u_p| <= Max_up``
   (Remark 2 bounds only the upper side; the bound (43) needs both).

The recurrent state of ``psi`` is rewound after each rollout (``snapshot``/``restore``), so
the model only ever advances along the measured data. The cost per sample is ``2 Np + 1``
model evaluations, one RLS update and one ``Nc x Nc`` Cholesky solve (LAPACK ``posv``).

Fast path: when ``psi`` is a fuzzy network without recurrent state (``recurrence="none"`` or
recurrent weights 0, the default of Example 1), there is nothing to rewind, and the two
rollouts are computed together by :class:`fracsync.fuzzy.rollout.HeldInputRollout`, which
uses that ``u_c`` and ``u_p`` are held over the horizon (their memberships are computed once
per sample) and that every predicted error is fuzzified once. It keeps the network's own
arithmetic, so the predictions, and ``u_p``, are the general path's to the last bit (which
matters: the step response divides by ``du`` and the solve is weighted by a small ``R``, so
one ulp in a prediction moves ``u_p`` by about 1e-10). Any other model takes the general path.

Compiled path (``use_jit``, the optional ``fast`` extra, on when numba is installed, off with
``FRACSYNC_JIT=0``):
the same fast path in two numba calls per sample (about 50 us instead of 300 us for
Example 1's ``psi``), equal to the numpy path to round-off only.

``timings["psi_rls_s"]`` accumulates the time of step 1 below (``time.perf_counter``).

Timing convention: :meth:`PredictiveController.step` is called at sample ``t`` with the
newly measured ``e(t)`` and the compensator value ``u_c(t)`` that will be applied at ``t``;
``u_c`` is held at that value over the horizon (it is the last one known when ``u_p(t)`` is
chosen).

(Over 500 lines, kept whole: the printed NMPC of eqs. (18)-(35), its inputs, dynamic matrix
and controller read together.)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from ..._jit import resolve_use_jit
from .. import _kernels

__all__ = [
    "Learner",
    "PredictionInfo",
    "PredictiveController",
    "PsiInputs",
    "RegressorModel",
    "dynamic_matrix",
    "predictive_increments",
]

Array = NDArray[np.float64]

#: Largest psi (number of rules) that takes the fast rollout path (see the module docstring).
_FAST_MAX_RULES = 4096

_posv, _potrf, _potrs = scipy.linalg.get_lapack_funcs(
    ("posv", "potrf", "potrs"), (np.zeros((1, 1)),)
)


@runtime_checkable
class RegressorModel(Protocol):
    """A linear-in-parameters model ``y = theta^T zeta(x)`` with a rewindable recurrent state.

    :class:`fracsync.fuzzy.RNT2FNN` satisfies it. ``regressor`` advances the recurrent state;
    ``snapshot``/``restore`` save and put it back; ``reset`` forgets it (``theta`` is kept).
    """

    @property
    def theta(self) -> Array: ...
    @theta.setter
    def theta(self, value: Any) -> None: ...
    def regressor(self, x: Any) -> Array: ...
    def snapshot(self) -> Any: ...
    def restore(self, snap: Any) -> None: ...
    def reset(self) -> None: ...


@runtime_checkable
class Learner(Protocol):
    """An online estimator of ``theta`` (:class:`fracsync.fuzzy.RLS` satisfies it)."""

    @property
    def theta(self) -> Array: ...
    @theta.setter
    def theta(self, value: Any) -> None: ...
    def update(self, phi: Any, target: float) -> float: ...
    def reset(self) -> None: ...


@dataclass(frozen=True)
class PsiInputs:
    """Which signals form the input ``z`` of the error model ``psi`` (eq. 9).

    ``z(t) = [e(t - l) for l in e_lags] + [u_c(t-1)] * use_uc + [u_p(t-1)] * use_up``.
    Example 1 (eq. 51): ``e_lags = (1, 2)`` with both inputs, 4 inputs.

    Parameters
    ----------
    e_lags
        Positive sample lags of the error, in the order they enter ``z``.
    use_uc, use_up
        Whether ``u_c(t-1)`` and ``u_p(t-1)`` are inputs. Without ``u_p`` the model has no
        handle on ``u_p`` and the step response is identically zero (``u_p`` stays 0).
    """

    e_lags: tuple[int, ...] = (1, 2)
    use_uc: bool = True
    use_up: bool = True

    def __post_init__(self) -> None:
        try:
            lags = tuple(int(v) for v in self.e_lags)
        except (TypeError, ValueError):
            raise ValueError(f"e_lags must be positive integers, got {self.e_lags!r}") from None
        if any(v < 1 or v != w for v, w in zip(lags, self.e_lags, strict=True)):
            raise ValueError(f"e_lags must be positive integers, got {self.e_lags!r}")
        if len(set(lags)) != len(lags):
            raise ValueError(f"e_lags must not repeat, got {self.e_lags!r}")
        object.__setattr__(self, "e_lags", lags)
        object.__setattr__(self, "use_uc", bool(self.use_uc))
        object.__setattr__(self, "use_up", bool(self.use_up))
        if self.n_inputs == 0:
            raise ValueError("PsiInputs needs at least one input (e_lags, use_uc or use_up)")

    @property
    def n_inputs(self) -> int:
        return len(self.e_lags) + int(self.use_uc) + int(self.use_up)

    @property
    def max_lag(self) -> int:
        return max(self.e_lags, default=0)


class PredictionInfo(NamedTuple):
    """What the last :meth:`PredictiveController.step` computed (for logging and tests)."""

    e_hat: float
    """The model's a-priori prediction of the measured ``e(t)``."""
    E_free: Array
    """Free response ``e_free(t+1 .. t+Np | t)`` (eqs. 22, 28)."""
    g: Array
    """Step-response coefficients ``g_0 .. g_{Np-1}`` (eq. 24)."""
    dU: Array
    """The optimal increments ``du_p(t .. t+Nc-1)`` (eq. 32 with the sign corrected)."""
    du: float
    """The probing step of eq. (24)/(34)."""
    u_p: float
    """The applied ``u_p(t)`` after saturation."""


def _check_int(name: str, value: Any, lo: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {value!r}")
    return int(value)


def _positive(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return v


def _weight(name: str, W: Any, n: int) -> tuple[float | None, Array]:
    """A weight given as a scalar (``w I``) or an SPD matrix: ``(scalar or None, matrix)``."""
    if np.ndim(W) == 0:
        w = _positive(name, W)
        return w, w * np.eye(n)
    try:
        M = np.asarray(W, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number or an SPD matrix") from None
    if M.ndim == 1 and M.shape == (n,):  # a diagonal
        M = np.diag(M)
    if M.shape != (n, n) or not np.all(np.isfinite(M)):
        raise ValueError(f"{name} must be a positive scalar or a finite ({n}, {n}) matrix")
    if not np.allclose(M, M.T, rtol=0.0, atol=1e-12 * max(1.0, float(np.max(np.abs(M))))):
        raise ValueError(f"{name} must be symmetric")
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise ValueError(f"{name} must be positive definite") from None
    return None, 0.5 * (M + M.T)


def _toeplitz_index(Np: int, Nc: int) -> NDArray[np.intp]:
    k = np.arange(Np)[:, None]
    j = np.arange(Nc)[None, :]
    return np.where(k >= j, k - j, Np)  # index Np points at an appended zero


def dynamic_matrix(g: Any, Nc: int | None = None) -> Array:
    """The dynamic matrix ``G`` of eq. (27): ``G[k, j] = g[k - j]`` for ``k >= j``, else 0.

    Parameters
    ----------
    g
        Step-response coefficients ``g_0 .. g_{Np-1}``.
    Nc
        Control horizon (number of columns, ``1 <= Nc <= Np``); default ``Np``.
    """
    gv = np.asarray(g, dtype=np.float64).reshape(-1)
    Np = gv.shape[0]
    if Np < 1:
        raise ValueError("g must not be empty")
    Nc = Np if Nc is None else _check_int("Nc", Nc)
    if Nc > Np:
        raise ValueError(f"Nc must be <= Np = {Np}, got {Nc}")
    return np.append(gv, 0.0)[_toeplitz_index(Np, Nc)]


def predictive_increments(G: Any, E_free: Any, Q: Any = 1.0, R: Any = 1.0) -> Array:
    r"""The minimiser of ``J = (G dU + E_free)^T Q (G dU + E_free) + dU^T R dU`` (eq. 30).

    ``dU = -(G^T Q G + R)^{-1} G^T Q E_free`` (eq. 31 set to zero; eq. 32 drops the sign).
    ``Q`` and ``R`` are positive scalars (times the identity) or SPD matrices.
    """
    Gm = np.atleast_2d(np.asarray(G, dtype=np.float64))
    Np, Nc = Gm.shape
    E = np.asarray(E_free, dtype=np.float64).reshape(-1)
    if E.shape != (Np,):
        raise ValueError(f"E_free must have length {Np} to match G, got {E.shape}")
    _, Qm = _weight("Q", Q, Np)
    _, Rm = _weight("R", R, Nc)
    QG = Qm @ Gm
    _, x, info = _posv(Gm.T @ QG + Rm, -(QG.T @ E))
    if info != 0:  # pragma: no cover - R is SPD, so the matrix is too
        raise np.linalg.LinAlgError(f"G^T Q G + R is not positive definite (posv info {info})")
    return np.asarray(x, dtype=np.float64)


class PredictiveController:
    r"""The NMPC of Section 4 on an online-trained error model ``psi`` (eqs. 18-35).

    Parameters
    ----------
    model
        The error model ``psi`` (a :class:`RegressorModel`, e.g. an RNT2FNN with
        ``inputs.n_inputs`` inputs).
    learner
        Estimator of ``theta`` (a :class:`Learner`); default
        ``fracsync.fuzzy.RLS(n_params, p0, forgetting, theta0=model.theta)``.
    Np, Nc
        Prediction and control horizons, ``1 <= Nc <= Np`` (default ``Nc = Np``; Example 1:
        ``Np = 10``).
    Q, R
        Weights of the predicted errors (``Np x Np``) and of the increments (``Nc x Nc``,
        ``R = delta I`` in the paper): positive scalars or SPD matrices.
    max_up
        ``Max_up > 0``: ``|u_p| <= Max_up`` (Remark 2, both sides).
    du_min
        Smallest probing step of Remark 1 (eq. 34).
    du_max
        Largest probing step (default ``max_up``): a secant wider than the admissible range
        says nothing about the model near the operating point.
    inputs
        The inputs of ``psi`` (:class:`PsiInputs`; default eq. 51).
    learn
        Train ``theta`` online (eqs. 19-20); ``False`` keeps the given ``theta``.
    step_response_every
        Recompute the step response (and the Cholesky factor of ``G^T Q G + R``) every this
        many samples and reuse it in between (an extension: the paper recomputes it every
        sample, ``1``). Halves the model evaluations per sample on the reuse samples.
    step_tol
        Resolution of the step response (Remark 1): a coefficient whose difference
        ``e_step - e_free`` is at most ``step_tol`` times the largest ``|e_free|, |e_step|`` over
        the horizon is round-off, not information about ``u_p``, and is set to 0. Without it
        the start-up is decided by round-off: with ``theta(0) = 0`` and MFs of ``psi``
        symmetric about ``u_p = 0``, a type-1 ``psi`` learns equal consequents for the rules
        of ``u_p``'s two MFs while ``u_p = 0``, so its step response is exactly zero and the
        sign of the first ``u_p`` would come from the last bit of the arithmetic (which then
        grows by about 20x per sample). ``0`` keeps every coefficient (the printed method).
    p0, forgetting
        For the default RLS learner.
    use_jit
        Use the compiled kernels (the ``fast`` extra; ``None``:
        :func:`fracsync._jit.jit_default`, on when numba is installed, off with ``FRACSYNC_JIT=0``)
        on the fast path:
        step 1 (``psi``'s regressor, ``e_hat`` and the default RLS,
        :func:`fracsync.control._kernels.psi_rls_step`) and steps 2-4
        (:func:`fracsync.control._kernels.nmpc_fast_step`) are one call each, and
        ``psi.regressor`` is not called (as the rollouts never call it). The numbers agree
        with the numpy path to round-off, not to the last bit, so ``u_p`` moves by about
        1e-10 relative (module docstring). A learner other than a compiled :class:`RLS`
        keeps step 1 in Python.
    """

    def __init__(
        self,
        model: RegressorModel,
        learner: Learner | None = None,
        *,
        Np: int = 10,
        Nc: int | None = None,
        Q: Any = 1.0,
        R: Any = 1e-3,
        max_up: float = 10.0,
        du_min: float = 1e-3,
        du_max: float | None = None,
        inputs: PsiInputs | None = None,
        learn: bool = True,
        step_response_every: int = 1,
        step_tol: float = 1e-12,
        p0: float = 100.0,
        forgetting: float = 1.0,
        use_jit: bool | None = None,
    ) -> None:
        for attr in ("regressor", "snapshot", "restore", "reset", "theta"):
            if not hasattr(model, attr):
                raise ValueError(f"model must provide {attr!r} (see RegressorModel)")
        self.Np = _check_int("Np", Np)
        self.Nc = self.Np if Nc is None else _check_int("Nc", Nc)
        if self.Nc > self.Np:
            raise ValueError(f"Nc must be <= Np = {self.Np}, got {self.Nc}")
        self.max_up = _positive("max_up", max_up)
        self.du_min = _positive("du_min", du_min)
        self.du_max = self.max_up if du_max is None else _positive("du_max", du_max)
        if self.du_max < self.du_min:
            raise ValueError(f"du_max ({self.du_max}) must be >= du_min ({self.du_min})")
        try:
            self.step_tol = float(step_tol)
        except (TypeError, ValueError):
            raise ValueError(f"step_tol must be a number in [0, 1), got {step_tol!r}") from None
        if not 0.0 <= self.step_tol < 1.0:
            raise ValueError(f"step_tol must be a number in [0, 1), got {step_tol!r}")
        self.inputs = PsiInputs() if inputs is None else inputs
        if not isinstance(self.inputs, PsiInputs):
            raise ValueError(f"inputs must be a PsiInputs, got {inputs!r}")
        n_in = getattr(model, "n_inputs", None)
        if n_in is not None and int(n_in) != self.inputs.n_inputs:
            raise ValueError(
                f"model has {n_in} inputs but inputs={self.inputs} gives {self.inputs.n_inputs}"
            )
        self._q, self._Qm = _weight("Q", Q, self.Np)
        self._r, self._Rm = _weight("R", R, self.Nc)
        self.model = model
        theta0 = np.array(model.theta, dtype=np.float64)
        if theta0.ndim != 1 or theta0.shape[0] < 1:
            raise ValueError(f"model.theta must be a non-empty vector, got shape {theta0.shape}")
        self._theta0 = theta0
        self.learn = bool(learn)
        self.step_response_every = _check_int("step_response_every", step_response_every)
        self.use_jit = resolve_use_jit(use_jit)
        if learner is None and self.learn:
            from ...fuzzy import RLS

            learner = RLS(
                theta0.shape[0],
                p0=p0,
                forgetting=forgetting,
                theta0=theta0,
                use_jit=self.use_jit,
            )
        self.learner = learner

        # Buffer layout: [e(t-L+1) .. e(t) | e_hat(t+1) .. e_hat(t+Np) | u_c | u_p].
        L = max(self.inputs.max_lag, 1)
        self._L = L
        self._iuc = L + self.Np
        self._iup = L + self.Np + 1
        tail = [self._iuc] * self.inputs.use_uc + [self._iup] * self.inputs.use_up
        self._idx = [
            np.array([L - 1 + k - lag for lag in self.inputs.e_lags] + tail, dtype=np.intp)
            for k in range(1, self.Np + 1)
        ]
        self._Gidx = _toeplitz_index(self.Np, self.Nc)
        self._rollout: Any = None
        self._kb: Array | None = None  # the compiled path's blocks (_kernel_blocks)
        self._ki: NDArray[np.intp] | None = None
        from ...fuzzy.rollout import HeldInputRollout, is_stateless

        # (The fast path's gather plans take about 32 Np n M bytes: keep it to modest M.)
        if is_stateless(model) and int(getattr(model, "n_rules", 0)) <= _FAST_MAX_RULES:
            n_held = int(self.inputs.use_uc) + int(self.inputs.use_up)
            net: Any = model  # a FuzzyNetwork (is_stateless checks it)
            self._rollout = HeldInputRollout(
                net, self.inputs.e_lags, n_held, self.Np, use_jit=self.use_jit
            )
            self._tail = np.array(tail, dtype=np.intp)
            self._held = np.empty((2, n_held))
            self._hist = slice(L - self._rollout.n_history, L)
            if self.use_jit:
                self._kernel_blocks(self._rollout.kernel_view())
        # Step 1 in one compiled call: a stateless fuzzy psi (the fast path) learnt by the
        # compiled RLS, or not learnt. It reads psi's structure, not its regressor method.
        self._step1_compiled = False
        if self._rollout is not None and self.use_jit:
            from ...fuzzy import RLS

            jit_rls = type(self.learner) is RLS and bool(getattr(self.learner, "use_jit", False))
            if jit_rls or not self.learn:
                self._step1_compiled = True  # psi's arrays are in the kernels' blocks
                self._no_rls = (np.zeros((0, 0)), np.zeros(0), 1.0, -1.0, np.zeros(0), np.zeros(0))
        self._buf = np.zeros(L + self.Np + 2)
        self._sbuf = np.zeros_like(self._buf)
        self._gpad = np.zeros(self.Np + 1)
        self._gabs = np.zeros(self.Np)  # work buffers of the step_tol floor
        self._gbelow = np.zeros(self.Np, dtype=bool)
        self.reset()

    def _kernel_blocks(self, view: Any) -> None:
        """The float and int blocks of :func:`~fracsync.control._kernels.nmpc_fast_step`
        (parts of :func:`~fracsync.control._kernels.nmpc_layout`), built once: the weights,
        psi's memberships from the rollout's :class:`~fracsync.fuzzy.rollout.RolloutKernelView`,
        and the kernel's state and work buffers."""
        K_ = _kernels
        n, N = view.m.shape
        ne, P = int(view.lags.shape[0]), int(view.pos.shape[0])
        sizes = K_.nmpc_layout(self.Np, self.Nc, n, N, ne, P)
        offsets = K_.NP_N + np.concatenate(([0], np.cumsum(sizes))).astype(np.intp)
        fb = np.zeros(int(offsets[-1]))
        fb[K_.NP_STEP_TOL] = self.step_tol
        fb[K_.NP_Q] = -1.0 if self._q is None else self._q  # -1: the matrix Q
        fb[K_.NP_SCALE] = view.scale
        net: Any = self.model  # a stateless FuzzyNetwork (the rollout's condition)
        psi = net.kernel_view()  # the memberships once, in the network's flat layout
        same = (
            psi.scale == view.scale
            and psi.gather.shape == (n, 2 * N**n)
            and np.array_equal(psi.m_flat[: n * N], view.m.reshape(-1))
            and np.array_equal(psi.neg_a_flat, view.neg_a.reshape(-1))
        )
        if not same:  # pragma: no cover - both are built from the network's own arrays
            raise AssertionError("psi's kernel view and its rollout's disagree")
        for k, value in ((K_.NB_QM, self._Qm), (K_.NB_RM, self._Rm), (K_.NB_MF, psi.m_flat),
                         (K_.NB_NEGA, psi.neg_a_flat)):  # fmt: skip
            fb[offsets[k] : offsets[k + 1]] = np.asarray(value, dtype=np.float64).reshape(-1)
        flags = [
            self._L,
            self._rollout.n_history,
            self._iuc,
            self.inputs.use_up,
            self.Np,
            self.Nc,
            n,
            N,
            ne,
            P,
        ]
        parts = (flags, offsets, self._tail, view.lags, self._idx[0], psi.gather.reshape(-1))
        self._kb, self._ki = fb, np.concatenate(parts).astype(np.intp)
        self._bind_views()

    def _bind_views(self) -> None:
        """The kernel's state as views of its float block (again after a copy: pickling
        copies a view as an array of its own, which the kernel would no longer write)."""
        kb, ki = self._kb, self._ki
        if kb is None or ki is None:
            return
        K_ = _kernels

        def part(k: int) -> Array:
            return kb[ki[K_.NI_OFF + k] : ki[K_.NI_OFF + k + 1]]

        self._kW = part(K_.NB_W).reshape(self.Nc, self.Np)  # W = G^T Q
        self._kchol = part(K_.NB_CHOL).reshape(self.Nc, self.Nc)
        self._kg = part(K_.NB_G)
        self._kdU = part(K_.NB_DU)
        self._kout = part(K_.NB_OUT).reshape(2, self.Np)  # E_free, E_step

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind_views()

    # -- state -----------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the initial state: ``theta``, learner, recurrent state, history, ``u_p = 0``."""
        self.model.reset()
        self.model.theta = self._theta0.copy()
        if self.learner is not None:
            self.learner.theta = self._theta0.copy()
            self.learner.reset()
        self._theta = self._theta0.copy()
        self._buf[:] = 0.0
        self._n = 0
        self._u_p = 0.0
        self._next_du = self.du_min
        self._chol: Array | None = None
        self._W = np.zeros((self.Nc, self.Np))
        self._g_last = np.zeros(self.Np)
        self.last: PredictionInfo | None = None
        self.timings = {"psi_rls_s": 0.0}

    @property
    def u_p(self) -> float:
        """The last applied ``u_p``."""
        return self._u_p

    @property
    def theta(self) -> Array:
        """The current consequent parameters of ``psi`` (a copy)."""
        return self._theta.copy()

    # -- one sample ------------------------------------------------------------------------
    def step(self, e: float, u_c: float = 0.0) -> float:
        """Process the measured error ``e(t)``; return ``u_p(t)`` (eqs. 19-35).

        Parameters
        ----------
        e
            The measured scalar tracking error ``e(t)`` (the first component of eq. 5).
        u_c
            The compensator value applied at ``t`` (held over the horizon).
        """
        e = float(e)
        u_c = float(u_c)
        if not (math.isfinite(e) and math.isfinite(u_c)):
            raise ValueError(f"e and u_c must be finite, got e={e!r}, u_c={u_c!r}")
        c0 = time.perf_counter()
        model, buf, L = self.model, self._buf, self._L
        if self._n == 0:  # no past yet: a constant error history (as the solver's history)
            buf[:L] = e
        # 1. advance psi along the data; learn from the a-priori error (eqs. 19-20)
        if self._step1_compiled:
            learn = self.learn and self._n >= self.inputs.max_lag
            rls: Any = self.learner
            P, th, rho, mt, Pphi, k = tuple(rls.kernel_view()) if learn else self._no_rls
            kb, ki = self._kb, self._ki
            assert kb is not None and ki is not None  # built with the rollout (use_jit)
            e_hat, flag = _kernels.psi_rls_step(
                buf, e, learn, self._theta, kb, ki, P, th, rho, mt, Pphi, k
            )
            if flag:
                raise FloatingPointError(
                    f"psi's regressor or the RLS error is not finite (e={e!r})"
                )
            if learn:
                self._theta = rls.theta
                model.theta = self._theta
            self.timings["psi_rls_s"] += time.perf_counter() - c0
            return self._predict(e, u_c, e_hat)
        zeta = model.regressor(buf.take(self._idx[0]))
        e_hat = float(zeta.dot(self._theta))
        if self.learn and self._n >= self.inputs.max_lag and self.learner is not None:
            self.learner.update(zeta, e)
            self._theta = self.learner.theta
            model.theta = self._theta
        self.timings["psi_rls_s"] += time.perf_counter() - c0
        return self._predict(e, u_c, e_hat)

    __call__ = step

    def _predict(self, e: float, u_c: float, e_hat: float) -> float:
        """Steps 2-5, after step 1 gave ``e_hat`` (and updated ``theta``)."""
        buf, L = self._buf, self._L
        theta = self._theta
        du = self._next_du
        new_g = self._chol is None or self._n % self.step_response_every == 0
        if self._rollout is not None and self.use_jit:
            # 2-4 in one compiled call (module docstring, fast path)
            kb, ki = self._kb, self._ki
            assert kb is not None and ki is not None  # built with the rollout (use_jit)
            info = _kernels.nmpc_fast_step(buf, e, u_c, du, new_g, theta, kb, ki)
            if info == 1:
                raise FloatingPointError(
                    "a firing total of psi is NaN (non-finite inputs or theta)"
                )
            if info:  # pragma: no cover - R is SPD
                raise np.linalg.LinAlgError(f"G^T Q G + R is not positive definite ({info - 2})")
            if new_g:
                self._g_last = self._kg.copy()
                self._W, self._chol = self._kW, self._kchol
            E_free = self._kout[0].copy()
            dU = self._kdU.copy()
            return self._finish(e_hat, E_free, dU, du)
        # 2. shift in e(t), u_c(t); u_p keeps u_p(t-1)
        buf[: L - 1] = buf[1:L]
        buf[L - 1] = e
        buf[self._iuc] = u_c
        if self._rollout is not None:
            # 3'. both rollouts at once on the stateless psi (module docstring, fast path)
            held = self._held
            buf.take(self._tail, out=held[0])
            held[1] = held[0]
            if self.inputs.use_up:
                held[1, -1] += du
            rows = self._rollout.run(buf[self._hist], held[: 1 + new_g], theta)
            E_free = rows[0].copy()
            if new_g:
                self._factor(rows[1], E_free, du)
        else:
            E_free = self._rollouts(theta, du, new_g)
        # the increments (31) with the corrected sign: dU = -(G^T Q G + R)^{-1} G^T Q E_free
        dU, info = _potrs(self._chol, -self._W.dot(E_free), lower=False)
        if info != 0:  # pragma: no cover
            raise np.linalg.LinAlgError(f"potrs failed ({info})")
        return self._finish(e_hat, E_free, dU, du)

    def _finish(self, e_hat: float, E_free: Array, dU: Array, du: float) -> float:
        """Step 5: apply ``u_p`` (33) with saturation (35); the next probe (34)."""
        buf = self._buf
        # 5. apply (33) with two-sided saturation (35); next probe from Remark 1 (34)
        u_p = min(self.max_up, max(-self.max_up, self._u_p + float(dU[0])))
        nxt = float(dU[1] if self.Nc > 1 else dU[0])
        mag = min(self.du_max, max(self.du_min, abs(nxt)))
        self._next_du = -mag if nxt < 0.0 else mag
        self._u_p = u_p
        buf[self._iup] = u_p
        self._n += 1
        self.last = PredictionInfo(e_hat, E_free, self._g_last, dU, du, u_p)
        return u_p

    def _rollouts(self, theta: Array, du: float, new_g: bool) -> Array:
        """The general path of step 3: roll ``psi`` forward and rewind it after each rollout."""
        model, buf, L, Np = self.model, self._buf, self._L, self.Np
        # 3. free and stepped rollouts (eqs. 22, 25, 29), rewinding psi after each
        snap = model.snapshot()
        for k, idx in enumerate(self._idx):
            buf[L + k] = model.regressor(buf.take(idx)).dot(theta)
        model.restore(snap)
        E_free = buf[L : L + Np].copy()
        if new_g:
            sbuf = self._sbuf
            sbuf[:] = buf
            sbuf[self._iup] += du
            for k, idx in enumerate(self._idx):
                sbuf[L + k] = model.regressor(sbuf.take(idx)).dot(theta)
            model.restore(snap)
            self._factor(sbuf[L : L + Np], E_free, du)
        return E_free

    def _factor(self, E_step: Array, E_free: Array, du: float) -> None:
        """Step response (24), ``G`` (27) and the Cholesky factor of ``G^T Q G + R``."""
        Np = self.Np
        g = self._gpad
        np.subtract(E_step, E_free, out=g[:Np])
        if self.step_tol > 0.0:  # differences at round-off level carry no information
            scale = max(E_step.max(), -E_step.min(), E_free.max(), -E_free.min())
            gabs, below = self._gabs, self._gbelow
            np.abs(g[:Np], out=gabs)
            np.less_equal(gabs, self.step_tol * float(scale), out=below)
            np.copyto(g[:Np], 0.0, where=below)
        g[:Np] *= 1.0 / du
        self._g_last = g[:Np].copy()
        # 4. G (27) and the Cholesky factor of G^T Q G + R
        G = g[self._Gidx]
        W = self._q * G.T if self._q is not None else (self._Qm @ G).T  # G^T Q
        M = W @ G
        M += self._Rm
        chol, info = _potrf(M, lower=False, overwrite_a=True, clean=False)
        if info != 0:  # pragma: no cover - R is SPD
            raise np.linalg.LinAlgError(f"G^T Q G + R is not positive definite ({info})")
        self._W, self._chol = W, chol
