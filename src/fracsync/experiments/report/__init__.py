"""``OUT/report.md``: every reproduced table and figure beside the paper's, with the choices
made where the paper is silent and the known errata.

One module per part of the report (:mod:`.examples`, :mod:`.example3`, :mod:`.studies`,
:mod:`.errata`); :func:`write_report` assembles them from the parts' summaries.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..._atomic import write_text_atomic
from ..._version import __version__
from .claims import claims_section, headline_lines
from .errata import ERRATA, errata_section
from .example3 import example3_section
from .examples import baselines_section, example1_section, example2_section, table1_section
from .studies import noise_section, table2_section

__all__ = ["ERRATA", "write_report"]


_SECTIONS = {
    "example1": example1_section,
    "table1": table1_section,
    "example2": example2_section,
    "example3": example3_section,
    "claims": claims_section,
    "table2": table2_section,
    "noise": noise_section,
}


def write_report(
    out: str | os.PathLike[str],
    summaries: Mapping[str, Mapping[str, Any]],
    *,
    t_final: float | None = None,
) -> Path:
    """Write ``out/report.md`` from the summaries of :func:`fracsync.experiments.reproduce`."""
    outp = Path(out)
    lines = [
        "# fracsync: reproduction of the paper",
        "",
        f"fracsync {__version__}, Python {platform.python_version()}, "
        f"{_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}.",
        "Horizon: "
        + (
            "as in the paper (10 s)"
            if t_final is None
            else f"shortened to {t_final:g} s (numbers are not comparable to the paper's)"
        )
        + ".",
        "",
        "Numbers are ours; the paper's are in the `paper_*` columns. Every choice the paper "
        "leaves open is listed under its example and stored in that example's `config.toml`. "
        "A statement that one method is better than another is made only from a comparison "
        "over a held-out population (section 'What reproduces and what does not'); the tables "
        "of single runs below are measurements, not rankings.",
        "",
    ]
    if "claims" in summaries:
        lines += headline_lines(summaries["claims"])
    for name, section in _SECTIONS.items():
        if name in summaries:
            lines += section(summaries[name])
            lines.append("")
    baseline_lines = baselines_section(summaries)
    if baseline_lines:
        lines += [*baseline_lines, ""]
    lines += errata_section()
    lines.append("")
    path = outp / "report.md"
    write_text_atomic(path, "\n".join(lines))
    return path
