"""Lazy re-exports for package ``__init__`` modules (PEP 562).

A package lists its public names and the submodule each lives in; the submodule is imported
the first time one of its names is used. ``import fracsync`` and the command line's ``--help``
then cost a few milliseconds instead of importing numpy, scipy and numba. Type checkers see
the names through the package's ``if TYPE_CHECKING:`` block.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, names: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package`` exporting ``{name: submodule}`` lazily.

    ``submodule`` is relative to ``package`` (``".stepper"``) or absolute; ``"module:attr"``
    exports the module's ``attr`` under ``name`` (an alias). A loaded name is cached in the
    package's namespace, so the lookup happens once.
    """

    def __getattr__(name: str) -> Any:
        try:
            module, _, attr = names[name].partition(":")
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(module, package), attr or name)
        pkg = importlib.import_module(package)
        setattr(pkg, name, value)
        return value

    def __dir__() -> list[str]:
        pkg = importlib.import_module(package)
        return sorted(set(vars(pkg)) | set(names))

    return __getattr__, __dir__
