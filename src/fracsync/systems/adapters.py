"""Adapters that present a plant in the units and coordinates a controller works in."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import check_finite, expected, finite_tuple

__all__ = ["ScaledSampledPlant"]

Array = NDArray[np.float64]


@dataclass
class ScaledSampledPlant:
    """A sampled plant (``reset()``, ``step(u)``) whose measurements are shown affinely scaled.

    The controller sees ``scale * (y - offset)`` per measured channel; inputs pass unchanged.
    Example 3 uses it to show the actuator's position in centimetres about mid-stroke (see
    ``fracsync/experiments/data/example3.toml`` for why the units matter to eq. 55).

    Parameters
    ----------
    plant
        The sampled plant, e.g. :class:`fracsync.systems.eha.EHAPlant`.
    scale
        One factor per measurement, or one for all.
    offset
        Subtracted before scaling (plant units), one per measurement or one for all.
    start
        Where to start, in the *scaled* coordinates of the first measurement (``None``: the
        plant's own default initial state).
    order
        The fractional order the controller assumes (used to tabulate reference derivatives).
    """

    plant: Any
    scale: Any = 1.0
    offset: Any = 0.0
    start: float | None = None
    order: float = 1.0
    _scale: Array = field(init=False, repr=False)
    _offset: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._scale = np.array(finite_tuple("scale", self.scale))
        self._offset = np.array(finite_tuple("offset", self.offset))
        if not np.all(self._scale != 0):
            raise expected("scale", "finite and non-zero", self.scale)
        if self.start is not None:
            check_finite("start", self.start)

    @property
    def dt_control(self) -> float:
        return float(self.plant.dt_control)

    @property
    def output_names(self) -> tuple[str, ...] | None:
        """The plant's labels of what it measures (the units are the scaled ones)."""
        return getattr(self.plant, "output_names", None)

    @property
    def input_names(self) -> tuple[str, ...] | None:
        """The plant's labels of its inputs."""
        return getattr(self.plant, "input_names", None)

    def _show(self, y: Any) -> Array:
        if type(y) is not np.ndarray or y.dtype != np.float64 or y.ndim != 1:
            y = np.asarray(y, dtype=np.float64).reshape(-1)
        out: Array = (y - self._offset) * self._scale
        return out

    def reset(self) -> Array:
        """Reset the plant (at ``start`` if given) and return the scaled measurement."""
        if self.start is None:
            return self._show(self.plant.reset())
        x0 = float(self.start) / float(self._scale[0]) + float(self._offset[0])
        return self._show(self.plant.reset(x0))

    def step(self, u: Any) -> Array:
        """Hold ``u`` over one sample; return the scaled measurement."""
        return self._show(self.plant.step(u))
