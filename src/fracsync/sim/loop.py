"""The closed loop: a fractional plant, a master or reference, and a sampled controller.

The loop itself is lean: everything it logs goes into arrays allocated once, the state is
read from the stepper without copies (:meth:`~fracsync.fde.FractionalStepper.current`), a
scalar input is checked with :func:`math.isfinite`, and plant and master advance in one
stepper. When both have a compiled right-hand side (``compiled_rhs()``, as the shipped
systems do) that stepper runs each step as one compiled call
(:mod:`fracsync.fde.compiled`); otherwise their Python ``rhs`` are called as written.

(A little over 500 lines: ``simulate`` and the checks it makes before it allocates.)
"""

from __future__ import annotations

import math
import os
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, cast

import numpy as np
from numpy.typing import NDArray

from .._errors import SimulationDiverged, SimulationError
from .._validation import check_allocation, check_positive_finite, format_bytes
from ..fde import FractionalStepper
from ..fde.compiled import CompiledRhs, stack_rhs
from .references import Reference
from .result import Result, plant_labels

__all__ = ["Controller", "Plant", "SampledPlant", "simulate"]

Array = NDArray[np.float64]


class Plant(Protocol):
    """What the loop needs of a fractional plant or master model (see :mod:`fracsync.systems`).

    Optional: ``state_names`` and ``input_names`` (labels of the result's columns and axes),
    ``history`` (the state before ``t = 0``) and ``compiled_rhs()``.
    """

    @property
    def order(self) -> Any: ...

    @property
    def x0(self) -> Any: ...

    @property
    def delays(self) -> Sequence[Any]: ...

    def rhs(self, t: float, x: Array, x_delayed: Array, u: Any) -> Array: ...


class SampledPlant(Protocol):
    """A plant that advances one control sample itself (:class:`~fracsync.systems.eha.EHAPlant`).

    :func:`simulate` takes one in place of a :class:`Plant`: ``reset()`` returns the first
    measurement, ``step(u)`` holds ``u`` over one sample ``dt_control`` and returns the next.
    Optional: ``output_names`` and ``input_names`` (labels of the measurement and the input).
    """

    @property
    def dt_control(self) -> float: ...

    def reset(self) -> Any: ...

    def step(self, u: Any) -> Any: ...


class Controller(Protocol):
    """A sampled controller.

    ``controller(t, x, y, dqy)`` gets the measured plant state ``x``, the master state (or
    tabulated reference) ``y`` and its Caputo derivative ``dqy = D^q y`` at sample time ``t``,
    and returns ``(u, parts)``: the input to hold over the next sample and a mapping of named
    parts to log. ``reset()`` puts it back to its initial state.
    """

    def reset(self) -> None: ...

    def __call__(
        self, t: float, x: Array, y: Array, dqy: Array
    ) -> tuple[Any, Mapping[str, Any]]: ...


def _history(system: Any) -> Any:
    return getattr(system, "history", None)


def _couple(
    plant_rhs: Callable[[float, Array, Array, Any], Any], plant: Any, master: Any, d: int
) -> tuple[Callable[[float, Array, Array, Any], Array], Array, tuple[Any, ...], Any]:
    """One right-hand side, order vector, delay list and history for ``z = [x; y]``."""
    pd, md = tuple(plant.delays), tuple(master.delays)
    delays = pd + md
    ip = slice(0, len(pd))
    im = slice(len(pd), len(delays))
    mrhs = master.rhs
    out = np.empty(2 * d)

    def rhs(t: float, z: Array, zd: Array, u: Any) -> Array:
        out[:d] = plant_rhs(t, z[:d], zd[ip, :d], u)
        out[d:] = mrhs(t, z[d:], zd[im, d:], None)
        return out

    orders = np.concatenate(
        [
            np.broadcast_to(np.asarray(plant.order, dtype=np.float64), (d,)),
            np.broadcast_to(np.asarray(master.order, dtype=np.float64), (d,)),
        ]
    )
    hp, hm = _history(plant), _history(master)
    history: Any = None
    if hp is not None or hm is not None:
        x0 = np.asarray(plant.x0, dtype=np.float64)
        y0 = np.asarray(master.x0, dtype=np.float64)

        def part(h: Any, default: Array, s: float) -> Array:
            if h is None:
                return default
            return np.asarray(h(s) if callable(h) else h, dtype=np.float64)

        def history(s: float) -> Array:
            return np.concatenate([part(hp, x0, s), part(hm, y0, s)])

    return rhs, orders, delays, history


def _compiled(system: Any, name: str, dim: int) -> CompiledRhs | None:
    """``system.compiled_rhs()`` if it has one (checked against its sizes), else ``None``.

    Only a system whose own class defines ``compiled_rhs`` uses it: a subclass (which may
    override ``rhs`` or the methods it calls, as a user's faulty or modified plant does) runs
    its Python ``rhs``, as written.
    """
    make = getattr(system, "compiled_rhs", None)
    if not callable(make) or "compiled_rhs" not in type(system).__dict__:
        return None
    if "rhs" in getattr(system, "__dict__", {}):  # an instance whose rhs was replaced
        return None
    c = make()
    if c is None:
        return None
    if not isinstance(c, CompiledRhs):
        raise ValueError(f"{name}.compiled_rhs() must return a CompiledRhs or None, got {c!r}")
    n_delays = len(tuple(system.delays))
    if c.dim != dim or c.n_delays != n_delays:
        raise ValueError(
            f"{name}.compiled_rhs() is for {c.dim} states and {c.n_delays} delays, but "
            f"{name} has {dim} states and {n_delays} delays"
        )
    return c


class _Sampled:
    """A sampled plant seen through the stepper's interface (``current``, ``advance``)."""

    def __init__(self, plant: Any, y0: Array, dt: float) -> None:
        self._plant = plant
        self._y = y0
        self._shape = y0.shape
        self._dt = dt
        self._n = 0

    def current(self) -> tuple[Array, None]:
        return self._y, None

    def advance(self, u: Any) -> None:
        y = np.asarray(self._plant.step(u), dtype=np.float64).reshape(-1)
        if y.shape != self._shape:
            raise ValueError(f"plant.step must return shape {self._shape}, got {y.shape}")
        # One reduction; the exact test only if the sum is not finite (it may overflow).
        if not math.isfinite(y.sum()) and not np.isfinite(y).all():
            raise SimulationDiverged(
                "the sampled plant returned a non-finite output", step=-1, time=float("nan")
            )
        self._y = y


#: How a message names each part of the loop.
_PART = {"plant": "plant's rhs", "master": "master's rhs", "controller": "controller"}

_PACKAGE_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def outside_frame(exc: BaseException) -> str:
    """``file:line in function`` of the innermost frame of ``exc``'s traceback outside
    fracsync (and outside numpy and scipy, which only report the bug): where to look."""
    frames = traceback.extract_tb(exc.__traceback__)
    outside = [f for f in frames if not f.filename.startswith(_PACKAGE_DIR)]
    libs = ("numpy", "scipy")
    own = [f for f in outside if not any(f"{os.sep}{lib}{os.sep}" in f.filename for lib in libs)]
    pick = (own or outside or frames)[-1:] if frames else []
    return f"{pick[0].filename}:{pick[0].lineno} in {pick[0].name}" if pick else ""


def plant_dimension(plant: Any) -> int:
    """The number of plant states, without building anything (1 if it cannot be told)."""
    for name in ("dim", "x0"):
        value = getattr(plant, name, None)
        if value is not None:
            return int(value) if name == "dim" else int(np.size(value))
    return 1


def check_simulation_size(d: int, n_steps: int, *, master: bool, memory: str) -> None:
    """Refuse, before allocating, a closed loop whose logs and solver would not fit in memory.

    Per sample the loop logs the time, the plant state, the master state and its derivative
    (or the tabulated reference), the input, the noise and the controller's parts (about
    ``10 d + 9`` floats; ``d`` the plant's states); the solver keeps the whole history with
    ``memory="exact"`` (about ``2 (2 D + 3)`` floats per step, ``D`` the states it integrates).
    """
    per_sample = 10 * d + 9
    states = 2 * d if master else d
    per_step = 2 * (2 * states + 3) if memory == "exact" else 0
    logs, solver = 8.0 * (n_steps + 1) * per_sample, 8.0 * n_steps * per_step
    hints = ['memory="fast" (the solver then keeps O(1) per step)'] if solver > logs / 4 else []
    hints.append("a shorter t_final or a longer dt (the logs grow with the number of samples)")
    check_allocation(
        logs + solver,
        f"{n_steps:,} samples of {d} state(s): logs {format_bytes(logs)}, solver "
        f"{format_bytes(solver)}",
        hints,
    )


def simulate(
    plant: Plant,
    controller: Controller | Callable[..., tuple[Any, Mapping[str, Any]]],
    *,
    t_final: float,
    dt: float,
    master: Plant | None = None,
    reference: Reference | None = None,
    noise: float | Sequence[float] = 0.0,
    seed: int | np.random.SeedSequence | None = None,
    disturbance: Callable[[float], Any] | None = None,
    memory: str = "exact",
    tol: float | None = None,
    reference_order: float | None = None,
    info: Mapping[str, Any] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Result:
    """Run the closed loop with zero-order-hold control and return a :class:`Result`.

    At every sample ``t_n`` the controller sees the measured plant state ``x_n + noise``, the
    master state ``y_n`` and ``D^q y_n`` (or the tabulated reference); its output is held over
    ``[t_n, t_{n+1})`` while the plant (and master) advance by one step of the ABM solver.

    Parameters
    ----------
    plant
        The controlled (slave) system: a fractional model with ``plant.rhs(t, x, x_delayed,
        u)``, or a *sampled* plant with ``reset() -> y0`` and ``step(u) -> y`` that advances
        one sample ``dt`` itself (e.g. :class:`fracsync.systems.eha.EHAPlant`, an
        integer-order model integrated finer than the control sample).
    controller
        See :class:`Controller`; ``reset()`` is called first if it exists.
    t_final, dt
        Horizon and sample time (the solver steps at ``dt`` too).
    master
        A master system driven by no input (synchronization); exclusive with ``reference``.
    reference
        A reference with :meth:`~fracsync.sim.references.Reference.tabulate` (tracking).
    noise
        Standard deviation of white Gaussian measurement noise on each plant state (scalar or
        one per state) seen by the controller; the plant itself is not perturbed.
    seed
        Seed of the noise stream (an int or a :class:`numpy.random.SeedSequence`).
    disturbance
        Optional ``d(t) -> array (dim,)`` added to the plant's right-hand side (on top of any
        disturbance the plant model has itself).
    memory, tol
        Memory backend of the steppers (``"exact"`` or ``"fast"``) and its tolerance.
    reference_order
        Order ``q`` of the Caputo derivatives tabulated from ``reference`` (default: the
        plant's order; required for a sampled plant without one).
    info
        Metadata stored in ``Result.info``.
    progress
        ``progress(done, total)``, called with the number of samples computed out of
        ``total = N + 1`` about every 1 % of the run and at its end (a progress bar's hook;
        ``None``: none).

    Raises
    ------
    ValueError
        Before the first sample, if the controller has a ``check_plant(plant, master=...)``
        method (the law (6) and its channel bank, also under ``run.u_max``) and it finds that
        the controller does not fit the plant: another order, another number of gains than
        states, ... (a :class:`~fracsync.control.ConfigFieldError` naming the field).
    SimulationDiverged
        If the plant or master state becomes non-finite or overflows, or the controller
        returns a non-finite input or raises an ``ArithmeticError``; ``exc.partial`` is the
        :class:`Result` up to the last complete sample, ``exc.part`` what failed.
    SimulationError
        If the plant's or master's rhs or the controller raises anything else (a bug, often
        the user's); ``exc.where`` is the innermost frame outside fracsync, ``exc.partial``
        the result so far, ``__cause__`` the original exception.
    KeyboardInterrupt
        Re-raised on Ctrl-C (or SIGTERM through the command line) with ``exc.partial`` set.
    MemoryError
        Before anything is allocated, if the run would not fit in memory (see
        :func:`check_simulation_size`).
    """
    h = check_positive_finite("dt", dt)
    tf = check_positive_finite("t_final", t_final)
    if tf < h:
        raise ValueError(f"t_final must be >= dt = {h!r}, got {t_final!r}")
    if (master is None) == (reference is None):
        raise ValueError("give exactly one of master= (synchronization) or reference= (tracking)")
    n_steps = round(tf / h)
    sampled = not hasattr(plant, "rhs") and callable(getattr(plant, "step", None))
    check_simulation_size(
        plant_dimension(plant),
        n_steps,
        master=master is not None,
        memory="fast" if sampled else memory,
    )
    if sampled:
        if master is not None or disturbance is not None:
            raise ValueError(
                "a sampled plant (reset/step) tracks a reference; master= and disturbance= "
                "need a plant with rhs"
            )
        dtp = float(getattr(plant, "dt_control", getattr(plant, "dt", h)))
        if abs(dtp - h) > 1e-12 * h:
            raise ValueError(f"the sampled plant steps by {dtp!r} but dt = {h!r}")
        x0 = np.asarray(cast(Any, plant).reset(), dtype=np.float64).reshape(-1)
    else:
        x0 = np.asarray(plant.x0, dtype=np.float64)
    d = x0.shape[0]
    labels = plant_labels(plant, d)
    sigma = np.broadcast_to(np.asarray(noise, dtype=np.float64), (d,)).copy()
    if np.any(~np.isfinite(sigma)) or np.any(sigma < 0):
        raise ValueError(f"noise must be finite and >= 0, got {noise!r}")
    rng = np.random.default_rng(seed)

    plant_rhs: Callable[[float, Array, Array, Any], Any] = getattr(plant, "rhs", None)  # type: ignore[assignment]
    if disturbance is not None:
        dist = disturbance

        def disturbed(t: float, x: Array, xd: Array, u: Any) -> Array:
            return plant.rhs(t, x, xd, u) + np.asarray(dist(t), dtype=np.float64)

        plant_rhs = disturbed

    t: Array = np.arange(n_steps + 1, dtype=np.float64) * h
    y_tab = dy_tab = None
    if master is not None:
        y0 = np.asarray(master.x0, dtype=np.float64)
        if y0.shape != x0.shape:
            raise ValueError(f"master has dimension {y0.shape[0]} but the plant has {d}")
        # Plant and master advance in one stepper over z = [x; y]: one call per sample instead
        # of two (the scheme acts per state, so this is the same method on the same numbers).
        rhs, orders, delays, history = _couple(plant_rhs, plant, master, d)
        n_pd = len(tuple(plant.delays))
        z0 = np.concatenate([x0, y0])
        if disturbance is None:  # a disturbance= is Python: the Python rhs then
            cp, cm = _compiled(plant, "plant", d), _compiled(master, "master", d)
            if cp is not None and cm is not None:
                rhs = stack_rhs(rhs, [cp, cm])
    elif not sampled:
        rhs, orders, delays, history = plant_rhs, plant.order, tuple(plant.delays), _history(plant)
        z0 = x0
        if disturbance is None:
            rhs = _compiled(plant, "plant", d) or rhs
    stepper: Any
    if sampled:
        stepper = _Sampled(plant, x0, h)
    else:
        stepper = FractionalStepper(
            rhs,
            orders,
            z0,
            dt=h,
            delays=delays,
            history=history,
            memory=memory,
            tol=tol,
            keep_every=0,
            capacity=n_steps,
        )
    if master is None:
        assert reference is not None
        if reference_order is None and not hasattr(plant, "order"):
            raise ValueError("reference_order is needed for a plant without an order")
        q_ref = plant.order if reference_order is None else reference_order
        q = float(np.atleast_1d(np.asarray(q_ref, dtype=np.float64))[0])
        y_tab, dy_tab = reference.tabulate(t, q, d)
        if y_tab.shape != (n_steps + 1, d) or dy_tab.shape != (n_steps + 1, d):
            raise ValueError(
                f"reference.tabulate must return two arrays of shape {(n_steps + 1, d)}"
            )

    # the checks an experiment file meets (a controller that knows its plant's shape says so)
    check_plant = getattr(controller, "check_plant", None)
    if callable(check_plant):
        check_plant(plant, master=master)
    reset = getattr(controller, "reset", None)
    if callable(reset):
        reset()

    # Everything the loop logs, allocated once: no array is made per sample. With a master,
    # the stepper's state z = [x; y] and its last derivative are logged whole (one copy each
    # per sample) and x, y, D^q y are views of those logs.
    Y: Array | None
    DQ: Array | None
    if master is not None:
        Z = np.empty((n_steps + 1, 2 * d))
        FZ = np.empty((n_steps + 1, 2 * d))
        X, Y, DQ = Z[:, :d], Z[:, d:], FZ[:, d:]
    else:
        X, Y, DQ = np.empty((n_steps + 1, d)), y_tab, dy_tab
    assert Y is not None and DQ is not None
    U: Array | None = None
    parts: dict[str, Array] = {}
    noisy = bool(np.any(sigma > 0))
    if noisy:
        # The stream of per-sample draws of d values, drawn at once (the same numbers).
        M = sigma * rng.standard_normal((n_steps + 1, d))
    scalar_u = False
    t_plant = t_ctrl = 0.0
    n = done = 0  # the sample being computed; samples 0 .. done - 1 are complete
    part = "plant"  # what runs now: the part named if it raises
    perf = time.perf_counter

    def partial(upto: int) -> Result:
        return Result(
            t=t[:upto].copy(),
            x=X[:upto].copy(),
            y=Y[:upto].copy(),
            u=(U[:upto].copy() if U is not None else np.zeros((upto, 0))),
            parts={k: v[:upto].copy() for k, v in parts.items()},
            info={**(info or {}), "diverged": True},
            **labels,
        )

    # A diverging loop overflows on its way to being reported as SimulationDiverged (with the
    # step and the partial result); numpy's overflow warnings would only repeat that, noisily.
    errstate = np.errstate(over="ignore", invalid="ignore")
    every = max(1, (n_steps + 1) // 100)
    tick = -1 if progress is None else min(every - 1, n_steps)
    errstate.__enter__()
    try:
        for n in range(n_steps + 1):
            tn = n * h
            z, f_last = stepper.current()
            if master is not None:
                Z[n] = z
                # The master's part of the last right-end value is its D^q y(t_n): the
                # master's equations take no input, so no evaluation is needed after step 0.
                if f_last is None:
                    part = "master"
                    DQ[n] = master.rhs(tn, Y[n], stepper.y_delayed[n_pd:, d:], None)
                else:
                    FZ[n] = f_last
            else:
                X[n] = z
            x, y, dqy = X[n], Y[n], DQ[n]
            if noisy:
                meas = x + M[n]
            else:
                meas = x
            part = "controller"
            c0 = perf()
            u, logged = controller(tn, meas, y, dqy)
            t_ctrl += perf() - c0
            if U is None:
                ua = np.atleast_1d(np.asarray(u, dtype=np.float64))
                n_in = getattr(plant, "n_inputs", None)
                if isinstance(n_in, int) and ua.ndim == 1 and ua.shape[0] != n_in:
                    # (caught at sample 0: the run would end in a Result with other columns)
                    raise ValueError(
                        f"it returned {ua.shape[0]} input(s) but the plant takes {n_in} "
                        "(plant.n_inputs), e.g. a single-input controller on a per-channel plant"
                    )
                U = np.zeros((n_steps + 1, ua.shape[0]))
                U0 = U[:, 0]  # a scalar input's column (one index per sample, not two)
                scalar_u = ua.shape[0] == 1
                for k, v in logged.items():
                    parts[k] = np.zeros((n_steps + 1, *np.shape(v)))
            if scalar_u and isinstance(u, (float, int)):
                U0[n] = u
                finite = math.isfinite(u)
            else:
                row = U[n]
                row[...] = np.asarray(u, dtype=np.float64)
                finite = math.isfinite(row.sum()) or bool(np.isfinite(row).all())
            for k, v in logged.items():
                parts[k][n] = v
            if not finite:
                done = n + 1  # the partial result shows the input that was refused
                ua = np.atleast_1d(np.asarray(u, dtype=np.float64))
                raise SimulationDiverged(
                    f"the controller returned a non-finite input {ua!r}", step=n, time=n * h
                )
            done = n + 1
            if n == tick:  # never for progress=None (tick = -1)
                assert progress is not None
                progress(done, n_steps + 1)
                tick = min(tick + every, n_steps)
            if n == n_steps:
                break
            part = "plant"
            p0 = perf()
            stepper.advance(u)
            t_plant += perf() - p0
    except SimulationDiverged as exc:
        raise SimulationDiverged(
            str(exc).split(" (at step")[0],
            step=exc.step if exc.step >= 0 else n + 1,
            time=exc.time if exc.step >= 0 else (n + 1) * h,
            partial=partial(done),
            part=part,
        ) from exc
    except ArithmeticError as exc:  # overflow, a zero division, a non-finite value refused
        raise SimulationDiverged(
            f"the {_PART[part]} raised {type(exc).__name__}: {exc}",
            step=n,
            time=n * h,
            partial=partial(done),
            part=part,
        ) from exc
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM: keep what was computed
        exc.partial = partial(done)  # type: ignore[attr-defined]
        exc.step = n  # type: ignore[attr-defined]
        raise
    except Exception as exc:  # the user's plant or controller (or a bug of ours): say where
        raise SimulationError(
            f"the {_PART[part]} raised {type(exc).__name__}: {exc}",
            step=n,
            time=n * h,
            part=part,
            where=outside_frame(exc),
            partial=partial(done),
        ) from exc
    finally:
        errstate.__exit__(None, None, None)

    assert U is not None
    meta = dict(info or {})
    meta["timing"] = {
        "plant_s": t_plant,
        "controller_s": t_ctrl,
        "steps": n_steps,
    }
    ctrl_timing = getattr(controller, "timings", None)
    if isinstance(ctrl_timing, Mapping):
        meta["timing"]["controller_parts_s"] = dict(ctrl_timing)
    # Contiguous copies of the logs (once per run): the Result owns its arrays.
    return Result(t=t, x=np.ascontiguousarray(X), y=Y.copy(), u=U, parts=parts, info=meta, **labels)
