"""An object's numerical state as named arrays and scalars, read out and written back in place.

A controller's state is spread over its parts (a network's recurrent memberships and
``theta``, an adaptive law's memory, a predictor's blocks, RLS's ``P``, counters). Rather than
a save method per part, :func:`read_state` walks the object graph: an object's
``__getstate__`` where its class defines one (the parts use it to leave out views and
compiled code, which their ``__setstate__`` rebuilds), else its ``__dict__``; lists, tuples
and dicts by item. It returns every numpy array and every scalar (``bool``, ``int``,
``float``, ``str``, ``None``, a ``slice``, a numpy scalar) by its path (``"inner/f_network/_z"``).
Functions, methods, classes, modules and compiled dispatchers are code, not state: skipped.

:func:`write_state` walks a second object built the same way (the same configuration) and
writes the values back: arrays with :func:`numpy.copyto` into the object's own arrays (views
bound to them stay bound), scalars by assignment; then it calls ``__setstate__`` on every
object whose class defines one, children first, so that the views and compiled blocks each
part derives from its state are bound again. A path, shape or dtype that differs is a
:class:`StateMismatch` naming the path: the state belongs to another object.

No pickle is involved: a state is plain arrays (an ``.npz``) and JSON-able scalars
(:func:`encode_scalar`).
"""

from __future__ import annotations

import math
import types
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

__all__ = ["StateMismatch", "decode_scalar", "encode_scalar", "read_state", "write_state"]

#: Separator of a path's parts (a dict key holding it is refused).
SEP = "/"

_SCALARS = (bool, int, float, str, type(None), slice)
_CODE = (
    types.FunctionType,
    types.MethodType,
    types.BuiltinFunctionType,
    types.BuiltinMethodType,
    types.ModuleType,
    type,
)
#: Packages whose objects are code or machinery, never a controller's state.
_MACHINERY = ("numba", "llvmlite", "ctypes", "threading", "_thread", "weakref", "functools")


class StateMismatch(ValueError):
    """A saved state does not fit the object it is written into (another configuration)."""


def encode_scalar(value: Any) -> list[Any]:
    """``[kind, value]``, JSON-able and exact: floats by ``repr`` (round-trips every bit),
    non-finite ones as strings, numpy scalars with their dtype."""
    if isinstance(value, np.generic):
        return [f"numpy.{value.dtype.name}", encode_scalar(value.item())[1]]
    if isinstance(value, bool):
        return ["bool", value]
    if isinstance(value, int):
        return ["int", value]
    if isinstance(value, float):
        return ["float", value if math.isfinite(value) else repr(value)]
    if isinstance(value, str):
        return ["str", value]
    if value is None:
        return ["none", None]
    if isinstance(value, slice):
        return ["slice", [encode_scalar(v)[1] for v in (value.start, value.stop, value.step)]]
    raise TypeError(f"not a scalar: {value!r}")


def decode_scalar(item: Any) -> Any:
    """The value :func:`encode_scalar` encoded."""
    kind, value = item
    if kind == "float":
        return float(value)
    if kind.startswith("numpy."):
        return np.dtype(kind.removeprefix("numpy.")).type(value)
    if kind == "slice":
        return slice(*value)
    if kind == "none":
        return None
    cast: dict[str, Any] = {"bool": bool, "int": int, "str": str}
    return cast[kind](value)


def _is_code(obj: Any) -> bool:
    if isinstance(obj, _CODE):
        return True
    top = type(obj).__module__.split(".")[0]
    # a library's callable (np.sum, a ufunc, a scipy function object) is code too
    return top in _MACHINERY or (callable(obj) and top in ("numpy", "scipy", "builtins"))


def _custom(obj: Any, name: str) -> bool:
    """Whether the class of ``obj`` defines ``name`` itself (not ``object``'s default)."""
    return getattr(type(obj), name, None) is not getattr(object, name, None)


def _fields(obj: Any) -> dict[str, Any] | None:
    """The state dict of an object: its ``__getstate__`` if its class defines one, else
    ``__dict__`` (plus ``__slots__``); ``None`` for an object with neither."""
    if _custom(obj, "__getstate__"):
        state = obj.__getstate__()
        if isinstance(state, dict):
            return state
        raise TypeError(f"{type(obj).__name__}.__getstate__ returned no dict")
    out: dict[str, Any] = {}
    if hasattr(obj, "__dict__"):
        out.update(vars(obj))
    for cls in type(obj).__mro__:
        for name in getattr(cls, "__slots__", ()):
            if name not in ("__dict__", "__weakref__") and hasattr(obj, name):
                out[name] = getattr(obj, name)
    return out if out or hasattr(obj, "__dict__") else None


# A node: (path, value, setter, kind); the setter writes a new value where the node came from,
# kind is None for a leaf (an array or a scalar), else the container's kind (_kind).
_Node = tuple[str, Any, Callable[[Any], None], "str | None"]


def _kind(value: Any) -> str:
    """A container's kind: ``list``, ``tuple``, ``dict``, ``namedtuple:<module>:<name>`` or
    ``object:<module>:<name>``."""
    cls = type(value)
    if isinstance(value, tuple) and hasattr(cls, "_fields"):
        return f"namedtuple:{cls.__module__}:{cls.__qualname__}"
    for base in (list, tuple, dict):
        if isinstance(value, base):
            return base.__name__
    return f"object:{cls.__module__}:{cls.__qualname__}"


def _key_name(key: Any) -> str:
    """A dict key as a path part: a name as it is, any other key (a cache's ``0.98``) by its
    ``repr``, marked with ``~`` (the separator escaped)."""
    if isinstance(key, str) and SEP not in key and not key.startswith("~"):
        return key
    return "~" + repr(key).replace(SEP, "\\x2f")


def _key_value(name: str) -> Any:
    import ast

    if not name.startswith("~"):
        return name
    return ast.literal_eval(name[1:].replace("\\x2f", SEP))


def _walk(obj: Any, after: list[Any]) -> Iterator[_Node]:
    """Every node under ``obj``, parents before children; ``after`` gets the objects with a
    custom ``__setstate__``, children before their parents. Each object is walked once (the
    first path that reaches it), so shared parts are saved once."""
    seen: set[int] = set()

    def nodes(value: Any, path: str, setter: Callable[[Any], None]) -> Iterator[_Node]:
        if isinstance(value, np.ndarray):
            if value.dtype.hasobject:
                raise TypeError(f"{path}: an array of Python objects is not a numerical state")
            yield path, value, setter, None
            return
        if isinstance(value, (*_SCALARS, np.generic)):
            yield path, value, setter, None
            return
        if _is_code(value) or id(value) in seen:
            return
        seen.add(id(value))
        yield path, value, setter, _kind(value)
        if isinstance(value, (list, tuple)):
            for i, item in enumerate(value):
                yield from nodes(item, _join(path, i), _item_setter(value, i))
            return
        if isinstance(value, dict):
            for key, item in value.items():
                if not isinstance(key, (*_SCALARS, np.generic)):
                    raise TypeError(f"{path}: a key {key!r} of a dict is not a scalar")
                yield from nodes(item, _join(path, _key_name(key)), _item_setter(value, key))
            return
        fields = _fields(value)
        if fields is None:
            raise TypeError(f"{path}: cannot read the state of a {type(value).__name__}")
        for name, item in fields.items():
            yield from nodes(item, _join(path, name), _attr_setter(value, name, path))
        if _custom(value, "__setstate__"):
            after.append(value)

    def root_setter(_: Any) -> None:
        raise StateMismatch("the root object itself cannot be replaced")

    yield from nodes(obj, "", root_setter)


def _join(path: str, name: Any) -> str:
    return f"{path}{SEP}{name}" if path else str(name)


def _parent(path: str) -> str:
    return path.rpartition(SEP)[0]


def _item_setter(container: Any, key: Any) -> Callable[[Any], None]:
    def setter(new: Any) -> None:
        container[key] = new  # a tuple's item is never set: the tuple is rebuilt instead

    return setter


def _attr_setter(obj: Any, name: str, path: str) -> Callable[[Any], None]:
    def setter(new: Any) -> None:
        try:
            object.__setattr__(obj, name, new) if _frozen(obj) else setattr(obj, name, new)
        except AttributeError as exc:
            raise StateMismatch(f"{_join(path, name)} differs and cannot be set: {exc}") from None

    return setter


def _frozen(obj: Any) -> bool:
    params = getattr(type(obj), "__dataclass_params__", None)
    return bool(params is not None and params.frozen)


def read_state(obj: Any) -> tuple[dict[str, np.ndarray], dict[str, Any], dict[str, str]]:
    """``(arrays, scalars, containers)`` of ``obj`` by path: the arrays are the object's own
    (copy them to keep them), the scalars its values, the containers' kinds (what a part
    that was ``None`` when the object was built is rebuilt from)."""
    arrays: dict[str, np.ndarray] = {}
    scalars: dict[str, Any] = {}
    containers: dict[str, str] = {}
    for path, value, _, kind in _walk(obj, []):
        if kind is not None:
            containers[path] = kind
        elif isinstance(value, np.ndarray):
            arrays[path] = value
        else:
            scalars[path] = value
    return arrays, scalars, containers


def _same_scalar(a: Any, b: Any) -> bool:
    return type(a) is type(b) and encode_scalar(a) == encode_scalar(b)


class _Saved:
    """A saved state indexed by path, and the values it rebuilds."""

    def __init__(
        self, arrays: dict[str, np.ndarray], scalars: dict[str, Any], containers: dict[str, str]
    ) -> None:
        self.arrays, self.scalars, self.containers = arrays, scalars, containers
        self.children: dict[str, list[str]] = {}
        for path in (*containers, *arrays, *scalars):
            if path:
                self.children.setdefault(_parent(path), []).append(path)

    def kind(self, path: str) -> str | None:
        if path in self.arrays:
            return "array"
        if path in self.scalars:
            return "scalar"
        return self.containers.get(path)

    def under(self, path: str) -> Iterator[str]:
        """Every saved path at or below ``path``."""
        yield path
        for child in self.children.get(path, ()):
            yield from self.under(child)

    def build(self, path: str) -> Any:
        """The saved value at ``path`` as a new object (lists, tuples, dicts, and named tuples
        of fracsync's own classes; never an arbitrary class: no code is loaded by name)."""
        if path in self.arrays:
            return np.array(self.arrays[path])
        if path in self.scalars:
            return self.scalars[path]
        kind = self.containers[path]
        names = [c.rpartition(SEP)[2] if SEP in c else c for c in self.children.get(path, [])]
        if kind == "dict":
            return {_key_value(n): self.build(_join(path, n)) for n in names}
        items = [self.build(_join(path, i)) for i in sorted(int(n) for n in names)]
        if kind == "list":
            return items
        if kind == "tuple":
            return tuple(items)
        if kind.startswith("namedtuple:fracsync."):
            import importlib

            _, module, qualname = kind.split(":")
            cls: Any = importlib.import_module(module)
            for part in qualname.split("."):
                cls = getattr(cls, part)
            if isinstance(cls, type) and issubclass(cls, tuple) and hasattr(cls, "_fields"):
                return cls(*items)
        raise StateMismatch(f"{path}: a saved {kind} cannot be rebuilt here")


def write_state(
    obj: Any,
    arrays: dict[str, np.ndarray],
    scalars: dict[str, Any],
    containers: dict[str, str],
) -> None:
    """Write a state read by :func:`read_state` (from an object built the same way) into
    ``obj``, in place; see the module docstring.

    A part whose saved value is of another kind than the object's (``None`` here, a named
    tuple saved: a log filled after construction) is rebuilt from the saved values, as are a
    list or a dict with other items (a history that grew) and a tuple any of whose scalars
    differ (tuples are immutable); every other array is written in place and every other
    scalar assigned.

    Raises
    ------
    StateMismatch
        When a path is missing on either side, or an array's dtype or number of dimensions
        differs: nothing has been written then. (An array of another length, a buffer that
        grew, replaces the object's.)
    """
    saved = _Saved(arrays, scalars, containers)
    after: list[Any] = []
    fresh = list(_walk(obj, after))
    kinds = {path: kind for path, _, _, kind in fresh}
    rebuild: dict[str, Callable[[Any], None]] = {}  # path -> setter: replaced whole
    copies: list[tuple[str, np.ndarray, Callable[[Any], None]]] = []
    assigns: list[tuple[str, Callable[[Any], None]]] = []
    here_only: list[str] = []
    covered: set[str] = set()
    setters = {path: setter for path, _, setter, _ in fresh}

    fresh_children: dict[str, set[str]] = {}
    for path, _, _, _ in fresh:
        if path:
            fresh_children.setdefault(_parent(path), set()).add(path)

    def inside(path: str) -> bool:
        return any(path == r or path.startswith(r + SEP) for r in rebuild)

    for path, value, setter, kind in fresh:
        if inside(path):
            continue
        want = saved.kind(path)
        have = kind or ("array" if isinstance(value, np.ndarray) else "scalar")
        if want is None:
            here_only.append(path)
            continue
        grown = have in ("list", "dict") and fresh_children.get(path, set()) != set(
            saved.children.get(path, [])
        )  # a list or dict that grew or shrank (a bounded history): rebuilt whole
        if want != have or grown:
            rebuild[path] = setter
            covered.update(saved.under(path))
            continue
        covered.add(path)
        if have == "array":
            new = arrays[path]
            if new.dtype != value.dtype or new.ndim != value.ndim:
                raise StateMismatch(
                    f"{path}: saved {new.dtype} of shape {new.shape}, here {value.dtype} of "
                    f"shape {value.shape}"
                )
            copies.append((path, value, setter))
        elif have == "scalar" and not _same_scalar(value, scalars[path]):
            parent = _parent(path)
            if (kinds.get(parent) or "").startswith(("tuple", "namedtuple")):
                rebuild[parent] = setters[parent]  # immutable: the whole tuple, rebuilt
                covered.update(saved.under(parent))
            else:
                assigns.append((path, setter))
    saved_only = sorted({*arrays, *scalars, *containers} - covered)
    here_only = [p for p in here_only if not inside(p)]
    if saved_only or here_only:
        raise StateMismatch(
            "the state has other parts than this object: "
            + "; ".join(
                f"{what} {', '.join(paths[:4])}"
                + (f" (+{len(paths) - 4})" if len(paths) > 4 else "")
                for what, paths in (("saved only", saved_only), ("here only", here_only))
                if paths
            )
        )
    if "" in rebuild:
        raise StateMismatch("the saved state is of another kind than this object")
    # writing from here on
    replaced: dict[int, np.ndarray] = {}
    for path, value, setter in copies:
        if inside(path):
            continue
        new = arrays[path]
        if id(value) in replaced:
            setter(replaced[id(value)])
        elif new.shape == value.shape:
            if not np.array_equal(new, value, equal_nan=value.dtype.kind in "fc"):
                if not value.flags.writeable:
                    raise StateMismatch(f"{path}: differs and is read-only")
                np.copyto(value, new)
        else:
            replaced[id(value)] = fresh_array = np.array(new, dtype=value.dtype)
            setter(fresh_array)
    for path, setter in assigns:
        if not inside(path):
            setter(scalars[path])
    for path, setter in rebuild.items():
        if not any(path.startswith(r + SEP) for r in rebuild):  # the outermost only
            setter(saved.build(path))
    for item in after:  # children first: a parent binds to its restored parts
        item.__setstate__(_fields(item))
