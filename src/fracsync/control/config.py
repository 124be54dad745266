r"""The configuration of the synchronizing controller of eq. (6), as a small tree.

.. math::  u = -\hat f - K^T e + D^q y_n + u_c + u_p                     \qquad (6)

:class:`ControllerConfig` holds the sample time and the structure (chain form or one channel)
and one part per term of eq. (6):

``feedback`` (:class:`FeedbackConfig`)
    ``K`` of ``-K^T e`` (eq. 8), the order ``q`` it is checked for (Matignon's condition) and
    the weight ``H`` of the Lyapunov equation (37) that gives ``P`` and so ``s = e^T P b``.
``estimator`` (:class:`EstimatorConfig`)
    ``f_hat = theta^T zeta(x)`` (eqs. 10-17) and its adaptive law
    ``D^q theta = gamma e^T P b zeta`` (eq. 40).
``compensator`` (:class:`CompensatorConfig`)
    ``u_c`` of eq. (44), ``-G sign(e^T P b)`` as printed or a smooth form.
``predictor`` (:class:`PredictorConfig`)
    The predictive term ``u_p`` of Section 4: the working NMPC
    (:class:`WorkingPredictorConfig`, the default) or eq. (51) as printed
    (:class:`PrintedPredictorConfig`).

Each fuzzy network (the estimator's, the printed ``psi``, the working ``psi``) is described by
one :class:`NetworkSpec`. The fields of 0.x's flat config were renamed into this tree;
:data:`MOVED` maps each old name to its new place, and an old name is refused with that place
named (in Python and in a TOML file alike).

Every check (those of :mod:`fracsync._validation`) names the field by its path in the tree
(``estimator.gamma must be a finite number >= 0, got -1``) and raises
:class:`ConfigFieldError` (a ``ValueError`` that carries the path), so that the TOML layer
names the file's key.

(Over 500 lines, about half of them docstrings, kept whole: the parts, their checks, the map of
old names and the tree's construction from mappings are one schema.)
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, TypeVar

import numpy as np
from numpy.typing import NDArray

from .._validation import (
    check_choice,
    check_finite,
    check_nonnegative,
    check_positive_finite,
    check_positive_int,
    check_scalar_order,
    finite_tuple,
)
from .compensators import boundary_layer
from .design import companion_matrix, compensator_gain, input_vector, lyapunov_P
from .predictor.printed import PsiInputs, _weight

__all__ = [
    "MOVED",
    "CompensatorConfig",
    "CompositeConfig",
    "ConfigFieldError",
    "ControllerConfig",
    "EstimatorConfig",
    "FeedbackConfig",
    "NetworkSpec",
    "PredictorConfig",
    "PrintedPredictorConfig",
    "TDEConfig",
    "WorkingPredictorConfig",
]


class ConfigFieldError(ValueError):
    """A bad value of a controller-config field; ``path`` is its dotted path in the tree.

    The message starts with the path (``"estimator.gamma must be >= 0 ..."``). An old flat
    name carries its new places in ``moved`` (``"gamma: moved to estimator.gamma"``).
    """

    def __init__(self, path: str, what: str = "", *, moved: tuple[str, ...] = ()) -> None:
        if moved:
            what = "moved to " + " and ".join(moved) + (f" {what}" if what else "")
        sep = ": " if moved else " "
        super().__init__(f"{path}{sep}{what}")
        self.path = path
        self.what = what
        self.moved = moved

    @classmethod
    def old_name(cls, name: str, note: str = "") -> ConfigFieldError:
        """The error for 0.x's flat field ``name`` (a key of :data:`MOVED`)."""
        return cls(name, note, moved=tuple(MOVED[name].split(" and ")))

    def under(self, prefix: str) -> ConfigFieldError:
        """The same error with ``prefix.`` before the path (and before the new places)."""
        if self.moved:
            note = self.what.split(" and ".join(self.moved), 1)[1].strip()
            places = tuple(f"{prefix}.{p}" for p in self.moved)
            return ConfigFieldError(f"{prefix}.{self.path}", note, moved=places)
        return ConfigFieldError(f"{prefix}.{self.path}", self.what)


T = TypeVar("T")


# -- checks (each returns the value normalised) ---------------------------------------------


def _at(name: str, check: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """``check(name, *args, **kwargs)`` (a check of :mod:`fracsync._validation`), its error
    raised as a :class:`ConfigFieldError` of ``name``."""
    try:
        return check(name, *args, **kwargs)
    except ValueError as exc:
        raise ConfigFieldError(name, str(exc).removeprefix(f"{name} ")) from None


def _floats(name: str, value: Any, length: int | None = None) -> tuple[float, ...]:
    return _at(name, finite_tuple, value, length)


def _pos(name: str, value: Any, *, allow_zero: bool = False) -> float:
    return _at(name, check_nonnegative if allow_zero else check_positive_finite, value)


def _unit(name: str, value: Any, *, closed: bool) -> float:
    """A number in ``(0, 1]`` (``closed``: an order, a forgetting factor) or ``[0, 1)``."""
    if closed:
        return _at(name, lambda n, v: check_scalar_order(v, n), value)
    v = _at(name, check_finite, value)
    if not 0.0 <= v < 1.0:
        raise ConfigFieldError(name, f"must be a number in [0, 1), got {value!r}")
    return v


def _weight_value(name: str, value: Any) -> float | tuple[tuple[float, ...], ...]:
    """A weight as a float or a tuple of rows (a 1-D sequence is a diagonal)."""
    if np.ndim(value) == 0:
        return _pos(name, value)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigFieldError(
            name, f"must be a positive number or a matrix, got {value!r}"
        ) from None
    if arr.ndim == 1:
        arr = np.diag(arr)
    if arr.ndim != 2 or not np.all(np.isfinite(arr)):
        raise ConfigFieldError(name, f"must be a positive number or a finite matrix, got {value!r}")
    return tuple(tuple(float(v) for v in row) for row in arr)


def _int(name: str, value: Any, lo: int) -> int:
    return _at(name, check_positive_int, value, minimum=lo)


def _interval(name: str, value: Any) -> tuple[float, float]:
    lo, up = _floats(name, value, 2)
    if not (0.0 < lo <= up):
        raise ConfigFieldError(
            name, f"must be an interval (lower, upper) with 0 < lower <= upper, got {value!r}"
        )
    return lo, up


def _is_rows(value: Any) -> bool:
    """Whether ``value`` is a sequence of sequences (one row per input)."""
    return (
        isinstance(value, (list, tuple, np.ndarray))
        and len(value) > 0
        and all(isinstance(r, (list, tuple, np.ndarray)) for r in value)
    )


def _shared_or_rows(name: str, value: Any, check: Any) -> Any:
    """``check(name, value)`` for one entry shared by every input, or per row of rows.

    Rows of centres must all have the same number of MFs (the rule grid is their product).
    """
    if not _is_rows(value):
        return check(name, value)
    out = tuple(check(f"{name}[{i}]", row) for i, row in enumerate(value))
    if len({len(r) for r in out}) != 1:
        raise ConfigFieldError(
            name, f"rows must have the same length (MFs per input), got {[len(r) for r in out]}"
        )
    return out


def _choice(name: str, value: Any, allowed: tuple[str, ...]) -> None:
    _at(name, check_choice, value, allowed)


def _flag(name: str, value: Any) -> None:
    if not isinstance(value, (bool, np.bool_)):
        raise ConfigFieldError(name, f"must be true or false, got {value!r}")


def _set(obj: Any, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


# -- the parts -------------------------------------------------------------------------------


@dataclass(frozen=True)
class NetworkSpec:
    """One recurrent interval type-2 (or type-1) fuzzy network's antecedents (eqs. 10-17).

    Parameters
    ----------
    kind
        ``"type2"`` (RNT2FNN, the paper's) or ``"type1"`` (RNT1FNN: the midpoints of the
        width intervals).
    fuzzifier
        ``"nonsingleton"`` (the paper's: Gaussian inputs of widths ``input_sigma``) or
        ``"singleton"``.
    centers
        The membership-function centres, the same for every input. For the estimator they are
        in the units of the slave state (default Example 1's ``[-10, 0, 10]``, the minus sign
        lost in print restored), or one row per input (``[[-20, 0, 20], [5, 25, 45]]``, the
        same number of MFs in each) for states of different ranges; for the predictor's
        ``psi`` in units of each input's scale (default ``[-1, 1]``: 2 MFs at ``+-`` the
        scale). ``None``: the default of the network's role, filled in by the part that owns
        it.
    sigma, input_sigma
        Width intervals ``(lower, upper)`` of the MFs and of the non-singleton inputs, in the
        same units as ``centers`` (defaults: ``[5, 10]`` and ``[0.01, 0.1]`` for the
        estimator, ``[0.5, 1]`` and ``[0.01, 0.1]`` for ``psi``; ``None``: that default). The
        estimator's may be given one interval per input too (rows), with or without rows of
        centres.
    recurrent_weight
        ``lambda`` of the recurrent memberships, in ``[0, 1)``; 0 is no recurrence.
    recurrence, fuzzification, normalization
        The printed-vs-sound forms of eqs. (11)-(17): ``"convex"`` / ``"paper"`` / ``"none"``,
        ``"exact"`` / ``"paper"``, ``"nie-tan"`` / ``"paper"`` (docs/fuzzy.md).
    """

    kind: Literal["type2", "type1"] = "type2"
    fuzzifier: Literal["nonsingleton", "singleton"] = "nonsingleton"
    centers: tuple[float, ...] | tuple[tuple[float, ...], ...] | None = None
    sigma: tuple[float, float] | tuple[tuple[float, float], ...] | None = None
    input_sigma: tuple[float, float] | tuple[tuple[float, float], ...] | None = None
    recurrent_weight: float = 0.0
    recurrence: Literal["convex", "paper", "none"] = "convex"
    fuzzification: Literal["exact", "paper"] = "exact"
    normalization: Literal["nie-tan", "paper"] = "nie-tan"

    def __post_init__(self) -> None:
        _choice("kind", self.kind, ("type2", "type1"))
        _choice("fuzzifier", self.fuzzifier, ("nonsingleton", "singleton"))
        _choice("recurrence", self.recurrence, ("convex", "paper", "none"))
        _choice("fuzzification", self.fuzzification, ("exact", "paper"))
        _choice("normalization", self.normalization, ("nie-tan", "paper"))
        if self.centers is not None:
            _set(self, "centers", _shared_or_rows("centers", self.centers, _floats))
        for name in ("sigma", "input_sigma"):
            if getattr(self, name) is not None:
                _set(self, name, _shared_or_rows(name, getattr(self, name), _interval))
        _set(
            self, "recurrent_weight", _unit("recurrent_weight", self.recurrent_weight, closed=False)
        )

    @property
    def singleton(self) -> bool:
        """Whether the inputs are crisp (``fuzzifier = "singleton"``)."""
        return self.fuzzifier == "singleton"

    def options(self) -> dict[str, Any]:
        """The keyword options of eqs. (11)-(17) for the network classes."""
        # A zero weight means no recurrence whatever the form (and keeps psi's fast rollouts).
        recurrence = "none" if self.recurrent_weight == 0.0 else self.recurrence
        return {
            "recurrence": recurrence,
            "fuzzification": self.fuzzification,
            "normalization": self.normalization,
        }

    def filled(self, defaults: NetworkSpec) -> NetworkSpec:
        """This spec with its unset (``None``) MFs taken from ``defaults``."""
        names = ("centers", "sigma", "input_sigma")
        unset = {k: getattr(defaults, k) for k in names if getattr(self, k) is None}
        return dataclasses.replace(self, **unset) if unset else self

    @property
    def per_input(self) -> bool:
        """Whether any of ``centers``, ``sigma``, ``input_sigma`` is given one row per input."""
        return any(_is_rows(v) for v in (self.centers, self.sigma, self.input_sigma))

    def mfs(self) -> tuple[tuple[float, ...], tuple[float, float], tuple[float, float]]:
        """``(centers, sigma, input_sigma)`` shared by every input, filled in.

        Raises ``ValueError`` for a spec outside a part (unset MFs) and
        :class:`ConfigFieldError` for one given per input (see :meth:`mf_arrays`).
        """
        if self.centers is None or self.sigma is None or self.input_sigma is None:
            raise ValueError("NetworkSpec: centers, sigma and input_sigma are not filled in")
        for name in ("centers", "sigma", "input_sigma"):
            if _is_rows(getattr(self, name)):
                raise ConfigFieldError(
                    f"network.{name}",
                    "is given one row per input, which only the estimator's network takes "
                    "(this network's MFs are scaled per input): give one list",
                )
        return self.centers, self.sigma, self.input_sigma  # type: ignore[return-value]

    def mf_arrays(self, n_inputs: int) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
        """``(centers, sigma_lower, sigma_upper, input_lower, input_upper)`` for ``n_inputs``.

        Shapes ``(n, N)`` for the first three, ``(n,)`` for the input widths; a shared entry
        is repeated for every input, one given per input must have ``n_inputs`` rows.
        """
        if self.centers is None or self.sigma is None or self.input_sigma is None:
            raise ValueError("NetworkSpec: centers, sigma and input_sigma are not filled in")

        def rows(name: str, value: Any) -> NDArray:
            arr = np.asarray(value, dtype=np.float64)
            if arr.ndim == 1:
                return np.tile(arr, (n_inputs, 1))
            if arr.shape[0] != n_inputs:
                raise ConfigFieldError(
                    f"network.{name}",
                    f"has {arr.shape[0]} rows; expected one per input ({n_inputs}) or one list "
                    "for every input",
                )
            return arr

        c = rows("centers", self.centers)
        sig = rows("sigma", self.sigma)
        inp = rows("input_sigma", self.input_sigma)
        n_mf = c.shape[1]
        lo = np.repeat(sig[:, :1], n_mf, axis=1)
        up = np.repeat(sig[:, 1:], n_mf, axis=1)
        return c, lo, up, inp[:, 0].copy(), inp[:, 1].copy()


#: The default MFs of each role (a spec's unset entries are taken from these).
F_NETWORK = NetworkSpec(centers=(-10.0, 0.0, 10.0), sigma=(5.0, 10.0), input_sigma=(0.01, 0.1))
PSI_NETWORK = NetworkSpec(centers=(-1.0, 1.0), sigma=(0.5, 1.0), input_sigma=(0.01, 0.1))


def _network_part(value: Any, defaults: NetworkSpec, *, rows: bool = False) -> NetworkSpec:
    """``value`` as a filled-in spec; MFs per input (rows) only where ``rows`` allows them."""
    spec = _part("network", NetworkSpec, value).filled(defaults)
    if spec.per_input and not rows:
        name = next(n for n in ("centers", "sigma", "input_sigma") if _is_rows(getattr(spec, n)))
        raise ConfigFieldError(
            f"network.{name}",
            "is given one row per input, which only the estimator's network takes (this "
            "network's MFs are scaled per input): give one list",
        )
    return spec


@dataclass(frozen=True)
class FeedbackConfig:
    """The linear part ``-K^T e`` of eq. (6) and the Lyapunov design behind ``s = e^T P b``.

    Parameters
    ----------
    K
        The gains (eq. 8): the error dynamics ``D^q e = A e`` with ``A`` the companion matrix
        of ``K`` must be stable for the order ``order`` (Matignon's condition,
        ``|arg eig(A)| > q pi / 2``; checked when the controller is built). Length 1 for a
        per-channel controller.
    order
        The commensurate order ``q`` of master, slave and error, in ``(0, 1]``.
    H
        The weight of the Lyapunov equation ``A^T P + P A = -H`` (eq. 37): a positive number
        (``H I``) or a symmetric positive-definite matrix (nested sequences).
    """

    K: tuple[float, ...] = (900.0, 30.0)
    order: float = 0.98
    H: float | tuple[tuple[float, ...], ...] = 1.0

    def __post_init__(self) -> None:
        _set(self, "K", _floats("K", self.K))
        _set(self, "order", _unit("order", self.order, closed=True))
        _set(self, "H", _weight_value("H", self.H))


@dataclass(frozen=True)
class TDEConfig:
    r"""The time-delay estimate (TDE) of the unknown part from what the plant did.

    For the controlled state ``x_c`` (the last state of a chain, or the channel's),
    ``D^q x_c = f + d + b u``. The held input ``v_{k-1}`` that takes the order-``q`` integral
    from the measured ``x_c(t_{k-1})`` to ``x_c(t_k)`` (the inverse of the ABM step,
    :meth:`fracsync.fde.integrator.HeldInputIntegrator.step_to`) minus ``b0 u_{k-1}`` (the
    input the plant was given) estimates ``f + d`` one sample late (docs/method.md, "Learning
    from what the plant did").

    Parameters
    ----------
    input_gain
        The nominal input gain ``b0`` (> 0). With ``b0 != 1`` the law (6) is divided by it
        (time-delay control's ``1 / b0``; the TDE kinds only); the loop then needs
        ``|1 - b / b0| < 1`` for the plant's true gain ``b``. 1: the unit gain of eq. (6).
    time_constant
        ``T_f`` >= 0 of a first-order low-pass filter on the estimate (seconds; 0: none):
        ``F_k = F_{k-1} + a (TDE_k - F_{k-1})``, ``a = dt / (T_f + dt)``. Against measurement
        noise, which the inversion amplifies by about ``Gamma(1 + q) / dt^q``.
    extrapolate
        Kind ``"tde"``: ``f_hat`` is the estimate extrapolated one sample ahead,
        ``2 F_k - F_{k-1}``, to the interval it acts on (the composite law's prediction error
        uses the interval's own estimate either way).
    """

    input_gain: float = 1.0
    time_constant: float = 0.0
    extrapolate: bool = False

    def __post_init__(self) -> None:
        _set(self, "input_gain", _pos("input_gain", self.input_gain))
        _set(self, "time_constant", _pos("time_constant", self.time_constant, allow_zero=True))
        _flag("extrapolate", self.extrapolate)


@dataclass(frozen=True)
class CompositeConfig:
    r"""The prediction-error term of the composite law (``estimator.kind = "composite"``).

    .. math::  D^q \theta = \gamma s \zeta_k + g_k \varepsilon_k \zeta_{k-1},
               \qquad \varepsilon_k = \mathrm{TDE}_k - \theta_k^T \zeta_{k-1}

    with ``g_k = gamma_p`` (``normalized = false``) or ``gamma_p / (1 + B_1 gamma_p
    |zeta_{k-1}|^2)`` (``normalized = true``; ``B_1 = dt^q / Gamma(1 + q)``, the weight of the
    newest held input), which shrinks the one-sample prediction error by the factor
    ``1 / (1 + B_1 gamma_p |zeta|^2)``: never past zero, for any ``gamma_p``.

    Parameters
    ----------
    gamma_p
        The prediction-error gain, ``>= 0``; 0 is the law (40).
    normalized
        Whether the gain is normalised as above.
    """

    gamma_p: float = 3000.0
    normalized: bool = True

    def __post_init__(self) -> None:
        _set(self, "gamma_p", _pos("gamma_p", self.gamma_p, allow_zero=True))
        _flag("normalized", self.normalized)


@dataclass(frozen=True)
class EstimatorConfig:
    r"""The estimate ``f_hat = theta^T zeta(x)`` of the slave's unknown dynamics (eqs. 10-17, 40).

    Parameters
    ----------
    enabled
        ``False``: ``f_hat = 0`` (an ablation).
    kind
        ``"network"`` (the network and law (40), learning from ``s`` alone), ``"composite"``
        (the network, learning from ``s`` and from the prediction error against the
        time-delay estimate: :class:`CompositeConfig`) or ``"tde"`` (the time-delay estimate
        itself as ``f_hat``, no network: a reference; :class:`TDEConfig`).
    network
        The network fed the slave state (:class:`NetworkSpec`; centres and widths in the
        state's units).
    gamma
        The adaptation rate of ``D^q theta = gamma e^T P b zeta`` (eq. 40), ``>= 0``; 0 freezes
        ``theta`` at ``theta(0) = 0``.
    adaptive_order
        The order of the law (40); ``None``: the feedback's ``order``; 1: an integer-order law.
    theta_radius
        Projection of ``theta`` onto the ball ``|theta| <= theta_radius`` (not in the paper;
        ``None``: none).
    memory
        The memory of the law's integrator and of the TDE's: ``"exact"`` (O(N)) or
        ``"fast"`` (sum of exponentials).
    tde, composite
        The settings of the time-delay estimate (kinds ``"composite"`` and ``"tde"``) and of
        the composite law's prediction-error term.
    """

    enabled: bool = True
    kind: Literal["network", "composite", "tde"] = "network"
    network: NetworkSpec = field(default_factory=NetworkSpec)
    gamma: float = 1000.0
    adaptive_order: float | None = None
    theta_radius: float | None = None
    memory: str = "exact"
    tde: TDEConfig = field(default_factory=TDEConfig)
    composite: CompositeConfig = field(default_factory=CompositeConfig)

    def __post_init__(self) -> None:
        _flag("enabled", self.enabled)
        _choice("kind", self.kind, ("network", "composite", "tde"))
        _set(self, "tde", _part("tde", TDEConfig, self.tde))
        _set(self, "composite", _part("composite", CompositeConfig, self.composite))
        _set(self, "network", _network_part(self.network, F_NETWORK, rows=True))
        _set(self, "gamma", _pos("gamma", self.gamma, allow_zero=True))
        if self.adaptive_order is not None:
            _set(self, "adaptive_order", _unit("adaptive_order", self.adaptive_order, closed=True))
        if self.theta_radius is not None:
            _set(self, "theta_radius", _pos("theta_radius", self.theta_radius))
        if not isinstance(self.memory, str):
            raise ConfigFieldError("memory", f"must be 'exact' or 'fast', got {self.memory!r}")


#: Per ``estimator.kind``, the keys of :class:`EstimatorConfig` (dotted below it; a trailing
#: ``.`` a whole table) that kind never reads: a change of them leaves the loop as it was.
ESTIMATOR_UNREAD: Mapping[str, tuple[str, ...]] = {
    "tde": ("gamma", "network.", "adaptive_order", "theta_radius", "composite."),
    "network": ("tde.", "composite."),
    "composite": (),
}


@dataclass(frozen=True)
class CompensatorConfig:
    r"""The robust compensator ``u_c`` of eq. (44), acting on ``s = e^T P b``.

    Parameters
    ----------
    enabled
        ``False``: ``u_c = 0``.
    kind
        ``"tanh"`` (the default: ``-G tanh(s / w)``, the recommended smooth form),
        ``"sign"`` (eq. 44 as printed, ``-G sign(s)``, which alternates every sample) or
        ``"saturation"`` (``-G sat(s / w)``).
    max_eps
        ``Max_|eps|``, the bound on the approximation error of ``f_hat`` (eq. 44), ``>= 0``.
    gain
        ``G``; ``None``: ``Max_up + Max_|eps|`` as eq. (44) (``predictor.max_up + max_eps``).
    width
        The boundary layer ``w`` of the smooth forms, in units of ``s``; ``None``: by the rule
        of :attr:`ControllerConfig.compensator_width`.
    """

    enabled: bool = True
    kind: Literal["sign", "tanh", "saturation"] = "tanh"
    max_eps: float = 1.0
    gain: float | None = None
    width: float | None = None

    def __post_init__(self) -> None:
        _flag("enabled", self.enabled)
        _choice("kind", self.kind, ("sign", "tanh", "saturation"))
        _set(self, "max_eps", _pos("max_eps", self.max_eps, allow_zero=True))
        if self.gain is not None:
            _set(self, "gain", _pos("gain", self.gain))
        if self.width is not None:
            _set(self, "width", _pos("width", self.width))


@dataclass(frozen=True)
class WorkingPredictorConfig:
    """The working predictive term (:class:`~fracsync.control.WorkingPredictiveController`).

    ``psi`` is a first-order fuzzy model of the increments of ``e_n`` (the error component
    ``u`` acts on), learnt by RLS from the whole input; the NMPC weights follow Bryson's rule on
    the nominal error dynamics (eq. 7); a skill gate lets ``u_p`` act only while ``psi``
    predicts ``e_n`` better than persistence (docs/method.md, "The working predictive term").

    Parameters
    ----------
    lags_e, lags_u
        Lags of ``Delta e_n`` and of ``Delta u`` in the consequents.
    Np
        The prediction horizon; ``None``: ``T / dt`` with ``T = time_constant``.
    time_constant
        ``T`` in seconds; ``None``: ``1 / min |Re eig(A)|`` of the nominal error dynamics.
    input_gain
        The plant's input gain in the nominal model of the weights (1, as eq. 7).
    Nc
        The control horizon (moves), ``<= Np``.
    effort
        The factor on Bryson's effort weights.
    skill_window
        Samples of the skill gate's exponential window.
    p0, forgetting
        The RLS ``P(0) = p0 I`` and its forgetting factor in ``(0, 1]``.
    network
        The antecedents (:class:`NetworkSpec`): one input ``e_n`` over its scale, centres and
        widths in units of that scale; no recurrence (the model is stateless, so its
        rollouts need no rewinding).
    """

    lags_e: int = 2
    lags_u: int = 1
    Np: int | None = None
    time_constant: float | None = None
    input_gain: float = 1.0
    Nc: int = 1
    effort: float = 2.0
    skill_window: int = 100
    p0: float = 100.0
    forgetting: float = 1.0
    network: NetworkSpec = field(default_factory=NetworkSpec)

    def __post_init__(self) -> None:
        for name in ("lags_e", "lags_u", "Nc", "skill_window"):
            _int(name, getattr(self, name), 1)
        if self.Np is not None:
            _int("Np", self.Np, 1)
            if self.Nc > self.Np:
                raise ConfigFieldError("Nc", f"({self.Nc}) must be <= Np ({self.Np})")
        if self.time_constant is not None:
            _set(self, "time_constant", _pos("time_constant", self.time_constant))
        _set(self, "effort", _pos("effort", self.effort))
        _set(self, "input_gain", _pos("input_gain", self.input_gain))
        _set(self, "p0", _pos("p0", self.p0))
        _set(self, "forgetting", _unit("forgetting", self.forgetting, closed=True))
        net = _network_part(self.network, PSI_NETWORK)
        if net.recurrent_weight != 0.0:
            raise ConfigFieldError(
                "network.recurrent_weight",
                f"must be 0: the working psi has no recurrence, got {net.recurrent_weight!r}",
            )
        _set(self, "network", net)


@dataclass(frozen=True)
class PrintedPredictorConfig:
    """The predictive term of eq. (51) as printed (:class:`~fracsync.control.PredictiveController`).

    The preset of the paper's tables (``predictor.kind = "printed"``); its settings are checked
    whichever predictor is used.

    Parameters
    ----------
    Np, Nc
        Prediction and control horizons (``Nc``: ``None`` is ``Np``).
    Q, R
        Weights of the NMPC cost (``R`` is the paper's ``delta``): positive numbers or matrices.
    du_min
        The smallest move the NMPC makes.
    step_response_every, step_tol
        How often the step response of ``psi`` is recomputed, and its round-off floor.
    e_lags
        The lags of ``e`` among the inputs of ``psi`` (Example 1: ``e(t-1), e(t-2)``).
    input_uc, input_up
        Whether ``u_c(t-1)`` and ``u_p(t-1)`` are inputs of ``psi``.
    e_scale
        The scale of the error inputs (the MFs sit at ``e_scale`` times ``network.centers``);
        the scale of ``u_c`` is its gain, that of ``u_p`` is ``max_up``.
    network
        The antecedents of ``psi`` (:class:`NetworkSpec`, centres and widths in units of each
        input's scale).
    p0, forgetting
        The RLS of ``psi``: ``P(0) = p0 I`` and the forgetting factor in ``(0, 1]``.
    """

    Np: int = 10
    Nc: int | None = None
    Q: float | tuple[tuple[float, ...], ...] = 1.0
    R: float | tuple[tuple[float, ...], ...] = 1e-3
    du_min: float = 1e-3
    step_response_every: int = 1
    step_tol: float = 1e-12
    e_lags: tuple[int, ...] = (1, 2)
    input_uc: bool = True
    input_up: bool = True
    e_scale: float = 1.0
    network: NetworkSpec = field(default_factory=NetworkSpec)
    p0: float = 100.0
    forgetting: float = 1.0

    def __post_init__(self) -> None:
        _int("Np", self.Np, 1)
        if self.Nc is not None:
            _int("Nc", self.Nc, 1)
            if not self.Nc <= self.Np:
                raise ConfigFieldError(
                    "Nc", f"must satisfy 1 <= Nc <= Np = {self.Np}, got {self.Nc}"
                )
        for name in ("Q", "R"):
            _set(self, name, _weight_value(name, getattr(self, name)))
        for name, size in (("Q", self.Np), ("R", self.Np if self.Nc is None else self.Nc)):
            try:
                _weight(name, getattr(self, name), size)
            except ValueError as exc:
                raise ConfigFieldError(name, str(exc).removeprefix(f"{name} ")) from None
        _set(self, "du_min", _pos("du_min", self.du_min))
        _int("step_response_every", self.step_response_every, 1)
        tol = self.step_tol
        if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not 0.0 <= tol < 1.0:
            raise ConfigFieldError("step_tol", f"must be a number in [0, 1), got {tol!r}")
        _flag("input_uc", self.input_uc)
        _flag("input_up", self.input_up)
        try:
            inputs = PsiInputs(self.e_lags, self.input_uc, self.input_up)
        except ValueError as exc:
            raise ConfigFieldError("e_lags", str(exc)) from None
        _set(self, "e_lags", inputs.e_lags)
        _set(self, "e_scale", _pos("e_scale", self.e_scale))
        _set(self, "network", _network_part(self.network, PSI_NETWORK))
        _set(self, "p0", _pos("p0", self.p0))
        _set(self, "forgetting", _unit("forgetting", self.forgetting, closed=True))

    @property
    def inputs(self) -> PsiInputs:
        """The inputs of ``psi``."""
        return PsiInputs(self.e_lags, self.input_uc, self.input_up)


@dataclass(frozen=True)
class PredictorConfig:
    """The predictive term ``u_p`` of Section 4.

    Parameters
    ----------
    enabled
        ``False``: ``u_p = 0``.
    kind
        ``"working"`` (the default, :class:`WorkingPredictorConfig`) or ``"printed"``
        (eq. 51 as printed, :class:`PrintedPredictorConfig`).
    max_up
        ``Max_up``: ``|u_p| <= max_up``; also in the compensator's default gain (eq. 44).
    working, printed
        The settings of each predictor.
    """

    enabled: bool = True
    kind: Literal["working", "printed"] = "working"
    max_up: float = 10.0
    working: WorkingPredictorConfig = field(default_factory=WorkingPredictorConfig)
    printed: PrintedPredictorConfig = field(default_factory=PrintedPredictorConfig)

    def __post_init__(self) -> None:
        _flag("enabled", self.enabled)
        _choice("kind", self.kind, ("working", "printed"))
        _set(self, "max_up", _pos("max_up", self.max_up))
        _set(self, "working", _part("working", WorkingPredictorConfig, self.working))
        _set(self, "printed", _part("printed", PrintedPredictorConfig, self.printed))


# -- the whole -------------------------------------------------------------------------------

_NETS = ("estimator.network", "predictor.printed.network", "predictor.working.network")

#: The fields of 0.x's flat ``ControllerConfig`` and where each is now (dotted paths; a field
#: that configured every network names the three).
MOVED: Mapping[str, str] = {
    "K": "feedback.K",
    "order": "feedback.order",
    "H": "feedback.H",
    "use_fhat": "estimator.enabled",
    "network": " and ".join(f"{p}.kind" for p in _NETS),
    "fuzzifier": " and ".join(f"{p}.fuzzifier" for p in _NETS),
    "f_centers": "estimator.network.centers",
    "f_sigma": "estimator.network.sigma",
    "f_input_sigma": "estimator.network.input_sigma",
    "f_recurrent_weight": "estimator.network.recurrent_weight",
    "recurrence": " and ".join(f"{p}.recurrence" for p in _NETS[:2]),
    "fuzzification": " and ".join(f"{p}.fuzzification" for p in _NETS),
    "normalization": " and ".join(f"{p}.normalization" for p in _NETS),
    "gamma": "estimator.gamma",
    "adaptive_order": "estimator.adaptive_order",
    "theta_radius": "estimator.theta_radius",
    "memory": "estimator.memory",
    "use_uc": "compensator.enabled",
    "compensator": "compensator.kind",
    "max_eps": "compensator.max_eps",
    "uc_gain": "compensator.gain",
    "uc_width": "compensator.width",
    "use_up": "predictor.enabled",
    "predictor": "predictor.kind",
    "max_up": "predictor.max_up",
    **{k: f"predictor.printed.{k}" for k in ("Np", "Nc", "Q", "R", "du_min")},
    **{k: f"predictor.printed.{k}" for k in ("step_response_every", "step_tol", "p0")},
    "forgetting": "predictor.printed.forgetting",
    "psi_e_lags": "predictor.printed.e_lags",
    "psi_use_uc": "predictor.printed.input_uc",
    "psi_use_up": "predictor.printed.input_up",
    "psi_e_scale": "predictor.printed.e_scale",
    "psi_sigma": "predictor.printed.network.sigma and predictor.working.network.sigma",
    "psi_input_sigma": (
        "predictor.printed.network.input_sigma and predictor.working.network.input_sigma"
    ),
    "psi_recurrent_weight": "predictor.printed.network.recurrent_weight",
    "wp_lags_e": "predictor.working.lags_e",
    "wp_lags_u": "predictor.working.lags_u",
    "wp_horizon": "predictor.working.Np",
    "wp_time_constant": "predictor.working.time_constant",
    "wp_input_gain": "predictor.working.input_gain",
    "wp_control_horizon": "predictor.working.Nc",
    "wp_effort": "predictor.working.effort",
    "wp_skill_window": "predictor.working.skill_window",
    "wp_p0": "predictor.working.p0",
    "wp_forgetting": "predictor.working.forgetting",
}


def moved_to(name: str, prefix: str = "") -> str:
    """``"moved to <prefix><new place>"`` for an old flat field ``name``."""
    return "moved to " + " and ".join(prefix + p for p in MOVED[name].split(" and "))


P = TypeVar("P")


def _part(name: str, cls: type[P], value: Any) -> P:
    """``value`` as a ``cls`` (a mapping built by :func:`_from_mapping`); errors under ``name``."""
    if isinstance(value, cls):
        return value
    if isinstance(value, Mapping):
        try:
            return _from_mapping(cls, value)
        except ConfigFieldError as exc:
            raise exc.under(name) from None
    raise ConfigFieldError(
        name, f"must be a {cls.__name__} or a table of its fields, got {value!r}"
    )


def _from_mapping(cls: type[P], mapping: Mapping[str, Any]) -> P:
    """Build ``cls`` from a mapping: sub-tables become their parts; unknown keys are refused."""
    kwargs: dict[str, Any] = {}
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    for key, value in mapping.items():
        if key not in fields:
            raise ConfigFieldError(
                str(key), f"is not a field of {cls.__name__}; expected one of: {', '.join(fields)}"
            )
        kwargs[key] = value  # a part given as a mapping is built by its owner's checks
    return cls(**kwargs)


def _refuse_moved(cls: type[P]) -> type[P]:
    """Refuse 0.x's flat field names in the constructor, naming the new place."""
    init = cls.__init__

    @functools.wraps(init)
    def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
        moved = [k for k in kwargs if k in MOVED and k not in _TOP]
        if moved:
            raise ConfigFieldError.old_name(moved[0])
        init(self, *args, **kwargs)

    setattr(cls, "__init__", __init__)  # noqa: B010 - a wrapped dataclass __init__
    return cls


@_refuse_moved
@dataclass(frozen=True)
class ControllerConfig:
    r"""Everything that defines a :class:`~fracsync.control.SynchronizingController` (eq. 6).

    The declared defaults follow Example 1's printed values; the values chosen where the paper
    is silent (``H``, ``gamma``, the recurrent weight, ...) are those of
    ``fracsync/experiments/data/example1.toml``, not these defaults.

    Parameters
    ----------
    dt
        The sample time (the loop's step).
    channel
        ``None`` for the chain form (``e = x - y``, ``len(K)`` states), or the index ``i`` of
        the state controlled by this instance (``e = x_i - y_i``, ``len(K) = 1``).
    state_dim
        The slave's number of states (the estimator's inputs); default ``len(K)`` for the
        chain form, required for a channel.
    feedback
        ``K``, ``order``, ``H`` (:class:`FeedbackConfig`, eqs. 8 and 37).
    estimator
        ``f_hat`` and its adaptive law (:class:`EstimatorConfig`, eqs. 10-17 and 40).
    compensator
        ``u_c`` (:class:`CompensatorConfig`, eq. 44).
    predictor
        ``u_p`` (:class:`PredictorConfig`, Section 4).

    Notes
    -----
    The parts are frozen dataclasses; :meth:`replace` changes fields at any depth, e.g.
    ``cfg.replace(estimator={"gamma": 1e5}, predictor={"enabled": False})``.
    :meth:`from_dict` builds the tree from nested mappings (a TOML ``[controller]`` table).

    Examples
    --------
    >>> from fracsync.control import ControllerConfig
    >>> cfg = ControllerConfig(dt=1e-3).replace(estimator={"gamma": 1e6})
    >>> cfg.estimator.gamma, cfg.feedback.K, cfg.compensator_gain
    (1000000.0, (900.0, 30.0), 11.0)
    >>> ControllerConfig.from_dict({"gamma": 1.0})
    Traceback (most recent call last):
    ...
    fracsync.control.config.ConfigFieldError: gamma: moved to estimator.gamma
    """

    dt: float = 1e-3
    channel: int | None = None
    state_dim: int | None = None
    feedback: FeedbackConfig = field(default_factory=FeedbackConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    compensator: CompensatorConfig = field(default_factory=CompensatorConfig)
    predictor: PredictorConfig = field(default_factory=PredictorConfig)

    def __post_init__(self) -> None:
        for name in _PARTS:
            value = getattr(self, name)
            if name in MOVED and isinstance(value, str):  # 0.x's compensator/predictor = "..."
                raise ConfigFieldError.old_name(name, f"(got {value!r})")
            _set(self, name, _part(name, _PARTS[name], value))
        _set(self, "dt", _pos("dt", self.dt))
        K = self.feedback.K
        if self.channel is not None:
            if isinstance(self.channel, bool) or not isinstance(self.channel, (int, np.integer)):
                raise ConfigFieldError(
                    "channel", f"must be None or a state index, got {self.channel!r}"
                )
            if self.channel < 0:
                raise ConfigFieldError("channel", f"must be >= 0, got {self.channel!r}")
            if len(K) != 1:
                raise ConfigFieldError(
                    "feedback.K", f"must have length 1 for a per-channel controller, got {K}"
                )
            if self.state_dim is None:
                raise ConfigFieldError("state_dim", "is required for a per-channel controller")
        sd = len(K) if self.state_dim is None else self.state_dim
        if isinstance(sd, bool) or not isinstance(sd, (int, np.integer)) or sd < 1:
            raise ConfigFieldError(
                "state_dim", f"must be a positive integer, got {self.state_dim!r}"
            )
        if self.channel is None and sd != len(K):
            raise ConfigFieldError(
                "state_dim",
                f"({sd}) must equal len(feedback.K) ({len(K)}) in the chain form (eq. 8)",
            )
        if self.channel is not None and self.channel >= sd:
            raise ConfigFieldError("channel", f"must be < state_dim = {sd}, got {self.channel}")
        _set(self, "state_dim", int(sd))

    @classmethod
    def from_dict(cls, mapping: Mapping[str, Any]) -> ControllerConfig:
        """Build from nested mappings (e.g. a TOML ``[controller]`` table without ``kind``).

        Unknown keys and 0.x's flat names raise :class:`ConfigFieldError` naming the path
        (the old names with their new place).
        """
        for key in mapping:
            if key in MOVED and not (key in _PARTS and isinstance(mapping[key], Mapping)):
                raise ConfigFieldError.old_name(key)
        return _from_mapping(cls, mapping)

    @property
    def n(self) -> int:
        """Length of the error vector ``e`` (``len(K)``)."""
        return len(self.feedback.K)

    @property
    def compensator_gain(self) -> float:
        """``G = Max_up + Max_eps`` (eq. 44) unless ``compensator.gain`` is given."""
        c = self.compensator
        return c.gain if c.gain is not None else compensator_gain(self.predictor.max_up, c.max_eps)

    @property
    def compensator_width(self) -> float:
        r"""The smooth compensator's boundary layer ``w``: ``compensator.width``, or by rule.

        One sample of ``u_c = +-G`` (``G`` = :attr:`compensator_gain`) moves the last error
        state by ``G dt^q / Gamma(1 + q)`` and ``s = e^T P b`` by ``(P b)_n`` times that, so
        ``u_c = -G tanh(s / w)`` has a one-sample loop gain on ``s`` of that over ``w`` and
        alternates from sample to sample above 1. The rule gives it a gain of 1/2:

        .. math:: w = 2 (P b)_n G \, dt^q / \Gamma(1 + q),

        with ``P`` the Lyapunov matrix of ``K`` and ``H`` (eq. 37). Example 1's gains give
        ``w = 8.962e-4``.
        """
        if self.compensator.width is not None:
            return float(self.compensator.width)
        fb = self.feedback
        pb_n = (lyapunov_P(companion_matrix(fb.K), fb.H) @ input_vector(self.n))[-1]
        return boundary_layer(pb_n, self.compensator_gain, fb.order, self.dt)

    def replace(self, **changes: Any) -> ControllerConfig:
        """A copy with some fields changed, at any depth.

        A part (``feedback``, ``estimator``, ``compensator``, ``predictor``) takes a new part
        or a mapping of changes to the current one (nested: ``predictor={"working": {"Np":
        5}}``). Unknown names and 0.x's flat names raise :class:`ConfigFieldError`.
        """
        out: dict[str, Any] = {}
        for key, value in changes.items():
            if key in MOVED and not (key in _PARTS and not isinstance(value, str)):
                raise ConfigFieldError.old_name(key)
            if key not in _TOP:
                raise ConfigFieldError(
                    key, f"is not a field of ControllerConfig; expected one of: {', '.join(_TOP)}"
                )
            if key in _PARTS and isinstance(value, Mapping):
                try:
                    value = _changed(getattr(self, key), value)
                except ConfigFieldError as exc:
                    raise exc.under(key) from None
            out[key] = value
        return dataclasses.replace(self, **out)

    def to_dict(self) -> dict[str, Any]:
        """The tree as nested dicts of TOML values (tuples as lists)."""
        return _plain(self)


def _changed(part: Any, changes: Mapping[str, Any]) -> Any:
    """``part`` with ``changes`` (nested mappings change nested parts)."""
    names = [f.name for f in dataclasses.fields(part)]
    out: dict[str, Any] = {}
    for key, value in changes.items():
        if key not in names:
            raise ConfigFieldError(
                str(key),
                f"is not a field of {type(part).__name__}; expected one of: {', '.join(names)}",
            )
        current = getattr(part, key)
        if dataclasses.is_dataclass(current) and isinstance(value, Mapping):
            try:
                value = _changed(current, value)
            except ConfigFieldError as exc:
                raise exc.under(key) from None
        out[key] = value
    return dataclasses.replace(part, **out)


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value


_PARTS: dict[str, type] = {
    "feedback": FeedbackConfig,
    "estimator": EstimatorConfig,
    "compensator": CompensatorConfig,
    "predictor": PredictorConfig,
}
_TOP = tuple(f.name for f in dataclasses.fields(ControllerConfig))


def declared_defaults() -> dict[str, Any]:
    """The declared defaults of the tree as nested dicts (``state_dim`` as declared: ``None``)."""
    out = ControllerConfig().to_dict()
    out["state_dim"] = None
    return out
