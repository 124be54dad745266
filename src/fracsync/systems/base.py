"""Common pieces of the plant and master models: protocols and the generic forms.

Two structures occur in the paper:

``"chain"``
    The chain of integrators of eqs. (3)/(4): ``D^q x_i = x_{i+1}`` for ``i < n`` and only the
    last state carries the nonlinearity, the disturbance and the (scalar) input.
``"channels"``
    One input per state, as in Example 2 (eqs. 52/53): ``D^q x_i = F_i(x, x_delayed) + d_i + u_i``.
    Each channel is then controlled as a chain of length one.

All models are frozen dataclasses deriving from :class:`~fracsync.systems._model.Model`,
which checks and normalises every field by its name (no model writes a ``__post_init__``).
``rhs(t, x, x_delayed, u)`` follows the convention of
:class:`fracsync.fde.FractionalStepper`: ``x`` has shape ``(dim,)`` and ``x_delayed`` shape
``(len(delays), dim)`` with row ``k`` equal to ``x(t - delays[k])``.

``compiled_rhs()`` returns the model's right-hand side as a
:class:`~fracsync.fde.CompiledRhs` that the stepper runs in one compiled call per step, or
``None``. The generic forms have one when numba is installed and every function they were
given (``f``/``g``/``F`` and the optional ``d`` and ``known_part``) is a ``numba.njit``
function of the same arguments (``F`` and ``d`` of the channel forms returning arrays); it is
compiled once per process (about a second), not cached on disk.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from .._jit import jit_available
from ..fde.compiled import CompiledRhs, single_rhs
from ._model import Model

__all__ = [
    "ChainMaster",
    "ChainSlave",
    "ChannelMaster",
    "ChannelSlave",
    "Master",
    "Slave",
    "System",
    "master_derivative",
]

Array = NDArray[np.float64]
Structure = Literal["chain", "channels"]


@runtime_checkable
class System(Protocol):
    """What the simulator needs from any model (master or slave)."""

    @property
    def order(self) -> float: ...
    @property
    def delays(self) -> tuple[Any, ...]: ...
    @property
    def dim(self) -> int: ...
    @property
    def x0(self) -> tuple[float, ...]: ...
    @property
    def structure(self) -> Structure: ...
    def rhs(self, t: float, x: Array, x_delayed: Array, u: Any = None) -> Array: ...


@runtime_checkable
class Master(System, Protocol):
    """A master (drive) system: no input; may carry its own disturbance."""

    def disturbance(self, t: float) -> Array: ...


@runtime_checkable
class Slave(System, Protocol):
    """A controlled slave: ``rhs`` takes the input ``u`` of length :attr:`n_inputs`.

    Its controlled equations read ``D^q x_c = known + unknown + disturbance + u`` where ``x_c``
    is the last state (``"chain"``) or every state (``"channels"``).
    """

    @property
    def n_inputs(self) -> int: ...
    def unknown(self, t: float, x: Array, x_delayed: Array) -> Array: ...
    def known(self, t: float, x: Array, x_delayed: Array) -> Array: ...
    def disturbance(self, t: float) -> Array: ...


# -- inputs -----------------------------------------------------------------------------------
def _input_scalar(u: Any) -> float:
    """A scalar input from ``None`` (uncontrolled), a number or a length-1 array."""
    if u is None:
        return 0.0
    if isinstance(u, float):
        return u
    arr = np.asarray(u, dtype=np.float64)
    if arr.size != 1:
        raise ValueError(f"u must be a scalar (one input), got shape {arr.shape}")
    return float(arr.reshape(()))


def _input_vector(u: Any, n: int) -> Array | float:
    if u is None:
        return 0.0
    arr = np.asarray(u, dtype=np.float64)
    if arr.shape not in ((n,), (), (1,)):
        raise ValueError(f"u must have shape ({n},), got {arr.shape}")
    return arr


def _chain_rhs(x: Array, top: float) -> Array:
    dx = np.empty(x.shape[0])
    dx[:-1] = x[1:]
    dx[-1] = top
    return dx


def _zero(t: float) -> float:
    return 0.0


def _numba_parts(*fns: Any) -> bool:
    """Whether every given function (``None`` for an absent part) is a numba function."""
    return all(fn is None or (hasattr(fn, "py_func") and hasattr(fn, "signatures")) for fn in fns)


def _compiled_form(
    model: Any,
    structure: Structure,
    fn: Callable[..., Any],
    dim: int,
    *,
    takes_input: bool,
    d: Callable[..., Any] | None = None,
    known: Callable[..., Any] | None = None,
) -> CompiledRhs | None:
    """A generic form's compiled rhs, if numba is on and its functions are numba functions."""
    if not (jit_available() and _numba_parts(fn, d, known)):
        return None
    from ._equations import chain_kernel, channel_kernel

    make = chain_kernel if structure == "chain" else channel_kernel
    kernel = make(fn, dim, len(model.delays), takes_input=takes_input, d=d, known=known)
    return single_rhs(model.rhs, kernel, (), takes_input=takes_input)


# -- the helper the control law needs -------------------------------------------------------
def master_derivative(
    master: Master, t: float, y: Array, y_delayed: Array, *, include_disturbance: bool = True
) -> Array:
    r"""The master's Caputo derivative of the controlled coordinates, used by the law (6).

    For a ``"chain"`` master (eq. 3) this is ``D^q y_n = g(y, y(t - tau_1), ...)`` (shape
    ``(1,)``) evaluated on the master's own state; for a ``"channels"`` master it is the whole
    right-hand side (shape ``(dim,)``), one entry per channel.

    Parameters
    ----------
    master
        The master system.
    t, y, y_delayed
        Time, state ``(dim,)`` and delayed states ``(len(delays), dim)`` of the master.
    include_disturbance
        Whether to include the master's own disturbance (Example 2's ``d^m``); the true
        ``D^q y`` includes it.
    """
    y = np.asarray(y, dtype=np.float64)
    dy = np.asarray(master.rhs(t, y, np.asarray(y_delayed, dtype=np.float64), None))
    if not include_disturbance:
        dist = np.asarray(master.disturbance(t), dtype=np.float64)
        if master.structure == "chain":
            dy = dy.copy()
            dy[-1] -= float(dist.reshape(-1)[0])
        else:
            dy = dy - dist
    return dy[-1:].copy() if master.structure == "chain" else np.array(dy, dtype=np.float64)


# -- generic forms -----------------------------------------------------------------------------
@dataclass(frozen=True)
class ChainMaster(Model):
    r"""A chain-of-integrators master, eq. (3).

    ``D^q y_i = y_{i+1}`` for ``i < n`` and ``D^q y_n = g(t, y, y_delayed)``.

    Parameters
    ----------
    g
        ``g(t, y, y_delayed) -> float`` (the paper writes ``g(y, y(t - tau_1), ...)``; ``t`` is
        passed for forced systems such as Duffing-Holmes).
    n
        Number of states.
    order
        Caputo order ``q`` in (0, 1].
    delays
        The delays ``tau_k`` (row ``k`` of ``y_delayed`` is ``y(t - tau_k)``): floats, or
        :class:`~fracsync.fde.TimeVaryingDelay` for a time-varying delay.
    x0
        Initial state (defaults to zeros).
    d
        Optional disturbance ``d(t) -> float`` added to the last equation.
    state_names
        Labels of the states (default ``x1 .. xn``): the columns of
        :meth:`fracsync.sim.Result.to_dataframe` and the axes of its plots.
    """

    g: Callable[[float, Array, Array], float]
    n: int = 2
    order: float = 0.98
    delays: tuple[float, ...] = ()
    x0: tuple[float, ...] | None = None
    d: Callable[[float], float] | None = None
    state_names: tuple[str, ...] | None = None

    functions: ClassVar[tuple[str, ...]] = ("g",)
    optional: ClassVar[tuple[str, ...]] = ("d",)
    structure: ClassVar[Structure] = "chain"

    @property
    def dim(self) -> int:
        return self.n

    def disturbance(self, t: float) -> Array:
        return np.array([0.0 if self.d is None else float(self.d(t))])

    def rhs(self, t: float, x: Array, x_delayed: Array, u: Any = None) -> Array:
        top = float(self.g(t, x, x_delayed))
        if self.d is not None:
            top += float(self.d(t))
        return _chain_rhs(x, top)

    def compiled_rhs(self) -> CompiledRhs | None:
        """:meth:`rhs` compiled, if ``g`` (and ``d``) are numba functions, else ``None``."""
        return _compiled_form(self, "chain", self.g, self.n, takes_input=False, d=self.d)


@dataclass(frozen=True)
class ChainSlave(Model):
    r"""A chain-of-integrators slave, eq. (4).

    ``D^q x_i = x_{i+1}`` for ``i < n`` and
    ``D^q x_n = known(t, x, x_d) + f(t, x, x_d) + d(t) + u``.

    Parameters
    ----------
    f
        The unknown function ``f(t, x, x_delayed) -> float`` (what the network estimates).
    n, order, delays, x0
        As for :class:`ChainMaster`.
    d
        Disturbance ``d(t) -> float`` (default none).
    known_part
        An optional known part ``known(t, x, x_delayed) -> float`` that a controller may cancel
        exactly; the paper has none (everything is in ``f``).
    state_names, input_names
        Labels of the states (default ``x1 .. xn``) and of the input (default ``u1``).
    """

    f: Callable[[float, Array, Array], float]
    n: int = 2
    order: float = 0.98
    delays: tuple[float, ...] = ()
    x0: tuple[float, ...] | None = None
    d: Callable[[float], float] | None = None
    known_part: Callable[[float, Array, Array], float] | None = None
    state_names: tuple[str, ...] | None = None
    input_names: tuple[str, ...] | None = None

    functions: ClassVar[tuple[str, ...]] = ("f",)
    optional: ClassVar[tuple[str, ...]] = ("d", "known_part")
    structure: ClassVar[Structure] = "chain"
    n_inputs: ClassVar[int] = 1

    @property
    def dim(self) -> int:
        return self.n

    def unknown(self, t: float, x: Array, x_delayed: Array) -> Array:
        """``f(t, x, x_delayed)`` as a length-1 array."""
        return np.array([float(self.f(t, x, x_delayed))])

    def known(self, t: float, x: Array, x_delayed: Array) -> Array:
        """The known part (zeros if none was given)."""
        return np.array(
            [0.0 if self.known_part is None else float(self.known_part(t, x, x_delayed))]
        )

    def disturbance(self, t: float) -> Array:
        return np.array([0.0 if self.d is None else float(self.d(t))])

    def rhs(self, t: float, x: Array, x_delayed: Array, u: Any = None) -> Array:
        top = float(self.f(t, x, x_delayed)) + _input_scalar(u)
        if self.d is not None:
            top += float(self.d(t))
        if self.known_part is not None:
            top += float(self.known_part(t, x, x_delayed))
        return _chain_rhs(x, top)

    def compiled_rhs(self) -> CompiledRhs | None:
        """:meth:`rhs` compiled, if ``f`` (``d``, ``known_part``) are numba functions."""
        return _compiled_form(
            self, "chain", self.f, self.n, takes_input=True, d=self.d, known=self.known_part
        )


@dataclass(frozen=True)
class ChannelMaster(Model):
    r"""A master with one equation per channel: ``D^q y = F(t, y, y_delayed) + d(t)``.

    Parameters
    ----------
    F
        ``F(t, y, y_delayed) -> array (dim,)``.
    dim
        Number of states.
    order, delays, x0
        As for :class:`ChainMaster`.
    d
        Optional disturbance ``d(t) -> array (dim,)``.
    state_names
        Labels of the states (default ``x1 .. xn``).
    """

    F: Callable[[float, Array, Array], Any]
    dim: int = 3
    order: float = 0.92
    delays: tuple[float, ...] = ()
    x0: tuple[float, ...] | None = None
    d: Callable[[float], Any] | None = None
    state_names: tuple[str, ...] | None = None

    functions: ClassVar[tuple[str, ...]] = ("F",)
    optional: ClassVar[tuple[str, ...]] = ("d",)
    structure: ClassVar[Structure] = "channels"

    def disturbance(self, t: float) -> Array:
        if self.d is None:
            return np.zeros(self.dim)
        return np.asarray(self.d(t), dtype=np.float64).reshape(self.dim)

    def rhs(self, t: float, x: Array, x_delayed: Array, u: Any = None) -> Array:
        out = np.asarray(self.F(t, x, x_delayed), dtype=np.float64).reshape(self.dim)
        if self.d is not None:
            out = out + self.disturbance(t)
        return out

    def compiled_rhs(self) -> CompiledRhs | None:
        """:meth:`rhs` compiled, if ``F`` (and ``d``) are numba functions, else ``None``."""
        return _compiled_form(self, "channels", self.F, self.dim, takes_input=False, d=self.d)


@dataclass(frozen=True)
class ChannelSlave(Model):
    r"""A slave with one input per channel: ``D^q x = known + F(t, x, x_d) + d(t) + u``.

    Parameters
    ----------
    F
        The unknown part ``F(t, x, x_delayed) -> array (dim,)``.
    dim, order, delays, x0
        As for :class:`ChannelMaster`.
    d
        Optional disturbance ``d(t) -> array (dim,)``.
    known_part
        Optional known part ``known(t, x, x_delayed) -> array (dim,)``.
    state_names, input_names
        Labels of the states (default ``x1 .. xn``) and inputs (default ``u1 .. un``).
    """

    F: Callable[[float, Array, Array], Any]
    dim: int = 3
    order: float = 0.92
    delays: tuple[float, ...] = ()
    x0: tuple[float, ...] | None = None
    d: Callable[[float], Any] | None = None
    known_part: Callable[[float, Array, Array], Any] | None = None
    state_names: tuple[str, ...] | None = None
    input_names: tuple[str, ...] | None = None

    functions: ClassVar[tuple[str, ...]] = ("F",)
    optional: ClassVar[tuple[str, ...]] = ("d", "known_part")
    structure: ClassVar[Structure] = "channels"

    @property
    def n_inputs(self) -> int:
        return self.dim

    def unknown(self, t: float, x: Array, x_delayed: Array) -> Array:
        return np.asarray(self.F(t, x, x_delayed), dtype=np.float64).reshape(self.dim)

    def known(self, t: float, x: Array, x_delayed: Array) -> Array:
        if self.known_part is None:
            return np.zeros(self.dim)
        return np.asarray(self.known_part(t, x, x_delayed), dtype=np.float64).reshape(self.dim)

    def disturbance(self, t: float) -> Array:
        if self.d is None:
            return np.zeros(self.dim)
        return np.asarray(self.d(t), dtype=np.float64).reshape(self.dim)

    def rhs(self, t: float, x: Array, x_delayed: Array, u: Any = None) -> Array:
        out = self.unknown(t, x, x_delayed) + _input_vector(u, self.dim)
        if self.d is not None:
            out = out + self.disturbance(t)
        if self.known_part is not None:
            out = out + self.known(t, x, x_delayed)
        return out

    def compiled_rhs(self) -> CompiledRhs | None:
        """:meth:`rhs` compiled, if ``F`` (``d``, ``known_part``) are numba functions."""
        return _compiled_form(
            self, "channels", self.F, self.dim, takes_input=True, d=self.d, known=self.known_part
        )
