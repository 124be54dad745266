"""Plant and master models as small frozen dataclasses, and a catalogue by name.

Every model has ``rhs(t, x, x_delayed, u) -> dx`` (``x_delayed[k] = x(t - delays[k])``,
``u = None`` for masters), ``order``, ``delays``, ``dim``, ``x0`` and ``structure``
(``"chain"`` for eqs. 3/4, ``"channels"`` for one input per state as in Example 2). Slaves also
expose ``unknown``, ``known`` and ``disturbance``; :func:`master_derivative` gives the master's
``D^q y_n`` used by the control law (6).

This layer imports nothing from the rest of fracsync but the numerics it may need.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

_EXPORTS = {
    "ChainMaster": ".base",
    "ChainSlave": ".base",
    "ChannelMaster": ".base",
    "ChannelSlave": ".base",
    "Master": ".base",
    "Slave": ".base",
    "System": ".base",
    "master_derivative": ".base",
    "get_system": ".catalogue",
    "list_systems": ".catalogue",
    "DuffingMaster": ".duffing",
    "DuffingSlave": ".duffing",
    "eha_plant": ".eha_factory",
    "is_system_factory": ".named",
    "model_problem": ".named",
    "system_factory": ".named",
    "LiuSlave": ".example2",
    "WangMaster": ".example2",
}
__all__ = [
    "ChainMaster",
    "ChainSlave",
    "ChannelMaster",
    "ChannelSlave",
    "DuffingMaster",
    "DuffingSlave",
    "LiuSlave",
    "Master",
    "Slave",
    "System",
    "WangMaster",
    "eha_plant",
    "get_system",
    "is_system_factory",
    "list_systems",
    "master_derivative",
    "model_problem",
    "system_factory",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:
    from .base import (
        ChainMaster,
        ChainSlave,
        ChannelMaster,
        ChannelSlave,
        Master,
        Slave,
        System,
        master_derivative,
    )
    from .catalogue import get_system, list_systems
    from .duffing import DuffingMaster, DuffingSlave
    from .eha_factory import eha_plant
    from .example2 import LiuSlave, WangMaster
    from .named import is_system_factory, model_problem, system_factory
