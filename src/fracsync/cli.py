"""The ``fracsync`` command line: ``reproduce``, ``run``, ``sweep`` and ``list``."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ._errors import ConfigError, SimulationDiverged
from .experiments.compare_cli import add_compare_parser, compare_command
from .experiments.sweep_cli import add_sweep_parser, sweep_command

__all__ = ["main"]


def _progress(total: int | None, desc: str, quiet: bool) -> tuple[Callable[[str], None], Any]:
    """A tqdm bar on a terminal (nothing otherwise); returns ``(update, bar)``."""
    if quiet or not sys.stderr.isatty():
        return (lambda name: None), None
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, unit="run", leave=False)

    def update(name: str) -> None:
        bar.set_postfix_str(name)
        bar.update(1)

    return update, bar


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .experiments.reproduce import TARGETS, reproduce

    if args.target not in TARGETS:
        raise ConfigError(f"unknown target {args.target!r}; available: {', '.join(TARGETS)}")
    update, bar = _progress(None, f"reproduce {args.target}", args.quiet)
    t0 = time.perf_counter()
    try:
        summary = reproduce(
            args.target, args.out, t_final=args.t_final, workers=args.workers, progress=update
        )
    finally:
        if bar is not None:
            bar.close()
    print(f"reproduce {args.target}: wrote {summary['target']} in {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    import json

    from .experiments._files import write_config
    from .experiments.closedloop import load_toml, resolve_config, run_closed_loop

    source = str(args.config)
    config = resolve_config(load_toml(args.config), source=source)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_config(out / "config.toml", config, f"# Resolved from {source}")
    try:
        res = run_closed_loop(config, source=source)
    except SimulationDiverged as exc:
        if exc.partial is not None:
            exc.partial.save(out, name="partial")
        print(f"fracsync: {exc}; partial result saved in {out}/partial.npz", file=sys.stderr)
        return 3
    res.save(out)
    settle = float(config["run"].get("settle_time", 2.0))
    metrics = res.metrics(settle_time=settle)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True))
    if not args.no_figures:
        from .viz import plot_control, plot_errors, plot_synchronization, save_figure

        save_figure(plot_synchronization(res), out / "states.png")
        save_figure(plot_errors(res, zoom=(settle, float(res.t[-1]))), out / "errors.png")
        save_figure(plot_control(res), out / "control.png")
    keys = [k for k in metrics if k.startswith(("mse_", "max_"))]
    print(" ".join(f"{k}={metrics[k]:.4g}" for k in keys))
    print(f"wrote {out}")
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    from .experiments.registry import list_experiments
    from .experiments.reproduce import TARGETS
    from .systems import list_systems

    print("reproduce targets: " + ", ".join(TARGETS))
    print("experiments:       " + ", ".join(list_experiments()))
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
    rep.add_argument("--workers", type=int, default=None, help="parallel runs (default: cores)")
    rep.add_argument("--quiet", action="store_true", help="no progress bar")
    rep.set_defaults(func=_cmd_reproduce)

    run = sub.add_parser("run", help="run one experiment described by a TOML file")
    run.add_argument("config", type=Path, help="the experiment's TOML file")
    run.add_argument("--out", type=Path, required=True, help="output directory")
    run.add_argument("--no-figures", action="store_true", help="skip the figures")
    run.set_defaults(func=_cmd_run)

    lst = sub.add_parser("list", help="list targets, experiments and systems")
    lst.set_defaults(func=_cmd_list)

    add_sweep_parser(sub)
    add_compare_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (2 for bad input, 3 for divergence)."""
    args = _build_parser().parse_args(argv)
    if args.command == "sweep":
        return sweep_command(args)
    if args.command == "compare":
        return compare_command(args)
    try:
        return int(args.func(args))
    except (ConfigError, ValueError) as exc:
        print(f"fracsync: error: {exc}", file=sys.stderr)
        return 2
    except SimulationDiverged as exc:
        print(f"fracsync: {exc}", file=sys.stderr)
        return 3
    except BrokenPipeError:  # e.g. `fracsync list | head`: the reader left, nothing is wrong
        sys.stderr.close()
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
