"""Progress of a long job made of named parts (``fracsync reproduce``), for a person to follow.

Three faces, one interface (:class:`Progress`):

- on a terminal, one tqdm bar per part with its total and an ETA, left on screen when done;
- off a terminal (CI, ``nohup``, a log file), one line per finished part on standard error:
  the part, the seconds since the job started and where it was written;
- ``quiet``: nothing.

:func:`make_progress` picks the face from the stream and the ``quiet`` flag.
"""

from __future__ import annotations

import shutil
import sys
import time
from collections.abc import Callable
from typing import Any, TextIO

__all__ = [
    "LineProgress",
    "NullProgress",
    "Progress",
    "TerminalProgress",
    "make_progress",
    "run_counter",
]


class Progress:
    """What a job reports: each part starts with a total, advances, and finishes.

    The base class reports nothing (the ``quiet`` face). A part may be advanced past its
    total by one that shares runs with another part (the total is then raised).
    """

    def start(self, part: str, total: int) -> None:
        """Part ``part`` has ``total`` units of work (runs)."""

    def advance(self, part: str, n: int = 1) -> None:
        """``n`` more units of ``part`` are done."""

    def finish(self, part: str, where: str = "", note: str = "") -> None:
        """``part`` is done and was written to ``where``; ``note`` adds a word (e.g. reused)."""

    def close(self) -> None:
        """No more parts (bars are closed)."""


NullProgress = Progress


def run_counter(progress: Progress | None, part: str) -> Callable[[int, int], None]:
    """An ``on_run(done, total)`` callback of one sweep that advances ``part`` by what is new.

    A sweep reports its running count of finished runs; several sweeps may feed one part, so
    each gets its own counter (``done`` never moves the part backwards).
    """
    seen = 0

    def on_run(done: int, _total: int) -> None:
        nonlocal seen
        if progress is not None and done > seen:
            progress.advance(part, done - seen)
        seen = max(seen, done)

    return on_run


class LineProgress(Progress):
    """One line per finished part on ``stream``: ``reproduce: example1 done after 12.3 s -> DIR``.

    The seconds count from the job's start (the parts of one job share a pool, so a part's
    own duration is not defined).
    """

    def __init__(self, stream: TextIO | None = None, prefix: str = "reproduce") -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.prefix = prefix
        self._t0 = time.perf_counter()

    def finish(self, part: str, where: str = "", note: str = "") -> None:
        seconds = time.perf_counter() - self._t0
        line = f"{self.prefix}: {part} done after {seconds:.1f} s"
        if note:
            line += f" ({note})"
        if where:
            line += f" -> {where}"
        print(line, file=self.stream, flush=True)


class TerminalProgress(LineProgress):
    """One tqdm bar per part (total and ETA), kept on screen when the part is done."""

    def __init__(self, stream: TextIO | None = None, prefix: str = "reproduce") -> None:
        super().__init__(stream, prefix)
        self._bars: dict[str, Any] = {}

    def start(self, part: str, total: int) -> None:
        from tqdm import tqdm

        if part in self._bars:
            return
        self._bars[part] = tqdm(
            total=total,
            desc=f"{part:<9s}",
            unit="run",
            leave=True,
            position=len(self._bars),
            file=self.stream,
            ncols=_size()[0],
            nrows=_size()[1],
        )

    def advance(self, part: str, n: int = 1) -> None:
        bar = self._bars.get(part)
        if bar is not None:
            if bar.total is not None and bar.n + n > bar.total:
                bar.total = bar.n + n
            bar.update(n)

    def finish(self, part: str, where: str = "", note: str = "") -> None:
        bar = self._bars.get(part)
        if bar is None:
            return super().finish(part, where, note)
        if bar.total is not None and bar.n < bar.total:
            bar.update(bar.total - bar.n)
        seconds = time.perf_counter() - self._t0
        text = f"after {seconds:.1f} s" + (f", {note}" if note else "")
        text += f" -> {where}" if where else ""
        bar.set_postfix_str(text, refresh=True)

    def close(self) -> None:
        for bar in self._bars.values():
            bar.close()
        self._bars.clear()


def _size() -> tuple[int, int]:
    """The terminal's columns and lines (a pseudo-terminal may report 0 x 0: then 100 x 24)."""
    size = shutil.get_terminal_size((100, 24))
    return (size.columns if size.columns >= 40 else 100, size.lines if size.lines >= 5 else 24)


def make_progress(quiet: bool = False, stream: TextIO | None = None) -> Progress:
    """The face for ``stream`` (default standard error): bars on a terminal, else lines."""
    stream = stream if stream is not None else sys.stderr
    if quiet:
        return Progress()
    isatty = getattr(stream, "isatty", None)
    if callable(isatty) and isatty():
        return TerminalProgress(stream)
    return LineProgress(stream)
