"""``fracsync reproduce TARGET``: the paper's tables, figures and report into ``--out``."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from .._errors import ConfigError
from ._common import positive_int

__all__ = ["add_reproduce_parser"]


def add_reproduce_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``reproduce`` sub-command to ``subparsers`` and return it."""
    rep = subparsers.add_parser("reproduce", help="reproduce tables and figures of the paper")
    rep.add_argument("target", help="what to reproduce (see 'fracsync list')")
    rep.add_argument("--out", type=Path, default=Path("results"), help="output directory")
    rep.add_argument("--t-final", type=float, default=None, help="shorten every run (s)")
    rep.add_argument(
        "--workers", type=positive_int, default=None, help="parallel runs (default: cores)"
    )
    rep.add_argument(
        "--force", action="store_true", help="compute everything again (ignore finished runs)"
    )
    rep.add_argument("--quiet", action="store_true", help="no progress bars or lines")
    rep.set_defaults(func=_cmd_reproduce)
    return rep


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from ..experiments.progress import make_progress
    from ..experiments.reproduce import reproduce
    from ..experiments.store import check_force
    from ..experiments.targets import TARGETS

    if args.target not in TARGETS:
        raise ConfigError(f"unknown target {args.target!r}; available: {', '.join(TARGETS)}")
    if args.force:  # refused on an older fracsync's folder, whose files are not listed
        check_force(args.out)
    t0 = time.perf_counter()
    summary = reproduce(
        args.target,
        args.out,
        t_final=args.t_final,
        workers=args.workers,
        force=args.force,
        progress=make_progress(args.quiet),
    )
    where = summary.get("report", summary["target"])
    print(
        f"reproduce {args.target}: {summary['runs']} runs ({summary['computed']} computed, "
        f"{summary['reused']} reused) in {time.perf_counter() - t0:.1f} s; wrote {where}"
    )
    return 0
