"""Finished closed-loop runs kept under an output folder, so that a rerun computes nothing twice.

A run is stored as ``ROOT/<key>.npz`` and ``ROOT/<key>.json`` (:meth:`fracsync.sim.Result.save`,
each file written to a temporary name and renamed; the JSON, written last, marks the run
complete). The key is a hash of the resolved config, the fracsync version and the arithmetic
path (compiled kernels or numpy), so a changed config, another release or the other path never
reuses a result: it is computed again.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .._jit import jit_default
from ..sim import Result
from ._files import jsonable

__all__ = ["RunCache", "run_key"]


def run_key(config: Mapping[str, Any]) -> str:
    """The cache key of a resolved config (with this fracsync's version and arithmetic path)."""
    from .._version import __version__

    payload = {
        "config": jsonable(dict(config)),
        "fracsync": __version__,
        "path": "compiled" if jit_default() else "numpy",
    }
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:20]


class RunCache:
    """Results of resolved configs under ``root`` (created on the first :meth:`put`)."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)

    def _paths(self, config: Mapping[str, Any]) -> tuple[Path, Path]:
        key = run_key(config)
        return self.root / f"{key}.npz", self.root / f"{key}.json"

    def __contains__(self, config: Mapping[str, Any]) -> bool:
        npz, meta = self._paths(config)
        return npz.exists() and meta.exists()

    def get(self, config: Mapping[str, Any]) -> Result | None:
        """The stored result of ``config``, or ``None`` (missing, incomplete or unreadable)."""
        npz, meta = self._paths(config)
        if not (npz.exists() and meta.exists()):
            return None
        try:
            return Result.load(npz)
        except Exception:  # a damaged file is not a result: it is computed again
            return None

    def put(self, config: Mapping[str, Any], result: Result) -> None:
        """Store ``result`` as the result of ``config``."""
        self.root.mkdir(parents=True, exist_ok=True)
        npz, _ = self._paths(config)
        result.save(self.root, name=npz.stem)
