"""The result of a closed-loop simulation."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._atomic import atomic_write, write_text_atomic
from .._json import dumps
from .metrics import control_metrics, error_metrics

__all__ = ["Result"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Result:
    """A closed-loop run.

    Attributes
    ----------
    t
        Sample times, shape ``(N + 1,)``.
    x
        Plant (slave) states, ``(N + 1, d)``.
    y
        Master states or tabulated reference, ``(N + 1, d)``.
    u
        Applied input at each sample (held over the next interval), ``(N + 1, m)``; the last
        row is computed but never applied.
    parts
        Every named part of the control (``"fhat"``, ``"feedback"``, ``"uc"``, ``"up"``, ...)
        and any other logged signal, each ``(N + 1,)`` or ``(N + 1, m)``.
    info
        Free-form metadata (configuration, timings, divergence, ...).
    """

    t: Array
    x: Array
    y: Array
    u: Array
    parts: dict[str, Array] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def e(self) -> Array:
        """Tracking error ``x - y`` (eq. 5), ``(N + 1, d)``."""
        return self.x - self.y

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def metrics(self, *, settle_time: float = 2.0) -> dict[str, float]:
        """Error metrics of every component and control energy/peak; see :mod:`.metrics`."""
        out = error_metrics(self.t, self.e, settle_time=settle_time)
        out.update(control_metrics(self.t, self.u))
        return out

    def to_dataframe(self) -> Any:
        """A :class:`pandas.DataFrame` with one row per sample (needs ``fracsync[data]``)."""
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError(
                "Result.to_dataframe needs pandas: pip install 'fracsync[data]'"
            ) from exc
        cols: dict[str, Array] = {"t": self.t}
        for name, arr in (("x", self.x), ("y", self.y), ("e", self.e), ("u", self.u)):
            for i in range(arr.shape[1]):
                cols[f"{name}{i + 1}"] = arr[:, i]
        for name, arr in self.parts.items():
            a = np.asarray(arr)
            if a.ndim == 1:
                cols[name] = a
            else:
                for i in range(a.shape[1]):
                    cols[f"{name}{i + 1}"] = a[:, i]
        return pd.DataFrame(cols)

    def save(
        self, directory: str | os.PathLike[str], *, name: str = "result", settle_time: float = 2.0
    ) -> Path:
        """Write ``name.npz`` (all arrays) and ``name.json`` (metrics and info) atomically.

        The JSON's metrics are :meth:`metrics` with ``settle_time``.
        """
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        arrays = {"t": self.t, "x": self.x, "y": self.y, "u": self.u}
        arrays.update({f"part_{k}": np.asarray(v) for k, v in self.parts.items()})
        atomic_write(out / f"{name}.npz", lambda fh: np.savez_compressed(fh, **arrays))  # type: ignore[arg-type]
        metrics = self.metrics(settle_time=settle_time) if len(self) > 1 else {}
        meta = {"metrics": metrics, "info": self.info}
        write_text_atomic(out / f"{name}.json", dumps(meta, indent=2, sort_keys=True))
        return out / f"{name}.npz"

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Result:
        """Read a result written by :meth:`save` (give the ``.npz`` path)."""
        p = Path(path)
        with np.load(p) as data:
            parts = {k[5:]: data[k] for k in data.files if k.startswith("part_")}
            arrays = {k: data[k] for k in ("t", "x", "y", "u")}
        info: dict[str, Any] = {}
        meta = p.with_suffix(".json")
        if meta.exists():
            info = json.loads(meta.read_text()).get("info", {})
        return cls(parts=parts, info=info, **arrays)
