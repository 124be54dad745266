"""Exceptions shared by every layer of fracsync."""

from __future__ import annotations

from typing import Any

__all__ = ["ConfigError", "SimulationDiverged", "SimulationError"]


class SimulationDiverged(RuntimeError):
    """A simulation produced a non-finite or exploding state.

    Parameters
    ----------
    message
        What happened.
    step
        Index of the first step whose result is not finite (the sample ``n`` of
        ``t_n``), so that samples ``0 .. step - 1`` are valid.
    time
        The time of that step.
    partial
        Whatever was computed up to the last finite sample (a
        :class:`fracsync.fde.Solution`, a closed-loop result, ...), or ``None``.
    part
        Which part of a closed loop failed (``"plant"``, ``"master"``, ``"controller"``), or
        ``None``.
    """

    def __init__(
        self,
        message: str,
        *,
        step: int,
        time: float,
        partial: Any = None,
        part: str | None = None,
    ) -> None:
        super().__init__(f"{message} (at step {step}, t = {time:.6g})")
        self.step = step
        self.time = time
        self.partial = partial
        self.part = part


class SimulationError(RuntimeError):
    """Code called by a simulation (a plant's rhs, a controller, often the user's) raised.

    The original exception is ``__cause__``; ``where`` names the innermost frame of that
    code outside fracsync (``file:line in function``), so the message points at the bug, and
    ``partial`` holds what was computed before it.

    Parameters
    ----------
    message
        What failed.
    step, time
        The sample at which it failed.
    part
        ``"plant"``, ``"master"`` or ``"controller"``.
    where
        The innermost frame outside fracsync, or ``""``.
    partial
        The closed-loop result up to the last complete sample, or ``None``.
    """

    def __init__(
        self,
        message: str,
        *,
        step: int,
        time: float,
        part: str,
        where: str = "",
        partial: Any = None,
    ) -> None:
        loc = f"; in {where}" if where else ""
        super().__init__(f"{message} (at step {step}, t = {time:.6g}{loc})")
        self.step = step
        self.time = time
        self.part = part
        self.where = where
        self.partial = partial


class ConfigError(ValueError):
    """A configuration file or mapping is malformed.

    The message names the file, the key and what was expected.
    """

    def __init__(self, message: str, *, source: str | None = None, key: str | None = None) -> None:
        where = []
        if source is not None:
            where.append(str(source))
        if key is not None:
            where.append(f"key {key!r}")
        prefix = ": ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)
        self.source = source
        self.key = key
