"""The report's comparative claims, each measured over a held-out population (``claims.csv``).

Every sentence of ``report.md`` that says one method is better than another comes from here:
the shipped compare specs (``fracsync/experiments/data/compare/``, held-out populations of
seeded initial states, every loop at the same control budget) are run through
:func:`fracsync.experiments.compare.run_compare` into ``OUT/claims/<spec>/`` (resumable like
every sweep), and each comparison's rows are collected into ``OUT/claims/claims.csv``: the
claim, the metric, the population, ``n``, the mean paired relative difference, its 95 %
t-interval, the sign counts and the verdict, which names a winner only where the interval
excludes 0.

A shortened reproduction (``--t-final``) runs the same specs on that horizon with the steady
window scaled to ``[t_final / 5, t_final]`` and at most :data:`SHORT_DRAWS` draws: a smoke
run of the machinery whose numbers say nothing.
"""

from __future__ import annotations

import contextlib
import copy
import tomllib
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from ._files import write_csv
from .compare.stats import CLAIM_COLUMNS
from .progress import Progress, run_counter

__all__ = [
    "CLAIMS_COLUMNS",
    "CLAIM_SPECS",
    "SHORT_DRAWS",
    "check_claims",
    "claim_spec",
    "run_claims",
]

#: The shipped compare specs behind the report's claims, in the report's order.
CLAIM_SPECS: tuple[str, ...] = (
    "ex1_types",
    "ex1_noise",
    "ex1_baselines",
    "ex1_compensator",
    "ex2_baselines",
)

#: The columns of ``claims.csv`` (the first ten are the claims row of ``compare.csv``).
CLAIMS_COLUMNS: tuple[str, ...] = (
    *CLAIM_COLUMNS,
    "winner",
    "ratio",
    "spec",
    "a",
    "b",
    "knows_a",
    "knows_b",
    "window",
    "failed_a",
    "failed_b",
    "lost_a",
    "lost_b",
)

#: Draws per spec in a shortened reproduction (a smoke run).
SHORT_DRAWS = 2


def claim_spec(name: str, t_final: float | None = None) -> dict[str, Any]:
    """The shipped compare spec ``name`` as a dict, shortened to ``t_final`` if given."""
    if name not in CLAIM_SPECS:
        raise ValueError(f"unknown claim spec {name!r}; available: {', '.join(CLAIM_SPECS)}")
    text = (
        resources.files("fracsync.experiments")
        .joinpath("data", "compare", f"{name}.toml")
        .read_text(encoding="utf-8")
    )
    spec = tomllib.loads(text)
    if t_final is not None:
        spec = copy.deepcopy(spec)
        spec.setdefault("common", {}).setdefault("run", {})["t_final"] = float(t_final)
        spec["window"] = [float(t_final) / 5.0, float(t_final)]
        pop = spec.setdefault("population", {})
        pop["n"] = min(int(pop.get("n", SHORT_DRAWS)), SHORT_DRAWS)
    return spec


def check_claims(t_final: float | None = None) -> None:
    """Load every claim spec: keys, populations, and every variant's loop built (no run)."""
    from .compare.reader import load_compare_spec

    for name in CLAIM_SPECS:
        load_compare_spec(claim_spec(name, t_final))


def run_claims(
    out: str | Path,
    *,
    t_final: float | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
    force: bool = False,
) -> dict[str, Any]:
    """Run every claim spec into ``out/claims/<spec>`` and write ``out/claims/claims.csv``.

    Returns
    -------
    dict
        ``target`` (the folder), ``rows`` (every claims row, every stratum), ``by_spec``
        (the rows of each spec), ``n_runs`` and ``n_executed``, and ``t_final``.
    """
    from .compare.reader import load_compare_spec

    target = Path(out) / "claims"
    specs = {name: load_compare_spec(claim_spec(name, t_final)) for name in CLAIM_SPECS}
    points = {name: spec.points() for name, spec in specs.items()}
    total = sum(len(p) for p in points.values())
    if progress is not None:
        progress.start("claims", total)
    rows: list[dict[str, Any]] = []
    by_spec: dict[str, list[dict[str, Any]]] = {}
    n_runs = n_exec = 0
    with contextlib.ExitStack() as stack:
        executor = _one_pool(stack, points, target, workers, force)
        for k, (name, spec) in enumerate(specs.items()):
            if not force:  # (force: compute everything again)
                earlier = [target / other for other in list(specs)[:k]]
                _share_finished(points[name], earlier, target / name)
            res = _run_spec(name, spec, target, executor, force, run_counter(progress, "claims"))
            n_runs, n_exec = n_runs + res.n_runs, n_exec + res.n_executed
            mine = [{**row, "spec": name} for row in res.rows]
            by_spec[name] = mine
            rows += mine
    write_csv(target / "claims.csv", rows, CLAIMS_COLUMNS)
    summary = {
        "target": str(target),
        "rows": rows,
        "by_spec": by_spec,
        "n_runs": n_runs,
        "n_executed": n_exec,
        "t_final": t_final,
    }
    if progress is not None:
        progress.finish("claims", str(target), "" if n_exec else "reused")
    return summary


def _one_pool(
    stack: contextlib.ExitStack, points: Mapping[str, Sequence[Any]], target: Path,
    workers: int | None, force: bool,
) -> Any:  # fmt: skip
    """One process pool for every spec (``None``: serial, or nothing to compute).

    Each spec on its own pool would start its workers again (spawn, imports, kernel loading:
    about 2 s of wall time per spec on two cores); the pool is sized by the pending runs.
    """
    from .pool import default_workers, local_pool
    from .warmup import warm_kernels

    pending = []
    for name, spec_points in points.items():
        done = set() if force else _finished(target / name)
        pending += [p for p in spec_points if p.run_id not in done]
    n = min(workers or default_workers(), len(pending))
    if n <= 1:
        return None
    warm_kernels(p.config for p in pending)  # the workers then only load the kernels
    return stack.enter_context(local_pool(n))


def _finished(folder: Path) -> set[str]:
    """The run ids with a record in a spec's folder (they will not run again)."""
    runs = folder / "runs"
    return {p.stem for p in runs.glob("*.json")} if runs.is_dir() else set()


def _share_finished(points: Sequence[Any], earlier: Sequence[Path], folder: Path) -> int:
    """Give ``points`` the records of the same runs finished in the ``earlier`` specs' folders.

    Two specs hold the same run when its run id is the same (experiment, resolved config,
    root seed and draw: e.g. the shipped controller on the held-out population in
    ``ex1_types``, ``ex1_baselines`` and ``ex1_compensator``, 24 of the 420 runs); its record
    is copied with this spec's index, repeat and parameters, so the sweep engine counts it as
    finished instead of computing the same numbers again. Only a finished ``ok`` run of this
    environment (provenance), with the same seed and no trajectory file, is shared. Returns how
    many records were copied.
    """
    from .sweep.records import _Outcome, _read_record, _write_outcome
    from .sweep.run import provenance

    here = provenance()
    found = []
    runs_dir = folder / "runs"
    for p in points:
        if (runs_dir / f"{p.run_id}.json").exists():
            continue
        seed = {"entropy": p.seed.entropy, "spawn_key": list(p.seed.spawn_key)}
        for other in earlier:
            rec = _read_record(other / "runs" / f"{p.run_id}.json", p.run_id)
            if (
                rec is None
                or rec["status"] != "ok"
                or rec.get("trajectories") is not None
                or rec.get("seed") != seed
                or rec.get("provenance") != here
            ):
                continue
            found.append({**rec, "index": p.index, "repeat": p.repeat, "params": dict(p.params)})
            break
    if found:  # written as the comparison's own folder (held, and listed in its manifest)
        from .store import COMPARE, output_folder

        with output_folder(folder, COMPARE, force=True):
            runs_dir.mkdir(exist_ok=True)
            for rec in found:
                _write_outcome(runs_dir, _Outcome(rec, None))
    return len(found)


def _run_spec(name: str, spec: Any, target: Path, executor: Any, force: bool, on_run: Any) -> Any:
    """Run one claim spec into ``target/name`` on ``executor`` (``None``: serial)."""
    from .compare import run_compare

    return run_compare(
        spec,
        target / name,
        executor=executor,
        workers=1 if executor is None else None,
        progress=False,
        # reproduce owns this folder: a changed spec or another fracsync computes anew
        # what differs (the sweep engine keeps what is unchanged)
        force=True,
        on_run=on_run,
        recompute=force,  # compute everything again (nothing is deleted first)
    )


def find(
    rows: Sequence[Mapping[str, Any]], spec: str, a: str, b: str, metric: str
) -> Mapping[str, Any] | None:
    """The row of comparison ``a`` vs ``b`` of ``spec`` on ``metric`` over the whole population."""
    for row in rows:
        if (row["spec"], row["a"], row["b"], row["metric"]) == (spec, a, b, metric) and row.get(
            "stratum", "all"
        ) == "all":
            return row
    return None
