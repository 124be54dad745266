"""Optional compiled kernels: a lazy, switchable front end to numba (the ``fast`` extra).

Every compiled kernel of the library is a plain Python function decorated with :func:`njit`.
numba is a dependency of fracsync wherever it publishes wheels; on an interpreter without
them fracsync installs without it, warns once, and runs the numpy path. With numba importable
and the environment variable ``FRACSYNC_NO_JIT`` unset (or ``0``/empty), :func:`njit`
compiles it with ``numba.njit(cache=True, fastmath=False, error_model="numpy")`` on first
call (the machine code is cached next to the module, so later interpreters only load it) and
:func:`jit_available` is ``True``; otherwise the function is left as it is, and callers keep
their numpy path, which stays the reference.

Which path an object takes is its ``use_jit`` switch: ``True``, ``False``, or ``None`` for
:func:`jit_default` -- the kernels whenever they are available, unless ``FRACSYNC_JIT=0``.
The kernels agree with the numpy path to round-off, not bit for bit: their reductions are
plain left-to-right sums (numpy's are BLAS's) and their ``exp`` is the C library's (numpy's
is its own SIMD one, which differs in the last bit for about 5 % of arguments), and the
predictive controller amplifies one ulp to about 1e-10 in ``u_p`` (``tests/jit`` bounds the
difference by fixed tolerances that hold on any CPU). The stepper's kernels, including a
compiled right-hand side (:mod:`fracsync.fde.compiled`), and the EHA's RK4 are the
exception: they do the numpy path's element-wise operations in its order and leave the
reductions to it, and give its numbers bit for bit. The numpy path is the reference; its bitwise
guarantees (the NMPC's fast path equals its general path; RLS equals the textbook update)
hold for ``use_jit=False`` or ``FRACSYNC_JIT=0``.

``fastmath`` is off so that the kernels keep IEEE semantics (no reassociation, no FMA
contraction, NaN and infinities as numpy's). ``error_model="numpy"``: a float division by zero
gives ``inf`` or NaN, as on the numpy path, instead of raising ``ZeroDivisionError``; the
kernels then carry no zero test per division (less code to compile).

**First run.** numba compiles a kernel on its first call and caches the machine code (in
``__pycache__`` next to the module, or under ``NUMBA_CACHE_DIR``); later processes load it in
milliseconds. numba keys a cached kernel on its own source file; fracsync's are also keyed on
every file of the package that holds compiled code (:func:`kernel_files_stamp`), because a
kernel compiles in helpers from other files. When it starts compiling one of fracsync's
kernels (the cache is cold or stale), ``fracsync: compiling kernels (first run on this
machine), cached afterwards`` is printed once to standard error, so that a first run does not
look like a hang, and ``fracsync: kernels compiled in N s`` once, at exit or when a driver
has compiled what its pool needs (:func:`report_compile`; N is the wall time spent compiling).
``FRACSYNC_QUIET_JIT=1`` silences both.

**Compile once per machine.** Processes that start together on a cold cache (a pool's
workers, two commands at once) would each compile the same kernels. Every kernel's compile
step (which first looks in the cache) therefore holds a lock file next to the cache,
``fracsync-compile.lock``: a process that waits for it then finds the kernel compiled by the
other and loads it, so no kernel is compiled twice. Two processes started together may still
share the compiling (one compiles a kernel while the other loads the one before, then takes the
next), and each then announces what it compiled; a pool's workers do not, because their
driver fills the cache first (:func:`fracsync.experiments.warmup.warm_kernels`). Without
``fcntl`` (Windows) or a writable cache folder there is no lock.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import sys
import threading
import time
import warnings
from collections.abc import Callable
from typing import Any, TypeVar, overload

__all__ = [
    "jit_available",
    "jit_default",
    "jitable",
    "kernel_files_stamp",
    "njit",
    "py_func",
    "report_compile",
    "resolve_use_jit",
]

F = TypeVar("F", bound=Callable[..., Any])

_NUMBA: Any = None
_CHECKED = False
_ANNOUNCED = False  # the first-run message was printed
_REPORTED = False  # its duration was printed
#: Cold-cache compile time of the kernels a closed loop uses, as measured on the development
#: machine (``benchmarks/bench_compile.py``: Example 1, 13.7-14.4 s CPU on two idle shared
#: cores, imports included, 17-19 s on a busy one).
COMPILE_SECONDS = 14
_STATE = threading.RLock()
_DEPTH = 0  # nesting of the compiles under way (a kernel compiles the kernels it calls)
_BURST_START = 0.0
_SPENT = 0.0  # wall seconds spent compiling fracsync's kernels in this process
_COMPILES = 0  # compiles of fracsync's kernels begun in this process (nested ones included)
_LOCK_DEPTH = 0
_LOCK_FILE: Any = None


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
                    "path (the reference; same numbers to round-off, 4x to 14x slower in a "
                    "closed loop). "
                    "Set FRACSYNC_NO_JIT=1 to silence this.",
                    RuntimeWarning,
                    stacklevel=3,
                )
            else:
                _listen_for_compiles(numba)
    return _NUMBA


def _listen_for_compiles(numba: Any) -> None:
    """Have numba call :func:`announce_compile` when it starts compiling one of our kernels.

    numba signals a compilation (a cache miss) with its ``numba:compile`` event; a kernel
    loaded from the cache signals nothing.
    """
    try:
        from numba.core import event
    except ImportError:  # pragma: no cover - another numba: no message
        return

    class _Listener(event.Listener):
        def on_start(self, ev: Any) -> None:
            disp = ev.data.get("dispatcher") if isinstance(ev.data, dict) else None
            module = getattr(getattr(disp, "py_func", None), "__module__", "") or ""
            if module.startswith("fracsync"):
                compile_started()

        def on_end(self, ev: Any) -> None:
            disp = ev.data.get("dispatcher") if isinstance(ev.data, dict) else None
            module = getattr(getattr(disp, "py_func", None), "__module__", "") or ""
            if module.startswith("fracsync"):
                compile_ended()

    event.register("numba:compile", _Listener())


def jit_available() -> bool:
    """Whether the kernels are compiled: numba importable and ``FRACSYNC_NO_JIT`` unset."""
    return _numba() is not None


def jit_default() -> bool:
    """What ``use_jit=None`` means: :func:`jit_available`, unless ``FRACSYNC_JIT=0`` (or false)."""
    off = os.environ.get("FRACSYNC_JIT", "").strip().lower() in ("0", "false", "no")
    return not off and jit_available()


@overload
def njit(func: F, *, inline: bool = False) -> F: ...
@overload
def njit(func: None = None, *, inline: bool = False) -> Callable[[F], F]: ...
def njit(func: F | None = None, *, inline: bool = False) -> F | Callable[[F], F]:
    """``numba.njit(cache=True, fastmath=False, error_model="numpy")(func)``, or ``func``.

    Compiled if :func:`jit_available`; otherwise ``func`` itself is returned.

    The undecorated function is ``.py_func`` either way (numba sets it; here it is set too).
    ``inline=True`` (as ``@njit(inline=True)``) inlines a small helper into its compiled
    callers: numba then compiles it with each caller instead of once per distinct literal
    argument (a helper called with constant integers is otherwise compiled once per constant).
    """
    if func is None:
        return lambda f: njit(f, inline=inline)
    nb = _numba()
    if nb is None:
        func.py_func = func  # type: ignore[attr-defined]
        return func
    options: dict[str, Any] = {"cache": True, "fastmath": False, "error_model": "numpy"}
    if inline:
        options["inline"] = "always"
    kernel: F = nb.njit(**options)(func)
    _key_cache_on_kernel_files(kernel)
    _lock_compiles(kernel)
    return kernel


def _lock_path() -> str:
    """The compile lock's file: in ``NUMBA_CACHE_DIR``, else in the package's ``__pycache__``."""
    folder = os.environ.get("NUMBA_CACHE_DIR", "").strip()
    if not folder:
        folder = os.path.join(os.path.dirname(os.path.abspath(__file__)), "__pycache__")
    return os.path.join(folder, "fracsync-compile.lock")


@contextlib.contextmanager
def compile_lock() -> Any:
    """Hold the machine-wide compile lock (re-entrant in this process; see the module's notes).

    Taken after numba's own compiler lock, so that two threads of one process cannot wait for
    each other; a process that dies releases it (``flock``).
    """
    global _LOCK_DEPTH, _LOCK_FILE
    gcl: Any = contextlib.nullcontext()
    if _numba() is not None:
        from numba.core.compiler_lock import global_compiler_lock as gcl
    with gcl:
        if _LOCK_DEPTH == 0:
            _LOCK_FILE = _open_locked(_lock_path())
        _LOCK_DEPTH += 1
        try:
            yield
        finally:
            _LOCK_DEPTH -= 1
            if _LOCK_DEPTH == 0 and _LOCK_FILE is not None:
                with contextlib.suppress(OSError):
                    _LOCK_FILE.close()  # closing releases the flock
                _LOCK_FILE = None


def _open_locked(path: str) -> Any:
    """``path`` opened and locked exclusively (waits), or ``None`` where that cannot be done."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows: no lock
        return None
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        f = open(path, "a+b")  # held until the compile ends
    except OSError:
        return None
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
    except OSError:
        f.close()
        return None
    return f


def _lock_compiles(kernel: Any) -> None:
    """Run the kernel's ``compile`` (cache lookup, then compile) under :func:`compile_lock`."""
    compile_ = getattr(kernel, "compile", None)
    if compile_ is None:  # pragma: no cover - another numba
        return

    def locked(sig: Any) -> Any:
        with compile_lock():
            return compile_(sig)

    with contextlib.suppress(AttributeError, TypeError):
        kernel.compile = locked


_KERNEL_FILES: tuple[tuple[str, float, int], ...] | None = None


def kernel_files_stamp(root: str | None = None) -> tuple[tuple[str, float, int], ...]:
    """``(path, mtime, size)`` of every ``.py`` file under ``root`` (fracsync's package by
    default, then computed once per process) whose source mentions ``njit`` or ``jitable``.

    numba keeps a cached kernel while the kernel's own file is unchanged, but fracsync's kernels
    also compile in code from other files (inlined helpers such as ``zeta_one`` and
    ``held_fast_step``, and the systems' equations as jitables): an edit there would leave
    stale machine code in the cache. Every kernel's cache is therefore also keyed on this stamp.
    """
    global _KERNEL_FILES
    if root is None and _KERNEL_FILES is not None:
        return _KERNEL_FILES
    base = os.path.dirname(os.path.abspath(__file__)) if root is None else root
    found = []
    for folder, _dirs, files in os.walk(base):
        for name in files:
            if not name.endswith(".py"):
                continue
            path = os.path.join(folder, name)
            try:
                with open(path, "rb") as f:
                    text = f.read()
                st = os.stat(path)
            except OSError:
                continue
            if b"njit" in text or b"jitable" in text:
                found.append((os.path.relpath(path, base), st.st_mtime, st.st_size))
    stamp = tuple(sorted(found))
    if root is None:
        _KERNEL_FILES = stamp
    return stamp


def _key_cache_on_kernel_files(kernel: Any) -> None:
    """Add :func:`kernel_files_stamp` to the source stamp numba's cache index compares.

    The index's stamp is an attribute of numba's cache file object (numba >= 0.49); with
    another layout the kernel keeps numba's own key.
    """
    cache_file = getattr(getattr(kernel, "_cache", None), "_cache_file", None)
    if cache_file is not None and hasattr(cache_file, "_source_stamp"):
        cache_file._source_stamp = (cache_file._source_stamp, kernel_files_stamp())


def announce_compile() -> None:
    """Print once per process, to stderr, that the kernels are being compiled.

    Called when numba starts compiling a kernel of fracsync (a cold cache); silenced by
    ``FRACSYNC_QUIET_JIT=1``.
    """
    global _ANNOUNCED
    if _ANNOUNCED:
        return
    _ANNOUNCED = True
    atexit.register(report_compile)
    if not _flag("FRACSYNC_QUIET_JIT"):
        print(
            "fracsync: compiling kernels (first run on this machine), cached afterwards",
            file=sys.stderr,
            flush=True,
        )


def compile_started() -> None:
    """A compile of one of fracsync's kernels starts (numba's event, or a C kernel's build)."""
    global _DEPTH, _BURST_START, _COMPILES
    with _STATE:
        if _DEPTH == 0:
            _BURST_START = time.perf_counter()
        _DEPTH += 1
        _COMPILES += 1
    announce_compile()


def compiles() -> int:
    """How many compiles of fracsync's kernels this process has begun (0 on a warm cache)."""
    return _COMPILES


def compile_ended() -> None:
    """The compile begun by the matching :func:`compile_started` is done."""
    global _DEPTH, _SPENT
    with _STATE:
        _DEPTH = max(0, _DEPTH - 1)
        if _DEPTH == 0:
            _SPENT += time.perf_counter() - _BURST_START


def compile_seconds() -> float:
    """Wall seconds this process has spent compiling fracsync's kernels so far."""
    return _SPENT


def report_compile() -> None:
    """Print once, to stderr, how long the kernels took to compile (if they compiled here).

    Called at exit, and by a driver once it has compiled what its pool's workers will load
    (:func:`fracsync.experiments.warmup.warm_kernels`); later compiles in this process are
    not reported again.
    """
    global _REPORTED
    with _STATE:
        if _REPORTED or not _ANNOUNCED or _DEPTH > 0:
            return
        _REPORTED = True
    if not _flag("FRACSYNC_QUIET_JIT"):
        print(f"fracsync: kernels compiled in {_SPENT:.1f} s", file=sys.stderr, flush=True)


@overload
def jitable(func: F, *, inline: bool = False) -> F: ...
@overload
def jitable(func: None = None, *, inline: bool = False) -> Callable[[F], F]: ...
def jitable(func: F | None = None, *, inline: bool = False) -> F | Callable[[F], F]:
    """A plain Python function that compiled kernels can call.

    The interpreter runs it as written (it stays the same function object); a kernel that
    calls it compiles it too, as ``numba.extending.register_jitable``. So an equation written
    once serves the numpy path and the kernels. ``inline=True`` inlines it into each caller
    at numba's level (for tiny helpers; a larger one compiles faster as one function).
    """
    if func is None:
        return lambda f: jitable(f, inline=inline)
    if _numba() is None:
        return func
    from numba.extending import register_jitable

    out: F = register_jitable(inline="always" if inline else "never")(func)
    return out


def py_func(func: F) -> F:
    """The undecorated Python function of a kernel made by :func:`njit` (the interpreter's)."""
    out: F = getattr(func, "py_func", func)
    return out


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
