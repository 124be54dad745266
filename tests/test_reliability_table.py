"""docs/reliability.md lists exactly the behaviours the marked tests show."""

from __future__ import annotations

import _reliability


def test_the_reliability_page_is_generated_from_the_tests() -> None:
    assert len(_reliability.rows()) >= 20
    assert _reliability.page_table() == _reliability.table(), (
        "docs/reliability.md is out of date: run python tests/_reliability.py --write"
    )
