"""``fracsync run CONFIG.toml --out DIR``: one closed-loop experiment, checked, locked, staged."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .._errors import SimulationDiverged

__all__ = ["add_run_parser"]


def add_run_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``run`` sub-command to ``subparsers`` and return it."""
    run = subparsers.add_parser("run", help="run one experiment described by a TOML file")
    run.add_argument("config", type=Path, help="the experiment's TOML file")
    run.add_argument("--out", type=Path, required=True, help="output directory")
    run.add_argument("--no-figures", action="store_true", help="skip the figures")
    run.add_argument(
        "--force", action="store_true", help="replace the contents of a non-empty --out"
    )
    run.set_defaults(func=_cmd_run)
    return run


def _cmd_run(args: argparse.Namespace) -> int:
    from .._atomic import write_text_atomic
    from .._json import dumps
    from ..experiments._files import write_config
    from ..experiments.closedloop import build_closed_loop, load_toml, resolve_config
    from ..experiments.store import staged_output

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
            from ..viz import plot_control, plot_errors, plot_synchronization, save_figure

            save_figure(plot_synchronization(res), stage / "states.png")
            save_figure(plot_errors(res, zoom=(settle, float(res.t[-1]))), stage / "errors.png")
            save_figure(plot_control(res), stage / "control.png")
    keys = [k for k in metrics if k.startswith(("mse_", "max_"))]
    print(" ".join(f"{k}={metrics[k]:.4g}" for k in keys))
    print(f"wrote {out}")
    return 0
