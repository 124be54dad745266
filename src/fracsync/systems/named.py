"""What a config may name as a system, checked before anything of it is called.

A config's ``system = "module:attribute"`` (``[plant]``, ``[master]``) is imported, which runs
the module's code as importing any module does (so name only modules you trust). What the
attribute is, is then checked *before* it is called:

- a **class** whose instances are models: it defines (as methods, properties, class
  attributes or dataclass fields) the members of :data:`MODEL_MEMBERS`, ``rhs`` a function;
  or a sampled plant's :data:`SAMPLED_MEMBERS`, ``reset`` and ``step`` functions;
- a **function marked** :func:`system_factory` (it builds a model from the ``params``);
- a **model instance** (the same members), used as it is.

Anything else (a builtin such as ``os.system``, another function, a class that is no model) is
refused without being called: a config cannot run a command by naming it. Every check reads
the class's or the object's attributes statically (:func:`inspect.getattr_static`), so no
property or ``__getattr__`` of the named object runs either.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = [
    "MODEL_MEMBERS",
    "SAMPLED_MEMBERS",
    "is_system_factory",
    "model_problem",
    "system_factory",
]

#: The members of a continuous model (docs/tutorial.md's table; a slave has ``n_inputs`` too).
MODEL_MEMBERS: tuple[str, ...] = ("rhs", "order", "delays", "x0", "dim")

#: The members of a sampled plant (:class:`fracsync.systems.adapters.ScaledSampledPlant`).
SAMPLED_MEMBERS: tuple[str, ...] = ("reset", "step", "dt_control")

_CALLED = {MODEL_MEMBERS: ("rhs",), SAMPLED_MEMBERS: ("reset", "step")}

_MARK = "__fracsync_system_factory__"

F = TypeVar("F", bound=Callable[..., Any])


def system_factory(func: F) -> F:
    """Mark ``func`` as a factory of systems that a config may name (a decorator).

    ``system = "module:func"`` then calls ``func(**params)``; an unmarked function is refused.

    Examples
    --------
    >>> from fracsync.systems import get_system, system_factory
    >>> @system_factory
    ... def slow_duffing(**params):
    ...     return get_system("duffing_slave", order=0.9, **params)
    """
    setattr(func, _MARK, True)
    return func


def is_system_factory(obj: Any) -> bool:
    """Whether ``obj`` is a function marked with :func:`system_factory`."""
    return callable(obj) and inspect.getattr_static(obj, _MARK, False) is True


def _class_members(cls: type) -> set[str]:
    names = {n for klass in cls.__mro__ for n in vars(klass)}
    for klass in cls.__mro__:  # dataclass fields without a default are annotations only
        notes = vars(klass).get("__annotations__")
        if isinstance(notes, dict):  # (a builtin type holds a descriptor there)
            names.update(notes)
    return names


def _instance_members(obj: Any) -> set[str]:
    try:
        own = object.__getattribute__(obj, "__dict__")
    except AttributeError:
        own = {}
    return _class_members(type(obj)) | (set(own) if isinstance(own, dict) else set())


def model_problem(obj: Any) -> str | None:
    """Why ``obj`` (a class, or an instance) is not a model or a sampled plant; ``None`` if it is.

    Nothing of ``obj`` is called: its members are read statically. The reason reads after the
    name of ``obj`` (``"'os:system' " + reason``).
    """
    if isinstance(obj, type):
        have, what = _class_members(obj), "a class"
    else:
        have, what = _instance_members(obj), f"a {type(obj).__qualname__}"
    for members, called in _CALLED.items():
        if all(m in have for m in members) and all(
            callable(inspect.getattr_static(obj, m, None)) for m in called
        ):
            return None
    missing = [m for m in MODEL_MEMBERS if m not in have] or ["a callable rhs"]
    return (
        f"is {what} that is not a model (it lacks {', '.join(missing)}), and it is not "
        "called: name a class whose instances have "
        f"{', '.join(MODEL_MEMBERS)} (a sampled plant: {', '.join(SAMPLED_MEMBERS)}), a model "
        "instance, or a function marked @fracsync.systems.system_factory"
    )
