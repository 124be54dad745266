r"""The controller on its own, for a real loop: ``u = ctrl.step(t, x, y)`` from measurements only.

:class:`DeployedController` wraps a sampled controller of :func:`fracsync.sim.simulate`
(``u, parts = c(t, x, y, dqy)``: the law (6), a channel bank, a baseline, any of them behind an
actuator limit) so that the caller gives what a real loop measures: the slave's state ``x`` and
the master's state (or the reference) ``y``. The master's Caputo derivative ``D^q y``, which
:func:`~fracsync.sim.simulate` hands the controller from the master's own equations, is
estimated online from ``y``'s samples by :class:`OnlineDerivative`; a caller who knows it may
pass it (``dqy=``). The input is checked before anything changes (a wrong length or a
non-finite value is a ``ValueError`` naming the argument, the state untouched), the output is a
float64 array of the plant's inputs written in place, and :meth:`DeployedController.checkpoint`
/ :meth:`~DeployedController.restore` save and load the whole state without pickle (one
``.npz`` archive: the arrays, and a JSON member with the scalars, the configuration and the
versions), so that a restored controller gives the same ``u`` to the last bit.

``fracsync.load_controller`` (:mod:`fracsync.experiments.deploy`) builds one from an
experiment file; ``docs/deploy.md`` is the guide.
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import math
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._atomic import atomic_write
from .._jit import resolve_use_jit
from .._state import StateMismatch, decode_scalar, encode_scalar, read_state, write_state
from .._validation import check_positive_finite
from ..fde.integrator import HeldInputIntegrator

__all__ = ["CheckpointError", "DeployedController", "OnlineDerivative", "config_digest"]

Array = NDArray[np.float64]

#: The archive member holding the scalars and the metadata; the arrays are ``<path>.npy``.
META = "checkpoint.json"
FORMAT = "fracsync-controller-checkpoint"
FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be written or restored here (another configuration, version or
    kernel mode, or not a checkpoint); the message names the file and what differs."""


def config_digest(config: Mapping[str, Any] | None) -> str:
    """A SHA-256 of a configuration (its canonical JSON; non-finite floats by name)."""

    def canon(v: Any) -> Any:
        if isinstance(v, Mapping):
            return {str(k): canon(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [canon(x) for x in v]
        if isinstance(v, float) and not math.isfinite(v):
            return repr(v)
        if isinstance(v, np.generic):
            return canon(v.item())
        return v

    text = json.dumps(canon(config), sort_keys=True, default=repr, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _first_difference(a: Any, b: Any, path: str = "") -> str | None:
    """The dotted key of the first value that differs between two configurations."""
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        for k in sorted(set(a) | set(b), key=str):
            if k not in a or k not in b:
                return f"{path}{k}"
            sub = _first_difference(a[k], b[k], f"{path}{k}.")
            if sub is not None:
                return sub
        return None
    if config_digest({"v": a}) != config_digest({"v": b}):
        return path.rstrip(".") or "(the whole configuration)"
    return None


class OnlineDerivative:
    r"""``D^q y`` at each sample from ``y``'s own samples: O(1) per sample, one interval late.

    :meth:`update` with ``y_n`` returns the estimate of ``D^q y(t_n)``: the held input ``v_{n-1}``
    that takes a fractional integrator of order ``q`` from ``y_{n-1}`` to ``y_n``
    (:meth:`fracsync.fde.HeldInputIntegrator.step_to`, fast memory), the held-equivalent
    Caputo derivative over the last interval. It is exact for a signal whose ``D^q`` is held
    over every sample and lags a smooth one by about half a sample. The derivative is taken
    from the first sample seen (the Caputo lower terminal); at that first sample nothing is
    known of it and the estimate is 0.

    With ``structure = "chain"`` (the paper's eqs. 3-4, and every tabulated reference) the
    first ``d - 1`` entries are known exactly, ``D^q y_i = y_{i+1}``: only the last one is
    estimated. Otherwise every entry is.

    Parameters
    ----------
    order
        ``q`` of ``y``: one number or one per entry, in (0, 1].
    dim
        The number of entries ``d``.
    dt
        The sample time.
    structure
        ``"chain"`` or anything else (every entry estimated).
    """

    def __init__(self, order: Any, dim: int, dt: float, structure: str | None) -> None:
        self.dim = int(dim)
        self.dt = check_positive_finite("dt", dt)
        q = np.broadcast_to(np.asarray(order, dtype=np.float64), (self.dim,))
        self.chain = structure == "chain" and self.dim > 1
        self._lo = self.dim - 1 if self.chain else 0  # the first estimated entry
        k = self.dim - self._lo
        self.integrator = HeldInputIntegrator(q[self._lo :], np.zeros(k), dt=self.dt, memory="fast")
        self._scalar = k == 1
        self.first = np.zeros(k)  # y's first sample (the estimated entries)
        self.dev = np.zeros(k)  # y - first, what the integrator follows
        self.y = np.zeros(self.dim)  # the sample, written by the caller (see update)
        self.value = np.zeros(self.dim)  # the estimate, rewritten by update
        self.samples = 0
        self._bind()

    def _bind(self) -> None:
        # views, made once (a slice per sample costs as much as the arithmetic)
        lo = self._lo
        if getattr(self, "y", None) is None:
            self.y = np.zeros(self.dim)
        self._y_est, self._v_est = self.y[lo:], self.value[lo:]
        self._y_next, self._v_known = self.y[1:], self.value[:lo]

    def __getstate__(self) -> dict[str, Any]:
        # views of y and value: a copy (or a checkpoint) keeps the arrays and binds them again;
        # y is the input buffer, rewritten before every read: not state
        views = ("y", "_y_est", "_v_est", "_y_next", "_v_known")
        return {k: v for k, v in self.__dict__.items() if k not in views}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind()

    def update(self, y: Any = None) -> Array:
        """The estimate of ``D^q y`` at the sample ``y`` (``dim`` finite numbers; default: what
        the caller wrote into :attr:`y`), in an internal buffer (overwritten by the next call)."""
        if y is not None:
            self.y[...] = y
        if self.samples == 0:
            self.first[...] = self._y_est
            self._v_est[...] = 0.0
        elif self._scalar:  # one estimated entry: float arithmetic (a ufunc call costs more)
            self.dev[0] = self.y.item(self._lo) - self.first.item(0)
            self.value[self._lo] = self.integrator.step_to(self.dev).item(0)
        else:
            np.subtract(self._y_est, self.first, out=self.dev)
            self._v_est[...] = self.integrator.step_to(self.dev)
        if self.chain:
            self._v_known[...] = self._y_next
        self.samples += 1
        return self.value


class _State:
    """Everything a :class:`DeployedController` carries from one sample to the next (what a
    checkpoint saves): the controller, the estimator of ``D^q y``, the last input, the count."""

    def __init__(self, controller: Any, derivative: OnlineDerivative, n_inputs: int) -> None:
        self.controller = controller
        self.derivative = derivative
        self.u = np.zeros(n_inputs)
        self.samples = 0


def _kind(controller: Any) -> int:
    """How :meth:`DeployedController.step` calls the controller: 1 the law (6) (``step(...).u``),
    2 a bank of them (one ``step`` per channel), 0 anything else (``__call__``)."""
    from ..control.channels import ChannelBank
    from ..control.synchronizing import SynchronizingController

    if type(controller) is SynchronizingController:
        return 1
    if type(controller) is ChannelBank:
        return 2
    return 0


class DeployedController:
    r"""A sampled controller that sees only measurements: ``u = ctrl.step(t, x, y)``.

    Parameters
    ----------
    controller
        A controller of :func:`fracsync.sim.simulate` (``u, parts = c(t, x, y, dqy)``,
        ``reset()``), possibly a :class:`~fracsync.control.saturation.Saturated` one (its limit
        is then applied here, the same clip).
    dim
        The number of states of ``x`` and ``y``.
    n_inputs
        The number of the plant's inputs (the length of ``u``).
    dt
        The sample time the controller was designed for (the samples are taken as ``dt`` apart,
        whatever ``t`` says).
    order
        The Caputo order of ``y`` (the master's, or the plant's for a reference).
    structure
        ``"chain"`` when ``D^q y_i = y_{i+1}`` for ``i < d`` (see :class:`OnlineDerivative`).
    config
        The configuration the controller was built from (a checkpoint records it).
    identity
        The part of it that makes the controller what it is (default: all of it): a checkpoint
        records its digest and refuses to load into a controller of another.
    warm
        Run the controller on a copy first (``warm`` samples, 0 for none), so that every
        compiled kernel is loaded and the first :meth:`step` costs what the others do.
    x0, y0
        The states the warm-up runs on (default zeros).

    Notes
    -----
    ``step`` returns a read-only view of an internal float64 buffer, overwritten by the next
    call: copy it (``u.copy()``) to keep it. Per sample the wrapper allocates no array buffer:
    it copies the measurements into buffers of its own (views of them made once), checks them
    and calls the controller's own step (the law (6) and its channel bank allocate none either,
    only short-lived Python objects; a baseline allocates what its call does).
    """

    def __init__(
        self,
        controller: Any,
        *,
        dim: int,
        n_inputs: int,
        dt: float,
        order: Any,
        structure: str | None = None,
        config: Mapping[str, Any] | None = None,
        identity: Mapping[str, Any] | None = None,
        warm: int = 64,
        x0: Any = None,
        y0: Any = None,
    ) -> None:
        from ..control.saturation import Saturated

        bound: Any = None
        if isinstance(controller, Saturated):
            bound = np.broadcast_to(
                np.asarray(controller.u_max, dtype=np.float64), (n_inputs,)
            ).copy()
            controller = controller.controller
        if not callable(controller):
            raise ValueError(f"controller must be callable (t, x, y, dqy), got {controller!r}")
        self.dim, self.n_inputs = int(dim), int(n_inputs)
        self.dt = check_positive_finite("dt", dt)
        self.config = copy.deepcopy(dict(config)) if config is not None else None
        self.identity = self.config if identity is None else copy.deepcopy(dict(identity))
        self.digest = config_digest(self.identity)
        self._jit = bool(resolve_use_jit(None))
        self._bound, self._lo = bound, None if bound is None else -bound
        self._scalar_bound = None if bound is None or n_inputs != 1 else float(bound[0])
        self._kind = _kind(controller)
        # a law that estimates from the applied input (estimator.kind "composite", "tde") is told
        # the clipped one, as Saturated tells it in a simulation
        self._tell = bound is not None and callable(getattr(controller, "applied", None))
        self._state = _State(controller, OnlineDerivative(order, dim, dt, structure), n_inputs)
        self._fresh = copy.deepcopy(self._state)  # what reset() returns to
        self._bind()
        self.reset()
        self._check_output()
        if warm:
            self.warm_up(warm, x0, y0)

    def _bind(self) -> None:
        """The scratch buffers (not state: rewritten before every read) and the output view."""
        d = self.dim
        self._xb, self._db = np.zeros(d), np.zeros(d)
        self._out = self._state.u.view()
        self._out.flags.writeable = False

    def __getstate__(self) -> dict[str, Any]:
        # the output is a view of the state's u and the buffers are scratch: bound again
        return {k: v for k, v in self.__dict__.items() if k not in ("_xb", "_db", "_out")}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind()

    # -- the contract ------------------------------------------------------------------------
    @property
    def controller(self) -> Any:
        """The wrapped controller (without its actuator limit)."""
        return self._state.controller

    @property
    def samples(self) -> int:
        """The number of samples taken since :meth:`reset`."""
        return self._state.samples

    @property
    def u_max(self) -> Array | None:
        """The actuator limit per input (``None``: none)."""
        return None if self._bound is None else self._bound.copy()

    @property
    def dqy(self) -> Array:
        """The last estimate of ``D^q y`` (a copy)."""
        return self._state.derivative.value.copy()

    def _take(self, name: str, value: Any, buf: Array) -> Array:
        """``value`` copied into ``buf`` after checking its length; its finiteness checked."""
        if type(value) is np.ndarray and value.shape == buf.shape and value.dtype.kind in "fiu":
            buf[...] = value
        else:
            try:
                arr = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be {buf.shape[0]} numbers, got {value!r}") from None
            if arr.shape != buf.shape:
                raise ValueError(
                    f"{name} must have {buf.shape[0]} entries (shape ({buf.shape[0]},)), "
                    f"got shape {arr.shape}"
                )
            np.copyto(buf, arr)
        # one Python sum of the few entries (a numpy reduction costs more); an overflow of the
        # sum alone is told apart by the full check
        if not math.isfinite(sum(buf.tolist())) and not bool(np.isfinite(buf).all()):
            raise ValueError(f"{name} must be finite, got {value!r}")
        return buf

    def step(self, t: float, x: Any, y: Any, *, dqy: Any = None) -> Array:
        """The input to hold over ``[t, t + dt)``.

        Parameters
        ----------
        t
            The sample time (finite; the law itself does not read it).
        x
            The measured slave state, ``dim`` numbers.
        y
            The measured master state (or the reference vector), ``dim`` numbers.
        dqy
            ``D^q y`` if the caller knows it (``dim`` numbers); by default the online estimate
            (:class:`OnlineDerivative`), which is updated from ``y`` either way.

        Returns
        -------
        numpy.ndarray
            ``u``, float64 of shape ``(n_inputs,)``: a read-only view of an internal buffer,
            overwritten by the next step.

        Raises
        ------
        ValueError
            For ``t``, ``x``, ``y`` or ``dqy`` of the wrong length or not finite, naming it;
            nothing has changed then.
        FloatingPointError
            If the controller computes a non-finite input (its state has then advanced:
            :meth:`reset`, or :meth:`restore` a checkpoint).
        """
        if not (type(t) is float and math.isfinite(t)):
            try:
                tf = float(t)
            except (TypeError, ValueError):
                raise ValueError(f"t must be a finite number, got {t!r}") from None
            if not math.isfinite(tf):
                raise ValueError(f"t must be a finite number, got {t!r}")
            t = tf
        st = self._state
        der = st.derivative
        xb = self._take("x", x, self._xb)
        yb = self._take("y", y, der.y)  # the estimator's own input buffer
        given = None if dqy is None else self._take("dqy", dqy, self._db)
        dq = der.update()  # nothing has changed before this line
        if given is not None:
            dq = given
        u, kind, ctrl = st.u, self._kind, st.controller
        if kind == 1:
            raw = ctrl.step(t, xb, yb, dq)[0]
            b = self._scalar_bound
            u[0] = raw if b is None else min(max(raw, -b), b)
            if self._tell:
                ctrl.applied(u[0])
        else:
            if kind == 2:
                for i, c in enumerate(ctrl.controllers):
                    u[i] = c.step(t, xb, yb, dq)[0]
            else:
                u[...] = ctrl(t, xb, yb, dq)[0]
            if self._bound is not None:
                np.clip(u, self._lo, self._bound, out=u)
                if self._tell:
                    ctrl.applied(u if kind == 2 else u.copy())
        st.samples += 1
        if not math.isfinite(sum(u.tolist())) and not bool(np.isfinite(u).all()):
            raise FloatingPointError(
                f"the controller computed a non-finite input {u!r} at sample {st.samples - 1} "
                "(its state has advanced: reset() it or restore() a checkpoint)"
            )
        return self._out

    def reset(self) -> None:
        """Back to the state right after construction (the controller's and the estimator's)."""
        self._state = copy.deepcopy(self._fresh)
        self._bind()

    def warm_up(self, samples: int = 64, x0: Any = None, y0: Any = None) -> None:
        """Run ``samples`` steps on a copy (the state is unchanged), so that every compiled
        kernel the step calls is loaded (numba compiles or loads a kernel on its first call)."""
        probe = copy.copy(self)
        probe._state = copy.deepcopy(self._state)
        probe._bind()
        x = np.zeros(self.dim) if x0 is None else np.asarray(x0, dtype=np.float64)
        y = np.zeros(self.dim) if y0 is None else np.asarray(y0, dtype=np.float64)
        for n in range(int(samples)):
            probe.step(n * self.dt, x, y)

    def _check_output(self) -> None:
        """The controller's input has ``n_inputs`` entries (asked once, on a copy)."""
        probe = copy.deepcopy(self._state.controller)
        z = np.zeros(self.dim)
        raw = probe(0.0, z, z, z)[0]
        size = int(np.size(raw))
        if size != self.n_inputs:
            raise ValueError(
                f"the controller returns {size} input(s) but the plant takes {self.n_inputs}"
            )

    # -- checkpoints ---------------------------------------------------------------------------
    def checkpoint(self, path: str | Path) -> Path:
        """Save the whole state to ``path`` (an ``.npz`` archive, no pickle); return the path.

        The archive holds every array of the state as ``<path>.npy`` and a JSON member
        ``checkpoint.json`` with the scalars (exactly: floats by ``repr``), the number of
        samples, the fracsync version, whether the compiled kernels ran, and the configuration
        with the digest of its :attr:`identity`. An existing file is replaced only if it is a
        checkpoint itself.
        """
        from .._version import __version__

        target = Path(path)
        if target.exists() and not _is_checkpoint(target):
            raise CheckpointError(
                f"{target}: exists and is not a fracsync checkpoint (not replaced)"
            )
        arrays, scalars, containers = read_state(self._state)
        meta = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "fracsync": __version__,
            "jit": self._jit,
            "samples": self._state.samples,
            "config_sha256": self.digest,
            "identity": _plain(self.identity),
            "config": _plain(self.config),
            "arrays": sorted(arrays),
            "scalars": {k: encode_scalar(v) for k, v in scalars.items()},
            "containers": containers,
        }

        def write(fh: Any) -> None:
            with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_STORED) as zf:
                zf.writestr(META, json.dumps(meta, indent=1, allow_nan=False))
                for name, arr in arrays.items():
                    buf = io.BytesIO()
                    np.lib.format.write_array(buf, np.ascontiguousarray(arr), allow_pickle=False)
                    zf.writestr(f"{name}.npy", buf.getvalue())

        return atomic_write(target, write)

    def restore(self, path: str | Path) -> None:
        """Load a :meth:`checkpoint` into this controller (built from the same configuration);
        the same inputs then give the same ``u``, bit for bit.

        Raises
        ------
        CheckpointError
            For a file that is not a checkpoint, or one of another configuration (naming the
            first key that differs), fracsync version or kernel mode (``FRACSYNC_JIT``); the
            controller is unchanged then.
        """
        from .._version import __version__

        src = Path(path)
        meta, arrays = _read_checkpoint(src)
        if meta.get("config_sha256") != self.digest:
            key = _first_difference(meta.get("identity"), _plain(self.identity))
            raise CheckpointError(
                f"{src}: saved from another configuration (first difference: {key}); load it "
                "into a controller built from the configuration it was saved from"
            )
        if meta.get("fracsync") != __version__:
            raise CheckpointError(
                f"{src}: saved by fracsync {meta.get('fracsync')}, this is {__version__}: "
                "a controller's state is not carried across versions"
            )
        if bool(meta.get("jit")) != self._jit:
            mode = {True: "the compiled kernels", False: "the numpy path (FRACSYNC_JIT=0)"}
            raise CheckpointError(
                f"{src}: saved with {mode[bool(meta.get('jit'))]}, this process runs "
                f"{mode[self._jit]}: restore it in the mode it was saved in"
            )
        scalars = {k: decode_scalar(v) for k, v in meta["scalars"].items()}
        state = copy.deepcopy(self._fresh)
        try:
            write_state(state, arrays, scalars, meta["containers"])
        except StateMismatch as exc:
            raise CheckpointError(f"{src}: does not fit this controller: {exc}") from None
        self._state = state
        self._bind()

    # -- in a simulation ----------------------------------------------------------------------
    def loop_controller(self, *, exact_dqy: bool = False) -> LoopController:
        """This controller as :func:`fracsync.sim.simulate` calls one, seeing only ``(t, x, y)``
        (``exact_dqy=True``: given the simulation's exact ``D^q y`` instead of its estimate).
        It logs ``dqy_online`` (the estimate) and ``dqy_exact`` (the simulation's)."""
        return LoopController(self, exact_dqy)


class LoopController:
    """A :class:`DeployedController` as :func:`fracsync.sim.simulate`'s controller."""

    def __init__(self, deployed: DeployedController, exact_dqy: bool) -> None:
        self.deployed = deployed
        self.exact_dqy = bool(exact_dqy)

    def reset(self) -> None:
        self.deployed.reset()

    def __call__(self, t: float, x: Any, y: Any, dqy: Any) -> tuple[Any, dict[str, Array]]:
        d = self.deployed
        u = d.step(t, x, y, dqy=dqy if self.exact_dqy else None)
        # one input as a number, as the law (6) gives it (a sampled plant's step takes one)
        out = u.item(0) if u.shape[0] == 1 else u
        return out, {"dqy_online": d._state.derivative.value, "dqy_exact": dqy}


def _plain(config: Any) -> Any:
    """A configuration as JSON values (non-finite floats by name, as the digest has them)."""
    if isinstance(config, Mapping):
        return {str(k): _plain(v) for k, v in config.items()}
    if isinstance(config, (list, tuple)):
        return [_plain(v) for v in config]
    if isinstance(config, float) and not math.isfinite(config):
        return repr(config)
    if isinstance(config, np.generic):
        return _plain(config.item())
    if config is None or isinstance(config, (str, int, float, bool)):
        return config
    return repr(config)


def _is_checkpoint(path: Path) -> bool:
    try:
        with zipfile.ZipFile(path) as zf:
            return json.loads(zf.read(META)).get("format") == FORMAT
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return False


def _read_checkpoint(path: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The metadata and the arrays of a checkpoint file (no pickle: object arrays refused)."""
    try:
        with zipfile.ZipFile(path) as zf:
            meta = json.loads(zf.read(META))
            if not isinstance(meta, dict) or meta.get("format") != FORMAT:
                raise CheckpointError(f"{path}: not a fracsync controller checkpoint")
            if meta.get("format_version") != FORMAT_VERSION:
                raise CheckpointError(
                    f"{path}: checkpoint format {meta.get('format_version')!r}, this fracsync "
                    f"reads {FORMAT_VERSION}"
                )
            arrays = {}
            for name in meta["arrays"]:
                with zf.open(f"{name}.npy") as fh:
                    arrays[name] = np.lib.format.read_array(fh, allow_pickle=False)
    except FileNotFoundError:
        raise CheckpointError(f"{path}: file not found") from None
    except (KeyError, ValueError, zipfile.BadZipFile, OSError) as exc:
        if isinstance(exc, CheckpointError):
            raise
        raise CheckpointError(f"{path}: not a readable fracsync checkpoint ({exc})") from None
    return meta, arrays
