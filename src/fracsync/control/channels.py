"""Per-channel plants (Example 2): one law (6) per state, called as one controller.

A ``"channels"`` slave has one input per state, ``D^q x_i = F_i + d_i + u_i``; each channel gets
its own :class:`~fracsync.control.SynchronizingController` (``channel = i``, ``K`` of length
1, the estimator fed the whole slave state). :func:`channel_bank` builds them from one config
after :func:`~fracsync.control.compat.check_compatible`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .compat import check_compatible
from .config import ControllerConfig
from .synchronizing import ControlOutput, SynchronizingController

__all__ = ["ChannelBank", "channel_bank", "stack_outputs"]

Array = NDArray[np.float64]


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

    def check_plant(self, plant: Any, *, master: Any = None) -> None:
        """Each channel's :meth:`SynchronizingController.check_plant`."""
        for ctrl in self.controllers:
            ctrl.check_plant(plant, master=master)

    def reset(self) -> None:
        for c in self.controllers:
            c.reset()

    def applied(self, u: Any) -> None:
        """The inputs the plant was given, one per channel (:meth:`SynchronizingController.
        applied`)."""
        ua = np.asarray(u, dtype=np.float64).reshape(-1)
        for c, ui in zip(self.controllers, ua, strict=True):
            c.applied(float(ui))

    def step(self, t: float, x: Any, y: Any, dqy: Any) -> list[ControlOutput]:
        return [c.step(t, x, y, dqy) for c in self.controllers]

    def __call__(self, t: float, x: Any, y: Any, dqy: Any) -> tuple[Array, dict[str, Array]]:
        return stack_outputs(self.step(t, x, y, dqy))


def stack_outputs(outs: Sequence[ControlOutput]) -> tuple[Array, dict[str, Array]]:
    """The channels' outputs as one controller's: ``u`` and each logged part, one entry per
    channel."""
    u = np.array([o.u for o in outs])
    names = ("u_fhat", "u_fb", "u_c", "u_p")
    parts = {name: np.array([getattr(o, name) for o in outs]) for name in names}
    return u, parts


def channel_bank(master: Any, slave: Any, config: ControllerConfig) -> ChannelBank:
    """One controller per channel of a ``"channels"`` pair (Example 2), from one config.

    ``config.feedback.K`` must have length 1; ``channel`` and ``state_dim`` are filled in.
    """
    ctrls = []
    for i in range(slave.dim):
        cfg = config.replace(channel=i, state_dim=slave.dim)
        check_compatible(master, slave, cfg)
        ctrls.append(SynchronizingController(cfg))
    return ChannelBank(ctrls)
