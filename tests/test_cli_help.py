"""Every sub-command's --help reads as written (no doubled % left by an escape)."""

from __future__ import annotations

import contextlib
import io

import pytest

from fracsync.cli import main

COMMANDS = ["run", "reproduce", "sweep", "compare", "tune", "setup", "list"]


@pytest.mark.parametrize("command", COMMANDS)
def test_help_has_no_escaped_percent(command: str) -> None:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as info:
        main([command, "--help"])
    assert info.value.code == 0
    text = out.getvalue()
    assert text.startswith("usage: fracsync " + command)
    assert "%%" not in text
