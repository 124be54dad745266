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
    c = config.get("controller", {})
    # an unset value is derived by the rule its config comment and docs/cli.md state
    lines = [
        f"- `{k}` = " + ("unset (by its rule)" if c[k] is None else f"`{c[k]!r}`")
        for k in keys
        if k in c
    ]
    return "\n".join(lines)
