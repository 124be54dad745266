"""Closed-loop experiments described by data: a nested config (TOML) -> objects -> a run.

A config has the tables ``run`` (horizon, step, memory, noise, seed), ``master`` (a system by
catalogue name or ``"module:attribute"``, with ``params``), ``plant`` (likewise), ``reference``
(``kind = "master"`` for synchronization, or a reference signal) and ``controller`` (``kind``
plus the tree of :class:`fracsync.control.ControllerConfig` as sub-tables ``feedback``,
``estimator``, ``compensator``, ``predictor``). The paper's examples are such
configs, shipped as TOML in ``fracsync/experiments/data``; ``fracsync run FILE.toml`` reads a
file that names a base (``experiment = "example1"``) and overrides any of its values.
Every key is checked against the base before anything runs: an unknown key or a wrong type is a
:class:`~fracsync.ConfigError` naming the file, the key and what was expected.

A random time-varying delay (the row "0 < kappa < 200" of the paper's Table 2) is asked for with
``run.tau_random = true``: every delayed term of master and plant then uses
``tau(t) = kappa(t) * run.dt``, ``kappa`` drawn uniformly from the integers ``run.tau_kappa =
[lo, hi]`` and held for ``run.tau_hold`` seconds, from the run's seed (see
:func:`random_delay`); ``master.params.tau`` and ``plant.params.tau`` are then ignored.

``run.u_max`` (default ``inf``: none) is an actuator limit: every controller's input is
clipped to ``[-u_max, u_max]`` (:class:`fracsync.control.saturation.Saturated`), so that
methods can be compared at an equal control budget. ``[baseline] model`` states what a
model-based baseline knows of the plant: ``"plant"`` (the slave's exact equations, with any
``[baseline.model_params]`` changed: a model error) or ``"none"``.

(A little over 500 lines, kept whole: each builder turns one table of the file into its
object and names the file's key in its errors, and :func:`build_closed_loop` wires them; the
file's structure itself is checked in :mod:`fracsync.experiments._schema`.)
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import math
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ConfigError
from ..sim import CallableReference, Result, Sinusoid, SquarePulse, simulate
from ..sim.loop import check_simulation_size, plant_dimension
from .config import (
    _BASELINE_MODELS,
    _RUN_DEFAULTS,
    EXAMPLES,
    example_config,
    load_toml,
    resolve_config,
)
from .registry import RunOutput, register_experiment

__all__ = [
    "ClosedLoop",
    "build_closed_loop",
    "build_controller",
    "build_reference",
    "build_system",
    "controller_config",
    "example_config",
    "load_toml",
    "random_delay",
    "resolve_config",
    "run_closed_loop",
]


#: Baseline controllers by ``controller.kind``: (class, parameter dataclass), see
#: :mod:`fracsync.control.baselines`; their parameters come from ``[baseline.params]``.
_BASELINES = {
    "sliding_mode": ("LinLeeFuzzySMC", "LinLeeParameters"),
    "hps": ("WangHPS", "HPSParameters"),
    "pid": ("PID", "PIDParameters"),
}


#: Systems named in a config but built by a factory (sampled plants, not in the catalogue).
_FACTORIES = {"eha": "fracsync.systems.eha_factory:eha_plant"}

#: More reference kinds of :mod:`fracsync.sim.references` (Example 3's).
_SIGNALS = {"multisine": "MultiSine", "staircase": "Staircase"}


def _import_attr(spec: str, *, source: str, key: str) -> Any:
    """Import ``"module:attribute"`` named by a config (this runs the module's code).

    The module is looked up where Python looks (installed packages, ``PYTHONPATH``), then in
    the folder of the config file ``source``: a ``chen.py`` beside ``my_chen.toml`` is found
    whatever the working directory is; then in the config's ``module_dirs`` (folders relative
    to the file, which ``run``, ``tune`` and ``setup`` write into the configs they derive, so
    that those run from any working directory). The working directory itself is not searched.
    """
    mod, _, attr = spec.partition(":")
    folder = str(Path(source).resolve().parent) if source[:1] != "<" else None
    if folder is not None and folder not in sys.path:
        sys.path.append(folder)  # appended: a user's file never shadows an installed module
    try:
        obj: Any = importlib.import_module(mod)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"cannot import {spec!r}: {exc}", source=source, key=key) from None
    return obj


def build_system(
    section: Mapping[str, Any], *, source: str = "<config>", key: str = "plant"
) -> Any:
    """A system from ``{"system": name or "module:attr", "params": {...}}``."""
    from ..systems import get_system, is_system_factory, model_problem

    name = section.get("system")
    params = dict(section.get("params", {}))
    params = {k: tuple(v) if isinstance(v, list) else v for k, v in params.items()}
    if not isinstance(name, str):
        raise ConfigError("expected a system name", source=source, key=f"{key}.system")
    name = _FACTORIES.get(name, name)
    try:
        if ":" in name:
            obj = _import_attr(name, source=source, key=f"{key}.system")
            # checked before it is called: a model class, a marked factory, a model instance
            factory = is_system_factory(obj)
            why = None if factory else model_problem(obj)
            if why is not None:
                raise ConfigError(f"{name!r} {why}", source=source, key=f"{key}.system")
            if factory or isinstance(obj, type):
                return obj(**params)
            if params:
                raise ConfigError(
                    "a system instance takes no params", source=source, key=f"{key}.params"
                )
            return obj
        return get_system(name, **params)
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        raise ConfigError(str(exc), source=source, key=f"{key}.params") from None


def build_reference(section: Mapping[str, Any], *, source: str = "<config>") -> Any:
    """``None`` for ``kind = "master"``, else a reference signal object."""
    kind = section.get("kind", "master")
    params = dict(section.get("params", {}))
    try:
        if kind == "master":
            return None
        if kind == "square":
            return SquarePulse(**params)
        if kind == "sinusoid":
            return Sinusoid(**params)
        if kind in _SIGNALS:
            from ..sim import references

            return getattr(references, _SIGNALS[kind])(**params)
        if isinstance(kind, str) and ":" in kind:
            from ..sim import is_reference_function

            func = _import_attr(kind, source=source, key="reference.kind")
            if not is_reference_function(func):  # checked before it is called
                raise ConfigError(
                    f"{kind!r} is not a function marked @fracsync.sim.reference_function, and "
                    "it is not called: mark your r(t) with it",
                    source=source,
                    key="reference.kind",
                )
            return CallableReference(func, **params)
    except (TypeError, ValueError) as exc:
        raise ConfigError(str(exc), source=source, key="reference.params") from None
    raise ConfigError(
        f"expected 'master', 'square', 'sinusoid', 'multisine', 'staircase' or "
        f"'module:function', got {kind!r}",
        source=source,
        key="reference.kind",
    )


def _baseline_model(
    baseline: Mapping[str, Any], kind: str, plant: Any, plant_section: Any, *, source: str
) -> Any:
    """What a model-based baseline cancels: the plant, a plant with other params, or nothing."""
    model = baseline.get("model", "plant")
    changed = dict(baseline.get("model_params", {}) or {})
    if model not in _BASELINE_MODELS:
        raise ConfigError(
            f"expected one of {', '.join(map(repr, _BASELINE_MODELS))}, got {model!r}",
            source=source,
            key="baseline.model",
        )
    if kind != "hps":
        if model != "plant" or changed:
            raise ConfigError(
                f"only the model-based baseline ('hps') takes a model; {kind!r} knows no "
                "equations of the plant",
                source=source,
                key="baseline.model",
            )
        return plant
    if model == "none":
        if changed:
            raise ConfigError(
                "model = 'none' takes no model_params", source=source, key="baseline.model_params"
            )
        dim = int(getattr(plant, "dim", 1))
        return lambda t, x, xd: np.zeros(dim)
    if not changed:
        return plant
    if plant_section is None:
        raise ConfigError(
            "model_params needs the plant's section", source=source, key="baseline.model_params"
        )
    section = dict(plant_section)
    section["params"] = {**dict(section.get("params", {})), **changed}
    return build_system(section, source=source, key="baseline.model_params")


def _sliding_mode_defaults(
    params: Mapping[str, Any], controller: Mapping[str, Any], dim: Any, *, source: str
) -> dict[str, Any]:
    """The sliding mode's ``k``, ``order`` and ``dt`` from the controller's section where
    ``[baseline.params]`` does not set them: its surface imposes the error dynamics of
    ``controller.feedback.K``, at the feedback's order and the controller's sample time, so
    that both laws are compared at the same linear error dynamics on any chain."""
    out = dict(params)
    feedback = controller.get("feedback", {})
    for name, value in (
        ("k", feedback.get("K")),
        ("order", feedback.get("order")),
        ("dt", controller.get("dt")),
    ):
        if name not in out and value is not None:
            out[name] = value
    k = out.get("k", (900.0, 30.0))
    if dim is not None and np.ndim(k) == 1 and len(k) != dim:
        where = "baseline.params.k" if "k" in params else "controller.feedback.K"
        raise ConfigError(
            f"the sliding mode's surface needs one gain per state of the {dim}-state chain, "
            f"got {len(k)} ({list(k)!r})",
            source=source,
            key=where,
        )
    return out


def _build_baseline(
    kind: str,
    params: Mapping[str, Any],
    plant: Any,
    *,
    source: str,
    baseline: Mapping[str, Any] | None = None,
    plant_section: Mapping[str, Any] | None = None,
    controller: Mapping[str, Any] | None = None,
) -> Any:
    from ..control import baselines

    if kind == "sliding_mode":
        dim, structure = getattr(plant, "dim", None), getattr(plant, "structure", None)
        if structure not in (None, "chain"):
            raise ConfigError(
                "the sliding mode (after Lin & Lee 2011) synchronizes a chain of integrators "
                f"(D^q x_i = x_(i+1), the input on the last state); this plant is {structure!r}",
                source=source,
                key="controller.kind",
            )
        params = _sliding_mode_defaults(params, controller or {}, dim, source=source)
    if kind == "hps":
        dim, n_in = getattr(plant, "dim", None), getattr(plant, "n_inputs", None)
        if dim is not None and n_in is not None and n_in != dim:
            raise ConfigError(
                "HPS (after Wang et al. 2014) cancels the dynamics of every state and needs "
                f"one input per state (a 'channels' plant); this plant has {n_in} input(s) for "
                f"{dim} states",
                source=source,
                key="controller.kind",
            )
    model = _baseline_model(baseline or {}, kind, plant, plant_section, source=source)
    cls_name, par_name = _BASELINES[kind]
    par_cls = getattr(baselines, par_name)
    valid = {f.name for f in dataclasses.fields(par_cls)}
    bad = sorted(set(params) - valid)
    if bad:
        raise ConfigError(
            f"unknown parameter(s) {', '.join(bad)} of {cls_name}; expected: "
            f"{', '.join(sorted(valid))}",
            source=source,
            key="baseline.params",
        )
    try:
        par = par_cls(**{k: _tupled(v) for k, v in params.items()})
        cls = getattr(baselines, cls_name)
    except (ValueError, TypeError) as exc:
        raise ConfigError(str(exc), source=source, key="baseline.params") from None
    if kind != "hps":
        return cls(par)
    dim = getattr(plant, "dim", None)
    if dim is not None and len(par.gains) != dim:
        raise ConfigError(
            f"HPS needs one gain per state: {dim} for this plant, got {len(par.gains)} "
            f"({list(par.gains)!r})",
            source=source,
            key="baseline.params.gains",
        )
    try:  # HPS cancels the slave's dynamics (as far as it knows them)
        return cls(model, par)
    except (ValueError, TypeError) as exc:
        raise ConfigError(str(exc), source=source, key="baseline.model") from None


def build_controller(
    section: Mapping[str, Any],
    master: Any,
    plant: Any,
    *,
    baseline: Mapping[str, Any] | None = None,
    source: str = "<config>",
    plant_section: Mapping[str, Any] | None = None,
) -> Any:
    """The controller of ``section`` for ``plant`` (and ``master``, if any).

    ``section["kind"]`` is ``"synchronizing"`` (eq. 6 on a chain-of-integrators plant),
    ``"channels"`` (one eq.-6 controller per state, Example 2), ``"channel"`` (one eq.-6
    controller on state ``channel`` of a plant whose other states are measured inputs of
    ``f_hat``, Example 3), ``"ideal_estimator"`` (eq. 6 with the plant's exact ``f``, a
    reference: :class:`~fracsync.control.IdealEstimator`, or
    :class:`~fracsync.control.ideal.IdealChannelBank` for a ``"channels"`` plant),
    ``"oracle_up"`` (eq. 6 with ``u_p = -clip(f + d - f_hat, Max_up)`` from the plant's exact
    ``f`` and ``d``, the reference of the predictive term:
    :class:`~fracsync.control.OracleResidual`), or a baseline (``"sliding_mode"``, ``"hps"``,
    ``"pid"``) whose parameters are ``baseline["params"]`` (``baseline["model"]``,
    ``baseline["model_params"]``: what the HPS knows of the plant; ``plant_section`` is the
    plant's config table, to build that model).
    """
    from ..control import (
        ConfigFieldError,
        ControllerConfig,
        IdealEstimator,
        OracleResidual,
        SynchronizingController,
        channel_bank,
    )
    from ..control.compat import check_compatible

    fields = dict(section)
    kind = fields.pop("kind", "synchronizing")
    if kind in _BASELINES:
        return _build_baseline(
            kind,
            dict((baseline or {}).get("params", {})),
            plant,
            source=source,
            baseline=baseline,
            plant_section=plant_section,
            controller=section,
        )
    try:
        cfg = ControllerConfig.from_dict(_controller_fields(fields))
        if kind == "synchronizing":
            if master is not None:
                check_compatible(master, plant, cfg)
            return SynchronizingController(cfg)
        if kind == "ideal_estimator":
            if getattr(plant, "structure", None) == "channels":
                from ..control.ideal import IdealChannelBank

                return IdealChannelBank(master if master is not None else plant, plant, cfg)
            if master is not None:
                check_compatible(master, plant, cfg)
            return IdealEstimator(cfg, plant)
        if kind == "oracle_up":
            if master is not None:
                check_compatible(master, plant, cfg)
            return OracleResidual(cfg, plant)
        if kind == "channels":
            ref = master if master is not None else plant
            return channel_bank(ref, plant, cfg)
        if kind == "channel":
            return SynchronizingController(cfg)
    except ConfigFieldError as exc:  # names the field: the file's key
        err = exc.under("controller")
        raise ConfigError(err.what, source=source, key=err.path) from None
    except (ValueError, TypeError) as exc:
        raise ConfigError(str(exc), source=source, key="controller") from None
    raise ConfigError(
        "expected 'synchronizing', 'ideal_estimator', 'oracle_up', 'channels', 'channel' or "
        "one of "
        f"{sorted(_BASELINES)}, "
        f"got {kind!r}",
        source=source,
        key="controller.kind",
    )


def controller_config(section: Mapping[str, Any]) -> Any:
    """The :class:`~fracsync.control.ControllerConfig` of a resolved ``[controller]`` table of
    the law (6) (its ``kind`` aside): the values as the controller reads them, rules included.
    """
    from ..control import ControllerConfig

    fields = {k: v for k, v in section.items() if k != "kind"}
    return ControllerConfig.from_dict(_controller_fields(fields))


def _controller_fields(tree: Mapping[str, Any]) -> dict[str, Any]:
    """A ``[controller]`` table as :meth:`ControllerConfig.from_dict` takes it.

    Unset values (``None``: a default by rule) are left out and lists become tuples, at any
    depth.
    """
    return {
        k: _controller_fields(v) if isinstance(v, Mapping) else _tupled(v)
        for k, v in tree.items()
        if v is not None
    }


def _tupled(v: Any) -> Any:
    if isinstance(v, list):
        return tuple(_tupled(x) for x in v)
    return v


def random_delay(
    run: Mapping[str, Any],
    seed: int | np.random.SeedSequence | None = None,
    *,
    source: str = "<config>",
) -> tuple[Any, np.ndarray]:
    """The random time-varying delay of a ``[run]`` table, and its schedule of ``kappa``.

    ``kappa_j`` is drawn uniformly from the integers ``run["tau_kappa"] = [lo, hi]`` (both
    included) and held on ``[j * hold, (j + 1) * hold)``, ``hold = run["tau_hold"]``;
    ``tau(t) = kappa(t) * run["dt"]``. The draws come from the first child of the run's
    seed sequence, so they are reproducible from the seed and independent of the noise stream
    (which uses the seed itself).

    Parameters
    ----------
    run
        The ``[run]`` table (``dt``, ``t_final``, ``tau_kappa``, ``tau_hold``, ``seed``).
    seed
        The run's seed (default ``run["seed"]``).

    Returns
    -------
    (TimeVaryingDelay, ndarray)
        The delay (bound ``hi * dt``) and the integer ``kappa`` of each hold interval.
    """
    from ..fde import TimeVaryingDelay

    dt, t_final = float(run["dt"]), float(run["t_final"])
    lim = run.get("tau_kappa", _RUN_DEFAULTS["tau_kappa"])
    hold = float(run.get("tau_hold", _RUN_DEFAULTS["tau_hold"]))
    ok = isinstance(lim, (list, tuple)) and len(lim) == 2
    if not ok or not all(isinstance(v, int) and not isinstance(v, bool) for v in lim):
        raise ConfigError("expected [lo, hi], two integers", source=source, key="run.tau_kappa")
    lo, hi = int(lim[0]), int(lim[1])
    if not 1 <= lo <= hi:
        raise ConfigError(
            f"expected 1 <= lo <= hi (tau >= dt), got {list(lim)!r}",
            source=source,
            key="run.tau_kappa",
        )
    if not (hold > 0 and np.isfinite(hold)):
        raise ConfigError(
            f"expected a positive time, got {hold!r}", source=source, key="run.tau_hold"
        )
    if seed is None:
        seed = int(run.get("seed", 0))
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    # The first child, built explicitly: independent of how often ``ss`` was spawned from.
    child = np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, 0))
    n_hold = int(np.floor(t_final / hold + 1e-9)) + 1
    kappas = np.random.default_rng(child).integers(lo, hi, n_hold, endpoint=True)
    taus = kappas * dt

    def tau(t: float) -> float:
        j = min(max(int(np.floor(t / hold + 1e-9)), 0), n_hold - 1)
        return float(taus[j])

    return TimeVaryingDelay(tau, hi * dt), kappas


@dataclasses.dataclass(frozen=True)
class ClosedLoop:
    """Everything a resolved config describes, built and checked, ready to :meth:`run`.

    ``master`` is ``None`` when the plant tracks ``reference``; ``controller`` is wrapped in
    :class:`~fracsync.control.saturation.Saturated` when ``run.u_max`` is finite; ``options``
    are the keyword arguments of :func:`fracsync.sim.simulate` (horizon, step, noise, seed,
    memory, info).
    """

    plant: Any
    master: Any
    reference: Any
    controller: Any
    options: Mapping[str, Any]

    def run(self, *, progress: Callable[[int, int], None] | None = None) -> Result:
        """Simulate the loop (:func:`fracsync.sim.simulate`; ``progress`` is its hook)."""
        return simulate(
            self.plant,
            self.controller,
            master=self.master,
            reference=self.reference,
            progress=progress,
            **self.options,
        )


_MEMORIES = ("exact", "fast")


def _run_options(run: Mapping[str, Any], source: str) -> dict[str, Any]:
    """The ``[run]`` keys that :func:`simulate` takes, checked here so errors name the key."""

    def positive(key: str) -> float:
        value = run.get(key)
        if not (
            isinstance(value, (int, float))
            and not isinstance(value, bool)
            and math.isfinite(value)
            and value > 0
        ):
            raise ConfigError(
                f"expected a positive finite number, got {value!r}", source=source, key=f"run.{key}"
            )
        return float(value)

    t_final, dt = positive("t_final"), positive("dt")
    if dt > t_final:
        raise ConfigError(
            f"the step {dt!r} is longer than the horizon t_final = {t_final!r}",
            source=source,
            key="run.dt",
        )
    memory = run.get("memory", "exact")
    if memory not in _MEMORIES:
        raise ConfigError(
            f"expected one of {', '.join(map(repr, _MEMORIES))}, got {memory!r}",
            source=source,
            key="run.memory",
        )
    noise = run.get("noise", 0.0)
    levels = np.atleast_1d(np.asarray(noise, dtype=object))
    if not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v >= 0
        for v in levels
    ):
        raise ConfigError(
            f"expected a standard deviation >= 0 (or one per plant state), got {noise!r}",
            source=source,
            key="run.noise",
        )
    settle = run.get("settle_time", 0.0)  # the metrics' start; < t_final when a file sets it
    if not (
        isinstance(settle, (int, float))
        and not isinstance(settle, bool)
        and math.isfinite(settle)
        and settle >= 0
    ):
        raise ConfigError(
            f"expected a finite number of seconds >= 0, got {settle!r}",
            source=source,
            key="run.settle_time",
        )
    return {"t_final": t_final, "dt": dt, "memory": str(memory), "noise": noise}


def build_closed_loop(
    config: Mapping[str, Any],
    seed: int | np.random.SeedSequence | None = None,
    *,
    source: str = "<config>",
) -> ClosedLoop:
    """Build (and so check) everything a resolved ``config`` describes, without running it.

    Every problem a run would meet at its start is raised here as a
    :class:`~fracsync.ConfigError` naming ``source`` and the key: callers check a whole batch
    of configs before computing any of them.
    """
    for folder in config.get("module_dirs", ()) or ():  # absolute, from resolve_config
        if folder not in sys.path:
            sys.path.append(folder)  # appended: a user's file never shadows an installed module
    run = config["run"]
    options = _run_options(run, source)
    sections = {k: dict(config.get(k, {})) for k in ("plant", "master")}
    extra: dict[str, Any] = {}
    if run.get("tau_random", False):
        tau, kappas = random_delay(run, seed, source=source)
        extra["tau_kappa_schedule"] = kappas.tolist()
        for sec in sections.values():
            sec["params"] = {**dict(sec.get("params", {})), "tau": tau}
    plant = build_system(sections["plant"], source=source, key="plant")
    try:  # what the run would allocate, before it starts (a horizon of 1e9 s is refused now)
        check_simulation_size(
            plant_dimension(plant),
            round(options["t_final"] / options["dt"]),
            master=config.get("reference", {}).get("kind", "master") == "master",
            memory=options["memory"],
        )
    except MemoryError as exc:
        raise ConfigError(str(exc), source=source, key="run.t_final") from None
    reference = build_reference(config.get("reference", {}), source=source)
    master = None
    if reference is None:
        master = build_system(sections["master"], source=source, key="master")
    controller = build_controller(
        config["controller"],
        master,
        plant,
        baseline=config.get("baseline"),
        source=source,
        plant_section=sections["plant"],
    )
    u_max = run.get("u_max", math.inf)
    if not (isinstance(u_max, float) and math.isinf(u_max) and u_max > 0):
        from ..control.saturation import Saturated

        try:
            controller = Saturated(controller, u_max)
        except ValueError as exc:
            raise ConfigError(str(exc), source=source, key="run.u_max") from None
    options["seed"] = run.get("seed", 0) if seed is None else seed
    options["info"] = {"config": copy.deepcopy(dict(config)), **extra}
    return ClosedLoop(plant, master, reference, controller, options)


def run_closed_loop(
    config: Mapping[str, Any],
    seed: int | np.random.SeedSequence | None = None,
    *,
    source: str = "<config>",
) -> Result:
    """Build everything a resolved ``config`` describes and simulate it.

    ``seed`` (default: ``config["run"]["seed"]``) seeds the measurement noise and, with
    ``run.tau_random = true``, the random delay (:func:`random_delay`).
    """
    return build_closed_loop(config, seed, source=source).run()


def _check_run(name: str) -> Any:
    """The check of experiment ``name``'s runs: what ``fracsync run`` checks of a file."""

    def check(
        config: Mapping[str, Any],
        given: Mapping[str, Any],
        seed: np.random.SeedSequence,
        source: str,
    ) -> None:
        resolve_config({**given, "experiment": name}, source=source)  # the file's checks
        build_closed_loop(config, seed, source=source)  # and the objects of the run itself

    return check


def _register(name: str) -> None:
    defaults = example_config(name)

    @register_experiment(name, defaults=defaults, check=_check_run(name))
    def _run(config: dict[str, Any], seed: np.random.SeedSequence) -> RunOutput:
        res = run_closed_loop(config, seed)
        settle = float(config["run"].get("settle_time", 2.0))
        # the arrays are kept only when a sweep saves them (save_trajectories = true)
        traj = {"t": res.t, "x": res.x, "y": res.y, "e": res.e, "u": res.u}
        return RunOutput(metrics=res.metrics(settle_time=settle), trajectories=traj)

    _run.__name__ = _run.__qualname__ = f"run_{name}"


for _name in EXAMPLES:
    _register(_name)
