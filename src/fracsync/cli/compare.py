"""``fracsync compare SPEC.toml --out DIR``: the command-line face of :func:`run_compare`.

:func:`add_compare_parser` adds the ``compare`` sub-command to the main parser and
:func:`compare_command` runs it. Heavy modules are imported inside
:func:`compare_command`.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ._common import add_executor_arguments, engine_options, guarded, run_counts

__all__ = ["add_compare_parser", "compare_command"]


def add_compare_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``compare`` sub-command to ``subparsers`` and return it."""
    p = subparsers.add_parser(
        "compare",
        help="compare variants of an experiment over a population, paired by draw",
        description=(
            "Run every variant of SPEC (a TOML file, see docs/compare.md) on every draw of its "
            "population and write DIR/compare.csv: per metric the mean paired relative "
            "difference, its 95 % t-interval, the sign counts and a verdict. Rerunning the "
            "same command resumes: finished runs are skipped."
        ),
    )
    p.add_argument("spec", type=Path, help="the compare spec (TOML)")
    add_executor_arguments(
        p,
        force_help="resume into DIR even if the runs its spec defines differ (keeps the same)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip fig_compare.png, fig_pareto.png")
    p.set_defaults(func=compare_command)
    return p


def compare_command(args: argparse.Namespace) -> int:
    """Run the comparison of parsed ``args``; return the exit status.

    0 when every run is finished (failed or diverged runs are results), 2 for a malformed
    spec, 1 if the executor failed, 130 if interrupted, 143 if terminated.
    """
    from ..experiments.store import check_force

    if args.force:  # refused on an older fracsync's folder, whose files are not listed
        check_force(args.out)
    from ..experiments.compare import run_compare
    from ..experiments.store import check_force

    if args.force:  # refused on an older fracsync's folder, whose files are not listed
        check_force(args.out)

    result, status = guarded(
        "compare",
        args.out,
        lambda: run_compare(
            args.spec, args.out, figures=not args.no_figures, **engine_options(args)
        ),
    )
    if status is not None:
        return status
    if not args.quiet:
        print((result.out_dir / "compare.md").read_text(encoding="utf-8"))
        print(run_counts(result, result.out_dir / "compare.csv"))
    return 0
