"""Argument checks for the numerical objects, with one message style.

Every check names the argument, says what was expected and shows what was given,
``"<name> must be <expected>, got <value>"``, and returns the value converted (a float, an
int, a tuple or an array), so that a constructor checks and normalises an argument in one
line. The numerical layers (``fde``, ``systems``, ``sim``, ``viz``, the experiments' objects)
use these; the TOML layer reports :class:`~fracsync.ConfigError` naming the file and key.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Collection, Sequence
from typing import Any, TypeGuard, TypeVar

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "MEMORY_FRACTION",
    "as_finite_vector",
    "check_allocation",
    "check_callable",
    "check_choice",
    "check_finite",
    "check_nonnegative",
    "check_order",
    "check_positive_finite",
    "check_positive_int",
    "check_scalar_order",
    "expected",
    "finite_tuple",
    "format_bytes",
    "is_int",
    "is_real",
    "memory_budget",
    "names_tuple",
]

T = TypeVar("T")


def expected(name: str, what: str, value: Any) -> ValueError:
    """The error ``"<name> must be <what>, got <value!r>"`` (to raise)."""
    return ValueError(f"{name} must be {what}, got {value!r}")


def is_int(value: Any) -> TypeGuard[int]:
    """Whether ``value`` is an integer (a Python or numpy int, not a bool)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def is_real(value: Any) -> bool:
    """Whether ``value`` is a finite real number (not a bool)."""
    return (
        isinstance(value, (int, float, np.integer, np.floating))
        and not isinstance(value, bool)
        and math.isfinite(value)
    )


def _float(name: str, value: Any, what: str) -> float:
    if isinstance(value, bool):
        raise expected(name, what, value)
    try:
        return float(value)
    except (TypeError, ValueError):
        raise expected(name, what, value) from None


def check_finite(name: str, value: Any) -> float:
    """``value`` as a finite float."""
    v = _float(name, value, "a finite number")
    if not math.isfinite(v):
        raise expected(name, "a finite number", value)
    return v


def check_positive_finite(name: str, value: Any) -> float:
    """``value`` as a finite float ``> 0``."""
    v = _float(name, value, "a positive finite number")
    if not math.isfinite(v) or v <= 0.0:
        raise expected(name, "a positive finite number", value)
    return v


def check_nonnegative(name: str, value: Any) -> float:
    """``value`` as a finite float ``>= 0``."""
    v = _float(name, value, "a finite number >= 0")
    if not math.isfinite(v) or v < 0.0:
        raise expected(name, "a finite number >= 0", value)
    return v


def check_positive_int(name: str, value: Any, *, minimum: int = 1) -> int:
    """``value`` as an int ``>= minimum`` (a bool or a float is refused)."""
    if not is_int(value) or value < minimum:
        raise expected(name, f"an integer >= {minimum}", value)
    return int(value)


def check_callable(name: str, value: Any, *, optional: bool = False) -> None:
    """Refuse a ``value`` that is not callable (``None`` passes if ``optional``)."""
    if value is None and optional:
        return
    if not callable(value):
        raise expected(name, "callable", value)


def check_choice(name: str, value: T, choices: Collection[Any]) -> T:
    """``value`` if it is one of ``choices``."""
    if not isinstance(value, str | int | float | type(None)) or value not in choices:
        raise expected(name, "one of " + ", ".join(map(repr, choices)), value)
    return value


def check_scalar_order(value: Any, name: str = "order") -> float:
    """A Caputo order: a number in ``(0, 1]``."""
    q = _float(name, value, "a number in (0, 1]")
    if not (math.isfinite(q) and 0.0 < q <= 1.0):
        raise expected(name, "a number in (0, 1]", value)
    return q


def check_order(
    order: float | Sequence[float] | NDArray[Any], size: int, *, name: str = "order"
) -> NDArray[np.float64]:
    """The Caputo order(s) as an array of length ``size``, each in ``(0, 1]``.

    ``order`` is one number (for every component) or one per component.
    """
    what = "a number in (0, 1]" if np.ndim(order) == 0 else "numbers in (0, 1]"
    try:
        arr = np.atleast_1d(np.asarray(order, dtype=np.float64))
    except (TypeError, ValueError):
        raise expected(name, what, order) from None
    if arr.ndim != 1 or arr.shape[0] not in (1, size):
        raise ValueError(
            f"{name} must be a float or one value per state ({size}), got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0) or np.any(arr > 1.0):
        raise expected(name, what, order)
    return np.broadcast_to(arr, (size,)).copy()


def finite_tuple(
    name: str, value: Any, size: int | None = None, *, allow_empty: bool = False
) -> tuple[float, ...]:
    """``value`` (one number or a sequence) as a tuple of finite floats, of ``size`` if given."""
    what = f"{size} finite numbers" if size is not None else "a sequence of finite numbers"
    if isinstance(value, str | bytes):
        raise expected(name, what, value)
    seq: Any = (value,) if np.ndim(value) == 0 else value
    try:
        out = tuple(float(v) for v in np.asarray(seq, dtype=np.float64).reshape(-1))
    except (TypeError, ValueError):
        raise expected(name, what, value) from None
    if not all(math.isfinite(v) for v in out) or (size is not None and len(out) != size):
        raise expected(name, what, value)
    if not out and not allow_empty:
        raise expected(name, "a non-empty sequence of finite numbers", value)
    return out


def as_finite_vector(name: str, value: Any, size: int | None = None) -> NDArray[np.float64]:
    """``value`` as a finite 1-D float array (of length ``size`` if given)."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise expected(name, "a vector of numbers", value) from None
    arr = np.atleast_1d(arr)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {arr.shape}")
    if size is not None and arr.shape[0] != size:
        raise ValueError(f"{name} must have length {size}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise expected(name, "finite", arr)
    return arr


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


def names_tuple(name: str, value: Any, size: int, default: Callable[[int], str]) -> tuple[str, ...]:
    """``size`` distinct non-empty labels from ``value`` (``None``: ``default(1 .. size)``)."""
    if value is None:
        return tuple(default(i + 1) for i in range(size))
    if isinstance(value, str):
        value = (value,)
    try:
        out = tuple(value)
    except TypeError:
        raise expected(name, f"{size} names", value) from None
    if (
        len(out) != size
        or not all(isinstance(v, str) and v for v in out)
        or len(set(out)) != len(out)
    ):
        raise expected(name, f"{size} distinct non-empty names", value)
    return out
