"""A lock held by another process, as a second fracsync writer would hold it."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

_SCRIPT = """
import sys
from fracsync.experiments._lock import hold
with hold(sys.argv[1], "fracsync sweep"):
    print("held", flush=True)
    sys.stdin.read()  # until the test closes our stdin (or kills us)
"""


@contextlib.contextmanager
def held_elsewhere(lock: Path, *, kill: bool = False) -> Iterator[subprocess.Popen[str]]:
    """Hold the lock file ``lock`` from a child process for the block (its parent made).

    ``kill``: end the holder with SIGKILL instead of letting it release the lock, so that the
    lock file it leaves behind is stale.
    """
    lock.parent.mkdir(parents=True, exist_ok=True)
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]),
    }
    proc = subprocess.Popen(
        [sys.executable, "-c", _SCRIPT, str(lock)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
        yield proc
    finally:
        if kill:
            proc.kill()
        assert proc.stdin is not None
        proc.stdin.close()
        proc.wait(timeout=30)
