"""The ideal-estimator reference for per-channel plants (Example 2).

:class:`~fracsync.control.IdealEstimator` puts the chain-form slave's exact unknown ``f`` in
place of ``f_hat`` in the law (6). :class:`IdealChannelBank` does the same for a slave with one
input per state (``structure = "channels"``): channel ``i`` gets
``u_i = -F_i(t, x, x(t - tau)) - k e_i + D^q y_i + u_c,i + u_p,i``. It knows exactly what the
hybrid projective synchronization baseline of Example 2 knows (the slave's equations, not its
disturbances), which makes the two comparable on equal knowledge.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .synchronizing import ControllerConfig, ControlOutput, TrueUnknown, channel_bank

__all__ = ["IdealChannelBank"]

Array = NDArray[np.float64]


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
        outs = self.step(t, x, y, dqy)
        u = np.array([o.u for o in outs])
        parts = {
            name: np.array([getattr(o, name) for o in outs])
            for name in ("u_fhat", "u_fb", "u_c", "u_p")
        }
        return u, parts
