r"""``fracsync setup``: a complete controller configuration for a plant of one's own, from data.

Given an experiment file (a master and a slave, ``fracsync run``'s format), :func:`derive_setup`
runs short probes of the loop and derives, by stated rules, the values the paper leaves to the
designer; :func:`write_setup` writes them as a TOML file in which every derived number carries
a comment saying where it came from.

The probes
    1. *Stabilised run*: the config's loop with only the linear part of eq. (6) (``f_hat``,
       ``u_c`` and ``u_p`` off: ``u = -K^T e + D^q y_n``) for ``cover_time`` seconds (one
       probe time by default), from the file's initial state and, given ``initial_states``,
       from drawn ones too. Its slave states are the inputs ``f_hat`` will see (synchronised,
       the slave follows the master), its master trajectory gives the plant's time scale.
    2. *Adaptation-rate probes* (the network's law; with ``estimator.kind = "tde"``, which has
       no rate, one probe of the derived loop instead): the full loop with the derived
       partitions on a geometric grid
       of ``gamma`` (ratio ``sqrt(10)``), from a rate whose one-sample loop gain is small
       upwards, until a probe diverges or its score stops improving; if the best is the first
       (lowest) rate, the grid goes on downwards until the score stops improving (by more
       than :data:`SCORE_TOL`), and the rule says so if the probes ran out first.
    3. *The judgement* (:func:`judge_setup`): the derived controller, and the same with its
       estimator off, from every start; the problems found (it does not synchronise, its
       estimator does not help) are :attr:`SetupResult.problems`, and ``fracsync setup``
       writes the file for inspection and exits with status 5.

The rules (each one is a function here, with its test)
    * Matignon: ``K`` must satisfy ``|arg(eig(A))| > q pi / 2`` and make ``A`` Hurwitz
      (eqs. 8, 37); a ``K`` that does not is refused (:func:`check_gains`).
    * MF partition of ``f_hat`` (:func:`partition_rule`): per input, the 1st to 99th
      percentile of the measured signal (:func:`input_ranges`, after the first tenth of a
      probe time; with drawn initial states, the union of every start's range); ``m`` centres
      (the config's count) evenly over it, spacing ``d = (hi - lo) / (m - 1)``; antecedent
      widths ``[d / 2, d]`` (the ratio of both shipped examples and the tutorial: centres 10
      apart, widths ``[5, 10]``); non-singleton input widths ``[max(d / 200, s), max(d / 40,
      3 s)]`` with ``s`` the measurement noise's standard deviation. One partition over the
      envelope of every input's range serves them all (``partition = "shared"``, the
      default), or each input gets its own row (``"per-input"``).
    * Horizon of the working predictor (:func:`horizon_rule`): ``T = min(T_err, T_plant)``,
      ``T_err = 1 / min |Re eig(A)|`` (the nominal error dynamics, eq. 7) and ``T_plant =
      min_j std(y_j) / std(dy_j / dt)`` (the master's fastest component's time scale);
      ``Np = max(1, round(T / dt))``.
    * Compensator (eq. 44): gain ``G = Max_up + Max_eps`` from the stated bounds; a smooth
      compensator gets the boundary layer ``w = 2 (P b)_n G dt^q / Gamma(1 + q)`` (a
      one-sample loop gain of 1/2 on ``s = e^T P b``, docs/compare.md).
    * Error scale of the printed ``psi`` (``predictor.printed.e_scale``): the largest steady
      ``max |e_i|`` of the chosen adaptation probe (the working predictor scales itself from
      ``G`` and ``K``).
    * Adaptation rate (:func:`gamma_rule`): the probe with the smallest score
      ``sum_i log10(steady RMS e_i)`` (the tuning score of ``fracsync compare``), halved: the
      best rate of a short probe sits near the sampled loop's stability limit (see the
      tutorial's table), and half of it keeps a margin for other initial states.

(Over 500 lines, kept whole: each rule is a small function beside the probe that
feeds it, and the written file's comments are generated next to the values they explain.)
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ConfigError, SimulationDiverged, SimulationError
from .._validation import is_int
from ..control.config import MOVED, moved_to
from ..control.design import compensator_gain, fractional_step

__all__ = [
    "COVER_FACTOR",
    "Derived",
    "SetupResult",
    "check_gains",
    "derive_setup",
    "gamma_rule",
    "horizon_rule",
    "input_ranges",
    "partition_rule",
    "plant_time_scale",
    "setup_text",
    "surface_weight_rule",
    "toml_with_notes",
    "write_setup",
]

#: ``controller.kind`` values setup knows how to configure.
_KINDS = ("synchronizing", "channels", "channel")


@dataclass(frozen=True)
class Derived:
    """One derived value: its dotted key, the value and the rule that gave it."""

    key: str
    value: Any
    rule: str


@dataclass(frozen=True)
class SetupResult:
    """What :func:`derive_setup` found.

    Attributes
    ----------
    user
        The experiment file's content with the derived values set (what :func:`write_setup`
        writes; runnable by ``fracsync run``).
    derived
        Every derived value with its rule, in the order written.
    signals
        What the probes measured: per-input percentile ranges, the plant's time scale, the
        adaptation probes ``(gamma, score)``.
    source
        The file it came from.
    problems
        Why the derived controller is not worth using, if it is not (:func:`judge_setup`):
        it does not synchronise, or its estimator does not help. Empty when it passes.
    """

    user: dict[str, Any]
    derived: tuple[Derived, ...]
    signals: Mapping[str, Any] = field(default_factory=dict)
    source: str = "<config>"
    problems: tuple[str, ...] = ()

    def value(self, key: str) -> Any:
        """The derived value of ``key`` (``KeyError`` if it was not derived)."""
        for d in self.derived:
            if d.key == key:
                return d.value
        raise KeyError(key)


# --------------------------------------------------------------------------------------------
# the rules


def check_gains(K: Sequence[float], order: float, H: Any = 1.0) -> tuple[float, float]:
    """Matignon's condition and a positive definite ``P`` for ``K`` (eqs. 8, 37).

    Returns ``(margin, (P b)_n)``: the Matignon margin in radians and the last entry of
    ``P b``. Raises ``ValueError`` (naming the eigenvalue) when the gain is not admissible.
    """
    from ..control import companion_matrix, input_vector, lyapunov_P
    from ..control.design import check_matignon

    A = companion_matrix(list(K))
    margin = check_matignon(A, order, name="K")
    Hm = np.asarray(H, dtype=float)
    P = lyapunov_P(A, float(Hm) if Hm.ndim == 0 else Hm)
    Pb = P @ input_vector(len(K))
    return margin, float(Pb[-1])


def surface_weight_rule(K: Sequence[float], tol: float = 1e-4) -> tuple[list[list[float]], float]:
    """``(H, h)``: the Lyapunov weight ``H = diag(h, 1, ..., 1)`` of a chain's gains ``K``.

    With the error's memory (a Caputo ``e_{i+1} = D^q e_i`` keeps the initial error's slow
    tail) the compensator, which holds ``s = e^T P b`` at 0, sets the steady ratio of the
    errors through the direction of ``P b``; no positive definite ``P`` gives a steeper surface
    than the nominal dynamics' own, and ``H = diag(h, 1, ..., 1)`` approaches its limit as
    ``h`` grows (docs/method.md, "The weight H"). ``h`` is the smallest power of 10 (from 1) at
    which ten times more turns ``P b`` by less than ``tol`` (relative): 1e6 for Example 1's
    ``K = [900, 30]`` (what example1.toml ships), 1e7 for ``K = [1000, 300, 30]``.
    """
    from ..control import companion_matrix, input_vector, lyapunov_P

    n = len(K)
    A = companion_matrix(list(K))
    b = input_vector(n)

    def direction(h: float) -> np.ndarray:
        H = np.eye(n)
        H[0, 0] = h
        v = lyapunov_P(A, H) @ b
        return v / np.linalg.norm(v)

    h = 1.0
    d = direction(h)
    for _ in range(15):  # up to 1e15
        d_next = direction(10.0 * h)
        if float(np.linalg.norm(d_next - d)) < tol:
            break
        h, d = 10.0 * h, d_next
    H = np.eye(n)
    H[0, 0] = h
    return H.tolist(), h


#: The stabilised probe runs this many times as long as the adaptation-rate probes. One: a
#: longer probe (8 was measured) narrowed the delayed Lorenz master's ranges, which settles
#: on an equilibrium, and did not help the tutorial's plant (docs/own_plant.md); other
#: initial states (``initial_states``) are what widens the coverage.
COVER_FACTOR = 1.0


def input_ranges(
    runs: Sequence[tuple[np.ndarray, np.ndarray]], t_from: float, t_to: float
) -> tuple[list[float], list[float]]:
    """Per input, the union over ``runs`` of its 1st-99th percentile range in a time window.

    ``runs`` are ``(t, x)`` pairs (``x`` one column per input); each run's percentiles are
    taken over its samples with ``t_from <= t <= t_to``, and the lowest low and the highest
    high kept, so a run from another initial state can only widen the range.

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 101)
    >>> input_ranges([(t, np.column_stack([t, -t]))], 0.0, 1.0)
    ([0.01, -0.99], [0.99, -0.01])
    """
    lows: list[float] = []
    highs: list[float] = []
    for t, x in runs:
        t = np.asarray(t, dtype=float)
        x = np.asarray(x, dtype=float).reshape(len(t), -1)
        sel = x[(t >= t_from) & (t <= t_to)]
        if len(sel) == 0:
            raise ValueError(f"no sample in [{t_from}, {t_to}]")
        lo = [float(np.percentile(sel[:, k], 1.0)) for k in range(sel.shape[1])]
        hi = [float(np.percentile(sel[:, k], 99.0)) for k in range(sel.shape[1])]
        lows = lo if not lows else [min(a, b) for a, b in zip(lows, lo, strict=True)]
        highs = hi if not highs else [max(a, b) for a, b in zip(highs, hi, strict=True)]
    if not lows:
        raise ValueError("no run given")
    return lows, highs


def partition_rule(
    lo: float, hi: float, n_mf: int, noise: float = 0.0
) -> tuple[tuple[float, ...], tuple[float, float], tuple[float, float]]:
    """MF centres, antecedent widths and input widths covering ``[lo, hi]``.

    ``n_mf`` centres evenly over ``[lo, hi]`` (spacing ``d``; one MF sits at the middle),
    widths ``[d / 2, d]``, input widths ``[max(d / 200, noise), max(d / 40, 3 noise)]``.
    A degenerate range (``hi - lo`` below ``1e-9 max(1, |lo|, |hi|)``) is widened to
    ``+-1`` around its middle.

    Examples
    --------
    >>> partition_rule(-10.0, 10.0, 3)
    ((-10.0, 0.0, 10.0), (5.0, 10.0), (0.05, 0.25))
    """
    if isinstance(n_mf, bool) or not isinstance(n_mf, int) or n_mf < 2:
        raise ValueError(f"n_mf must be an integer >= 2, got {n_mf!r}")
    lo, hi = float(lo), float(hi)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ValueError(f"expected a finite range lo <= hi, got [{lo}, {hi}]")
    if hi - lo <= 1e-9 * max(1.0, abs(lo), abs(hi)):
        mid = 0.5 * (lo + hi)
        lo, hi = mid - 1.0, mid + 1.0
    d = (hi - lo) / (n_mf - 1)
    centres = tuple(float(v) for v in np.linspace(lo, hi, n_mf))
    s = max(0.0, float(noise))
    return centres, (0.5 * d, d), (max(d / 200.0, s), max(d / 40.0, 3.0 * s))


def plant_time_scale(t: np.ndarray, y: np.ndarray) -> float:
    """``min_j std(y_j) / std(dy_j / dt)``: the time scale of the fastest moving component.

    Components that do not move (``std(y_j)`` below ``1e-9 max(1, max |y_j|)``) are ignored;
    ``inf`` if none moves.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float).reshape(len(t), -1)
    dy = np.asarray(np.gradient(y, t, axis=0))
    out = math.inf
    for j in range(y.shape[1]):
        sy, sd = float(np.std(y[:, j])), float(np.std(dy[:, j]))
        if sy > 1e-9 * max(1.0, float(np.max(np.abs(y[:, j])))) and sd > 0.0:
            out = min(out, sy / sd)
    return out


def horizon_rule(K: Sequence[float], t_plant: float, dt: float) -> tuple[float, int, float]:
    """``(T, Np, T_err)``: ``T = min(T_err, t_plant)``, ``T_err = 1 / min |Re eig(A)|``,
    ``Np = max(1, round(T / dt))``."""
    from ..control import companion_matrix

    eig = np.linalg.eigvals(companion_matrix(list(K)))
    t_err = 1.0 / float(np.min(np.abs(eig.real)))
    T = min(t_err, float(t_plant))
    return T, max(1, round(T / dt)), t_err


def gamma_rule(probes: Sequence[tuple[float, float]]) -> tuple[float, float]:
    """``(gamma, best)``: half of the rate ``best`` whose probe scored lowest (finite scores).

    ``probes`` are ``(gamma, score)`` pairs; a diverged probe has score ``inf``. Raises
    ``ValueError`` if no probe has a finite score.
    """
    finite = [(s, g) for g, s in probes if math.isfinite(s)]
    if not finite:
        raise ValueError("no adaptation-rate probe stayed finite")
    best = min(finite)[1]
    return 0.5 * best, best


# --------------------------------------------------------------------------------------------
# the probes


def _score(res: Any, settle: float, n_err: int) -> tuple[float, list[float]]:
    m = res.metrics(settle_time=settle)
    rms = [float(m[f"steady_rms_e{i + 1}"]) for i in range(n_err)]
    if not all(math.isfinite(v) and v > 0 for v in rms):
        return math.inf, rms
    return float(sum(math.log10(v) for v in rms)), rms


def _probe(
    resolved: Mapping[str, Any], controller: Mapping[str, Any], t_probe: float, source: str
) -> Any:
    from .closedloop import run_closed_loop
    from .registry import merge_config

    cfg = copy.deepcopy(dict(resolved))
    cfg["run"] = {**cfg["run"], "t_final": t_probe, "memory": "fast"}
    fast = {"estimator": {"memory": "fast"}}
    cfg["controller"] = merge_config(merge_config(cfg["controller"], controller), fast)
    return run_closed_loop(cfg, source=source)


def _drawn_starts(
    resolved: Mapping[str, Any], initial_states: Mapping[str, Any], source: str
) -> list[tuple[str, dict[str, Any]]]:
    """The configs of the drawn initial states (``derive_setup``'s ``initial_states``)."""
    from .closedloop import resolve_config
    from .compare.population import PopulationReader
    from .compare.spec import draw_population
    from .registry import set_path

    where = str(initial_states.get("source", "<initial states>"))
    reader = PopulationReader()
    reader.source = where
    seed, n = initial_states.get("root_seed"), initial_states.get("n")
    if not is_int(seed) or seed < 0:
        raise ConfigError(f"expected an integer >= 0, got {seed!r}", source=where, key="root_seed")
    if not is_int(n) or n < 1:
        raise ConfigError(f"expected an integer >= 1, got {n!r}", source=where, key="n")
    table = initial_states.get("population")
    if not isinstance(table, Mapping) or not table:
        raise ConfigError("expected a table of drawn values", source=where, key="population")
    _, params, grid, _ = reader.population({**dict(table), "n": n}, resolved, True)
    if grid:
        raise ConfigError(
            "setup draws initial states; a grid is not used", source=where, key="population.grid"
        )
    out = []
    for j in range(int(n)):
        cfg = copy.deepcopy(dict(resolved))
        for path, value in draw_population(params, int(seed), j).items():
            set_path(cfg, path, value)
        out.append((f"draw {j}", resolve_config(cfg, source=source)))
    return out


def _noise_level(run: Mapping[str, Any]) -> float:
    noise = np.atleast_1d(np.asarray(run.get("noise", 0.0), dtype=float))
    return float(np.max(noise)) if noise.size else 0.0


def derive_setup(
    config: str | Path | Mapping[str, Any],
    *,
    source: str | None = None,
    probe_time: float | None = None,
    cover_time: float | None = None,
    initial_states: Mapping[str, Any] | None = None,
    partition: str = "shared",
    max_probes: int = 14,
    keep: Sequence[str] = (),
    progress: Callable[[str], None] | None = None,
) -> SetupResult:
    """Derive a controller configuration for the master and slave of ``config``.

    Parameters
    ----------
    config
        An experiment file (``fracsync run``'s format) or its content as a mapping.
    source
        The file name used in messages and for ``module:attr`` imports (default: ``config``
        when it is a path).
    probe_time
        Horizon of each adaptation-rate probe in seconds (default ``min(run.t_final, 2)``).
    cover_time
        Horizon of the stabilised probe whose signals give the partitions (default
        ``COVER_FACTOR * probe_time``, the probe time; at least that). A longer one is cheap
        (no network) and helps a master whose attractor one short passage misses.
    initial_states
        More initial states for the stabilised probe: ``{"population": table, "root_seed":
        int, "n": int, "source": str}``, the ``[population]`` table of a compare spec or tune
        space (drawn as ``fracsync compare`` draws) with the *tuning* seed and size (never the
        held-out ones). The partitions then cover the states the loop meets from all of
        them (a Lorenz master, for one, settles on either wing by its initial state). The
        adaptation-rate probes still run from the file's own state.
    partition
        ``"shared"`` (default): one partition over the envelope of every input's range;
        ``"per-input"``: each input of ``f_hat`` gets its own MFs over its own measured range
        (rows of ``estimator.network.centers``, ``sigma``, ``input_sigma``). Neither is
        better on every plant (docs/own_plant.md: per input halves Example 1's steady errors
        and quadruples the Lorenz/Rossler pair's).
    max_probes
        Most adaptation-rate probes.
    keep
        Dotted keys (``"controller.estimator.gamma"``, ...) whose value in ``config`` is kept
        instead of derived.
    progress
        Called with a line of text after each probe (``None``: silent).

    Returns
    -------
    SetupResult

    Raises
    ------
    ConfigError
        For a malformed file, a controller kind setup does not configure, gains that fail
        Matignon's condition, or a stabilised probe that diverges (the gain is too small).
    """
    from .closedloop import load_toml, resolve_config
    from .config import explain_base_value
    from .registry import iter_leaves, lookup_default, merge_config, set_path

    if isinstance(config, (str, Path)):
        src = str(config) if source is None else source
        user = load_toml(config)
    else:
        src = "<config>" if source is None else source
        user = copy.deepcopy(dict(config))
    try:
        resolved = resolve_config(user, source=src)
    except ConfigError as exc:
        raise explain_base_value(exc, user) from None
    ctrl = resolved["controller"]
    say = progress or (lambda line: None)
    if partition not in ("per-input", "shared"):
        raise ConfigError(
            f"expected 'per-input' or 'shared', got {partition!r}", source="--partition"
        )
    keep = tuple(keep)
    valid_keep = {f"controller.{k}" for k, _ in iter_leaves(ctrl)}
    for k in keep:
        if k not in valid_keep:
            old = k.removeprefix("controller.")
            hint = f"; {moved_to(old, 'controller.')}" if old in MOVED else ""
            raise ConfigError(
                f"expected a key of [controller] to keep (e.g. controller.estimator.gamma){hint}",
                source="--keep",
                key=k,
            )
    kind = ctrl.get("kind", "synchronizing")
    if kind not in _KINDS:
        raise ConfigError(
            f"setup configures the law (6); expected one of {', '.join(map(repr, _KINDS))}, "
            f"got {kind!r}",
            source=src,
            key="controller.kind",
        )
    if resolved.get("reference", {}).get("kind", "master") != "master":
        raise ConfigError(
            "setup derives from a master's signals; expected kind = 'master'",
            source=src,
            key="reference.kind",
        )
    run = resolved["run"]
    dt = float(run["dt"])
    fb = ctrl["feedback"]
    q = float(fb["order"])
    K = [float(k) for k in fb["K"]]
    n = len(K)
    H = fb.get("H", 1.0)
    h_note = None
    if np.ndim(H) == 2 and np.shape(H) != (n, n):  # a matrix for another number of states
        given_fb = dict(dict(user.get("controller", {}) or {}).get("feedback", {}) or {})
        if "H" in given_fb:
            raise ConfigError(
                f"must have shape ({n}, {n}) to match the {n} gains of controller.feedback.K, "
                f"got {np.shape(H)}",
                source=src,
                key="controller.feedback.H",
            )
        base = user.get("experiment", "example1")
        shape = np.shape(H)
        H, h = surface_weight_rule(K)
        fb["H"] = H  # the probes below run with it
        h_note = (
            f"diag({h:.0e}, 1, ...): the smallest power of 10 at which ten times more turns "
            f"P b by less than 1e-4, so that s = e^T P b nears the surface of the nominal error "
            f"dynamics (eq. 37 asks only for a positive definite H; docs/method.md, 'The "
            f"weight H'); the base experiment {base}'s H is {shape}, made for {shape[0]} "
            f"states, and this plant has {n}"
        )
    try:
        margin, Pb_n = check_gains(K, q, H)
    except ValueError as exc:  # Lyapunov's H, or Matignon's K
        key = "controller.feedback.H" if str(exc).startswith("H") else "controller.feedback.K"
        raise ConfigError(str(exc), source=src, key=key) from None
    t_probe = float(probe_time) if probe_time is not None else min(float(run["t_final"]), 2.0)
    if not (math.isfinite(t_probe) and t_probe >= 20 * dt):
        raise ConfigError(
            f"expected a probe of at least 20 samples ({20 * dt:g} s), got {t_probe!r}",
            source="--probe-time",
        )
    settle = 0.5 * t_probe
    derived: list[Derived] = []

    given = dict(user.get("controller", {}))
    given_gain = dict(given.get("compensator", {}) or {}).get("gain")

    def put(key: str, value: Any, rule: str) -> None:
        name = key.split(".", 1)[1]
        if key in keep:
            value = lookup_default(ctrl, name)
            rule = "kept from the input file (--keep)"
            if value is None:  # unset: the library's rule applies, nothing to write
                return
        elif name == "compensator.gain" and given_gain is not None:
            value, rule = given_gain, "set in the input file (it replaces eq. 44's gain)"
        derived.append(Derived(key, value, rule))

    if h_note is not None:
        derived.append(Derived("controller.feedback.H", H, h_note))
    derived.append(
        Derived(
            "controller.feedback.K",
            K,
            f"from the input file; Matignon's condition holds with a margin of {margin:.3g} rad "
            f"(|arg eig(A)| > q pi/2, q = {q:g}) and A is Hurwitz, (P b)_n = {Pb_n:.4g} (eq. 37)",
        )
    )

    # 1. the stabilised probe: u = -K^T e + D^q y_n, over cover_time, from every start
    t_cover = COVER_FACTOR * t_probe if cover_time is None else float(cover_time)
    if not (math.isfinite(t_cover) and t_cover >= t_probe):
        raise ConfigError(
            f"expected a stabilised probe at least as long as the others ({t_probe:g} s), "
            f"got {cover_time!r}",
            source="--cover-time",
        )
    starts = [("the file's initial state", resolved)]
    drawn = dict(initial_states or {})
    if initial_states is not None:
        starts += _drawn_starts(resolved, drawn, src)
    off = {"enabled": False}
    linear = {"estimator": off, "compensator": off, "predictor": off}
    runs = []
    for what, start in starts:
        try:
            lin = _probe(start, linear, t_cover, src)
        except (SimulationDiverged, SimulationError) as exc:
            raise ConfigError(
                f"the stabilised probe (u = -K^T e + D^q y_n, {t_cover:g} s) from {what} "
                f"failed: {exc}; a larger K may be needed",
                source=src,
                key="controller.feedback.K",
            ) from None
        say(f"setup: stabilised probe ({t_cover:g} s) from {what} done")
        runs.append((np.asarray(lin.t), np.asarray(lin.x), np.asarray(lin.y)))
    t = runs[0][0]
    traces = [(r[0], r[1]) for r in runs]
    lows, highs = input_ranges(traces, 0.1 * t_probe, t_cover)
    lo, hi = min(lows), max(highs)
    alone = ""
    if len(runs) > 1 or t_cover > t_probe:  # say what the file's state alone would give
        short = input_ranges(traces[:1], 0.1 * t_probe, t_probe)
        alone = (
            f"; the file's state over its first {t_probe:g} s alone gave "
            f"[{min(short[0]):.4g}, {max(short[1]):.4g}]"
        )
    n_starts = len(runs)
    start_text = (
        "the file's initial state"
        if n_starts == 1
        else f"{n_starts} initial states (the file's and {n_starts - 1} drawn from "
        f"{drawn.get('source', 'a population')}, root seed {drawn.get('root_seed')})"
    )
    noise = _noise_level(run)
    given_centres = ctrl["estimator"]["network"]["centers"]
    n_mf = int(np.shape(given_centres)[-1])  # MFs per input (one list, or a row per input)
    pairs = enumerate(zip(lows, highs, strict=True))
    ranges = ", ".join(f"x{j + 1} [{a:.3g}, {b:.3g}]" for j, (a, b) in pairs)
    where = (
        f"in the stabilised probe over [{0.1 * t_probe:g}, {t_cover:g}] s from {start_text} "
        f"({ranges}{alone})"
    )
    if partition == "per-input":
        parts = [partition_rule(a, b, n_mf, noise) for a, b in zip(lows, highs, strict=True)]
        spacings = [(p[0][-1] - p[0][0]) / (n_mf - 1) for p in parts]
        put(
            "controller.estimator.network.centers",
            [[round(c, 6) for c in p[0]] for p in parts],
            f"per input (a row each), {n_mf} centres evenly over its 1st-99th percentiles {where}",
        )
        put(
            "controller.estimator.network.sigma",
            [[round(v, 6) for v in p[1]] for p in parts],
            "per input [d/2, d], d = "
            + ", ".join(f"{v:.4g}" for v in spacings)
            + " the spacing of "
            "its centres",
        )
        put(
            "controller.estimator.network.input_sigma",
            [[round(v, 6) for v in p[2]] for p in parts],
            f"per input [max(d/200, s), max(d/40, 3 s)], s = {noise:g} the measurement noise "
            "(run.noise)",
        )
    else:
        centres, sigma, in_sigma = partition_rule(lo, hi, n_mf, noise)
        put(
            "controller.estimator.network.centers",
            [round(c, 6) for c in centres],
            f"{n_mf} centres evenly over [{lo:.4g}, {hi:.4g}], the envelope of the inputs' "
            f"1st-99th percentiles {where}; one partition serves every input",
        )
        spacing = (centres[-1] - centres[0]) / (n_mf - 1)
        put(
            "controller.estimator.network.sigma",
            [round(v, 6) for v in sigma],
            f"[d/2, d], d = {spacing:.4g} the spacing of the centres",
        )
        put(
            "controller.estimator.network.input_sigma",
            [round(v, 6) for v in in_sigma],
            f"[max(d/200, s), max(d/40, 3 s)], s = {noise:g} the measurement noise (run.noise)",
        )
    t_plant = plant_time_scale(t, runs[0][2])
    T, Np, t_err = horizon_rule(K, t_plant, dt)
    put(
        "controller.predictor.working.time_constant",
        round(T, 9),
        f"min(T_err, T_plant): T_err = 1/min|Re eig(A)| = {t_err:.4g} s, T_plant = "
        f"min_j std(y_j)/std(dy_j/dt) = {t_plant:.4g} s (master, stabilised probe)",
    )
    put("controller.predictor.working.Np", Np, f"max(1, round(T / dt)), dt = {dt:g} s")
    max_up = float(ctrl["predictor"]["max_up"])
    max_eps = float(ctrl["compensator"]["max_eps"])
    G = compensator_gain(max_up, max_eps)
    put(
        "controller.compensator.gain",
        G,
        f"eq. (44): Max_up + Max_eps = predictor.max_up + compensator.max_eps = {max_up:g} + "
        f"{max_eps:g}",
    )
    c = fractional_step(q, dt)
    if ctrl["compensator"].get("kind", "sign") != "sign":
        from ..control import boundary_layer

        w = boundary_layer(Pb_n, G, q, dt)
        put(
            "controller.compensator.width",
            float(f"{w:.6g}"),
            "w = 2 (P b)_n G dt^q / Gamma(1 + q): a one-sample loop gain of 1/2 on e^T P b",
        )

    # 2. the adaptation-rate probes (the network's law only: a time-delay estimate has no rate)
    derived_ctrl: dict[str, Any] = {}
    for d in derived:
        set_path(derived_ctrl, d.key.split(".", 1)[1], d.value)
    n_err = len(K) if kind == "synchronizing" else (1 if kind == "channel" else len(lows))
    est = ctrl.get("estimator", {})
    if est.get("enabled", True) and est.get("kind", "network") == "tde":
        # the time-delay estimate has no adaptation rate: one probe of the derived loop
        score, best_rms = _probe_derived(resolved, derived_ctrl, t_probe, settle, n_err, src)
        say(f"setup: probe of the derived loop (time-delay estimate): score {score:.3f}")
        chosen: dict[str, Any] = derived_ctrl
        found: dict[str, Any] = {"probes": [], "probe_score": score}
        scale_of = "the derived loop's probe (the time-delay estimate)"
    else:
        # start where the one-sample loop gain gamma (P b)_n c^2 of the law (40) is 1e-3 (the
        # shipped examples' rates lie at 0.05 to 4 of it)
        g0 = 1e-3 / (Pb_n * c * c)
        g0 = 10.0 ** (math.floor(2.0 * math.log10(g0)) / 2.0)  # on the grid 10^(j/2)
        probes: list[tuple[float, float]] = []
        rms_of: dict[float, list[float]] = {}

        def probe_rate(g: float) -> tuple[float, list[float]]:
            try:
                rate = {"estimator": {"gamma": g}}
                res = _probe(resolved, merge_config(derived_ctrl, rate), t_probe, src)
                return _score(res, settle, n_err)
            except SimulationDiverged:
                return math.inf, []

        worse = 0
        for j in range(max_probes):
            g = float(f"{g0 * 10.0 ** (j / 2.0):.3g}")
            score, rms = probe_rate(g)
            probes.append((g, score))
            rms_of[g] = rms
            say(f"setup: adaptation probe gamma = {g:.3g}: score {score:.3f}")
            if not math.isfinite(score):
                break
            if len(probes) > 1 and score >= min(s for _, s in probes[:-1]):
                worse += 1
                if worse >= 2:
                    break
            else:
                worse = 0
        # the best at the lowest rate tried: a smaller one may be better still, so go on down
        edge = ""
        if math.isfinite(probes[0][1]) and probes[0][1] <= min(sc for _, sc in probes):
            worse, stopped = 0, False
            for j in range(1, max_probes + 1):
                g = float(f"{g0 * 10.0 ** (-j / 2.0):.3g}")
                score, rms = probe_rate(g)
                say(f"setup: adaptation probe gamma = {g:.3g} (below the first): score {score:.3f}")
                best_before = min(sc for _, sc in probes)
                probes.insert(0, (g, score))
                rms_of[g] = rms
                if not (score < best_before - SCORE_TOL):  # no better by more than round-off
                    worse += 1
                    if worse >= 2:
                        stopped = True
                        break
                else:
                    worse = 0
            if not stopped:
                edge = (
                    f" (the lowest rate probed: smaller ones were not tried, {max_probes} probes)"
                )
                say(f"setup: note: the best adaptation rate is the lowest probed{edge}")
        try:
            gamma, best = gamma_rule(probes)
        except ValueError:
            raise ConfigError(
                f"every adaptation-rate probe diverged (gamma from {probes[0][0]:.3g})",
                source=src,
                key="controller.estimator.gamma",
            ) from None
        grid = ", ".join(
            f"{g:.3g}: {s:.2f}" if math.isfinite(s) else f"{g:.3g}: diverged" for g, s in probes
        )
        put(
            "controller.estimator.gamma",
            float(f"{gamma:.3g}"),
            f"half of the best rate {best:.3g}{edge} of the probes (gamma: sum_i log10 steady "
            f"RMS e_i over [{settle:g}, {t_probe:g}] s) {grid}",
        )
        best_rms = rms_of[best]
        chosen = merge_config(derived_ctrl, {"estimator": {"gamma": float(f"{gamma:.3g}")}})
        found = {"probes": probes}
        scale_of = f"the best probe (gamma = {best:.3g})"
    e_scale = max(3.0 * max(best_rms), 1e-6)
    put(
        "controller.predictor.printed.e_scale",
        float(f"{e_scale:.3g}"),
        f"3 x the largest steady RMS e_i of {scale_of}; used by the printed psi only (the "
        "working psi scales itself from the compensator's gain and K)",
    )
    out_user = copy.deepcopy(dict(user))
    table = out_user.setdefault("controller", {})
    for d in derived:
        set_path(table, d.key.split(".", 1)[1], d.value)
    judged, problems = judge_setup(
        [cfg for _, cfg in starts], chosen, t_probe, settle, n_err, [r[2] for r in runs], src
    )
    for line in judged["notes"]:
        say(f"setup: note: {line}")
    for line in problems:
        say(f"setup: {line}")
    signals = {
        "judged": judged,
        "input_ranges": list(zip(lows, highs, strict=True)),
        "envelope": (lo, hi),
        "t_plant": t_plant,
        "t_err": t_err,
        "probe_time": t_probe,
        "cover_time": t_cover,
        "starts": n_starts,
        "partition": partition,
        **found,
    }
    return SetupResult(out_user, tuple(derived), signals, src, tuple(problems))


def _probe_derived(
    resolved: Mapping[str, Any],
    controller: Mapping[str, Any],
    t_probe: float,
    settle: float,
    n_err: int,
    src: str,
) -> tuple[float, list[float]]:
    """``(score, steady RMS e_i)`` of one probe of the derived loop; a diverged probe is a
    :class:`ConfigError` on ``controller.estimator.kind`` (nothing to tune it by)."""
    try:
        score, rms = _score(_probe(resolved, controller, t_probe, src), settle, n_err)
    except SimulationDiverged:
        score, rms = math.inf, []
    if not math.isfinite(score):
        raise ConfigError(
            f"the derived loop with the time-delay estimate diverged in a {t_probe:g} s probe "
            "(it needs |1 - b / b0| < 1 for the plant's input gain b and "
            "controller.estimator.tde.input_gain b0; kind = 'network' learns f instead)",
            source=src,
            key="controller.estimator.kind",
        )
    return score, rms


#: Scores (sums of log10 RMS errors) closer than this are no improvement (about 2 %).
SCORE_TOL = 0.01

#: A derived controller synchronises when every steady RMS error is below this share of the
#: spread (standard deviation) of the master's component it tracks.
SYNC_SHARE = 0.1


def judge_setup(
    starts: Sequence[Mapping[str, Any]],
    controller: Mapping[str, Any],
    t_probe: float,
    settle: float,
    n_err: int,
    masters: Sequence[Any],
    source: str,
) -> tuple[dict[str, Any], list[str]]:
    """Score the derived controller, and the same with its estimator off, from every start.

    Returns what was measured (per start the score ``sum_i log10 steady RMS e_i`` of both and
    the steady RMS errors) and the problems found: the derived controller does not synchronise
    (a steady RMS ``e_i`` of :data:`SYNC_SHARE` or more of the larger of the spread of the
    master's component and the initial error, or a diverged run) or its estimator does not
    help (the estimator off scores
    lower, mean over the starts). ``masters`` are the master's trajectories of the stabilised
    probe, one per start.
    """
    from .registry import merge_config

    off = merge_config(controller, {"estimator": {"enabled": False}})
    rows: list[dict[str, Any]] = []
    problems: list[str] = []
    e0: Any = None
    for k, cfg in enumerate(starts):
        row: dict[str, Any] = {}
        for name, ctrl in (("derived", controller), ("estimator_off", off)):
            try:
                res = _probe(cfg, ctrl, t_probe, source)
                score, rms = _score(res, settle, n_err)
                e0 = np.abs(np.asarray(res.e[0], dtype=float))
            except SimulationDiverged:
                score, rms = math.inf, []
            row[name] = {"score": score, "steady_rms": rms}
        rows.append(row)
        spread = np.std(np.asarray(masters[k], dtype=float), axis=0)
        rms = row["derived"]["steady_rms"]
        if not rms or not math.isfinite(row["derived"]["score"]) or e0 is None:
            problems.append(f"the derived controller diverged or did not settle from start {k}")
            continue
        # the error must fall below a tenth of the master's spread or of where it started
        scale = np.maximum(spread[: len(e0)], e0)
        bad = [
            f"e{i + 1}: {rms[i]:.3g} >= {SYNC_SHARE:g} x {scale[i]:.3g}"
            for i in range(min(n_err, len(rms), scale.shape[0]))
            if rms[i] >= SYNC_SHARE * scale[i]
        ]
        if bad:
            problems.append(
                f"the derived controller does not synchronise from start {k}: steady RMS "
                + ", ".join(bad)
                + f" (the larger of the master's spread and the initial error) over "
                f"[{settle:g}, {t_probe:g}] s; a larger K, or a longer probe (--probe-time), "
                "may be needed"
            )
    on = [r["derived"]["score"] for r in rows]
    off_scores = [r["estimator_off"]["score"] for r in rows]
    mean_on = float(np.mean(on)) if all(map(math.isfinite, on)) else math.inf
    mean_off = float(np.mean(off_scores)) if all(map(math.isfinite, off_scores)) else math.inf
    notes: list[str] = []
    wins = sum(b <= a for a, b in zip(on, off_scores, strict=True))
    if not mean_on <= mean_off + SCORE_TOL:  # the estimator makes it worse
        problems.append(
            "the estimator does not help: with f_hat off the steady errors are smaller "
            f"(score {mean_off:.3f} vs {mean_on:.3f} with it, sum of log10 steady RMS "
            f"e_i; not larger on {wins} of {len(rows)} starts); set "
            "controller.estimator.enabled = false, or probe from more initial states "
            "(--population)"
        )
    elif not mean_on < mean_off - SCORE_TOL:  # a tie: kept, and said
        notes.append(
            "the estimator neither helps nor hurts here (score "
            f"{mean_on:.3f} with it, {mean_off:.3f} with f_hat off, within {SCORE_TOL:g}): the "
            "plant's unknown part is small against K e over the probe, or the steady error is "
            "set by something no estimator removes (the fractional memory of the initial "
            "error); it is kept for the disturbances the probe did not meet"
        )
    judged = {
        "starts": rows,
        "mean_score": mean_on,
        "mean_score_estimator_off": mean_off,
        "notes": notes,
    }
    return judged, problems


# --------------------------------------------------------------------------------------------
# the file


def _dump_value(value: Any) -> str:
    """One TOML value on one line (lists inline, as a person writes them)."""
    import tomli_w

    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_dump_value(v) for v in value) + "]"
    line = tomli_w.dumps({"k": value}).strip()
    return line.split("=", 1)[1].strip()


def _wrap(text: str, width: int = 96, prefix: str = "# ") -> list[str]:
    import textwrap

    return [prefix + line for line in textwrap.wrap(text, width - len(prefix))] or [prefix]


def _table_lines(name: str, table: Mapping[str, Any], notes: Mapping[str, str]) -> list[str]:
    lines = [f"[{name}]"]
    subtables = []
    for k, v in table.items():
        if isinstance(v, Mapping):
            subtables.append((k, v))
            continue
        full = f"{name}.{k}"
        if full in notes:
            lines.extend(_wrap(f"{k}: {notes[full]}"))
        key = k if k.replace("_", "").isalnum() else f'"{k}"'
        lines.append(f"{key} = {_dump_value(v)}")
    # a table of tables only ([controller] of a nested file) needs no header of its own
    out = [*lines, ""] if len(lines) > 1 or not subtables else []
    for k, v in subtables:
        out.extend(_table_lines(f"{name}.{k}", v, notes))
    return out


def toml_with_notes(
    user: Mapping[str, Any], notes: Mapping[str, str], header: Sequence[str] = ()
) -> str:
    """``user`` as TOML, ``header`` lines as comments on top and ``notes[key]`` above each key."""
    lines: list[str] = []
    for h in header:
        lines.extend(_wrap(h) if not h.startswith("  ") else ["# " + h])
    lines.append("")
    top = {k: v for k, v in user.items() if not isinstance(v, Mapping)}
    for k, v in top.items():
        lines.append(f"{k} = {_dump_value(v)}")
    if top:
        lines.append("")
    for k, v in user.items():
        if isinstance(v, Mapping):
            lines.extend(_table_lines(k, v, notes))
    return "\n".join(lines).rstrip() + "\n"


def setup_text(result: SetupResult, header: Sequence[str] = ()) -> str:
    """The TOML text of ``result``: the input file's values, the derived ones commented."""
    notes = {d.key: d.rule for d in result.derived}
    first = [
        f"Written by `fracsync setup {Path(result.source).name}`: the input file with the "
        "controller's free values derived from short probes of this loop by stated rules "
        "(fracsync.experiments.setup), each commented with its rule. Every other key keeps "
        "the base example's value, as for `fracsync run`.",
        *header,
    ]
    return toml_with_notes(result.user, notes, first)


#: How a file written by :func:`write_setup` begins (:func:`setup_text`'s first line).
SETUP_HEADER = "# Written by `fracsync setup "


def check_setup_target(path: str | Path, *, force: bool = False) -> None:
    """Refuse to write over ``path`` unless ``force`` and fracsync setup wrote it.

    Raises
    ------
    ConfigError
        ``path`` is a folder, or exists and ``force`` is off, or exists and does not begin
        with :data:`SETUP_HEADER` (the user's file: never replaced).
    """
    p = Path(path)
    if p.is_dir():
        raise ConfigError("is a folder, not a file", source=str(p))
    if not p.exists():
        return
    if not force:
        raise ConfigError("exists; use --force to replace it", source=str(p))
    try:
        with p.open("rb") as fh:
            first = fh.read(len(SETUP_HEADER.encode()))
    except OSError:
        first = b""
    if first != SETUP_HEADER.encode():
        raise ConfigError(
            "was not written by fracsync setup (it does not begin with setup's header "
            f"{SETUP_HEADER.strip()!r}): --force replaces only a file fracsync wrote; choose "
            "another --out",
            source=str(p),
        )


def write_setup(result: SetupResult, path: str | Path, *, force: bool = False) -> Path:
    """Write :func:`setup_text` to ``path`` atomically (an existing file only with ``force``,
    and only one that fracsync setup wrote: :func:`check_setup_target`)."""
    from .._atomic import write_text_atomic
    from .config import with_module_dirs

    p = Path(path)
    check_setup_target(p, force=force)
    # the code the file names is found from where it is written (module_dirs)
    portable = dataclasses.replace(result, user=with_module_dirs(result.user, result.source, p))
    write_text_atomic(p, setup_text(portable))
    return p
