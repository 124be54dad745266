"""Whether a master, a slave and a controller configuration fit together (eqs. 3-5).

Checked by :meth:`~fracsync.control.SynchronizingController.check_plant` and by
:func:`~fracsync.control.channel_bank` before a loop runs: the dimensions, the structures
(``"chain"`` or ``"channels"``), ``len(K)``, ``state_dim``, ``channel`` and the orders.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .config import ConfigFieldError, ControllerConfig

__all__ = ["check_compatible"]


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
            raise ConfigFieldError(
                "channel", "must be None for a chain-of-integrators slave (unset it)"
            )
        if config.n != slave.dim:
            raise ConfigFieldError(
                "feedback.K", f"has {config.n} gains but the slave has {slave.dim} states"
            )
    elif config.channel is None:
        raise ConfigFieldError("channel", "is needed for a per-channel slave (see channel_bank)")
    if config.state_dim != slave.dim:
        raise ConfigFieldError(
            "state_dim", f"({config.state_dim}) must equal the slave's dimension ({slave.dim})"
        )
    qs = {float(np.atleast_1d(master.order)[0]), float(np.atleast_1d(slave.order)[0])}
    q = config.feedback.order
    if len(qs) != 1 or abs(next(iter(qs)) - q) > 1e-12:
        raise ConfigFieldError(
            "feedback.order",
            f"({q}) must equal the orders of master ({master.order}) and slave ({slave.order})",
        )
