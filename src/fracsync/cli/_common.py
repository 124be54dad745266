"""What the sub-commands share: argument types, the sweep-engine flags, exit statuses."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .._errors import ConfigError

__all__ = [
    "OS_ERROR",
    "add_executor_arguments",
    "add_where_arguments",
    "engine_options",
    "guarded",
    "os_message",
    "positive_float",
    "positive_int",
    "run_counts",
]


#: Exit status of an operating-system error (a read-only or full disk, no permission).
OS_ERROR = 4


def os_message(exc: OSError) -> str:
    """``path: reason`` of an ``OSError`` in one line (both paths of a failed rename)."""
    reason = exc.strerror or str(exc)
    if exc.filename is None:
        return reason
    where = str(exc.filename)
    if getattr(exc, "filename2", None) is not None:
        where += f" -> {exc.filename2}"
    return f"{where}: {reason}"


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def add_where_arguments(p: argparse.ArgumentParser) -> None:
    """``--workers N`` or ``--scheduler ADDRESS``: where the runs go (one or the other)."""
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=positive_int,
        metavar="N",
        help="local worker processes (default: the usable CPUs; 1 runs serially in-process)",
    )
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the Dask scheduler at ADDRESS, e.g. tcp://host:8786 (fracsync[dask])",
    )


def add_executor_arguments(p: argparse.ArgumentParser, *, force_help: str) -> None:
    """``--out``, ``--workers`` / ``--scheduler``, ``--chunk-size``, ``--quiet``, ``--force``,
    ``--retry-failed``, ``--timeout``: the flags of every command on the sweep engine."""
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    add_where_arguments(p)
    p.add_argument(
        "--chunk-size", type=positive_int, metavar="K", help="runs per task (default: automatic)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary line")
    p.add_argument("--force", action="store_true", help=force_help)
    p.add_argument(
        "--retry-failed",
        action="store_true",
        help="run failed, diverged, timed-out and flagged runs again",
    )
    p.add_argument(
        "--timeout",
        type=positive_float,
        metavar="S",
        help="seconds a run may take; a longer one is recorded as timed_out",
    )


def engine_options(args: argparse.Namespace) -> dict[str, Any]:
    """The sweep engine's keyword arguments from the flags of :func:`add_executor_arguments`."""
    return {
        "workers": args.workers,
        "scheduler": args.scheduler,
        "chunk_size": args.chunk_size,
        "progress": not args.quiet,
        "force": args.force,
        "retry_failed": args.retry_failed,
        "timeout": args.timeout,
    }


def run_counts(result: Any, where: Path) -> str:
    """``N runs: k ok, j failed (m computed now) -> where``: a finished sweep in one line."""
    c = result.counts
    others = "".join(f", {c[s]} {s.replace('_', ' ')}" for s in c if s != "ok" and c[s])
    return (
        f"{result.n_runs} runs: {c['ok']} ok{others} ({result.n_executed} computed now) -> {where}"
    )


def guarded(prog: str, out: Path, run: Callable[[], Any]) -> tuple[Any, int | None]:
    """``(run(), None)``, or ``(None, status)`` after printing why it stopped.

    Statuses: 2 for a malformed spec (:class:`~fracsync.ConfigError`), 1 if the executor
    failed or an optional dependency is missing, 130 if interrupted and 143 if terminated
    (SIGTERM arrives as a ``KeyboardInterrupt`` subclass, ``fracsync.cli.Terminated``); the
    finished runs are kept.
    """
    from ..experiments.sweep import SweepError

    try:
        return run(), None
    except ConfigError as exc:
        print(f"fracsync {prog}: error: {exc}", file=sys.stderr)
        return None, 2
    except (SweepError, ImportError) as exc:
        print(f"fracsync {prog}: error: {exc}", file=sys.stderr)
        return None, 1
    except KeyboardInterrupt as exc:
        interrupted = type(exc) is KeyboardInterrupt
        what = "interrupted" if interrupted else "terminated"
        print(
            f"fracsync {prog}: {what}; rerun the same command to resume in {out}",
            file=sys.stderr,
        )
        return None, 130 if interrupted else 143
