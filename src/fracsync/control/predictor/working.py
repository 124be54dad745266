r"""The working predictive term ``u_p``: an error model that can be identified, and an NMPC
that acts only while that model predicts (``ControllerConfig.predictor = "working"``).

Why the printed ``psi`` of eq. (51) cannot work
    From the error dynamics (7), ``D^q e = A e + b (f + d - f_hat) + b u_c + b u_p``, the
    input acts on the *last* error component ``e_n`` and, over one sample ``dt``, moves it by
    about ``c = dt^q / Gamma(q + 1)`` per unit (1.2e-3 in Example 1); on ``e_1`` it acts only
    through ``n - 1`` further integrations (about 1e-6 per unit and sample in Example 1).
    The printed ``psi`` predicts ``e_1`` from ``e_1(t-1), e_1(t-2)``, ``u_c(t-1)``,
    ``u_p(t-1)`` through memberships with constant consequents: ``u_p`` then enters only through
    the slopes of two Gaussian MFs 10 units wide, its effect is a millionth of the signal
    predicted, and the data cannot identify it (docs/method.md measures this).

The error model ``psi`` used here (a first-order, i.e. Takagi-Sugeno-Kang, RNT2FNN on increments)
    ``psi`` predicts the increment of the last error component where ``u`` acts,

    .. math::  \Delta\hat e_n(t+1) = s_y \sum_l \zeta_l(z(t))\, \theta_l^T \varphi(t), \qquad
               z(t) = e_n(t) / s_e,

    with ``zeta`` the Nie-Tan regressor of an RNT2FNN with one input and two MFs (eqs. 10-17),
    ``theta_l`` a *vector* per rule (first-order consequents) and

    .. math::  \varphi(t) = [1,\ \Delta e_n(t), \dots, \Delta e_n(t - n_a + 1),\
               \Delta e_1(t), \dots, \Delta e_{n-1}(t),\ \Delta u(t), \dots,
               \Delta u(t - n_b + 1)] / \text{scales},

    where ``u`` is the whole input of eq. (6) (``-f_hat - K^T e + D^q y_n + u_c + u_p``). Why
    these choices (docs/method.md, "The working predictive term", has the measurements):

    * *increments*: ``Delta e_n(t+1) = Delta e_n(t) + c Delta u(t) + c Delta(f + d - D^q y_n)
      + ...`` follows from (7) over two samples. The unknown residual ``f + d - f_hat`` is large
      (RMS 17 in Example 1) but slow; in increments it is a small disturbance (its increment has
      RMS 0.17), so the model needs no term for it and the regression is well conditioned;
    * *first-order consequents*: ``u`` enters the prediction linearly, with a coefficient that
      RLS (eqs. 19-20) estimates directly (it converges to ``c``; the test suite checks it on a
      known linear model);
    * *the whole input u*: every part of eq. (6) reaches the plant through the same ``b``, so
      every part excites the coefficient of ``u``: the switching of ``u_c``, the adaptation of
      ``f_hat``, the feedback. ``u_p`` therefore need not move to be identified, and a
      saturated ``u_p`` does not freeze the learning (anti-windup, below);
    * the lower components ``e_1 .. e_{n-1}`` follow from ``e_n`` by the definition (5),
      ``e_{i+1} = D^q e_i``, i.e. ``Delta e_i(t+1) = Delta e_i(t) + c Delta e_{i+1}(t)``: they
      are not learnt.

The NMPC (eqs. 21-33 with the model above)
    At every sample the model is rolled forward ``Np`` steps twice (eqs. 22 and 25): with
    ``u_p`` held (the free response ``E_free``) and with ``u_p`` stepped by ``du`` (the step
    response ``g`` of eq. 24). Over the horizon the other parts of ``u`` follow the controller's
    own known laws: the feedback ``-K^T e`` of the *predicted* errors, and the compensator
    ``u_c(e^T P b)`` of the predicted errors (a sign compensator by its average over the
    boundary layer that one sample of switching spans, ``|e^T P b| < |P b|_n c gain``: there it
    chatters, and its mean is what moves the error); ``f_hat`` and ``D^q y_n`` are held, as
    eq. (22) holds ``u_c``. Then ``dU`` minimises

    .. math::  J = \sum_{k=1}^{N_p} \hat e_1(t+k)^2 + S \sum_{k=0}^{N_p-1} u_p(t+k)^2
               + R \sum_{j=0}^{N_c-1} \delta u_p(t+j)^2,

    ``E = G dU + E_free`` (26), with the sign of eq. (32) corrected; ``u_p(t) = u_p(t-1) +
    dU[0]`` (33) saturated on both sides (35). The weights follow Bryson's rule on the
    *nominal* error dynamics (7) (``f = f_hat``, ``q``, ``K``, ``dt`` known): each term is
    normalised by its largest intended value over the horizon,

    .. math::  S = w\,\overline{g_0^2},\qquad R = w\,N_p^2\,\overline{g_0^2},

    where ``g_0`` is the nominal step response of ``e_1`` to ``u_p`` (eq. 7, with the input
    gain ``b`` the user may state, 1 by default) and the bar the mean over the horizon: ``u_p``
    is measured against its bound ``Max_up``, its moves against ``Max_up / Np`` (the full
    range once per horizon), and ``e_1`` against the change ``Max_up g_0`` a full-range
    ``u_p`` makes within the horizon (``Max_up`` cancels). ``w``
    (``effort``) scales both; see :func:`bryson_weights`. The horizon is one time constant
    of the nominal error dynamics, ``Np = T / dt`` with ``T = 1 / min |Re eig(A)|`` (or a
    time constant the user gives, e.g. of a plant slower than (7) says): :func:`horizon`.

Act only on a model that predicts (the skill gate)
    ``psi``'s one-step prediction error of ``e_n`` and those of two reference predictors are
    averaged with the same exponential window (``skill_window`` samples): persistence,
    ``e_n(t+1) = e_n(t)``, and the noise floor's, ``e_n(t+1) = ebar(t)`` with ``ebar`` the
    exponential mean of ``e_n`` over that window. Under white measurement noise of variance
    ``sigma^2`` persistence errs by ``2 sigma^2`` and a model of the increments can beat it by
    predicting the noise's own reversal, which is no control authority; the smoothed mean errs
    by about ``sigma^2``, so ``psi`` must predict better than the noise floor. While ``psi``'s
    mean square error is not smaller than both, or before ``skill_window`` predictions have
    been scored, ``u_p`` is not computed: it decays to 0 by the factor
    ``1 - 1/Np`` per sample, and RLS keeps learning. With ``theta(0) = 0`` the model predicts
    ``Delta e_n = 0``, i.e. persistence, so the start is decided by data: there is no
    start-up kick from the curvature of an untrained network.

Anti-windup and excitation
    The NMPC's state is the applied, saturated ``u_p`` (the increments start from it), and RLS
    is fed the applied input; the input coefficient is excited by all of ``u`` (above). So when
    ``u_p`` sits at a bound, neither the optimiser nor the learning winds up.

Timing: :meth:`WorkingPredictiveController.step` is called at sample ``t`` with the measured
error vector ``e(t)``, the compensator ``u_c(t)`` and ``u_rest(t)``, the input of eq. (6)
without ``u_p`` that will be applied at ``t``; it returns ``u_p(t)``.

Compiled path (``use_jit``): one numba call per sample (:func:`fracsync.control._kernels.
working_sample`), the same arithmetic as the numpy path (the reference) up to the order of the
sums; the test suite bounds the difference.

(Over 500 lines, kept whole: one controller, with the rules of its horizon and weights
beside it, read together.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from operator import add, mul
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..._jit import resolve_use_jit
from ..._validation import check_positive_finite as _pos
from .. import _kernels
from ..compensators import boundary_layer
from ..design import companion_matrix, fractional_step

__all__ = [
    "CompensatorModel",
    "WorkingInfo",
    "WorkingPredictiveController",
    "bryson_weights",
    "horizon",
    "nominal_step_response",
    "nominal_time_constant",
]

Array = NDArray[np.float64]

#: Codes of :attr:`CompensatorModel.kind` (also used by the compiled kernel).
_UC_CODES = {"none": 0, "sign": 1, "tanh": 2, "saturation": 3}


def _int(name: str, value: Any, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {value!r}")
    return int(value)


def nominal_time_constant(K: Any) -> float:
    """``T = 1 / min |Re eig(A)|`` of the companion matrix ``A`` of ``K`` (eq. 8), in seconds.

    The slowest decay of the nominal error dynamics ``D e = A e`` (integer order; for
    ``q < 1`` the Mittag-Leffler decay has the same time scale). Example 1 (``K = [900, 30]``,
    eigenvalues ``-15 +- 26j``): 1/15 s.
    """
    eig = np.linalg.eigvals(companion_matrix(K))
    rate = float(np.min(np.abs(eig.real)))
    if not rate > 0.0:
        raise ValueError(f"A of K = {tuple(K)} has an eigenvalue on the imaginary axis")
    return 1.0 / rate


def horizon(K: Any, dt: float, time_constant: float | None = None) -> int:
    """The prediction horizon ``Np = round(T / dt)`` (at least 1), ``T`` by default from ``K``.

    One time constant: long enough for ``u_p``'s effect on ``e_1`` to build up, short enough
    for the increment model's extrapolation to stay accurate (docs/method.md: longer
    horizons predicted worse and lowered the gain on the tuning set).
    """
    T = nominal_time_constant(K) if time_constant is None else _pos("time_constant", time_constant)
    return max(1, round(T / _pos("dt", dt)))


def nominal_step_response(K: Any, order: float, dt: float, Np: int, b: float = 1.0) -> Array:
    """``g_0``: the response of ``e_1`` to a unit step of ``u_p`` under the nominal dynamics (7).

    The model of this module with its nominal coefficients (``Delta e_n(t+1) = Delta e_n(t) +
    c b Delta u(t)``, the feedback ``-K^T e`` in the loop, no compensator; ``b`` the input gain,
    1 in eq. 7): ``g_0[k]`` is ``e_1(t + k + 1)`` after ``u_p`` steps by 1 at ``t`` from rest.
    """
    Kv = np.asarray(K, dtype=np.float64).reshape(-1)
    n = Kv.shape[0]
    c = fractional_step(order, dt) * _pos("b", b)
    e = np.zeros(n)
    dE = np.zeros(n)
    du = 1.0
    g = np.empty(_int("Np", Np, 1))
    for k in range(g.shape[0]):
        new = dE.copy()
        for i in range(n - 1):
            new[i] = dE[i] + c * dE[i + 1]
        new[n - 1] = dE[n - 1] + c * du
        dE = new
        e += dE
        g[k] = e[0]
        du = -float(Kv @ dE)
    return g


def bryson_weights(g0: Any, effort: float = 1.0) -> tuple[float, float]:
    """``(S, R)`` of the cost (module docstring) from the nominal step response ``g0``.

    Bryson's rule (each term divided by the square of its largest intended value) with the
    error weight normalised to 1: ``u_p`` against ``Max_up``, its moves against ``Max_up / Np``,
    ``e_1`` against ``Max_up * rms(g0)``, the change a full-range ``u_p`` makes over the
    horizon; so ``S = effort * mean(g0^2)`` and ``R = effort * Np^2 * mean(g0^2)``. With
    ``effort = 1`` the NMPC would, at steady state, cancel about half of a residual it can
    offset within the horizon; ``effort > 1`` asks for less.
    """
    g = np.asarray(g0, dtype=np.float64).reshape(-1)
    if g.size == 0 or not np.all(np.isfinite(g)):
        raise ValueError("g0 must be a non-empty finite vector")
    w = _pos("effort", effort)
    ms = float(np.mean(g * g))
    if not ms > 0.0:
        raise ValueError("the nominal step response is identically zero")
    return w * ms, w * g.size**2 * ms


@dataclass(frozen=True)
class CompensatorModel:
    """How the NMPC predicts ``u_c`` over its horizon: the controller's own law (eq. 44).

    ``kind``: ``"none"`` (no ``u_c``), ``"sign"`` (``-gain sign(s)``, predicted by its average
    ``-gain clip(s / width)`` over one sample's boundary layer, ``width = |P b|_n c gain``),
    ``"tanh"`` or ``"saturation"`` (``-gain phi(s / width)``). ``Pb`` is ``P b`` (``s = e^T P
    b``).
    """

    kind: str
    gain: float
    width: float
    Pb: tuple[float, ...]

    def __post_init__(self) -> None:
        if self.kind not in _UC_CODES:
            raise ValueError(f"kind must be one of {sorted(_UC_CODES)}, got {self.kind!r}")
        object.__setattr__(self, "gain", float(self.gain))
        object.__setattr__(self, "width", _pos("width", self.width))
        object.__setattr__(self, "Pb", tuple(float(v) for v in self.Pb))

    @classmethod
    def of(
        cls, kind: str | None, gain: float, width: float, Pb: Any, order: float, dt: float
    ) -> CompensatorModel:
        """The model of a configured compensator (``kind=None``: no ``u_c``)."""
        pb = np.asarray(Pb, dtype=np.float64).reshape(-1)
        if kind is None:
            return cls("none", 0.0, 1.0, tuple(pb))
        if kind == "sign":
            width = boundary_layer(pb[-1], gain, order, dt, loop_gain=1.0)
        return cls(kind, gain, width, tuple(pb))

    def __call__(self, e: Any) -> float:
        return self.of_surface(float(np.dot(self.Pb, e)))

    def of_surface(self, s: float) -> float:
        """The predicted ``u_c`` for the surface value ``s = e^T P b`` (a Python float)."""
        if self.kind == "none":
            return 0.0
        r = s / self.width
        if self.kind == "tanh":
            return -self.gain * math.tanh(r)
        return -self.gain * min(1.0, max(-1.0, r))


class WorkingInfo(NamedTuple):
    """What the last :meth:`WorkingPredictiveController.step` computed (logs and tests)."""

    e_hat: float
    """``psi``'s a-priori prediction of the measured ``e_n(t)`` (NaN before it has one)."""
    E_free: Array
    """Free response ``e_1(t+1 .. t+Np | t)`` (empty while the gate is closed)."""
    g: Array
    """Step response of ``e_1`` to ``u_p`` (eq. 24; empty while the gate is closed)."""
    dU: Array
    """The optimal increments (empty while the gate is closed)."""
    skill: float
    """``1 - mse(psi) / min(mse(persistence), mse(smoothed))`` over the window (0 before any
    prediction)."""
    active: bool
    """Whether the gate was open (``u_p`` computed by the NMPC) at this sample."""
    u_p: float
    """The applied ``u_p``."""


class WorkingPredictiveController:
    r"""The working NMPC ``u_p`` on a first-order RNT2FNN of the error increments (module doc).

    Parameters
    ----------
    network
        The antecedent part of ``psi``: a stateless :class:`~fracsync.fuzzy.FuzzyNetwork` with one
        input (``e_n / s_e``), e.g. :func:`fracsync.control.parts.build_working_psi`.
    K, order, dt
        The feedback gains of eq. (6), the order ``q`` and the sample time.
    max_up
        ``Max_up``: ``|u_p| <= Max_up`` (eq. 35, both sides).
    compensator
        The law of ``u_c`` (:class:`CompensatorModel`), used to predict it over the horizon.
    lags_e, lags_u
        ``n_a >= 1`` lags of ``Delta e_n`` and ``n_b >= 1`` lags of ``Delta u`` in ``phi``.
    Np
        Prediction horizon (default :func:`horizon` of ``K``, ``dt`` and ``time_constant``).
    time_constant
        ``T`` of the horizon rule in seconds (default: from ``K``).
    input_gain
        ``b``: the gain with which the plant takes ``u`` in the nominal model of the weights
        and scales (1, as eq. 7 assumes; Example 3's actuator: 0.0112 units/s per volt).
        The NMPC itself predicts with the learnt model.
    Nc
        Control horizon, ``1 <= Nc <= Np`` (default 1: one move, held).
    effort
        ``w`` of :func:`bryson_weights`.
    skill_window
        Samples of the exponential window of the skill gate.
    p0, forgetting
        RLS (eqs. 19-20) of the consequents: ``P(0) = p0 I``, forgetting factor.
    scales
        ``(s_y, s_u, s_e)``: the sizes ``Delta e`` (and ``Delta e_i``), ``Delta u`` and the
        antecedent input ``e_n`` are divided by (default from the compensator: ``c b gain``,
        ``2 gain``, ``gain / K_n``, the sizes one switch of ``u_c`` gives; ``b`` the
        ``input_gain``).
    use_jit
        The compiled kernel (``None``: when numba is available, off with ``FRACSYNC_JIT=0``).
    """

    def __init__(
        self,
        network: Any,
        *,
        K: Any,
        order: float,
        dt: float,
        max_up: float,
        compensator: CompensatorModel,
        lags_e: int = 2,
        lags_u: int = 1,
        Np: int | None = None,
        time_constant: float | None = None,
        input_gain: float = 1.0,
        Nc: int = 1,
        effort: float = 1.0,
        skill_window: int = 100,
        p0: float = 100.0,
        forgetting: float = 1.0,
        scales: tuple[float, float, float] | None = None,
        use_jit: bool | None = None,
    ) -> None:
        from ...fuzzy import RLS
        from ...fuzzy.rollout import is_stateless

        if not is_stateless(network) or network.n_inputs != 1:
            raise ValueError("network must be a stateless FuzzyNetwork with one input")
        self.network = network
        self.K = np.asarray(K, dtype=np.float64).reshape(-1)
        if self.K.size < 1 or not np.all(np.isfinite(self.K)):
            raise ValueError(f"K must be a non-empty finite vector, got {K!r}")
        self.n = int(self.K.size)
        self.order = float(order)
        self.dt = _pos("dt", dt)
        self.c = fractional_step(self.order, self.dt)
        self.max_up = _pos("max_up", max_up)
        if not isinstance(compensator, CompensatorModel) or len(compensator.Pb) != self.n:
            raise ValueError(f"compensator must be a CompensatorModel with {self.n} entries in Pb")
        self.compensator = compensator
        self.na = _int("lags_e", lags_e, 1)
        self.nb = _int("lags_u", lags_u, 1)
        self.Np = horizon(self.K, self.dt, time_constant) if Np is None else _int("Np", Np, 1)
        self.Nc = _int("Nc", Nc, 1)
        if self.Nc > self.Np:
            raise ValueError(f"Nc must be <= Np = {self.Np}, got {self.Nc}")
        self.b_nominal = _pos("input_gain", input_gain)
        self.g0 = nominal_step_response(self.K, self.order, self.dt, self.Np, self.b_nominal)
        self.S, self.R = bryson_weights(self.g0, effort)
        self.skill_window = _int("skill_window", skill_window, 1)
        if scales is None:
            gain = compensator.gain if compensator.gain > 0.0 else self.max_up
            scales = (self.c * self.b_nominal * gain, 2.0 * gain, gain / float(self.K[-1]))
        self.sy, self.su, self.se = (_pos(f"scales[{i}]", v) for i, v in enumerate(scales))
        self.p = 1 + self.na + (self.n - 1) + self.nb  # length of phi
        self.M = int(network.n_rules)
        self.learner = RLS(self.M * self.p, p0=p0, forgetting=forgetting, use_jit=False)
        self.use_jit = resolve_use_jit(use_jit)
        self.du = self.max_up / self.Np  # the probe of eq. (24): the move limit of the weights
        self.decay = 1.0 - 1.0 / self.Np
        # G (27), the move-to-level matrix L (u_p(t+k) = u_p(t-1) + sum_{j<=k} dU_j) and the
        # constant part S L^T L + R I of the normal equations
        self._Gidx = np.array(
            [[k - j if k >= j else self.Np for j in range(self.Nc)] for k in range(self.Np)],
            dtype=np.intp,
        )
        L = np.array([[1.0 if j <= k else 0.0 for j in range(self.Nc)] for k in range(self.Np)])
        self._SLL = self.S * (L.T @ L) + self.R * np.eye(self.Nc)
        self._SL1 = self.S * L.sum(axis=0)
        self._kernel_blocks()
        # the rollout's constants as Python floats: per rule (m, -a) of its lower and upper MF
        view = network.kernel_view()
        mf, nga, gat = view.m_flat.tolist(), view.neg_a_flat.tolist(), view.gather[0].tolist()
        pairs = [(gat[r], gat[self.M + r]) for r in range(self.M)]
        self._scalar_model = (
            [(mf[lo], nga[lo], mf[up], nga[up]) for lo, up in pairs],
            view.scale,
            self.K.tolist(),
            list(compensator.Pb),
        )
        self.reset()

    # -- state -----------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to ``theta = 0``, ``P = p0 I``, no history, ``u_p = 0``, an empty skill window."""
        self.learner.theta = np.zeros(self.M * self.p)
        self.learner.reset()
        n = self.n
        self._e = np.zeros(n)
        self._dE = np.zeros(n)
        self._dyl = np.zeros(self.na)  # Delta e_n(t), Delta e_n(t-1), ...
        self._dul = np.zeros(self.nb)  # Delta u(t-1), Delta u(t-2), ... (applied)
        self._Phi = np.zeros(self.M * self.p)  # regressor of the last prediction
        self._has_phi = False
        self._u_prev = 0.0  # the applied u(t-1)
        self._u_p = 0.0
        self._uc_prev = 0.0
        self._k = 0
        self._mse = np.zeros(3)  # psi, persistence, the smoothed e_n
        self._ebar = 0.0  # e_n smoothed over the skill window
        self._n_scored = 0
        self._e_hat = math.nan
        self._last: WorkingInfo | None = None
        # the compiled path keeps the same state in its float block (_kernel_blocks)
        self._kf[...] = 0.0
        self._kv[...] = 0.0
        self._kP[...] = 0.0
        self._kP.flat[:: self._kP.shape[0] + 1] = self.learner.p0

    @property
    def last(self) -> WorkingInfo | None:
        """What the last :meth:`step` computed (``None`` before the first)."""
        if not (self.use_jit and self._kf[_kernels.WK_K] > 0.0):
            return self._last
        kf = self._kf
        u_p, e_hat = float(kf[_kernels.WK_UP]), float(kf[_kernels.WK_EHAT])
        if kf[_kernels.WK_ACTIVE]:
            return WorkingInfo(
                e_hat, self._kEf.copy(), self._kg.copy(), self._kdU.copy(), self.skill, True, u_p
            )
        z = np.zeros(0)
        return WorkingInfo(e_hat, z, z, z, self.skill, False, u_p)

    @property
    def u_p(self) -> float:
        """The last applied ``u_p``."""
        return self._u_p if not self.use_jit else float(self._kf[_kernels.WK_UP])

    @property
    def theta(self) -> Array:
        """The consequents of ``psi``, shape ``(rules, len(phi))`` (a copy)."""
        th = self.learner.theta if not self.use_jit else self._kv[: self.M * self.p].copy()
        return th.reshape(self.M, self.p)

    @property
    def skill(self) -> float:
        """``1 - mse(psi) / min(mse(persistence), mse(smoothed))`` over the window (0 before
        any prediction): positive while the gate may open."""
        if self.use_jit:
            kf = self._kf
            m = (kf[_kernels.WK_MSE], kf[_kernels.WK_MSE + 1], kf[_kernels.WK_MSES])
        else:
            m = (self._mse[0], self._mse[1], self._mse[2])
        ref = min(m[1], m[2])
        return 0.0 if not ref > 0.0 else 1.0 - float(m[0] / ref)

    def input_gain(self, e_n: float = 0.0) -> float:
        """The learnt one-sample effect of ``u`` on ``e_n`` at the operating point ``e_n``.

        ``sum_l zeta_l(e_n / s_e) theta_l[Delta u(t)] s_y / s_u``: the coefficient of ``Delta
        u(t)`` in the prediction of ``Delta e_n(t+1)``; ``c = dt^q / Gamma(q + 1)`` if the
        plant follows (7) (the test suite checks that RLS finds it).
        """
        zeta = self.network.peek(np.array([float(e_n) / self.se]))
        col = self.theta[:, 1 + self.na + self.n - 1]
        return float(zeta.dot(col)) * self.sy / self.su

    # -- the model -------------------------------------------------------------------------
    def _phi(self, dyl: Array, dE: Array, dul: Array, y: float, out: Array) -> Array:
        """``kron(zeta(y / s_e), phi)`` into ``out`` (the numpy path)."""
        zeta = self.network.regressor(np.array([y / self.se]))
        phi = np.concatenate(([1.0], dyl / self.sy, dE[: self.n - 1] / self.sy, dul / self.su))
        np.multiply(zeta[:, None], phi[None, :], out=out.reshape(self.M, self.p))
        return out

    def _rollout(self, e: Array, dE: Array, du0: float, theta: Array) -> Array:
        """``e_1(t+1 .. t+Np)`` with ``Delta u(t) = du0``, then the known laws (module doc).

        In plain Python floats: a step is a few dozen operations on 2-5 numbers, for which a
        numpy call costs more than the arithmetic (about 6 times faster than calling the
        network at every step). Each value is computed as :meth:`_phi` and the network
        compute it (memberships ``exp(((x - m)(x - m)) (-a))``, ``zeta = (lower + upper) /
        (total / scale)``, ``kron(zeta, phi) . theta``); only the sums are Python's ``sum``
        instead of BLAS's dot products (the same numbers in Example 1; Python 3.12's
        compensated ``sum`` can differ in the last bits). The test suite checks the rollout
        against one built on
        :meth:`~fracsync.fuzzy.FuzzyNetwork.regressor`.
        """
        n1, na, nb = self.n - 1, self.na, self.nb
        c, sy, su, se = self.c, self.sy, self.su, self.se
        rules, scale, K, Pb = self._scalar_model
        uc_law = self.compensator.of_surface
        exp = math.exp
        th = theta.tolist()
        e_, dE_ = e.tolist(), dE.tolist()
        # phi's lags of Delta e_n and Delta u, divided by their scales as phi holds them
        yl = [v / sy for v in self._dyl.tolist()]
        ul = [v / su for v in [du0, *self._dul[: nb - 1].tolist()]]
        uc_prev = self._uc_prev
        out = []
        for _ in range(self.Np):
            # zeta(e_n / s_e): lower + upper firing of each rule (one input: one MF each)
            x = e_[n1] / se
            s = [exp(((x - ml) * (x - ml)) * al) + exp(((x - mu) * (x - mu)) * au)
                 for ml, al, mu, au in rules]  # fmt: skip
            tot = sum(s)
            if tot > 0.0:
                den = tot / scale
                s = [v / den for v in s]
            elif tot != 0.0:  # NaN (0: no rule fires, zeta = 0)
                raise FloatingPointError(f"psi's firing total is {tot} in the rollout")
            phi = [1.0, *yl, *[v / sy for v in dE_[:n1]], *ul]
            dy = sy * sum(map(mul, [z * f for z in s for f in phi], th))
            # the kinematics of (5) from the old increments, then the known laws of u
            dE_ = [dE_[i] + c * dE_[i + 1] for i in range(n1)] + [dy]
            e_ = list(map(add, e_, dE_))
            out.append(e_[0])
            yl = [dy / sy, *yl[: na - 1]]
            u_c = uc_law(sum(map(mul, Pb, e_)))
            du = -sum(map(mul, K, dE_)) + (u_c - uc_prev)
            uc_prev = u_c
            ul = [du / su, *ul[: nb - 1]]
        return np.array(out)

    # -- one sample ------------------------------------------------------------------------
    def step(self, e: Any, u_c: float, u_rest: float) -> float:
        """Learn from ``e(t)``; return ``u_p(t)``.

        Parameters
        ----------
        e
            The measured error vector ``e(t)`` (eq. 5), length ``len(K)``.
        u_c
            The compensator value applied at ``t``.
        u_rest
            The input of eq. (6) without ``u_p`` applied at ``t`` (it contains ``u_c``).
        """
        ev = e if type(e) is np.ndarray and e.dtype == np.float64 else np.asarray(e, np.float64)
        if ev.shape != (self.n,):
            ev = ev.reshape(-1)
            if ev.shape != (self.n,):
                raise ValueError(f"e must have {self.n} entries, got shape {ev.shape}")
        u_c, u_rest = float(u_c), float(u_rest)
        if self.use_jit:  # the kernel checks that the inputs are finite
            return self._step_jit(ev, u_c, u_rest)
        if not (np.all(np.isfinite(ev)) and math.isfinite(u_c) and math.isfinite(u_rest)):
            raise ValueError(f"e, u_c and u_rest must be finite, got {ev!r}, {u_c!r}, {u_rest!r}")
        n = self.n
        # 1. score and learn from the new sample (eqs. 19-20; the skill of the gate)
        if self._k > 0:
            dE = ev - self._e
            dy = float(dE[n - 1])
            if self._has_phi:
                theta = self.learner.theta
                self._e_hat = float(self._e[n - 1]) + self.sy * float(self._Phi.dot(theta))
                err = float(ev[n - 1]) - self._e_hat
                a = 1.0 / self.skill_window
                errs = float(ev[n - 1]) - self._ebar
                self._mse += a * (np.array([err * err, dy * dy, errs * errs]) - self._mse)
                self._n_scored += 1
                self.learner.update(self._Phi, dy / self.sy)
            self._ebar += (1.0 / self.skill_window) * (float(ev[n - 1]) - self._ebar)
            self._dyl[1:] = self._dyl[:-1].copy()
            self._dyl[0] = dy
        else:
            dE = np.zeros(n)
            self._ebar = float(ev[n - 1])
        self._e = ev.copy()
        self._dE = dE
        ready = self._k >= max(self.na, self.nb)
        active = (
            ready
            and self._n_scored >= self.skill_window
            and bool(self._mse[0] < self._mse[1])
            and bool(self._mse[0] < self._mse[2])
        )
        # 2.-4. the NMPC while the gate is open
        du_held = (u_rest + self._u_p - self._u_prev) if self._k > 0 else 0.0
        E_free = g = dU = np.zeros(0)
        u_p = self.decay * self._u_p
        if active:
            theta = self.learner.theta
            self._uc_prev = u_c  # the rollouts start from the applied u_c(t)
            E_free = self._rollout(ev, dE, du_held, theta)
            E_step = self._rollout(ev, dE, du_held + self.du, theta)
            g = (E_step - E_free) / self.du
            G = np.append(g, 0.0)[self._Gidx]
            Mx = G.T @ G + self._SLL
            rhs = -(G.T @ E_free + self._SL1 * self._u_p)
            dU = np.linalg.solve(Mx, rhs)
            u_p = min(self.max_up, max(-self.max_up, self._u_p + float(dU[0])))
        # 5. the regressor of the next prediction, with the applied input
        u = u_rest + u_p
        du = (u - self._u_prev) if self._k > 0 else 0.0
        self._dul[1:] = self._dul[:-1].copy()
        self._dul[0] = du
        if ready:
            self._phi(self._dyl, dE, self._dul, float(ev[n - 1]), self._Phi)
        self._has_phi = ready
        self._u_prev = u
        self._u_p = u_p
        self._uc_prev = u_c
        self._k += 1
        self._last = WorkingInfo(self._e_hat, E_free, g, dU, self.skill, active, u_p)
        return u_p

    __call__ = step

    # -- the compiled path -----------------------------------------------------------------
    def _kernel_blocks(self) -> None:
        """The compiled path's parameters and state: one float and one int block.

        Layouts: ``fracsync.control._kernels.working_layout`` and its ``WI_*`` / ``WB_*``
        constants; the named parts below are views into the float block, so the kernel
        (:func:`~fracsync.control._kernels.working_sample`) and the properties read the same
        numbers. The antecedents are the network's :meth:`~fracsync.fuzzy.FuzzyNetwork.
        kernel_view` (fixed: only the consequents are learnt).
        """
        K_ = _kernels
        view = self.network.kernel_view()
        nmu = int(view.m_flat.size)
        sizes = K_.working_layout(self.n, self.na, self.nb, self.Np, self.Nc, self.M, nmu)
        offsets = np.concatenate(([0], np.cumsum(sizes))).astype(np.intp)
        self._kb = np.zeros(int(offsets[-1]))
        ipar = [self.n, self.na, self.nb, self.Np, self.Nc, self.M, self.skill_window]
        ipar.append(_UC_CODES[self.compensator.kind])
        gather = np.asarray(view.gather, dtype=np.intp).reshape(-1)
        self._ki = np.concatenate((ipar, [nmu], offsets, gather)).astype(np.intp)
        assert self._ki[K_.WI_OFF] == 0 and self._ki.shape[0] == K_.WI_GATHER + gather.size

        def part(k: int) -> Array:
            return self._kb[offsets[k] : offsets[k + 1]]

        uc = self.compensator
        part(K_.WB_PAR)[:] = [
            self.c,
            self.sy,
            self.su,
            self.se,
            self.max_up,
            self.du,
            self.decay,
            1.0 / self.skill_window,
            self.learner.forgetting,
            uc.gain,
            uc.width,
            view.scale,
        ]
        part(K_.WB_K)[:] = self.K
        part(K_.WB_PB)[:] = uc.Pb
        part(K_.WB_SLL)[:] = self._SLL.reshape(-1)
        part(K_.WB_SL1)[:] = self._SL1
        part(K_.WB_MF)[:] = view.m_flat
        part(K_.WB_NEGA)[:] = view.neg_a_flat
        self._bind_views()

    def _bind_views(self) -> None:
        """The named parts of the float block as views of it (again after a copy: pickling
        copies a view as an array of its own, which the kernel would no longer write)."""
        K_ = _kernels

        def part(k: int) -> Array:
            return self._kb[self._ki[K_.WI_OFF + k] : self._ki[K_.WI_OFF + k + 1]]

        Mp = self.M * self.p
        self._kf = part(K_.WB_KF)
        self._kv = part(K_.WB_KV)
        self._kP = part(K_.WB_P).reshape(Mp, Mp)
        self._kEf = part(K_.WB_EF)
        self._kg = part(K_.WB_G)
        self._kdU = part(K_.WB_DU)

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind_views()

    def advance(self, e: Array, u_c: float, u_rest: float) -> float:
        """:meth:`step` without converting its arguments: ``e`` a float64 array of shape
        ``(n,)``, ``u_c`` and ``u_rest`` numbers (a caller that has them so, every sample)."""
        if self.use_jit:  # the kernel checks that the inputs are finite
            return self._step_jit(e, float(u_c), float(u_rest))
        return self.step(e, u_c, u_rest)

    def _step_jit(self, ev: Array, u_c: float, u_rest: float) -> float:
        flag = _kernels.working_sample(ev, u_c, u_rest, self._kb, self._ki)
        if flag:
            if flag == 2:
                raise ValueError(
                    f"e, u_c and u_rest must be finite, got {ev!r}, {u_c!r}, {u_rest!r}"
                )
            raise FloatingPointError(f"psi's prediction or its RLS update is not finite (e={ev!r})")
        return float(self._kf[_kernels.WK_UP])
