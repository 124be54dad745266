"""``fracsync list``: the reproduce targets, built-in experiments and shipped systems."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["add_list_parser"]


def add_list_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``list`` sub-command to ``subparsers`` and return it."""
    lst = subparsers.add_parser("list", help="list targets, experiments and systems")
    lst.set_defaults(func=_cmd_list)
    return lst


def _cmd_list(args: argparse.Namespace) -> int:
    from ..experiments.targets import BUILTIN_EXPERIMENTS, TARGETS
    from ..systems.catalogue import list_systems

    print("reproduce targets: " + ", ".join(TARGETS))
    print("experiments:       " + ", ".join(sorted(BUILTIN_EXPERIMENTS)))
    print("systems:")
    for name, desc in list_systems().items():
        print(f"  {name:18s} {desc}")
    return 0
