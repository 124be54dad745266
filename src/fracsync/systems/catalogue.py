"""Systems by name: ``get_system("duffing_master", tau=0.01)``, ``list_systems()``."""

from __future__ import annotations

import dataclasses
import importlib
from typing import Any

__all__ = ["get_system", "list_systems"]

#: ``name: (module, class, description)``; a class is imported when it is first built, so
#: listing the catalogue (``fracsync list``) imports no model.
_CATALOGUE: dict[str, tuple[str, str, str]] = {
    "duffing_master": (
        ".duffing",
        "DuffingMaster",
        "Duffing-Holmes time-delay master, eq. (46), Example 1",
    ),
    "duffing_slave": (
        ".duffing",
        "DuffingSlave",
        "Duffing-Holmes time-delay slave, eq. (47), Example 1",
    ),
    "example2_master": (".example2", "WangMaster", "time-delay master of Example 2, eq. (52)"),
    "liu_slave": (
        ".example2",
        "LiuSlave",
        "Liu fractional-order time-delay slave, eq. (53), Example 2",
    ),
    "chain_master": (".base", "ChainMaster", "chain-of-integrators master, eq. (3); needs g"),
    "chain_slave": (".base", "ChainSlave", "chain-of-integrators slave, eq. (4); needs f"),
    "channel_master": (".base", "ChannelMaster", "one equation per channel; needs F"),
    "channel_slave": (".base", "ChannelSlave", "one input per channel; needs F"),
}


def list_systems() -> dict[str, str]:
    """The catalogue: ``{name: one-line description}``, sorted by name."""
    return {name: _CATALOGUE[name][2] for name in sorted(_CATALOGUE)}


def get_system(name: str, **overrides: Any) -> Any:
    """Build the system called ``name``, with any of its parameters overridden.

    Parameters
    ----------
    name
        One of :func:`list_systems`.
    **overrides
        Dataclass fields of that system (e.g. ``tau=0.01``, ``order=0.9``, ``x0=(0, 1)``).

    Raises
    ------
    ValueError
        For an unknown name or parameter (the message lists the valid ones), or an invalid
        value.

    Examples
    --------
    >>> get_system("duffing_master", tau=0.005).delays
    (0.005,)
    """
    try:
        module, attr, _ = _CATALOGUE[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown system {name!r}; available: {', '.join(sorted(_CATALOGUE))}"
        ) from None
    cls = getattr(importlib.import_module(module, __package__), attr)
    valid = [f.name for f in dataclasses.fields(cls) if f.init]
    unknown = sorted(set(overrides) - set(valid))
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {', '.join(map(repr, unknown))} for system {name!r}; "
            f"valid: {', '.join(valid)}"
        )
    try:
        return cls(**overrides)
    except TypeError as exc:  # a required callable (g, f, F) is missing
        raise ValueError(f"system {name!r}: {exc}") from None
