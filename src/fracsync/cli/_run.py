"""``fracsync run CONFIG.toml --out DIR``: one closed-loop experiment, checked, locked, staged."""

from __future__ import annotations

import argparse
import os
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from .._errors import SimulationDiverged, SimulationError

__all__ = ["add_run_parser"]


def add_run_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``run`` sub-command to ``subparsers`` and return it."""
    run = subparsers.add_parser("run", help="run one experiment described by a TOML file")
    run.add_argument(
        "config",
        type=Path,
        help="the experiment's TOML file, or a shipped experiment's name (example1, example2, "
        "example3; a file of that name wins)",
    )
    run.add_argument("--out", type=Path, required=True, help="output directory")
    run.add_argument("--no-figures", action="store_true", help="skip the figures")
    run.add_argument(
        "--force", action="store_true", help="replace the files of a previous run in --out"
    )
    run.add_argument(
        "--quiet", action="store_true", help="no progress (a bar on a terminal, else lines)"
    )
    run.set_defaults(func=_cmd_run)
    return run


class _RunProgress:
    """``progress(done, total)`` of :func:`fracsync.sim.simulate` for a person to follow.

    On a terminal a tqdm bar with an ETA (shown once the run has taken half a second);
    otherwise a line on standard error at every tenth of the run, once it has taken a second
    (a short run stays silent).
    """

    def __init__(self, dt: float, stream: Any = None) -> None:
        self._stream = sys.stderr if stream is None else stream
        self._dt = dt
        self._t0 = time.perf_counter()
        self._bar: Any = None
        self._tty = bool(getattr(self._stream, "isatty", lambda: False)())
        self._next = 1  # the next tenth to report off a terminal

    def __call__(self, done: int, total: int) -> None:
        if self._tty:
            if self._bar is None:
                from tqdm import tqdm

                self._bar = tqdm(
                    total=total, unit="sample", unit_scale=True, desc="fracsync run",
                    file=self._stream, delay=0.5, leave=False,
                )  # fmt: skip
            self._bar.update(done - self._bar.n)
            return
        elapsed = time.perf_counter() - self._t0
        tenth = (10 * done) // total
        if tenth >= self._next:
            self._next = tenth + 1
            if elapsed >= 1.0:
                eta = elapsed * (total - done) / done
                print(
                    f"fracsync run: {10 * tenth} % ({done * self._dt:.4g} of "
                    f"{(total - 1) * self._dt:.4g} s simulated) after {elapsed:.1f} s, "
                    f"about {eta:.0f} s to go",
                    file=self._stream,
                    flush=True,
                )

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _save_partial(exc: BaseException, stage: Path, settle: float) -> None:
    partial = getattr(exc, "partial", None)
    if partial is not None and len(partial) > 0:
        partial.save(stage, name="partial", settle_time=settle)


def _user_traceback(exc: BaseException) -> str:
    """The traceback of the exception that made ``exc``, without fracsync's own frames."""
    cause = exc.__cause__ or exc
    frames = [
        f for f in traceback.extract_tb(cause.__traceback__) if not f.filename.startswith(_OURS)
    ]
    if not frames:
        return ""
    lines = traceback.format_list(frames)
    return (
        "Traceback (fracsync's own frames left out):\n"
        + "".join(lines)
        + ("".join(traceback.format_exception_only(type(cause), cause)))
    )


_OURS = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _write_result(res: Any, stage: Path, settle: float, *, figures: bool) -> dict[str, Any]:
    """Write a finished run's result, metrics and figures into ``stage``; its metrics."""
    from .._atomic import write_text_atomic
    from .._json import dumps

    res.save(stage, settle_time=settle)
    metrics = res.metrics(settle_time=settle)
    write_text_atomic(stage / "metrics.json", dumps(metrics, indent=2, sort_keys=True))
    if figures:
        from ..viz import plot_control, plot_errors, plot_synchronization, save_figure

        save_figure(plot_synchronization(res), stage / "states.png")
        save_figure(plot_errors(res, zoom=(settle, float(res.t[-1]))), stage / "errors.png")
        save_figure(plot_control(res), stage / "control.png")
    return dict(metrics)


def _cmd_run(args: argparse.Namespace) -> int:
    from .._errors import ConfigError
    from ..experiments._files import write_config
    from ..experiments.closedloop import build_closed_loop, load_toml, resolve_config
    from ..experiments.config import EXAMPLES, explain_base_value, with_module_dirs
    from ..experiments.store import staged_output

    source = str(args.config)
    if str(args.config) in EXAMPLES and not Path(args.config).exists():
        tree: dict[str, Any] = {"experiment": str(args.config)}  # the shipped file as it is
        source = f"{args.config} (shipped)"
    else:
        tree = load_toml(args.config)
    try:
        config = resolve_config(tree, source=source)
        loop = build_closed_loop(config, source=source)  # everything checked before any file
    except ConfigError as exc:  # a base's value that does not fit the file's plant says so
        raise explain_base_value(exc, tree) from None
    settle = float(config["run"].get("settle_time", 2.0))
    out = Path(args.out)
    # Locked, and staged: the folder ends with this run's files only (or is left untouched).
    with staged_output(out, force=args.force) as stage:
        written = with_module_dirs(config, source, out / "config.toml")  # runnable from out/
        write_config(stage / "config.toml", written, f"# Resolved from {source}")
        stopped: KeyboardInterrupt | None = None
        metrics: dict[str, Any] = {}
        bar = None if args.quiet else _RunProgress(float(config["run"]["dt"]))
        try:
            res = loop.run(progress=bar)
        except SimulationDiverged as exc:
            _save_partial(exc, stage, settle)
            print(f"fracsync: {exc}; partial result saved in {out}/partial.npz", file=sys.stderr)
            return 3
        except SimulationError as exc:
            _save_partial(exc, stage, settle)
            print(f"fracsync: error: {exc}", file=sys.stderr)
            print(_user_traceback(exc), file=sys.stderr, end="")
            print(f"fracsync: what was computed is saved in {out}/partial.npz", file=sys.stderr)
            return 1
        except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM: keep what was computed
            _save_partial(exc, stage, settle)
            stopped = exc
        finally:
            if bar is not None:
                bar.close()
        if stopped is None:
            metrics = _write_result(res, stage, settle, figures=not args.no_figures)
    if stopped is not None:
        # A simulation cannot resume mid-way (its fractional memory is not saved): say so.
        what = "interrupted" if type(stopped) is KeyboardInterrupt else "terminated"
        kept = (
            f"what was computed is in {out}/partial.npz; " if (out / "partial.npz").exists() else ""
        )
        print(
            f"fracsync run: {what}; {kept}a run cannot resume mid-way: rerun with --force "
            f"to start it again into {out}",
            file=sys.stderr,
        )
        return 130 if what == "interrupted" else 143
    keys = [k for k in metrics if k.startswith(("mse_", "max_"))]
    print(" ".join(f"{k}={metrics[k]:.4g}" for k in keys))
    print(f"wrote {out}")
    return 0
