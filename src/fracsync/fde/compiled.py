r"""Right-hand sides the stepper can call from compiled code (with numba).

A :class:`FractionalStepper` given a plain Python ``rhs`` calls it from Python three times
per step; with numba installed the work around those calls is compiled, but each call still
costs the interpreter's microseconds. Given a :class:`CompiledRhs` instead, the whole step
-- the predictor, the rhs at the predictor, the corrector, the rhs at the corrected state,
the divergence check and the bookkeeping of the delays and the memory -- is one compiled
call (:func:`fracsync.fde._step_kernels.step`); only the memory's lag sums stay with numpy's
BLAS product, so the compiled step gives the numpy path's trajectory **bit for bit** when the
compiled rhs computes what its Python reference computes.

A :class:`CompiledRhs` is both:

* a Python callable ``rhs(t, y, y_delayed, u)`` (its :attr:`~CompiledRhs.python`
  reference), which the numpy path (``use_jit=False``, ``FRACSYNC_JIT=0``, no numba) calls
  as it calls any rhs; and
* one or more :class:`RhsBlock`\ s, each a compiled function of the C signature

  .. code-block:: c

      void rhs(double t, double *x, double *x_delayed, double *u, double *params, double *dx)

  that reads ``x`` (``dim`` values), ``x_delayed`` (``n_delays`` rows of ``dim``, row-major),
  ``u`` (``n_inputs`` values) and ``params`` (``n_params`` values) and writes ``dx``
  (``dim`` values). A block covers the states ``offset .. offset + dim - 1`` and the delay
  rows ``delay_offset ..`` of the stepper's state, so that a plant and its master are
  integrated in one stepper from their own kernels (:func:`stack_rhs`).

Make one from a Python function with :func:`compile_rhs`: write
``f(t, x, x_delayed, u, params, dx)`` on arrays (numba compiles it; no Python objects, no
exceptions), and give its sizes and its parameters. The systems of :mod:`fracsync.systems`
provide theirs through ``compiled_rhs()``; :func:`fracsync.sim.simulate` uses them.

Compiled right-hand sides must not raise: the compiled step cannot report a Python
exception. A non-finite value is fine: the step then raises
:class:`~fracsync.SimulationDiverged` like the numpy path.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._jit import compile_ended, compile_lock, compile_started, jit_available
from .._validation import check_positive_int, finite_tuple

__all__ = ["CompiledRhs", "RhsBlock", "RhsKernel", "compile_rhs", "stack_rhs"]

Array = NDArray[np.float64]


def _c_signature() -> Any:
    """The numba signature of a block's C function."""
    from numba import types

    ptr = types.CPointer(types.float64)
    return types.void(types.float64, ptr, ptr, ptr, ptr, ptr)


class RhsKernel:
    """A C function of the block signature, compiled on first use.

    Parameters
    ----------
    source
        A Python function of the C signature ``(t, x, x_delayed, u, params, dx)`` whose array
        arguments are pointers (it reads them through ``numba.carray``), or ``None`` if
        ``build`` makes the C function.
    dim, n_delays, n_inputs, n_params
        The sizes the function reads and writes.
    cache
        Cache the machine code on disk (only for a module-level ``source``; a function made
        at run time, as :func:`compile_rhs` makes, is compiled once per process).
    build
        Alternatively, a function returning the compiled ``numba.cfunc`` object.

    Attributes
    ----------
    name
        For messages.
    """

    def __init__(
        self,
        source: Callable[..., None] | None,
        *,
        dim: int,
        n_delays: int,
        n_inputs: int,
        n_params: int,
        cache: bool = True,
        build: Callable[[], Any] | None = None,
        name: str | None = None,
    ) -> None:
        if (source is None) == (build is None):
            raise ValueError("give exactly one of source= and build=")
        self.source = source
        self.dim = check_positive_int("dim", dim)
        self.n_delays = check_positive_int("n_delays", n_delays, minimum=0)
        self.n_inputs = check_positive_int("n_inputs", n_inputs, minimum=0)
        self.n_params = check_positive_int("n_params", n_params, minimum=0)
        self.cache = bool(cache)
        self._build = build
        self._cfunc: Any = None
        fn = source if source is not None else build
        self.name = name or getattr(fn, "__qualname__", repr(fn))

    def __repr__(self) -> str:
        return f"RhsKernel({self.name}, dim={self.dim}, n_delays={self.n_delays})"

    def __getstate__(self) -> dict[str, Any]:
        # The machine code is per process: a copy compiles (or loads) its own.
        return {k: v for k, v in self.__dict__.items() if k != "_cfunc"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._cfunc = None

    def cfunc(self) -> Any:
        """The compiled ``numba.cfunc`` (compiled, or loaded from the cache, on first call)."""
        if self._cfunc is None:
            if not jit_available():
                raise RuntimeError(f"{self.name}: compiling an rhs kernel needs numba")
            with compile_lock():  # another process may be compiling it: wait, then load it
                cold = self.cache and not self.is_cached()
                if cold:  # (a kernel made at run time compiles in about a second)
                    compile_started()
                try:
                    if self._build is not None:
                        self._cfunc = self._build()
                    else:
                        from numba import cfunc

                        self._cfunc = cfunc(_c_signature(), cache=self.cache)(self.source)
                finally:
                    if cold:
                        compile_ended()
        return self._cfunc

    @property
    def address(self) -> int:
        """The address of the compiled C function (valid while this object lives)."""
        return int(self.cfunc().address)

    def is_cached(self) -> bool:
        """Whether the machine code is compiled or will load from numba's cache."""
        if self._cfunc is not None:
            return True
        if not self.cache or self.source is None:
            return False
        try:
            from numba.core.caching import FunctionCache

            return bool(FunctionCache(self.source)._cache_file._load_index())
        except Exception:  # another numba version: say nothing rather than something wrong
            return True


@dataclass(frozen=True)
class RhsBlock:
    """One compiled block of a :class:`CompiledRhs`: a kernel and where it sits in the state.

    Attributes
    ----------
    kernel
        The C function.
    params
        Its parameters (read-only float64, length ``kernel.n_params``).
    offset
        First state of the block in the stepper's state vector.
    delay_offset
        First delay row of the block in the stepper's delayed states.
    takes_input
        Whether the block reads ``u`` (a master's does not).
    """

    kernel: RhsKernel
    params: Array
    offset: int = 0
    delay_offset: int = 0
    takes_input: bool = True

    @property
    def dim(self) -> int:
        return self.kernel.dim

    @property
    def n_delays(self) -> int:
        return self.kernel.n_delays


class CompiledRhs:
    """A right-hand side with a compiled form, callable as its Python reference.

    Parameters
    ----------
    python
        The reference ``rhs(t, y, y_delayed, u) -> dy``, called by the numpy path; for the
        bitwise agreement of the two paths it must compute what the blocks compute.
    blocks
        The compiled blocks; together they cover the states ``0 .. dim - 1`` once.
    dim, n_delays
        Number of states and of delays of the whole right-hand side.

    Attributes
    ----------
    n_inputs
        Number of input values the blocks read (the largest over the blocks that take one).
    """

    def __init__(
        self,
        python: Callable[[float, Array, Array, Any], Any],
        blocks: Sequence[RhsBlock],
        *,
        dim: int,
        n_delays: int,
    ) -> None:
        if not callable(python):
            raise ValueError(f"python must be callable, got {python!r}")
        self.python = python
        self.blocks = tuple(blocks)
        self.dim = check_positive_int("dim", dim)
        self.n_delays = check_positive_int("n_delays", n_delays, minimum=0)
        if not self.blocks:
            raise ValueError("a CompiledRhs needs at least one block")
        covered = np.zeros(self.dim, dtype=int)
        for k, b in enumerate(self.blocks):
            if not isinstance(b, RhsBlock):
                raise ValueError(f"blocks[{k}] must be an RhsBlock, got {b!r}")
            if b.offset < 0 or b.offset + b.dim > self.dim:
                raise ValueError(f"blocks[{k}] covers states beyond 0 .. {self.dim - 1}")
            if b.delay_offset < 0 or b.delay_offset + b.n_delays > self.n_delays:
                raise ValueError(f"blocks[{k}] reads delay rows beyond 0 .. {self.n_delays - 1}")
            p = b.params
            if p.dtype != np.float64 or p.shape != (b.kernel.n_params,):
                raise ValueError(
                    f"blocks[{k}].params must be {b.kernel.n_params} float64 values, "
                    f"got {p.dtype} of shape {p.shape}"
                )
            covered[b.offset : b.offset + b.dim] += 1
        if not np.all(covered == 1):
            raise ValueError("the blocks must cover every state exactly once")
        self.n_inputs = max((b.kernel.n_inputs for b in self.blocks if b.takes_input), default=0)

    def __call__(self, t: float, y: Array, y_delayed: Array, u: Any = None) -> Any:
        return self.python(t, y, y_delayed, u)

    def __repr__(self) -> str:
        names = ", ".join(str(b.kernel.name) for b in self.blocks)
        return f"CompiledRhs({names}; dim={self.dim}, n_delays={self.n_delays})"

    def tables(self, scratch: int = 0) -> tuple[NDArray[np.int64], Array]:
        """``(K, P)``: the integer table and the parameters of the fused step's kernel.

        ``K[0]`` is the number of blocks, then eight integers per block from ``K[4]``:
        ``address, offset, dim, delay_offset, n_delays, takes_input, p_start, p_len`` (the
        block's parameters are ``P[p_start : p_start + p_len]``). ``K[1:3]`` and ``P[0]``
        belong to the step (see :func:`fracsync.fde._step_kernels.step`); ``P`` ends with
        ``scratch`` zeros, which start at ``K[3]``. The addresses are this process's: make the
        tables again after a copy.
        """
        K = np.zeros(4 + 8 * len(self.blocks), dtype=np.int64)
        K[0] = len(self.blocks)
        P = [np.zeros(1)]
        start = 1
        for k, b in enumerate(self.blocks):
            row = 4 + 8 * k
            K[row : row + 8] = (
                b.kernel.address,
                b.offset,
                b.dim,
                b.delay_offset,
                b.n_delays,
                int(b.takes_input),
                start,
                b.params.shape[0],
            )
            P.append(b.params)
            start += b.params.shape[0]
        K[3] = start
        P.append(np.zeros(scratch))
        return K, np.concatenate(P)


def _params(params: Any) -> Array:
    p = np.array(finite_tuple("params", params, allow_empty=True), dtype=np.float64)
    p.setflags(write=False)
    return p


def single_rhs(
    python: Callable[[float, Array, Array, Any], Any],
    kernel: RhsKernel,
    params: Any,
    *,
    takes_input: bool = True,
) -> CompiledRhs:
    """A :class:`CompiledRhs` of one block (a system's own right-hand side)."""
    block = RhsBlock(kernel, _params(params), takes_input=takes_input)
    return CompiledRhs(python, [block], dim=kernel.dim, n_delays=kernel.n_delays)


def stack_rhs(
    python: Callable[[float, Array, Array, Any], Any], parts: Sequence[CompiledRhs]
) -> CompiledRhs:
    """Several right-hand sides as one, states and delays concatenated in order.

    Part ``k`` gets the states and the delay rows that follow those of the parts before it
    (``z = [x; y]`` for a plant ``x`` and its master ``y``); every part that takes an input
    reads the same ``u``. ``python`` must be the reference of the stacked system.
    """
    blocks: list[RhsBlock] = []
    off = doff = 0
    for part in parts:
        for b in part.blocks:
            blocks.append(
                RhsBlock(b.kernel, b.params, off + b.offset, doff + b.delay_offset, b.takes_input)
            )
        off += part.dim
        doff += part.n_delays
    return CompiledRhs(python, blocks, dim=off, n_delays=doff)


def compile_rhs(
    func: Callable[..., None],
    *,
    dim: int,
    params: Any = (),
    n_delays: int = 0,
    n_inputs: int = 0,
    python: Callable[[float, Array, Array, Any], Any] | None = None,
) -> CompiledRhs:
    """A :class:`CompiledRhs` from ``func(t, x, x_delayed, u, params, dx)`` written on arrays.

    ``func`` writes ``D^q x`` into ``dx`` (shape ``(dim,)``) from ``x`` (``(dim,)``),
    ``x_delayed`` (``(n_delays, dim)``, row ``k`` is ``x(t - tau_k)``), ``u``
    (``(n_inputs,)``; zeros when the caller passes ``None``) and ``params`` (1-D float64).
    numba compiles it (nopython mode: numbers and arrays only, no exceptions), once per
    process; a plain function or a ``numba.njit`` one are both accepted.

    Parameters
    ----------
    func
        The right-hand side.
    dim, n_delays, n_inputs
        Its sizes.
    params
        Its parameters, passed as ``params`` (finite floats).
    python
        The Python reference the numpy path calls (default: ``func`` itself run by the
        interpreter on numpy arrays, which agrees with the compiled one to round-off: numba
        computes ``x**2`` as ``x*x`` where the interpreter calls ``pow``).

    Returns
    -------
    CompiledRhs
        For :class:`~fracsync.fde.FractionalStepper`, :func:`~fracsync.fde.solve` or a
        system's ``compiled_rhs()``.

    Examples
    --------
    >>> import math
    >>> from fracsync import solve
    >>> from fracsync.fde import compile_rhs
    >>> def relax(t, x, xd, u, p, dx):
    ...     dx[0] = -p[0] * x[0] + math.cos(t)
    >>> rhs = compile_rhs(relax, dim=1, params=[2.0])
    >>> sol = solve(rhs, 0.9, [1.0], t_final=1.0, dt=1e-2)
    >>> sol.y.shape
    (101, 1)
    """
    if not callable(func):
        raise ValueError(f"func must be callable, got {func!r}")
    p = _params(params)
    d, nd, nu = (
        check_positive_int("dim", dim),
        check_positive_int("n_delays", n_delays, minimum=0),
        check_positive_int("n_inputs", n_inputs, minimum=0),
    )
    py_func = getattr(func, "py_func", func)

    def build() -> Any:
        from numba import carray, cfunc, njit

        inner = func if hasattr(func, "py_func") else njit(cache=False)(func)
        npar = p.shape[0]

        def c_rhs(t: float, x: Any, xd: Any, u: Any, q: Any, dx: Any) -> None:  # pragma: no cover
            inner(
                t, carray(x, d), carray(xd, (nd, d)), carray(u, nu), carray(q, npar),
                carray(dx, d),
            )  # fmt: skip

        return cfunc(_c_signature())(c_rhs)

    kernel = RhsKernel(
        None,
        build=build,
        dim=d,
        n_delays=nd,
        n_inputs=nu,
        n_params=p.shape[0],
        cache=False,
        name=getattr(py_func, "__qualname__", "rhs"),
    )
    if python is None:
        python = _python_reference(py_func, p, d, nu)
    return single_rhs(python, kernel, p, takes_input=nu > 0)


def _python_reference(
    func: Callable[..., None], params: Array, dim: int, n_inputs: int
) -> Callable[[float, Array, Array, Any], Array]:
    """``rhs(t, y, y_delayed, u)`` running ``func`` on arrays in the interpreter."""

    def rhs(t: float, y: Array, y_delayed: Array, u: Any = None) -> Array:
        ua = np.zeros(n_inputs)
        if u is not None and n_inputs:
            ua[:] = u
        dx = np.empty(dim)
        func(t, y, y_delayed, ua, params, dx)
        return dx

    return rhs
