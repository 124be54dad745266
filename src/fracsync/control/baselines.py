r"""Baseline controllers the paper compares against, reconstructed, and a PID for Example 3.

Every baseline follows the sampled-controller protocol of :func:`fracsync.sim.simulate`:

``reset()``
    Back to the initial state (adaptive parameters, integrators, delay buffers).
``u, parts = ctrl(t, x, y, dqy)``
    ``t`` the sample time, ``x`` the measured plant (slave) state, ``y`` the master state or
    the reference vector, ``dqy`` the master's Caputo derivative ``D^q y`` (componentwise,
    as :meth:`fracsync.FractionalStepper.derivative` returns it). ``u`` is the input to hold
    over the next sample, ``parts`` a mapping of named signals to log. Calls must come once per
    sample, in order, ``dt`` apart (the controllers keep integrals and delay lines).

The baselines:

:class:`LinLeeFuzzySMC`
    Adaptive fuzzy sliding-mode synchronization of fractional-order time-delay systems after
    Lin & Lee (2011), for Example 1 (Duffing-Holmes, eqs. 46-47).
:class:`WangHPS`
    Hybrid projective synchronization after Wang et al. (2014), for Example 2 (eqs. 52-53).
    It **assumes the slave's dynamics are known** (it cancels them), unlike the paper's method.
:class:`PID`
    Parallel PID with a filtered derivative and back-calculation anti-windup against the
    drive's voltage limit, for the electro-hydrostatic actuator of Example 3.

What could and could not be recovered of the two published methods, and how every default
below was tuned, is written down in ``docs/baselines.md``. They run in
:func:`fracsync.sim.simulate` like the paper's controller (the PID on the sampled EHA plant of
Example 3 too); the numerics are the library's own: the sliding surface's fractional integral
is :class:`fracsync.fde.integrator.HeldInputIntegrator`, the fuzzy rule base an
:class:`fracsync.fuzzy.RNT1FNN`.

(Over 500 lines only while the superseded EHA loop at its end, ``run_eha_tracking``, is still
here for old code; the three baselines, one protocol and one page of documentation, are read
together.)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import (
    check_choice,
    check_nonnegative,
    check_positive_finite,
    check_scalar_order,
    finite_tuple,
)
from ..fde.integrator import HeldInputIntegrator
from ..fuzzy import RNT1FNN
from .design import check_matignon, companion_matrix

__all__ = [
    "PID",
    "HPSParameters",
    "LinLeeFuzzySMC",
    "LinLeeParameters",
    "PIDParameters",
    "WangHPS",
]

Array = NDArray[np.float64]


# -- a fractional integral on the sample grid ----------------------------------------------------
class FractionalIntegral:
    r"""Riemann-Liouville integral ``I^alpha v(t_n)`` of a sampled signal, with exact memory.

    The product rectangle rule with the signal held at its right-end value over each
    interval, ``I^alpha v(t_n) = sum_{j=1}^{n} B[n-j+1] v_j`` (``I^alpha v(t_0) = 0``), which
    is :class:`~fracsync.fde.integrator.HeldInputIntegrator` fed ``v_j`` as the input held
    over ``[t_{j-1}, t_j)``: first-order accurate, exact for piecewise-constant signals, O(n)
    per sample. The integral of the sliding surface of :class:`LinLeeFuzzySMC`.

    Parameters
    ----------
    alpha
        Order in (0, 1] (``alpha = 1`` is the running rectangle-rule integral).
    dt
        Sample spacing.
    capacity
        Expected number of samples (storage grows beyond it).
    """

    def __init__(self, alpha: float, dt: float, *, capacity: int = 1024) -> None:
        self.alpha = check_scalar_order(alpha, "alpha")
        self.dt = check_positive_finite("dt", dt)
        self._capacity = max(16, int(capacity))
        self._v = np.empty(1)
        self.reset()

    def reset(self) -> None:
        self._integral = HeldInputIntegrator(self.alpha, [0.0], dt=self.dt, capacity=self._capacity)
        self._started = False

    def update(self, value: float) -> float:
        """Append ``v(t_n)`` (``n = 0, 1, ...``) and return ``I^alpha v(t_n)``."""
        if not self._started:  # v_0 meets no interval
            self._started = True
            return 0.0
        self._v[0] = value
        return float(self._integral.step_scaled(self._v, 1.0)[0])


# -- Lin & Lee (2011): adaptive fuzzy sliding-mode control ---------------------------------------
@dataclass(frozen=True)
class LinLeeParameters:
    r"""Parameters of :class:`LinLeeFuzzySMC` (defaults: tuned on Example 1, docs/baselines.md).

    Attributes
    ----------
    k
        ``(k_1, ..., k_n)`` of the sliding surface, one per state of the ``n``-state chain: on
        ``s = 0`` the error obeys ``D^q e = A e`` with ``A`` the companion matrix of ``k``
        (``[[0, 1], [-k_1, -k_2]]`` for two states), which must satisfy Matignon's condition
        for ``order``. Default: the paper's ``K = [900, 30]`` so that both controllers impose
        the same linear error dynamics (the experiment files take it from
        ``controller.feedback.K``).
    gamma
        Adaptation rate of the fuzzy consequents.
    eta
        Switching (hitting) gain.
    phi
        Boundary-layer width of the switching term ``-eta * sat(s/phi)``; 0 is ``sign(s)``.
    centres, width
        Gaussian membership functions, the same for both inputs ``x_1, x_2`` (the slave's
        states); rules are ``itertools.product(range(N), repeat=2)``, last input fastest.
    theta_max
        Radius of the projection that keeps the consequent vector bounded.
    order
        Caputo order ``q`` of the plant (the surface uses ``D^{q-1} = I^{1-q}``).
    dt
        Sample time.
    """

    k: tuple[float, ...] = (900.0, 30.0)
    gamma: float = 3.0e5
    eta: float = 400.0
    phi: float = 0.3
    centres: tuple[float, ...] = (-10.0, 0.0, 10.0)
    width: float = 7.5
    theta_max: float = 1e4
    order: float = 0.98
    dt: float = 1e-3

    def __post_init__(self) -> None:
        k = finite_tuple("k", self.k)
        if not k or min(k) <= 0:
            raise ValueError(f"k must be positive (a Hurwitz surface), got {self.k!r}")
        object.__setattr__(self, "k", k)
        for name in ("gamma", "eta", "phi"):
            object.__setattr__(self, name, check_nonnegative(name, getattr(self, name)))
        object.__setattr__(self, "centres", finite_tuple("centres", self.centres))
        for name in ("width", "theta_max", "dt"):
            object.__setattr__(self, name, check_positive_finite(name, getattr(self, name)))
        object.__setattr__(self, "order", check_scalar_order(self.order))
        if len(k) > 2:  # positive gains make a stable surface only up to two states
            check_matignon(companion_matrix(k), self.order, name="k")


def fuzzy_basis(x: Array, centres: Array, width: float) -> Array:
    """Normalised Gaussian firing strengths of the grid rule base (singleton, type-1).

    ``xi_l(x) = prod_i mu_{p_i}(x_i) / sum_l prod_i mu_{p_i}(x_i)`` over the rules
    ``itertools.product(range(N), repeat=len(x))`` (last input varying fastest). When no rule
    fires numerically the basis is uniform (never NaN).

    An independent statement of the rule base :class:`LinLeeFuzzySMC` evaluates with an
    :class:`~fracsync.fuzzy.RNT1FNN` (no recurrence, singleton inputs): the tests hold the two
    equal wherever a rule fires (the network then returns zeros, not the uniform basis).
    """
    x = np.asarray(x, dtype=np.float64)
    mu = np.exp(-0.5 * ((x[:, None] - centres[None, :]) / width) ** 2)  # (n_inputs, N)
    z = mu[0]
    for i in range(1, x.shape[0]):
        z = np.outer(z, mu[i]).ravel()
    total = float(np.sum(z))
    if not (total > 1e-300 and math.isfinite(total)):
        return np.full(z.shape[0], 1.0 / z.shape[0])
    return z / total


class LinLeeFuzzySMC:
    r"""Adaptive fuzzy sliding-mode synchronization (after Lin & Lee 2011), ``n``-state chain.

    For the master/slave pair ``D^q y_i = y_{i+1}`` (``i < n``), ``D^q y_n = g`` and
    ``D^q x_i = x_{i+1}``, ``D^q x_n = f(x, x(t - tau)) + d(t) + u`` with ``f`` unknown and the
    error ``e = x - y`` (Lin & Lee's Example 1 has ``n = 2``; ``n`` is ``len(params.k)``):

    * fractional sliding surface
      ``s = D^{q-1} e_n + int_0^t (k_n e_n + ... + k_1 e_1) dt`` (``D^{q-1} = I^{1-q}``), so
      that ``ds/dt = D^q e_n + k_n e_n + ... + k_1 e_1`` and ``s = 0`` imposes ``D^q e = A e``
      with ``A`` the companion matrix of ``k``;
    * fuzzy estimate ``f_hat = theta^T xi(x)`` (Gaussian grid rule base on ``x_1 .. x_n``, the
      same centres for every state: an :class:`~fracsync.fuzzy.RNT1FNN` without recurrence,
      singleton inputs; ``xi = 0`` when no rule fires, so that ``f_hat = 0`` and ``theta``
      stays);
    * control ``u = D^q y_n - f_hat - k_1 e_1 - ... - k_n e_n - eta sat(s / phi)``;
    * adaptive law ``d theta/dt = gamma s xi(x)`` (from ``V = s^2/2 + |theta~|^2/(2 gamma)``),
      with projection onto ``|theta| <= theta_max``, integrated by forward Euler per sample.

    The reconstruction (what is from the paper, what is the standard form of the family) is
    documented in ``docs/baselines.md``.

    Parameters
    ----------
    params
        :class:`LinLeeParameters`.

    Notes
    -----
    Call signature ``u, parts = ctrl(t, x, y, dqy)`` with ``x = [x_1, ..., x_n]`` (slave),
    ``y`` (master) alike and ``dqy = D^q y`` (its last entry is used); ``parts`` holds ``s``,
    ``f_hat``, ``u_sw`` (the switching term) and ``theta_norm``. The rule base has
    ``len(centres) ** n`` rules.
    """

    def __init__(self, params: LinLeeParameters | None = None) -> None:
        self.params = LinLeeParameters() if params is None else params
        p = self.params
        c = np.asarray(p.centres, dtype=np.float64)
        self._c = c
        self._n = len(p.k)
        self._basis = RNT1FNN(np.stack([c] * self._n), p.width, recurrence="none")
        self._frac = FractionalIntegral(1.0 - p.order, p.dt) if p.order < 1.0 else None
        self.reset()

    @property
    def theta(self) -> Array:
        """Current fuzzy consequents (a copy)."""
        return self._theta.copy()

    def reset(self) -> None:
        self._theta = np.zeros(len(self._c) ** self._n)
        self._integral = 0.0
        if self._frac is not None:
            self._frac.reset()

    def __call__(
        self, t: float, x: Array, y: Array, dqy: Array
    ) -> tuple[float, Mapping[str, float]]:
        p = self.params
        k, n = p.k, self._n
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if x.shape[0] < n or y.shape[0] < n:
            raise ValueError(
                f"x and y must have the chain's {n} states (len(k)), got shapes {x.shape} "
                f"and {y.shape}"
            )
        e = [float(x[i] - y[i]) for i in range(n)]
        frac = e[-1] if self._frac is None else self._frac.update(e[-1])
        s = frac + self._integral
        xi = self._basis.regressor(x[:n])
        f_hat = float(self._theta @ xi)
        if p.phi > 0.0:
            sw = -p.eta * max(-1.0, min(1.0, s / p.phi))
        else:
            sw = -p.eta * float(np.sign(s))
        u = float(np.asarray(dqy).reshape(-1)[-1]) - f_hat
        for i in range(n):  # - k_1 e_1 - ... - k_n e_n, in this order
            u -= k[i] * e[i]
        u += sw
        # Advance the integrals to the next sample (rectangle rule, this sample's values):
        # k_n e_n + ... + k_1 e_1, summed from the last state down.
        ke = k[-1] * e[-1]
        for i in range(n - 2, -1, -1):
            ke += k[i] * e[i]
        self._integral += p.dt * ke
        theta = self._theta + p.dt * p.gamma * s * xi
        norm = float(np.linalg.norm(theta))
        if norm > p.theta_max:
            theta *= p.theta_max / norm
        self._theta = theta
        return u, {"s": s, "f_hat": f_hat, "u_sw": sw, "theta_norm": norm}


# -- Wang et al. (2014): hybrid projective synchronization --------------------------------------
@dataclass(frozen=True)
class HPSParameters:
    """Parameters of :class:`WangHPS` (defaults: tuned on Example 2, docs/baselines.md).

    Attributes
    ----------
    gains
        Diagonal of the error feedback ``K``: the error obeys ``D^q e = -K e`` (plus the
        unknown disturbances); any positive diagonal satisfies Matignon's condition.
    alpha
        Diagonal of the scaling matrix: the aim is ``x -> alpha * y`` (``alpha = 1`` is
        complete synchronization, ``-1`` anti-synchronization; a mix is "hybrid").
    tau
        The slave's delay, a multiple of ``dt`` (the controller keeps its own delay line of
        the measured slave state).
    dt
        Sample time.
    """

    gains: tuple[float, ...] = (500.0, 500.0, 50.0)
    alpha: tuple[float, ...] = (1.0, 1.0, 1.0)
    tau: float = 0.01
    dt: float = 1e-3

    def __post_init__(self) -> None:
        g = finite_tuple("gains", self.gains)
        if any(v <= 0 for v in g):
            raise ValueError(f"gains must be positive, got {self.gains!r}")
        a = finite_tuple("alpha", self.alpha, len(g))
        object.__setattr__(self, "gains", g)
        object.__setattr__(self, "alpha", a)
        object.__setattr__(self, "dt", check_positive_finite("dt", self.dt))
        object.__setattr__(self, "tau", check_positive_finite("tau", self.tau))
        kappa = self.tau / self.dt
        if abs(kappa - round(kappa)) > 1e-9 * max(1.0, kappa) or round(kappa) < 1:
            raise ValueError(f"tau must be a positive multiple of dt, got tau={self.tau!r}")


class WangHPS:
    r"""Hybrid projective synchronization by nonlinear cancellation (after Wang et al. 2014).

    With the error ``e = x - alpha * y`` (``alpha`` diagonal) and the slave
    ``D^q x = F(t, x, x(t - tau)) + d(t) + u`` whose nominal ``F`` is **known** to this
    controller,

    .. math::  u = \alpha\, D^q y - F(t, x, x(t-\tau)) - K e,

    so that ``D^q e = -K e + d(t) - alpha d^m(t)`` (the disturbances are not known; ``D^q y``
    is the master's derivative the loop provides, as for the paper's law (6)).

    Parameters
    ----------
    slave_dynamics
        ``F(t, x, x_delayed) -> array (dim,)``: the slave's nominal right-hand side without
        input and disturbance (``x_delayed`` has shape ``(1, dim)``), or an object with
        ``unknown`` and ``known`` methods such as :class:`fracsync.systems.LiuSlave` (their
        sum is used). Default: the Liu slave of eq. (53).
    params
        :class:`HPSParameters`.

    Notes
    -----
    Call signature ``u, parts = ctrl(t, x, y, dqy)`` with the 3-state slave ``x``, master
    ``y`` and ``dqy = D^q y``; ``parts`` holds ``F`` (the cancelled dynamics) and ``feedback``.
    """

    def __init__(self, slave_dynamics: Any = None, params: HPSParameters | None = None) -> None:
        self.params = HPSParameters() if params is None else params
        if slave_dynamics is None:
            from ..systems import LiuSlave

            slave_dynamics = LiuSlave()
        if hasattr(slave_dynamics, "unknown") and hasattr(slave_dynamics, "known"):
            model = slave_dynamics

            def nominal(t: float, x: Array, xd: Array) -> Array:
                return np.asarray(model.unknown(t, x, xd)) + np.asarray(model.known(t, x, xd))

            self._F: Callable[[float, Array, Array], Any] = nominal
        elif callable(slave_dynamics):
            self._F = slave_dynamics
        else:
            has = "rhs only" if hasattr(slave_dynamics, "rhs") else "neither"
            raise ValueError(
                "HPS cancels the slave's nominal dynamics F(t, x, x_delayed) (without input and "
                "disturbance): slave_dynamics must be a callable F or a model with the methods "
                "unknown(t, x, x_delayed) and known(t, x, x_delayed) (their sum is F); got "
                f"{type(slave_dynamics).__name__}, which has {has}"
            )
        p = self.params
        self._K = np.asarray(p.gains)
        self._alpha = np.asarray(p.alpha)
        self._kappa = round(p.tau / p.dt)
        self.reset()

    def reset(self) -> None:
        self._buffer: list[Array] = []

    def __call__(
        self, t: float, x: Array, y: Array, dqy: Array
    ) -> tuple[Array, Mapping[str, Array]]:
        x = np.asarray(x, dtype=np.float64)
        if x.shape != self._K.shape:
            raise ValueError(f"x must have shape {self._K.shape}, got {x.shape}")
        self._buffer.append(x.copy())
        # Constant history before t = tau (the slave's own convention).
        n = len(self._buffer) - 1
        xd = self._buffer[max(0, n - self._kappa)]
        if len(self._buffer) > self._kappa + 1:
            self._buffer.pop(0)
        F = np.asarray(self._F(t, x, xd[None, :]), dtype=np.float64).reshape(x.shape)
        e = x - self._alpha * np.asarray(y, dtype=np.float64)
        fb = -self._K * e
        u = self._alpha * np.asarray(dqy, dtype=np.float64) - F + fb
        return u, {"F": F, "feedback": fb}


# -- PID for the electro-hydrostatic actuator ---------------------------------------------------
@dataclass(frozen=True)
class PIDParameters:
    """Parameters of :class:`PID` (defaults: tuned on the EHA, docs/baselines.md).

    Attributes
    ----------
    Kp, Ki, Kd
        Proportional [V/m], integral [V/(m s)] and derivative [V s/m] gains (parallel form).
        They act on the position in metres: if the loop shows the controller the position in
        other units (e.g. :class:`fracsync.systems.adapters.ScaledSampledPlant` in centimetres,
        ``scale = 100``), divide all three by that scale.
    N
        Derivative filter bandwidth [rad/s]: ``D(s) = Kd s N / (s + N)``.
    u_max
        Output limit [V] (the drive's ``V_max``).
    Kt
        Back-calculation anti-windup gain [1/s]: the integrator is fed
        ``Ki e + Kt (u_sat - u)``. 0 disables it.
    derivative_on
        ``"measurement"`` (no kick on reference steps, default) or ``"error"``.
    dt
        Sample time.
    """

    Kp: float = 2.5e4
    Ki: float = 7.0e5
    Kd: float = 0.0
    N: float = 400.0
    u_max: float = 200.0
    Kt: float = 50.0
    derivative_on: str = "measurement"
    dt: float = 1e-3

    def __post_init__(self) -> None:
        for name in ("Kp", "Ki", "Kd", "Kt"):
            object.__setattr__(self, name, check_nonnegative(name, getattr(self, name)))
        for name in ("N", "u_max", "dt"):
            object.__setattr__(self, name, check_positive_finite(name, getattr(self, name)))
        check_choice("derivative_on", self.derivative_on, ("measurement", "error"))


class PID:
    r"""Discrete parallel PID with filtered derivative and anti-windup (a sanity baseline).

    ``u = Kp e + I + D`` with ``e = r - x_1``, saturated to ``[-u_max, u_max]``; the
    derivative (of ``-x_1`` or of ``e``) is filtered, ``D(s) = Kd N s / (s + N)``, and
    discretised by backward Euler; the integrator uses back-calculation:
    ``I <- I + dt (Ki e + Kt (u_sat - u))``.

    Parameters
    ----------
    params
        :class:`PIDParameters`.

    Notes
    -----
    Call signature ``u, parts = ctrl(t, x, y, dqy)`` with ``x`` the measured plant state
    (position first), ``y`` the reference vector (``y[0] = r``) and ``dqy`` ignored;
    ``parts`` holds ``P``, ``I``, ``D`` and ``u_unsat``.
    """

    def __init__(self, params: PIDParameters | None = None) -> None:
        self.params = PIDParameters() if params is None else params
        self.reset()

    def reset(self) -> None:
        self._I = 0.0
        self._D = 0.0
        self._prev: float | None = None

    def __call__(
        self, t: float, x: Array, y: Array, dqy: Any = None
    ) -> tuple[float, Mapping[str, float]]:
        p = self.params
        pos = float(np.asarray(x).reshape(-1)[0])
        r = float(np.asarray(y).reshape(-1)[0])
        e = r - pos
        sig = -pos if p.derivative_on == "measurement" else e
        if self._prev is not None:
            Tf = 1.0 / p.N
            self._D = (Tf * self._D + p.Kd * (sig - self._prev)) / (Tf + p.dt)
        self._prev = sig
        u_raw = p.Kp * e + self._I + self._D
        u = min(max(u_raw, -p.u_max), p.u_max)
        self._I += p.dt * (p.Ki * e + p.Kt * (u - u_raw))
        return u, {"P": p.Kp * e, "I": self._I, "D": self._D, "u_unsat": u_raw}


# -- superseded: a loop of its own for the EHA plant --------------------------------------------
# fracsync.sim.simulate runs the PID on the EHA (a sampled plant) as it runs every controller;
# tests/sim/test_one_loop.py holds this loop equal to it bit for bit. It stays, out of
# __all__, until the last code written against it (tests/control/test_baselines.py) moves to
# simulate; new code should not use it.
@dataclass(frozen=True)
class EHARun:
    """Samples of :func:`run_eha_tracking`: times, reference, position, velocity, voltage."""

    t: Array
    r: Array
    x: Array
    v: Array
    u: Array
    parts: dict[str, Array] = field(default_factory=dict)

    @property
    def rms_error(self) -> float:
        return float(np.sqrt(np.mean((self.x - self.r) ** 2)))


def run_eha_tracking(
    controller: Callable[..., tuple[Any, Mapping[str, Any]]],
    reference: Callable[[float], float],
    t_final: float,
    *,
    plant: Any = None,
    x0: Any = None,
) -> EHARun:
    """Track ``reference(t)`` with the EHA plant under ``controller`` (ZOH, one call per sample).

    Superseded by :func:`fracsync.sim.simulate` with the plant and
    ``reference=CallableReference(r, derivatives="setpoint")``, which gives the same samples
    bit for bit. The controller sees ``x = [position, velocity]`` and ``y = [r(t), 0]``
    (``dqy = 0``: the PID needs no reference derivatives).

    Parameters
    ----------
    controller
        ``u, parts = controller(t, x, y, dqy)``; ``reset()`` is called first if present.
    reference
        ``r(t)`` in metres.
    t_final
        Horizon [s].
    plant
        An :class:`~fracsync.systems.eha.EHAPlant` (default: a new one with default parameters).
    x0
        Initial plant state or position (default: at rest at ``reference(0)``).
    """
    from ..systems.eha import EHAPlant

    plant = EHAPlant() if plant is None else plant
    dt = plant.dt_control
    n_steps = round(float(t_final) / dt)
    meas = plant.reset(float(reference(0.0)) if x0 is None else x0)
    reset = getattr(controller, "reset", None)
    if callable(reset):
        reset()
    t = np.arange(n_steps + 1) * dt
    r = np.array([float(reference(tn)) for tn in t])
    X = np.empty(n_steps + 1)
    V = np.empty(n_steps + 1)
    U = np.zeros(n_steps + 1)
    parts: dict[str, list[float]] = {}
    zero = np.zeros(2)
    for n in range(n_steps + 1):
        X[n], V[n] = meas
        u, logged = controller(t[n], meas, np.array([r[n], 0.0]), zero)
        U[n] = float(u)
        for k, v in logged.items():
            parts.setdefault(k, []).append(float(v))
        if n < n_steps:
            meas = plant.step(U[n])
    return EHARun(t, r, X, V, U, {k: np.asarray(v) for k, v in parts.items()})
