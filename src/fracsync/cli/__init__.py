"""The ``fracsync`` command line: ``reproduce``, ``run``, ``sweep``, ``compare``, ``setup``,
``tune`` and ``list``.

One module per sub-command; each adds its parser and runs its command, importing the heavy
parts of the library only when it runs (``fracsync --help`` and ``list`` stay fast).
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
from collections.abc import Iterator, Sequence

from .._errors import ConfigError, SimulationDiverged, SimulationError
from ._common import OS_ERROR, os_message
from ._list import add_list_parser
from ._reproduce import add_reproduce_parser
from ._run import add_run_parser
from .compare import add_compare_parser
from .setup import add_setup_parser
from .sweep import add_sweep_parser
from .tune import add_tune_parser

__all__ = ["main"]


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fracsync",
        description="Robust predictive synchronization of fractional-order time-delay systems.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    add_reproduce_parser(sub)
    add_run_parser(sub)
    add_list_parser(sub)
    add_sweep_parser(sub)
    add_compare_parser(sub)
    add_setup_parser(sub)
    add_tune_parser(sub)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM (``timeout``, Slurm, ``docker stop``) arrived: stop as for Ctrl-C."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated()


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """Within the block SIGTERM raises :class:`Terminated`, so every command stops as for a
    Ctrl-C: the work finished is kept, pools are stopped, and the exit status is 143."""
    try:
        old = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread (e.g. main() called from a worker thread)
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    0 done, 1 code called by a simulation raised (a plant's rhs, a controller: the message
    names the frame), 2 bad input, 3 a simulation diverged, 4 the operating system refused a
    read or write (a read-only or full disk, no permission: the message names the path), 130
    interrupted (Ctrl-C), 143 terminated (SIGTERM); ``sweep`` and ``compare`` also return 1
    when their executor failed.
    """
    args = _build_parser().parse_args(argv)
    with _sigterm_as_interrupt():
        try:
            return int(args.func(args))
        except (ConfigError, ValueError) as exc:
            print(f"fracsync: error: {exc}", file=sys.stderr)
            return 2
        except SimulationDiverged as exc:
            print(f"fracsync: {exc}", file=sys.stderr)
            return 3
        except SimulationError as exc:  # a plant or controller raised (often the user's code)
            print(f"fracsync: error: {exc}", file=sys.stderr)
            return 1
        except KeyboardInterrupt as exc:
            what = "terminated" if isinstance(exc, Terminated) else "interrupted"
            then = (
                "what finished is kept, rerun the same command to resume"
                if args.command == "reproduce"
                else "nothing was written"
            )
            print(f"fracsync {args.command}: {what}; {then}", file=sys.stderr)
            return 143 if isinstance(exc, Terminated) else 130
        except BrokenPipeError:  # e.g. `fracsync list | head`: the reader left, nothing is wrong
            sys.stderr.close()
            return 0
        except OSError as exc:  # the disk or its permissions, not the input or a simulation
            print(f"fracsync {args.command}: error: {os_message(exc)}", file=sys.stderr)
            return OS_ERROR


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
