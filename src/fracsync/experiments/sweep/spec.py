"""The sweep spec: what runs, in which order, with which seeds (:func:`load_spec`).

A spec names an experiment, a root seed, overrides of its defaults, a grid (cartesian product,
in spec order, last key varying fastest), optional random samples crossed with every grid
point, and optional repeats. :meth:`SweepSpec.points` lists every run; run ``i`` draws its
random streams from ``numpy.random.SeedSequence(root_seed).spawn(n_runs)[i]``, and its
``run_id`` is a hash of the experiment, the root seed, ``i`` and its full configuration.
Every problem is a :class:`~fracsync.ConfigError` naming the file, the key and what was
expected, before anything runs.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import tomli_w

from ..._errors import ConfigError
from ..._validation import is_int, is_real
from ..registry import (
    Experiment,
    check_value,
    get_experiment,
    iter_leaves,
    lookup_default,
    set_path,
)

__all__ = [
    "DISTRIBUTIONS",
    "MAX_RUNS",
    "METRIC_BOUND",
    "Distribution",
    "RunPoint",
    "SweepSpec",
    "load_spec",
]

#: The default ``metric_bound``: a finished run with any metric beyond it is ``flagged``.
METRIC_BOUND = 1e8

#: Most runs one sweep may have (the points are built in memory before anything runs).
MAX_RUNS = 1_000_000


#: Distributions a ``[random]`` parameter may be drawn from.
DISTRIBUTIONS = ("uniform", "loguniform", "integers", "choice")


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
        from .._files import read_toml

        source = str(spec)
        text, raw = read_toml(spec, "sweep spec")
    parsed = _Validator(source).spec(raw)
    if text is None:
        try:
            text = tomli_w.dumps(raw)
        except TypeError as exc:
            raise ConfigError(f"cannot be written as TOML: {exc}", source=source) from None
    out = SweepSpec(**parsed, source=source, raw=raw, text=text)
    _Validator(source).runs(out)
    return out


class _Validator:
    """Checks a parsed spec; every problem becomes a ConfigError naming file and key."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str | None, message: str) -> ConfigError:
        return ConfigError(message, source=self.source, key=key)

    def spec(self, raw: Mapping[str, Any]) -> dict[str, Any]:
        from .._schema import check_sweep_file  # pydantic: keys and types

        raw = check_sweep_file(raw, self.source)
        if "experiment" not in raw:
            raise self.fail("experiment", "missing; expected the name of a registered experiment")
        exp = self.experiment(raw["experiment"])
        root_seed = raw.get("root_seed")
        if root_seed is None:
            raise self.fail("root_seed", "missing; expected an integer >= 0 (e.g. root_seed = 0)")
        if root_seed < 0:
            raise self.fail("root_seed", f"expected an integer >= 0, got {root_seed!r}")
        save = raw.get("save_trajectories", False)
        bound = raw.get("metric_bound", METRIC_BOUND)
        if not (math.isfinite(bound) and bound > 0):
            raise self.fail("metric_bound", f"expected a positive number, got {bound!r}")
        base = self.base(exp, raw.get("base", {}))
        grid = self.grid(exp, raw.get("grid", {}))
        n_random, random = self.random(exp, raw.get("random", {}))
        for path, _ in random:
            if path in dict(grid):
                raise self.fail(f"random.{path}", "already swept in [grid]; sweep it in one only")
        seeds = raw.get("repeat", {}).get("seeds", 1)
        if seeds < 1:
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

    def runs(self, spec: SweepSpec) -> None:
        """Every run's config checked by its experiment (:attr:`Experiment.check`).

        Each distinct configuration once (repeats share theirs); an error names the spec's
        key that set the value (``grid.*``, ``random.*``, ``base.*``) and the value.
        """
        exp = get_experiment(spec.experiment)
        if exp.check is None:
            return
        for p in spec.points():
            if p.repeat:
                continue
            given = copy.deepcopy(dict(spec.base))
            for path, value in p.params.items():
                set_path(given, path, copy.deepcopy(value))
            try:
                exp.check(p.config, given, p.seed, self.source)
            except ConfigError as exc:
                raise self.at(spec, p, exc) from None

    def at(self, spec: SweepSpec, point: RunPoint, exc: ConfigError) -> ConfigError:
        """``exc`` (about a run's config) re-addressed to the key of the spec that set it."""
        message = str(exc)
        head = ": ".join(
            [*([str(exc.source)] if exc.source else []), *([f"key {exc.key!r}"] if exc.key else [])]
        )
        if head and message.startswith(head + ": "):
            message = message[len(head) + 2 :]
        key = exc.key or ""

        def sets(path: str) -> bool:  # the value at ``path`` holds or is held by ``key``
            return bool(key) and (
                key == path or key.startswith(f"{path}.") or path.startswith(f"{key}.")
            )

        for section, paths in (
            ("grid", [q for q, _ in spec.grid]),
            ("random", [q for q, _ in spec.random]),
        ):
            for path in paths:
                if sets(path):
                    value = point.params[path]
                    return self.fail(f"{section}.{path}", f"value {value!r}: {message}")
        for path, value in iter_leaves(spec.base):
            if sets(path):
                return self.fail(f"base.{path}", f"value {value!r}: {message}")
        at = ", ".join(f"{q} = {v!r}" for q, v in point.params.items())
        return self.fail(
            key or None,
            f"{message} (experiment {spec.experiment!r}'s value" + (f", at {at})" if at else ")"),
        )

    def experiment(self, name: str) -> Experiment:
        try:
            return get_experiment(name)
        except KeyError as exc:
            raise self.fail("experiment", str(exc.args[0])) from None
        except ImportError as exc:
            raise self.fail("experiment", f"cannot import its module: {exc}") from None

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
        if not is_int(n) or n < 1:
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
            if not (pair_ok and all(is_int(v) for v in args) and args[0] <= args[1]):
                raise self.fail(
                    key, f"integers: expected [lo, hi], integers with lo <= hi, got {args!r}"
                )
            self.value(default, args[0], key, "integers draw")
            return Distribution(kind, (int(args[0]), int(args[1])))
        if not (pair_ok and all(is_real(v) for v in args) and args[0] <= args[1]):
            raise self.fail(
                key, f"{kind}: expected [a, b], finite numbers with a <= b, got {args!r}"
            )
        if kind == "loguniform" and args[0] <= 0:
            raise self.fail(key, f"loguniform: expected 0 < a <= b, got {args!r}")
        self.value(default, float(args[0]), key, f"{kind} draw")
        return Distribution(kind, (float(args[0]), float(args[1])))
