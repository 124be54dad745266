"""Parameter sweeps: one experiment run per point of a grid and/or random samples.

A sweep is described by a small TOML spec (see ``docs/sweeps.md``): an experiment, a root seed,
overrides of its defaults, a grid (cartesian product, in spec order, last key varying fastest),
optional random samples crossed with every grid point, and optional repeats. :func:`run_sweep`
runs every point through any :class:`concurrent.futures.Executor` and writes::

    DIR/spec.toml          the spec, copied (a rerun with a different spec is refused)
    DIR/runs/<run_id>.json one record per finished run (status, error, metrics, timing)
    DIR/runs/<run_id>.npz  its trajectories, when ``save_trajectories = true``
    DIR/summary.csv        one row per finished run: parameters, status, error, metrics
    DIR/timing.csv         wall time, host and process of each run (kept out of the summary)

Every file is written atomically (a temporary file in the same directory, then
:func:`os.replace`), so a killed sweep leaves only complete records and rerunning the same
command skips them. Run ``i`` (points in their deterministic order, repeats innermost) draws its
random streams from ``numpy.random.SeedSequence(root_seed).spawn(n_runs)[i]``, so the summary
does not depend on the executor, the number of workers or the chunking.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import hashlib
import io
import itertools
import json
import math
import os
import signal
import socket
import sys
import threading
import time
import tomllib
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from .._atomic import TMP_PREFIX, atomic_write
from .._errors import ConfigError, SimulationDiverged
from .._json import dumps
from .pool import SerialExecutor, default_workers, open_pool
from .registry import (
    Experiment,
    check_value,
    get_experiment,
    iter_leaves,
    lookup_default,
    set_path,
)
from .store import directory_lock

__all__ = [
    "DISTRIBUTIONS",
    "Distribution",
    "RunPoint",
    "SerialExecutor",
    "SweepError",
    "SweepResult",
    "SweepSpec",
    "load_spec",
    "run_sweep",
]

#: Distributions a ``[random]`` parameter may be drawn from.
DISTRIBUTIONS = ("uniform", "loguniform", "integers", "choice")

#: Statuses a finished run can have.
#: The status of a finished run: ``ok``; ``failed`` (the experiment raised); ``diverged``
#: (:class:`~fracsync.SimulationDiverged`); ``timed_out`` (longer than the sweep's per-run
#: timeout); ``flagged`` (finished, but a metric is beyond the spec's ``metric_bound``).
STATUSES = ("ok", "failed", "diverged", "timed_out", "flagged")

#: The default ``metric_bound``: a finished run with any metric beyond it is ``flagged``.
METRIC_BOUND = 1e8

#: Most runs one sweep may have (the points are built in memory before anything runs).
MAX_RUNS = 1_000_000

#: Environment variables that cap the threads of BLAS/OpenMP in worker processes.
_TOP_KEYS = (
    "experiment",
    "root_seed",
    "save_trajectories",
    "metric_bound",
    "base",
    "grid",
    "random",
    "repeat",
)
_FIXED_COLUMNS = ("run_id", "index", "repeat")
_RESULT_COLUMNS = ("status", "error")


class SweepError(RuntimeError):
    """The executor itself failed (a worker died, the cluster went away); rerun to resume."""


# -- the spec --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Distribution:
    """A distribution of one ``[random]`` parameter.

    Attributes
    ----------
    kind
        One of :data:`DISTRIBUTIONS`: ``uniform = [a, b]`` and ``loguniform = [a, b]`` give
        floats, ``integers = [lo, hi]`` integers with both ends included, ``choice = [...]``
        one of the listed values with equal probability.
    args
        ``(a, b)``, ``(lo, hi)`` or the choices.
    """

    kind: str
    args: tuple[Any, ...]

    def sample(self, rng: np.random.Generator, n: int) -> list[Any]:
        """Draw ``n`` values (as Python scalars) from ``rng``."""
        if self.kind == "uniform":
            return [float(v) for v in rng.uniform(self.args[0], self.args[1], n)]
        if self.kind == "loguniform":
            lo, hi = math.log(self.args[0]), math.log(self.args[1])
            return [float(v) for v in np.exp(rng.uniform(lo, hi, n))]
        if self.kind == "integers":
            return [int(v) for v in rng.integers(self.args[0], self.args[1], n, endpoint=True)]
        return [copy.deepcopy(self.args[int(i)]) for i in rng.integers(0, len(self.args), n)]


@dataclass(frozen=True)
class RunPoint:
    """One run of a sweep.

    Attributes
    ----------
    index
        Position in the sweep's deterministic order; the run's seed is
        ``SeedSequence(root_seed).spawn(n_runs)[index]``.
    repeat
        Which repeat of its parameter point this is (``0 .. seeds - 1``).
    params
        The swept parameters of this run, by dotted path (grid first, then random).
    config
        The full nested config given to the experiment.
    seed
        The run's seed sequence.
    run_id
        A stable hash of the experiment, root seed, index and config: the run's file name.
    """

    index: int
    repeat: int
    params: Mapping[str, Any]
    config: Mapping[str, Any]
    seed: np.random.SeedSequence
    run_id: str


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep specification (build it with :func:`load_spec`).

    Attributes
    ----------
    experiment
        The registry name of the experiment.
    root_seed
        Root of every random stream of the sweep.
    base
        Nested overrides of the experiment's defaults shared by every run.
    grid
        ``(path, values)`` pairs in spec order; their cartesian product, last varying fastest.
    random
        ``(path, distribution)`` pairs in spec order.
    n_random
        Number of random samples (0 without ``[random]``); every grid point is crossed with
        the same samples.
    repeats
        Runs per parameter point, each with its own seed.
    save_trajectories
        Whether runs' trajectories are saved to ``runs/<run_id>.npz``.
    metric_bound
        A finished run with a metric whose magnitude exceeds it (or is infinite) is
        ``flagged``, not ``ok`` (default :data:`METRIC_BOUND`).
    source
        The file the spec came from (or ``"<dict>"``), for messages.
    raw
        The spec as parsed, compared on resume.
    text
        The spec as TOML text, copied to the output directory.
    """

    experiment: str
    root_seed: int
    base: Mapping[str, Any]
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    random: tuple[tuple[str, Distribution], ...]
    n_random: int
    repeats: int
    save_trajectories: bool
    source: str
    raw: Mapping[str, Any] = field(repr=False)
    text: str = field(repr=False)
    metric_bound: float = METRIC_BOUND

    @property
    def parameters(self) -> tuple[str, ...]:
        """The swept parameter paths: grid ones, then random ones."""
        return tuple(p for p, _ in self.grid) + tuple(p for p, _ in self.random)

    @property
    def n_runs(self) -> int:
        """Total number of runs."""
        n_grid = math.prod(len(v) for _, v in self.grid)
        return n_grid * max(self.n_random, 1) * self.repeats

    def points(self) -> list[RunPoint]:
        """Every run, in order: grid points (spec order), random samples, repeats innermost.

        The random samples are drawn once from ``numpy.random.default_rng(root_seed)``, one
        parameter at a time in spec order (``n_random`` draws each).
        """
        exp = get_experiment(self.experiment)
        grid_points = list(itertools.product(*(values for _, values in self.grid)))
        rng = np.random.default_rng(self.root_seed)
        columns = {path: dist.sample(rng, self.n_random) for path, dist in self.random}
        samples: list[dict[str, Any]] = [
            {
                path: check_value(lookup_default(exp.defaults, path), col[j])[0]
                for path, col in columns.items()
            }
            for j in range(self.n_random)
        ] or [{}]
        base = exp.config(self.base)
        seeds = np.random.SeedSequence(self.root_seed).spawn(self.n_runs)
        out: list[RunPoint] = []
        for g in grid_points:
            for sample in samples:
                params = dict(zip((p for p, _ in self.grid), g, strict=True)) | sample
                config = copy.deepcopy(base)
                for path, value in params.items():
                    set_path(config, path, copy.deepcopy(value))
                for k in range(self.repeats):
                    i = len(out)
                    out.append(
                        RunPoint(i, k, params, config, seeds[i], _run_id(exp.name, self, i, config))
                    )
        return out


def _run_id(name: str, spec: SweepSpec, index: int, config: Mapping[str, Any]) -> str:
    payload = {"experiment": name, "root_seed": spec.root_seed, "index": index, "config": config}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_spec(spec: str | os.PathLike[str] | Mapping[str, Any]) -> SweepSpec:
    """Read and validate a sweep spec.

    Parameters
    ----------
    spec
        A path to a TOML file, or the same content as a nested dict.

    Returns
    -------
    SweepSpec

    Raises
    ------
    ConfigError
        If the file cannot be read or parsed, or any key is unknown, missing, mistyped or out
        of range; the message names the file, the key and what was expected.
    """
    if isinstance(spec, Mapping):
        raw, source = copy.deepcopy(dict(spec)), "<dict>"
        text = None
    else:
        source = str(spec)
        try:
            text = Path(spec).read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(
                f"cannot read the sweep spec: {exc.strerror or exc}", source=source
            ) from None
        except UnicodeDecodeError as exc:
            raise ConfigError(
                f"not UTF-8 text (byte {exc.start}): a sweep spec is a TOML file", source=source
            ) from None
        try:
            raw = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"not valid TOML: {exc}", source=source) from None
    parsed = _Validator(source).spec(raw)
    if text is None:
        try:
            text = tomli_w.dumps(raw)
        except TypeError as exc:
            raise ConfigError(f"cannot be written as TOML: {exc}", source=source) from None
    return SweepSpec(**parsed, source=source, raw=raw, text=text)


class _Validator:
    """Checks a parsed spec; every problem becomes a ConfigError naming file and key."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str | None, message: str) -> ConfigError:
        return ConfigError(message, source=self.source, key=key)

    def spec(self, raw: Mapping[str, Any]) -> dict[str, Any]:
        for key in raw:
            if key not in _TOP_KEYS:
                raise self.fail(key, f"unknown key; expected one of: {', '.join(_TOP_KEYS)}")
        exp = self.experiment(raw.get("experiment"))
        root_seed = raw.get("root_seed")
        if root_seed is None:
            raise self.fail("root_seed", "missing; expected an integer >= 0 (e.g. root_seed = 0)")
        if not _is_int(root_seed) or root_seed < 0:
            raise self.fail("root_seed", f"expected an integer >= 0, got {root_seed!r}")
        save = raw.get("save_trajectories", False)
        if not isinstance(save, bool):
            raise self.fail("save_trajectories", f"expected true or false, got {save!r}")
        bound = raw.get("metric_bound", METRIC_BOUND)
        if not _is_real(bound) or bound <= 0:
            raise self.fail("metric_bound", f"expected a positive number, got {bound!r}")
        base = self.base(exp, self.table(raw, "base"))
        grid = self.grid(exp, self.table(raw, "grid"))
        n_random, random = self.random(exp, self.table(raw, "random"))
        for path, _ in random:
            if path in dict(grid):
                raise self.fail(f"random.{path}", "already swept in [grid]; sweep it in one only")
        repeat = self.table(raw, "repeat")
        for key in repeat:
            if key != "seeds":
                raise self.fail(f"repeat.{key}", "unknown key; expected only 'seeds'")
        seeds = repeat.get("seeds", 1)
        if not _is_int(seeds) or seeds < 1:
            raise self.fail("repeat.seeds", f"expected an integer >= 1, got {seeds!r}")
        n_grid = math.prod(len(v) for _, v in grid)
        n_runs = n_grid * max(n_random, 1) * int(seeds)
        if n_runs > MAX_RUNS:
            big = "random.n" if n_random > 1 and n_random >= n_grid else "grid"
            big = "repeat.seeds" if seeds > max(n_random, n_grid) else big
            raise self.fail(
                big,
                f"the sweep has {n_runs:,} runs ({n_grid} grid points x {max(n_random, 1)} "
                f"random samples x {seeds} seeds); at most {MAX_RUNS:,} are supported: split it "
                "into several sweeps",
            )
        return {
            "experiment": exp.name,
            "root_seed": int(root_seed),
            "base": base,
            "grid": grid,
            "random": random,
            "n_random": n_random,
            "repeats": int(seeds),
            "save_trajectories": save,
            "metric_bound": float(bound),
        }

    def experiment(self, name: Any) -> Experiment:
        if name is None:
            raise self.fail("experiment", "missing; expected the name of a registered experiment")
        if not isinstance(name, str):
            raise self.fail("experiment", f"expected a string, got {name!r}")
        try:
            return get_experiment(name)
        except KeyError as exc:
            raise self.fail("experiment", str(exc.args[0])) from None
        except ImportError as exc:
            raise self.fail("experiment", f"cannot import its module: {exc}") from None

    def table(self, raw: Mapping[str, Any], key: str) -> Mapping[str, Any]:
        value = raw.get(key, {})
        if not isinstance(value, Mapping):
            raise self.fail(key, f"expected a table ([{key}]), got {value!r}")
        return value

    def param(self, exp: Experiment, path: str, key: str) -> Any:
        try:
            return lookup_default(exp.defaults, path)
        except KeyError as exc:
            msg = str(exc.args[0])
            raise self.fail(key, f"{msg} (parameters of experiment {exp.name!r})") from None

    def value(self, default: Any, value: Any, key: str, what: str = "value") -> Any:
        converted, problem = check_value(default, value)
        if problem is not None:
            raise self.fail(key, f"{what} {value!r}: expected {problem} (default {default!r})")
        return converted

    def base(self, exp: Experiment, base: Mapping[str, Any]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for path, value in iter_leaves(base):
            key = f"base.{path}"
            default = self.param(exp, path, key)
            set_path(out, path, self.value(default, value, key))
        return out

    def leaves(
        self, exp: Experiment, table: Mapping[str, Any], section: str, prefix: str = ""
    ) -> Iterator[tuple[str, Any, Any]]:
        """``(path, spec_value, default)``; a sub-table is walked when the default is a table."""
        for k, value in table.items():
            if section == "random" and not prefix and k == "n":
                continue
            path = prefix + k
            default = self.param(exp, path, f"{section}.{path}")
            if isinstance(value, Mapping) and isinstance(default, Mapping):
                yield from self.leaves(exp, value, section, path + ".")
            else:
                yield path, value, default

    def grid(
        self, exp: Experiment, grid: Mapping[str, Any]
    ) -> tuple[tuple[str, tuple[Any, ...]], ...]:
        out = []
        for path, values, default in self.leaves(exp, grid, "grid"):
            key = f"grid.{path}"
            if isinstance(default, Mapping):
                raise self.fail(
                    key, f"is a table of parameters; sweep one of: {', '.join(default)}"
                )
            if not isinstance(values, list) or not values:
                raise self.fail(key, f"expected a non-empty list of values, got {values!r}")
            checked = tuple(
                self.value(default, v, key, f"value #{j}") for j, v in enumerate(values)
            )
            out.append((path, checked))
        return tuple(out)

    def random(
        self, exp: Experiment, table: Mapping[str, Any]
    ) -> tuple[int, tuple[tuple[str, Distribution], ...]]:
        dists = tuple(
            (path, self.distribution(path, value, default))
            for path, value, default in self.leaves(exp, table, "random")
        )
        n = table.get("n")
        if not dists:
            if n is not None:
                raise self.fail(
                    "random",
                    "n is given but no parameter to sample; add e.g. "
                    '"noise" = { uniform = [0.0, 0.1] }',
                )
            return 0, ()
        if n is None:
            raise self.fail("random.n", "missing; expected the number of samples (integer >= 1)")
        if not _is_int(n) or n < 1:
            raise self.fail("random.n", f"expected an integer >= 1, got {n!r}")
        return int(n), dists

    def distribution(self, path: str, spec: Any, default: Any) -> Distribution:
        key = f"random.{path}"
        known = ", ".join(DISTRIBUTIONS)
        if isinstance(default, Mapping):
            raise self.fail(key, f"is a table of parameters; sample one of: {', '.join(default)}")
        if not isinstance(spec, Mapping) or len(spec) != 1:
            raise self.fail(
                key,
                f"expected a distribution table like {{ uniform = [0.0, 1.0] }} ({known}), "
                f"got {spec!r}",
            )
        ((kind, args),) = spec.items()
        if kind not in DISTRIBUTIONS:
            raise self.fail(key, f"unknown distribution {kind!r}; expected one of: {known}")
        if kind == "choice":
            if not isinstance(args, list) or not args:
                raise self.fail(key, f"choice: expected a non-empty list of values, got {args!r}")
            return Distribution(
                kind, tuple(self.value(default, v, key, f"choice #{j}") for j, v in enumerate(args))
            )
        pair_ok = isinstance(args, list) and len(args) == 2
        if kind == "integers":
            if not (pair_ok and all(_is_int(v) for v in args) and args[0] <= args[1]):
                raise self.fail(
                    key, f"integers: expected [lo, hi], integers with lo <= hi, got {args!r}"
                )
            self.value(default, args[0], key, "integers draw")
            return Distribution(kind, (int(args[0]), int(args[1])))
        if not (pair_ok and all(_is_real(v) for v in args) and args[0] <= args[1]):
            raise self.fail(
                key, f"{kind}: expected [a, b], finite numbers with a <= b, got {args!r}"
            )
        if kind == "loguniform" and args[0] <= 0:
            raise self.fail(key, f"loguniform: expected 0 < a <= b, got {args!r}")
        self.value(default, float(args[0]), key, f"{kind} draw")
        return Distribution(kind, (float(args[0]), float(args[1])))


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_real(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


# -- running one chunk (in a worker) ---------------------------------------------------------


@dataclass(frozen=True)
class _Task:
    """What a worker needs to run one point (picklable, no reference to the spec)."""

    experiment: str
    module: str
    run_id: str
    index: int
    repeat: int
    params: Mapping[str, Any]
    config: Mapping[str, Any]
    seed: np.random.SeedSequence
    save_trajectories: bool
    metric_bound: float = METRIC_BOUND
    timeout: float | None = None


@dataclass(frozen=True)
class _Outcome:
    """A finished run: its JSON record and, if asked for, its trajectories."""

    record: dict[str, Any]
    trajectories: dict[str, np.ndarray] | None


def _run_chunk(tasks: Sequence[_Task]) -> list[_Outcome]:
    """Run several points one after the other (one executor task, to amortise its overhead)."""
    return [_run_one(task) for task in tasks]


class _RunTimedOut(BaseException):
    """Raised by the alarm inside a run that outlived its timeout (not an ``Exception``, so
    that an experiment's own ``except Exception`` cannot swallow it)."""


@contextlib.contextmanager
def _alarm(seconds: float | None) -> Iterator[None]:
    """Raise :class:`_RunTimedOut` in this thread after ``seconds`` (main thread only)."""
    usable = (
        seconds is not None
        and hasattr(signal, "setitimer")
        and threading.current_thread() is threading.main_thread()
    )
    if not usable:
        yield
        return

    def fire(signum: int, frame: Any) -> None:
        raise _RunTimedOut()

    old = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_REAL, float(seconds))  # type: ignore[arg-type]
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)


def provenance() -> dict[str, str]:
    """What computes a run here: the fracsync version, the arithmetic path, numpy's version."""
    from .. import __version__
    from .._jit import jit_default

    return {
        "fracsync": __version__,
        "path": "compiled" if jit_default() else "numpy",
        "numpy": np.__version__,
    }


def _beyond(metrics: Mapping[str, Any], bound: float) -> str:
    """The first metric whose magnitude exceeds ``bound`` (or is infinite), described."""
    for name, value in metrics.items():
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if math.isinf(value) or abs(value) > bound:
                return f"metric {name} = {value:.4g} is beyond the bound {bound:.4g}"
    return ""


def _run_one(task: _Task) -> _Outcome:
    start = time.perf_counter()
    status, error, tb = "ok", "", ""
    metrics: dict[str, float] = {}
    trajectories = None
    try:
        exp = get_experiment(task.experiment, task.module)
        with _alarm(task.timeout):
            out = exp(copy.deepcopy(dict(task.config)), task.seed)
        metrics = dict(out.metrics)
        if task.save_trajectories:
            trajectories = dict(out.trajectories)
        error = _beyond(metrics, task.metric_bound)
        if error:
            status = "flagged"
    except _RunTimedOut:
        status, error = "timed_out", f"longer than the timeout of {task.timeout:g} s"
    except SimulationDiverged as exc:
        status, error = "diverged", str(exc)
    except Exception as exc:  # any failure of one run is data, not a reason to stop the sweep
        status, error, tb = "failed", f"{type(exc).__name__}: {exc}", traceback.format_exc()
    record = {
        "run_id": task.run_id,
        "index": task.index,
        "repeat": task.repeat,
        "experiment": task.experiment,
        "params": dict(task.params),
        "status": status,
        "error": error,
        "metrics": metrics,
        "seed": {"entropy": task.seed.entropy, "spawn_key": list(task.seed.spawn_key)},
        "elapsed_s": time.perf_counter() - start,
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "provenance": provenance(),
        "traceback": tb,
        "trajectories": None,  # set when the file is written (name, size, hash)
    }
    return _Outcome(record, trajectories)


# -- executors -------------------------------------------------------------------------------


def _dask_executor(address: str) -> tuple[Executor, int, Callable[[], None]]:
    try:
        from distributed import Client
    except ImportError as exc:
        raise ImportError(
            "running a sweep on a Dask cluster needs the 'distributed' package: "
            "pip install 'fracsync[dask]'"
        ) from exc
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise SweepError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
    threads = sum(int(w.get("nthreads", 1)) for w in client.scheduler_info()["workers"].values())
    return client.get_executor(pure=False), max(threads, 1), client.close


# -- files -----------------------------------------------------------------------------------


def _write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _write_outcome(runs_dir: Path, outcome: _Outcome) -> None:
    rec = outcome.record
    if outcome.trajectories is not None and not outcome.trajectories:
        rec["trajectories"] = {"file": None}  # asked for, but the run returned none
    elif outcome.trajectories:
        arrays: dict[str, Any] = dict(outcome.trajectories)
        path = atomic_write(
            runs_dir / f"{rec['run_id']}.npz", lambda fh: np.savez_compressed(fh, **arrays)
        )
        # Part of the record: a deleted or damaged file makes the run unfinished on resume.
        rec["trajectories"] = {
            "file": path.name,
            "bytes": path.stat().st_size,
            "sha256": _sha256(path),
        }
    # The JSON is written last: its presence is what marks the run as finished.
    _write_text(runs_dir / f"{rec['run_id']}.json", dumps(rec, indent=1) + "\n")


#: Fields every record must have to count as a finished run.
_RECORD_FIELDS = ("run_id", "index", "status", "error", "metrics", "elapsed_s", "host", "pid")


def _read_record(path: Path, run_id: str, *, trajectories: bool = False) -> dict[str, Any] | None:
    """The record of a finished run, or ``None`` if it is missing, damaged or incomplete.

    A record that lacks a field, or (``trajectories``) whose trajectory file is missing or
    differs from the size and hash recorded, is not finished: the run is computed again.
    """
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    ok = (
        isinstance(rec, dict)
        and all(k in rec for k in _RECORD_FIELDS)
        and rec.get("run_id") == run_id
        and rec.get("status") in STATUSES
        and isinstance(rec.get("metrics"), dict)
    )
    if not ok:
        return None
    if trajectories and rec["status"] in ("ok", "flagged"):
        info = rec.get("trajectories")
        if not isinstance(info, dict) or "file" not in info:
            return None  # computed without saving them: compute again, this time saving
        if info["file"] is None:
            return rec  # the run has no trajectories to save
        npz = path.parent / str(info["file"])
        try:
            if npz.stat().st_size != info.get("bytes") or _sha256(npz) != info.get("sha256"):
                return None
        except OSError:
            return None
    return rec


def _describe(prov: Any) -> str:
    """``fracsync 0.1.0 on the compiled path with numpy 2.4.6`` (or "an older fracsync")."""
    if not isinstance(prov, Mapping):
        return "an older fracsync (no provenance recorded)"
    return (
        f"fracsync {prov.get('fracsync')} on the {prov.get('path')} path with numpy "
        f"{prov.get('numpy')}"
    )


def _spec_differences(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    flat_old, flat_new = dict(iter_leaves(old)), dict(iter_leaves(new))
    keys = sorted(set(flat_old) | set(flat_new))
    return [k for k in keys if flat_old.get(k, _ABSENT) != flat_new.get(k, _ABSENT)]


_ABSENT: Any = object()


def _check_spec_dir(out_dir: Path, spec: SweepSpec, force: bool) -> None:
    saved = out_dir / "spec.toml"
    if saved.exists():
        try:
            old = tomllib.loads(saved.read_text(encoding="utf-8"))
        except (OSError, tomllib.TOMLDecodeError):
            old = {}
        diff = _spec_differences(old, spec.raw)
        if diff and not force:
            raise ConfigError(
                f"differs from the spec {saved} was started with (in: {', '.join(diff)}); "
                "use another output directory, or --force (force=True) to continue with the "
                "new spec (runs whose parameters and index are unchanged are kept)",
                source=spec.source,
                key=diff[0],
            )
        if not diff:
            return
    _write_text(saved, spec.text)


# -- the summary -----------------------------------------------------------------------------


def _format(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list):
        return json.dumps(value)
    return str(value)


def _summary_rows(
    spec: SweepSpec, points: Sequence[RunPoint], records: Mapping[str, Any]
) -> tuple[list[str], list[dict[str, Any]]]:
    metric_names: dict[str, None] = {}
    for p in points:
        if p.run_id in records:
            metric_names.update(dict.fromkeys(records[p.run_id]["metrics"]))
    # The spec's parameters, then any others the points carry (runs built by another driver).
    params = list(dict.fromkeys([*spec.parameters, *(k for p in points for k in p.params)]))
    taken = {*_FIXED_COLUMNS, *params, *_RESULT_COLUMNS}
    metric_cols = {m: (f"metric.{m}" if m in taken else m) for m in metric_names}
    header = [*_FIXED_COLUMNS, *params, *_RESULT_COLUMNS, *metric_cols.values()]
    rows = []
    for p in points:
        rec = records.get(p.run_id)
        if rec is None:
            continue
        row: dict[str, Any] = {"run_id": p.run_id, "index": p.index, "repeat": p.repeat}
        row.update(p.params)
        row["status"], row["error"] = rec["status"], rec["error"]
        for m, col in metric_cols.items():
            row[col] = rec["metrics"].get(m, math.nan)
        rows.append(row)
    return header, rows


def _write_summary(
    out_dir: Path, spec: SweepSpec, points: Sequence[RunPoint], records: Mapping[str, Any]
) -> tuple[Path, list[dict[str, Any]]]:
    header, rows = _summary_rows(spec, points, records)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow([_format(row.get(col)) for col in header])
    path = out_dir / "summary.csv"
    _write_text(path, buf.getvalue())
    timing = io.StringIO()
    tw = csv.writer(timing, lineterminator="\n")
    tw.writerow(["run_id", "index", "elapsed_s", "host", "pid"])
    for p in points:
        rec = records.get(p.run_id)
        if rec is not None:
            tw.writerow([p.run_id, p.index, repr(rec["elapsed_s"]), rec["host"], rec["pid"]])
    _write_text(out_dir / "timing.csv", timing.getvalue())
    return path, rows


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    out_dir
        The output directory.
    summary_path
        ``out_dir / "summary.csv"``.
    rows
        The summary, one dict per finished run in run order (native values, not strings).
    n_runs
        Runs in the sweep.
    n_executed
        Runs computed by this call (the others were already finished).
    counts
        Finished runs by status (``ok``, ``failed``, ``diverged``).
    """

    out_dir: Path
    summary_path: Path
    rows: list[dict[str, Any]]
    n_runs: int
    n_executed: int
    counts: Mapping[str, int]

    def to_dataframe(self) -> Any:
        """The summary as a :class:`pandas.DataFrame` (needs ``fracsync[data]``)."""
        try:
            import pandas as pd
        except ImportError as exc:
            raise ImportError("to_dataframe needs pandas: pip install 'fracsync[data]'") from exc
        return pd.DataFrame(list(self.rows))


# -- the driver ------------------------------------------------------------------------------


def run_sweep(
    spec: str | os.PathLike[str] | Mapping[str, Any] | SweepSpec,
    out_dir: str | os.PathLike[str],
    *,
    executor: Executor | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk_size: int | None = None,
    progress: bool = True,
    force: bool = False,
    retry_failed: bool = False,
    on_run: Callable[[int, int], None] | None = None,
    timeout: float | None = None,
    points: Sequence[RunPoint] | None = None,
) -> SweepResult:
    """Run every point of a sweep that is not finished yet, and write the summary.

    Parameters
    ----------
    spec
        A path to a TOML spec, a dict with the same content, or a :class:`SweepSpec`.
    out_dir
        Output directory (created); rerunning into it resumes the sweep.
    executor
        Any :class:`concurrent.futures.Executor` to run on (left open). Overrides ``workers``
        and ``scheduler``.
    workers
        Size of the local process pool (default: the usable CPUs); ``1`` runs serially in this
        process.
    scheduler
        Address of a Dask scheduler (``"tcp://host:8786"``); needs ``fracsync[dask]``.
    chunk_size
        Runs per executor task (default: about four tasks per worker, at most 16 runs each).
        At most two chunks per worker are in flight; a killed sweep loses at most those.
    progress
        Show a progress bar (only when standard error is a terminal).
    force
        Continue in a directory whose saved spec differs from ``spec``.
    retry_failed
        Run again the runs recorded as failed or diverged.
    on_run
        Called as ``on_run(done, total)`` once the finished runs are known and after each run
        (for a caller's own progress report).
    timeout
        Seconds a run may take; a longer one stops and is recorded ``timed_out`` (enforced in
        the local pool and in serial runs, not on Dask workers, which run tasks in threads).
    points
        The runs to make instead of ``spec.points()``, for a driver that builds its own runs
        on this engine (:func:`fracsync.experiments.compare.run_compare`: variants paired by
        draw). Each needs a unique ``run_id``; ``spec`` then only names the experiment, is
        copied to ``spec.toml`` and is compared on resume.

    Returns
    -------
    SweepResult

    Raises
    ------
    ConfigError
        For a malformed spec, a directory started with another spec, or finished runs in it
        computed by another fracsync version, arithmetic path or numpy (their provenance
        differs; with ``force`` they are computed again); before any run.
    SweepError
        If the executor itself fails (a worker process dies); what finished is kept.
    """
    if not isinstance(spec, SweepSpec):
        spec = load_spec(spec)
    if workers is not None and (not _is_int(workers) or workers < 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if chunk_size is not None and (not _is_int(chunk_size) or chunk_size < 1):
        raise ValueError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    if timeout is not None and not (_is_real(timeout) and timeout > 0):
        raise ValueError(f"timeout must be a positive number of seconds, got {timeout!r}")
    points = spec.points() if points is None else list(points)
    if len({p.run_id for p in points}) != len(points):
        raise ValueError("points must have distinct run_ids")
    exp = get_experiment(spec.experiment)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {str(out)!r} is a file, not a folder")
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    with directory_lock(out, "sweep"):
        _check_spec_dir(out, spec, force)
        for tmp in runs_dir.glob(f"{TMP_PREFIX}*"):  # left by a killed sweep
            with contextlib.suppress(OSError):
                tmp.unlink()
        records: dict[str, Any] = {}
        here = provenance()
        stale: dict[str, dict[str, Any]] = {}
        for p in points:
            rec = _read_record(
                runs_dir / f"{p.run_id}.json", p.run_id, trajectories=spec.save_trajectories
            )
            if rec is None or (retry_failed and rec["status"] != "ok"):
                continue
            if rec.get("provenance") != here:
                stale[p.run_id] = rec
                continue
            records[p.run_id] = rec
        if stale and not force:
            raise ConfigError(
                f"{len(stale)} finished run(s) in {out} were computed by "
                f"{_describe(next(iter(stale.values())).get('provenance'))}, this environment "
                f"is {_describe(here)}; resume where they were computed, use another output "
                "directory, or --force (force=True) to compute them again here",
                source=spec.source,
            )
        pending = [p for p in points if p.run_id not in records]
        if on_run is not None:
            on_run(len(records), len(points))
        n_executed = 0
        try:
            if pending:
                n_executed = _execute(
                    spec,
                    exp,
                    pending,
                    records,
                    runs_dir,
                    executor=executor,
                    workers=workers,
                    scheduler=scheduler,
                    chunk_size=chunk_size,
                    progress=progress,
                    n_total=len(points),
                    on_run=on_run,
                    timeout=timeout,
                )
        finally:
            # After an interrupt, a run may be on disk but not yet in ``records``: the summary
            # describes what is on disk.
            for p in pending:
                if p.run_id not in records and p.run_id not in stale:
                    rec = _read_record(
                        runs_dir / f"{p.run_id}.json", p.run_id, trajectories=spec.save_trajectories
                    )
                    if rec is not None:
                        records[p.run_id] = rec
            path, rows = _write_summary(out, spec, points, records)
    counts = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    return SweepResult(out, path, rows, len(points), n_executed, counts)


def _execute(
    spec: SweepSpec,
    exp: Experiment,
    pending: Sequence[RunPoint],
    records: dict[str, Any],
    runs_dir: Path,
    *,
    executor: Executor | None,
    workers: int | None,
    scheduler: str | None,
    chunk_size: int | None,
    progress: bool,
    n_total: int,
    on_run: Callable[[int, int], None] | None = None,
    timeout: float | None = None,
) -> int:
    """Submit the pending runs in chunks, write each outcome as its chunk returns."""
    cleanup: Callable[[], None] = lambda: None  # noqa: E731
    interrupted = True  # until the loop below completes
    if executor is not None:
        n_workers = int(getattr(executor, "_max_workers", 0) or default_workers())
    elif scheduler is not None:
        executor, n_workers, cleanup = _dask_executor(scheduler)
    elif workers == 1:
        executor, n_workers = SerialExecutor(), 1
    else:
        n_workers = min(workers or default_workers(), len(pending))
        executor, close = open_pool(n_workers)

        def cleanup() -> None:
            # After an interrupt, do not wait for the chunks in flight: their results are lost.
            close(interrupted)

    serial = isinstance(executor, SerialExecutor)
    if chunk_size is None:
        chunk_size = 1 if serial else max(1, min(16, len(pending) // (4 * n_workers)))
    tasks = [
        _Task(
            exp.name,
            exp.module,
            p.run_id,
            p.index,
            p.repeat,
            p.params,
            p.config,
            p.seed,
            spec.save_trajectories,
            spec.metric_bound,
            timeout,
        )
        for p in pending
    ]
    chunks = iter([tasks[i : i + chunk_size] for i in range(0, len(tasks), chunk_size)])
    max_in_flight = 1 if serial else 2 * n_workers
    n_failed = sum(r["status"] != "ok" for r in records.values())
    n_executed = 0

    from tqdm.auto import tqdm

    bar = tqdm(
        total=n_total,
        initial=len(records),
        unit="run",
        desc=f"sweep {exp.name}",
        disable=not (progress and sys.stderr.isatty()),
        dynamic_ncols=True,
    )
    bar.set_postfix(failed=n_failed, remaining=n_total - len(records), refresh=False)
    in_flight: dict[Future[list[_Outcome]], list[_Task]] = {}
    try:

        def submit_next() -> None:
            chunk = next(chunks, None)
            if chunk is not None:
                in_flight[executor.submit(_run_chunk, chunk)] = chunk

        for _ in range(max_in_flight):
            submit_next()
        failure: tuple[list[_Task], Exception] | None = None
        while in_flight:
            done, _ = wait(list(in_flight), return_when=FIRST_COMPLETED)
            for future in sorted(done, key=lambda f: in_flight[f][0].index):
                chunk = in_flight.pop(future)
                try:
                    outcomes = future.result()
                except Exception as exc:
                    # Stop submitting, but keep whatever the chunks in flight still deliver.
                    failure = failure or (chunk, exc)
                    continue
                for outcome in outcomes:
                    _write_outcome(runs_dir, outcome)
                    records[outcome.record["run_id"]] = outcome.record
                    n_executed += 1
                    n_failed += outcome.record["status"] != "ok"
                    bar.update(1)
                    bar.set_postfix(
                        failed=n_failed, remaining=n_total - len(records), refresh=False
                    )
                    if on_run is not None:
                        on_run(len(records), n_total)
                if failure is None:
                    submit_next()
        if failure is not None:
            bad, error = failure
            raise SweepError(
                f"the executor failed on runs {bad[0].index}..{bad[-1].index} "
                f"({type(error).__name__}: {error}); {len(records)} of {n_total} runs are "
                "finished and kept, rerun the same command to resume"
            ) from error
        interrupted = False
    finally:
        for future in in_flight:
            future.cancel()
        bar.close()
        cleanup()
    return n_executed
