"""Reading a compare spec's ``[population]``: the drawn parameters, boxes, choices and grid.

The methods of :class:`PopulationReader`, which :class:`.reader.SpecReader` inherits: every
path is checked against the base config, every distribution against the value it draws.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..._errors import ConfigError
from ..._validation import is_int, is_real
from ..registry import check_value, iter_leaves, lookup_default
from .spec import PopulationParameter

__all__ = ["PopulationReader"]

_POPULATION_META = ("n", "name", "grid")
_DIST_KINDS = ("uniform", "loguniform", "integers", "choice")


class PopulationReader:
    """Reads ``[population]``; errors name the spec's file (``source``) and the key."""

    source: str

    def fail(self, key: str | None, message: str) -> ConfigError:
        return ConfigError(message, source=self.source, key=key)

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
                out += PopulationReader.population_leaves(v, path + ".")
            else:
                out.append((path, v))
        return out

    def population(
        self, table: Mapping[str, Any], config: Mapping[str, Any], closed_loop: bool
    ) -> tuple[int, tuple[PopulationParameter, ...], tuple[tuple[str, tuple[Any, ...]], ...], str]:
        n = table.get("n")
        if not is_int(n) or n < 1:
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
                    and all(is_real(v) for v in c)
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
            if not (pair_ok and all(is_int(v) for v in args) and args[0] <= args[1]):
                raise self.fail(
                    key, f"integers: expected [lo, hi], integers, lo <= hi, got {args!r}"
                )
            self.value(default, args[0], key)
            return PopulationParameter(path, kind, (int(args[0]), int(args[1])), tuple(also))
        if not (pair_ok and all(is_real(v) for v in args) and args[0] <= args[1]):
            raise self.fail(key, f"{kind}: expected [a, b], finite numbers, a <= b, got {args!r}")
        if kind == "loguniform" and args[0] <= 0:
            raise self.fail(key, f"loguniform: expected 0 < a <= b, got {args!r}")
        self.value(default, float(args[0]), key)
        return PopulationParameter(path, kind, (float(args[0]), float(args[1])), tuple(also))
