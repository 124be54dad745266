"""File helpers shared by ``reproduce``, the studies, the specs and the report.

Written: CSV, TOML, JSON, Markdown, each to a temporary name in the same folder and renamed,
so an interrupted run never leaves a half-written table. Read: a spec's TOML
(:func:`read_toml`), every problem a :class:`~fracsync.ConfigError` naming the file.
"""

from __future__ import annotations

import csv
import io
import os
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import tomli_w

from .._atomic import atomic_write, write_text_atomic
from .._errors import ConfigError
from .._json import jsonable
from .registry import merge_config

__all__ = [
    "atomic_write",
    "jsonable",
    "md_table",
    "read_toml",
    "shorten",
    "write_config",
    "write_csv",
    "write_text_atomic",
]


def read_toml(path: str | os.PathLike[str], what: str) -> tuple[str, dict[str, Any]]:
    """The text of the TOML file ``path`` (a ``what``, e.g. "sweep spec") and its content.

    Raises
    ------
    ConfigError
        Naming the file: it cannot be read, is not UTF-8 text, or is not valid TOML.
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read the {what}: {exc.strerror or exc}", source=source) from None
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"not UTF-8 text (byte {exc.start}): a {what} is a TOML file", source=source
        ) from None
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", source=source) from None


def _csv_cell(v: Any) -> Any:
    return f"{v:.6g}" if isinstance(v, float) else v


def write_csv(path: Path, rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> None:
    """Write ``rows`` (missing keys empty, floats to 6 significant digits) atomically."""
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore")
    w.writeheader()
    for row in rows:
        w.writerow({k: _csv_cell(row.get(k, "")) for k in columns})
    write_text_atomic(path, buf.getvalue())


def _drop_none(tree: Any) -> Any:
    if isinstance(tree, Mapping):
        return {k: _drop_none(v) for k, v in tree.items() if v is not None}
    if isinstance(tree, (list, tuple)):
        return [_drop_none(v) for v in tree]
    return tree


def write_config(path: Path, config: Mapping[str, Any], header: str = "") -> None:
    """Write a resolved config as TOML (``None`` values, i.e. library defaults, omitted)."""
    text = (header + "\n" if header else "") + tomli_w.dumps(_drop_none(dict(config)))
    write_text_atomic(path, text)


def shorten(config: dict[str, Any], t_final: float | None) -> dict[str, Any]:
    """``config`` with its horizon set to ``t_final`` (and the settling time kept inside it)."""
    if t_final is None:
        return config
    settle = min(float(config["run"].get("settle_time", 2.0)), 0.5 * float(t_final))
    return merge_config(config, {"run": {"t_final": float(t_final), "settle_time": settle}})


def md_table(rows: Sequence[Mapping[str, Any]], cols: Sequence[str]) -> str:
    """A Markdown table of ``rows`` (floats to 4 significant digits; ``None``, a value that does
    not exist, such as the paper's value of a row the paper does not have, as a dash)."""

    def cell(v: Any) -> str:
        if v is None:
            return "-"
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    head = "| " + " | ".join(cols) + " |"
    sep = "|" + "|".join("---" for _ in cols) + "|"
    body = ["| " + " | ".join(cell(r.get(c, "")) for c in cols) + " |" for r in rows]
    return "\n".join([head, sep, *body])
