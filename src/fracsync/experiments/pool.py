"""The one local process-pool driver of fracsync: sweeps, studies and ``reproduce`` use it.

Workers are *spawned* (they start clean, with no forked locks or threads, on every platform),
run one BLAS/OpenMP thread each (two runs on two cores should not fight over four threads),
and ignore SIGINT so that an interrupt from the terminal reaches only the parent, which keeps
what finished and then stops the workers itself (:func:`local_pool` terminates them when its
block is left by an exception).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, InvalidStateError, ProcessPoolExecutor
from typing import Any

from .._validation import check_positive_int

__all__ = [
    "BLAS_ENV",
    "SerialExecutor",
    "default_workers",
    "init_worker",
    "local_pool",
    "open_pool",
]

#: Environment variables that cap the BLAS / OpenMP thread pools.
BLAS_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

_WORKER_LIMITS: Any = None


def default_workers() -> int:
    """The number of CPUs this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def _limit_blas_threads() -> Any:
    """One BLAS/OpenMP thread in this process (threadpoolctl, and the variables for children)."""
    for name in BLAS_ENV:
        os.environ[name] = "1"
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1)


def _die_with_parent() -> None:
    """End this worker when the process that started it dies (even by SIGKILL).

    On Linux the kernel sends SIGKILL to the worker when its parent thread ends
    (``prctl(PR_SET_PDEATHSIG)``); elsewhere a daemon thread checks the parent once a second.
    Either way a killed sweep or reproduction leaves no worker computing.
    """
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(1, signal.SIGKILL, 0, 0, 0) == 0:  # PR_SET_PDEATHSIG = 1
                if os.getppid() != parent:  # the parent died before prctl took effect
                    os._exit(1)
                return
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="fracsync-parent-watch", daemon=True).start()


def init_worker() -> None:
    """Pool initializer: one BLAS thread; Ctrl-C and SIGTERM are the parent's; die with it.

    Workers ignore SIGINT and SIGTERM, so that an interrupt or a scheduler's termination
    reaches only the parent, which keeps what finished and then stops the workers itself; a
    parent that dies without doing so (SIGKILL) takes them with it.
    """
    global _WORKER_LIMITS
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _die_with_parent()
    _WORKER_LIMITS = _limit_blas_threads()


@contextlib.contextmanager
def single_thread_env() -> Iterator[None]:
    """Set the BLAS variables while worker processes start, so they inherit them.

    Spawned workers load NumPy (hence OpenBLAS) while unpickling their first task, before any
    initializer could run, so the variables must already be in the environment they inherit.
    """
    saved = {name: os.environ.get(name) for name in BLAS_ENV}
    os.environ.update(dict.fromkeys(BLAS_ENV, "1"))
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


class SerialExecutor(Executor):
    """Runs each submitted call at once, in this process (for debugging and tiny jobs)."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        future: Future[Any] = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:
            if not isinstance(exc, Exception):
                raise
            future.set_exception(exc)
        return future


def _close_result_writer(pool: Any) -> None:
    """Close this process's end for writing of the pool's result pipe (after its workers died).

    A worker killed while it sends a result leaves half a message in that pipe. The pool's
    manager thread then waits for the rest forever, and the interpreter's exit waits for that
    thread (seen: ``fracsync reproduce`` hung after SIGTERM, about 1 run in 5 on a loaded
    machine), because this process holds the pipe's write end too. With that end closed the
    reader gets end-of-file instead: the pool counts as broken and its thread stops. (The
    attributes are CPython's; another layout leaves the pipe as it is.)
    """
    writer = getattr(getattr(pool, "_result_queue", None), "_writer", None)
    if writer is not None:
        with contextlib.suppress(Exception):
            writer.close()


_QUIET_HOOK: list[bool] = []


def _quiet_cancelled_futures() -> None:
    """Keep CPython 3.11's pool manager thread from printing a traceback after an abort.

    When a pool breaks (its workers killed by an abort) the manager thread sets an exception on
    every pending future; one that the interrupt had cancelled raises ``InvalidStateError``,
    which the thread prints as a traceback (seen in 6 of 6 interrupted ``fracsync compare``
    runs on a loaded machine). CPython 3.12 ignores that error there (gh-107219); this hook
    does the same for that thread and that error only, and leaves every other thread's
    exception to the previous hook. Installed once.
    """
    if _QUIET_HOOK:
        return
    _QUIET_HOOK.append(True)
    previous = threading.excepthook

    def hook(args: Any) -> None:
        manager = type(args.thread).__name__ == "_ExecutorManagerThread"
        if manager and args.exc_type is InvalidStateError:
            return
        previous(args)

    threading.excepthook = hook


def open_pool(n_workers: int) -> tuple[Executor, Callable[[bool], None]]:
    """A pool of ``n_workers`` spawned single-threaded processes.

    Returns ``(executor, close)``: ``close(abort=False)`` waits for the tasks in flight,
    ``close(abort=True)`` terminates the workers at once (their results would be lost anyway).
    The BLAS variables stay set until ``close``: workers start when tasks are submitted.
    """
    check_positive_int("n_workers", n_workers)
    _quiet_cancelled_futures()
    env = single_thread_env()
    env.__enter__()
    pool = ProcessPoolExecutor(
        n_workers, mp_context=multiprocessing.get_context("spawn"), initializer=init_worker
    )

    def close(abort: bool) -> None:
        try:
            if abort:  # SIGKILL: the workers ignore SIGTERM (it is the parent's to handle)
                procs = list((getattr(pool, "_processes", None) or {}).values())
                for proc in procs:
                    with contextlib.suppress(Exception):
                        proc.kill()
                for proc in procs:
                    with contextlib.suppress(Exception):
                        proc.join(5.0)
                _close_result_writer(pool)
            pool.shutdown(wait=not abort, cancel_futures=abort)
        finally:
            env.__exit__(None, None, None)

    return pool, close


@contextlib.contextmanager
def local_pool(n_workers: int) -> Iterator[Executor]:
    """:func:`open_pool` as a context: an exception (an error, a Ctrl-C) aborts the workers.

    ``n_workers = 1`` runs in this process (:class:`SerialExecutor`), as every driver's
    ``workers=1`` does.
    """
    if n_workers == 1:
        yield SerialExecutor()
        return
    executor, close = open_pool(n_workers)
    try:
        yield executor
    except BaseException:
        close(True)
        raise
    close(False)
