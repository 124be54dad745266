"""The NMPC's start-up is decided by the model, not by round-off (``step_tol``, issue 5).

With ``theta(0) = 0`` and the two MFs of ``u_p`` symmetric about 0 (Example 1's psi), a type-1
psi learns equal consequents for the rules of the two ``u_p`` MFs while ``u_p = 0``: in exact
arithmetic its step response is zero and ``u_p`` stays 0. Before ``step_tol`` the first ``u_p``
(about 1e-10) took its sign from the last bit of the arithmetic and grew by about 20x per
sample, so the numpy and the compiled paths ended in different loops
(``benchmarks/startup_sensitivity.py``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from fracsync._jit import jit_available
from fracsync.control import ControllerConfig, PredictiveController
from fracsync.control.config import (
    NetworkSpec,
    PredictorConfig,
    PrintedPredictorConfig,
)
from fracsync.control.parts import build_psi_network
from fracsync.control.predictor.printed import PsiInputs

from ._models import LinearModel


def _signals(n: int = 200) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) * 1e-3
    es = 0.3 * np.exp(-3 * t) * np.cos(40 * t) + 0.01 * np.sin(400 * t) + 0.5
    ucs = np.where(np.sin(170 * t + 0.3) > 0, 11.0, -11.0)
    return es, ucs


def _nmpc(network: str, use_jit: bool = False, **kw: Any) -> PredictiveController:
    printed = PrintedPredictorConfig(network=NetworkSpec(kind=network))
    cfg = ControllerConfig(predictor=PredictorConfig(printed=printed))
    return PredictiveController(
        build_psi_network(cfg),
        Np=cfg.predictor.printed.Np,
        R=cfg.predictor.printed.R,
        max_up=cfg.predictor.max_up,
        du_min=cfg.predictor.printed.du_min,
        p0=cfg.predictor.printed.p0,
        use_jit=use_jit,
        **kw,
    )


def _run(nmpc: PredictiveController) -> np.ndarray:
    es, ucs = _signals()
    return np.array([nmpc.step(e, u) for e, u in zip(es, ucs, strict=True)])


def test_symmetric_type1_psi_has_no_step_response_and_u_p_stays_zero() -> None:
    nmpc = _nmpc("type1")
    u = _run(nmpc)
    assert np.all(u == 0.0)
    assert nmpc.last is not None and np.all(nmpc.last.g == 0.0)
    # why: the rules of the two u_p MFs (u_p is the last input, varying fastest) have equal
    # consequents, to round-off, so the model is symmetric in u_p about 0
    th = nmpc.theta.reshape(-1, 2)
    assert np.max(np.abs(th)) > 1e-4  # it did learn
    np.testing.assert_allclose(th[:, 0], th[:, 1], rtol=1e-12, atol=0.0)


def test_step_tol_zero_lets_round_off_start_u_p() -> None:
    u = _run(_nmpc("type1", step_tol=0.0))
    nz = np.flatnonzero(u)
    assert nz.size > 0  # the printed method: round-off is taken as information
    assert abs(u[nz[0]]) < 1e-6  # and its first move is round-off sized


def test_a_resolved_step_response_is_not_changed_by_the_floor() -> None:
    # The type-2 psi's step response is resolved (its Nie-Tan reduction is not symmetric in
    # the sense above), so the floor removes nothing: bitwise the printed method's u_p.
    a = _run(_nmpc("type2"))
    b = _run(_nmpc("type2", step_tol=0.0))
    assert np.ptp(a) > 1.0
    assert np.array_equal(a, b)


@pytest.mark.parametrize("c, kept", [(1e-13, False), (1e-6, True), (1.0, True)])
def test_floor_zeroes_only_differences_below_step_tol(c: float, kept: bool) -> None:
    # e_hat(t+1) = 0.5 e(t) + c u_p: the stepped rollout differs by c du (1 + 0.5 + ...),
    # against predictions of size about 1; step_tol = 1e-12 separates the cases.
    model = LinearModel(2, [0.5, c])
    nmpc = PredictiveController(
        model, Np=4, R=1e-3, inputs=PsiInputs((1,), use_uc=False), learn=False
    )
    nmpc.step(1.0)
    assert nmpc.last is not None
    g = nmpc.last.g
    if kept:
        expected = c * np.cumsum(0.5 ** np.arange(4))
        np.testing.assert_allclose(g, expected, rtol=1e-6)
    else:
        assert np.all(g == 0.0)


@pytest.mark.parametrize("bad", [-1e-12, 1.0, float("nan"), float("inf"), "x", None])
def test_bad_step_tol_is_refused(bad: Any) -> None:
    with pytest.raises(ValueError, match="step_tol"):
        PredictiveController(LinearModel(2), inputs=PsiInputs((1,), use_uc=False), step_tol=bad)


@pytest.mark.skipif(not jit_available(), reason="needs numba (the fast extra)")
@pytest.mark.parametrize("network", ["type1", "type2"])
def test_compiled_path_applies_the_same_floor(network: str) -> None:
    a = _run(_nmpc(network, use_jit=False))
    b = _run(_nmpc(network, use_jit=True))
    if network == "type1":
        assert np.all(a == 0.0) and np.all(b == 0.0)
    else:
        assert np.ptp(a) > 1.0
        np.testing.assert_allclose(b, a, rtol=0.0, atol=1e-6 * np.max(np.abs(a)))


def test_a_bad_step_tol_in_a_config_names_it() -> None:
    from fracsync.experiments.closedloop import (
        ConfigError,
        build_controller,
        build_system,
        example_config,
    )

    cfg = example_config("example1")
    master = build_system(cfg["master"], key="master")
    plant = build_system(cfg["plant"], key="plant")
    with pytest.raises(ConfigError, match="step_tol"):
        cfg["controller"]["predictor"]["printed"]["step_tol"] = -1.0
        build_controller(cfg["controller"], master, plant)
