"""The reference controllers: the law (6) given what no controller is given.

:class:`TrueUnknown` reads a plant's exact unknown part at the measured samples;
:class:`IdealEstimator` puts the chain-form slave's exact ``f`` in place of ``f_hat``;
:class:`OracleResidual` also sets ``u_p`` to minus the true residual, clipped to its bound (the
best a predictive term within the bound can do); :class:`IdealChannelBank` does what
:class:`IdealEstimator` does for a slave with one input per state (``structure =
"channels"``): channel ``i`` gets ``u_i = -F_i(t, x, x(t - tau)) - k e_i + D^q y_i + u_c,i +
u_p,i``. It knows exactly what the hybrid projective synchronization baseline of Example 2
knows (the slave's equations, not its disturbances), which makes the two comparable on equal
knowledge. None of them is a controller one can build: they are references for what the
estimator, ``u_p`` and a baseline could reach.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..fde.delay import DelayBuffer
from .channels import channel_bank, stack_outputs
from .config import ControllerConfig
from .synchronizing import ControlOutput, SynchronizingController

__all__ = ["IdealChannelBank", "IdealEstimator", "OracleResidual", "TrueUnknown"]

Array = NDArray[np.float64]


class TrueUnknown:
    """A plant's exact unknown part ``F(t, x, x_delayed)`` at the measured samples, in order.

    What the ideal estimators (:class:`IdealEstimator`, ``IdealChannelBank``) read instead of
    a learned ``f_hat``: the delayed states are the measured samples ``round(tau / dt)`` back
    (interpolated for off-grid delays) in a :class:`~fracsync.fde.delay.DelayBuffer` with the
    constant history ``plant.x0``. Call it once per sample, in order.
    """

    def __init__(self, plant: Any, dt: float) -> None:
        for attr in ("unknown", "delays", "x0"):
            if not hasattr(plant, attr):
                raise ValueError(f"plant must provide {attr!r} for the ideal estimator")
        self._plant = plant
        self._dt = dt
        self._x0 = np.asarray(plant.x0, dtype=np.float64).reshape(-1)
        self._delays = list(plant.delays)
        self.reset()

    def reset(self) -> None:
        """Back to the first sample (the buffer holds the constant history)."""
        self._buf = DelayBuffer(self._delays, self._dt, self._x0.copy())
        self._n = 0

    def __call__(self, t: float, x: Array) -> Array:
        """``F`` at the measured sample ``x`` (advances the buffer of delayed states)."""
        # sample n's delayed states come from samples <= n - 1 (sample 0 is x0)
        xd = self._buf.lookup(self._n)
        if self._n:
            self._buf.push(x)
        self._n += 1
        return np.asarray(self._plant.unknown(t, x, xd), dtype=np.float64).reshape(-1)


class IdealEstimator:
    r"""The law (6) with the slave's exact unknown ``f`` in place of ``f_hat``: a reference.

    Not a controller one can build (it reads the plant's model), but the floor the
    estimator is measured against: ``u = -f(t, x, x(t - tau)) - K^T e + D^q y_n + u_c + u_p``
    with ``f`` from ``plant.unknown`` evaluated on the measured states (and their delayed
    values, kept in a :class:`~fracsync.fde.delay.DelayBuffer` with the plant's delays and
    constant history ``plant.x0``). Every other part is the :class:`SynchronizingController`
    of ``config`` (``estimator.enabled`` is switched off). For Example 1 it shows that the 10 s MSEs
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
        self._unknown = TrueUnknown(plant, config.dt)
        if int(getattr(plant, "n_inputs", 1)) != 1:
            raise ValueError("IdealEstimator needs a plant with one input (chain form)")
        self.config = self._inner_config(config)
        self.inner = SynchronizingController(self.config)
        self.reset()

    @staticmethod
    def _inner_config(config: ControllerConfig) -> ControllerConfig:
        return config.replace(estimator={"enabled": False})

    def reset(self) -> None:
        """Back to the initial state (the law and the buffer of delayed states)."""
        self.inner.reset()
        self._unknown.reset()

    @property
    def timings(self) -> dict[str, float]:
        return self.inner.timings

    def applied(self, u: Any) -> None:
        """The input the plant was given (:meth:`SynchronizingController.applied`)."""
        self.inner.applied(u)

    def _true_f(self, t: float, xa: Array) -> float:
        """The plant's ``f`` at the measured sample (advances the buffer of delayed states)."""
        return float(self._unknown(t, xa)[0])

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
        self.max_up = config.predictor.max_up
        self._dist = getattr(plant, "disturbance", None)

    @staticmethod
    def _inner_config(config: ControllerConfig) -> ControllerConfig:
        return config.replace(predictor={"enabled": False})

    def step(self, t: float, x: Any, y: Any, dqy: Any) -> ControlOutput:
        """The input ``u(t)`` with the oracle ``u_p``."""
        xa = np.asarray(x, dtype=np.float64).reshape(-1)
        f = self._true_f(t, xa)
        d = 0.0 if self._dist is None else float(np.asarray(self._dist(t)).reshape(-1)[0])
        out = self.inner.step(t, xa, y, dqy)  # u_fhat = -f_hat
        u_p = -min(self.max_up, max(-self.max_up, f + d + out.u_fhat))
        u = out.u + u_p
        self.inner.applied(u)  # a time-delay estimate must subtract the whole input
        return out._replace(u=u, u_p=u_p)


class IdealChannelBank:
    r"""One law (6) per channel with the slave's exact ``F_i`` cancelled: a reference.

    Parameters
    ----------
    master
        The master (its dimension, structure and order are checked against the slave's).
    plant
        A ``"channels"`` slave providing ``unknown(t, x, x_delayed)`` (one entry per channel),
        ``delays`` and ``x0`` (e.g. :class:`fracsync.systems.LiuSlave`).
    config
        The per-channel law (``feedback.K`` of length 1); ``estimator.enabled`` is switched
        off, ``channel`` and ``state_dim`` are filled in.

    Notes
    -----
    ``F`` is evaluated on the measured states, with their delayed values kept in a
    :class:`~fracsync.fde.delay.DelayBuffer` (the plant's delays, constant history
    ``plant.x0``), as :class:`~fracsync.control.IdealEstimator` does; ``u_fhat`` logs ``-F``.
    Calls must come once per sample, in order.
    """

    def __init__(self, master: Any, plant: Any, config: ControllerConfig) -> None:
        self._unknown = TrueUnknown(plant, config.dt)
        if getattr(plant, "structure", None) != "channels":
            raise ValueError("IdealChannelBank needs a 'channels' plant; use IdealEstimator")
        self.config = config.replace(estimator={"enabled": False})
        self.bank = channel_bank(master, plant, self.config)
        self.reset()

    def reset(self) -> None:
        """Back to the initial state (every channel's law, the buffer of delayed states)."""
        self.bank.reset()
        self._unknown.reset()

    @property
    def timings(self) -> dict[str, float]:
        return self.bank.timings

    def step(self, t: float, x: Any, y: Any, dqy: Any) -> list[ControlOutput]:
        """Every channel's input with ``F`` cancelled exactly; ``u_fhat`` is ``-F_i``."""
        xa = np.asarray(x, dtype=np.float64).reshape(-1)
        F = self._unknown(t, xa)
        outs = []
        for i, c in enumerate(self.bank.controllers):
            out = c.step(t, xa, y, dqy, f_known=float(F[i]))
            outs.append(out._replace(u_fhat=-float(F[i])))
        return outs

    def __call__(self, t: float, x: Any, y: Any, dqy: Any) -> tuple[Array, dict[str, Array]]:
        return stack_outputs(self.step(t, x, y, dqy))
