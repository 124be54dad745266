"""``fracsync compare SPEC.toml --out DIR``: the command-line face of :func:`run_compare`.

:func:`add_compare_parser` adds the ``compare`` sub-command to the main parser and
:func:`compare_command` runs it. ``python -m fracsync.experiments.compare_cli compare ...``
works on its own too. Heavy modules are imported inside :func:`compare_command`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .._errors import ConfigError
from .sweep_cli import _positive_int

__all__ = ["add_compare_parser", "compare_command", "main"]


def add_compare_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``compare`` sub-command to ``subparsers`` and return it."""
    p = subparsers.add_parser(
        "compare",
        help="compare variants of an experiment over a population, paired by draw",
        description=(
            "Run every variant of SPEC (a TOML file, see docs/compare.md) on every draw of its "
            "population and write DIR/compare.csv: per metric the mean paired relative "
            "difference, its 95 %% t-interval, the sign counts and a verdict. Rerunning the "
            "same command resumes: finished runs are skipped."
        ),
    )
    p.add_argument("spec", type=Path, help="the compare spec (TOML)")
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
    p.add_argument("--quiet", action="store_true", help="no progress bar, no table")
    p.add_argument(
        "--force",
        action="store_true",
        help="resume into DIR even if the runs its spec defines differ (unchanged runs are kept)",
    )
    p.add_argument("--retry-failed", action="store_true", help="run failed and diverged runs again")
    p.add_argument("--no-figures", action="store_true", help="skip fig_compare.png, fig_pareto.png")
    return p


def compare_command(args: argparse.Namespace) -> int:
    """Run the comparison of parsed ``args``; return the exit status.

    0 when every run is finished (failed or diverged runs are results), 2 for a malformed
    spec, 1 if the executor failed, 130 if interrupted.
    """
    from .compare import run_compare
    from .sweep import SweepError

    try:
        result = run_compare(
            args.spec,
            args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            chunk_size=args.chunk_size,
            progress=not args.quiet,
            force=args.force,
            retry_failed=args.retry_failed,
            figures=not args.no_figures,
        )
    except ConfigError as exc:
        print(f"fracsync compare: error: {exc}", file=sys.stderr)
        return 2
    except (SweepError, ImportError) as exc:
        print(f"fracsync compare: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(
            f"fracsync compare: interrupted; rerun the same command to resume in {args.out}",
            file=sys.stderr,
        )
        return 130
    if not args.quiet:
        print((result.out_dir / "compare.md").read_text(encoding="utf-8"))
        c = result.counts
        print(
            f"{result.n_runs} runs: {c['ok']} ok, {c['failed']} failed, {c['diverged']} "
            f"diverged ({result.n_executed} computed now) -> {result.out_dir / 'compare.csv'}"
        )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m fracsync.experiments.compare_cli compare SPEC --out DIR``."""
    parser = argparse.ArgumentParser(prog="fracsync")
    sub = parser.add_subparsers(dest="command", required=True)
    add_compare_parser(sub)
    return compare_command(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
