"""The compiled right-hand side of the projected adaptive law (the optional ``fast`` extra).

:func:`projected_rhs` is :meth:`FractionalAdaptiveLaw._rhs_projected` as a
:class:`~fracsync.fde.CompiledRhs`, so that the law's stepper takes each step in one compiled
call: ``D^q theta = u - (theta^T u / |theta|^2) theta`` when ``|theta| >= radius`` and
``theta^T u > 0`` (the input's outward part removed on the sphere), ``u`` otherwise; ``u =
gamma s zeta`` is the held input. The sums run left to right, as numpy's dot product does for
short vectors, so the two paths agree to round-off (bit for bit where numpy's sums are in
order). Imported only when the kernels are on: it imports numba.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from typing import Any

import numpy as np
from numba import carray

from ..fde.compiled import CompiledRhs, RhsKernel, single_rhs

__all__ = ["projected_rhs"]


def _projected_c(t: float, xp: Any, xdp: Any, up: Any, pp: Any, dxp: Any) -> None:
    p = carray(pp, 2)  # n, radius^2
    n = int(p[0])
    x, u, dx = carray(xp, n), carray(up, n), carray(dxp, n)
    nrm2 = 0.0
    for i in range(n):
        nrm2 += x[i] * x[i]
    radial = 0.0
    for i in range(n):
        radial += x[i] * u[i]
    if nrm2 >= p[1] and radial > 0.0:
        c = radial / nrm2
        for i in range(n):
            dx[i] = u[i] - c * x[i]
    else:
        for i in range(n):
            dx[i] = u[i]


@lru_cache(maxsize=32)
def _kernel(n: int) -> RhsKernel:
    return RhsKernel(_projected_c, dim=n, n_delays=0, n_inputs=n, n_params=2)


def projected_rhs(
    n: int, radius: float, python: Callable[[float, Any, Any, Any], Any]
) -> CompiledRhs:
    """The projected law of ``n`` parameters in the ball of ``radius``; ``python`` is its
    reference (the numpy path)."""
    return single_rhs(python, _kernel(int(n)), np.array([float(n), radius**2]))
