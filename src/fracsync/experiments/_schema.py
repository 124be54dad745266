"""The structure of the TOML files, as pydantic models: their tables, key names and types.

:func:`check_file` validates a user's file (the overrides of a shipped example) before it is
merged into its base: an unknown key, a value of the wrong type or a table where a value
belongs (and the reverse) is a :class:`~fracsync.ConfigError` naming the file, the key's
dotted path and what was expected. Numbers are the numerical objects' business: a negative
width or a gain that violates Matignon's condition is refused when the objects are built
(:mod:`fracsync.experiments.closedloop`), by the checks of the dataclasses.

The ``[controller]`` models are generated from the dataclass tree of
:class:`~fracsync.control.ControllerConfig`, so a field added there is a key of the file with no
second list to keep. Every model forbids unknown keys (``extra="forbid"``); values are strict
(``1`` is not ``true``, ``10.0`` is not an integer) and an integer is accepted, as a float,
where a number is expected.

The spec files are checked the same way before their readers look at values and config paths:
a sweep spec (:func:`check_sweep_file`, read by :mod:`fracsync.experiments.sweep.spec`), a
compare spec (:func:`check_compare_file`, :mod:`fracsync.experiments.compare.reader`) and a
tune space (:func:`check_space_file`, :mod:`fracsync.experiments.tune`). Their tables of config
paths (a grid, a population, the searched parameters) are free-form here: the readers check each
path against the base experiment's defaults.

This module imports pydantic, which costs a few hundred milliseconds: it is imported when a file
is checked, not with the command line.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from functools import cache
from typing import Annotated, Any, Literal, Union

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    StrictStr,
    ValidationError,
    create_model,
)

from .._errors import ConfigError

__all__ = [
    "CompareFile",
    "SpaceFile",
    "SweepFile",
    "check_compare_file",
    "check_file",
    "check_space_file",
    "check_sweep_file",
]

#: A number: an integer or a float (not a bool), as a float.
Number = Annotated[StrictInt | StrictFloat, AfterValidator(float)]
#: A scalar TOML value.
Scalar = StrictBool | StrictInt | StrictFloat | StrictStr


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid")


class RunTable(_Table):
    """``[run]``: the horizon, the step, the solver's memory, noise, seed, delays, a limit."""

    t_final: Number | None = None
    dt: Number | None = None
    memory: StrictStr | None = None
    noise: Number | list[Number] | None = None
    seed: StrictInt | None = None
    settle_time: Number | None = None
    tau_random: StrictBool | None = None
    tau_kappa: list[StrictInt] | None = None
    tau_hold: Number | None = None
    u_max: Number | list[Number] | None = None


class SystemTable(_Table):
    """``[master]``, ``[plant]``: a system by name and its keyword arguments."""

    system: StrictStr | None = None
    params: dict[str, Any] | None = None


class ReferenceTable(_Table):
    """``[reference]``: ``"master"`` or a reference signal and its arguments."""

    kind: StrictStr | None = None
    params: dict[str, Any] | None = None


class BaselineTable(_Table):
    """``[baseline]``: a baseline controller's parameters and what a model-based one knows."""

    model: StrictStr | None = None
    model_params: dict[str, Any] | None = None
    params: dict[str, Any] | None = None


# -- [controller], from the dataclasses ------------------------------------------------------


def _field_type(tp: Any, name: str) -> Any:
    """The strict pydantic type of a dataclass field annotation."""
    origin = typing.get_origin(tp)
    if tp is bool:
        return StrictBool
    if tp is int:
        return StrictInt
    if tp is float:
        return Number
    if tp is str or origin is Literal:  # the choices are checked by the dataclass
        return StrictStr
    if origin is Union or origin is types.UnionType:
        args = [_field_type(a, name) for a in typing.get_args(tp) if a is not type(None)]
        return args[0] if len(args) == 1 else Union[tuple(args)]  # noqa: UP007
    if origin is tuple:
        item = typing.get_args(tp)[0]
        if typing.get_origin(item) is tuple:  # a matrix (nested rows) or its diagonal
            return list[list[Number]] | list[Number]
        return list[_field_type(item, name)]  # type: ignore[misc]
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return _model_of(tp)
    raise TypeError(f"no TOML type for the field {name!r} ({tp!r})")  # pragma: no cover


@cache
def _model_of(cls: type) -> type[BaseModel]:
    hints = typing.get_type_hints(cls)
    fields: dict[str, Any] = {
        f.name: (_field_type(hints[f.name], f.name) | None, None) for f in dataclasses.fields(cls)
    }
    return create_model(f"{cls.__name__}Table", __base__=_Table, **fields)


@cache
def _file_model() -> type[BaseModel]:
    from ..control import ControllerConfig

    controller = create_model(
        "ControllerTable", __base__=_model_of(ControllerConfig), kind=(StrictStr | None, None)
    )
    return create_model(
        "ExperimentFile",
        __base__=_Table,
        experiment=(StrictStr | None, None),
        module_dirs=(list[StrictStr] | None, None),
        run=(RunTable | None, None),
        master=(SystemTable | None, None),
        plant=(SystemTable | None, None),
        reference=(ReferenceTable | None, None),
        controller=(controller | None, None),  # type: ignore[arg-type]
        baseline=(BaselineTable | None, None),
    )


# -- errors ------------------------------------------------------------------------------------


def _field_at(loc: tuple[str, ...], root: type[BaseModel]) -> Any:
    """The pydantic field of the key ``loc`` (``None`` past the known tables)."""
    model = _model_at(loc[:-1], root) if loc else None
    return None if model is None else model.model_fields.get(loc[-1])


def _model_at(loc: tuple[str, ...], root: type[BaseModel]) -> type[BaseModel] | None:
    """The model of the table at ``loc`` (``None`` if it is not a table of known keys)."""
    model: Any = root
    for part in loc:
        field = model.model_fields.get(part)
        if field is None:
            return None
        sub = [a for a in _alternatives(field.annotation) if _is_model(a)]
        if not sub:
            return None
        model = sub[0]
    return model


def _is_model(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _alternatives(tp: Any) -> list[Any]:
    """The members of a union (``None`` left out), or ``[tp]``."""
    if typing.get_origin(tp) in (Union, types.UnionType):
        return [a for a in typing.get_args(tp) if a is not type(None)]
    return [tp]


def _base(tp: Any) -> Any:
    while typing.get_origin(tp) is Annotated:
        tp = typing.get_args(tp)[0]
    return tp


def _expected(tp: Any) -> str:
    """What a value of the annotation ``tp`` is, in words."""
    parts: list[str] = []
    for alt in _alternatives(_base(tp)):
        alt = _base(alt)
        origin = typing.get_origin(alt)
        if {_base(a) for a in _alternatives(alt)} == {int, float}:
            parts.append("a number")
        elif alt is int and any(_base(a) is float for a in _alternatives(_base(tp))):
            continue  # an integer or a float: "a number"
        elif alt is bool:
            parts.append("a boolean (true or false)")
        elif alt is int:
            parts.append("an integer")
        elif alt is float:
            parts.append("a number")
        elif alt is str:
            parts.append("a string")
        elif origin is list:
            item = _expected(typing.get_args(alt)[0])
            plural = {"a number": "a list of numbers", "an integer": "a list of integers"}
            rows = item.startswith("a list")
            parts.append("a matrix (a list of rows)" if rows else plural.get(item, "a list"))
        elif origin is dict or _is_model(alt):
            parts.append("a table")
        else:  # pragma: no cover - a type the models above do not use
            parts.append(repr(alt))
    return " or ".join(dict.fromkeys(parts))


def _key(loc: tuple[Any, ...], root: type[BaseModel]) -> tuple[str, ...]:
    """The file's key path of an error location (union branches and list indices dropped)."""
    out: list[str] = []
    model: type[BaseModel] | None = root
    for part in loc:
        if model is None or not isinstance(part, str) or part not in model.model_fields:
            break
        out.append(part)
        model = _model_at(tuple(out), root)
    return tuple(out)


def _given(user: Mapping[str, Any], key: tuple[str, ...]) -> Any:
    node: Any = user
    for part in key:
        node = node.get(part) if isinstance(node, Mapping) else None
    return node


def _message(errors: list[Any], user: Mapping[str, Any], root: type[BaseModel]) -> tuple[str, str]:
    """``(key, what was expected)`` for the first key pydantic refused."""
    first = errors[0]
    if first["type"] == "extra_forbidden":
        table = _key(first["loc"][:-1], root)
        model = _model_at(table, root)
        names = ", ".join(sorted(model.model_fields)) if model is not None else "(none)"
        return ".".join((*table, str(first["loc"][-1]))), f"unknown key; expected one of: {names}"
    path = _key(first["loc"], root)
    field = _field_at(path, root)
    if field is None:
        what = first["msg"]
    else:  # a field may say what it expects in words (its description)
        what = field.description or _expected(field.annotation)
    return ".".join(path), f"expected {what}, got {_given(user, path)!r}"


def _validate(root: type[BaseModel], user: Mapping[str, Any], source: str) -> dict[str, Any]:
    """``user`` validated by ``root``; a refusal is a :class:`ConfigError` naming the key."""
    try:
        model = root.model_validate(dict(user))
    except ValidationError as exc:
        key, what = _message(exc.errors(), user, root)
        raise ConfigError(what, source=source, key=key or None) from None
    out: dict[str, Any] = model.model_dump(exclude_unset=True)
    return out


def check_file(user: Mapping[str, Any], source: str) -> dict[str, Any]:
    """``user`` checked for its structure, key names and types; the values as given.

    Numbers are converted where the file may write an integer for a float (``t_final = 1``).

    Raises
    ------
    ConfigError
        Naming ``source``, the key and what was expected.
    """
    return _validate(_file_model(), user, source)


# -- the spec files: sweep, compare, tune ------------------------------------------------------
# Their tables of config paths (a grid, a population, the searched parameters) are checked
# against the base experiment's defaults by their readers; here: the keys and the types.


class RepeatTable(_Table):
    """A sweep's ``[repeat]``."""

    seeds: StrictInt | None = Field(None, description="an integer >= 1")


class SweepFile(_Table):
    """A sweep spec (``fracsync sweep``)."""

    experiment: StrictStr | None = Field(
        None, description="the name of a registered experiment (a string)"
    )
    root_seed: StrictInt | None = Field(None, description="an integer >= 0 (e.g. root_seed = 0)")
    save_trajectories: StrictBool | None = Field(None, description="true or false")
    metric_bound: Number | None = Field(None, description="a positive number")
    base: dict[str, Any] | None = None
    grid: dict[str, Any] | None = None
    random: dict[str, Any] | None = None
    repeat: RepeatTable | None = None


def check_sweep_file(raw: Mapping[str, Any], source: str) -> dict[str, Any]:
    """A sweep spec's keys and types (:class:`SweepFile`); raises :class:`ConfigError`."""
    return _validate(SweepFile, raw, source)


_PATTERNS = "a list of metric names or patterns"


class CompareFile(_Table):
    """A compare spec (``fracsync compare``)."""

    base: StrictStr | None = Field(
        None,
        description="an example, a closed-loop config file (*.toml, relative to the spec) or a "
        "registered experiment (a string)",
    )
    root_seed: StrictInt | None = Field(None, description="an integer >= 0")
    name: StrictStr | None = None
    window: list[Number] | None = Field(None, description="[t0, t1] with 0 <= t0 < t1 (s)")
    metrics: list[StrictStr] | None = Field(None, description=_PATTERNS)
    higher_is_better: list[StrictStr] | None = Field(None, description=_PATTERNS)
    score: list[StrictStr] | None = Field(None, description=_PATTERNS)
    level: Number | None = Field(None, description="a number in (0, 1)")
    save_trajectories: StrictBool | None = Field(None, description="true or false")
    common: dict[str, Any] | None = None
    variants: dict[str, Any] | None = None
    population: dict[str, Any] | None = None
    comparisons: list[dict[str, Any]] | None = Field(
        None, description="a non-empty array of tables [[comparisons]]"
    )


def check_compare_file(raw: Mapping[str, Any], source: str) -> dict[str, Any]:
    """A compare spec's keys and types (:class:`CompareFile`); raises :class:`ConfigError`."""
    return _validate(CompareFile, raw, source)


class DrawsTable(_Table):
    """A tune space's ``[tuning]`` or ``[heldout]``: the population's seed and size."""

    root_seed: StrictInt | None = Field(None, description="an integer >= 0")
    n: StrictInt | None = Field(None, description="an integer >= 2")


class SpaceFile(_Table):
    """A tune space (``fracsync tune --space``)."""

    trials: StrictInt | None = Field(None, description="an integer >= 1")
    metrics: list[StrictStr] | None = Field(None, description="a list of metric names")
    window: list[Number] | None = Field(None, description="[t0, t1] with 0 <= t0 < t1")
    t_final: Number | None = Field(None, description="a positive number of seconds")
    sampler_seed: StrictInt | None = Field(None, description="an integer >= 0")
    tuning: DrawsTable | None = None
    heldout: DrawsTable | None = None
    population: dict[str, Any] | None = Field(None, description="a table of drawn values")
    params: dict[str, Any] | None = Field(
        None, description="a table naming at least one parameter to search"
    )


def check_space_file(raw: Mapping[str, Any], source: str) -> dict[str, Any]:
    """A tune space's keys and types (:class:`SpaceFile`); raises :class:`ConfigError`."""
    return _validate(SpaceFile, raw, source)
