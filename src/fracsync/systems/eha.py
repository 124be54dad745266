r"""The electro-hydrostatic actuator (EHA) of Example 3 as an integer-order nonlinear plant.

The paper simulates "the nonlinear mechanical model of the hydraulic actuator" without giving
it. This module implements the McMaster EHA of Habibi & Goldenberg (IEEE/ASME Trans.
Mechatronics 5(2):158-164, 2000) with the parameter set of ``reference/eha.md``, which
reproduces the published linear model ``X(s)/omega_p(s) = 13.2 / (s^3 + 40 s^2 + 39150 s)``.

Two forms are offered (``model=``):

``"reduced"`` (default, 5 states ``[x, v, dP, i, omega]``)
    .. math::

        \dot x &= v \\
        M \dot v &= A\,\Delta P - B v - F_f(v) - F_{load} + F_{stop}(x, v) \\
        (V_0/\beta_e)\,\dot{\Delta P} &= D_p \omega - A v - L\,\Delta P - Q_{rel}(\Delta P) \\
        L_c \dot i &= \operatorname{sat}(V) - R_c i - K_w \omega \\
        J_{pm} \dot\omega &= K_c i - K_f \omega - D_p \Delta P

``"two-chamber"`` (6 states ``[x, v, P1, P2, i, omega]``)
    The chamber volumes ``V_{1,2} = V_c \pm A (x - x_{max}/2)`` vary with the stroke, each
    chamber has its own pressure, and the force is ``A (P1 - P2)``. ``V_c = 2 V_0`` by default
    so that both forms have the same (published) linearisation at mid-stroke; see
    :attr:`EHAParameters.V_chamber`.

Nonlinearities (all in :class:`EHAParameters`):

* friction ``F_f(v) = [F_c + (F_s - F_c) exp(-(v/v_s)^2)] tanh(v/eps)`` (Coulomb + Stribeck,
  smoothed by ``tanh``; the values of ``F_c, F_s, v_s, eps`` are placeholders, not from the
  source);
* motor-voltage saturation ``|V| <= V_max``;
* stroke end stops at ``0`` and ``x_max`` as a stiff one-sided spring-damper contact;
* cross-port relief valves that open above ``|dP| = P_relief`` (without them a stalled piston
  at an end stop would build up unbounded pressure).

The plant is stiff for an explicit method at the control sample (hydraulic mode near 31 Hz,
damping 0.1; the friction's ``tanh`` near zero velocity acts as a damper of
``F_s/eps = 4.5e6 N s/m``), so :class:`EHAPlant` integrates it between control samples, with the
voltage held: by default with RK4 on a 10-us grid (inside RK4's stability limit for that
damper) that takes 100-us steps while the piston moves freely (away from that damper, the end
stops and the relief valves), compiled when numba is installed, or, as the reference, by
``scipy.integrate.solve_ivp``. See ``docs/eha.md`` for the measured choice. The equations
themselves are written once, in :mod:`fracsync.systems._eha_equations`.

(A little over 500 lines, kept whole on purpose: one physical model, read together -- its
parameters and their physics, the right-hand side, the linearisation checked against the
published transfer function, and the sampled plant that integrates it.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .._jit import py_func, resolve_use_jit
from .._validation import (
    check_choice,
    check_finite,
    check_nonnegative,
    check_positive_finite,
    check_positive_int,
    expected,
)
from . import _eha_equations as eq

__all__ = [
    "EHAParameters",
    "EHAPlant",
    "default_state",
    "eha_rhs",
    "friction_force",
    "linearize",
    "published_linear_model",
]

Array = NDArray[np.float64]
Model = Literal["reduced", "two-chamber"]
Method = Literal["rk4", "Radau", "LSODA", "BDF"]

_STATE_NAMES = {
    "reduced": ("position", "velocity", "pressure_difference", "current", "pump_speed"),
    "two-chamber": (
        "position",
        "velocity",
        "pressure_1",
        "pressure_2",
        "current",
        "pump_speed",
    ),
}


#: Parameters that must be positive, and those that may be 0 (losses, friction, contact,
#: relief flow); ``F_load`` and ``P_0`` need only be finite.
_EHA_POSITIVE = (
    *("D_p", "A", "V_0", "beta_e", "M", "J_pm", "K_c", "R_c", "L_c", "x_max"),
    *("V_max", "eps", "v_s", "P_relief", "chamber_volume"),
)
_EHA_NONNEGATIVE = ("B", "L", "K_f", "K_w", "F_c", "F_s", "k_stop", "c_stop", "K_relief")


@dataclass(frozen=True)
class EHAParameters:
    """Physical parameters of the EHA (SI units).

    The first block is the parameter set of ``reference/eha.md`` (Habibi & Goldenberg 2000);
    the rest are modelling choices documented in ``docs/eha.md``.

    Attributes
    ----------
    D_p, A, V_0, beta_e, M, B, L, J_pm, K_f, K_c, K_w, R_c, L_c, x_max
        Pump displacement [m^3/rad], piston area [m^2], oil volume per chamber [m^3], effective
        bulk modulus [Pa], load mass [kg], viscous friction [N s/m], cross-port leakage
        [m^3/(s Pa)], pump + motor inertia [kg m^2], pump/motor viscous friction [N m s/rad],
        torque constant [N m/A], back-EMF constant [V s/rad], armature resistance [Ohm],
        armature inductance [H], stroke [m].
    F_c, F_s, v_s, eps
        Coulomb and static (Stribeck peak) friction [N], Stribeck velocity [m/s] and the
        smoothing velocity of the ``tanh`` [m/s]. Placeholders (eha.md), not from the source.
    F_load
        Constant external load force opposing positive motion [N].
    V_max
        Drive voltage limit [V]: the applied voltage is ``clip(V, -V_max, V_max)``. 200 V lets
        the motor reach ``V_max/K_w = 333 rad/s`` (3180 rpm, the 3000-rpm class of servo motor
        whose back-EMF constant is 0.6 V s/rad), i.e. a no-load piston speed of
        ``D_p V_max / (K_w A) = 0.11 m/s``: enough headroom for references of a few cm at up to
        about 0.5 Hz (see docs/eha.md).
    k_stop, c_stop
        Stiffness [N/m] and damping [N s/m] of the end-stop contact. ``k_stop`` is 13 times the
        hydraulic stiffness ``A^2 beta_e / V_0 = 7.8e5 N/m`` (so the stop is rigid relative to
        the oil column); ``c_stop`` gives a damping ratio near 0.7 with the load mass.
    P_relief, K_relief
        Cracking pressure [Pa] of the cross-port relief valves and their flow gain
        [m^3/(s Pa)] above it.
    P_0
        Initial (charge) pressure of both chambers in the two-chamber model [Pa].
    chamber_volume
        Oil volume per chamber at mid-stroke for the two-chamber model [m^3]; ``None`` means
        ``2 * V_0`` (see :attr:`V_chamber`).
    """

    D_p: float = 1.7e-7
    A: float = 5.05e-4
    V_0: float = 6.85e-5
    beta_e: float = 2.1e8
    M: float = 20.0
    B: float = 760.0
    L: float = 5e-13
    J_pm: float = 1.6e-3
    K_f: float = 2.4e-4
    K_c: float = 1.0
    K_w: float = 0.6
    R_c: float = 0.5
    L_c: float = 0.004
    x_max: float = 0.12
    F_c: float = 300.0
    F_s: float = 450.0
    v_s: float = 5e-3
    eps: float = 1e-4
    F_load: float = 0.0
    V_max: float = 200.0
    k_stop: float = 1e7
    c_stop: float = 2e4
    P_relief: float = 20.7e6
    K_relief: float = 1e-10
    P_0: float = 2e6
    chamber_volume: float | None = None

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if name == "chamber_volume" and value is None:
                continue
            label = f"EHAParameters.{name}"
            if name in _EHA_POSITIVE:
                v = check_positive_finite(label, value)
            elif name in _EHA_NONNEGATIVE:
                v = check_nonnegative(label, value)
            else:
                v = check_finite(label, value)
            object.__setattr__(self, name, v)
        if self.A * self.x_max / 2.0 >= self.V_chamber:
            raise ValueError(
                "A * x_max / 2 must be below the chamber volume (a chamber would have no volume)"
            )

    @property
    def V_chamber(self) -> float:
        """Oil volume of each chamber at mid-stroke in the two-chamber model [m^3].

        ``2 * V_0`` unless ``chamber_volume`` is given: with two chambers
        ``d(P1 - P2)/dt = beta_e * Q * (1/V_1 + 1/V_2)``, which equals the reduced form
        ``(V_0/beta_e) d(dP)/dt = Q`` (the one that reproduces the published linear model)
        at mid-stroke only if each chamber holds ``2 V_0``.
        """
        return 2.0 * self.V_0 if self.chamber_volume is None else self.chamber_volume

    def without_friction(self) -> EHAParameters:
        """The same actuator with the Coulomb/Stribeck friction removed (viscous ``B`` kept)."""
        return replace(self, F_c=0.0, F_s=0.0)

    def vector(self) -> tuple[float, ...]:
        """The parameters in the order of the equations' vector ``p``
        (:data:`fracsync.systems._eha_equations.PARAMETERS`)."""
        return tuple(float(getattr(self, name)) for name in eq.PARAMETERS)


def friction_force(v: float, p: EHAParameters) -> float:
    """Smoothed Coulomb + Stribeck friction ``F_f(v)`` [N], opposing the velocity ``v``."""
    return float(eq.friction(float(v), p.vector()))


def _rhs_reduced(x: Any, V: float, p: tuple[float, ...]) -> tuple[float, ...]:
    return eq.reduced(float(x[0]), float(x[1]), float(x[2]), float(x[3]), float(x[4]), V, p)


def _rhs_two_chamber(x: Any, V: float, p: tuple[float, ...]) -> tuple[float, ...]:
    return eq.two_chamber(
        float(x[0]), float(x[1]), float(x[2]), float(x[3]), float(x[4]), float(x[5]), V, p
    )


def eha_rhs(
    t: float, x: Any, voltage: float, params: EHAParameters, model: Model = "reduced"
) -> Array:
    """Time derivative of the EHA state for an applied motor ``voltage``.

    The voltage is saturated to ``[-V_max, V_max]`` here, so this is the plant as the drive
    sees it.

    Parameters
    ----------
    t
        Time (unused: the plant is autonomous; kept for the ``rhs(t, x, u)`` convention).
    x
        State, ``[x, v, dP, i, omega]`` (``"reduced"``) or ``[x, v, P1, P2, i, omega]``.
    voltage
        Commanded motor voltage [V].
    params
        Physical parameters.
    model
        ``"reduced"`` or ``"two-chamber"``.
    """
    V = min(max(float(voltage), -params.V_max), params.V_max)
    if model == "reduced":
        return np.array(_rhs_reduced(x, V, params.vector()))
    if model == "two-chamber":
        return np.array(_rhs_two_chamber(x, V, params.vector()))
    raise expected("model", "'reduced' or 'two-chamber'", model)


def default_state(
    params: EHAParameters, model: Model = "reduced", position: float | None = None
) -> Array:
    """The actuator at rest (no pressure difference, no current) at ``position``.

    The default position is mid-stroke, ``x_max / 2``.
    """
    pos = 0.5 * params.x_max if position is None else float(position)
    if model == "reduced":
        return np.array([pos, 0.0, 0.0, 0.0, 0.0])
    if model == "two-chamber":
        return np.array([pos, 0.0, params.P_0, params.P_0, 0.0, 0.0])
    raise expected("model", "'reduced' or 'two-chamber'", model)


def linearize(
    params: EHAParameters,
    x_op: Any | None = None,
    voltage_op: float = 0.0,
    *,
    model: Model = "reduced",
    rel_step: float = 1e-6,
) -> tuple[Array, Array]:
    """Jacobians ``(A, b)`` of :func:`eha_rhs` at an operating point, by central differences.

    Parameters
    ----------
    params
        Physical parameters. Around rest the smoothed Coulomb friction has the slope
        ``F_s/eps``; pass ``params.without_friction()`` to compare with the published linear
        model, which has viscous friction only.
    x_op
        Operating state (default :func:`default_state`).
    voltage_op
        Operating voltage (inside the limit).
    model
        ``"reduced"`` or ``"two-chamber"``.
    rel_step
        Relative finite-difference step (scaled per state by its typical magnitude).

    Returns
    -------
    A, b
        ``d rhs / d x`` of shape ``(n, n)`` and ``d rhs / d V`` of shape ``(n,)``.
    """
    x0 = default_state(params, model) if x_op is None else np.asarray(x_op, dtype=np.float64)
    n = x0.shape[0]
    # Typical magnitudes of each state, so one relative step suits metres and pascals alike.
    scale = {
        "reduced": np.array([params.x_max, 0.1, 1e6, 10.0, 100.0]),
        "two-chamber": np.array([params.x_max, 0.1, 1e6, 1e6, 10.0, 100.0]),
    }[model]
    Amat = np.empty((n, n))
    for k in range(n):
        h = rel_step * max(scale[k], abs(x0[k]))
        xp, xm = x0.copy(), x0.copy()
        xp[k] += h
        xm[k] -= h
        Amat[:, k] = (
            eha_rhs(0.0, xp, voltage_op, params, model)
            - eha_rhs(0.0, xm, voltage_op, params, model)
        ) / (2 * h)
    hv = rel_step * params.V_max
    b = (
        eha_rhs(0.0, x0, voltage_op + hv, params, model)
        - eha_rhs(0.0, x0, voltage_op - hv, params, model)
    ) / (2 * hv)
    return Amat, b


def published_linear_model() -> tuple[float, tuple[float, float, float, float]]:
    """Habibi & Goldenberg's ``X(s)/omega_p(s) = 13.2 / (s^3 + 40 s^2 + 39150 s)``.

    Returns ``(gain, (1, 40, 39150, 0))``: numerator gain and denominator coefficients.
    """
    return 13.2, (1.0, 40.0, 39150.0, 0.0)


class EHAPlant:
    """The EHA sampled at the control rate with the voltage held over each sample.

    Parameters
    ----------
    params
        Physical parameters (default :class:`EHAParameters`).
    dt_control
        Control sample time [s]; each :meth:`step` advances by this much.
    substeps
        RK4 substeps per control sample (``method="rk4"`` only): the fine grid. The default,
        100 per millisecond (a 10 us step), keeps RK4 inside its stability region for the
        friction's ``tanh`` slope near zero velocity (``F_s / (eps M) = 2.25e5 1/s`` needs a
        step below ``2.79 / 2.25e5 = 12.4 us``) and is converged to about 4e-11 m and 2e-6 m/s
        (see docs/eha.md and the tests).
    coarse_substeps
        Substeps per sample while the piston moves freely (``method="rk4"`` only): at
        ``|v| >= 10 eps`` in one direction, off the end stops and below the relief pressure
        the friction's slope is ``8e-9 F_s/eps`` and the fastest mode is the motor's
        (``|lambda| = 306 1/s``), so a step ``substeps / coarse_substeps`` times longer is
        both stable and accurate there. Each coarse step is kept only if all its RK4 stages
        stayed in that zone; otherwise (and whenever the piston is slow) the fine steps are
        taken. ``None`` (default): ``substeps // 10`` when ``substeps`` is a multiple of 10
        (10 per millisecond, a 100 us step), else ``substeps``; ``substeps`` gives plain
        fixed-step RK4. Must divide ``substeps``.
    method
        ``"rk4"`` (default: classical RK4 with ``substeps`` per sample, or
        ``coarse_substeps`` in free motion, one compiled call per sample when numba is
        installed), or the reference
        :func:`scipy.integrate.solve_ivp` restarted at every sample (the held voltage jumps
        there) with ``"LSODA"``, ``"Radau"`` or ``"BDF"``. RK4 compiled costs about 1/40 of
        LSODA per sample; without numba it runs in the interpreter and costs about as much
        as LSODA.
    model
        ``"reduced"`` (5 states) or ``"two-chamber"`` (6 states).
    rtol, atol
        Tolerances for the ``solve_ivp`` methods; ``atol`` applies to positions [m] and
        velocities [m/s] and is scaled per state for the others (pressures by 1e7, currents by
        1e2, speeds by 1e3).
    use_jit
        Run RK4 compiled (``None``: whenever numba is installed, unless ``FRACSYNC_JIT=0``;
        see :mod:`fracsync._jit`). Both paths do the same operations in the same order and
        give the same states bit for bit.

    Examples
    --------
    >>> plant = EHAPlant()
    >>> y = plant.reset()
    >>> for _ in range(100):
    ...     y = plant.step(20.0)  # 20 V for 0.1 s
    >>> bool(y[0] > 0.06)  # moved from mid-stroke (0.06 m) in the positive direction
    True
    """

    def __init__(
        self,
        params: EHAParameters | None = None,
        dt_control: float = 1e-3,
        substeps: int | None = None,
        method: Method = "rk4",
        *,
        coarse_substeps: int | None = None,
        model: Model = "reduced",
        rtol: float = 1e-7,
        atol: float = 1e-10,
        use_jit: bool | None = None,
    ) -> None:
        self.params = EHAParameters() if params is None else params
        if not isinstance(self.params, EHAParameters):
            raise expected("params", "EHAParameters", params)
        dt = check_positive_finite("dt_control", dt_control)
        check_choice("model", model, tuple(_STATE_NAMES))
        check_choice("method", method, ("rk4", "Radau", "LSODA", "BDF"))
        if substeps is None:
            substeps = max(1, math.ceil(100 * dt / 1e-3))
        check_positive_int("substeps", substeps)
        if coarse_substeps is None:
            coarse_substeps = substeps // 10 if substeps % 10 == 0 else substeps
        check_positive_int("coarse_substeps", coarse_substeps)
        if substeps % coarse_substeps != 0:
            raise expected(
                "coarse_substeps", f"a divisor of substeps = {substeps}", coarse_substeps
            )
        self.dt_control = dt
        self.substeps = int(substeps)
        self.coarse_substeps = int(coarse_substeps)
        self._ratio = self.substeps // self.coarse_substeps  # fine steps per coarse one
        self.method = method
        self.model: Model = model
        self.rtol = float(rtol)
        self._atol = (
            float(atol)
            * {
                "reduced": np.array([1.0, 1.0, 1e7, 1e2, 1e3]),
                "two-chamber": np.array([1.0, 1.0, 1e7, 1e7, 1e2, 1e3]),
            }[model]
        )
        self._p = self.params.vector()  # the equations' parameters: a tuple for the interpreter
        self._p_array = np.array(self._p)  # and an array for the kernel
        self._V_max = self.params.V_max
        self._h = self.dt_control / self.substeps
        self._f = _rhs_reduced if model == "reduced" else _rhs_two_chamber
        rk4 = eq.rk4_reduced if model == "reduced" else eq.rk4_two_chamber
        self.use_jit = method == "rk4" and resolve_use_jit(use_jit)
        self._rk4 = rk4 if self.use_jit else py_func(rk4)
        self.reset()

    # -- state ---------------------------------------------------------------------------------
    #: Labels of what :meth:`step` returns and of the input, for :class:`fracsync.sim.Result`.
    output_names: tuple[str, ...] = ("position", "velocity")
    input_names: tuple[str, ...] = ("voltage",)

    @property
    def state_names(self) -> tuple[str, ...]:
        """Labels of the full state (:attr:`state`)."""
        return _STATE_NAMES[self.model]

    @property
    def state(self) -> Array:
        """The full state (a copy)."""
        return self._x.copy()

    @property
    def t(self) -> float:
        return self._n * self.dt_control

    @property
    def measurement(self) -> Array:
        """Measured ``[position, velocity]``."""
        return self._x[:2].copy()

    @property
    def applied_voltage(self) -> float:
        """The voltage the drive applied over the last sample (after saturation)."""
        return self._v_applied

    @property
    def pressure_difference(self) -> float:
        x = self._x
        return float(x[2]) if self.model == "reduced" else float(x[2] - x[3])

    def reset(self, x0: Any = None) -> Array:
        """Return to ``x0`` (default: at rest at mid-stroke) and ``t = 0``; return the measurement.

        ``x0`` may be a full state or a scalar position (the rest of the state at rest).
        """
        if x0 is None:
            x = default_state(self.params, self.model)
        elif np.ndim(x0) == 0:
            x = default_state(self.params, self.model, position=float(x0))
        else:
            x = np.array(x0, dtype=np.float64)
            if x.shape != (len(self.state_names),) or not np.all(np.isfinite(x)):
                raise expected("x0", f"a finite state of length {len(self.state_names)}", x0)
        self._x = x
        self._spare = np.empty_like(x)
        self._n = 0
        self._v_applied = 0.0
        return self.measurement

    # -- stepping ------------------------------------------------------------------------------
    def step(self, voltage: float) -> Array:
        """Hold ``voltage`` for one control sample; return the measured ``[position, velocity]``."""
        v = voltage if type(voltage) is float else float(voltage)
        if not math.isfinite(v):
            raise expected("voltage", "finite", voltage)
        V = min(max(v, -self._V_max), self._V_max)
        if self.use_jit:
            # The kernel writes the spare buffer: a failed step keeps the state.
            x = self._spare
            total = self._rk4(self._x, x, V, self._p_array, self._h, self.substeps, self._ratio)
        elif self.method == "rk4":
            xs = self._x.tolist()  # Python floats: the interpreter's fastest numbers
            total = self._rk4(xs, xs, V, self._p, self._h, self.substeps, self._ratio)
            x = np.array(xs)
        else:
            x = self._ivp(self._x, V)
            total = float(x.sum())
        # the kernels' sum of the state: the exact test only if it is not finite (overflow)
        if not math.isfinite(total) and not np.isfinite(x).all():
            raise FloatingPointError(f"EHA state became non-finite at t = {self.t:.6g} s")
        if x is self._spare:
            self._spare = self._x
        self._x = x
        self._n += 1
        self._v_applied = V
        return x[:2].copy()

    def _ivp(self, x0: Array, V: float) -> Array:
        from scipy.integrate import solve_ivp

        f, p = self._f, self._p
        sol = solve_ivp(
            lambda t, x: f(x, V, p),
            (0.0, self.dt_control),
            x0,
            method=self.method,
            rtol=self.rtol,
            atol=self._atol,
        )
        if not sol.success:  # pragma: no cover - the stiff solvers do not fail on this plant
            raise FloatingPointError(f"solve_ivp failed at t = {self.t:.6g} s: {sol.message}")
        return np.asarray(sol.y[:, -1], dtype=np.float64)
