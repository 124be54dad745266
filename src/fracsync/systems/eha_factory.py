"""The EHA of Example 3 from flat keyword parameters, as an experiment config names it.

``[plant] system = "eha"`` with a ``[plant.params]`` table builds
``ScaledSampledPlant(EHAPlant(EHAParameters(...), ...), scale, offset, start, order)`` through
:func:`eha_plant`: one flat table holds the physical parameters, the integrator settings and
the units the controller sees, and every key is checked (an unknown one is a ``ValueError``
listing the valid keys, which the config layer turns into a :class:`~fracsync.ConfigError`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from .._validation import check_scalar_order
from .adapters import ScaledSampledPlant
from .eha import EHAParameters, EHAPlant
from .named import system_factory

__all__ = ["EHA_PHYSICAL_KEYS", "EHA_PLANT_KEYS", "eha_plant"]

#: Keys of :class:`~fracsync.systems.eha.EHAParameters` (SI units).
EHA_PHYSICAL_KEYS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(EHAParameters))

#: Keys of the integrator (:class:`~fracsync.systems.eha.EHAPlant`).
_PLANT_KEYS = ("dt_control", "substeps", "coarse_substeps", "method", "model", "rtol", "atol")

#: Keys of the adapter (:class:`~fracsync.systems.adapters.ScaledSampledPlant`).
_ADAPTER_KEYS = ("scale", "offset", "start", "order")

#: Every key :func:`eha_plant` accepts.
EHA_PLANT_KEYS: tuple[str, ...] = EHA_PHYSICAL_KEYS + _PLANT_KEYS + _ADAPTER_KEYS


@system_factory
def eha_plant(**params: Any) -> ScaledSampledPlant:
    """The electro-hydrostatic actuator seen in the controller's units.

    Parameters
    ----------
    **params
        Any field of :class:`~fracsync.systems.eha.EHAParameters` (SI units: ``V_max``,
        ``F_c``, ``F_s``, ``v_s``, ``eps``, ``F_load``, ...); the integrator's ``dt_control``
        (default 1e-3 s), ``substeps``, ``coarse_substeps``, ``method`` (default ``"rk4"``),
        ``model`` (default ``"reduced"``), ``rtol``, ``atol``; and the adapter's

        ``scale``
            Factor(s) from plant units to the controller's: one for all measurements or
            ``[position, velocity]``. Default 100 (centimetres and cm/s).
        ``offset``
            Subtracted before scaling, in metres (one or ``[position, velocity]``). Default
            ``[x_max / 2, 0]``: the position is measured about mid-stroke.
        ``start``
            Initial position in the *scaled* coordinates (default ``None``: at rest at
            mid-stroke, i.e. at the offset).
        ``order``
            The order ``q`` the controller assumes, used for the reference's Caputo
            derivatives (default 0.98, eq. 54).

    Returns
    -------
    ScaledSampledPlant
        With ``reset()``/``step(u)`` for :func:`fracsync.sim.simulate`; the EHA itself is its
        ``plant`` attribute.

    Raises
    ------
    ValueError
        For an unknown key (the message lists the valid ones) or an invalid value.

    Examples
    --------
    >>> p = eha_plant(F_c=0.0, F_s=0.0)
    >>> p.reset().tolist()  # [cm, cm/s] about mid-stroke
    [0.0, 0.0]
    >>> p.plant.params.F_s
    0.0
    """
    unknown = sorted(set(params) - set(EHA_PLANT_KEYS))
    if unknown:
        raise ValueError(
            f"unknown EHA parameter(s) {', '.join(unknown)}; expected any of: "
            f"{', '.join(EHA_PLANT_KEYS)}"
        )
    physical = {k: v for k, v in params.items() if k in EHA_PHYSICAL_KEYS}
    par = EHAParameters(**physical)
    integ = {k: v for k, v in params.items() if k in _PLANT_KEYS}
    plant = EHAPlant(par, **integ)
    order = check_scalar_order(params.get("order", 0.98))
    offset = params.get("offset")
    if offset is None:
        offset = (0.5 * par.x_max, 0.0)
    return ScaledSampledPlant(
        plant,
        scale=params.get("scale", 100.0),
        offset=offset,
        start=params.get("start"),
        order=order,
    )
