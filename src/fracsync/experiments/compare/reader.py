"""Reading a compare spec: every key checked before anything runs, errors naming file and key.

:class:`SpecReader` turns the parsed TOML (or a dict) into a
:class:`~fracsync.experiments.compare.spec.CompareSpec`; :func:`~.spec.load_compare_spec` is
the entry point.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..._errors import ConfigError
from ..._validation import is_real
from .._files import read_toml
from ..config import EXAMPLES as _EXAMPLES
from ..registry import (
    check_value,
    get_experiment,
    iter_leaves,
    lookup_default,
    merge_config,
    set_path,
)
from .population import PopulationReader
from .spec import (
    CLOSED_LOOP_EXPERIMENT,
    CLOSED_LOOP_METRICS,
    CompareSpec,
    Comparison,
    describe_knowledge,
)

__all__ = ["SpecReader", "load_compare_spec"]

_VARIANT_META = ("knows", "label")


class SpecReader(PopulationReader):
    """Turns a parsed spec into a :class:`CompareSpec`; problems name file and key.

    The ``[population]`` table is read by the methods of :class:`.population.PopulationReader`.
    """

    def __init__(self, source: str, folder: Path) -> None:
        self.source = source
        self.folder = folder

    def table(self, raw: Mapping[str, Any], key: str, where: str | None = None) -> dict[str, Any]:
        value = raw.get(key, {})
        if not isinstance(value, Mapping):
            raise self.fail(where or key, f"expected a table, got {value!r}")
        return dict(value)

    def read(self, raw: Mapping[str, Any], text: str) -> CompareSpec:
        from .._schema import check_compare_file  # pydantic: keys and types

        check_compare_file(raw, self.source)
        base = raw.get("base")
        if not isinstance(base, str) or not base:
            raise self.fail(
                "base",
                f"expected an example ({', '.join(_EXAMPLES)}), a closed-loop config file "
                f"(*.toml, relative to the spec) or a registered experiment, got {base!r}",
            )
        root_seed = raw.get("root_seed")
        if root_seed is None or root_seed < 0:
            raise self.fail("root_seed", f"expected an integer >= 0, got {root_seed!r}")
        name = raw.get("name", "")
        save = raw.get("save_trajectories", False)
        level = raw.get("level", 0.95)
        if not 0.0 < float(level) < 1.0:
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
        from ..closedloop import load_toml

        path = Path(base)
        if not path.is_absolute():
            path = self.folder / path
        try:
            return load_toml(path)
        except ConfigError as exc:
            raise self.fail("base", str(exc)) from None

    @staticmethod
    def bare(exc: ConfigError) -> str:
        """The message of ``exc`` without its file and key."""
        message = str(exc)
        head = ": ".join(
            [*([str(exc.source)] if exc.source else []), *([f"key {exc.key!r}"] if exc.key else [])]
        )
        if head and message.startswith(head + ": "):
            message = message[len(head) + 2 :]
        return message

    def rekey(self, exc: ConfigError, prefix: str) -> ConfigError:
        """``exc`` (from a closed-loop config) re-addressed into this spec at ``prefix``."""
        key = f"{prefix}.{exc.key}" if exc.key else prefix
        return self.fail(key, self.bare(exc))

    def closed_loop_variants(
        self,
        base_user: Mapping[str, Any],
        common: Mapping[str, Any],
        variants_raw: Mapping[str, Any],
        pop_paths: Sequence[str],
    ) -> tuple[dict[str, dict[str, Any]], str, dict[str, Any]]:
        from ..closedloop import resolve_config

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
                from ..closedloop import resolve_config

                auto = describe_knowledge(resolve_config(variants[name], source=self.source))
            knows[name] = str(over.get("knows") or auto)
            labels[name] = str(over.get("label") or name)
        return knows, labels

    def check_buildable(self, spec: CompareSpec) -> None:
        """Build every run's loop: each variant on each stratum and draw (refused gains, bad
        params, a grid or drawn value out of range), before any run.

        An error names the key that set the value: the grid's, the population's (with the
        drawn value), or else the variant's.
        """
        from ..closedloop import build_closed_loop

        grid = [path for path, _ in spec.grid]
        drawn = [path for p in spec.population for path in (p.path, *p.also)]
        for point in spec.points():
            try:
                build_closed_loop(point.config["config"], point.seed, source=self.source)
            except ConfigError as exc:
                key = exc.key or ""
                for prefix, paths in (("population.grid", grid), ("population", drawn)):
                    for path in paths:
                        if key == path or key.startswith(f"{path}.") or path.startswith(f"{key}."):
                            message = f"value {point.params[path]!r}: {self.bare(exc)}"
                            raise self.fail(f"{prefix}.{path}", message) from None
                raise self.rekey(exc, f"variants.{point.params['variant']}") from None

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
            isinstance(value, list) and len(value) == 2 and all(is_real(v) for v in value)
        ) or not (0.0 <= value[0] < value[1]):
            raise self.fail("window", f"expected [t0, t1] with 0 <= t0 < t1 (s), got {value!r}")
        from ..closedloop import resolve_config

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
        text, raw = read_toml(spec, "compare spec")
    return SpecReader(source, folder).read(raw, text)
