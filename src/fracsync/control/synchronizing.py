r"""The synchronizing controller of eq. (6).

.. math::  u = -\hat f - K^T e + D^q y_n + u_c + u_p                     \qquad (6)

with ``e = x - y`` (eq. 5; note the paper's Table 1 reports ``e_1 = y_1 - x_1``, the opposite
sign, which does not change an MSE), ``f_hat`` the estimate of the slave's unknown part (the
network of eqs. 10-17 adapted by ``D^q theta = gamma e^T P b zeta``, eq. 40, or the time-delay
estimate of :mod:`fracsync.control.estimators`), the compensator ``u_c`` of eq. (44) and the
predictive term ``u_p`` of Section 4. Every part can be switched off for ablations.

Elsewhere: the configuration tree and its checks (:mod:`fracsync.control.config`), the parts'
builders (:mod:`fracsync.control.parts`), the compatibility check
(:mod:`fracsync.control.compat`), per-channel plants (:mod:`fracsync.control.channels`) and
the reference controllers (:mod:`fracsync.control.ideal`). (Over 500 lines: the controller
alone, its numpy sample and the packing of its compiled twin, which share its state.)
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .._jit import resolve_use_jit
from . import _kernels
from .compat import check_compatible
from .compensators import SignCompensator, SmoothCompensator
from .config import ConfigFieldError, ControllerConfig
from .design import check_matignon, companion_matrix, input_vector, lyapunov_P
from .estimators import TimeDelayEstimator, newest_weight
from .parts import build_f_network, build_psi_network, build_working_predictor
from .predictor.printed import PredictiveController, RegressorModel
from .predictor.working import WorkingPredictiveController

__all__ = ["ControlOutput", "ControllerConfig", "SynchronizingController"]

Array = NDArray[np.float64]


def _vector(x: Any) -> Array:
    """``x`` as a 1-D float array (itself if it is one: the loop passes arrays each sample)."""
    if type(x) is np.ndarray and x.dtype == np.float64 and x.ndim == 1:
        return x
    return np.asarray(x, dtype=np.float64).reshape(-1)


class ControlOutput(NamedTuple):
    """The input and its parts (eq. 6): ``u = u_fhat + u_fb + dqy_n + u_c + u_p - known``
    (divided by the nominal input gain ``estimator.tde.input_gain`` of the TDE kinds)."""

    u: float
    u_fhat: float
    """``-f_hat``."""
    u_fb: float
    """``-K^T e``."""
    u_c: float
    u_p: float
    dqy_n: float
    """The master's ``D^q y_n`` that was fed forward."""


class SynchronizingController:
    r"""The law (6) with its adaptive estimator (40), compensator (44) and NMPC (Section 4).

    Parameters
    ----------
    config
        A :class:`ControllerConfig`.
    f_network
        The estimator of ``f`` (a :class:`~fracsync.control.RegressorModel` with
        ``state_dim`` inputs); default built from ``config`` (:func:`build_f_network`).
    psi_network
        The error model of the NMPC; default built from ``config`` (:func:`build_psi_network`).
    psi_learner
        The learner of ``psi`` (default RLS).

    Notes
    -----
    Order of operations at sample ``t``: the time-delay estimate of ``f + d`` over the last
    sample (``estimator.kind = "composite"`` or ``"tde"``), ``f_hat = theta(t)^T zeta(x(t))``
    (kind ``"tde"``: the estimate itself), ``u_c(e(t))``, ``u_p(t)`` from the NMPC (which first
    learns from ``e_1(t)``), then ``theta(t+1)`` by one step of the adaptive law with
    ``s = e(t)^T P b`` and ``zeta`` held over the sample (the law is integrated with the
    library's stepper; the composite law adds its prediction error, :meth:`_composite_step`).
    The input the plant gets is what :meth:`step` returns unless :meth:`applied` says
    otherwise (an actuator limit: :class:`~fracsync.control.saturation.Saturated`).

    ``__call__(t, x, y, dqy)`` returns ``(u, parts)`` for :func:`fracsync.sim.simulate`;
    :meth:`step` returns a :class:`ControlOutput`.

    Examples
    --------
    >>> from fracsync.control import ControllerConfig, SynchronizingController
    >>> cfg = ControllerConfig().replace(predictor={"enabled": False})
    >>> ctrl = SynchronizingController(cfg.replace(compensator={"kind": "sign"}))
    >>> u, parts = ctrl(0.0, [1.0, -1.0], [0.0, 0.0], [0.0, 62.5])
    >>> sorted(parts)
    ['u_c', 'u_fb', 'u_fhat', 'u_p']
    >>> parts["u_fb"], parts["u_c"]  # -K^T e with e = x - y; -11 sign(e^T P b)
    (-870.0, 11.0)
    """

    def __init__(
        self,
        config: ControllerConfig | None = None,
        *,
        f_network: RegressorModel | None = None,
        psi_network: RegressorModel | None = None,
        psi_learner: Any = None,
    ) -> None:
        cfg = ControllerConfig() if config is None else config
        if not isinstance(cfg, ControllerConfig):
            raise ValueError(f"config must be a ControllerConfig, got {config!r}")
        self.config = cfg
        fb = cfg.feedback
        self.A = companion_matrix(fb.K)
        # the field's path in the message and on the error, for the TOML layer
        try:
            check_matignon(self.A, fb.order, name="K")
        except ValueError as exc:
            raise ConfigFieldError("feedback.K", str(exc).removeprefix("K ")) from None
        try:
            self.P = lyapunov_P(self.A, fb.H)
        except ValueError as exc:
            raise ConfigFieldError("feedback.H", str(exc).removeprefix("H ")) from None
        self.b = input_vector(cfg.n)
        self._K = np.asarray(fb.K)
        self._Pb = self.P @ self.b
        self._ch = cfg.channel
        assert cfg.state_dim is not None
        self._d = cfg.state_dim
        self._e = np.zeros(self._d if self._ch is None else 1)
        self._uc: SignCompensator | SmoothCompensator | None = None
        if cfg.compensator.enabled:
            gain = cfg.compensator_gain
            if cfg.compensator.kind == "sign":
                self._uc = SignCompensator(self.P, self.b, gain)
            else:
                width = cfg.compensator_width
                self._uc = SmoothCompensator(self.P, self.b, gain, width, cfg.compensator.kind)
        self.f_network: Any = None
        self._law: Any = None
        self._law_step: Any = None  # the law's step method, bound at reset
        est = cfg.estimator
        # the time-delay estimate of f + d (kinds "composite" and "tde"), on the controlled state
        self._tde: TimeDelayEstimator | None = None
        self._inv_b0 = 1.0
        if est.enabled and est.kind != "network":
            self._tde = TimeDelayEstimator(
                fb.order,
                cfg.dt,
                input_gain=est.tde.input_gain,
                time_constant=est.tde.time_constant,
                memory=est.memory,
                extrapolate=est.tde.extrapolate,
            )
            self._inv_b0 = 1.0 / est.tde.input_gain
        self._xc = self._d - 1 if self._ch is None else self._ch  # the state u acts on
        if est.enabled and est.kind != "tde":
            net = build_f_network(cfg) if f_network is None else f_network
            n_in = getattr(net, "n_inputs", cfg.state_dim)
            if n_in != cfg.state_dim:
                raise ValueError(
                    f"f_network has {n_in} inputs but the slave state has {cfg.state_dim}"
                )
            self.f_network = net
            self._theta0 = np.array(net.theta, dtype=np.float64)
            m = self._theta0.shape[0]
            self._u_law = np.empty(m)  # the composite law's held input
            self._zprev = np.empty(m)  # zeta_{k-1}, the regressor the newest TDE belongs to
            self._zprev_ok = False
        self.nmpc: PredictiveController | WorkingPredictiveController | None = None
        self._working = cfg.predictor.enabled and cfg.predictor.kind == "working"
        if self._working:
            if psi_network is not None or psi_learner is not None:
                raise ValueError(
                    "psi_network and psi_learner are for predictor='printed'; the working "
                    "predictor builds its own psi (build_working_psi)"
                )
            self.nmpc = build_working_predictor(cfg, self._Pb)
        elif cfg.predictor.enabled:
            pc = cfg.predictor.printed
            psi = build_psi_network(cfg) if psi_network is None else psi_network
            self.nmpc = PredictiveController(
                psi,
                psi_learner,
                Np=pc.Np,
                Nc=pc.Nc,
                Q=pc.Q,
                R=pc.R,
                max_up=cfg.predictor.max_up,
                du_min=pc.du_min,
                inputs=pc.inputs,
                step_response_every=pc.step_response_every,
                step_tol=pc.step_tol,
                p0=pc.p0,
                forgetting=pc.forgetting,
            )
        self._timings: dict[str, float] = {}
        self.reset()

    def _new_law(self) -> Any:
        from ..fuzzy import FractionalAdaptiveLaw

        cfg, est = self.config, self.config.estimator
        return FractionalAdaptiveLaw(
            self._theta0.shape[0],
            order=cfg.feedback.order if est.adaptive_order is None else est.adaptive_order,
            dt=cfg.dt,
            # the composite law forms its whole input (advance_input): the rate is unused there
            gamma=est.gamma if est.gamma > 0.0 else 1.0,
            theta0=self._theta0,
            radius=est.theta_radius,
            memory=est.memory,
        )

    def reset(self) -> None:
        """Back to the initial state (``theta``, recurrent states, NMPC, timings)."""
        if self.f_network is not None:
            self.f_network.reset()
            self.f_network.theta = self._theta0.copy()
            self._theta = self._theta0.copy()
            est = self.config.estimator
            learns = est.gamma > 0.0 or (est.kind == "composite" and est.composite.gamma_p > 0.0)
            self._law = self._new_law() if learns else None
            self._zprev_ok = False
            q = self.config.feedback.order if est.adaptive_order is None else est.adaptive_order
            self._b1 = newest_weight(q, self.config.dt)  # the law's newest input's weight
            # the law's step: advance (no copy) where the law has it, else the protocol's update
            law = self._law
            self._law_step = None if law is None else getattr(law, "advance", law.update)
        if self._tde is not None:
            self._tde.reset()
        if self.nmpc is not None:
            self.nmpc.reset()
        self._timings = {"fhat_s": 0.0, "adaptive_law_s": 0.0, "nmpc_s": 0.0, "compiled_s": 0.0}
        self._fused = self._compiled_sample()

    def _compiled_sample(self) -> tuple[Any, ...] | None:
        """What the compiled sample (:meth:`_step_compiled`) calls: the arguments of
        :func:`~fracsync.control._kernels.controller_terms` after its first four, the
        predictor's step as ``u_p = f(e, u_c, u_rest)`` (the working predictor's
        :meth:`~WorkingPredictiveController.advance`, the printed NMPC's
        :meth:`~fracsync.control.PredictiveController.step` on ``e[0]``, or ``None``), the
        arguments of :func:`~fracsync.control._kernels.controller_law` after its first four,
        and the law (or ``None``); ``None`` where a part has no compiled form (then
        :meth:`step` calls the parts one by one).

        Compiled: an estimator that is a fuzzy network (:meth:`~fracsync.fuzzy.FuzzyNetwork.
        sample_view`) with a law on the compiled held-input path (no ``theta_radius``, fast
        memory), or none; the working predictor (compiled), the printed NMPC (its own step, which
        runs its two kernels), or none; any compensator. The arrays that
        hold state are the parts' own (the network's recurrent state and ``theta``, the law's
        memory and ``theta``, the predictor's blocks), so the parts read what the kernel wrote.
        """
        if not resolve_use_jit(None):
            return None
        # the composite law: the network and the predictor compiled, the law's step from Python
        # (its held input is not gamma s zeta alone) on the law's compiled integrator
        composite = self._tde is not None and self.f_network is not None
        net, law, nm, uc = self.f_network, self._law, self.nmpc, self._uc
        nview = lview = None
        if net is not None:
            view = getattr(net, "sample_view", None)
            if not (callable(view) and getattr(net, "use_jit", False)):
                return None
            nview = view()
            if nview is None:  # e.g. a subclass with its own regressor: its Python methods
                return None
            if law is not None:
                lview = law.kernel_view() if callable(getattr(law, "kernel_view", None)) else None
                if lview is None:
                    return None
        predict: Any = None  # u_p from (e, u_c, u_rest), as the parts path asks each predictor
        if isinstance(nm, WorkingPredictiveController):
            if not nm.use_jit:
                return None
            predict = nm.advance
        elif isinstance(nm, PredictiveController):  # the printed NMPC: its own step (2 kernels)
            step = nm.step

            def predict(e: Array, u_c: float, u_rest: float) -> float:
                return step(float(e[0]), u_c)

        elif nm is not None:
            return None
        K_ = _kernels
        n = self._e.shape[0]
        M = 0 if nview is None else int(nview.theta.shape[0])
        n_mu = 0 if nview is None else int(nview.m_flat.shape[0])
        sizes = K_.controller_layout(n, n_mu, M)
        offsets = K_.CS_N + np.concatenate(([0], np.cumsum(sizes))).astype(np.intp)
        cf = np.zeros(int(offsets[-1]))

        def part(k: int) -> Any:
            return cf[offsets[k] : offsets[k + 1]]

        code, gain, scale = 0, 0.0, 0.0
        if isinstance(uc, SignCompensator):
            code, gain = 1, uc.gain
        elif isinstance(uc, SmoothCompensator):
            code, gain, scale = (2 if uc.shape == "tanh" else 3), uc.gain, 1.0 / uc.width
        elif uc is not None:
            return None
        cf[K_.CS_GAIN], cf[K_.CS_SCALE] = gain, scale
        part(K_.CB_K)[:] = self._K
        part(K_.CB_PB)[:] = self._Pb  # the compensators' surface weights too (both P b)
        gather = np.zeros(0, dtype=np.intp)
        n_in = 0
        if nview is not None:
            cf[K_.CS_NSCALE] = nview.scale
            part(K_.CB_MF)[:] = nview.m_flat
            part(K_.CB_NEGA)[:] = nview.neg_a_flat
            part(K_.CB_OML)[:] = nview.oml_flat
            part(K_.CB_LAM)[:] = nview.lam_flat
            n_in = int(nview.gather.shape[0])
            gather = np.asarray(nview.gather, dtype=np.intp).reshape(-1)
        # placeholders of the right types for the parts a loop does not have
        tables, flat, state = np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1, 1))
        theta = self._theta if net is not None else np.zeros(1)
        self._ring = 1
        if lview is not None:
            assert law is not None
            cf[K_.CS_GAMMA] = law.gamma
            part(K_.CB_Y0)[:] = lview.y0
            part(K_.CB_L1)[:] = lview.L1
            part(K_.CB_R1)[:] = lview.R1
            tables, flat, state, theta = lview.tables, lview.flat, lview.state, lview.y
            self._ring = lview.ring
            if composite:
                cmp = self.config.estimator.composite
                cf[K_.CS_GP], cf[K_.CS_B1] = cmp.gamma_p, self._b1
                cf[K_.CS_NORM] = 1.0 if cmp.normalized else 0.0
                cf[K_.CS_GAMMA] = self.config.estimator.gamma  # the law's own is 1 for gamma 0
                blk = part(K_.CB_ZPREV)  # zeta_{k-1}, from now on the kernel's
                blk[:] = self._zprev  # (a copy continues where the original was)
                self._zprev = blk
        flags = [
            n,
            -1 if self._ch is None else self._ch,  # e is x - y, or its entry of this channel
            code,
            nview is not None,
            lview is not None,
            n_in,
            M,
            0 if nview is None else nview.recurrence,
            0 if nview is None else nview.sort,
            composite and lview is not None,  # the composite law's step in controller_law
        ]
        ci = np.concatenate((flags, offsets, gather)).astype(np.intp)
        self._cf = cf
        self._e = part(K_.CB_E)  # the error, written by the kernel
        z_flat, started, theta_net = (
            (np.zeros(1), np.zeros(1), np.zeros(1))
            if nview is None
            else (nview.z_flat, nview.started, nview.theta)
        )
        return (
            (cf, ci, z_flat, started, theta),
            predict,
            (cf, ci, theta_net, tables, flat, theta, state),
            None if lview is None else law,
        )

    def __getstate__(self) -> dict[str, Any]:
        # The compiled sample's arrays are the parts' own: a copy takes them from its parts.
        return {k: v for k, v in self.__dict__.items() if k not in ("_fused", "_cf")}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._fused = self._compiled_sample()

    @property
    def timings(self) -> dict[str, float]:
        """Seconds spent since :meth:`reset` (``time.perf_counter``) per part of :meth:`step`.

        ``fhat_s`` (the network ``f_hat``), ``adaptive_law_s`` (eq. 40), ``nmpc_s`` (the whole
        predictive controller) and, with an NMPC, ``psi_rls_s``: the part of ``nmpc_s`` spent
        advancing ``psi`` along the data and in its RLS update. ``compiled_s``: the samples
        taken in one compiled call (all parts at once; the others then stay 0).
        """
        out = dict(self._timings)
        if isinstance(self.nmpc, PredictiveController):
            out["psi_rls_s"] = self.nmpc.timings["psi_rls_s"]
        return out

    @property
    def theta(self) -> Array | None:
        """The current parameters of ``f_hat`` (``None`` without an estimator)."""
        return None if self.f_network is None else self._theta.copy()

    def check_plant(self, plant: Any, *, master: Any = None) -> None:
        """Raise if this controller does not fit ``plant`` (and ``master``).

        :func:`fracsync.sim.simulate` calls it before the first sample, so a script meets the
        checks an experiment file meets: with a master, :func:`check_compatible` (dimensions,
        structures, ``len(K)``, ``channel``, ``state_dim``, orders); tracking a reference,
        those that concern the plant alone. A :class:`~fracsync.control.ConfigFieldError`
        names the controller's field (``feedback.order``, ``feedback.K``, ...); a plant whose
        own order is not in ``(0, 1]`` is a ``ValueError`` that names the plant.
        """
        for name, model in (("plant", plant), ("master", master)):
            order = getattr(model, "order", None)
            if order is None:
                continue
            q = np.atleast_1d(np.asarray(order, dtype=np.float64))
            if not np.all((q > 0.0) & (q <= 1.0)):
                raise ValueError(f"the {name}'s order must be in (0, 1], got {order!r}")
        if master is not None:
            check_compatible(master, plant, self.config)
            return
        cfg, dim = self.config, getattr(plant, "dim", None)
        if getattr(plant, "structure", None) == "chain" and cfg.channel is None:
            if dim is not None and cfg.n != dim:
                raise ConfigFieldError(
                    "feedback.K", f"has {cfg.n} gains but the plant has {dim} states"
                )
        if dim is not None and cfg.state_dim is not None and cfg.state_dim != dim:
            raise ConfigFieldError(
                "state_dim", f"({cfg.state_dim}) must equal the plant's dimension ({dim})"
            )
        order = getattr(plant, "order", None)
        if order is not None and np.ndim(order) == 0:
            if abs(float(order) - cfg.feedback.order) > 1e-12:
                raise ConfigFieldError(
                    "feedback.order",
                    f"({cfg.feedback.order}) must equal the plant's order ({order})",
                )

    def error(self, x: Any, y: Any) -> Array:
        """The error vector ``e = x - y`` (eq. 5) seen by this controller."""
        xa = np.asarray(x, dtype=np.float64).reshape(-1)
        ya = np.asarray(y, dtype=np.float64).reshape(-1)
        if xa.shape != (self._d,) or ya.shape != (self._d,):
            raise ValueError(f"x and y must have shape ({self._d},), got {xa.shape} and {ya.shape}")
        if self._ch is None:
            return xa - ya
        return np.array([xa[self._ch] - ya[self._ch]])

    def _dq(self, dqy: Any) -> float:
        d = np.asarray(dqy, dtype=np.float64).reshape(-1)
        if d.shape[0] == 1:
            return float(d[0])
        if d.shape[0] != self._d:
            raise ValueError(
                f"dqy must be D^q y_n (one number) or D^q y ({self._d} numbers), got {d.shape}"
            )
        return float(d[-1] if self._ch is None else d[self._ch])

    def step(self, t: float, x: Any, y: Any, dqy: Any, *, f_known: float = 0.0) -> ControlOutput:
        """The input ``u(t)`` of eq. (6) and its parts.

        Parameters
        ----------
        t
            Sample time (unused by the law; kept for the closed-loop interface).
        x, y
            Slave (measured) and master states, shape ``(state_dim,)``.
        dqy
            The master's ``D^q y_n`` (one number), or the whole ``D^q y`` of shape
            ``(state_dim,)`` from which the controlled entry is taken.
        f_known
            A known part of the slave's dynamics to cancel exactly (none in the paper).
        """
        xa = _vector(x)
        ya = _vector(y)
        if xa.shape != (self._d,) or ya.shape != (self._d,):
            raise ValueError(f"x and y must have shape ({self._d},), got {xa.shape} and {ya.shape}")
        if type(dqy) is np.ndarray and dqy.shape == (self._d,):  # the loop's row of D^q y
            dqy_n = float(dqy[-1] if self._ch is None else dqy[self._ch])
        else:
            dqy_n = float(dqy) if type(dqy) is float else self._dq(dqy)
        if self._fused is not None:  # the kernel forms e in self._e
            return self._step_compiled(xa, ya, dqy_n, float(f_known))
        e = self._e  # the error, in the controller's own array (read by the parts below)
        if self._ch is None:
            np.subtract(xa, ya, out=e)
        else:
            e[0] = xa[self._ch] - ya[self._ch]
        u_fb = -float(self._K.dot(e))
        c0 = time.perf_counter()
        f_hat = 0.0
        zeta = None
        tde = self._tde
        if tde is not None:
            f_hat = tde.update(xa[self._xc])  # kind "tde": f_hat is the estimate itself
        if self.f_network is not None:
            zeta = self.f_network.regressor(xa)
            f_hat = float(zeta.dot(self._theta))
        c1 = time.perf_counter()
        u_c = self._uc(e) if self._uc is not None else 0.0
        nmpc = self.nmpc
        if isinstance(nmpc, WorkingPredictiveController):
            u_rest = -f_hat + u_fb + dqy_n + u_c - float(f_known)  # eq. (6) without u_p
            u_p = nmpc.step(e, u_c, u_rest)
        elif nmpc is not None:
            u_p = nmpc.step(float(e[0]), u_c)
        else:
            u_p = 0.0
        c2 = time.perf_counter()
        if self._law_step is not None and zeta is not None:
            s = float(self._Pb.dot(e))
            # the law's own array (read here and copied into the network, never written)
            if tde is None:
                self._theta = self._law_step(s, zeta)
            else:
                self._theta = self._composite_step(s, zeta, tde)
            self.f_network.theta = self._theta
        c3 = time.perf_counter()
        tm = self._timings
        tm["fhat_s"] += c1 - c0
        tm["nmpc_s"] += c2 - c1
        tm["adaptive_law_s"] += c3 - c2
        u = -f_hat + u_fb + dqy_n + u_c + u_p - float(f_known)
        if tde is not None:
            u *= self._inv_b0  # time-delay control's 1 / b0 (exactly u for b0 = 1)
            tde.applied(u)  # what the plant gets, unless an actuator limit says otherwise
        return ControlOutput(u, -f_hat, u_fb, u_c, u_p, dqy_n)

    def _composite_step(self, s: float, zeta: Array, tde: TimeDelayEstimator) -> Array:
        r"""One step of the composite law: the held input ``gamma s zeta_k + g eps zeta_{k-1}``.

        ``eps = TDE_k - theta_k^T zeta_{k-1}`` is the prediction error of the newest data pair
        (the TDE at ``t_k`` belongs to the interval ``[t_{k-1}, t_k)``, so to ``zeta_{k-1}``);
        ``g`` is ``gamma_p``, normalised by ``1 + B_1 gamma_p |zeta_{k-1}|^2`` if asked
        (:class:`~fracsync.control.config.CompositeConfig`).
        """
        est = self.config.estimator
        u = self._u_law
        np.multiply(zeta, est.gamma * s, out=u)  # eq. (40)'s input, as the law forms it
        gp = est.composite.gamma_p
        zp = self._zprev
        if gp > 0.0 and self._zprev_ok and tde.ready:
            eps = tde.estimate - float(self._theta.dot(zp))
            if est.composite.normalized:
                gp = gp / (1.0 + self._b1 * gp * float(zp.dot(zp)))
            u += (gp * eps) * zp
        zp[:] = zeta
        self._zprev_ok = True
        return self._law.advance_input(u)

    def applied(self, u: Any) -> None:
        """The input the plant was given for the last sample (e.g. after an actuator limit).

        :class:`~fracsync.control.saturation.Saturated` calls it with the clipped input; the
        time-delay estimate (``estimator.kind = "composite"`` or ``"tde"``) subtracts it from
        the measured ``D^q x_c``. Without a call, the input is the one :meth:`step` returned.
        """
        if self._tde is not None:
            self._tde.applied(float(u))

    def _step_compiled(self, xa: Array, ya: Array, dqy_n: float, f_known: float) -> ControlOutput:
        """:meth:`step` in three compiled calls, the same operations in the same order: the
        terms before ``u_p`` (:func:`~fracsync.control._kernels.controller_terms`), the
        predictor (the working one's :func:`~fracsync.control._kernels.working_sample`, or the
        printed NMPC's step), the adaptive law and ``u``
        (:func:`~fracsync.control._kernels.controller_law`)."""
        c0 = time.perf_counter()
        args = self._fused
        assert args is not None
        terms, predict, law_args, law = args
        K_ = _kernels
        tde = self._tde
        if tde is not None:
            f_tde = tde.update(xa[self._xc])
            if self.f_network is None:  # kind "tde": f_hat is the estimate itself
                self._cf[K_.CS_FHAT0] = f_tde
        flag = K_.controller_terms(xa, ya, dqy_n, f_known, *terms)
        if flag:
            self._compiled_error(flag, xa)
        cf = self._cf
        # the predictor's own step (it raises as its step does)
        u_p = 0.0 if predict is None else predict(self._e, cf[K_.CO_UC], cf[K_.CO_UREST])
        slot = 0 if law is None else law.steps % self._ring  # the law's memory's ring slot
        if tde is not None and law is not None:  # the composite law's prediction error
            gp = self.config.estimator.composite.gamma_p
            cf[K_.CS_TDE] = tde.estimate
            cf[K_.CS_READY] = 1.0 if (gp > 0.0 and self._zprev_ok and tde.ready) else 0.0
        flag = K_.controller_law(u_p, dqy_n, f_known, slot, *law_args)
        if flag:
            self._compiled_error(flag, xa)
        if law is not None:
            self._theta = law.count_step()  # the count and the folds of the law's memory
            if tde is not None:
                self._zprev_ok = True  # the kernel kept zeta as zeta_{k-1}
        u, u_fhat, u_fb, u_c, u_p = cf[: K_.CO_UREST].tolist()
        if tde is not None:
            u *= self._inv_b0
            tde.applied(u)
        self._timings["compiled_s"] += time.perf_counter() - c0
        return ControlOutput(u, u_fhat, u_fb, u_c, u_p, dqy_n)

    def _compiled_error(self, flag: int, xa: Array) -> None:
        """Raise what the parts raise on the numpy path for a code of ``controller_terms`` or
        ``controller_law``."""
        if flag == 3:  # the estimator's regressor
            raise ValueError(f"x must be finite, got {xa!r}")
        if flag == 4:  # the adaptive law's surface
            raise ValueError(f"s must be finite, got {float(self._Pb.dot(self._e))!r}")
        raise ValueError("the held input must be finite (gamma s zeta)")  # the law's input

    def __call__(self, t: float, x: Any, y: Any, dqy: Any) -> tuple[float, dict[str, float]]:
        u, u_fhat, u_fb, u_c, u_p, _ = self.step(t, x, y, dqy)
        return u, {"u_fhat": u_fhat, "u_fb": u_fb, "u_c": u_c, "u_p": u_p}
