"""``toy_relaxation``: a cheap delayed fractional relaxation, for sweeps and their tests.

``D^q y(t) = -lam * y(t - tau) + noise * xi(t)``, ``y = y0`` for ``t <= 0``, where ``xi`` is
standard Gaussian white noise held constant over each step (drawn from the run's seed). With
``tau = 0`` the equation has no delay. A negative ``lam`` makes the state grow until the solver
reports :class:`fracsync.SimulationDiverged`; an order outside ``(0, 1]`` makes it raise
``ValueError``: both are useful to test how a sweep records failures.

It imports nothing above :mod:`fracsync.fde`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..fde import FractionalStepper
from .registry import RunOutput, register_experiment

__all__ = ["TOY_DEFAULTS", "toy_relaxation"]

TOY_DEFAULTS: dict[str, Any] = {
    "order": 0.8,
    "lam": 1.0,
    "tau": 0.05,
    "noise": 0.0,
    "y0": 1.0,
    "dt": 0.01,
    "t_final": 1.0,
    "memory": "exact",
}


@register_experiment("toy_relaxation", defaults=TOY_DEFAULTS)
def toy_relaxation(config: dict[str, Any], seed: np.random.SeedSequence) -> RunOutput:
    """Solve the delayed relaxation equation and return a few summary numbers.

    Parameters
    ----------
    config
        The parameters of :data:`TOY_DEFAULTS`, merged with any overrides.
    seed
        The run's seed sequence; it drives the noise.

    Returns
    -------
    RunOutput
        Metrics ``y_final``, ``rms`` (over all samples), ``max_abs``, ``noise_rms`` (of the
        drawn noise, a direct check of the seed) and trajectories ``t``, ``y``.
    """
    dt = float(config["dt"])
    n_steps = round(float(config["t_final"]) / dt)
    lam, tau, noise = float(config["lam"]), float(config["tau"]), float(config["noise"])
    xi = np.random.default_rng(seed).standard_normal(n_steps)

    if tau > 0.0:
        stepper = FractionalStepper(
            lambda t, y, yd, u: -lam * yd[0] + u,
            config["order"],
            [config["y0"]],
            dt=dt,
            delays=[tau],
            memory=config["memory"],
            capacity=n_steps,
        )
    else:
        stepper = FractionalStepper(
            lambda t, y, yd, u: -lam * y + u,
            config["order"],
            [config["y0"]],
            dt=dt,
            memory=config["memory"],
            capacity=n_steps,
        )
    for n in range(n_steps):
        stepper.step(noise * xi[n])
    sol = stepper.trajectory
    y = sol.y[:, 0]

    return RunOutput(
        metrics={
            "y_final": y[-1],
            "rms": float(np.sqrt(np.mean(y**2))),
            "max_abs": float(np.max(np.abs(y))),
            "noise_rms": float(np.sqrt(np.mean(xi**2))) if n_steps else 0.0,
        },
        trajectories={"t": sol.t, "y": y},
    )
