"""Output folders that are never mixed: a lock per folder and files that appear whole.

:func:`directory_lock` keeps two writers (``fracsync run``, ``reproduce``, ``sweep``) out of
one folder at a time; the lock is released by the kernel when its process ends, even on
SIGKILL. :func:`staged_output` lets a command write its files into a hidden staging folder and
moves them into place only when they are all written.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from .._errors import ConfigError

__all__ = ["LOCK_NAME", "FolderBusy", "directory_lock", "staged_output"]

#: The lock file inside a locked folder.
LOCK_NAME = ".lock"


class FolderBusy(ConfigError):
    """Another fracsync process is writing into the folder."""


@contextlib.contextmanager
def directory_lock(folder: Path, what: str = "fracsync") -> Iterator[None]:
    """Hold ``folder/.lock`` exclusively; raise :class:`FolderBusy` if another process does."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / LOCK_NAME, "w") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise FolderBusy(f"another {what} is writing into {folder}") from None
        yield


_STAGING = ".staging"


def _contents(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.name not in (LOCK_NAME, _STAGING)]


@contextlib.contextmanager
def staged_output(
    folder: Path, *, force: bool = False, what: str = "fracsync run"
) -> Iterator[Path]:
    """A staging folder whose files replace ``folder``'s contents when the block succeeds.

    ``folder`` is locked for the whole block. It must be empty (apart from the lock) unless
    ``force``; with ``force`` its previous contents are removed only when the block ends,
    just before the staged files are moved in. If the block raises after staging some files
    (a partial result saved on the way out), those are moved in the same way, so what was
    computed is kept; if it raises before staging anything, ``folder`` is left as it was.
    Either way the folder never holds the files of two runs.

    Raises
    ------
    ConfigError
        If ``folder`` is a file, is not empty and ``force`` is off, or is being written by
        another process (:class:`FolderBusy`).
    """
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"--out {str(folder)!r} is a file, not a folder")
    with directory_lock(folder, what):
        old = _contents(folder)
        if old and not force:
            names = ", ".join(sorted(p.name for p in old)[:4])
            raise ConfigError(
                f"--out {str(folder)!r} is not empty ({names}, ...); choose another folder or "
                "pass --force to replace its contents"
            )
        stage = folder / _STAGING
        shutil.rmtree(stage, ignore_errors=True)  # left by a killed run
        stage.mkdir()
        try:
            yield stage
        finally:
            new = list(stage.iterdir())
            if new:
                for p in _contents(folder):
                    if p.is_dir():
                        shutil.rmtree(p)
                    else:
                        p.unlink()
                for p in new:
                    os.replace(p, folder / p.name)
            shutil.rmtree(stage, ignore_errors=True)
