"""Optional compiled kernels: a lazy, switchable front end to numba (the ``fast`` extra).

Every compiled kernel of the library is a plain Python function decorated with :func:`njit`.
numba is a dependency of fracsync wherever it publishes wheels; on an interpreter without
them fracsync installs without it, warns once, and runs the numpy path. With numba importable
and the environment variable
``FRACSYNC_NO_JIT`` unset (or ``0``/empty), :func:`njit` compiles it with
``numba.njit(cache=True, fastmath=False)`` on first call (the machine code is cached next to
the module, so later interpreters only load it) and :func:`jit_available` is ``True``;
otherwise the function is left as it is, and callers keep their numpy path, which stays the
reference.

Which path an object takes is its ``use_jit`` switch: ``True``, ``False``, or ``None`` for
:func:`jit_default` -- the kernels whenever they are available, unless ``FRACSYNC_JIT=0``.
The kernels agree with the numpy path to round-off, not bit for bit: their reductions are
plain left-to-right sums (numpy's are BLAS's) and their ``exp`` is the C library's (numpy's
is its own SIMD one, which differs in the last bit for about 5 % of arguments), and the
predictive controller amplifies one ulp to about 1e-10 in ``u_p`` (``tests/jit`` bounds the
difference by the measured one-ulp spread). The numpy path is the reference; its bitwise
guarantees (the NMPC's fast path equals its general path; RLS equals the textbook update)
hold for ``use_jit=False`` or ``FRACSYNC_JIT=0``.

``fastmath`` is off so that the kernels keep IEEE semantics (no reassociation, no FMA
contraction, NaN and infinities as numpy's).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["jit_available", "jit_default", "njit", "resolve_use_jit"]

F = TypeVar("F", bound=Callable[..., Any])

_NUMBA: Any = None
_CHECKED = False


def _flag(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() not in ("", "0", "false", "no")


def _numba() -> Any:
    """The numba module, or ``None`` when it is missing or disabled (checked once)."""
    global _NUMBA, _CHECKED
    if not _CHECKED:
        _CHECKED = True
        if not _flag("FRACSYNC_NO_JIT"):
            try:
                import numba

                _NUMBA = numba
            except ImportError:  # no numba wheels for this interpreter
                _NUMBA = None
                warnings.warn(
                    "numba is not installed for this interpreter: fracsync runs its numpy "
                    "path (the reference; same numbers to round-off, about 3x slower). "
                    "Set FRACSYNC_NO_JIT=1 to silence this.",
                    RuntimeWarning,
                    stacklevel=3,
                )
    return _NUMBA


def jit_available() -> bool:
    """Whether the kernels are compiled: numba importable and ``FRACSYNC_NO_JIT`` unset."""
    return _numba() is not None


def jit_default() -> bool:
    """What ``use_jit=None`` means: :func:`jit_available`, unless ``FRACSYNC_JIT=0`` (or false)."""
    off = os.environ.get("FRACSYNC_JIT", "").strip().lower() in ("0", "false", "no")
    return not off and jit_available()


def njit(func: F) -> F:
    """``numba.njit(cache=True, fastmath=False)(func)`` if :func:`jit_available`, else ``func``.

    The undecorated function is ``.py_func`` either way (numba sets it; here it is set too).
    """
    nb = _numba()
    if nb is None:
        func.py_func = func  # type: ignore[attr-defined]
        return func
    return nb.njit(cache=True, fastmath=False)(func)


def resolve_use_jit(use_jit: bool | None) -> bool:
    """An object's ``use_jit`` switch: ``None`` means :func:`jit_default`.

    Raises
    ------
    ValueError
        If ``use_jit`` is true but the kernels are not available.
    """
    if use_jit is None:
        return jit_default()
    if use_jit and not jit_available():
        raise ValueError("use_jit=True needs numba (pip install numba) and FRACSYNC_NO_JIT unset")
    return bool(use_jit)
