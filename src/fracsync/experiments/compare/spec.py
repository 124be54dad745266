"""Compare specs: the variants, the population and the comparisons of ``fracsync compare``.

The data of a read spec, and nothing that reads one: :func:`~.reader.load_compare_spec` reads
a TOML spec (or a dict) and checks all of it before anything runs (:mod:`.reader`, which
imports this module, never the other way round); :class:`CompareSpec` then knows every run
of the comparison: its config, its draw's values and its seed (see
:mod:`fracsync.experiments.compare` and ``docs/compare.md``).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..registry import set_path

__all__ = [
    "CLOSED_LOOP_EXPERIMENT",
    "CLOSED_LOOP_METRICS",
    "CompareSpec",
    "Comparison",
    "PopulationParameter",
    "describe_knowledge",
    "draw_population",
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

#: The keys of a spec that define the runs (the rest only changes the statistics).
_RUN_KEYS = ("base", "root_seed", "window", "save_trajectories", "common", "variants", "population")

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


def draw_population(
    population: tuple[PopulationParameter, ...] | list[PopulationParameter], root_seed: int, j: int
) -> dict[str, Any]:
    """Draw ``j`` of a population: its values by path (``also`` paths included).

    The values come from ``default_rng(SeedSequence(root_seed, spawn_key=(j, 0)))``, the
    parameters in order (so a draw is the same whatever the number of draws).
    """
    rng = np.random.default_rng(np.random.SeedSequence(root_seed, spawn_key=(j, 0)))
    out: dict[str, Any] = {}
    for p in population:
        value = p.draw(rng)
        out[p.path] = value
        for other in p.also:
            out[other] = copy.deepcopy(value)
    return out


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
        return draw_population(self.population, self.root_seed, j)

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
            from ..closedloop import resolve_config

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
        from ..sweep import RunPoint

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


def describe_knowledge(config: Mapping[str, Any]) -> str:
    """What the controller of a resolved closed-loop ``config`` knows of the plant, in words."""
    ctrl = config.get("controller", {})
    kind = ctrl.get("kind", "synchronizing")
    base = "measured states and D^q y"
    if kind in ("synchronizing", "channels", "channel"):
        est = ctrl.get("estimator", {})
        tde = est.get("tde", {})
        b0 = tde.get("input_gain", 1.0) if isinstance(tde, Mapping) else 1.0
        applied = f"the applied u and the nominal input gain {b0}"
        what = {
            "network": "f learned online (fuzzy network)",
            "composite": f"f learned online (fuzzy network) from s and from the TDE ({applied})",
            "tde": f"f + d by time-delay estimation ({applied})",
        }.get(est.get("kind", "network"), "f learned online")
        text = f"{base}; {what if est.get('enabled', True) else 'f not estimated'}"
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
