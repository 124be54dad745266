"""The ``fracsync`` command line: ``reproduce``, ``run``, ``sweep`` and ``list``."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

from ._errors import ConfigError, SimulationDiverged
from .experiments.compare_cli import add_compare_parser, compare_command
from .experiments.sweep_cli import _positive_int, add_sweep_parser, sweep_command

__all__ = ["main"]


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .experiments.progress import make_progress
    from .experiments.reproduce import reproduce
    from .experiments.targets import TARGETS

    if args.target not in TARGETS:
        raise ConfigError(f"unknown target {args.target!r}; available: {', '.join(TARGETS)}")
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


def _cmd_run(args: argparse.Namespace) -> int:
    from ._atomic import write_text_atomic
    from ._json import dumps
    from .experiments._files import write_config
    from .experiments.closedloop import build_closed_loop, load_toml, resolve_config
    from .experiments.store import staged_output

    source = str(args.config)
    config = resolve_config(load_toml(args.config), source=source)
    loop = build_closed_loop(config, source=source)  # everything checked before any file
    settle = float(config["run"].get("settle_time", 2.0))
    out = Path(args.out)
    # Locked, and staged: the folder ends with this run's files only (or is left untouched).
    with staged_output(out, force=args.force) as stage:
        write_config(stage / "config.toml", config, f"# Resolved from {source}")
        try:
            res = loop.run()
        except SimulationDiverged as exc:
            if exc.partial is not None:
                exc.partial.save(stage, name="partial", settle_time=settle)
            print(f"fracsync: {exc}; partial result saved in {out}/partial.npz", file=sys.stderr)
            return 3
        res.save(stage, settle_time=settle)
        metrics = res.metrics(settle_time=settle)
        write_text_atomic(stage / "metrics.json", dumps(metrics, indent=2, sort_keys=True))
        if not args.no_figures:
            from .viz import plot_control, plot_errors, plot_synchronization, save_figure

            save_figure(plot_synchronization(res), stage / "states.png")
            save_figure(plot_errors(res, zoom=(settle, float(res.t[-1]))), stage / "errors.png")
            save_figure(plot_control(res), stage / "control.png")
    keys = [k for k in metrics if k.startswith(("mse_", "max_"))]
    print(" ".join(f"{k}={metrics[k]:.4g}" for k in keys))
    print(f"wrote {out}")
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    from .experiments.targets import BUILTIN_EXPERIMENTS, TARGETS
    from .systems.catalogue import list_systems

    print("reproduce targets: " + ", ".join(TARGETS))
    print("experiments:       " + ", ".join(sorted(BUILTIN_EXPERIMENTS)))
    print("systems:")
    for name, desc in list_systems().items():
        print(f"  {name:18s} {desc}")
    return 0


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fracsync",
        description="Robust predictive synchronization of fractional-order time-delay systems.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    rep = sub.add_parser("reproduce", help="reproduce tables and figures of the paper")
    rep.add_argument("target", help="what to reproduce (see 'fracsync list')")
    rep.add_argument("--out", type=Path, default=Path("results"), help="output directory")
    rep.add_argument("--t-final", type=float, default=None, help="shorten every run (s)")
    rep.add_argument(
        "--workers", type=_positive_int, default=None, help="parallel runs (default: cores)"
    )
    rep.add_argument(
        "--force", action="store_true", help="compute everything again (ignore finished runs)"
    )
    rep.add_argument("--quiet", action="store_true", help="no progress bars or lines")
    rep.set_defaults(func=_cmd_reproduce)

    run = sub.add_parser("run", help="run one experiment described by a TOML file")
    run.add_argument("config", type=Path, help="the experiment's TOML file")
    run.add_argument("--out", type=Path, required=True, help="output directory")
    run.add_argument("--no-figures", action="store_true", help="skip the figures")
    run.add_argument(
        "--force", action="store_true", help="replace the contents of a non-empty --out"
    )
    run.set_defaults(func=_cmd_run)

    lst = sub.add_parser("list", help="list targets, experiments and systems")
    lst.set_defaults(func=_cmd_list)

    add_sweep_parser(sub)
    add_compare_parser(sub)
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

    0 done, 2 bad input, 3 a simulation diverged, 130 interrupted (Ctrl-C), 143 terminated
    (SIGTERM); ``sweep`` also returns 1 when its executor failed.
    """
    args = _build_parser().parse_args(argv)
    with _sigterm_as_interrupt():
        try:
            if args.command == "sweep":
                return sweep_command(args)
            if args.command == "compare":
                return compare_command(args)
            return int(args.func(args))
        except (ConfigError, ValueError) as exc:
            print(f"fracsync: error: {exc}", file=sys.stderr)
            return 2
        except SimulationDiverged as exc:
            print(f"fracsync: {exc}", file=sys.stderr)
            return 3
        except KeyboardInterrupt as exc:
            what = "terminated" if isinstance(exc, Terminated) else "interrupted"
            print(
                f"fracsync {args.command}: {what}; what finished is kept, rerun the same "
                "command to resume",
                file=sys.stderr,
            )
            return 143 if isinstance(exc, Terminated) else 130
        except BrokenPipeError:  # e.g. `fracsync list | head`: the reader left, nothing is wrong
            sys.stderr.close()
            return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
