"""Small argument checks with messages that name the argument."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "MEMORY_FRACTION",
    "as_finite_vector",
    "check_allocation",
    "check_order",
    "check_positive_finite",
    "format_bytes",
    "memory_budget",
]


def check_positive_finite(name: str, value: Any) -> float:
    """Return ``value`` as a float, or raise ``ValueError`` if it is not finite and > 0."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def as_finite_vector(name: str, value: Any, size: int | None = None) -> NDArray[np.float64]:
    """Return ``value`` as a finite 1-D float array (of length ``size`` if given)."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a vector of numbers, got {value!r}") from None
    arr = np.atleast_1d(arr)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {arr.shape}")
    if size is not None and arr.shape[0] != size:
        raise ValueError(f"{name} must have length {size}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr!r}")
    return arr


def check_order(order: float | Sequence[float] | NDArray[Any], size: int) -> NDArray[np.float64]:
    """Return the fractional order(s) as an array of length ``size``, each in (0, 1]."""
    arr = np.atleast_1d(np.asarray(order, dtype=np.float64))
    if arr.ndim != 1 or arr.shape[0] not in (1, size):
        raise ValueError(
            f"order must be a float or one value per state ({size}), got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0) or np.any(arr > 1.0):
        raise ValueError(f"order must lie in (0, 1], got {order!r}")
    return np.broadcast_to(arr, (size,)).copy()


#: The share of the machine's memory one request may take before it is refused.
MEMORY_FRACTION = 0.5


def _physical_memory() -> int | None:
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):  # pragma: no cover - not POSIX
        return None


def memory_budget() -> float:
    """Bytes one request may allocate: ``FRACSYNC_MAX_BYTES`` if set (``inf`` lifts the limit),
    else :data:`MEMORY_FRACTION` of the machine's physical memory (no limit if unknown)."""
    env = os.environ.get("FRACSYNC_MAX_BYTES", "").strip()
    if env:
        try:
            value = float(env)
        except ValueError:
            raise ValueError(
                f"FRACSYNC_MAX_BYTES must be a number of bytes (or inf), got {env!r}"
            ) from None
        if not value > 0:
            raise ValueError(f"FRACSYNC_MAX_BYTES must be > 0, got {env!r}")
        return value
    total = _physical_memory()
    return MEMORY_FRACTION * total if total else math.inf


def format_bytes(nbytes: float) -> str:
    """``1.5 GiB``, ``3.2 MiB``, ``512 B``: a size for a message."""
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if nbytes >= scale:
            return f"{nbytes / scale:.3g} {unit}"
    return f"{nbytes:.0f} B"


def check_allocation(nbytes: float, what: str, hints: Sequence[str] = ()) -> None:
    """Refuse a request estimated at ``nbytes`` beyond :func:`memory_budget`, before allocating.

    The message gives the estimate, what it is made of (``what``), the budget, and ways to need
    less (``hints``) or to lift the limit.
    """
    budget = memory_budget()
    if nbytes <= budget:
        return
    ways = "; ".join(hints)
    why = (
        "FRACSYNC_MAX_BYTES"
        if os.environ.get("FRACSYNC_MAX_BYTES", "").strip()
        else f"{MEMORY_FRACTION:.0%} of this machine's memory"
    )
    raise MemoryError(
        f"this request needs about {format_bytes(nbytes)} ({what}), more than the "
        f"{format_bytes(budget)} allowed ({why})"
        + (f"; to need less: {ways}" if ways else "")
        + "; to allow it, set FRACSYNC_MAX_BYTES (bytes, or inf)"
    )
