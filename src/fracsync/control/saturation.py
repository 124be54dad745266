"""An actuator limit for any sampled controller: the same ``|u|`` budget for every method.

A comparison of controllers means something only at an equal control budget: a law that may
use ten times the input of another can make any error smaller. :class:`Saturated` clips the
input a controller asks for to ``[-u_max, u_max]`` (per channel) before it is held over the
sample, whatever the controller is (the law (6), its ideal-estimator reference or a baseline),
and logs what was asked for. The limit belongs to the actuator, and every method meets it the
same way; no controller's law is changed by it (no anti-windup). A controller that estimates
from the applied input (the time-delay estimate of ``estimator.kind = "composite"`` or
``"tde"``) is told what the plant got: if it has a method ``applied(u)``, it is called with the
clipped input after every sample.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Saturated", "check_u_max"]

Array = NDArray[np.float64]


def check_u_max(u_max: Any) -> float | tuple[float, ...]:
    """A bound ``> 0`` (``inf``: none), or one bound per channel; ``ValueError`` otherwise."""
    values = np.atleast_1d(np.asarray(u_max, dtype=object))
    out = []
    for v in values.tolist():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(float(v)):
            raise ValueError(f"u_max must be a positive number or inf, got {u_max!r}")
        if float(v) <= 0.0:
            raise ValueError(f"u_max must be > 0 (inf: no limit), got {u_max!r}")
        out.append(float(v))
    if not out:
        raise ValueError(f"u_max must be a positive number or a list of them, got {u_max!r}")
    return out[0] if np.ndim(u_max) == 0 else tuple(out)


class Saturated:
    """``clip(controller(t, x, y, dqy), -u_max, u_max)``: the input within an actuator limit.

    Parameters
    ----------
    controller
        Any sampled controller of :func:`fracsync.sim.simulate` (``u, parts = c(t, x, y,
        dqy)``, optionally ``reset()`` and ``timings``).
    u_max
        The bound on ``|u_i|``: one number for every channel, or one per channel; ``inf``
        leaves a channel free.

    Notes
    -----
    ``parts`` gains ``u_unsat``, the input the controller asked for (the applied one is the
    result's ``u``), so the share of saturated samples can be read from a result.

    Examples
    --------
    >>> from fracsync.control.saturation import Saturated
    >>> sat = Saturated(lambda t, x, y, dqy: (-870.0, {}), 500.0)
    >>> sat(0.0, [1.0, -1.0], [0.0, 0.0], [0.0, 0.0])
    (-500.0, {'u_unsat': -870.0})
    """

    def __init__(self, controller: Any, u_max: Any) -> None:
        if not callable(controller):
            raise ValueError(f"controller must be callable, got {controller!r}")
        self.controller = controller
        hook = getattr(controller, "applied", None)
        self._applied = hook if callable(hook) else None  # told the clipped input, if it asks
        self.u_max = check_u_max(u_max)
        self._bound = np.asarray(self.u_max, dtype=np.float64)

    def reset(self) -> None:
        """Reset the wrapped controller (if it can be)."""
        reset = getattr(self.controller, "reset", None)
        if callable(reset):
            reset()

    def check_plant(self, plant: Any, *, master: Any = None) -> None:
        """The wrapped controller's :meth:`~fracsync.control.SynchronizingController.
        check_plant`, if it has one."""
        check = getattr(self.controller, "check_plant", None)
        if callable(check):
            check(plant, master=master)

    @property
    def timings(self) -> Mapping[str, float] | None:
        """The wrapped controller's timings, if it keeps any."""
        tm = getattr(self.controller, "timings", None)
        return tm if isinstance(tm, Mapping) else None

    def __call__(self, t: float, x: Any, y: Any, dqy: Any) -> tuple[Any, dict[str, Any]]:
        u, parts = self.controller(t, x, y, dqy)
        out = dict(parts)
        applied = self._applied
        if np.ndim(u) == 0:
            if self._bound.ndim:
                raise ValueError(f"u_max has {self._bound.size} entries but u is a scalar")
            raw = float(u)
            out["u_unsat"] = raw
            clipped = min(max(raw, -float(self._bound)), float(self._bound))
            if applied is not None:
                applied(clipped)
            return clipped, out
        ua = np.asarray(u, dtype=np.float64)
        if self._bound.ndim and self._bound.shape != ua.shape:
            raise ValueError(f"u_max has {self._bound.size} entries but u has shape {ua.shape}")
        out["u_unsat"] = ua.copy()
        uc = np.clip(ua, -self._bound, self._bound)
        if applied is not None:
            applied(uc)
        return uc, out
