"""Markdown helpers shared by the report's sections."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from .._files import md_table

__all__ = ["choices", "md_lines", "md_table"]


def md_lines(rows: Sequence[Mapping[str, Any]], cols: Sequence[str]) -> list[str]:
    """:func:`md_table` as report lines."""
    return md_table(rows, cols).split("\n")


def choices(config: Mapping[str, Any], keys: Sequence[str]) -> str:
    """One line per dotted key of ``[controller]`` (``"estimator.gamma"``) that the config has."""
    lines = []
    for k in keys:
        node: Any = config.get("controller", {})
        for part in k.split("."):
            node = node.get(part, _ABSENT) if isinstance(node, Mapping) else _ABSENT
        if node is _ABSENT:
            continue
        # an unset value is derived by the rule its config comment and docs/cli.md state
        lines.append(f"- `{k}` = " + ("unset (by its rule)" if node is None else f"`{node!r}`"))
    return "\n".join(lines)


_ABSENT = object()
