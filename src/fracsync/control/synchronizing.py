r"""The synchronizing controller of eq. (6) and its configuration.

.. math::  u = -\hat f - K^T e + D^q y_n + u_c + u_p                     \qquad (6)

with ``e = x - y`` (eq. 5; note the paper's Table 1 reports ``e_1 = y_1 - x_1``, the opposite
sign, which does not change an MSE), ``f_hat = theta^T zeta(x)`` from a fuzzy network adapted
by ``D^q theta = gamma e^T P b zeta`` (40), the compensator ``u_c`` of eq. (44) and the
predictive term ``u_p`` of Section 4. Every part can be switched off for ablations.

Per-channel systems (Example 2) are controlled with one :class:`SynchronizingController` per
state (``channel=i``, ``K`` of length 1, the network fed the whole slave state); see
:class:`ChannelBank` and :func:`channel_bank`.

(Over 500 lines: ``ControllerConfig`` and its checks are about 300 of them. They leave this
module with the nested controller config, which is not done yet; the controller itself is
about 240.)
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..fde.delay import DelayBuffer
from .compensators import SignCompensator, SmoothCompensator, boundary_layer
from .design import check_matignon, companion_matrix, input_vector, lyapunov_P
from .predictive import PredictiveController, PsiInputs, RegressorModel, _weight
from .working import CompensatorModel, WorkingPredictiveController

__all__ = [
    "ChannelBank",
    "ControlOutput",
    "ControllerConfig",
    "IdealEstimator",
    "OracleResidual",
    "SynchronizingController",
    "build_f_network",
    "build_psi_network",
    "build_working_psi",
    "channel_bank",
    "check_compatible",
]

Array = NDArray[np.float64]


def _vector(x: Any) -> Array:
    """``x`` as a 1-D float array (itself if it is one: the loop passes arrays each sample)."""
    if type(x) is np.ndarray and x.dtype == np.float64 and x.ndim == 1:
        return x
    return np.asarray(x, dtype=np.float64).reshape(-1)


def _floats(name: str, value: Any, length: int | None = None) -> tuple[float, ...]:
    if np.ndim(value) == 0:
        value = (value,)
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a sequence of numbers, got {value!r}") from None
    if not out or not all(math.isfinite(v) for v in out):
        raise ValueError(f"{name} must be non-empty and finite, got {value!r}")
    if length is not None and len(out) != length:
        raise ValueError(f"{name} must have {length} entries, got {value!r}")
    return out


def _pos(name: str, value: Any, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    ok = v >= 0.0 if allow_zero else v > 0.0
    if not (math.isfinite(v) and ok):
        raise ValueError(
            f"{name} must be {'>= 0' if allow_zero else '> 0'} and finite, got {value!r}"
        )
    return v


def _weight_value(name: str, value: Any) -> float | tuple[tuple[float, ...], ...]:
    """A weight as a float or a tuple of rows (a 1-D sequence is a diagonal)."""
    if np.ndim(value) == 0:
        return _pos(name, value)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number or a matrix, got {value!r}") from None
    if arr.ndim == 1:
        arr = np.diag(arr)
    if arr.ndim != 2 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a positive number or a finite matrix, got {value!r}")
    return tuple(tuple(float(v) for v in row) for row in arr)


def _int_field(name: str, value: Any, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {value!r}")
    return int(value)


def _interval(name: str, value: Any) -> tuple[float, float]:
    lo, up = _floats(name, value, 2)
    if not (0.0 < lo <= up):
        raise ValueError(f"{name} must be an interval (lower, upper) with 0 < lower <= upper")
    return lo, up


@dataclass(frozen=True)
class ControllerConfig:
    """Everything that defines a :class:`SynchronizingController`.

    The declared defaults follow Example 1's printed values; the values chosen where the paper
    is silent (``H``, ``gamma``, ``f_recurrent_weight``, ...) are those of
    ``fracsync/experiments/data/example1.toml``, not these defaults.

    Feedback
        ``K`` (eq. 8; must satisfy Matignon's condition for ``order``), ``order`` (``q``),
        ``dt`` (sample time), ``H`` (eq. 37: a positive scalar meaning ``H I``, or an SPD
        matrix as nested tuples).
    Structure
        ``channel``: ``None`` for the chain form (``e = x - y``, ``len(K)`` states), or the
        index ``i`` of the state controlled by this instance (``e = x_i - y_i``, ``len(K) = 1``).
        ``state_dim``: the slave's number of states (the network's inputs); default ``len(K)``
        for the chain form, required for a channel.
    f_hat (eqs. 10-17, 40)
        ``use_fhat`` (``False``: ``f_hat = 0``), ``network`` (``"type2"`` or ``"type1"``),
        ``fuzzifier`` (``"nonsingleton"`` or ``"singleton"``), ``f_centers`` (MF centres for
        every input; Example 1's ``[10, 0, 10]`` with the lost minus sign restored),
        ``f_sigma`` and ``f_input_sigma`` (width intervals; a type-1 network uses their
        midpoints), ``f_recurrent_weight``, ``gamma`` (``>= 0``; 0 freezes ``theta``),
        ``adaptive_order`` (``None``: ``order``; 1: integer-order law), ``theta_radius``
        (projection ball or ``None``), ``memory`` (the law's integrator memory).
    u_c (eq. 44)
        ``use_uc``, ``compensator`` (``"tanh"``, the default: ``-G tanh(s / w)``, the
        recommended smooth form; ``"sign"``: eq. (44) as printed, which alternates every
        sample; or ``"saturation"``), ``max_eps``
        (``Max_|eps|``), ``uc_gain`` (default ``max_up + max_eps``, eq. 44), ``uc_width``
        (boundary layer of the smooth forms, in units of ``e^T P b``; ``None``, the default:
        by the rule of :attr:`compensator_width`).
    u_p (Section 4)
        ``use_up``, ``max_up`` (``Max_up``, both sides, also used in the gain of ``u_c``),
        ``predictor``: ``"working"`` (default, :mod:`fracsync.control.working`: a first-order
        RNT2FNN of the error increments, Bryson-weighted NMPC, skill gate) or ``"printed"``
        (eq. 51 as printed, the preset of the paper's tables).
    u_p, the working predictor (``wp_*``, :class:`~fracsync.control.working.
    WorkingPredictiveController`)
        ``wp_lags_e`` (lags of ``Delta e_n``), ``wp_lags_u`` (lags of ``Delta u``),
        ``wp_horizon`` (``Np``; default the rule ``T / dt``), ``wp_time_constant`` (``T`` in
        seconds; default ``1 / min |Re eig(A)|``), ``wp_input_gain`` (the plant's input gain in
        the nominal model of the weights, 1 as eq. 7), ``wp_control_horizon`` (``Nc``),
        ``wp_effort``
        (the factor on Bryson's effort weights), ``wp_skill_window`` (samples of the skill
        gate's window), ``wp_p0``, ``wp_forgetting`` (its RLS). The antecedent MFs use
        ``psi_sigma``, ``psi_input_sigma``, ``network`` and ``fuzzifier``.
    u_p, the printed predictor (``predictor = "printed"``)
        ``Np``, ``Nc``,
        ``Q``, ``R`` (``delta``), ``du_min``, ``step_response_every``, ``step_tol`` (the
        round-off floor of the step response, :class:`PredictiveController`), the inputs of ``psi``
        (``psi_e_lags``, ``psi_use_uc``, ``psi_use_up``), its MFs (2 per input, centred at
        ``+-`` the input's scale: ``psi_e_scale`` for errors, the ``u_c`` gain and ``max_up``
        for the inputs; widths ``psi_sigma`` times the scale, input widths
        ``psi_input_sigma`` times the scale), ``psi_recurrent_weight``, RLS ``p0`` and
        ``forgetting``.
    """

    K: tuple[float, ...] = (900.0, 30.0)
    order: float = 0.98
    dt: float = 1e-3
    H: float | tuple[tuple[float, ...], ...] = 1.0
    channel: int | None = None
    state_dim: int | None = None
    # f_hat
    use_fhat: bool = True
    network: Literal["type2", "type1"] = "type2"
    fuzzifier: Literal["nonsingleton", "singleton"] = "nonsingleton"
    f_centers: tuple[float, ...] = (-10.0, 0.0, 10.0)
    f_sigma: tuple[float, float] = (5.0, 10.0)
    f_input_sigma: tuple[float, float] = (0.01, 0.1)
    f_recurrent_weight: float = 0.0
    recurrence: Literal["convex", "paper", "none"] = "convex"
    fuzzification: Literal["exact", "paper"] = "exact"
    normalization: Literal["nie-tan", "paper"] = "nie-tan"
    gamma: float = 1000.0
    adaptive_order: float | None = None
    theta_radius: float | None = None
    memory: str = "exact"
    # u_c
    use_uc: bool = True
    compensator: Literal["sign", "tanh", "saturation"] = "tanh"
    max_eps: float = 1.0
    uc_gain: float | None = None
    uc_width: float | None = None
    # u_p
    use_up: bool = True
    max_up: float = 10.0
    Np: int = 10
    Nc: int | None = None
    Q: float | tuple[tuple[float, ...], ...] = 1.0
    R: float | tuple[tuple[float, ...], ...] = 1e-3
    du_min: float = 1e-3
    step_response_every: int = 1
    step_tol: float = 1e-12
    psi_e_lags: tuple[int, ...] = (1, 2)
    psi_use_uc: bool = True
    psi_use_up: bool = True
    psi_e_scale: float = 1.0
    psi_sigma: tuple[float, float] = (0.5, 1.0)
    psi_input_sigma: tuple[float, float] = (0.01, 0.1)
    psi_recurrent_weight: float = 0.0
    p0: float = 100.0
    forgetting: float = 1.0
    # which u_p (the printed NMPC above, or the working one below)
    predictor: Literal["working", "printed"] = "working"
    # the working predictor (fracsync.control.working)
    wp_lags_e: int = 2
    wp_lags_u: int = 1
    wp_horizon: int | None = None
    wp_time_constant: float | None = None
    wp_input_gain: float = 1.0
    wp_control_horizon: int = 1
    wp_effort: float = 2.0
    wp_skill_window: int = 100
    wp_p0: float = 100.0
    wp_forgetting: float = 1.0

    def __post_init__(self) -> None:
        K = _floats("K", self.K)
        object.__setattr__(self, "K", K)
        q = float(self.order)
        if not (math.isfinite(q) and 0.0 < q <= 1.0):
            raise ValueError(f"order must lie in (0, 1], got {self.order!r}")
        object.__setattr__(self, "order", q)
        object.__setattr__(self, "dt", _pos("dt", self.dt))
        if self.channel is not None:
            if isinstance(self.channel, bool) or not isinstance(self.channel, (int, np.integer)):
                raise ValueError(f"channel must be None or a state index, got {self.channel!r}")
            if self.channel < 0:
                raise ValueError(f"channel must be >= 0, got {self.channel!r}")
            if len(K) != 1:
                raise ValueError(f"K must have length 1 for a per-channel controller, got {K}")
            if self.state_dim is None:
                raise ValueError("state_dim is required for a per-channel controller")
        sd = len(K) if self.state_dim is None else self.state_dim
        if isinstance(sd, bool) or not isinstance(sd, (int, np.integer)) or sd < 1:
            raise ValueError(f"state_dim must be a positive integer, got {self.state_dim!r}")
        if self.channel is None and sd != len(K):
            raise ValueError(
                f"state_dim ({sd}) must equal len(K) ({len(K)}) in the chain form (eq. 8)"
            )
        if self.channel is not None and self.channel >= sd:
            raise ValueError(f"channel must be < state_dim = {sd}, got {self.channel}")
        object.__setattr__(self, "state_dim", int(sd))
        if self.network not in ("type2", "type1"):
            raise ValueError(f"network must be 'type2' or 'type1', got {self.network!r}")
        if self.fuzzifier not in ("nonsingleton", "singleton"):
            raise ValueError(
                f"fuzzifier must be 'nonsingleton' or 'singleton', got {self.fuzzifier!r}"
            )
        for name, allowed in (
            ("recurrence", ("convex", "paper", "none")),
            ("fuzzification", ("exact", "paper")),
            ("normalization", ("nie-tan", "paper")),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if self.compensator not in ("sign", "tanh", "saturation"):
            raise ValueError(
                f"compensator must be 'sign', 'tanh' or 'saturation', got {self.compensator!r}"
            )
        object.__setattr__(self, "f_centers", _floats("f_centers", self.f_centers))
        object.__setattr__(self, "f_sigma", _interval("f_sigma", self.f_sigma))
        object.__setattr__(self, "f_input_sigma", _interval("f_input_sigma", self.f_input_sigma))
        object.__setattr__(self, "gamma", _pos("gamma", self.gamma, allow_zero=True))
        if self.adaptive_order is not None:
            a = float(self.adaptive_order)
            if not (math.isfinite(a) and 0.0 < a <= 1.0):
                raise ValueError(f"adaptive_order must lie in (0, 1], got {self.adaptive_order!r}")
        if self.theta_radius is not None:
            _pos("theta_radius", self.theta_radius)
        object.__setattr__(self, "max_up", _pos("max_up", self.max_up))
        object.__setattr__(self, "max_eps", _pos("max_eps", self.max_eps, allow_zero=True))
        if self.uc_gain is not None:
            object.__setattr__(self, "uc_gain", _pos("uc_gain", self.uc_gain))
        if self.uc_width is not None:
            object.__setattr__(self, "uc_width", _pos("uc_width", self.uc_width))
        object.__setattr__(self, "psi_e_scale", _pos("psi_e_scale", self.psi_e_scale))
        object.__setattr__(self, "psi_sigma", _interval("psi_sigma", self.psi_sigma))
        object.__setattr__(
            self, "psi_input_sigma", _interval("psi_input_sigma", self.psi_input_sigma)
        )
        for name in ("f_recurrent_weight", "psi_recurrent_weight"):
            w = float(getattr(self, name))
            if not (0.0 <= w < 1.0):
                raise ValueError(f"{name} must lie in [0, 1), got {getattr(self, name)!r}")
        # horizons and weights are checked by PredictiveController; the cheap ones here too
        if isinstance(self.Np, bool) or not isinstance(self.Np, (int, np.integer)) or self.Np < 1:
            raise ValueError(f"Np must be an integer >= 1, got {self.Np!r}")
        if self.Nc is not None:
            if isinstance(self.Nc, bool) or not isinstance(self.Nc, (int, np.integer)):
                raise ValueError(f"Nc must be an integer >= 1, got {self.Nc!r}")
            if not 1 <= self.Nc <= self.Np:
                raise ValueError(f"Nc must satisfy 1 <= Nc <= Np = {self.Np}, got {self.Nc}")
        if self.predictor not in ("working", "printed"):
            raise ValueError(f"predictor must be 'working' or 'printed', got {self.predictor!r}")
        for name, lo in (
            ("wp_lags_e", 1),
            ("wp_lags_u", 1),
            ("wp_control_horizon", 1),
            ("wp_skill_window", 1),
        ):
            _int_field(name, getattr(self, name), lo)
        if self.wp_horizon is not None:
            _int_field("wp_horizon", self.wp_horizon, 1)
            if self.wp_control_horizon > self.wp_horizon:
                raise ValueError(
                    f"wp_control_horizon ({self.wp_control_horizon}) must be <= wp_horizon "
                    f"({self.wp_horizon})"
                )
        if self.wp_time_constant is not None:
            object.__setattr__(
                self, "wp_time_constant", _pos("wp_time_constant", self.wp_time_constant)
            )
        object.__setattr__(self, "wp_effort", _pos("wp_effort", self.wp_effort))
        object.__setattr__(self, "wp_input_gain", _pos("wp_input_gain", self.wp_input_gain))
        object.__setattr__(self, "wp_p0", _pos("wp_p0", self.wp_p0))
        rho = _pos("wp_forgetting", self.wp_forgetting)
        if rho > 1.0:
            raise ValueError(f"wp_forgetting must lie in (0, 1], got {self.wp_forgetting!r}")
        object.__setattr__(self, "wp_forgetting", rho)
        inputs = PsiInputs(self.psi_e_lags, self.psi_use_uc, self.psi_use_up)  # validates
        object.__setattr__(self, "psi_e_lags", inputs.e_lags)
        # matrices from a TOML/JSON mapping arrive as lists: keep the config hashable
        for name in ("H", "Q", "R"):
            object.__setattr__(self, name, _weight_value(name, getattr(self, name)))
        # the printed NMPC's settings are checked here too, whichever predictor is used (a bad
        # value is an error even while it is not in use)
        _weight("Q", self.Q, self.Np)
        _weight("R", self.R, self.Np if self.Nc is None else self.Nc)
        object.__setattr__(self, "du_min", _pos("du_min", self.du_min))
        _int_field("step_response_every", self.step_response_every, 1)
        tol = self.step_tol
        if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not 0.0 <= tol < 1.0:
            raise ValueError(f"step_tol must be a number in [0, 1), got {tol!r}")
        object.__setattr__(self, "p0", _pos("p0", self.p0))
        fg = _pos("forgetting", self.forgetting)
        if fg > 1.0:
            raise ValueError(f"forgetting must lie in (0, 1], got {self.forgetting!r}")

    @classmethod
    def from_dict(cls, mapping: Mapping[str, Any]) -> ControllerConfig:
        """Build from a mapping (e.g. a TOML table); unknown keys raise ``ValueError``."""
        valid = {f.name for f in dataclasses.fields(cls)}
        bad = sorted(set(mapping) - valid)
        if bad:
            names = ", ".join(sorted(valid))
            raise ValueError(f"unknown ControllerConfig field(s): {', '.join(bad)}; valid: {names}")
        return cls(**dict(mapping))

    @property
    def n(self) -> int:
        """Length of the error vector ``e`` (``len(K)``)."""
        return len(self.K)

    @property
    def compensator_gain(self) -> float:
        """``Max_up + Max_eps`` (eq. 44) unless ``uc_gain`` is given."""
        return self.uc_gain if self.uc_gain is not None else self.max_up + self.max_eps

    @property
    def compensator_width(self) -> float:
        r"""The smooth compensator's boundary layer ``w``: ``uc_width``, or by rule if ``None``.

        One sample of ``u_c = +-G`` (``G`` = :attr:`compensator_gain`) moves the last error
        state by ``G dt^q / Gamma(1 + q)`` and ``s = e^T P b`` by ``(P b)_n`` times that, so
        ``u_c = -G tanh(s / w)`` has a one-sample loop gain on ``s`` of that over ``w`` and
        alternates from sample to sample above 1. The rule gives it a gain of 1/2:

        .. math:: w = 2 (P b)_n G \, dt^q / \Gamma(1 + q),

        with ``P`` the Lyapunov matrix of ``K`` and ``H`` (eq. 37). Example 1's gains give
        ``w = 8.962e-4``.
        """
        if self.uc_width is not None:
            return float(self.uc_width)
        pb_n = (lyapunov_P(companion_matrix(self.K), self.H) @ input_vector(self.n))[-1]
        return boundary_layer(pb_n, self.compensator_gain, self.order, self.dt)

    def replace(self, **changes: Any) -> ControllerConfig:
        """A copy with some fields changed (unknown names raise ``ValueError``)."""
        valid = {f.name for f in dataclasses.fields(self)}
        bad = sorted(set(changes) - valid)
        if bad:
            raise ValueError(f"unknown ControllerConfig field(s): {', '.join(bad)}")
        return dataclasses.replace(self, **changes)


class ControlOutput(NamedTuple):
    """The input and its parts (eq. 6): ``u = u_fhat + u_fb + dqy_n + u_c + u_p - known``."""

    u: float
    u_fhat: float
    """``-f_hat``."""
    u_fb: float
    """``-K^T e``."""
    u_c: float
    u_p: float
    dqy_n: float
    """The master's ``D^q y_n`` that was fed forward."""


def build_f_network(config: ControllerConfig) -> Any:
    """The network ``f_hat`` of ``config`` (RNT2FNN or RNT1FNN on the slave state)."""
    from ..fuzzy import RNT1FNN, RNT2FNN

    assert config.state_dim is not None
    centers = np.tile(np.asarray(config.f_centers), (config.state_dim, 1))
    single = config.fuzzifier == "singleton"
    if config.network == "type2":
        return RNT2FNN(
            centers,
            config.f_sigma,
            input_sigma=None if single else config.f_input_sigma,
            recurrent_weight=config.f_recurrent_weight,
            **_net_options(config, config.f_recurrent_weight),
        )
    return RNT1FNN(
        centers,
        0.5 * sum(config.f_sigma),
        input_sigma=None if single else 0.5 * sum(config.f_input_sigma),
        recurrent_weight=config.f_recurrent_weight,
        **_net_options(config, config.f_recurrent_weight),
    )


def _net_options(config: ControllerConfig, weight: float) -> dict[str, Any]:
    """The printed-vs-sound options of eqs. (11)-(17) for a network with recurrent ``weight``."""
    # A zero weight means no recurrence whatever the form (and keeps psi's fast rollouts).
    recurrence = "none" if weight == 0.0 else config.recurrence
    return {
        "recurrence": recurrence,
        "fuzzification": config.fuzzification,
        "normalization": config.normalization,
    }


def build_psi_network(config: ControllerConfig) -> Any:
    """The error model ``psi`` of ``config``: 2 MFs per input at ``+-`` the input's scale."""
    from ..fuzzy import RNT1FNN, RNT2FNN

    scales = [config.psi_e_scale] * len(config.psi_e_lags)
    if config.psi_use_uc:
        scales.append(config.compensator_gain)
    if config.psi_use_up:
        scales.append(config.max_up)
    s = np.asarray(scales)
    centers = np.stack([-s, s], axis=1)
    lo, up = config.psi_sigma
    slo = np.stack([lo * s, lo * s], axis=1)
    sup = np.stack([up * s, up * s], axis=1)
    xlo, xup = config.psi_input_sigma
    single = config.fuzzifier == "singleton"
    if config.network == "type2":
        return RNT2FNN(
            centers,
            (slo, sup),
            input_sigma=None if single else (xlo * s, xup * s),
            recurrent_weight=config.psi_recurrent_weight,
            **_net_options(config, config.psi_recurrent_weight),
        )
    return RNT1FNN(
        centers,
        0.5 * (slo + sup),
        input_sigma=None if single else 0.5 * (xlo + xup) * s,
        recurrent_weight=config.psi_recurrent_weight,
        **_net_options(config, config.psi_recurrent_weight),
    )


def build_working_psi(config: ControllerConfig) -> Any:
    """The antecedent network of the working ``psi``: one input ``e_n / s_e``, 2 MFs at ``+-1``.

    Widths ``psi_sigma`` and input widths ``psi_input_sigma`` (in units of the scale), type and
    fuzzifier as ``network`` and ``fuzzifier``; no recurrence (the model is stateless, so its
    rollouts need no rewinding).
    """
    from ..fuzzy import RNT1FNN, RNT2FNN

    centers = [[-1.0, 1.0]]
    lo, up = config.psi_sigma
    xlo, xup = config.psi_input_sigma
    single = config.fuzzifier == "singleton"
    opts: dict[str, Any] = {
        "recurrence": "none",
        "fuzzification": config.fuzzification,
        "normalization": config.normalization,
    }
    if config.network == "type2":
        return RNT2FNN(centers, (lo, up), input_sigma=None if single else (xlo, xup), **opts)
    return RNT1FNN(
        centers, 0.5 * (lo + up), input_sigma=None if single else 0.5 * (xlo + xup), **opts
    )


def build_working_predictor(
    config: ControllerConfig, Pb: Any, *, use_jit: bool | None = None
) -> WorkingPredictiveController:
    """The working NMPC of ``config`` (``P b`` of the controller's Lyapunov matrix)."""
    kind = config.compensator if config.use_uc else None
    uc = CompensatorModel.of(
        kind, config.compensator_gain, config.compensator_width, Pb, config.order, config.dt
    )
    return WorkingPredictiveController(
        build_working_psi(config),
        K=config.K,
        order=config.order,
        dt=config.dt,
        max_up=config.max_up,
        compensator=uc,
        lags_e=config.wp_lags_e,
        lags_u=config.wp_lags_u,
        Np=config.wp_horizon,
        time_constant=config.wp_time_constant,
        input_gain=config.wp_input_gain,
        Nc=config.wp_control_horizon,
        effort=config.wp_effort,
        skill_window=config.wp_skill_window,
        p0=config.wp_p0,
        forgetting=config.wp_forgetting,
        use_jit=use_jit,
    )


class SynchronizingController:
    r"""The law (6) with its adaptive estimator (40), compensator (44) and NMPC (Section 4).

    Parameters
    ----------
    config
        A :class:`ControllerConfig`.
    f_network
        The estimator of ``f`` (a :class:`~fracsync.control.RegressorModel` with
        ``state_dim`` inputs); default built from ``config`` (:func:`build_f_network`).
    psi_network
        The error model of the NMPC; default built from ``config`` (:func:`build_psi_network`).
    psi_learner
        The learner of ``psi`` (default RLS).

    Notes
    -----
    Order of operations at sample ``t``: ``f_hat = theta(t)^T zeta(x(t))``, ``u_c(e(t))``,
    ``u_p(t)`` from the NMPC (which first learns from ``e_1(t)``), then
    ``theta(t+1)`` by one step of the adaptive law with ``s = e(t)^T P b`` and ``zeta``
    held over the sample (the law is integrated with the library's stepper).

    ``__call__(t, x, y, dqy)`` returns ``(u, parts)`` for :func:`fracsync.sim.simulate`;
    :meth:`step` returns a :class:`ControlOutput`.

    Examples
    --------
    >>> from fracsync.control import ControllerConfig, SynchronizingController
    >>> ctrl = SynchronizingController(ControllerConfig(use_up=False))
    >>> u, parts = ctrl(0.0, [1.0, -1.0], [0.0, 0.0], [0.0, 62.5])
    >>> sorted(parts)
    ['u_c', 'u_fb', 'u_fhat', 'u_p']
    >>> parts["u_fb"], parts["u_c"]  # -K^T e with e = x - y; -11 sign(e^T P b)
    (-870.0, 11.0)
    """

    def __init__(
        self,
        config: ControllerConfig | None = None,
        *,
        f_network: RegressorModel | None = None,
        psi_network: RegressorModel | None = None,
        psi_learner: Any = None,
    ) -> None:
        cfg = ControllerConfig() if config is None else config
        if not isinstance(cfg, ControllerConfig):
            raise ValueError(f"config must be a ControllerConfig, got {config!r}")
        self.config = cfg
        self.A = companion_matrix(cfg.K)
        check_matignon(self.A, cfg.order, name="K")
        self.b = input_vector(cfg.n)
        self.P = lyapunov_P(self.A, cfg.H)
        self._K = np.asarray(cfg.K)
        self._Pb = self.P @ self.b
        self._ch = cfg.channel
        assert cfg.state_dim is not None
        self._d = cfg.state_dim
        self._e = np.zeros(self._d if self._ch is None else 1)
        self._uc: SignCompensator | SmoothCompensator | None = None
        if cfg.use_uc:
            gain = cfg.compensator_gain
            if cfg.compensator == "sign":
                self._uc = SignCompensator(self.P, self.b, gain)
            else:
                width = cfg.compensator_width
                self._uc = SmoothCompensator(self.P, self.b, gain, width, cfg.compensator)
        self.f_network: Any = None
        self._law: Any = None
        if cfg.use_fhat:
            net = build_f_network(cfg) if f_network is None else f_network
            n_in = getattr(net, "n_inputs", cfg.state_dim)
            if n_in != cfg.state_dim:
                raise ValueError(
                    f"f_network has {n_in} inputs but the slave state has {cfg.state_dim}"
                )
            self.f_network = net
            self._theta0 = np.array(net.theta, dtype=np.float64)
        self.nmpc: PredictiveController | WorkingPredictiveController | None = None
        self._working = cfg.use_up and cfg.predictor == "working"
        if self._working:
            if psi_network is not None or psi_learner is not None:
                raise ValueError(
                    "psi_network and psi_learner are for predictor='printed'; the working "
                    "predictor builds its own psi (build_working_psi)"
                )
            self.nmpc = build_working_predictor(cfg, self._Pb)
        elif cfg.use_up:
            psi = build_psi_network(cfg) if psi_network is None else psi_network
            self.nmpc = PredictiveController(
                psi,
                psi_learner,
                Np=cfg.Np,
                Nc=cfg.Nc,
                Q=cfg.Q,
                R=cfg.R,
                max_up=cfg.max_up,
                du_min=cfg.du_min,
                inputs=PsiInputs(cfg.psi_e_lags, cfg.psi_use_uc, cfg.psi_use_up),
                step_response_every=cfg.step_response_every,
                step_tol=cfg.step_tol,
                p0=cfg.p0,
                forgetting=cfg.forgetting,
            )
        self._timings: dict[str, float] = {}
        self.reset()

    def _new_law(self) -> Any:
        from ..fuzzy import FractionalAdaptiveLaw

        cfg = self.config
        return FractionalAdaptiveLaw(
            self._theta0.shape[0],
            order=cfg.order if cfg.adaptive_order is None else cfg.adaptive_order,
            dt=cfg.dt,
            gamma=cfg.gamma,
            theta0=self._theta0,
            radius=cfg.theta_radius,
            memory=cfg.memory,
        )

    def reset(self) -> None:
        """Back to the initial state (``theta``, recurrent states, NMPC, timings)."""
        if self.f_network is not None:
            self.f_network.reset()
            self.f_network.theta = self._theta0.copy()
            self._theta = self._theta0.copy()
            self._law = self._new_law() if self.config.gamma > 0.0 else None
        if self.nmpc is not None:
            self.nmpc.reset()
        self._timings = {"fhat_s": 0.0, "adaptive_law_s": 0.0, "nmpc_s": 0.0}

    @property
    def timings(self) -> dict[str, float]:
        """Seconds spent since :meth:`reset` (``time.perf_counter``) per part of :meth:`step`.

        ``fhat_s`` (the network ``f_hat``), ``adaptive_law_s`` (eq. 40), ``nmpc_s`` (the whole
        predictive controller) and, with an NMPC, ``psi_rls_s``: the part of ``nmpc_s`` spent
        advancing ``psi`` along the data and in its RLS update.
        """
        out = dict(self._timings)
        if isinstance(self.nmpc, PredictiveController):
            out["psi_rls_s"] = self.nmpc.timings["psi_rls_s"]
        return out

    @property
    def theta(self) -> Array | None:
        """The current parameters of ``f_hat`` (``None`` without an estimator)."""
        return None if self.f_network is None else self._theta.copy()

    def error(self, x: Any, y: Any) -> Array:
        """The error vector ``e = x - y`` (eq. 5) seen by this controller."""
        xa = np.asarray(x, dtype=np.float64).reshape(-1)
        ya = np.asarray(y, dtype=np.float64).reshape(-1)
        if xa.shape != (self._d,) or ya.shape != (self._d,):
            raise ValueError(f"x and y must have shape ({self._d},), got {xa.shape} and {ya.shape}")
        if self._ch is None:
            return xa - ya
        return np.array([xa[self._ch] - ya[self._ch]])

    def _dq(self, dqy: Any) -> float:
        d = np.asarray(dqy, dtype=np.float64).reshape(-1)
        if d.shape[0] == 1:
            return float(d[0])
        if d.shape[0] != self._d:
            raise ValueError(
                f"dqy must be D^q y_n (one number) or D^q y ({self._d} numbers), got {d.shape}"
            )
        return float(d[-1] if self._ch is None else d[self._ch])

    def step(self, t: float, x: Any, y: Any, dqy: Any, *, f_known: float = 0.0) -> ControlOutput:
        """The input ``u(t)`` of eq. (6) and its parts.

        Parameters
        ----------
        t
            Sample time (unused by the law; kept for the closed-loop interface).
        x, y
            Slave (measured) and master states, shape ``(state_dim,)``.
        dqy
            The master's ``D^q y_n`` (one number), or the whole ``D^q y`` of shape
            ``(state_dim,)`` from which the controlled entry is taken.
        f_known
            A known part of the slave's dynamics to cancel exactly (none in the paper).
        """
        xa = _vector(x)
        ya = _vector(y)
        if xa.shape != (self._d,) or ya.shape != (self._d,):
            raise ValueError(f"x and y must have shape ({self._d},), got {xa.shape} and {ya.shape}")
        e = self._e  # the error, in the controller's own array (read by the parts below)
        if self._ch is None:
            np.subtract(xa, ya, out=e)
        else:
            e[0] = xa[self._ch] - ya[self._ch]
        if type(dqy) is np.ndarray and dqy.shape == (self._d,):  # the loop's row of D^q y
            dqy_n = float(dqy[-1] if self._ch is None else dqy[self._ch])
        else:
            dqy_n = float(dqy) if type(dqy) is float else self._dq(dqy)
        u_fb = -float(self._K.dot(e))
        c0 = time.perf_counter()
        f_hat = 0.0
        zeta = None
        if self.f_network is not None:
            zeta = self.f_network.regressor(xa)
            f_hat = float(zeta.dot(self._theta))
        c1 = time.perf_counter()
        u_c = self._uc(e) if self._uc is not None else 0.0
        nmpc = self.nmpc
        if isinstance(nmpc, WorkingPredictiveController):
            u_rest = -f_hat + u_fb + dqy_n + u_c - float(f_known)  # eq. (6) without u_p
            u_p = nmpc.step(e, u_c, u_rest)
        elif nmpc is not None:
            u_p = nmpc.step(float(e[0]), u_c)
        else:
            u_p = 0.0
        c2 = time.perf_counter()
        if self._law is not None and zeta is not None:
            s = float(self._Pb.dot(e))
            law = self._law  # advance: the law's own array (read here, never written)
            self._theta = getattr(law, "advance", law.update)(s, zeta)
            self.f_network.theta = self._theta
        c3 = time.perf_counter()
        tm = self._timings
        tm["fhat_s"] += c1 - c0
        tm["nmpc_s"] += c2 - c1
        tm["adaptive_law_s"] += c3 - c2
        u = -f_hat + u_fb + dqy_n + u_c + u_p - float(f_known)
        return ControlOutput(u, -f_hat, u_fb, u_c, u_p, dqy_n)

    def __call__(self, t: float, x: Any, y: Any, dqy: Any) -> tuple[float, dict[str, float]]:
        out = self.step(t, x, y, dqy)
        return out.u, {
            "u_fhat": out.u_fhat,
            "u_fb": out.u_fb,
            "u_c": out.u_c,
            "u_p": out.u_p,
        }


class ChannelBank:
    """One :class:`SynchronizingController` per channel, called as one controller.

    ``u`` and every logged part are arrays with one entry per channel.
    """

    def __init__(self, controllers: Sequence[SynchronizingController]) -> None:
        if not controllers:
            raise ValueError("controllers must not be empty")
        dims = {c.config.state_dim for c in controllers}
        if len(dims) != 1:
            raise ValueError(f"controllers disagree on state_dim: {sorted(dims)}")  # type: ignore[type-var]
        self.controllers = list(controllers)

    @property
    def timings(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for c in self.controllers:
            for k, v in c.timings.items():
                out[k] = out.get(k, 0.0) + v
        return out

    def reset(self) -> None:
        for c in self.controllers:
            c.reset()

    def step(self, t: float, x: Any, y: Any, dqy: Any) -> list[ControlOutput]:
        return [c.step(t, x, y, dqy) for c in self.controllers]

    def __call__(self, t: float, x: Any, y: Any, dqy: Any) -> tuple[Array, dict[str, Array]]:
        outs = self.step(t, x, y, dqy)
        u = np.array([o.u for o in outs])
        parts = {
            name: np.array([getattr(o, name) for o in outs])
            for name in ("u_fhat", "u_fb", "u_c", "u_p")
        }
        return u, parts


def check_compatible(master: Any, slave: Any, config: ControllerConfig) -> None:
    """Raise ``ValueError`` if master, slave and controller configuration do not fit together.

    Checks the state dimensions, the structures (``"chain"``/``"channels"``), the number of
    inputs, ``len(K)``, ``state_dim``, ``channel`` and the orders.
    """
    if master.dim != slave.dim:
        raise ValueError(f"master has {master.dim} states but slave has {slave.dim}")
    ms, ss = getattr(master, "structure", None), getattr(slave, "structure", None)
    if ms != ss:
        raise ValueError(f"master structure {ms!r} differs from slave structure {ss!r}")
    if ss == "chain":
        if config.channel is not None:
            raise ValueError("config.channel must be None for a chain-of-integrators slave")
        if config.n != slave.dim:
            raise ValueError(f"K has {config.n} gains but the slave has {slave.dim} states")
    elif config.channel is None:
        raise ValueError("a per-channel slave needs config.channel (see channel_bank)")
    if config.state_dim != slave.dim:
        raise ValueError(f"config.state_dim ({config.state_dim}) != slave.dim ({slave.dim})")
    qs = {float(np.atleast_1d(master.order)[0]), float(np.atleast_1d(slave.order)[0])}
    if len(qs) != 1 or abs(next(iter(qs)) - config.order) > 1e-12:
        raise ValueError(
            f"orders differ: master {master.order}, slave {slave.order}, config {config.order}"
        )


def channel_bank(master: Any, slave: Any, config: ControllerConfig) -> ChannelBank:
    """One controller per channel of a ``"channels"`` pair (Example 2), from one config.

    ``config.K`` must have length 1; ``channel`` and ``state_dim`` are filled in.
    """
    ctrls = []
    for i in range(slave.dim):
        cfg = config.replace(channel=i, state_dim=slave.dim)
        check_compatible(master, slave, cfg)
        ctrls.append(SynchronizingController(cfg))
    return ChannelBank(ctrls)


class IdealEstimator:
    r"""The law (6) with the slave's exact unknown ``f`` in place of ``f_hat``: a reference.

    Not a controller one can build (it reads the plant's model), but the floor the
    estimator is measured against: ``u = -f(t, x, x(t - tau)) - K^T e + D^q y_n + u_c + u_p``
    with ``f`` from ``plant.unknown`` evaluated on the measured states (and their delayed
    values, kept in a :class:`~fracsync.fde.delay.DelayBuffer` with the plant's delays and
    constant history ``plant.x0``). Every other part is the :class:`SynchronizingController`
    of ``config`` (``use_fhat`` is switched off). For Example 1 it shows that the 10 s MSEs
    sit at the transient of the linear error dynamics: the ideal estimator's MSE(e2) is
    *higher* than the learned ones (docs/method.md, "What Table 1's MSEs measure").

    Parameters
    ----------
    config
        The law's configuration (chain form: ``channel`` unset).
    plant
        A chain-form slave with one input providing ``unknown(t, x, x_delayed)``,
        ``delays`` and ``x0`` (e.g. :class:`fracsync.systems.DuffingSlave`).

    Notes
    -----
    Calls must come once per sample, in order, as :func:`fracsync.sim.simulate` makes them
    (the delayed states are the measured samples ``round(tau / dt)`` back, interpolated for
    off-grid delays).
    """

    def __init__(self, config: ControllerConfig, plant: Any) -> None:
        if config.channel is not None:
            raise ValueError("IdealEstimator supports chain-form plants only (channel unset)")
        for attr in ("unknown", "delays", "x0"):
            if not hasattr(plant, attr):
                raise ValueError(f"plant must provide {attr!r} for the ideal estimator")
        if int(getattr(plant, "n_inputs", 1)) != 1:
            raise ValueError("IdealEstimator needs a plant with one input (chain form)")
        self.config = self._inner_config(config)
        self.inner = SynchronizingController(self.config)
        self._plant = plant
        self._x0 = np.asarray(plant.x0, dtype=np.float64).reshape(-1)
        self._delays = list(plant.delays)
        self.reset()

    @staticmethod
    def _inner_config(config: ControllerConfig) -> ControllerConfig:
        return config.replace(use_fhat=False)

    def reset(self) -> None:
        """Back to the initial state (the law and the buffer of delayed states)."""
        self.inner.reset()
        self._buf = DelayBuffer(self._delays, self.config.dt, self._x0.copy())
        self._n = 0

    @property
    def timings(self) -> dict[str, float]:
        return self.inner.timings

    def _true_f(self, t: float, xa: Array) -> float:
        """The plant's ``f`` at the measured sample (advances the buffer of delayed states)."""
        # sample n's delayed states come from samples <= n - 1 (sample 0 is x0)
        xd = self._buf.lookup(self._n)
        if self._n:
            self._buf.push(xa)
        self._n += 1
        return float(np.asarray(self._plant.unknown(t, xa, xd), dtype=np.float64).reshape(-1)[0])

    def step(self, t: float, x: Any, y: Any, dqy: Any) -> ControlOutput:
        """The input ``u(t)`` with ``f`` cancelled exactly; ``u_fhat`` is ``-f``."""
        xa = np.asarray(x, dtype=np.float64).reshape(-1)
        f = self._true_f(t, xa)
        out = self.inner.step(t, xa, y, dqy, f_known=f)
        return out._replace(u_fhat=-f)

    def __call__(self, t: float, x: Any, y: Any, dqy: Any) -> tuple[float, dict[str, float]]:
        out = self.step(t, x, y, dqy)
        return out.u, {"u_fhat": out.u_fhat, "u_fb": out.u_fb, "u_c": out.u_c, "u_p": out.u_p}


class OracleResidual(IdealEstimator):
    r"""The law (6) with ``u_p = -clip(f + d - f_hat, Max_up)``: a reference for ``u_p``.

    Not a controller one can build: it reads the slave's exact unknown ``f`` and disturbance
    ``d`` (as :class:`IdealEstimator` does) and sets the predictive term to minus the true
    residual of eq. (7), ``r = f + d - f_hat``, clipped to the same bound ``|u_p| <= Max_up``
    as any predictive term. Every other part is the :class:`SynchronizingController` of
    ``config`` (with ``f_hat``; its own ``u_p`` switched off). It is the reference row of the
    predictive-term ablation (``benchmarks/predictive_population.py``; docs/method.md).

    Parameters
    ----------
    config
        The law's configuration (chain form: ``channel`` unset).
    plant
        A chain-form slave with one input providing ``unknown(t, x, x_delayed)``, ``delays``
        and ``x0`` and, optionally, ``disturbance(t)`` (e.g.
        :class:`fracsync.systems.DuffingSlave`).
    """

    def __init__(self, config: ControllerConfig, plant: Any) -> None:
        super().__init__(config, plant)
        self.max_up = config.max_up
        self._dist = getattr(plant, "disturbance", None)

    @staticmethod
    def _inner_config(config: ControllerConfig) -> ControllerConfig:
        return config.replace(use_up=False)

    def step(self, t: float, x: Any, y: Any, dqy: Any) -> ControlOutput:
        """The input ``u(t)`` with the oracle ``u_p``."""
        xa = np.asarray(x, dtype=np.float64).reshape(-1)
        f = self._true_f(t, xa)
        d = 0.0 if self._dist is None else float(np.asarray(self._dist(t)).reshape(-1)[0])
        out = self.inner.step(t, xa, y, dqy)  # u_fhat = -f_hat
        u_p = -min(self.max_up, max(-self.max_up, f + d + out.u_fhat))
        return out._replace(u=out.u + u_p, u_p=u_p)
