"""Learners for the consequent parameters ``theta``: RLS (eqs. 19-20) and the adaptive law (40).

Both act on a regressor ``zeta`` (:meth:`fracsync.fuzzy.RNT2FNN.regressor`) and know nothing of
the network that produced it.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .._jit import jit_available, resolve_use_jit
from .._validation import check_order, check_positive_finite
from ..fde import FractionalStepper
from ..fde.integrator import HeldInputIntegrator, HeldStepView
from . import _kernels

__all__ = ["RLS", "FractionalAdaptiveLaw", "RLSKernelView"]

Array = NDArray[np.float64]


def _n_params(value: Any) -> int:
    if isinstance(value, bool) or int(value) != value or int(value) < 1:
        raise ValueError(f"n_params must be a positive integer, got {value!r}")
    return int(value)


def _theta0(value: Any, n: int, name: str = "theta0") -> Array:
    if value is None:
        return np.zeros(n)
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a vector of numbers, got {value!r}") from None
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite vector of shape ({n},), got {value!r}")
    return arr


class RLSKernelView(NamedTuple):
    """The live state of an :class:`RLS` for a compiled update (:meth:`RLS.kernel_view`).

    ``P`` and ``theta`` are the learner's own arrays, updated in place by
    :func:`fracsync.fuzzy._kernels.rls_update`; ``Pphi`` and ``gain`` its work buffers.
    """

    P: Array
    theta: Array
    forgetting: float
    max_trace: float
    """The bound on ``trace(P)``, or ``-1`` for none."""
    Pphi: Array
    gain: Array


class RLS:
    r"""Recursive least squares for a model ``y = theta^T phi`` (eqs. 19-20).

    With forgetting factor ``rho`` (1: none), each :meth:`update` performs

    .. math::

        e = y - \theta^T \varphi, \quad
        k = \frac{P \varphi}{\rho + \varphi^T P \varphi}, \quad
        \theta \leftarrow \theta + k e, \quad
        P \leftarrow (P - k \varphi^T P) / \rho .

    For ``rho = 1`` this is eqs. (19)-(20): their gain ``lambda(t) = P(t-1) phi^T / (1 + phi
    P(t-1) phi^T)`` (not a forgetting factor) equals ``k``, and ``p(t) phi^T = k``. ``P`` is
    kept symmetric; if ``max_trace`` is given and ``trace(P)`` exceeds it, ``P`` is scaled down
    to that trace (with forgetting and poor excitation ``P`` would otherwise grow without
    bound).

    Parameters
    ----------
    n_params
        Length of ``theta``.
    p0
        Initial covariance ``P = p0 I`` (Example 1: ``100 eye(16)``).
    forgetting
        ``rho`` in ``(0, 1]``.
    max_trace
        Bound on ``trace(P)``, or ``None``.
    theta0
        Initial parameters (zeros by default).
    use_jit
        Use the compiled update (:func:`fracsync.fuzzy._kernels.rls_update`; ``None``: when
        :func:`fracsync._jit.jit_default`: on when numba is installed, off with ``FRACSYNC_JIT=0``).
        Same operations, plain sums for the products:
        agrees with the numpy path to a few ulps.

    Examples
    --------
    >>> import numpy as np
    >>> rls = RLS(2)
    >>> for phi in np.random.default_rng(0).normal(size=(50, 2)):
    ...     e = rls.update(phi, 3.0 * phi[0] - phi[1])
    >>> bool(np.allclose(rls.theta, [3.0, -1.0], atol=1e-3))  # prior P = 100 I: tiny bias
    True
    """

    def __init__(
        self,
        n_params: int,
        p0: float = 100.0,
        forgetting: float = 1.0,
        max_trace: float | None = None,
        *,
        theta0: Any = None,
        use_jit: bool | None = None,
    ) -> None:
        self._n = _n_params(n_params)
        self._p0 = check_positive_finite("p0", p0)
        rho = float(forgetting)
        if not (0.0 < rho <= 1.0):
            raise ValueError(f"forgetting must lie in (0, 1], got {forgetting!r}")
        self._rho = rho
        self._max_trace = (
            None if max_trace is None else check_positive_finite("max_trace", max_trace)
        )
        self._theta = _theta0(theta0, self._n)
        self._P = self._p0 * np.eye(self._n)
        # Work buffers of update(): a step allocates nothing.
        n = self._n
        self._Pphi = np.empty(n)
        self._k = np.empty(n)
        self._dtheta = np.empty(n)
        self._M = np.empty((n, n))
        self.use_jit = resolve_use_jit(use_jit)

    @property
    def theta(self) -> Array:
        """Current parameter estimate (a copy)."""
        return self._theta.copy()

    @theta.setter
    def theta(self, value: Any) -> None:
        if value is None:
            raise ValueError("theta must be a vector, got None")
        self._theta = _theta0(value, self._n, "theta")

    @property
    def P(self) -> Array:
        """Current covariance matrix (a copy)."""
        return self._P.copy()

    @property
    def n_params(self) -> int:
        return self._n

    def reset(self) -> None:
        """Restore ``P = p0 I`` (``theta`` is kept)."""
        P = self._P
        P[...] = 0.0
        P.flat[:: self._n + 1] = self._p0

    @property
    def p0(self) -> float:
        """The initial covariance ``P(0) = p0 I``."""
        return self._p0

    @property
    def forgetting(self) -> float:
        """The forgetting factor ``rho``."""
        return self._rho

    def kernel_view(self) -> RLSKernelView:
        """The live arrays for a compiled update in place (:class:`RLSKernelView`).

        The view holds the current ``theta`` array: take it again after setting :attr:`theta`.
        """
        mt = -1.0 if self._max_trace is None else self._max_trace
        return RLSKernelView(self._P, self._theta, self._rho, mt, self._Pphi, self._k)

    def update(self, phi: Any, target: float) -> float:
        """One RLS step with regressor ``phi`` and measured ``target``.

        Returns
        -------
        float
            The a-priori prediction error ``target - theta^T phi`` (``e_est`` of eq. 19),
            computed with ``theta`` before the update.
        """
        ph = phi if type(phi) is np.ndarray else np.asarray(phi, dtype=np.float64)
        if ph.shape != (self._n,) or ph.dtype != np.float64:
            ph = np.asarray(ph, dtype=np.float64)
            if ph.shape != (self._n,):
                raise ValueError(f"phi must have shape ({self._n},), got shape {ph.shape}")
        y = float(target)
        if self.use_jit:
            P, theta, rho, mt, Pphi, k = self.kernel_view()
            e = _kernels.rls_update(P, theta, ph, y, rho, mt, Pphi, k)
            if not math.isfinite(e):  # nothing was changed
                raise ValueError(f"phi and target must be finite, got target {target!r}")
            return e
        e = y - float(self._theta.dot(ph))
        if not math.isfinite(e):
            raise ValueError(f"phi and target must be finite, got target {target!r}")
        # The same operations in the same order as the textbook form
        # (k = P phi / (rho + phi^T P phi); theta += k e; P -= k (P phi)^T; P = (P + P^T) / 2),
        # written into preallocated buffers: the numbers are identical, nothing is allocated.
        P, Pphi, k, M = self._P, self._Pphi, self._k, self._M
        np.dot(P, ph, out=Pphi)
        np.divide(Pphi, self._rho + float(ph.dot(Pphi)), out=k)
        np.multiply(k, e, out=self._dtheta)
        np.add(self._theta, self._dtheta, out=self._theta)
        np.multiply.outer(k, Pphi, out=M)
        np.subtract(P, M, out=P)
        if self._rho != 1.0:
            P /= self._rho
        # Round-off makes P drift from symmetric; that in turn can make it indefinite.
        # (Through M: adding P.T into P in place would make numpy copy the overlap.)
        np.add(P, P.T, out=M)
        np.multiply(M, 0.5, out=P)
        if self._max_trace is not None:
            tr = float(np.trace(P))
            if tr > self._max_trace:
                P *= self._max_trace / tr
        return e


class FractionalAdaptiveLaw:
    r"""The fractional adaptive law ``D^q theta = gamma * s * zeta`` of eq. (40).

    ``s = e^T P b`` (a scalar) and the regressor ``zeta`` are given each sample and held over
    ``[t_n, t_{n+1})``. For ``0 < q < 1`` the law is the fractional ODE
    ``D^q theta = u``, ``u = gamma s zeta``, whose right-hand side is the held input itself:
    ``theta(t_n)`` is the Riemann-Liouville integral of order ``q`` of the held input, which
    :class:`fracsync.fde.integrator.HeldInputIntegrator` computes exactly,
    ``theta_{n+1} = theta_0 + sum_j B[n+1-j] u_j`` (the ZOH-exact ABM of
    :class:`fracsync.FractionalStepper` with ``rhs = u`` reduces to this sum: no predictor,
    corrector or right-hand-side calls; the numbers agree with the stepper's to round-off, and
    to the last bit with ``memory="fast"``). With ``radius`` the right-hand side depends on
    ``theta`` and the stepper is used.
    For ``q = 1`` (the integer-order variant) it is explicit Euler,
    ``theta_{n+1} = theta_n + dt gamma s_n zeta_n`` -- which for a held input is the exact
    integral too, and the same numbers the stepper would produce at ``q = 1`` at O(1) cost per
    step.

    Projection
        With ``radius``, ``theta`` is kept in the ball ``||theta|| <= radius``. For ``q = 1`` the
        Euler step is projected radially onto the ball (exact). For ``q < 1`` the integrator
        cannot be reset without breaking its memory, so the update direction is projected
        instead (when ``theta`` is on or outside the sphere and ``u`` points outward, the radial
        component of ``u`` is removed) and the reported :attr:`theta` is the integrator state
        clipped radially onto the ball; the memory can carry the internal state slightly past
        the sphere, never the reported one.

    Parameters
    ----------
    n_params
        Length of ``theta``.
    order
        ``q`` in ``(0, 1]`` (the paper: the plant's order).
    dt
        Sample time.
    gamma
        Adaptation rate ``gamma > 0``.
    theta0
        Initial parameters (zeros by default).
    radius
        Radius of the projection ball, or ``None``.
    memory
        Memory backend of the integrator (``"exact"`` or ``"fast"``); unused for ``q = 1``.

    Examples
    --------
    A constant input integrates to ``gamma s zeta t^q / Gamma(q + 1)``:

    >>> import math
    >>> law = FractionalAdaptiveLaw(1, order=0.5, dt=0.01, gamma=2.0)
    >>> for _ in range(100):
    ...     theta = law.update(1.0, [1.0])
    >>> bool(abs(theta[0] - 2.0 / math.gamma(1.5)) < 1e-12)
    True
    """

    def __init__(
        self,
        n_params: int,
        order: float,
        dt: float,
        gamma: float,
        theta0: Any = None,
        radius: float | None = None,
        memory: str = "exact",
    ) -> None:
        self._n = _n_params(n_params)
        self._q = float(check_order(order, 1)[0])
        self._dt = check_positive_finite("dt", dt)
        self._gamma = check_positive_finite("gamma", gamma)
        self._radius = None if radius is None else check_positive_finite("radius", radius)
        th0 = _theta0(theta0, self._n)
        if self._radius is not None:
            th0 = self._clip(th0)
        self._steps = 0  # samples taken by the Euler variant
        self._u = np.empty(self._n)  # the stepper's held input gamma s zeta
        self._stepper: FractionalStepper | None = None
        self._integrator: HeldInputIntegrator | None = None
        if self._q < 1.0:
            if self._radius is None:
                self._integrator = HeldInputIntegrator(self._q, th0, dt=self._dt, memory=memory)
            else:
                rhs: Any = self._rhs_projected
                if jit_available():  # the stepper's step in one compiled call
                    from ._law_kernel import projected_rhs

                    rhs = projected_rhs(self._n, self._radius, self._rhs_projected)
                self._stepper = FractionalStepper(
                    rhs, self._q, th0, dt=self._dt, memory=memory, keep_every=0
                )
        self._theta = th0

    @property
    def theta(self) -> Array:
        """Current parameters ``theta(t_n)`` (a copy; inside the ball if ``radius`` is set)."""
        return self._theta.copy()

    @property
    def order(self) -> float:
        return self._q

    @property
    def t(self) -> float:
        """Time of the current sample, ``steps * dt``."""
        return self.steps * self._dt

    def update(self, s: float, zeta: Any) -> Array:
        """Advance one sample with ``s = e^T P b`` and ``zeta`` held; return ``theta(t_{n+1})``."""
        return self.advance(s, zeta).copy()

    def advance(self, s: float, zeta: Any) -> Array:
        """:meth:`update` returning ``theta(t_{n+1})`` as an internal array (no copy).

        For a loop that reads ``theta`` at once: the array is the law's own, overwritten by
        the next step, and must not be modified.
        """
        z = zeta if type(zeta) is np.ndarray else np.asarray(zeta, dtype=np.float64)
        if z.shape != (self._n,) or z.dtype != np.float64:
            z = np.asarray(z, dtype=np.float64)
            if z.shape != (self._n,):
                raise ValueError(f"zeta must have shape ({self._n},), got shape {z.shape}")
        sv = float(s)
        if not math.isfinite(sv):
            raise ValueError(f"s must be finite, got {s!r}")
        if self._integrator is not None:
            # u = (gamma s) zeta is formed inside the integrator's own storage.
            # the integrator's buffer, read through self._theta until the next step
            self._theta = self._integrator.step_scaled(z, self._gamma * sv)
            return self._theta
        if self._stepper is None:
            th = self._theta + self._dt * ((self._gamma * sv) * z)
            self._theta = self._clip(th) if self._radius is not None else th
            self._steps += 1
        else:
            u = self._u
            np.multiply(z, self._gamma * sv, out=u)
            self._stepper.advance(u)  # the stepper copies u; its state is read, not copied
            th = self._stepper.current()[0]
            self._theta = self._clip(th) if self._radius is not None else th
        return self._theta

    def advance_input(self, u: Array) -> Array:
        """Advance one sample with the whole held right-hand side ``u`` (shape ``(n_params,)``);
        return ``theta(t_{n+1})`` as :meth:`advance` does (the law's own array).

        For a law whose input is not ``gamma s zeta`` alone (the composite law,
        :class:`fracsync.control.SynchronizingController`); ``gamma`` is not applied.
        ``advance(s, zeta)`` is ``advance_input(gamma * s * zeta)`` to the last bit (the held
        input is the same product; ``u`` is used as given, not copied beyond the step).
        """
        if u.shape != (self._n,):
            raise ValueError(f"u must have shape ({self._n},), got shape {u.shape}")
        if self._integrator is not None:
            self._theta = self._integrator.step_scaled(u, 1.0)
            return self._theta
        if not math.isfinite(float(u.sum())) and not np.all(np.isfinite(u)):
            raise ValueError(f"the held input must be finite, got {u!r}")
        if self._stepper is None:
            th = self._theta + self._dt * u
            self._theta = self._clip(th) if self._radius is not None else th
            self._steps += 1
        else:
            self._stepper.advance(u)
            th = self._stepper.current()[0]
            self._theta = self._clip(th) if self._radius is not None else th
        return self._theta

    def kernel_view(self) -> HeldStepView | None:
        """The integrator's :class:`~fracsync.fde.integrator.HeldStepView`, for a compiled
        caller that takes the step itself (the held input is ``gamma s zeta``).

        ``None`` unless the law runs on the compiled held-input path (``order < 1``, no
        ``radius``, ``memory="fast"``, numba). After each step taken through it, call
        :meth:`count_step`.
        """
        return None if self._integrator is None else self._integrator.kernel_view()

    @property
    def gamma(self) -> float:
        """The adaptation rate."""
        return self._gamma

    @property
    def steps(self) -> int:
        """Samples taken since construction."""
        if self._integrator is not None:
            return self._integrator.n
        return self._stepper.n if self._stepper is not None else self._steps

    def count_step(self) -> Array:
        """Record a step taken through :meth:`kernel_view`; return ``theta(t_{n+1})`` as
        :meth:`advance` does (the law's own array)."""
        integ = self._integrator
        if integ is None:
            raise RuntimeError("count_step is for steps taken through kernel_view()")
        self._theta = th = integ.count_step()
        return th

    def _clip(self, th: Array) -> Array:
        assert self._radius is not None
        nrm = math.sqrt(float(th.dot(th)))  # np.linalg.norm's arithmetic, without its checks
        return th * (self._radius / nrm) if nrm > self._radius else th

    def _rhs_projected(self, t: float, th: Array, thd: Array, u: Array) -> Array:
        assert self._radius is not None
        nrm2 = float(th @ th)
        radial = float(th @ u)
        if nrm2 >= self._radius**2 and radial > 0.0:
            return np.asarray(u - (radial / nrm2) * th, dtype=np.float64)
        return u
