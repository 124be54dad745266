"""Performance metrics of a closed-loop run.

Error means and sums run over every sample ``t_0 .. t_N`` of the run, initial condition
included: this is what ``mean(e.^2)`` over a simulated record gives (in Example 1 the initial
error ``e(0) = (1, -1)`` alone adds ``1/(N+1) = 1e-4`` to each MSE; docs/method.md, "What
Table 1's MSEs measure"). Integrals use the rectangle rule on the sample grid, which is exact
for the zero-order-held control and consistent for the errors.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import expected, finite_tuple

__all__ = [
    "control_metrics",
    "effort_metrics",
    "error_metrics",
    "estimate_from_parts",
    "residual_metrics",
    "unknown_along",
    "window_error_metrics",
    "window_mask",
]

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


# -- steady-state window, control effort, estimator residual -----------------------------------
#
# Comparisons of controllers (``fracsync compare``) rank them after the transient, over a
# stated window ``[t0, t1]``, and report what each spends. The window includes both ends (on
# the sample grid, up to a relative 1e-9 of the step).


def window_mask(t: Array, window: tuple[float, float]) -> NDArray[np.bool_]:
    """Samples with ``t0 <= t <= t1`` (both ends included, to 1e-9 of a step).

    Raises
    ------
    ValueError
        If the window is not ``t0 < t1`` (finite) or holds no sample.
    """
    t = np.asarray(t, dtype=np.float64)
    t0, t1 = finite_tuple("window", window, 2)
    if not t0 < t1:
        raise expected("window", "(t0, t1) with t0 < t1", window)
    slack = 1e-9 * (float(t[1] - t[0]) if t.shape[0] > 1 else 1.0)
    mask = (t >= t0 - slack) & (t <= t1 + slack)
    if not np.any(mask):
        raise ValueError(f"window {window!r} holds no sample of [{t[0]:g}, {t[-1]:g}]")
    return mask


def window_error_metrics(t: Array, e: Array, *, window: tuple[float, float]) -> dict[str, float]:
    """RMS and max of each error component over the window.

    Returns
    -------
    dict
        ``win_rms_ei = sqrt(mean e_i^2)`` and ``win_max_ei = max |e_i|`` over the samples of
        :func:`window_mask` (``e1``, ``e2``, ...).
    """
    return _rms_and_max(t, e, window, "e")


def effort_metrics(
    t: Array, u: Array, *, window: tuple[float, float] | None = None
) -> dict[str, float]:
    """Control effort of each input channel (``u1``, ``u2``, ...), over the applied samples.

    ``u[N]`` is computed but never applied, so samples ``0 .. N-1`` count. The total variation
    ``sum_n |u[n+1] - u[n]|`` measures chattering (a sign compensator that alternates every
    sample adds twice its gain per sample).

    Returns
    -------
    dict
        ``peak_ui`` (max ``|u_i|``), ``rms_ui`` (``sqrt(mean u_i^2)``), ``tv_ui`` (total
        variation) over the whole run; with ``window``, also ``win_peak_ui``, ``win_rms_ui``
        and ``win_tv_ui`` over the applied samples in the window (the variation between
        consecutive samples both in it).
    """
    t = np.asarray(t, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64).reshape(t.shape[0], -1)
    applied = u[:-1] if t.shape[0] > 1 else u
    parts: list[tuple[str, Array]] = [("", applied)]
    if window is not None:
        mask = window_mask(t, window)[: applied.shape[0]]
        parts.append(("win_", applied[mask]))
    out: dict[str, float] = {}
    for prefix, block in parts:
        for i in range(block.shape[1]):
            col = block[:, i]
            name = f"u{i + 1}"
            empty = col.size == 0
            out[f"{prefix}peak_{name}"] = float("nan") if empty else float(np.max(np.abs(col)))
            out[f"{prefix}rms_{name}"] = float("nan") if empty else float(np.sqrt(np.mean(col**2)))
            out[f"{prefix}tv_{name}"] = float(np.sum(np.abs(np.diff(col))))
    return out


def residual_metrics(t: Array, residual: Array, *, window: tuple[float, float]) -> dict[str, float]:
    """RMS and max of the estimator residual ``f + d - f_hat`` per channel over the window.

    ``residual`` is what the error dynamics (7) see of the unknown part,
    ``D^q e = A e + b (f + d - f_hat) + b u_c + b u_p``: ``resid1``, ``resid2``, ... (one per
    input channel).

    Returns
    -------
    dict
        ``win_rms_residi`` and ``win_max_residi``.
    """
    return _rms_and_max(t, residual, window, "resid")


def unknown_along(plant: Any, t: Array, x: Array) -> Array | None:
    """``f + d`` of a slave along its recorded trajectory, ``(N + 1, n_inputs)``.

    ``plant.unknown(t, x, x_delayed) + plant.disturbance(t)`` at every sample, on the plant's
    true states ``x`` (not the measured ones), with ``x(t_n - tau_k)`` read from the recorded
    samples exactly as the solver reads them (:class:`fracsync.fde.delay.DelayBuffer`: the
    history before ``t = 0``, linear interpolation off the grid, time-varying delays).

    Returns ``None`` for a plant that does not expose ``unknown`` and ``disturbance`` (the
    :class:`fracsync.systems.Slave` protocol), e.g. a sampled plant or a model of your own.
    """
    from ..fde.delay import DelayBuffer

    if not (
        callable(getattr(plant, "unknown", None)) and callable(getattr(plant, "disturbance", None))
    ):
        return None
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64).reshape(t.shape[0], -1)
    delays = tuple(getattr(plant, "delays", ()))
    dt = float(t[1] - t[0]) if t.shape[0] > 1 else 1.0
    buf = DelayBuffer(delays, dt, x[0].copy(), getattr(plant, "history", None)) if delays else None
    empty = np.zeros((0, x.shape[1]))
    rows = []
    for n in range(t.shape[0]):
        # sample n's delayed states come from samples <= n - 1 (sample 0 is in the buffer)
        xd = buf.lookup(n) if buf is not None else empty
        if buf is not None and n:
            buf.push(x[n])
        f = np.asarray(plant.unknown(t[n], x[n], xd), dtype=np.float64).reshape(-1)
        d = np.asarray(plant.disturbance(t[n]), dtype=np.float64).reshape(-1)
        rows.append(f + d)
    return np.asarray(rows)


def estimate_from_parts(parts: Mapping[str, Any]) -> Array | None:
    """The controller's estimate of the unknown ``f + d`` from a :class:`Result`'s parts.

    ``-parts["u_fhat"]`` for the law (6) (:class:`~fracsync.control.SynchronizingController`,
    its channel bank and the ideal estimators), ``parts["f_hat"]`` for the sliding mode of
    Lin & Lee, ``parts["F"]`` (the cancelled model) for the HPS of Wang et al.; ``None`` if
    the controller logs none of them (e.g. a PID).
    """
    if "u_fhat" in parts:
        return -np.asarray(parts["u_fhat"], dtype=np.float64)
    for key in ("f_hat", "F"):
        if key in parts:
            return np.asarray(parts[key], dtype=np.float64)
    return None


def _rms_and_max(t: Any, values: Any, window: tuple[float, float], name: str) -> dict[str, float]:
    """``win_rms_<name>i`` and ``win_max_<name>i`` of every column of ``values`` in ``window``."""
    mask = window_mask(t, window)
    v = np.asarray(values, dtype=np.float64).reshape(np.shape(t)[0], -1)[mask]
    out: dict[str, float] = {}
    for i in range(v.shape[1]):
        col = v[:, i]
        out[f"win_rms_{name}{i + 1}"] = float(np.sqrt(np.mean(col**2)))
        out[f"win_max_{name}{i + 1}"] = float(np.max(np.abs(col)))
    return out
