"""The command line starts without the heavy libraries (``--help`` and ``list`` stay fast).

``benchmarks/bench_startup.py`` times them; this checks the cause: which modules load.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

_PROBE = """
import json, sys
from fracsync.cli import main
try:
    main({argv!r})
except SystemExit:
    pass
print(json.dumps(sorted(m for m in ("numpy", "scipy", "numba", "matplotlib") if m in sys.modules)),
      file=sys.stderr)
"""


def _heavy_modules(argv: list[str]) -> list[str]:
    out = subprocess.run(
        [sys.executable, "-c", _PROBE.format(argv=argv)],
        capture_output=True,
        text=True,
        check=True,
    )
    return list(json.loads(out.stderr.strip().splitlines()[-1]))


@pytest.mark.parametrize("argv", [["--help"], ["list"], ["reproduce", "--help"]])
def test_help_and_list_import_no_heavy_library(argv: list[str]) -> None:
    assert _heavy_modules(argv) == []


def test_import_fracsync_is_lazy() -> None:
    code = (
        "import fracsync, sys; print('numpy' in sys.modules); "
        "fracsync.solve; print('numpy' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]


def test_lazy_names_are_the_real_objects() -> None:
    import fracsync
    from fracsync.fde._solve import solve
    from fracsync.sim.loop import simulate

    assert fracsync.solve is solve and fracsync.simulate is simulate
    assert set(fracsync.__all__) <= set(dir(fracsync))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        fracsync.nope  # noqa: B018
