"""The paper's examples by name: their shipped configs and one call to run one.

:func:`load_example` gives an example's whole config (the shipped TOML over the generic
defaults) as a nested dict, to read or change; :func:`run_example` runs an example, with any
of its values changed, checked as strictly as ``fracsync run FILE.toml`` checks a file (an
unknown key or a wrong type is a :class:`~fracsync.ConfigError` naming the key).

>>> from fracsync import load_example
>>> load_example("example1")["run"]["t_final"]
10.0
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

from .._errors import ConfigError
from ..sim import Result
from .closedloop import example_config, resolve_config, run_closed_loop

__all__ = ["EXAMPLES", "list_examples", "load_example", "run_example"]

#: The shipped examples: ``{name: what it is}``.
EXAMPLES: dict[str, str] = {
    "example1": "Duffing-Holmes time-delay master and slave, eqs. 46-51 (Table 1, Figs. 4-8)",
    "example2": "time-delay master and Liu slave, one controller per channel, eqs. 52-53 "
    "(Figs. 9-12)",
    "example3": "position control of an electro-hydrostatic actuator, eqs. 54-55 (Figs. 13-16)",
}


def list_examples() -> dict[str, str]:
    """The shipped examples, ``{name: one-line description}``."""
    return dict(EXAMPLES)


def load_example(name: str) -> dict[str, Any]:
    """The whole config of a shipped example, as a nested dict (a new copy on every call).

    Its tables are ``run``, ``master``, ``plant``, ``reference``, ``controller`` and
    ``baseline``; ``docs/cli.md`` lists every key. Pass it, changed, to
    :func:`fracsync.experiments.closedloop.run_closed_loop`, or give :func:`run_example` just
    the changes.

    Raises
    ------
    ConfigError
        For a name that is not one of :func:`list_examples`.
    """
    return example_config(name)


def run_example(
    name: str,
    overrides: Mapping[str, Any] | None = None,
    *,
    seed: int | None = None,
    **run: Any,
) -> Result:
    """Run a shipped example, with any of its values changed; return the :class:`~fracsync.Result`.

    Parameters
    ----------
    name
        One of :func:`list_examples`.
    overrides
        Nested tables merged into the example's config, e.g.
        ``{"controller": {"predictor": {"enabled": False}}}`` or
        ``{"plant": {"params": {"tau": 0.01}}}``.
        Checked against the example before anything runs.
    seed
        Seed of the measurement noise (and of a random delay); default ``run.seed``.
    **run
        Keys of the ``[run]`` table: ``t_final``, ``dt``, ``noise``, ``memory``,
        ``settle_time``, ``u_max``, ... (the controller's step follows ``dt``).

    Raises
    ------
    ConfigError
        For an unknown example, key or a value of the wrong type, naming it.

    Examples
    --------
    >>> from fracsync import run_example
    >>> res = run_example("example1", t_final=0.05)
    >>> res.state_names, res.x.shape
    (('x1', 'x2'), (51, 2))
    """
    source = f"run_example({name!r})"
    user = copy.deepcopy(dict(overrides or {}))
    if "experiment" in user:
        raise ConfigError(
            "the example is run_example's first argument, not a key of overrides",
            source=source,
            key="experiment",
        )
    if run:
        table = user.get("run", {})
        if not isinstance(table, Mapping):
            raise ConfigError("expected a table", source=source, key="run")
        user["run"] = {**table, **run}
    if name not in EXAMPLES:
        raise ConfigError(
            f"unknown example {name!r}; available: {', '.join(EXAMPLES)}", source=source
        )
    config = resolve_config({"experiment": name, **user}, source=source)
    return run_closed_loop(config, seed, source=source)
