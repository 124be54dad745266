"""Compare specs: the variants, the population and the comparisons of ``fracsync compare``.

:func:`load_compare_spec` reads a TOML spec (or a dict) and checks all of it before anything
runs; :class:`CompareSpec` then knows every run of the comparison: its config, its draw's
values and its seed (see :mod:`fracsync.experiments.compare` and ``docs/compare.md``).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeGuard

import numpy as np

from .._errors import ConfigError
from .registry import (
    check_value,
    get_experiment,
    iter_leaves,
    lookup_default,
    merge_config,
    set_path,
)

__all__ = [
    "CLOSED_LOOP_EXPERIMENT",
    "CLOSED_LOOP_METRICS",
    "CompareSpec",
    "Comparison",
    "PopulationParameter",
    "describe_knowledge",
    "load_compare_spec",
]

#: Metrics compared by default for a closed-loop base (glob patterns, in this order).
CLOSED_LOOP_METRICS = (
    "win_rms_e*",
    "win_max_e*",
    "win_rms_resid*",
    "peak_u*",
    "rms_u*",
    "tv_u*",
    "win_tv_u*",
    "mse_e*",
)

_TOP_KEYS = (
    "base",
    "root_seed",
    "name",
    "window",
    "metrics",
    "higher_is_better",
    "level",
    "save_trajectories",
    "common",
    "variants",
    "population",
    "comparisons",
    "score",
)
#: The keys of a spec that define the runs (the rest only changes the statistics).
_RUN_KEYS = ("base", "root_seed", "window", "save_trajectories", "common", "variants", "population")
_VARIANT_META = ("knows", "label")
_POPULATION_META = ("n", "name", "grid")
_EXAMPLES = ("example1", "example2", "example3")
_DIST_KINDS = ("uniform", "loguniform", "integers", "choice")

#: The registry name of the closed-loop runs of a comparison.
CLOSED_LOOP_EXPERIMENT = "compare_closed_loop"


# -- the spec --------------------------------------------------------------------------------


@dataclass(frozen=True)
class PopulationParameter:
    """One drawn parameter of a population.

    Attributes
    ----------
    path
        Dotted path of the config value drawn (e.g. ``"plant.params.x0"``).
    kind
        ``"uniform"``, ``"loguniform"``, ``"integers"`` or ``"choice"``.
    args
        ``(a, b)`` for a scalar; for a list value (an initial state) drawn ``uniform``, one
        ``(a, b)`` per component (a box); the values of a ``choice``.
    also
        Other paths set to the same drawn value (e.g. the master's delay with the plant's).
    """

    path: str
    kind: str
    args: tuple[Any, ...]
    also: tuple[str, ...] = ()

    @property
    def is_box(self) -> bool:
        """Whether a list value is drawn component by component."""
        return self.kind != "choice" and bool(self.args) and isinstance(self.args[0], tuple)

    def draw(self, rng: np.random.Generator) -> Any:
        """One value from ``rng`` (a box draws its components in order)."""
        if self.is_box:
            return [float(rng.uniform(a, b)) for a, b in self.args]
        if self.kind == "uniform":
            return float(rng.uniform(self.args[0], self.args[1]))
        if self.kind == "loguniform":
            lo, hi = math.log(self.args[0]), math.log(self.args[1])
            return float(math.exp(rng.uniform(lo, hi)))
        if self.kind == "integers":
            return int(rng.integers(self.args[0], self.args[1], endpoint=True))
        return copy.deepcopy(self.args[int(rng.integers(0, len(self.args)))])

    def describe(self) -> str:
        """E.g. ``plant.params.x0 ~ U[-2, 2] x [-2, 2]``."""
        if self.is_box:
            what = " x ".join(f"[{a:g}, {b:g}]" for a, b in self.args)
            text = f"{self.path} ~ U{what}"
        elif self.kind == "choice":
            text = f"{self.path} ~ choice{list(self.args)}"
        else:
            short = {"uniform": "U", "loguniform": "logU", "integers": "int"}[self.kind]
            text = f"{self.path} ~ {short}[{self.args[0]:g}, {self.args[1]:g}]"
        return text + (f" (also {', '.join(self.also)})" if self.also else "")


@dataclass(frozen=True)
class Comparison:
    """One paired comparison: ``B`` against the reference ``A``.

    Attributes
    ----------
    a, b
        Variant names (``a == b`` is allowed: the difference is then exactly 0).
    claim
        The claim's text (default ``"<b> vs <a>"``).
    metrics
        Metric patterns for this comparison (default: the spec's).
    """

    a: str
    b: str
    claim: str
    metrics: tuple[str, ...] | None = None


@dataclass(frozen=True)
class CompareSpec:
    """A validated compare spec (build it with :func:`load_compare_spec`).

    Attributes
    ----------
    base
        The base as written: an example name, a closed-loop config file, or a registered
        experiment.
    closed_loop
        Whether the base is a closed loop (an example or a file): then the runs compute the
        window, effort and residual metrics, and variants are resolved like ``fracsync run``.
    experiment
        The registry name of what each run calls.
    root_seed
        Root of the population's draws and seeds.
    n
        Draws of the population.
    window
        The steady window ``(t0, t1)`` of the ``win_*`` metrics (closed loops), else ``None``.
    metrics, higher_is_better
        Metric patterns compared, and those where a larger value is better.
    score
        Metric patterns of a tuning score: per variant ``sum_m log10(mean over the draws of
        m)`` over the matching metrics (lower is better; the mean counts a draw that bursts,
        the logarithm weighs components of different scales alike), listed in
        ``variants.csv`` as the metric ``score`` and ranked in ``compare.md``; empty: none.
    level
        Confidence level of the intervals (0.95).
    variants
        Each variant's full config (base, ``[common]``, its overrides), before the draws.
    knows, labels
        What each variant knows of the plant, and a display label, by variant.
    population
        The drawn parameters, in spec order.
    grid
        ``(path, values)`` strata crossed with every draw (cartesian, last fastest).
    population_name
        A label of the population (``[population] name``), may be empty.
    comparisons
        The comparisons reported.
    save_trajectories
        Whether runs save ``t``, ``e``, ``u`` (closed loops) or the experiment's arrays.
    name
        The spec's name (for titles), may be empty.
    source
        The file the spec came from, for messages.
    """

    base: str
    closed_loop: bool
    experiment: str
    root_seed: int
    n: int
    window: tuple[float, float] | None
    metrics: tuple[str, ...]
    higher_is_better: tuple[str, ...]
    score: tuple[str, ...]
    level: float
    variants: Mapping[str, Mapping[str, Any]]
    knows: Mapping[str, str]
    labels: Mapping[str, str]
    population: tuple[PopulationParameter, ...]
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    population_name: str
    comparisons: tuple[Comparison, ...]
    save_trajectories: bool
    name: str
    source: str
    raw: Mapping[str, Any] = field(repr=False)
    text: str = field(repr=False)

    @property
    def strata(self) -> list[dict[str, Any]]:
        """The grid points (``[{}]`` without a grid)."""
        paths = [p for p, _ in self.grid]
        return [
            dict(zip(paths, combo, strict=True))
            for combo in itertools.product(*(v for _, v in self.grid))
        ] or [{}]

    def draw(self, j: int) -> dict[str, Any]:
        """The population values of draw ``j`` (by path; ``also`` paths included)."""
        rng = np.random.default_rng(np.random.SeedSequence(self.root_seed, spawn_key=(j, 0)))
        out: dict[str, Any] = {}
        for p in self.population:
            value = p.draw(rng)
            out[p.path] = value
            for other in p.also:
                out[other] = copy.deepcopy(value)
        return out

    def seed(self, j: int) -> np.random.SeedSequence:
        """The seed of every run of draw ``j`` (noise, random delay)."""
        return np.random.SeedSequence(self.root_seed, spawn_key=(j, 1))

    def describe_population(self) -> str:
        """One line: the label, ``n``, the root seed and each drawn parameter."""
        parts = [f"n={self.n}, root_seed={self.root_seed}"]
        parts += [p.describe() for p in self.population]
        if self.grid:
            parts.append("grid " + ", ".join(f"{p} in {list(v)}" for p, v in self.grid))
        text = "; ".join(parts)
        return f"{self.population_name}: {text}" if self.population_name else text

    def run_config(self, variant: str, j: int, stratum: Mapping[str, Any]) -> dict[str, Any]:
        """The config given to the experiment for ``variant`` on draw ``j`` at ``stratum``."""
        config = copy.deepcopy(dict(self.variants[variant]))
        for path, value in {**stratum, **self.draw(j)}.items():
            set_path(config, path, copy.deepcopy(value))
        if self.closed_loop:
            from .closedloop import resolve_config

            # re-resolved: the controller's step follows run.dt, a new system drops params
            config = resolve_config(config, source=self.source)
            return {
                "config": config,
                "window": list(self.window or (0.0, 0.0)),
                "save_trajectories": self.save_trajectories,
            }
        return config

    def points(self) -> list[Any]:
        """Every run: strata, then draws, then variants (a draw's pairs finish together).

        Variants with the same config on a draw share one run.
        """
        from .sweep import RunPoint

        out: list[RunPoint] = []
        seen: set[str] = set()
        for stratum in self.strata:
            for j in range(self.n):
                drawn = self.draw(j)
                seed = self.seed(j)
                for v in self.variants:
                    config = self.run_config(v, j, stratum)
                    rid = _run_id(self.experiment, config, self.root_seed, j)
                    if rid in seen:
                        continue
                    seen.add(rid)
                    params = {"variant": v, "draw": j, **stratum, **drawn}
                    out.append(RunPoint(len(out), 0, params, config, seed, rid))
        return out

    def run_ids(self) -> dict[tuple[int, str, int], str]:
        """``(stratum index, variant, draw) -> run_id``, every variant included."""
        out = {}
        for s, stratum in enumerate(self.strata):
            for j in range(self.n):
                for v in self.variants:
                    config = self.run_config(v, j, stratum)
                    out[(s, v, j)] = _run_id(self.experiment, config, self.root_seed, j)
        return out


def _run_id(experiment: str, config: Mapping[str, Any], root_seed: int, j: int) -> str:
    payload = {"compare": experiment, "config": config, "seed": [root_seed, j, 1]}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_compare_spec(spec: str | os.PathLike[str] | Mapping[str, Any]) -> CompareSpec:
    """Read and validate a compare spec (TOML file or the same content as a dict).

    Everything is checked before anything runs: keys, types, variant overrides against the
    base (and, for closed loops, that every variant's objects can be built), population
    paths and distributions, comparisons.

    Raises
    ------
    ConfigError
        Naming the file, the key and what was expected.
    """
    import tomli_w

    if isinstance(spec, Mapping):
        raw, source, folder = copy.deepcopy(dict(spec)), "<dict>", Path.cwd()
        try:
            text = tomli_w.dumps(raw)
        except TypeError as exc:
            raise ConfigError(f"cannot be written as TOML: {exc}", source=source) from None
    else:
        source = str(spec)
        folder = Path(spec).resolve().parent
        try:
            text = Path(spec).read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(
                f"cannot read the compare spec: {exc.strerror or exc}", source=source
            ) from None
        try:
            raw = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"not valid TOML: {exc}", source=source) from None
    return _SpecReader(source, folder).read(raw, text)


class _SpecReader:
    """Turns a parsed spec into a :class:`CompareSpec`; problems name file and key."""

    def __init__(self, source: str, folder: Path) -> None:
        self.source = source
        self.folder = folder

    def fail(self, key: str | None, message: str) -> ConfigError:
        return ConfigError(message, source=self.source, key=key)

    def table(self, raw: Mapping[str, Any], key: str, where: str | None = None) -> dict[str, Any]:
        value = raw.get(key, {})
        if not isinstance(value, Mapping):
            raise self.fail(where or key, f"expected a table, got {value!r}")
        return dict(value)

    def read(self, raw: Mapping[str, Any], text: str) -> CompareSpec:
        for key in raw:
            if key not in _TOP_KEYS:
                raise self.fail(key, f"unknown key; expected one of: {', '.join(_TOP_KEYS)}")
        base = raw.get("base")
        if not isinstance(base, str) or not base:
            raise self.fail(
                "base",
                f"expected an example ({', '.join(_EXAMPLES)}), a closed-loop config file "
                f"(*.toml, relative to the spec) or a registered experiment, got {base!r}",
            )
        root_seed = raw.get("root_seed")
        if not _is_int(root_seed) or root_seed < 0:
            raise self.fail("root_seed", f"expected an integer >= 0, got {root_seed!r}")
        name = raw.get("name", "")
        if not isinstance(name, str):
            raise self.fail("name", f"expected a string, got {name!r}")
        save = raw.get("save_trajectories", False)
        if not isinstance(save, bool):
            raise self.fail("save_trajectories", f"expected true or false, got {save!r}")
        level = raw.get("level", 0.95)
        if not _is_real(level) or not 0.0 < float(level) < 1.0:
            raise self.fail("level", f"expected a number in (0, 1), got {level!r}")
        common = self.table(raw, "common")
        variants_raw = self.table(raw, "variants")
        if not variants_raw:
            raise self.fail("variants", "expected at least one [variants.NAME] table")
        closed_loop = base in _EXAMPLES or base.endswith(".toml")
        population_raw = self.table(raw, "population")
        pop_paths = self.population_paths(population_raw)
        if closed_loop:
            base_user = self.closed_loop_base(base)
            variants, experiment, common_cfg = self.closed_loop_variants(
                base_user, common, variants_raw, pop_paths
            )
        else:
            variants, experiment, common_cfg = self.experiment_variants(
                base, common, variants_raw, pop_paths
            )
        knows, labels = self.variant_meta(variants_raw, variants, closed_loop)
        window = self.window(raw.get("window"), closed_loop, common_cfg, variants)
        n, population, grid, pop_name = self.population(population_raw, common_cfg, closed_loop)
        metrics = self.patterns(
            raw, "metrics", CLOSED_LOOP_METRICS if closed_loop else ("*",), allow_empty=False
        )
        higher = self.patterns(raw, "higher_is_better", (), allow_empty=True)
        score = self.patterns(raw, "score", (), allow_empty=True)
        comparisons = self.comparisons(raw.get("comparisons"), list(variants))
        spec = CompareSpec(
            base=base,
            closed_loop=closed_loop,
            experiment=experiment,
            root_seed=int(root_seed),
            n=n,
            window=window,
            metrics=metrics,
            higher_is_better=higher,
            score=score,
            level=float(level),
            variants=variants,
            knows=knows,
            labels=labels,
            population=population,
            grid=grid,
            population_name=pop_name,
            comparisons=comparisons,
            save_trajectories=save,
            name=name,
            source=self.source,
            raw=copy.deepcopy(dict(raw)),
            text=text,
        )
        if closed_loop:
            self.check_buildable(spec)
        return spec

    # -- the base and the variants -----------------------------------------------------------

    def closed_loop_base(self, base: str) -> dict[str, Any]:
        if base in _EXAMPLES:
            return {"experiment": base}
        from .closedloop import load_toml

        path = Path(base)
        if not path.is_absolute():
            path = self.folder / path
        try:
            return load_toml(path)
        except ConfigError as exc:
            raise self.fail("base", str(exc)) from None

    def rekey(self, exc: ConfigError, prefix: str) -> ConfigError:
        """``exc`` (from a closed-loop config) re-addressed into this spec at ``prefix``."""
        message = str(exc)
        head = ": ".join(
            [*([str(exc.source)] if exc.source else []), *([f"key {exc.key!r}"] if exc.key else [])]
        )
        if head and message.startswith(head + ": "):
            message = message[len(head) + 2 :]
        key = f"{prefix}.{exc.key}" if exc.key else prefix
        return self.fail(key, message)

    def closed_loop_variants(
        self,
        base_user: Mapping[str, Any],
        common: Mapping[str, Any],
        variants_raw: Mapping[str, Any],
        pop_paths: Sequence[str],
    ) -> tuple[dict[str, dict[str, Any]], str, dict[str, Any]]:
        from .closedloop import resolve_config

        try:
            common_cfg = resolve_config(merge_config(base_user, common), source=self.source)
        except ConfigError as exc:
            raise self.rekey(exc, "common") from None
        out: dict[str, dict[str, Any]] = {}
        for name, over in variants_raw.items():
            over = self.variant_overrides(name, over, pop_paths)
            try:
                merged = merge_config(merge_config(base_user, common), over)
                resolve_config(merged, source=self.source)
            except ConfigError as exc:
                raise self.rekey(exc, f"variants.{name}") from None
            out[name] = merged
        return out, f"fracsync.experiments.compare:{CLOSED_LOOP_EXPERIMENT}", common_cfg

    def experiment_variants(
        self,
        base: str,
        common: Mapping[str, Any],
        variants_raw: Mapping[str, Any],
        pop_paths: Sequence[str],
    ) -> tuple[dict[str, dict[str, Any]], str, dict[str, Any]]:
        try:
            exp = get_experiment(base)
        except KeyError as exc:
            raise self.fail(
                "base",
                f"{exc.args[0]}; or an example ({', '.join(_EXAMPLES)}), or a closed-loop "
                "config file (*.toml)",
            ) from None
        except ImportError as exc:
            raise self.fail("base", f"cannot import its module: {exc}") from None
        self.check_overrides(exp.defaults, common, "common")
        common_cfg = exp.config(self.converted(exp.defaults, common))
        out: dict[str, dict[str, Any]] = {}
        for name, over in variants_raw.items():
            over = self.variant_overrides(name, over, pop_paths)
            self.check_overrides(exp.defaults, over, f"variants.{name}")
            out[name] = merge_config(common_cfg, self.converted(exp.defaults, over))
        experiment = base if ":" in base else f"{exp.module}:{exp.name}"
        return out, experiment, common_cfg

    def variant_overrides(self, name: str, over: Any, pop_paths: Sequence[str]) -> dict[str, Any]:
        key = f"variants.{name}"
        if not isinstance(over, Mapping):
            raise self.fail(key, f"expected a table of overrides, got {over!r}")
        out = {k: v for k, v in over.items() if k not in _VARIANT_META}
        for path, _ in iter_leaves(out):
            for p in pop_paths:
                if path == p or path.startswith(p + ".") or p.startswith(path + "."):
                    raise self.fail(
                        f"{key}.{path}",
                        f"is drawn by the population ({p}); a drawn value must be the same for "
                        "every variant, so a variant cannot set it",
                    )
        return out

    def check_overrides(
        self, defaults: Mapping[str, Any], over: Mapping[str, Any], at: str
    ) -> None:
        for path, value in iter_leaves(over):
            key = f"{at}.{path}"
            try:
                default = lookup_default(defaults, path)
            except KeyError as exc:
                raise self.fail(key, str(exc.args[0])) from None
            _, problem = check_value(default, value)
            if problem is not None:
                raise self.fail(key, f"expected {problem}, got {value!r} (default {default!r})")

    @staticmethod
    def converted(defaults: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for path, value in iter_leaves(over):
            set_path(out, path, check_value(lookup_default(defaults, path), value)[0])
        return out

    def variant_meta(
        self,
        variants_raw: Mapping[str, Any],
        variants: Mapping[str, Mapping[str, Any]],
        closed_loop: bool,
    ) -> tuple[dict[str, str], dict[str, str]]:
        knows: dict[str, str] = {}
        labels: dict[str, str] = {}
        for name, over in variants_raw.items():
            for meta in _VARIANT_META:
                value = over.get(meta)
                if value is not None and not isinstance(value, str):
                    raise self.fail(f"variants.{name}.{meta}", f"expected a string, got {value!r}")
            auto = ""
            if closed_loop:
                from .closedloop import resolve_config

                auto = describe_knowledge(resolve_config(variants[name], source=self.source))
            knows[name] = str(over.get("knows") or auto)
            labels[name] = str(over.get("label") or name)
        return knows, labels

    def check_buildable(self, spec: CompareSpec) -> None:
        """Build every variant's loop on draw 0 (refused gains, bad params, before any run)."""
        from .closedloop import build_closed_loop

        stratum = spec.strata[0]
        for name in spec.variants:
            try:
                config = spec.run_config(name, 0, stratum)["config"]
                build_closed_loop(config, spec.seed(0), source=self.source)
            except ConfigError as exc:
                raise self.rekey(exc, f"variants.{name}") from None

    # -- window, metrics, comparisons --------------------------------------------------------

    def window(
        self,
        value: Any,
        closed_loop: bool,
        common: Mapping[str, Any],
        variants: Mapping[str, Mapping[str, Any]],
    ) -> tuple[float, float] | None:
        if not closed_loop:
            if value is not None:
                raise self.fail(
                    "window",
                    "only a closed-loop base (an example or a config file) has a steady window; "
                    "a registered experiment computes its own metrics",
                )
            return None
        if value is None:
            run = common["run"]
            t0, t1 = float(run.get("settle_time", 0.0)), float(run["t_final"])
            if not 0.0 <= t0 < t1:
                raise self.fail(
                    "window",
                    f"missing, and the base's run.settle_time ({t0!r}) is not before its "
                    f"run.t_final ({t1!r}); expected window = [t0, t1] (s)",
                )
            value = [t0, t1]
        if not (
            isinstance(value, list) and len(value) == 2 and all(_is_real(v) for v in value)
        ) or not (0.0 <= value[0] < value[1]):
            raise self.fail("window", f"expected [t0, t1] with 0 <= t0 < t1 (s), got {value!r}")
        from .closedloop import resolve_config

        for name, cfg in variants.items():
            t_final = float(resolve_config(cfg, source=self.source)["run"]["t_final"])
            if value[1] > t_final * (1 + 1e-12):
                raise self.fail(
                    "window",
                    f"ends at {value[1]!r} s, after the horizon of variant {name!r} "
                    f"(run.t_final = {t_final!r})",
                )
        return float(value[0]), float(value[1])

    def patterns(
        self, raw: Mapping[str, Any], key: str, default: Sequence[str], *, allow_empty: bool
    ) -> tuple[str, ...]:
        value = raw.get(key)
        if value is None:
            return tuple(default)
        if not (isinstance(value, list) and all(isinstance(v, str) and v for v in value)):
            raise self.fail(key, f"expected a list of metric names or patterns, got {value!r}")
        if not value and not allow_empty:
            raise self.fail(key, "expected at least one metric name or pattern")
        return tuple(value)

    def comparisons(self, value: Any, names: Sequence[str]) -> tuple[Comparison, ...]:
        if value is None:
            if len(names) < 2:
                raise self.fail(
                    "variants",
                    "expected at least two variants, or [[comparisons]] naming a and b",
                )
            ref = names[0]
            return tuple(Comparison(ref, b, f"{b} vs {ref}") for b in names[1:])
        if not isinstance(value, list) or not value:
            raise self.fail("comparisons", "expected a non-empty array of tables [[comparisons]]")
        out = []
        for i, item in enumerate(value):
            key = f"comparisons[{i}]"
            if not isinstance(item, Mapping):
                raise self.fail(key, f"expected a table with a and b, got {item!r}")
            for k in item:
                if k not in ("a", "b", "claim", "metrics"):
                    raise self.fail(f"{key}.{k}", "unknown key; expected a, b, claim, metrics")
            for side in ("a", "b"):
                if item.get(side) not in names:
                    raise self.fail(
                        f"{key}.{side}",
                        f"expected the name of a variant ({', '.join(names)}), "
                        f"got {item.get(side)!r}",
                    )
            claim = item.get("claim", f"{item['b']} vs {item['a']}")
            if not isinstance(claim, str) or not claim:
                raise self.fail(f"{key}.claim", f"expected a non-empty string, got {claim!r}")
            metrics = None
            if "metrics" in item:
                metrics = self.patterns(item, "metrics", (), allow_empty=False)
            out.append(Comparison(item["a"], item["b"], claim, metrics))
        return tuple(out)

    # -- the population ----------------------------------------------------------------------

    def population_paths(self, table: Mapping[str, Any]) -> list[str]:
        """Every path the population draws or grids (for the variant check), unvalidated."""
        out = []
        for path, spec in self.population_leaves(table):
            out.append(path)
            if isinstance(spec, Mapping) and isinstance(spec.get("also"), list):
                out += [str(p) for p in spec["also"]]
        grid = table.get("grid", {})
        if isinstance(grid, Mapping):
            out += [path for path, _ in iter_leaves(grid)]
        return out

    @staticmethod
    def population_leaves(table: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
        """``(path, distribution table)``; a table that is no distribution is walked into."""
        out: list[tuple[str, Any]] = []
        for k, v in table.items():
            if not prefix and k in _POPULATION_META:
                continue
            path = prefix + k
            # a distribution names its kind; a table of tables is walked into
            is_dist = isinstance(v, Mapping) and (
                any(d in v for d in _DIST_KINDS)
                or not any(isinstance(x, Mapping) for x in v.values())
            )
            if isinstance(v, Mapping) and not is_dist and v:
                out += _SpecReader.population_leaves(v, path + ".")
            else:
                out.append((path, v))
        return out

    def population(
        self, table: Mapping[str, Any], config: Mapping[str, Any], closed_loop: bool
    ) -> tuple[int, tuple[PopulationParameter, ...], tuple[tuple[str, tuple[Any, ...]], ...], str]:
        n = table.get("n")
        if not _is_int(n) or n < 1:
            raise self.fail(
                "population.n", f"expected the number of draws (integer >= 1), got {n!r}"
            )
        name = table.get("name", "")
        if not isinstance(name, str):
            raise self.fail("population.name", f"expected a string, got {name!r}")
        params = []
        seen: set[str] = set()
        for path, spec in self.population_leaves(table):
            p = self.parameter(path, spec, config)
            for q in (p.path, *p.also):
                if q in seen:
                    raise self.fail(f"population.{path}", f"{q} is drawn twice")
                seen.add(q)
            params.append(p)
        grid_raw = table.get("grid", {})
        if not isinstance(grid_raw, Mapping):
            raise self.fail("population.grid", f"expected a table, got {grid_raw!r}")
        grid = []
        for path, values in iter_leaves(grid_raw):
            key = f"population.grid.{path}"
            if path in seen:
                raise self.fail(key, "already drawn in [population]; use one of the two")
            default = self.default(config, path, key)
            if not isinstance(values, list) or not values:
                raise self.fail(key, f"expected a non-empty list of values, got {values!r}")
            grid.append((path, tuple(self.value(default, v, key) for v in values)))
        return int(n), tuple(params), tuple(grid), name

    def default(self, config: Mapping[str, Any], path: str, key: str) -> Any:
        try:
            value = lookup_default(config, path)
        except KeyError as exc:
            raise self.fail(key, f"{exc.args[0]} (the base's config)") from None
        if isinstance(value, Mapping):
            raise self.fail(key, f"is a table; draw one of: {', '.join(value)}")
        return value

    def value(self, default: Any, value: Any, key: str) -> Any:
        converted, problem = check_value(default, value)
        if problem is not None:
            raise self.fail(key, f"value {value!r}: expected {problem} (default {default!r})")
        return converted

    def parameter(self, path: str, spec: Any, config: Mapping[str, Any]) -> PopulationParameter:
        key = f"population.{path}"
        kinds = ", ".join(_DIST_KINDS)
        if not isinstance(spec, Mapping):
            raise self.fail(
                key,
                f"expected a distribution table like {{ uniform = [0.0, 1.0] }} ({kinds}), "
                f"got {spec!r}",
            )
        default = self.default(config, path, key)
        also = spec.get("also", [])
        if not isinstance(also, list) or not all(isinstance(a, str) for a in also):
            raise self.fail(f"{key}.also", f"expected a list of dotted paths, got {also!r}")
        for other in also:
            other_default = self.default(config, other, f"{key}.also")
            if type(other_default) is not type(default):
                raise self.fail(
                    f"{key}.also",
                    f"{other} has a {type(other_default).__name__} value, {path} a "
                    f"{type(default).__name__}",
                )
        kinds_given = [k for k in spec if k != "also"]
        if len(kinds_given) != 1 or kinds_given[0] not in _DIST_KINDS:
            raise self.fail(key, f"expected one distribution ({kinds}), got {dict(spec)!r}")
        kind = kinds_given[0]
        args = spec[kind]
        if kind == "choice":
            if not isinstance(args, list) or not args:
                raise self.fail(key, f"choice: expected a non-empty list of values, got {args!r}")
            values = tuple(self.value(default, v, f"{key}.choice") for v in args)
            return PopulationParameter(path, kind, values, tuple(also))
        if isinstance(default, list):
            box_ok = (
                kind == "uniform"
                and isinstance(args, list)
                and len(args) == len(default)
                and all(
                    isinstance(c, list)
                    and len(c) == 2
                    and all(_is_real(v) for v in c)
                    and c[0] <= c[1]
                    for c in args
                )
            )
            if not box_ok:
                raise self.fail(
                    key,
                    f"is a list of {len(default)} values: expected a box "
                    f"{{ uniform = [[lo, hi], ...] }} with {len(default)} pairs lo <= hi, or a "
                    f"choice of whole values, got {dict(spec)!r}",
                )
            box = tuple((float(c[0]), float(c[1])) for c in args)
            return PopulationParameter(path, kind, box, tuple(also))
        pair_ok = isinstance(args, list) and len(args) == 2
        if kind == "integers":
            if not (pair_ok and all(_is_int(v) for v in args) and args[0] <= args[1]):
                raise self.fail(
                    key, f"integers: expected [lo, hi], integers, lo <= hi, got {args!r}"
                )
            self.value(default, args[0], key)
            return PopulationParameter(path, kind, (int(args[0]), int(args[1])), tuple(also))
        if not (pair_ok and all(_is_real(v) for v in args) and args[0] <= args[1]):
            raise self.fail(key, f"{kind}: expected [a, b], finite numbers, a <= b, got {args!r}")
        if kind == "loguniform" and args[0] <= 0:
            raise self.fail(key, f"loguniform: expected 0 < a <= b, got {args!r}")
        self.value(default, float(args[0]), key)
        return PopulationParameter(path, kind, (float(args[0]), float(args[1])), tuple(also))


def _is_int(v: Any) -> TypeGuard[int]:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_real(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def describe_knowledge(config: Mapping[str, Any]) -> str:
    """What the controller of a resolved closed-loop ``config`` knows of the plant, in words."""
    ctrl = config.get("controller", {})
    kind = ctrl.get("kind", "synchronizing")
    base = "measured states and D^q y"
    if kind in ("synchronizing", "channels", "channel"):
        what = (
            "f learned online (fuzzy network)" if ctrl.get("use_fhat", True) else "f not estimated"
        )
        text = f"{base}; {what}"
    elif kind == "ideal_estimator":
        text = f"{base}; the slave's exact f (not d)"
    elif kind == "sliding_mode":
        text = f"{base}; f learned online (fuzzy sliding mode)"
    elif kind == "hps":
        bl = config.get("baseline", {})
        if bl.get("model", "plant") == "none":
            text = f"{base}; no model of f"
        elif bl.get("model_params"):
            changed = ", ".join(f"{k}={v}" for k, v in dict(bl["model_params"]).items())
            text = f"{base}; the slave's equations with a model error ({changed}), not d"
        else:
            text = f"{base}; the slave's exact equations (not d)"
    elif kind == "pid":
        text = "measured position error only"
    else:
        text = str(kind)
    u_max = config.get("run", {}).get("u_max", math.inf)
    if not (isinstance(u_max, float) and math.isinf(u_max)):
        text += f"; |u| <= {u_max}"
    return text
