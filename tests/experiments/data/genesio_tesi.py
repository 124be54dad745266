"""A fractional Genesio-Tesi chain pair in chain form (3 states, q = 0.95, a delayed term and
a disturbance 0.3 sin 3t in the slave): a user's plant the project does not ship, for tests."""

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np


@dataclass(frozen=True)
class GTMaster:
    order: float = 0.95
    x0: tuple = (0.1, 0.2, -0.1)
    dim: ClassVar[int] = 3
    structure: ClassVar[str] = "chain"
    delays: ClassVar[tuple] = ()

    def rhs(self, t, y, yd, u=None):
        return np.array([y[1], y[2], -6.0 * y[0] - 2.92 * y[1] - 1.2 * y[2] + y[0] ** 2])


@dataclass(frozen=True)
class GTSlave:
    order: float = 0.95
    tau: float = 0.01
    x0: tuple = (0.5, -0.3, 0.2)
    dim: ClassVar[int] = 3
    n_inputs: ClassVar[int] = 1
    structure: ClassVar[str] = "chain"

    @property
    def delays(self):
        return (self.tau,)

    def rhs(self, t, x, xd, u=None):
        uu = 0.0 if u is None else float(np.asarray(u).reshape(-1)[0])
        f = (
            -5.5 * x[0]
            - 3.0 * x[1]
            - 1.0 * x[2]
            + 1.1 * x[0] ** 2
            + 0.1 * xd[0, 0]
            + 0.3 * math.sin(3 * t)
        )
        return np.array([x[1], x[2], f + uu])
