"""A delayed fractional Lorenz master and a delayed fractional Rossler slave (not in the docs).

Written from the tutorial's table of model attributes alone, as a new user would; used by the
tests of ``fracsync setup`` as a second plant whose values nobody tuned.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np


@dataclass(frozen=True)
class LorenzMaster:
    """Lorenz system with delays in two couplings, no input."""

    sigma: float = 10.0
    rho: float = 28.0
    beta: float = 8.0 / 3.0
    tau: float = 0.01
    order: float = 0.99
    x0: tuple[float, ...] = (1.0, 2.0, 20.0)

    dim: ClassVar[int] = 3
    structure: ClassVar[str] = "channels"

    @property
    def delays(self) -> tuple[float, ...]:
        return (self.tau,)

    def rhs(self, t: float, y: np.ndarray, y_delayed: np.ndarray, u: Any = None) -> np.ndarray:
        yd = y_delayed[0]
        return np.array(
            [
                self.sigma * (y[1] - y[0]),
                self.rho * yd[0] - y[1] - y[0] * y[2],
                y[0] * y[1] - self.beta * yd[2],
            ]
        )


@dataclass(frozen=True)
class RosslerSlave:
    """Rossler system with a delay in the second equation and one input per state."""

    a: float = 0.2
    b: float = 0.2
    c: float = 5.7
    tau: float = 0.01
    order: float = 0.99
    x0: tuple[float, ...] = (2.0, -3.0, 1.0)

    dim: ClassVar[int] = 3
    n_inputs: ClassVar[int] = 3
    structure: ClassVar[str] = "channels"

    @property
    def delays(self) -> tuple[float, ...]:
        return (self.tau,)

    def rhs(self, t: float, x: np.ndarray, x_delayed: np.ndarray, u: Any = None) -> np.ndarray:
        xd = x_delayed[0]
        dx = np.array(
            [
                -x[1] - x[2],
                x[0] + self.a * xd[1],
                self.b + x[2] * (x[0] - self.c),
            ]
        )
        return dx if u is None else dx + np.asarray(u, dtype=float)
