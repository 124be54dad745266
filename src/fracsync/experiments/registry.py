"""The experiment registry: named callables ``run(config, seed) -> RunOutput`` with defaults.

An experiment declares its parameters once, as a nested dict of defaults. Sweeps and other
drivers address a parameter by its dotted path (``"controller.gamma"``); the registry checks
that the path exists in the defaults and that a value has a compatible type, which is how an
unknown or mistyped parameter is caught before anything runs.
"""

from __future__ import annotations

import copy
import importlib
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .targets import BUILTIN_EXPERIMENTS

__all__ = [
    "Experiment",
    "ExperimentCheck",
    "ExperimentFunc",
    "RunOutput",
    "check_value",
    "get_experiment",
    "iter_leaves",
    "list_experiments",
    "lookup_default",
    "merge_config",
    "register_experiment",
    "set_path",
]

#: The modules of :data:`BUILTIN_EXPERIMENTS`, in lookup order.
BUILTIN_MODULES: tuple[str, ...] = tuple(dict.fromkeys(BUILTIN_EXPERIMENTS.values()))

#: Python types a parameter value may have (TOML's, minus dates).
_SCALARS = (bool, int, float, str)


@dataclass(frozen=True)
class RunOutput:
    """What one run of an experiment returns.

    Attributes
    ----------
    metrics
        Scalar results by name (converted to ``float``), one column each in a sweep's summary.
    trajectories
        Optional arrays by name, saved per run (``.npz``) when a sweep asks for them.
    """

    metrics: Mapping[str, float]
    trajectories: Mapping[str, NDArray[Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        metrics: dict[str, float] = {}
        for name, value in dict(self.metrics).items():
            if not isinstance(name, str) or not name:
                raise TypeError(f"metric names must be non-empty strings, got {name!r}")
            try:
                metrics[name] = float(value)
            except (TypeError, ValueError):
                raise TypeError(f"metric {name!r} must be a real number, got {value!r}") from None
        trajectories = {str(k): np.asarray(v) for k, v in dict(self.trajectories).items()}
        object.__setattr__(self, "metrics", metrics)
        object.__setattr__(self, "trajectories", trajectories)


ExperimentFunc = Callable[[dict[str, Any], np.random.SeedSequence], RunOutput]

#: ``check(config, given, seed, source)``: see :attr:`Experiment.check`.
ExperimentCheck = Callable[
    [Mapping[str, Any], Mapping[str, Any], np.random.SeedSequence, str], None
]


@dataclass(frozen=True)
class Experiment:
    """A registered experiment.

    Attributes
    ----------
    name
        The registry name, as written in a sweep spec (``experiment = "..."``).
    func
        ``func(config, seed) -> RunOutput``.
    defaults
        Nested dict of every parameter with its default value; it fixes the parameter names
        and types that configs may use.
    module
        The module that defines ``func``; worker processes import it to find the experiment.
    check
        ``check(config, given, seed, source)``, or ``None``: raises a
        :class:`~fracsync.ConfigError` naming the config's key when ``func`` would refuse
        ``config`` (the full config of a run; ``given`` the values a spec sets in it, nested;
        ``seed`` the run's), without running it. Drivers call it on every run before the first.
    """

    name: str
    func: ExperimentFunc
    defaults: Mapping[str, Any]
    module: str
    check: ExperimentCheck | None = None

    def config(self, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Return the defaults with ``overrides`` (nested, already validated) merged in."""
        return merge_config(self.defaults, overrides or {})

    def __call__(self, config: dict[str, Any], seed: np.random.SeedSequence) -> RunOutput:
        out = self.func(config, seed)
        if not isinstance(out, RunOutput):
            raise TypeError(
                f"experiment {self.name!r} must return a RunOutput, got {type(out).__name__}"
            )
        return out


_REGISTRY: dict[str, Experiment] = {}


def register_experiment(
    name: str, *, defaults: Mapping[str, Any], check: ExperimentCheck | None = None
) -> Callable[[ExperimentFunc], ExperimentFunc]:
    """Register ``run(config, seed) -> RunOutput`` under ``name`` (a decorator).

    Parameters
    ----------
    name
        The registry name. Registering the same function again (a module re-import) replaces
        the entry; a different function under a taken name is an error.
    defaults
        Nested dict of the experiment's parameters and their defaults. Leaves must be
        ``bool``, ``int``, ``float``, ``str`` or lists of those (``None`` accepts any value).
    check
        Checks a run's values before anything runs (see :attr:`Experiment.check`); without
        it, only the values' types are checked (against ``defaults``).

    Returns
    -------
    callable
        The decorator; it returns the function unchanged.

    Examples
    --------
    >>> from fracsync.experiments import RunOutput, register_experiment
    >>> @register_experiment("doc_square", defaults={"x": 2.0})
    ... def square(config, seed):
    ...     return RunOutput(metrics={"y": config["x"] ** 2})
    """
    if not isinstance(name, str) or not name or ":" in name:
        raise ValueError(f"experiment name must be a non-empty string without ':', got {name!r}")
    if not isinstance(defaults, Mapping):
        raise TypeError(f"defaults of {name!r} must be a mapping, got {type(defaults).__name__}")
    for path, value in iter_leaves(defaults):
        if value is not None and not _is_param_value(value):
            raise TypeError(
                f"default {path!r} of {name!r} must be bool, int, float, str, a list of those "
                f"or None, got {value!r}"
            )
    frozen_defaults = copy.deepcopy(dict(defaults))

    def decorator(func: ExperimentFunc) -> ExperimentFunc:
        module = getattr(func, "__module__", None) or "__main__"
        old = _REGISTRY.get(name)
        if old is not None and (old.module, _qualname(old.func)) != (module, _qualname(func)):
            raise ValueError(
                f"experiment {name!r} is already registered by {old.module}.{_qualname(old.func)}"
            )
        _REGISTRY[name] = Experiment(name, func, frozen_defaults, module, check)
        return func

    return decorator


def get_experiment(name: str, module: str | None = None) -> Experiment:
    """Look up a registered experiment.

    Parameters
    ----------
    name
        A registry name, or ``"package.module:name"`` to import that module first.
    module
        A module to import if ``name`` is not registered yet (how workers find experiments
        registered outside fracsync).

    Raises
    ------
    KeyError
        If no such experiment exists; the message lists the known ones.
    """
    if ":" in name:
        module, name = name.split(":", 1)
    # The experiment's own module first: a worker then imports only what its runs need.
    own = [module] if module else []
    if name in BUILTIN_EXPERIMENTS:
        own.append(BUILTIN_EXPERIMENTS[name])
    for mod in (*own, *BUILTIN_MODULES):
        if name in _REGISTRY:
            break
        importlib.import_module(mod)
    try:
        return _REGISTRY[name]
    except KeyError:
        known = ", ".join(sorted(_REGISTRY)) or "(none)"
        raise KeyError(f"unknown experiment {name!r}; known experiments: {known}") from None


def list_experiments() -> list[str]:
    """Names of all registered experiments (the built-in ones included), sorted.

    The built-in ones are listed without importing their modules.
    """
    return sorted(set(BUILTIN_EXPERIMENTS) | set(_REGISTRY))


# -- nested parameter dicts -----------------------------------------------------------------


def iter_leaves(tree: Mapping[str, Any], prefix: str = "") -> Iterator[tuple[str, Any]]:
    """Yield ``(dotted_path, value)`` for every non-table value of a nested dict."""
    for key, value in tree.items():
        path = f"{prefix}{key}"
        if isinstance(value, Mapping):
            yield from iter_leaves(value, path + ".")
        else:
            yield path, value


_MISSING: Any = object()


def lookup_default(defaults: Mapping[str, Any], path: str) -> Any:
    """Return the default at a dotted ``path``.

    Raises
    ------
    KeyError
        If the path does not exist; the message names the first missing part and the keys
        that do exist at that level.
    """
    node: Any = defaults
    done: list[str] = []
    for part in path.split("."):
        if not isinstance(node, Mapping) or part not in node:
            old = path.removeprefix("controller.")
            if done == ["controller"] and isinstance(node, Mapping) and "estimator" in node:
                from ..control.config import MOVED, moved_to

                if old in MOVED:  # a flat key of fracsync 0.x's [controller]
                    raise KeyError(f"unknown parameter {path!r}: {moved_to(old, 'controller.')}")
            where = ".".join(done) or "the top level"
            if isinstance(node, Mapping):
                keys = ", ".join(sorted(node)) or "(none)"
                raise KeyError(f"unknown parameter {path!r}; {where} has: {keys}")
            raise KeyError(f"unknown parameter {path!r}; {where} is not a table")
        node = node[part]
        done.append(part)
    return node


def set_path(tree: dict[str, Any], path: str, value: Any) -> None:
    """Set ``tree[a][b][c] = value`` for ``path = "a.b.c"``, creating tables on the way."""
    *parents, last = path.split(".")
    node = tree
    for part in parents:
        node = node.setdefault(part, {})
    node[last] = value


def merge_config(defaults: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Deep-merge ``overrides`` into a copy of ``defaults`` (tables merge, values replace)."""
    out = copy.deepcopy(dict(defaults))
    for key, value in overrides.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge_config(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def check_value(default: Any, value: Any) -> tuple[Any, str | None]:
    """Check ``value`` against the type of ``default``.

    Returns
    -------
    (value, problem)
        The value converted where a conversion is lossless and expected (an ``int`` for a
        ``float`` parameter becomes a ``float``), and ``None``; or the value unchanged and a
        description of what was expected.
    """
    if default is None:
        ok = value is None or _is_param_value(value)
        return value, None if ok else "a bool, int, float, str or list"
    if isinstance(default, bool):
        return value, None if isinstance(value, bool) else "a boolean (true or false)"
    if isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
        return value, None if ok else "an integer"
    if isinstance(default, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value), None
        return value, "a number"
    if isinstance(default, str):
        return value, None if isinstance(value, str) else "a string"
    if isinstance(default, list):
        ok = isinstance(value, list) and _is_param_value(value)
        return (list(value) if ok else value), None if ok else "a list"
    if isinstance(default, Mapping):
        return value, "one of its keys (it is a table of parameters, not a value)"
    return value, f"a value like {default!r}"  # pragma: no cover - guarded at registration


def _is_param_value(value: Any) -> bool:
    if isinstance(value, float):
        return True  # nan/inf are legal values (TOML has them); experiments judge them
    if isinstance(value, _SCALARS):
        return True
    if isinstance(value, list):
        return all(_is_param_value(v) for v in value)
    return False


def _qualname(func: Any) -> str:
    return str(getattr(func, "__qualname__", repr(func)))


def is_finite_number(value: Any) -> bool:
    """True for an int or float (not bool) that is finite."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
