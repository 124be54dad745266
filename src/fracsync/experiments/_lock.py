"""One writer per output: a lock file that says who holds it, the only lock fracsync takes.

:func:`hold` takes ``flock`` on a lock file (the kernel releases it when its process ends,
even on SIGKILL) and writes the holder into it: pid, host, the process's start (so that a
pid reused by another process is told apart) and the command. On release the file is
removed, so a lock file that remains was left by a process that was killed; the next writer
takes it over and says whose it was. A lock is re-entrant within one thread (``compare``
holds its folder while its sweep engine writes into it) and refused to any other writer:
:class:`FolderBusy` names the holder's pid.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

from .._errors import ConfigError

__all__ = ["FILE_LOCK_SUFFIX", "LOCK_NAME", "FolderBusy", "Holder", "hold", "running"]

#: The lock file inside a locked folder.
LOCK_NAME = ".fracsync.lock"
#: The suffix of a file's lock beside it (``DIR/.NAME.fracsync.lock`` for ``DIR/NAME``).
FILE_LOCK_SUFFIX = ".fracsync.lock"


class FolderBusy(ConfigError):
    """Another fracsync process is writing into the folder (or the file)."""


@dataclass(frozen=True)
class Holder:
    """Who holds a lock: what :func:`hold` writes into the lock file."""

    pid: int
    host: str
    start: str | None  # boot id and start tick of the process (Linux), None elsewhere
    what: str
    since: str

    def describe(self) -> str:
        """``fracsync sweep (pid 4242 on node7, since 2026-01-02 10:00:00)``."""
        return f"{self.what} (pid {self.pid} on {self.host}, since {self.since})"


def _process_start(pid: int) -> str | None:
    """``boot_id:start_tick`` of process ``pid`` (Linux ``/proc``), or ``None``."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        boot = Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return None
    fields = stat.rsplit(")", 1)[-1].split()  # after the command name, fields 3, 4, ...
    return f"{boot}:{fields[19]}" if len(fields) > 19 else None


def _me(what: str) -> Holder:
    return Holder(
        os.getpid(),
        socket.gethostname(),
        _process_start(os.getpid()),
        what,
        time.strftime("%Y-%m-%d %H:%M:%S"),
    )


def running(holder: Holder) -> bool | None:
    """Whether ``holder``'s process still runs; ``None`` if it ran on another host."""
    if holder.host != socket.gethostname():
        return None
    try:
        os.kill(holder.pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # a process of another user has that pid
    if holder.start is not None:
        now = _process_start(holder.pid)
        if now is not None and now != holder.start:
            return False  # the pid was reused by another process
    return True


_DAMAGED = "damaged"


def _read(fd: int) -> Holder | str | None:
    """The holder written in the lock file, ``None`` if empty, ``"damaged"`` if unreadable."""
    os.lseek(fd, 0, os.SEEK_SET)
    data = os.read(fd, 1 << 16)
    if not data.strip():
        return None
    try:
        raw = json.loads(data)
        return Holder(
            int(raw["pid"]), str(raw["host"]), raw.get("start"), str(raw["what"]), raw["since"]
        )
    except (ValueError, TypeError, KeyError):
        return _DAMAGED


def _same_file(fd: int, path: Path) -> bool:
    try:
        a, b = os.fstat(fd), os.stat(path)
    except FileNotFoundError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def _mine(holder: Holder) -> bool:
    """A lock file this very process left (a release that could not remove it)."""
    return (holder.pid, holder.host) == (os.getpid(), socket.gethostname()) and (
        holder.start == _process_start(os.getpid())
    )


def _busy(path: Path, holder: Holder | str | None, what: str) -> FolderBusy:
    name = path.name
    target = path.parent if name == LOCK_NAME else path.with_name(name[1 : -len(FILE_LOCK_SUFFIX)])
    who = holder.describe() if isinstance(holder, Holder) else "another fracsync process"
    if isinstance(holder, Holder) and running(holder) is None:
        who += f" (another host: if it no longer runs there, delete {path})"
    return FolderBusy(
        f"{target} is being written by {who}; a second {what} into it is refused: "
        "wait for it to end, or choose another --out"
    )


def _stderr(line: str) -> None:
    print(f"fracsync: {line}", file=sys.stderr)


def _acquire(path: Path, what: str, say: Callable[[str], None]) -> int:
    """Open, lock and stamp ``path``; the open descriptor (the lock lives as long as it)."""
    import fcntl

    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        try:
            enforced = True
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise _busy(path, _read(fd), what) from None
            except OSError:
                enforced = False  # no flock on this filesystem: the holder's pid decides
            if not _same_file(fd, path):  # released (removed) between our open and flock
                os.close(fd)
                continue
            old = _read(fd)
            if isinstance(old, Holder) and not _mine(old):
                alive = running(old)
                # flock granted yet its holder runs: a filesystem that does not enforce it
                if alive or (alive is None and not enforced):
                    raise _busy(path, old, what)
            os.ftruncate(fd, 0)
            os.lseek(fd, 0, os.SEEK_SET)
            os.write(fd, json.dumps(asdict(_me(what))).encode())
        except BaseException:
            os.close(fd)
            raise
        if isinstance(old, Holder):
            say(f"took over {path}, left by {old.describe()}, which no longer runs")
        elif old is not None:
            say(f"took over {path}, a damaged lock file (no holder could be read from it)")
        return fd


_HELD: dict[str, list[int]] = {}  # resolved lock path -> [thread ident, depth]
_GUARD = threading.Lock()


@contextlib.contextmanager
def hold(
    path: str | os.PathLike[str], what: str, *, say: Callable[[str], None] = _stderr
) -> Iterator[None]:
    """Hold the lock file ``path`` for the block (its folder must exist).

    Parameters
    ----------
    path
        The lock file: ``DIR/.fracsync.lock`` for a folder, ``DIR/.NAME.fracsync.lock`` for
        the file ``DIR/NAME``.
    what
        The writer, as its messages name it (``"fracsync sweep"``).
    say
        Called with a line when a lock left by a killed process is taken over.

    Raises
    ------
    FolderBusy
        Another process (or another thread of this one) holds it; the message names the
        holder's pid, host and command.
    OSError
        The lock file cannot be created (a read-only or full disk, no permission).
    """
    lock = Path(path)
    key = str(lock.resolve())
    me = threading.get_ident()
    with _GUARD:
        held = _HELD.get(key)
        if held is not None and held[0] != me:
            raise _busy(lock, None, what)
        if held is not None:
            held[1] += 1
    if held is not None:  # re-entered by the thread that holds it
        try:
            yield
        finally:
            with _GUARD:
                held[1] -= 1
        return
    try:
        import fcntl  # noqa: F401
    except ImportError:  # pragma: no cover - not POSIX: no lock
        yield
        return
    fd = _acquire(lock, what, say)
    with _GUARD:
        _HELD[key] = [me, 1]
    try:
        yield
    finally:
        with _GUARD:
            _HELD.pop(key, None)
        with contextlib.suppress(OSError):
            os.unlink(lock)  # removed while held: a remaining lock file marks a killed holder
        os.close(fd)
