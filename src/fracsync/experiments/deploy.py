"""``fracsync.load_controller``: the controller of an experiment file, ready for a real loop.

>>> import fracsync
>>> ctrl = fracsync.load_controller("example1")
>>> u = ctrl.step(0.0, [1.0, -1.0], [0.0, 0.0])
>>> u.shape, u.dtype.name
((1,), 'float64')

See :class:`fracsync.sim.deploy.DeployedController` for the contract and ``docs/deploy.md``
for the guide.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ConfigError
from ..sim.deploy import DeployedController
from ..sim.loop import plant_dimension
from .closedloop import build_closed_loop
from .config import EXAMPLES, load_toml, resolve_config

__all__ = ["load_controller"]

#: Keys of ``[run]`` that shape the simulation, not the controller: a checkpoint restores into a
#: controller whose configuration differs only in them (``run.dt``, ``run.u_max`` and the
#: random delay's keys do count).
RUN_ONLY = ("t_final", "seed", "noise", "settle_time", "memory")


def _resolve(config: Any) -> tuple[dict[str, Any], str]:
    """The resolved configuration and its source's name, from a path, a name or a mapping."""
    if isinstance(config, Mapping):
        source = "<load_controller(dict)>"
        return resolve_config(copy.deepcopy(dict(config)), source=source), source
    if isinstance(config, (str, Path)):
        path = Path(config)
        if isinstance(config, str) and config in EXAMPLES and not path.exists():
            source = f"<example {config}>"
            return resolve_config({"experiment": config}, source=source), source
        if not path.exists():
            raise ConfigError(
                "no such file, and not a shipped example "
                f"({', '.join(EXAMPLES)}): load_controller takes an experiment file, a shipped "
                "example's name or a config mapping",
                source=str(path),
            )
        return resolve_config(load_toml(path), source=str(path)), str(path)
    raise ConfigError(
        f"load_controller takes an experiment file, a shipped example's name or a config "
        f"mapping, got {type(config).__name__}",
        source="<load_controller>",
    )


def load_controller(config: Any, *, warm: int = 64) -> DeployedController:
    """The controller an experiment configures, for a loop that measures ``x`` and ``y`` only.

    Parameters
    ----------
    config
        An experiment file (``fracsync run``'s format, as ``fracsync setup`` and ``fracsync
        tune`` write them), a shipped example's name (``"example1"``) or the file's content
        as a mapping (read as a file is: ``experiment`` names the base, default
        ``example1``).
    warm
        Samples run on a copy before returning (the state is unchanged), so that every
        compiled kernel is loaded and the first :meth:`~DeployedController.step` costs what
        the others do; 0 skips it.

    Returns
    -------
    DeployedController
        ``u = ctrl.step(t, x, y)``, ``reset()``, ``checkpoint(path)``, ``restore(path)``; the
        configured actuator limit ``run.u_max`` included.

    Raises
    ------
    ConfigError
        For a file, key or value the configuration refuses (naming it), as ``fracsync run``.
    """
    resolved, source = _resolve(config)
    loop = build_closed_loop(resolved, source=source)
    plant, master = loop.plant, loop.master
    x0: Any = getattr(plant, "x0", None)
    if not hasattr(plant, "rhs") and callable(getattr(plant, "step", None)):
        x0 = np.asarray(plant.reset(), dtype=np.float64).reshape(-1)  # a sampled plant's output
    d = plant_dimension(plant) if x0 is None else int(np.size(x0))
    if master is not None:
        order, structure = master.order, getattr(master, "structure", None)
        y0 = np.asarray(master.x0, dtype=np.float64)
    else:  # a reference: its vector is the chain (D^q)^k r (fracsync.sim.references)
        order, structure = getattr(plant, "order", None), "chain"
        y0 = None
        if order is None:
            raise ConfigError(
                "the plant has no order: the reference's D^q y needs one", source=source,
                key="plant",
            )  # fmt: skip
    n_in = getattr(plant, "n_inputs", None)
    if not isinstance(n_in, int):  # a sampled plant: its controller's input count
        n_in = int(np.size(copy.deepcopy(loop.controller)(0.0, np.zeros(d), np.zeros(d),
                                                            np.zeros(d))[0]))  # fmt: skip
    try:
        return DeployedController(
            loop.controller,
            dim=d,
            n_inputs=n_in,
            dt=float(resolved["run"]["dt"]),
            order=order,
            structure=structure,
            config=resolved,
            identity={
                **resolved,
                "run": {k: v for k, v in resolved["run"].items() if k not in RUN_ONLY},
            },
            warm=warm,
            x0=x0,
            y0=y0,
        )
    except ValueError as exc:
        raise ConfigError(str(exc), source=source, key="controller") from None
