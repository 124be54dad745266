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
from .._validation import names_tuple
from .metrics import control_metrics, error_metrics

__all__ = ["Result", "plant_labels"]

Array = NDArray[np.float64]

#: What :meth:`Result.plot` draws, by ``kind``: the function of :mod:`fracsync.viz`.
_PLOTS = {
    "states": "plot_synchronization",
    "errors": "plot_errors",
    "control": "plot_control",
    "tracking": "plot_tracking",
}


def plant_labels(plant: Any, dim: int) -> dict[str, Any]:
    """The labels a plant gives its ``dim`` measured states and its inputs, for :class:`Result`.

    ``state_names`` (a model) or ``output_names`` (a sampled plant, whose ``step`` returns a
    measurement rather than the whole state), and ``input_names``; ``None`` where the plant
    names nothing (the result then says ``x1 .. xn`` and ``u1 .. um``). Checked here, before a
    run, against ``dim`` and the plant's ``n_inputs`` (if it has one).
    """
    sampled = not hasattr(plant, "rhs") and callable(getattr(plant, "step", None))
    attr = "output_names" if sampled else "state_names"
    states = getattr(plant, attr, None)
    if states is not None:
        states = names_tuple(f"plant.{attr}", states, dim, str)
    inputs = getattr(plant, "input_names", None)
    n_inputs = getattr(plant, "n_inputs", None)
    if inputs is not None and isinstance(n_inputs, int):
        inputs = names_tuple("plant.input_names", inputs, n_inputs, str)
    return {"state_names": states, "input_names": inputs}


def _companion(names: tuple[str, ...], prefix: str, suffix: str) -> tuple[str, ...]:
    """``y1``/``e1`` beside a default ``x1``; ``<name>_ref``/``<name>_err`` beside a label."""
    return tuple(
        f"{prefix}{i + 1}" if n == f"x{i + 1}" else f"{n}{suffix}" for i, n in enumerate(names)
    )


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
    state_names
        Labels of the states (the columns of ``x``), from the plant's ``state_names``
        (``None``: ``x1 .. xd``). ``y`` and ``e`` are labelled after them
        (:attr:`reference_names`, :attr:`error_names`).
    input_names
        Labels of the inputs (the columns of ``u``), from the plant's ``input_names``
        (``None``: ``u1 .. um``).

    Notes
    -----
    The labels name the columns of :meth:`to_dataframe` and the axes of :meth:`plot`; they
    are saved and loaded with the result.
    """

    t: Array
    x: Array
    y: Array
    u: Array
    parts: dict[str, Array] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    state_names: tuple[str, ...] | None = None
    input_names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        d = int(np.shape(self.x)[1]) if np.ndim(self.x) == 2 else 0
        m = int(np.shape(self.u)[1]) if np.ndim(self.u) == 2 else 0
        states = names_tuple("state_names", self.state_names, d, lambda i: f"x{i}")
        # a partial result before the first input has no input columns (and so no names)
        inputs = names_tuple("input_names", self.input_names if m else None, m, lambda i: f"u{i}")
        object.__setattr__(self, "state_names", states)
        object.__setattr__(self, "input_names", inputs)

    @property
    def reference_names(self) -> tuple[str, ...]:
        """Labels of ``y`` (master or reference): ``y1 .. yd``, or ``<state name>_ref``."""
        assert self.state_names is not None
        return _companion(self.state_names, "y", "_ref")

    @property
    def error_names(self) -> tuple[str, ...]:
        """Labels of ``e = x - y``: ``e1 .. ed``, or ``<state name>_err``."""
        assert self.state_names is not None
        return _companion(self.state_names, "e", "_err")

    @property
    def e(self) -> Array:
        """Tracking error ``x - y`` (eq. 5), ``(N + 1, d)``."""
        return self.x - self.y

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def __repr__(self) -> str:
        # shapes and labels, not the arrays (a 10 s run holds 10^4 samples of each)
        n = int(np.shape(self.t)[0]) if np.ndim(self.t) else 0
        span = f"t = {float(self.t[0]):g} .. {float(self.t[-1]):g}" if n else "empty"
        parts = ", ".join(sorted(self.parts)) or "none"
        info = ", ".join(sorted(self.info)) or "none"
        return (
            f"Result({n} samples, {span}, states {list(self.state_names or ())}, inputs "
            f"{list(self.input_names or ())}, parts: {parts}; info: {info})"
        )

    def metrics(self, *, settle_time: float = 2.0) -> dict[str, float]:
        """Error metrics of every component and control energy/peak; see :mod:`.metrics`."""
        out = error_metrics(self.t, self.e, settle_time=settle_time)
        out.update(control_metrics(self.t, self.u))
        return out

    def to_dataframe(self) -> Any:
        """A :class:`pandas.DataFrame` with one row per sample (needs ``fracsync[data]``).

        Columns: ``t``; the states (:attr:`state_names`, by default ``x1 .. xd``), the master
        or reference (:attr:`reference_names`: ``y1 ..`` or ``<name>_ref``), the errors
        (:attr:`error_names`: ``e1 ..`` or ``<name>_err``), the inputs (:attr:`input_names`)
        and every logged part (``name`` or ``name1 .. namek``).
        """
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError(
                "Result.to_dataframe needs pandas: pip install 'fracsync[data]'"
            ) from exc
        assert self.state_names is not None and self.input_names is not None
        cols: dict[str, Array] = {"t": self.t}
        for names, arr in (
            (self.state_names, self.x),
            (self.reference_names, self.y),
            (self.error_names, self.e),
            (self.input_names, self.u),
        ):
            for i, label in enumerate(names):
                cols[label] = arr[:, i]
        for name, arr in self.parts.items():
            a = np.asarray(arr)
            if a.ndim == 1:
                cols[name] = a
            else:
                for i in range(a.shape[1]):
                    cols[f"{name}{i + 1}"] = a[:, i]
        return pd.DataFrame(cols)

    def plot(self, kind: str = "states", **kwargs: Any) -> Any:
        """A matplotlib figure of this run, drawn by :mod:`fracsync.viz` (labelled by name).

        Parameters
        ----------
        kind
            ``"states"`` (master or reference dashed, plant solid, one panel per state:
            :func:`~fracsync.viz.plot_synchronization`), ``"errors"``
            (:func:`~fracsync.viz.plot_errors`), ``"control"`` (the inputs and the logged
            parts: :func:`~fracsync.viz.plot_control`) or ``"tracking"`` (one component and
            its error: :func:`~fracsync.viz.plot_tracking`).
        **kwargs
            Passed to that function (``title=``, ``zoom=``, ``parts=``, ``component=``, ...).

        Returns
        -------
        matplotlib.figure.Figure
            Save it with :func:`fracsync.viz.save_figure` (or ``fig.savefig``).
        """
        if kind not in _PLOTS:
            raise ValueError(f"kind must be one of {', '.join(map(repr, _PLOTS))}, got {kind!r}")
        from .. import viz

        return getattr(viz, _PLOTS[kind])(self, **kwargs)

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
        labels = {"state_names": self.state_names, "input_names": self.input_names}
        meta = {"metrics": metrics, "info": self.info, "labels": labels}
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
        labels: dict[str, Any] = {}
        meta = p.with_suffix(".json")
        if meta.exists():
            saved = json.loads(meta.read_text())
            info, labels = saved.get("info", {}), saved.get("labels", {})
        return cls(parts=parts, info=info, **arrays, **labels)
