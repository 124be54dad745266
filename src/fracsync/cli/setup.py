"""``fracsync setup CONFIG.toml --out NEW.toml``: derive the controller's free values from probes.

The command-line face of :func:`fracsync.experiments.setup.derive_setup`; heavy modules are
imported when it runs.
"""

from __future__ import annotations

import argparse
import errno
import sys
from pathlib import Path
from typing import Any

from ._common import positive_float, positive_int

__all__ = ["add_setup_parser", "setup_command"]


def add_setup_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``setup`` sub-command to ``subparsers`` and return it."""
    p = subparsers.add_parser(
        "setup",
        help="derive a controller for the master and slave of a file from short probes",
        description=(
            "Run short probes of the loop CONFIG describes (the linear part of eq. 6 alone, "
            "then the full law on a grid of adaptation rates) and write NEW.toml: CONFIG with "
            "the MF partitions, the working predictor's horizon, the compensator gain and the "
            "adaptation rate derived by stated rules, each commented with its rule."
        ),
    )
    p.add_argument("config", type=Path, help="the experiment file (fracsync run's format)")
    p.add_argument("--out", type=Path, required=True, metavar="NEW.toml", help="file to write")
    p.add_argument(
        "--probe-time",
        type=positive_float,
        metavar="S",
        help="seconds of each adaptation-rate probe (default: min(run.t_final, 2))",
    )
    p.add_argument(
        "--cover-time",
        type=positive_float,
        metavar="S",
        help="seconds of the stabilised probe that gives the partitions (default: --probe-time)",
    )
    p.add_argument(
        "--population",
        type=Path,
        metavar="SPACE.toml",
        help=(
            "also start the stabilised probe from the tuning draws of this file's [population] "
            "([tuning] root_seed and n; a tune space), so the partitions cover them"
        ),
    )
    p.add_argument(
        "--partition",
        choices=("shared", "per-input"),
        default="shared",
        help="MFs of f_hat: one partition over every input's range (default) or one per input",
    )
    p.add_argument(
        "--max-probes", type=positive_int, default=14, metavar="N", help="adaptation probes"
    )
    p.add_argument(
        "--keep",
        action="append",
        default=[],
        metavar="KEY",
        help=(
            "keep this [controller] key's value from CONFIG (e.g. controller.estimator.gamma); "
            "repeatable"
        ),
    )
    p.add_argument("--force", action="store_true", help="replace a NEW.toml that setup wrote")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=setup_command)
    return p


def _tuning_draws(path: Path) -> dict[str, Any]:
    """``derive_setup``'s ``initial_states`` from a tune space's [population] and [tuning]."""
    from .._errors import ConfigError
    from ..experiments._files import read_toml

    _, raw = read_toml(path, "population file")
    tuning = raw.get("tuning")
    if not isinstance(tuning, dict):
        raise ConfigError(
            "expected a [tuning] table with root_seed and n (the draws setup may see)",
            source=str(path),
            key="tuning",
        )
    return {
        "population": raw.get("population"),
        "root_seed": tuning.get("root_seed"),
        "n": tuning.get("n"),
        "source": str(path),
    }


def setup_command(args: argparse.Namespace) -> int:
    """Derive and write; 0 done, 2 bad input (file, key, expected), 4 ``NEW.toml``'s folder
    is missing or cannot be written, 5 written, but the derived controller does not
    synchronise or its estimator does not help (:func:`~fracsync.experiments.setup.
    judge_setup`)."""
    from .._errors import ConfigError
    from ..experiments._lock import FILE_LOCK_SUFFIX, hold
    from ..experiments.setup import check_setup_target

    out = Path(args.out)
    check_setup_target(out, force=args.force)
    if out.suffix != ".toml":
        raise ConfigError("expected a file name ending in .toml", source=str(out))
    if not out.parent.is_dir():  # an OS error (exit 4), said before any probe
        raise FileNotFoundError(errno.ENOENT, "its folder does not exist", str(out))
    # one setup writes a file at a time (the lock file beside it is removed when it ends)
    with hold(out.parent / f".{out.name}{FILE_LOCK_SUFFIX}", "fracsync setup"):
        return _setup(args, out)


def _setup(args: argparse.Namespace, out: Path) -> int:
    from ..experiments.setup import derive_setup, write_setup

    def say(line: str) -> None:
        if not args.quiet:
            print(line, file=sys.stderr, flush=True)

    result = derive_setup(
        args.config,
        probe_time=args.probe_time,
        cover_time=args.cover_time,
        initial_states=None if args.population is None else _tuning_draws(args.population),
        partition=args.partition,
        max_probes=args.max_probes,
        keep=args.keep,
        progress=say,
    )
    write_setup(result, out, force=args.force)
    if not args.quiet:
        for d in result.derived:
            print(f"{d.key} = {d.value}")
        print(f"setup: wrote {out}")
    if result.problems:  # written for inspection, but not a controller to use as it is
        for line in result.problems:
            print(f"fracsync setup: {line}", file=sys.stderr)
        print(
            f"fracsync setup: {out} is written for inspection; its controller is not worth "
            "using as it is (exit status 5)",
            file=sys.stderr,
        )
        return 5
    return 0
