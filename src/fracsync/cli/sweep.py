"""``fracsync sweep SPEC.toml --out DIR``: the command-line face of :func:`run_sweep`.

:func:`add_sweep_parser` adds the ``sweep`` sub-command to the main parser and
:func:`sweep_command` runs it. Heavy modules are imported inside :func:`sweep_command`.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ._common import add_executor_arguments, engine_options, guarded, run_counts

__all__ = ["add_sweep_parser", "sweep_command"]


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
    p.set_defaults(func=sweep_command)
    return p


def sweep_command(args: argparse.Namespace) -> int:
    """Run the sweep described by parsed ``args``; return the exit status.

    0 when every run is finished (failed, diverged, timed-out or flagged runs are results, not
    errors), 2 for a malformed spec, 1 if the executor failed, 130 if interrupted, 143 if
    terminated.
    """
    from ..experiments.store import check_force
    from ..experiments.sweep import run_sweep

    if args.force:  # refused on an older fracsync's folder, whose files are not listed
        check_force(args.out)

    result, status = guarded(
        "sweep", args.out, lambda: run_sweep(args.spec, args.out, **engine_options(args))
    )
    if status is not None:
        return status
    if not args.quiet:
        print(run_counts(result, result.summary_path))
    return 0
