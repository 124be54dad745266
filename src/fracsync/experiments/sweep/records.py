"""What a sweep keeps on disk: one record per finished run, the summary, the saved spec.

A run's JSON record is written last (atomically), after its trajectories: its presence marks
the run as finished. A record counts only if it is complete, its trajectories (when asked for)
match the size and hash it gives, and it was computed by the same fracsync version,
arithmetic path and numpy (its ``provenance``).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..._atomic import atomic_write
from ..._errors import ConfigError
from ..._json import dumps
from ..registry import (
    iter_leaves,
)
from ..store import StateDamaged
from .spec import RunPoint, SweepSpec

__all__ = ["STATUSES", "SweepResult"]


#: Statuses a finished run can have.
#: The status of a finished run: ``ok``; ``failed`` (the experiment raised); ``diverged``
#: (:class:`~fracsync.SimulationDiverged`); ``timed_out`` (longer than the sweep's per-run
#: timeout); ``flagged`` (finished, but a metric is beyond the spec's ``metric_bound``).
STATUSES = ("ok", "failed", "diverged", "timed_out", "flagged")


_FIXED_COLUMNS = ("run_id", "index", "repeat")


_RESULT_COLUMNS = ("status", "error")


def _write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _write_outcome(runs_dir: Path, outcome: _Outcome) -> None:
    rec = outcome.record
    if outcome.trajectories is not None and not outcome.trajectories:
        rec["trajectories"] = {"file": None}  # asked for, but the run returned none
    elif outcome.trajectories:
        arrays: dict[str, Any] = dict(outcome.trajectories)
        path = atomic_write(
            runs_dir / f"{rec['run_id']}.npz", lambda fh: np.savez_compressed(fh, **arrays)
        )
        # Part of the record: a deleted or damaged file makes the run unfinished on resume.
        rec["trajectories"] = {
            "file": path.name,
            "bytes": path.stat().st_size,
            "sha256": _sha256(path),
        }
    # The JSON is written last: its presence is what marks the run as finished.
    _write_text(runs_dir / f"{rec['run_id']}.json", dumps(rec, indent=1) + "\n")


#: Fields every record must have to count as a finished run.
_RECORD_FIELDS = ("run_id", "index", "status", "error", "metrics", "elapsed_s", "host", "pid")


def _read_record(path: Path, run_id: str, *, trajectories: bool = False) -> dict[str, Any] | None:
    """The record of a finished run, or ``None`` if it is missing, damaged or incomplete.

    A record that lacks a field, or (``trajectories``) whose trajectory file is missing or
    differs from the size and hash recorded, is not finished: the run is computed again.
    """
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    ok = (
        isinstance(rec, dict)
        and all(k in rec for k in _RECORD_FIELDS)
        and rec.get("run_id") == run_id
        and rec.get("status") in STATUSES
        and isinstance(rec.get("metrics"), dict)
    )
    if not ok:
        return None
    if trajectories and rec["status"] in ("ok", "flagged"):
        info = rec.get("trajectories")
        if not isinstance(info, dict) or "file" not in info:
            return None  # computed without saving them: compute again, this time saving
        if info["file"] is None:
            return rec  # the run has no trajectories to save
        npz = path.parent / str(info["file"])
        try:
            if npz.stat().st_size != info.get("bytes") or _sha256(npz) != info.get("sha256"):
                return None
        except OSError:
            return None
    return rec


def _describe(prov: Any) -> str:
    """``fracsync 0.1.0 on the compiled path with numpy 2.4.6`` (or "an older fracsync")."""
    if not isinstance(prov, Mapping):
        return "an older fracsync (no provenance recorded)"
    return (
        f"fracsync {prov.get('fracsync')} on the {prov.get('path')} path with numpy "
        f"{prov.get('numpy')}"
    )


def _spec_differences(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    flat_old, flat_new = dict(iter_leaves(old)), dict(iter_leaves(new))
    keys = sorted(set(flat_old) | set(flat_new))
    return [k for k in keys if flat_old.get(k, _ABSENT) != flat_new.get(k, _ABSENT)]


_ABSENT: Any = object()


def _check_spec_dir(out_dir: Path, spec: SweepSpec, force: bool) -> None:
    saved = out_dir / "spec.toml"
    if saved.exists():
        try:
            old = tomllib.loads(saved.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            if not force:
                raise StateDamaged(
                    f"{saved} is damaged ({exc}): it records the spec this folder was started "
                    "with; --force (force=True) replaces it with this spec (runs whose "
                    "parameters and index are unchanged are kept)"
                ) from None
            old = {}
        diff = _spec_differences(old, spec.raw)
        if diff and not force:
            raise ConfigError(
                f"differs from the spec {saved} was started with (in: {', '.join(diff)}); "
                "use another output directory, or --force (force=True) to continue with the "
                "new spec (runs whose parameters and index are unchanged are kept)",
                source=spec.source,
                key=diff[0],
            )
        if not diff:
            return
    _write_text(saved, spec.text)


def _format(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list):
        return json.dumps(value)
    return str(value)


def _summary_rows(
    spec: SweepSpec, points: Sequence[RunPoint], records: Mapping[str, Any]
) -> tuple[list[str], list[dict[str, Any]]]:
    metric_names: dict[str, None] = {}
    for p in points:
        if p.run_id in records:
            metric_names.update(dict.fromkeys(records[p.run_id]["metrics"]))
    # The spec's parameters, then any others the points carry (runs built by another driver).
    params = list(dict.fromkeys([*spec.parameters, *(k for p in points for k in p.params)]))
    taken = {*_FIXED_COLUMNS, *params, *_RESULT_COLUMNS}
    metric_cols = {m: (f"metric.{m}" if m in taken else m) for m in metric_names}
    header = [*_FIXED_COLUMNS, *params, *_RESULT_COLUMNS, *metric_cols.values()]
    rows = []
    for p in points:
        rec = records.get(p.run_id)
        if rec is None:
            continue
        row: dict[str, Any] = {"run_id": p.run_id, "index": p.index, "repeat": p.repeat}
        row.update(p.params)
        row["status"], row["error"] = rec["status"], rec["error"]
        for m, col in metric_cols.items():
            row[col] = rec["metrics"].get(m, math.nan)
        rows.append(row)
    return header, rows


def _write_summary(
    out_dir: Path, spec: SweepSpec, points: Sequence[RunPoint], records: Mapping[str, Any]
) -> tuple[Path, list[dict[str, Any]]]:
    header, rows = _summary_rows(spec, points, records)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow([_format(row.get(col)) for col in header])
    path = out_dir / "summary.csv"
    _write_text(path, buf.getvalue())
    timing = io.StringIO()
    tw = csv.writer(timing, lineterminator="\n")
    tw.writerow(["run_id", "index", "elapsed_s", "host", "pid"])
    for p in points:
        rec = records.get(p.run_id)
        if rec is not None:
            tw.writerow([p.run_id, p.index, repr(rec["elapsed_s"]), rec["host"], rec["pid"]])
    _write_text(out_dir / "timing.csv", timing.getvalue())
    return path, rows


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    out_dir
        The output directory.
    summary_path
        ``out_dir / "summary.csv"``.
    rows
        The summary, one dict per finished run in run order (native values, not strings).
    n_runs
        Runs in the sweep.
    n_executed
        Runs computed by this call (the others were already finished).
    counts
        Finished runs by status (``ok``, ``failed``, ``diverged``).
    """

    out_dir: Path
    summary_path: Path
    rows: list[dict[str, Any]]
    n_runs: int
    n_executed: int
    counts: Mapping[str, int]

    def to_dataframe(self) -> Any:
        """The summary as a :class:`pandas.DataFrame` (needs ``fracsync[data]``)."""
        try:
            import pandas as pd
        except ImportError as exc:
            raise ImportError("to_dataframe needs pandas: pip install 'fracsync[data]'") from exc
        return pd.DataFrame(list(self.rows))


@dataclass(frozen=True)
class _Outcome:
    """A finished run: its JSON record and, if asked for, its trajectories."""

    record: dict[str, Any]
    trajectories: dict[str, np.ndarray] | None
