"""``fracsync tune CONFIG.toml --space SPACE.toml --trials N --out DIR``: the face of
:func:`fracsync.experiments.tune.run_tune` (Optuna, imported when the command runs)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ._common import add_where_arguments, guarded, positive_int

__all__ = ["add_tune_parser", "tune_command"]


def add_tune_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``tune`` sub-command to ``subparsers`` and return it."""
    p = subparsers.add_parser(
        "tune",
        help="search named parameters on a tuning population, report on a held-out one",
        description=(
            "Search the parameters SPACE names (Optuna, the study in DIR/study.db) on its "
            "tuning population, compare the chosen values with CONFIG's on its held-out "
            "population (fracsync compare's paired statistics) and write DIR/tuned.toml. "
            "Rerunning the same command resumes: no finished trial is computed again."
        ),
    )
    p.add_argument("config", type=Path, help="the experiment file to tune")
    p.add_argument("--space", type=Path, required=True, help="the search space (TOML)")
    p.add_argument(
        "--trials", type=positive_int, metavar="N", help="budget: trials (default: the space's)"
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    add_where_arguments(p)
    p.add_argument(
        "--force", action="store_true", help="continue a study of another config or space in DIR"
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines, no verdict")
    p.set_defaults(func=tune_command)
    return p


def tune_command(args: argparse.Namespace) -> int:
    """Run the study; 0 done, 2 bad input, 1 Optuna missing or the executor failed, 130/143
    interrupted (finished trials are kept)."""
    from ..experiments.store import check_force
    from ..experiments.tune import run_tune

    if args.force:  # refused on an older fracsync's folder, whose files are not listed
        check_force(args.out)

    def say(line: str) -> None:
        if not args.quiet:
            print(line, file=sys.stderr, flush=True)

    result, status = guarded(
        "tune",
        args.out,
        lambda: run_tune(
            args.config,
            args.space,
            args.out,
            trials=args.trials,
            workers=args.workers,
            scheduler=args.scheduler,
            force=args.force,
            say=say,
        ),
    )
    if status is not None:
        return status
    if not args.quiet:
        print("chosen: " + ", ".join(f"{k} = {v}" for k, v in result.best.items()))
        for line in result.at_edge:
            print(f"  note: {line}")
        print("held-out, tuned vs untuned:")
        for line in result.verdict:
            print(f"  {line}")
        print(
            f"tune: {result.n_complete} trials complete, {result.n_pruned} pruned, "
            f"{result.n_computed} runs computed now, {result.seconds:.1f} s -> {result.tuned_file}"
        )
    return 0
