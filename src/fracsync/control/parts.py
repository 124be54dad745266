"""The parts of the law (6) built from a :class:`~fracsync.control.config.ControllerConfig`.

The estimator's network ``f_hat`` (eqs. 10-17), the printed error model ``psi`` of eq. (51),
the working ``psi`` and the working NMPC (:mod:`fracsync.control.predictor.working`): one
builder per part, each reading only its part of the config tree. :class:`~fracsync.control.
SynchronizingController` builds its parts with them, and a caller may build one to hand it in.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .config import ConfigFieldError, ControllerConfig, NetworkSpec
from .predictor.working import CompensatorModel, WorkingPredictiveController

__all__ = ["build_f_network", "build_psi_network", "build_working_predictor", "build_working_psi"]


def _network(
    spec: NetworkSpec, centers: Any, sigma: Any, scale: Any = 1.0, input_sigma: Any = None
) -> Any:
    """An RNT2FNN (or, for ``spec.kind = "type1"``, an RNT1FNN on the interval midpoints).

    ``sigma`` is the MF width interval; the input widths are ``input_sigma`` (default
    ``spec.input_sigma``) times ``scale`` (a number or one per input).
    """
    from ..fuzzy import RNT1FNN, RNT2FNN

    w = spec.recurrent_weight
    opts = spec.options()
    xlo, xup = spec.mfs()[2] if input_sigma is None else input_sigma
    if spec.kind == "type2":
        xs = None if spec.singleton else (xlo * scale, xup * scale)
        return RNT2FNN(centers, sigma, input_sigma=xs, recurrent_weight=w, **opts)
    lo, up = sigma
    xm = None if spec.singleton else 0.5 * (xlo + xup) * scale
    return RNT1FNN(centers, 0.5 * (lo + up), input_sigma=xm, recurrent_weight=w, **opts)


def build_f_network(config: ControllerConfig) -> Any:
    """The network ``f_hat`` of ``config`` (``estimator.network`` on the slave state)."""
    spec = config.estimator.network
    assert config.state_dim is not None
    if spec.per_input:  # one partition per input (rows): arrays of shape (n, N) and (n,)
        try:
            c_rows, lo, up, xlo, xup = spec.mf_arrays(config.state_dim)
        except ConfigFieldError as exc:
            raise exc.under("estimator") from None
        return _network(spec, c_rows, (lo, up), input_sigma=(xlo, xup))
    c, sigma, _ = spec.mfs()
    centers = np.tile(np.asarray(c), (config.state_dim, 1))
    return _network(spec, centers, sigma)


def build_psi_network(config: ControllerConfig) -> Any:
    """The printed error model ``psi`` of ``config``: MFs at ``centers`` times each input's scale.

    The scales are ``e_scale`` for the errors, the compensator's gain for ``u_c`` and
    ``max_up`` for ``u_p``; widths and input widths are ``predictor.printed.network``'s times
    the scale.
    """
    pc = config.predictor.printed
    spec = pc.network
    scales = [pc.e_scale] * len(pc.e_lags)
    if pc.input_uc:
        scales.append(config.compensator_gain)
    if pc.input_up:
        scales.append(config.predictor.max_up)
    s = np.asarray(scales)
    mf, (lo, up), _ = spec.mfs()
    k = len(mf)
    centers = np.stack([c * s for c in mf], axis=1)
    slo = np.stack([lo * s] * k, axis=1)
    sup = np.stack([up * s] * k, axis=1)
    return _network(spec, centers, (slo, sup), s)


def build_working_psi(config: ControllerConfig) -> Any:
    """The antecedent network of the working ``psi``: one input ``e_n / s_e``.

    ``predictor.working.network`` (default: 2 MFs at ``+-1``, in units of the scale); no
    recurrence (the model is stateless, so its rollouts need no rewinding).
    """
    spec = config.predictor.working.network
    c, sigma, _ = spec.mfs()
    return _network(spec, [list(c)], sigma)


def build_working_predictor(
    config: ControllerConfig, Pb: Any, *, use_jit: bool | None = None
) -> WorkingPredictiveController:
    """The working NMPC of ``config`` (``P b`` of the controller's Lyapunov matrix)."""
    fb, wp = config.feedback, config.predictor.working
    kind = config.compensator.kind if config.compensator.enabled else None
    uc = CompensatorModel.of(
        kind, config.compensator_gain, config.compensator_width, Pb, fb.order, config.dt
    )
    return WorkingPredictiveController(
        build_working_psi(config),
        K=fb.K,
        order=fb.order,
        dt=config.dt,
        max_up=config.predictor.max_up,
        compensator=uc,
        lags_e=wp.lags_e,
        lags_u=wp.lags_u,
        Np=wp.Np,
        time_constant=wp.time_constant,
        input_gain=wp.input_gain,
        Nc=wp.Nc,
        effort=wp.effort,
        skill_window=wp.skill_window,
        p0=wp.p0,
        forgetting=wp.forgetting,
        use_jit=use_jit,
    )
