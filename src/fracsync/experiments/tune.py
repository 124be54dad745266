r"""``fracsync tune``: search named parameters on a tuning population, report on a held-out one.

:func:`run_tune` searches the parameters a *space* file names (Optuna's TPE sampler, the study
kept in SQLite under the output folder) on a **tuning** population of seeded initial states
and noise seeds; every trial is one variant run on every draw by ``fracsync compare``'s
engine (the sweep machinery: a local process pool, or a Dask cluster). The chosen values are
then compared with the untuned file on a separate **held-out** population by ``fracsync
compare``'s paired statistics, and written as a TOML file whose header records the search
space, the budget, the seeds and the held-out verdict.

The space file::

    trials = 40                       # budget (the command's --trials overrides it)
    metrics = ["win_rms_e*"]          # the score: sum_m log10(mean over the draws of m)
    window = [0.5, 5.0]               # steady window of the win_* metrics (s)
    t_final = 5.0                     # horizon of every run (default: the config's)
    sampler_seed = 0                  # seed of the TPE sampler

    [tuning]                          # the population the search sees
    root_seed = 101
    n = 6

    [heldout]                         # the population the verdict is stated on
    root_seed = 2
    n = 12

    [population]                      # what is drawn, as in a compare spec (docs/compare.md)
    "plant.params.x0" = { uniform = [[-11.0, -7.0], [-7.0, -3.0], [12.0, 16.0]] }

    [params]                          # what is searched: a dotted key of the config each
    "controller.estimator.gamma" = { loguniform = [1e8, 2e9] }
    "controller.estimator.network.sigma" = { loguniform = [0.5, 2.0], scale = true }  # factor
    "controller.predictor.working.effort" = { choice = [1.0, 2.0, 4.0] }
    "controller.predictor.working.Np" = { integers = [1, 10] }

A scaled parameter (``scale = true``) multiplies every entry of the config's list
(``feedback.K``, ``estimator.network.sigma``, ``estimator.network.centers``; every row of MFs
given per input) by the draw. A
trial whose gains violate Matignon's condition (or leave ``A`` without a positive definite
``P``) is pruned without running. A trial with a failed
or diverged run scores :data:`PENALTY`. The config's own values are enqueued as the first
trial when they lie in the space, so the study's best is never worse than the untuned file on
the tuning population.

Resuming: the study lives in ``DIR/study.db``; each trial's runs in ``DIR/trials/<id>/`` (a
compare folder, resumable run by run). A rerun after a kill recomputes no finished trial;
a trial that was running is re-enqueued with its parameters, and its finished runs are reused.
A resumed study is the study an uninterrupted run makes: the same trials, the same values (see
:func:`_optimize`: each trial's sampler is seeded from ``sampler_seed`` and the trial's place).

(Over 500 lines, kept whole: the space reader, the study, the trial objective, the held-out
verdict and the tuned file are one job whose parts share the space's and the study's state.)
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._errors import ConfigError
from .store import StateDamaged

__all__ = ["PENALTY", "TuneParameter", "TuneResult", "TuneSpace", "load_space", "run_tune"]

#: The score of a trial with a failed or diverged run (the scores are sums of log10 errors).
PENALTY = 1.0e3

_KINDS = ("uniform", "loguniform", "integers", "choice")


def _import_optuna() -> Any:
    try:
        import optuna
    except ImportError as exc:
        raise ImportError("fracsync tune needs Optuna: pip install 'fracsync[tune]'") from exc
    return optuna


@dataclass(frozen=True)
class TuneParameter:
    """One searched value: a dotted key, its distribution and whether it scales a list."""

    key: str
    kind: str
    args: tuple[Any, ...]
    scale: bool = False

    def suggest(self, trial: Any) -> Any:
        """The trial's draw (Optuna's ``suggest_*``)."""
        if self.kind == "uniform":
            return trial.suggest_float(self.key, float(self.args[0]), float(self.args[1]))
        if self.kind == "loguniform":
            return trial.suggest_float(self.key, float(self.args[0]), float(self.args[1]), log=True)
        if self.kind == "integers":
            return trial.suggest_int(self.key, int(self.args[0]), int(self.args[1]))
        return trial.suggest_categorical(self.key, list(self.args))

    def contains(self, value: Any) -> bool:
        """Whether ``value`` (a draw) lies in the distribution."""
        if self.kind == "choice":
            return value in self.args
        try:
            v = float(value)
        except (TypeError, ValueError):
            return False
        return float(self.args[0]) <= v <= float(self.args[1])

    def at_edge(self, value: Any, share: float = 0.02) -> str | None:
        """``"lower"`` or ``"upper"`` if ``value`` lies within ``share`` of the range of an
        edge (on a log scale for ``loguniform``; the bounds themselves for ``integers``),
        ``None`` inside (and always for ``choice``): a best value there says the range may cut
        off a better one."""
        if self.kind == "choice":
            return None
        lo, hi, v = float(self.args[0]), float(self.args[1]), float(value)
        if self.kind == "integers":
            return "lower" if v <= lo else "upper" if v >= hi else None
        if self.kind == "loguniform":
            lo, hi, v = math.log(lo), math.log(hi), math.log(v)
        pos = (v - lo) / (hi - lo) if hi > lo else 0.5
        return "lower" if pos <= share else "upper" if pos >= 1.0 - share else None

    def apply(self, draw: Any, base_value: Any) -> Any:
        """The config value for ``draw`` (a factor on every entry of a list when scaled).

        A list of rows (MFs given per input) is scaled entry by entry, row by row.
        """
        if self.scale:
            return _scaled(base_value, float(draw))
        return draw


def _scaled(value: Any, factor: float) -> Any:
    """Every number of the (possibly nested) list ``value`` times ``factor``."""
    if isinstance(value, (list, tuple)):
        return [_scaled(v, factor) for v in value]
    return float(value) * factor


@dataclass(frozen=True)
class TuneSpace:
    """A parsed space file (see the module's docstring)."""

    params: tuple[TuneParameter, ...]
    population: Mapping[str, Any]
    trials: int = 20
    metrics: tuple[str, ...] = ("win_rms_e*",)
    window: tuple[float, float] | None = None
    t_final: float | None = None
    sampler_seed: int = 0
    tuning_seed: int = 101
    n_tuning: int = 6
    heldout_seed: int = 2
    n_heldout: int = 12
    source: str = "<space>"
    text: str = ""


@dataclass(frozen=True)
class TuneResult:
    """What :func:`run_tune` did: the chosen overrides, the scores, the held-out rows."""

    out_dir: Path
    best: Mapping[str, Any]
    best_score: float
    untuned_score: float
    n_complete: int
    n_pruned: int
    n_failed: int
    n_computed: int
    heldout_rows: list[dict[str, Any]] = field(default_factory=list)
    verdict: tuple[str, ...] = ()
    tuned_file: Path | None = None
    seconds: float = 0.0
    n_penalised: int = 0
    at_edge: tuple[str, ...] = ()


def edge_notes(sp: TuneSpace, params: Mapping[str, Any]) -> tuple[str, ...]:
    """One line per best value that sits at an edge of its range (:meth:`TuneParameter.at_edge`)."""
    out = []
    for p in sp.params:
        if p.key not in params:
            continue
        side = p.at_edge(params[p.key])
        if side is not None:
            what = "factor " if p.scale else ""
            out.append(
                f"{p.key}: the best {what}{params[p.key]:.4g} sits at the {side} edge of its "
                f"range {list(p.args)}: a better value may lie beyond it (widen the range in "
                f"{Path(sp.source).name} and run again)"
            )
    return tuple(out)


def _fail(source: str, key: str, message: str) -> ConfigError:
    return ConfigError(message, source=source, key=key)


def _int(raw: Mapping[str, Any], key: str, default: int, source: str, lo: int) -> int:
    v = raw.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise _fail(source, key, f"expected an integer >= {lo}, got {v!r}")
    return v


def _pop_table(raw: Mapping[str, Any], name: str, source: str) -> tuple[int, int]:
    table = raw.get(name, {})  # a table of root_seed and n (checked by the schema)
    default_seed, default_n = (101, 6) if name == "tuning" else (2, 12)
    seed = _int(table, "root_seed", default_seed, source, 0)
    n = _int(table, "n", default_n, source, 2)
    return seed, n


def _parameter(key: str, spec: Any, source: str) -> TuneParameter:
    where = f"params.{key}"
    if not isinstance(spec, Mapping):
        raise _fail(source, where, "expected a table such as { loguniform = [lo, hi] }")
    kinds = [k for k in spec if k in _KINDS]
    bad = sorted(set(spec) - set(_KINDS) - {"scale"})
    if bad or len(kinds) != 1:
        raise _fail(
            source,
            where,
            "expected exactly one of uniform, loguniform, integers, choice (and optionally "
            f"scale = true), got {sorted(spec)}",
        )
    kind = kinds[0]
    args = spec[kind]
    scale = spec.get("scale", False)
    if not isinstance(scale, bool):
        raise _fail(source, f"{where}.scale", f"expected true or false, got {scale!r}")
    if not isinstance(args, list) or not args:
        raise _fail(source, f"{where}.{kind}", f"expected a list, got {args!r}")
    if kind != "choice":
        ok = len(args) == 2 and all(
            isinstance(a, (int, float)) and not isinstance(a, bool) and math.isfinite(a)
            for a in args
        )
        if kind == "integers":
            ok = ok and all(isinstance(a, int) for a in args)
        if not ok or args[0] > args[1] or (kind == "loguniform" and args[0] <= 0):
            need = "0 < lo <= hi" if kind == "loguniform" else "lo <= hi"
            raise _fail(source, f"{where}.{kind}", f"expected [lo, hi] with {need}, got {args!r}")
    if scale and kind not in ("uniform", "loguniform"):
        raise _fail(source, f"{where}.scale", "a scale is a factor: uniform or loguniform")
    return TuneParameter(key, kind, tuple(args), scale)


def load_space(path: str | os.PathLike[str] | Mapping[str, Any]) -> TuneSpace:
    """Read and check a space file (a ``ConfigError`` names the file and the key)."""
    from .closedloop import load_toml

    if isinstance(path, Mapping):
        raw: Mapping[str, Any] = path
        source, text = "<space>", json.dumps(path, sort_keys=True, default=str)
    else:
        source = str(path)
        raw = load_toml(Path(path))
        text = Path(path).read_text(encoding="utf-8")
    from ._schema import check_space_file  # pydantic: keys and types

    check_space_file(raw, source)
    params_raw = raw.get("params")
    if not params_raw:
        raise _fail(source, "params", "expected a table naming at least one parameter to search")
    params = tuple(_parameter(k, v, source) for k, v in _flatten(params_raw).items())
    population = raw.get("population", {})
    metrics = raw.get("metrics", ["win_rms_e*"])
    if not metrics:
        raise _fail(source, "metrics", f"expected a list of metric names, got {metrics!r}")
    window = raw.get("window")
    if window is not None:
        if not (len(window) == 2 and 0 <= window[0] < window[1]):
            raise _fail(source, "window", f"expected [t0, t1] with 0 <= t0 < t1, got {window!r}")
        window = (float(window[0]), float(window[1]))
    t_final = raw.get("t_final")
    if t_final is not None and not t_final > 0:
        raise _fail(source, "t_final", f"expected a positive number of seconds, got {t_final!r}")
    tuning_seed, n_tuning = _pop_table(raw, "tuning", source)
    heldout_seed, n_heldout = _pop_table(raw, "heldout", source)
    if tuning_seed == heldout_seed:
        raise _fail(
            source,
            "heldout.root_seed",
            f"must differ from tuning.root_seed ({tuning_seed}): the verdict is stated on "
            "draws the search did not see",
        )
    return TuneSpace(
        params=params,
        population=dict(population),
        trials=_int(raw, "trials", 20, source, 1),
        metrics=tuple(metrics),
        window=window,
        t_final=None if t_final is None else float(t_final),
        sampler_seed=_int(raw, "sampler_seed", 0, source, 0),
        tuning_seed=tuning_seed,
        n_tuning=n_tuning,
        heldout_seed=heldout_seed,
        n_heldout=n_heldout,
        source=source,
        text=text,
    )


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"controller": {"gamma": {...}}}`` and ``{"controller.gamma": {...}}`` alike."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        # a table of tables is a level of keys; a table of values is a distribution
        if isinstance(v, Mapping) and v and all(isinstance(x, Mapping) for x in v.values()):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _get(config: Mapping[str, Any], key: str) -> Any:
    node: Any = config
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise KeyError(key)
        node = node[part]
    return node


def _nest(flat: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in flat.items():
        node = out
        *parents, last = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[last] = value
    return out


def _unread_reason(key: str, resolved: Mapping[str, Any], searched: set[str]) -> str | None:
    """Why the estimator of ``resolved`` never reads ``key`` (``None``: it does, or the space
    also searches the estimator's kind or switch)."""
    from ..control.config import ESTIMATOR_UNREAD

    prefix = "controller.estimator."
    if not key.startswith(prefix) or searched & {prefix + "kind", prefix + "enabled"}:
        return None
    est = resolved.get("controller", {}).get("estimator", {})
    rest = key[len(prefix) :]
    if not est.get("enabled", True) and rest not in ("enabled", "kind"):
        return "has no effect: the config's controller.estimator.enabled is false"
    kind = str(est.get("kind", "network"))
    unread = ESTIMATOR_UNREAD.get(kind, ())
    if any(rest == u or (u.endswith(".") and rest.startswith(u)) for u in unread):
        what = {
            "tde": "the time-delay estimate has no adaptation rate or network",
            "network": "the network's law (40) reads no time-delay estimate",
        }.get(kind, "")
        return (
            f"has no effect: the config's controller.estimator.kind is {kind!r} ({what}); "
            "set the kind in the config, or search it too (choice)"
        )
    return None


def _check_params(space: TuneSpace, resolved: Mapping[str, Any]) -> None:
    searched = {p.key for p in space.params}
    for p in space.params:
        where = f"params.{p.key}"
        try:
            value = _get(resolved, p.key)
        except KeyError:
            from ..control.config import MOVED, moved_to

            old = p.key.removeprefix("controller.")
            if p.key.startswith("controller.") and old in MOVED:
                raise _fail(space.source, where, moved_to(old, "controller.")) from None
            raise _fail(space.source, where, "not a key of the config") from None
        reason = _unread_reason(p.key, resolved, searched)
        if reason is not None:
            raise _fail(space.source, where, reason)
        if p.scale and not (isinstance(value, list) and value):
            raise _fail(
                space.source, f"{where}.scale", f"scales a list; the config's value is {value!r}"
            )
        if not p.scale and isinstance(value, list):
            raise _fail(
                space.source,
                where,
                "the config's value is a list: search a factor on it with scale = true",
            )
        if not p.scale and p.kind != "choice" and isinstance(value, bool):
            raise _fail(space.source, where, "a bool: search it with choice = [true, false]")
        if p.kind == "integers" and not isinstance(value, int):
            raise _fail(space.source, where, f"integers for a value of {value!r}")


def _untuned_draws(space: TuneSpace, resolved: Mapping[str, Any]) -> dict[str, Any] | None:
    """The draws that reproduce the config's values, if each lies in its distribution."""
    draws: dict[str, Any] = {}
    for p in space.params:
        value = 1.0 if p.scale else _get(resolved, p.key)
        if value is None or not p.contains(value):
            return None
        draws[p.key] = value
    return draws


def _overrides(space: TuneSpace, draws: Mapping[str, Any], resolved: Mapping[str, Any]) -> dict:
    return {p.key: p.apply(draws[p.key], _get(resolved, p.key)) for p in space.params}


def _applied(resolved: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """``resolved`` with the dotted ``overrides`` set."""
    cfg = copy.deepcopy(dict(resolved))
    for k, v in overrides.items():
        node = cfg
        *parents, last = k.split(".")
        for part in parents:
            node = node[part]
        node[last] = v
    return cfg


def _feasible(config: Mapping[str, Any]) -> str:
    """``""`` if the controller's gains pass Matignon's test and give a P, else why not."""
    from .setup import check_gains

    ctrl = config["controller"]
    if ctrl.get("kind", "synchronizing") not in ("synchronizing", "channels", "channel"):
        return ""
    try:
        fb = ctrl["feedback"]
        check_gains(fb["K"], fb["order"], fb.get("H", 1.0))
    except ValueError as exc:
        return str(exc)
    return ""


def _spec(
    config_path: Path,
    space: TuneSpace,
    variants: Mapping[str, Any],
    root_seed: int,
    n: int,
    name: str,
    comparisons: Sequence[Mapping[str, Any]] = (),
) -> dict[str, Any]:
    common: dict[str, Any] = {}
    if space.t_final is not None:
        common["run"] = {"t_final": space.t_final}
    spec: dict[str, Any] = {
        "name": name,
        "base": str(config_path.resolve()),
        "root_seed": root_seed,
        "metrics": list(space.metrics),
        "score": list(space.metrics),
        "common": common,
        "variants": dict(variants),
        "population": {"name": name, "n": n, **copy.deepcopy(dict(space.population))},
    }
    if space.window is not None:
        spec["window"] = list(space.window)
    # a lone variant is compared with itself (run once): the score is all a trial needs
    spec["comparisons"] = list(comparisons) or [{"a": "trial", "b": "trial"}]
    return spec


def _trial_id(overrides: Mapping[str, Any]) -> str:
    text = json.dumps(overrides, sort_keys=True, default=float)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _trial_seed(sampler_seed: int, position: int) -> int:
    """The sampler's seed for the study's trial at ``position`` (its finished trials before it)."""
    import numpy as np

    return int(np.random.SeedSequence((sampler_seed, position)).generate_state(1)[0])


def _optimize(
    optuna: Any, study: Any, objective: Callable[[Any], float], budget: int, sampler_seed: int
) -> None:
    """Run trials (Optuna's ask and tell) until ``budget`` of them are complete or pruned.

    Each trial is proposed by a TPE sampler made for it, seeded from ``(sampler_seed,
    position)``, where ``position`` counts the finished (complete or pruned) trials before it.
    TPE proposes from its random generator and the study's finished trials, which the storage
    keeps; one sampler seeded once for a whole call would restart its generator when a study
    resumes, and propose its first trials again. Seeded by position, a trial's proposal is a
    function of the seed, its place and the trials before it, which an interrupted study and an
    uninterrupted one share: the trial in flight when it stopped is failed (TPE ignores failed
    trials) and enqueued again with its values, which the sampler drew at the same place from
    the same history; its successors are then drawn as without the interruption.

    An interrupt (or any error) fails the trial in flight and is raised again, with no log of
    Optuna's (``study.optimize`` logs the interrupt's whole traceback); a larger budget on a
    rerun extends the same sequence of trials.
    """
    states = optuna.trial.TrialState
    done = (states.COMPLETE, states.PRUNED)
    while (position := len(study.get_trials(deepcopy=False, states=done))) < budget:
        study.sampler = optuna.samplers.TPESampler(seed=_trial_seed(sampler_seed, position))
        trial = study.ask()
        try:
            value = objective(trial)
        except optuna.TrialPruned:
            study.tell(trial, state=states.PRUNED)
            continue
        except BaseException:
            study.tell(trial, state=states.FAIL)
            raise
        study.tell(trial, value)


@contextmanager
def _executor(workers: int | None, scheduler: str | None) -> Iterator[Any]:
    """One executor for the whole study (a pool's workers compile their kernels once)."""
    from .pool import default_workers, local_pool

    if scheduler is not None:
        from .sweep.run import dask_executor

        ex, _, close = dask_executor(scheduler)
        try:
            yield ex
        finally:
            close()
        return
    with local_pool(workers or default_workers()) as ex:
        yield ex


@contextmanager
def _importable(folder: Path) -> Iterator[None]:
    """The config's folder on ``sys.path`` and ``PYTHONPATH`` (spawned workers import its
    ``module:attr`` systems too)."""
    old = os.environ.get("PYTHONPATH")
    entry = str(folder.resolve())
    os.environ["PYTHONPATH"] = entry if not old else f"{old}{os.pathsep}{entry}"
    added = entry not in sys.path
    if added:
        sys.path.append(entry)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = old
        if added and entry in sys.path:
            sys.path.remove(entry)


def _score(res: Any, variant: str) -> tuple[float, int]:
    """The compare score of ``variant`` (inf when a run failed) and its failed-run count."""
    rows = [r for r in res.variants if r["variant"] == variant]
    score = [r for r in rows if r["metric"] == "score"]
    if not score:  # no run of the variant finished ok: no metric, no score
        return math.inf, sum(1 for r in res.runs if r.get("variant") == variant)
    return float(score[0]["mean"]), int(score[0]["n_failed"])


def _check_stamp(path: Path, stamp: str, force: bool) -> None:
    """Refuse a folder whose study is of another config or space, or whose stamp is damaged
    (``force``: continue, the stamp rewritten)."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return
    except UnicodeDecodeError:
        text = ""
    if text == stamp or force:
        return
    try:
        old = json.loads(text)
        damaged = not (isinstance(old, dict) and {"config", "space"} <= set(old))
    except ValueError:
        damaged = True
    if damaged:
        raise StateDamaged(
            f"{path} is damaged (not the JSON record of a study's config and space); "
            "--force continues the study in its folder and rewrites it"
        )
    raise ConfigError(
        "holds a study of another config or space; use another --out, or --force to "
        "continue it (its finished trials are kept)",
        source=str(path.parent),
    )


_DB_SIDES = ("", "-journal", "-wal", "-shm")


def _check_study_db(path: Path, force: bool, tell: Callable[[str], None]) -> None:
    """Refuse a study database that SQLite cannot read; ``force`` starts it anew (only the
    database is removed: the trials' finished runs in ``trials/`` are reused)."""
    import sqlite3

    if not path.exists():
        return
    try:
        with contextlib.closing(sqlite3.connect(f"file:{path}?mode=ro", uri=True)) as con:
            con.execute("SELECT count(*) FROM sqlite_master").fetchone()
            ok = con.execute("PRAGMA quick_check").fetchone()[0] == "ok"
            why = "" if ok else "its integrity check fails"
    except sqlite3.DatabaseError as exc:
        why = str(exc)
    if not why:
        return
    if not force:
        raise StateDamaged(
            f"{path} is damaged ({why}); --force starts the study anew there (the finished "
            f"runs of its trials in {path.parent / 'trials'} are reused)"
        )
    for side in _DB_SIDES:
        with contextlib.suppress(FileNotFoundError):
            Path(f"{path}{side}").unlink()
    tell(f"tune: {path} was damaged ({why}); a new study is started")


def _storage_problem(exc: BaseException, db: Path) -> Exception | None:
    """What an error of the study's storage means: a damaged database, or the disk."""
    import errno
    import sqlite3

    chain: list[BaseException] = []
    node: BaseException | None = exc
    while node is not None and node not in chain:
        chain.append(node)
        node = node.__cause__ or node.__context__
    for err in chain:
        if not isinstance(err, sqlite3.Error) and "sqlalchemy" not in type(err).__module__:
            continue
        text = str(err).lower()
        if "not a database" in text or "malformed" in text:
            return StateDamaged(f"{db} is damaged ({err}); --force starts the study anew there")
        for words, code in (
            (("readonly", "read-only"), errno.EROFS),
            (("disk is full", "full"), errno.ENOSPC),
            (("unable to open", "permission"), errno.EACCES),
            (("disk i/o",), errno.EIO),
        ):
            if any(w in text for w in words):
                return OSError(code, os.strerror(code), str(db))
    return None


def run_tune(
    config: str | os.PathLike[str],
    space: str | os.PathLike[str] | Mapping[str, Any] | TuneSpace,
    out_dir: str | os.PathLike[str],
    *,
    trials: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    force: bool = False,
    say: Callable[[str], None] | None = None,
) -> TuneResult:
    """Search ``space`` on the tuning population, then compare on the held-out one.

    Parameters
    ----------
    config
        The experiment file to tune (e.g. the file ``fracsync setup`` wrote).
    space
        The space file (see the module's docstring) or its content, or a :class:`TuneSpace`.
    out_dir
        Output folder: ``study.db`` (Optuna's SQLite storage), ``trials/`` (each trial's
        runs), ``heldout/`` (the paired comparison), ``tuned.toml``, ``trials.csv``.
    trials
        The budget: trials in the study (finished ones count; default the space's).
    workers, scheduler
        The executor of the runs: a local pool of ``workers`` processes (default the usable
        CPUs), or the Dask scheduler at ``scheduler``.
    force
        Continue in a folder whose study was started with another config or space.
    say
        Called with a line after each trial and stage (``None``: silent).

    Raises
    ------
    ConfigError
        Bad input (file, key, expected), before any run.
    ImportError
        Optuna is not installed (``pip install 'fracsync[tune]'``).
    OSError
        The study cannot be written (a read-only or full disk, no permission), naming it.
    """
    from .store import TUNE, output_folder

    out = Path(out_dir)
    # one study per folder: its lock for the whole search (another tune is refused, exit 2)
    with output_folder(out, TUNE, force=force, what="fracsync tune"):
        try:
            return _tune(
                config,
                space,
                out,
                trials=trials,
                workers=workers,
                scheduler=scheduler,
                force=force,
                say=say,
            )
        except Exception as exc:
            problem = _storage_problem(exc, out / "study.db")
            if problem is None:
                raise
            raise problem from exc


def _tune(
    config: str | os.PathLike[str],
    space: str | os.PathLike[str] | Mapping[str, Any] | TuneSpace,
    out: Path,
    *,
    trials: int | None,
    workers: int | None,
    scheduler: str | None,
    force: bool,
    say: Callable[[str], None] | None,
) -> TuneResult:
    """:func:`run_tune` in its held folder ``out``."""
    from .._atomic import write_text_atomic
    from ._files import write_csv
    from .closedloop import load_toml, resolve_config
    from .compare import run_compare
    from .compare.reader import load_compare_spec

    optuna = _import_optuna()
    t0 = time.perf_counter()
    tell = say or (lambda line: None)
    cfg_path = Path(config)
    user = load_toml(cfg_path)
    resolved = resolve_config(user, source=str(cfg_path))
    sp = space if isinstance(space, TuneSpace) else load_space(space)
    budget = sp.trials if trials is None else int(trials)
    if budget < 1:
        raise ConfigError(f"expected an integer >= 1, got {trials!r}", source="--trials")
    _check_params(sp, resolved)
    # what defines the study: the config and the space; another one is refused
    stamp = json.dumps(
        {"config": cfg_path.read_text(encoding="utf-8"), "space": sp.text}, sort_keys=True
    )
    stamp_file = out / "study.json"
    _check_stamp(stamp_file, stamp, force)
    _check_study_db(out / "study.db", force, tell)
    write_text_atomic(stamp_file, stamp)

    with _importable(cfg_path.parent):
        # check every key of a trial at both ends of the space before running anything (an
        # end outside the Matignon region is pruned, not refused)
        for end in (0, -1):
            draws = {p.key: p.args[end] for p in sp.params}
            ov = _overrides(sp, draws, resolved)
            if _feasible(_applied(resolved, ov)):
                continue
            probe = _spec(cfg_path, sp, {"trial": _nest(ov)}, sp.tuning_seed, sp.n_tuning, "t")
            try:
                load_compare_spec(probe)
            except ConfigError as exc:
                side = "lower" if end == 0 else "upper"
                raise ConfigError(
                    f"a trial at the {side} end of the space is refused: {exc}",
                    source=sp.source,
                    key="params",
                ) from None
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        storage = f"sqlite:///{(out / 'study.db').resolve()}"
        study = optuna.create_study(
            study_name="fracsync-tune",
            storage=storage,
            direction="minimize",
            sampler=optuna.samplers.TPESampler(seed=sp.sampler_seed),
            load_if_exists=True,
        )
        states = optuna.trial.TrialState
        # a trial left running by a killed process is failed; a failed trial (killed, or
        # interrupted: Optuna fails the trial in flight on Ctrl-C) is enqueued again once with
        # its parameters, and finds its finished runs in its folder
        for tr in study.get_trials(deepcopy=False, states=(states.RUNNING,)):
            study._storage.set_trial_state_values(tr._trial_id, state=states.FAIL)
        requeued = set(study.user_attrs.get("requeued", []))
        for tr in study.get_trials(deepcopy=False, states=(states.FAIL,)):
            if tr.number not in requeued and tr.params:
                # the untuned trial stays the untuned one (the tuned file reports its score)
                attrs = {"untuned": True} if tr.user_attrs.get("untuned") else None
                study.enqueue_trial(tr.params, user_attrs=attrs, skip_if_exists=False)
                requeued.add(tr.number)
                tell(f"tune: trial {tr.number} was interrupted; enqueued again")
        study.set_user_attr("requeued", sorted(requeued))
        untuned = _untuned_draws(sp, resolved)
        if untuned is not None and not study.trials:
            study.enqueue_trial(untuned, user_attrs={"untuned": True})
        computed = [0]

        def done_count() -> int:
            return len(study.get_trials(deepcopy=False, states=(states.COMPLETE, states.PRUNED)))

        with _executor(workers, scheduler) as ex:

            def objective(trial: Any) -> float:
                draws = {p.key: p.suggest(trial) for p in sp.params}
                ov = _overrides(sp, draws, resolved)
                why = _feasible(_applied(resolved, ov))
                if why:
                    trial.set_user_attr("pruned", why)
                    tell(f"tune: trial {trial.number} pruned: {why}")
                    raise optuna.TrialPruned(why)
                tid = _trial_id(ov)
                trial.set_user_attr("dir", f"trials/{tid}")
                spec = _spec(
                    cfg_path, sp, {"trial": _nest(ov)}, sp.tuning_seed, sp.n_tuning, "tuning"
                )
                res = run_compare(
                    spec, out / "trials" / tid, executor=ex, progress=False, figures=False
                )
                computed[0] += res.n_executed
                score, failed = _score(res, "trial")
                trial.set_user_attr("failed_runs", failed)
                value = score if math.isfinite(score) else PENALTY
                best = min([value, *(t.value for t in study.best_trials)])
                tell(
                    f"tune: trial {trial.number} ({done_count() + 1}/{budget}) score "
                    f"{value:.4g} (best {best:.4g}) after {time.perf_counter() - t0:.1f} s"
                )
                return value

            _optimize(optuna, study, objective, budget, sp.sampler_seed)
            complete = study.get_trials(deepcopy=False, states=(states.COMPLETE,))
            if not complete:
                raise ConfigError(
                    "no trial finished (every one was pruned: the space lies outside the "
                    "Matignon region)",
                    source=sp.source,
                    key="params",
                )
            best_trial = min(complete, key=lambda t: t.value)
            best_ov = _overrides(sp, best_trial.params, resolved)
            untuned_trials = [t for t in complete if t.user_attrs.get("untuned")]
            untuned_score = untuned_trials[0].value if untuned_trials else math.nan
            tell(
                f"tune: best trial {best_trial.number} score {best_trial.value:.4g}; "
                f"held-out comparison on {sp.n_heldout} draws (root_seed {sp.heldout_seed})"
            )
            cmp_spec = _spec(
                cfg_path,
                sp,
                {"untuned": {}, "tuned": _nest(best_ov)},
                sp.heldout_seed,
                sp.n_heldout,
                "heldout",
                comparisons=[{"a": "untuned", "b": "tuned", "claim": "tuned vs untuned"}],
            )
            held = run_compare(
                cmp_spec, out / "heldout", executor=ex, progress=False, figures=False, force=True
            )
            computed[0] += held.n_executed
    rows = [r for r in held.rows if r["stratum"] == "all"]
    verdict = tuple(_verdict_line(r) for r in rows)
    if best_trial.value >= PENALTY:
        verdict = (
            "every trial had a failed or diverged run on the tuning draws: nothing was found "
            "that runs; the tuned values are not to be used",
            *verdict,
        )
    all_trials = study.get_trials(deepcopy=False)
    write_csv(
        out / "trials.csv",
        [
            {
                "number": t.number,
                "state": t.state.name,
                "value": t.value,
                **{f"param:{k}": v for k, v in t.params.items()},
                "dir": t.user_attrs.get("dir", ""),
                "note": t.user_attrs.get(
                    "pruned", "untuned" if t.user_attrs.get("untuned") else ""
                ),
            }
            for t in all_trials
        ],
        ["number", "state", "value", *(f"param:{p.key}" for p in sp.params), "dir", "note"],
    )
    n_complete = sum(t.state == states.COMPLETE for t in all_trials)
    n_pruned = sum(t.state == states.PRUNED for t in all_trials)
    n_failed = sum(t.state == states.FAIL for t in all_trials)
    n_penalised = sum(t.state == states.COMPLETE and t.value >= PENALTY for t in all_trials)
    seconds = time.perf_counter() - t0
    at_edge = edge_notes(sp, best_trial.params)
    for line in at_edge:
        tell(f"tune: note: {line}")
    result = TuneResult(
        out,
        best_ov,
        float(best_trial.value),
        float(untuned_score),
        n_complete,
        n_pruned,
        n_failed,
        computed[0],
        rows,
        verdict,
        out / "tuned.toml",
        seconds,
        n_penalised,
        at_edge,
    )
    from .config import with_module_dirs

    portable = with_module_dirs(user, str(cfg_path), out / "tuned.toml")  # runs from anywhere
    write_text_atomic(out / "tuned.toml", tuned_text(portable, cfg_path, sp, result, budget))
    return result


def _verdict_line(r: Mapping[str, Any]) -> str:
    d, lo, hi = (100 * r[k] for k in ("mean_rel_diff", "ci_low", "ci_high"))
    if r["verdict"] == "B better":
        word = "tuned better"
    elif r["verdict"] == "A better":
        word = "untuned better"
    else:
        word = "no difference shown"
    return (
        f"{r['metric']}: untuned {r['mean_a']:.4g}, tuned {r['mean_b']:.4g}, d = {d:+.1f} % "
        f"[{lo:+.1f}, {hi:+.1f}] (95 %), wins {r['wins_a']}/{r['wins_b']}, n = {r['n']}: {word}"
    )


def tuned_text(
    user: Mapping[str, Any], cfg_path: Path, sp: TuneSpace, res: TuneResult, budget: int
) -> str:
    """The tuned file: ``user`` with the chosen values, the study recorded in its header."""
    from .setup import toml_with_notes

    tuned = copy.deepcopy(dict(user))
    notes: dict[str, str] = {}
    for key, value in res.best.items():
        node = tuned
        *parents, last = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[last] = value
        notes[key] = "tuned (fracsync tune; the search is recorded above)"
    space_lines = [
        f"  {p.key}: {p.kind} {list(p.args)}"
        + (" (a factor on the file's list)" if p.scale else "")
        for p in sp.params
    ]
    pop = ", ".join(f"{k} {v}" for k, v in sp.population.items()) or "the file's initial state"
    header = [
        f"Tuned by `fracsync tune {cfg_path.name} --space {Path(sp.source).name}` from "
        f"{cfg_path.name} (its comments explain the untuned values).",
        "Search space (Optuna TPE, sampler seed " + f"{sp.sampler_seed}):",
        *space_lines,
        f"Budget: {budget} trials ({res.n_complete} complete, of which {res.n_penalised} with "
        f"a failed or diverged run, scored {PENALTY:g}; {res.n_pruned} pruned outside the "
        f"Matignon region; {res.n_failed} failed), {res.seconds:.0f} s in the last call.",
        f"Score: sum over {', '.join(sp.metrics)} of log10(mean over the draws)"
        + (f", window {list(sp.window)} s" if sp.window else "")
        + (f", runs of {sp.t_final:g} s" if sp.t_final else "")
        + ".",
        f"Tuning population: root_seed {sp.tuning_seed}, {sp.n_tuning} draws of {pop}.",
        f"Best tuning score {res.best_score:.4g}"
        + (
            f" (the untuned file: {res.untuned_score:.4g})"
            if math.isfinite(res.untuned_score)
            else ""
        )
        + ".",
        f"Held-out verdict (root_seed {sp.heldout_seed}, {sp.n_heldout} draws, paired, tuned "
        "vs untuned; d < 0: tuned smaller):",
        *(f"  {v}" for v in res.verdict),
        *(["At an edge of the search space:"] if res.at_edge else []),
        *(f"  {v}" for v in res.at_edge),
    ]
    return toml_with_notes(tuned, notes, header)
