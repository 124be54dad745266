"""``fracsync sweep SPEC.toml --out DIR``: the command-line face of :func:`run_sweep`.

:func:`add_sweep_parser` adds the ``sweep`` sub-command to the main parser and
:func:`sweep_command` runs it. ``python -m fracsync.experiments.sweep_cli sweep ...`` works on
its own too.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from .._errors import ConfigError

__all__ = ["add_executor_arguments", "add_sweep_parser", "guarded", "main", "sweep_command"]


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def add_sweep_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``sweep`` sub-command to ``subparsers`` (from ``add_subparsers``) and return it."""
    p = subparsers.add_parser(
        "sweep",
        help="run an experiment over a grid and/or random samples of its parameters",
        description=(
            "Run one experiment per point of SPEC (a TOML file, see docs/sweeps.md) and write "
            "DIR/summary.csv. Rerunning the same command resumes: finished runs are skipped."
        ),
    )
    p.add_argument("spec", type=Path, help="the sweep spec (TOML)")
    add_executor_arguments(p, force_help="resume into DIR even if its saved spec differs")
    return p


def add_executor_arguments(p: argparse.ArgumentParser, *, force_help: str) -> None:
    """``--out``, ``--workers`` / ``--scheduler``, ``--chunk-size``, ``--quiet``, ``--force``,
    ``--retry-failed``, ``--timeout``: the flags of every command on the sweep engine."""
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=_positive_int,
        metavar="N",
        help="local worker processes (default: the usable CPUs; 1 runs serially in-process)",
    )
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the Dask scheduler at ADDRESS, e.g. tcp://host:8786 (fracsync[dask])",
    )
    p.add_argument(
        "--chunk-size", type=_positive_int, metavar="K", help="runs per task (default: automatic)"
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
        type=_positive_float,
        metavar="S",
        help="seconds a run may take; a longer one is recorded as timed_out",
    )


def guarded(prog: str, out: Path, run: Callable[[], Any]) -> tuple[Any, int | None]:
    """``(run(), None)``, or ``(None, status)`` after printing why it stopped.

    Statuses: 2 for a malformed spec (:class:`~fracsync.ConfigError`), 1 if the executor
    failed or an optional dependency is missing, 130 if interrupted and 143 if terminated
    (SIGTERM arrives as a ``KeyboardInterrupt`` subclass, ``fracsync.cli.Terminated``); the
    finished runs are kept.
    """
    from .sweep import SweepError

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


def sweep_command(args: argparse.Namespace) -> int:
    """Run the sweep described by parsed ``args``; return the exit status.

    0 when every run is finished (failed, diverged, timed-out or flagged runs are results, not
    errors), 2 for a malformed spec, 1 if the executor failed, 130 if interrupted, 143 if
    terminated.
    """
    from .sweep import run_sweep

    result, status = guarded(
        "sweep",
        args.out,
        lambda: run_sweep(
            args.spec,
            args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            chunk_size=args.chunk_size,
            progress=not args.quiet,
            force=args.force,
            retry_failed=args.retry_failed,
            timeout=args.timeout,
        ),
    )
    if status is not None:
        return status
    if not args.quiet:
        c = result.counts
        others = "".join(f", {c[s]} {s.replace('_', ' ')}" for s in c if s != "ok" and c[s])
        print(
            f"{result.n_runs} runs: {c['ok']} ok{others} "
            f"({result.n_executed} computed now) -> {result.summary_path}"
        )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m fracsync.experiments.sweep_cli sweep SPEC --out DIR``, as ``fracsync sweep``."""
    parser = argparse.ArgumentParser(prog="fracsync")
    sub = parser.add_subparsers(dest="command", required=True)
    add_sweep_parser(sub)
    return sweep_command(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
