"""The experiment file layer: read a TOML file, the shipped examples' defaults, and check a
user's config against its base.

A config names a base (``experiment = "example1"``, the default) and overrides any of its
values; :func:`resolve_config` checks the file's structure before anything is built, with the
pydantic models of :mod:`fracsync.experiments._schema` (the ``[controller]`` ones generated
from the :class:`~fracsync.control.ControllerConfig` tree): an unknown key, a wrong type, one of
0.x's flat ``[controller]`` keys (refused naming its new place) or a controller sampling at
another step than the loop is a :class:`~fracsync.ConfigError` naming the file, the key and
what was expected. The objects a config describes are built, and their numbers checked, by
:mod:`fracsync.experiments.closedloop`.
"""

from __future__ import annotations

import copy
import math
import os
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from .._errors import ConfigError
from .registry import merge_config

__all__ = [
    "EXAMPLES",
    "PRINTED",
    "every_network",
    "example_config",
    "explain_base_value",
    "load_toml",
    "network_preset",
    "printed_preset",
    "resolve_config",
    "with_module_dirs",
]

#: The paper's predictive term and compensator as printed, as overrides of a shipped example:
#: Section 4's psi and NMPC (eq. 51) and the sign compensator of eq. (44). The whole printed
#: method is :func:`printed_preset` (this and the paper's estimator, :func:`network_preset`).
PRINTED: Mapping[str, Any] = {
    "controller": {"predictor": {"kind": "printed"}, "compensator": {"kind": "sign"}}
}

#: Per shipped example, the overrides that give back the paper's estimator (eq. 40: the network
#: learning from ``s``) where the example's recommended configuration uses another: Examples 1
#: and 2 ship the time-delay estimate, Example 1 with ``H = diag(1e6, 1)`` where the network was
#: tuned with ``diag(1000, 1)``. Example 3 ships the network.
_NETWORK_PRESETS: dict[str, Mapping[str, Any]] = {
    "example1": {
        "controller": {
            "estimator": {"kind": "network"},
            "feedback": {"H": [[1000.0, 0.0], [0.0, 1.0]]},
        }
    },
    "example2": {"controller": {"estimator": {"kind": "network"}}},
    "example3": {},
}


def network_preset(example: str) -> dict[str, Any]:
    """Overrides of the shipped ``example`` that run the paper's estimator (eq. 40).

    The network learns ``f`` online from ``s = e^T P b`` alone, with the feedback weight it was
    tuned with; the example's predictive term and compensator are left as they are. The
    reference for what the network does (type-2 against type-1, the fuzzifier, the ablation of
    its parts).
    """
    try:
        return copy.deepcopy(dict(_NETWORK_PRESETS[example]))
    except KeyError:
        raise ValueError(f"unknown example {example!r}; shipped: {', '.join(EXAMPLES)}") from None


def printed_preset(example: str) -> dict[str, Any]:
    """Overrides of the shipped ``example`` that run the paper's method as printed.

    The network estimator of eq. (40) (:func:`network_preset`), Section 4's ``psi`` and NMPC
    (eq. 51) and the sign compensator of eq. (44) (:data:`PRINTED`); the choices the paper
    leaves open stay the example's. Table 1's and Table 2's paper columns, Figs. 4-12 and the
    noise study reproduce the paper with this preset; the shipped examples run fracsync's
    recommended configuration instead (their TOML files say which).
    """
    return merge_config(network_preset(example), PRINTED)


def every_network(**fields: Any) -> dict[str, Any]:
    """``[controller]`` overrides setting ``fields`` in each fuzzy network's table.

    The estimator's, the printed ``psi``'s and the working ``psi``'s
    (``controller.estimator.network``, ``controller.predictor.printed.network``,
    ``controller.predictor.working.network``), e.g. ``every_network(kind="type1")``.
    """
    return {
        "estimator": {"network": dict(fields)},
        "predictor": {"printed": {"network": dict(fields)}, "working": {"network": dict(fields)}},
    }


#: The shipped examples (``fracsync/experiments/data/<name>.toml``).
EXAMPLES = ("example1", "example2", "example3")


#: Keys of ``[run]`` every example has (the random time-varying delay, off by default; the
#: actuator limit, none by default).
_RUN_DEFAULTS: dict[str, Any] = {
    "tau_random": False,
    "tau_kappa": [1, 199],
    "tau_hold": 0.1,
    "u_max": math.inf,
}


#: Keys of ``[baseline]`` every example has: what a model-based baseline (the HPS) knows.
_BASELINE_DEFAULTS: dict[str, Any] = {"model": "plant", "model_params": {}, "params": {}}


#: Values of ``baseline.model``.
_BASELINE_MODELS = ("plant", "none")


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a syntax error becomes a :class:`ConfigError` naming the file."""
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        hint = ""
        if p.suffix == "" and p.parent == Path("."):
            hint = f" (nor a shipped experiment: {', '.join(EXAMPLES)})"
        raise ConfigError("file not found" + hint, source=str(p)) from None
    except OSError as exc:  # a folder, no permission, ...
        raise ConfigError(f"cannot read it: {exc.strerror or exc}", source=str(p)) from None
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"not UTF-8 text (byte {exc.start}): an experiment file is TOML", source=str(p)
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", source=str(p)) from None


def _controller_defaults() -> dict[str, Any]:
    from ..control.config import declared_defaults

    return {"kind": "synchronizing", **declared_defaults()}


#: The examples' full default configs, built once per process (a comparison resolves one per
#: run: parsing and merging them again cost 5 ms a run); :func:`example_config` copies them.
_EXAMPLE_CONFIGS: dict[str, dict[str, Any]] = {}


def example_config(name: str) -> dict[str, Any]:
    """The full default config of a shipped example (its TOML over the generic defaults).

    A new copy on every call: the caller may change it.
    """
    if name not in EXAMPLES:
        raise ConfigError(f"unknown example {name!r}; available: {', '.join(EXAMPLES)}")
    if name not in _EXAMPLE_CONFIGS:
        data_dir = resources.files("fracsync.experiments").joinpath("data")
        data = tomllib.loads(data_dir.joinpath(f"{name}.toml").read_text())
        base = {
            "run": dict(_RUN_DEFAULTS),
            "controller": _controller_defaults(),
            "baseline": copy.deepcopy(_BASELINE_DEFAULTS),
        }
        _EXAMPLE_CONFIGS[name] = merge_config(base, data)
    return copy.deepcopy(_EXAMPLE_CONFIGS[name])


def _refuse_moved(user: Mapping[str, Any], source: str) -> None:
    """0.x's flat ``[controller]`` keys, refused naming their new place."""
    from ..control.config import MOVED, moved_to

    table = user.get("controller")
    if not isinstance(table, Mapping):
        return
    for key, value in table.items():
        if key not in MOVED:
            continue
        path = f"controller.{key}"
        if key in ("compensator", "predictor"):  # a table now; 0.x's values were strings
            if isinstance(value, Mapping):
                continue
            raise ConfigError(
                f"{moved_to(key, 'controller.')} ([{path}] is a table now)", source=source, key=path
            )
        raise ConfigError(moved_to(key, "controller."), source=source, key=path)


def _check_settle_time(checked: Mapping[str, Any], merged: Mapping[str, Any], source: str) -> None:
    """A ``run.settle_time`` the file sets: a finite number of seconds in ``[0, t_final)``.

    (A base's own value is not held to a shorter horizon the file sets: the settled metrics,
    ``max_e*`` and ``steady_rms_e*``, are then empty.)
    """
    if "settle_time" not in checked.get("run", {}):
        return
    settle, t_final = checked["run"]["settle_time"], merged.get("run", {}).get("t_final")
    finite_t = isinstance(t_final, (int, float)) and math.isfinite(t_final) and t_final > 0
    ok = isinstance(settle, (int, float)) and math.isfinite(settle) and settle >= 0
    if not ok or (finite_t and settle >= t_final):
        horizon = f" and < t_final = {t_final!r}" if finite_t else ""
        raise ConfigError(
            f"expected a finite number of seconds >= 0{horizon} (the metrics after it), "
            f"got {settle!r}",
            source=source,
            key="run.settle_time",
        )


def resolve_config(user: Mapping[str, Any], *, source: str = "<config>") -> dict[str, Any]:
    """Validate ``user`` against its base (``experiment = "..."``, default ``example1``).

    Returns the complete config: the base with the user's values merged in.
    """
    user = dict(user)
    base_name = user.pop("experiment", "example1")
    if not isinstance(base_name, str):
        raise ConfigError("expected the name of a shipped example", source=source, key="experiment")
    try:
        base = example_config(base_name)
    except ConfigError as exc:
        raise ConfigError(str(exc), source=source, key="experiment") from None
    _refuse_moved(user, source)
    from ._schema import check_file  # pydantic: imported when a file is checked

    checked = check_file(user, source)
    # A user-defined system (or another reference kind) brings its own parameters: drop the
    # base's.
    for table, name_key in (("master", "system"), ("plant", "system"), ("reference", "kind")):
        sys_name = checked.get(table, {}).get(name_key)
        if sys_name is not None and sys_name != base.get(table, {}).get(name_key):
            base.setdefault(table, {})["params"] = {}
    if "module_dirs" in checked:
        checked["module_dirs"] = _module_dirs(checked["module_dirs"], source)
    merged = merge_config(base, checked)
    _check_settle_time(checked, merged, source)
    # The controller samples at the loop's step: follow run.dt unless both are given.
    run_dt = merged.get("run", {}).get("dt")
    ctrl = merged.get("controller", {})
    if run_dt is not None and "dt" in ctrl:
        if "dt" not in checked.get("controller", {}):
            ctrl["dt"] = float(run_dt)
        elif abs(float(ctrl["dt"]) - float(run_dt)) > 1e-12 * float(run_dt):
            raise ConfigError(
                f"the controller samples at {ctrl['dt']!r} but the loop steps at run.dt = "
                f"{run_dt!r}; they must agree",
                source=source,
                key="controller.dt",
            )
    return merged


#: Where a config names code of the user's: ``(table, key)`` holding ``"module:attribute"``.
_NAMED = (("master", "system"), ("plant", "system"), ("reference", "kind"))


def _source_folder(source: str) -> Path | None:
    """The folder of the file ``source`` (``None`` for ``"<...>"`` and shipped names)."""
    if source[:1] == "<" or source.endswith("(shipped)"):
        return None
    return Path(source).resolve().parent


def _module_dirs(value: Any, source: str) -> list[str]:
    """``module_dirs`` of a file as absolute folders (relative ones from the file's folder)."""
    base = _source_folder(source) or Path.cwd()
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigError(
            f"expected a list of folders (strings), got {value!r}", source=source, key="module_dirs"
        )
    out = []
    for v in value:
        folder = (base / v).resolve()
        if not folder.is_dir():
            raise ConfigError(
                f"{v!r} is not a folder (looked for {folder})", source=source, key="module_dirs"
            )
        out.append(str(folder))
    return out


def with_module_dirs(tree: Mapping[str, Any], source: str, out_path: Path) -> dict[str, Any]:
    """``tree`` to be written at ``out_path`` so that the code it names is still found.

    A config finds a ``"module:attribute"`` beside the file that names it and in the folders
    of its ``module_dirs`` (relative to that file). A config derived from ``source`` and written
    elsewhere (``fracsync run``'s ``config.toml``, ``tune``'s ``tuned.toml``, ``setup``'s file)
    gets ``source``'s folder and its ``module_dirs`` re-expressed from ``out_path``'s folder;
    a tree that names no module is returned as it is.
    """
    out = copy.deepcopy(dict(tree))
    named = any(
        isinstance(out.get(table, {}).get(key), str) and ":" in out[table][key]
        for table, key in _NAMED
    )
    if not named:
        return out
    here = _source_folder(source)
    folders = [] if here is None else [here]
    for d in out.get("module_dirs", []) or []:
        folders.append(Path(d) if Path(d).is_absolute() else (here or Path.cwd()) / d)
    target = Path(out_path).resolve().parent
    rel: list[str] = []
    for f in folders:
        r = Path(os.path.relpath(f.resolve(), target)).as_posix()
        if r not in rel:
            rel.append(r)
    out["module_dirs"] = rel
    return out


def explain_base_value(exc: ConfigError, user: Mapping[str, Any]) -> ConfigError:
    """``exc`` saying so when the value it blames is the base experiment's, not the file's.

    A config overrides its base (``experiment = "..."``): a key it does not set keeps the
    base's value, which may not fit the file's own plant (Example 1's 2 x 2 ``H`` on a
    3-state chain). The error then names the base and tells the user to set the key.
    """
    key = exc.key
    if not key or exc.source is None:
        return exc
    node: Any = user
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            break
        node = node[part]
    else:
        return exc  # the file sets it: the file's value is blamed, rightly
    base = user.get("experiment", "example1")
    if not isinstance(base, str):
        return exc
    what = str(exc).split(f"key {key!r}: ", 1)[-1]
    return ConfigError(
        f"{what} (this value comes from the base experiment {base}: the file does not set "
        f"{key}; set it there)",
        source=exc.source,
        key=key,
    )
