"""Performance metrics of a closed-loop run.

Error means and sums run over every sample ``t_0 .. t_N`` of the run, initial condition
included: this is what ``mean(e.^2)`` over a simulated record gives (in Example 1 the initial
error ``e(0) = (1, -1)`` alone adds ``1/(N+1) = 1e-4`` to each MSE; docs/method.md, "What
Table 1's MSEs measure"). Integrals use the rectangle rule on the sample grid, which is exact
for the zero-order-held control and consistent for the errors.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["control_metrics", "error_metrics"]

Array = NDArray[np.float64]


def error_metrics(t: Array, e: Array, *, settle_time: float = 2.0) -> dict[str, float]:
    """Metrics of each error component ``e[:, i]`` (named ``e1``, ``e2``, ...).

    Returns
    -------
    dict
        ``mse_ei`` (mean of e^2, Table 1), ``rss_ei`` (the paper's ``sqrt(sum e^2)`` of
        Table 2, over the same samples), ``iae_ei`` (integral of |e|), ``ise_ei`` (integral of
        e^2), ``max_ei`` (max |e| over ``t >= settle_time``), ``final_ei`` (|e| at the end),
        ``steady_rms_ei`` (RMS over ``t >= settle_time``).
    """
    t = np.asarray(t, dtype=np.float64)
    e = np.asarray(e, dtype=np.float64).reshape(t.shape[0], -1)
    dt = float(t[1] - t[0]) if t.shape[0] > 1 else 0.0
    body = e
    late = e[t >= settle_time]
    out: dict[str, float] = {}
    for i in range(e.shape[1]):
        name = f"e{i + 1}"
        col = body[:, i]
        out[f"mse_{name}"] = float(np.mean(col**2)) if col.size else float("nan")
        out[f"rss_{name}"] = float(np.sqrt(np.sum(col**2)))
        out[f"iae_{name}"] = float(np.sum(np.abs(col)) * dt)
        out[f"ise_{name}"] = float(np.sum(col**2) * dt)
        lc = late[:, i]
        out[f"max_{name}"] = float(np.max(np.abs(lc))) if lc.size else float("nan")
        out[f"steady_rms_{name}"] = float(np.sqrt(np.mean(lc**2))) if lc.size else float("nan")
        out[f"final_{name}"] = float(abs(e[-1, i]))
    return out


def control_metrics(t: Array, u: Array) -> dict[str, float]:
    """Energy (integral of u^2) and peak |u| of each input channel (``u1``, ``u2``, ...)."""
    t = np.asarray(t, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64).reshape(t.shape[0], -1)
    dt = float(t[1] - t[0]) if t.shape[0] > 1 else 0.0
    out: dict[str, float] = {}
    for i in range(u.shape[1]):
        col = u[:-1, i]  # u[N] is never applied
        out[f"energy_u{i + 1}"] = float(np.sum(col**2) * dt)
        out[f"peak_u{i + 1}"] = float(np.max(np.abs(col))) if col.size else float("nan")
    return out
