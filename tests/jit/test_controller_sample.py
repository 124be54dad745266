"""The controller's compiled sample against its parts called one by one.

:func:`fracsync.control._kernels.controller_terms`, ``working_sample`` and
``controller_law`` do, in three calls, what :meth:`SynchronizingController.step` otherwise
does through the Python methods of each part (the estimator's regressor, the compensator, the
working predictor, the adaptive law, each on its own kernel): the same operations in the same
order, so the closed loops agree **bit for bit** -- inputs, logged parts and the parts' state
afterwards -- wherever numpy's small dot products sum in order (Examples 1 and 3); with 27
rules (Example 2) numpy's ``theta^T zeta`` sums in another order, and the two agree to
round-off. The parts-one-by-one path is obtained by refusing the compiled sample
(``_compiled_sample`` returns ``None``, as it does for a part without a compiled form).
"""

from __future__ import annotations

import copy
import pickle
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

pytest.importorskip("numba")

from _examples import network_example
from fracsync._jit import jit_available
from fracsync.control import SynchronizingController
from fracsync.experiments.closedloop import (
    build_controller,
    build_reference,
    build_system,
)
from fracsync.sim import simulate

pytestmark = pytest.mark.skipif(not jit_available(), reason="FRACSYNC_NO_JIT is set")


def _controllers(ctrl: Any) -> list[Any]:
    inner = getattr(ctrl, "inner", None)
    if inner is not None:
        return [inner]
    return list(getattr(ctrl, "controllers", [ctrl]))


def _build(name: str, edit: Callable[[dict[str, Any]], None] | None) -> tuple[Any, ...]:
    cfg = network_example(name)  # the network and its law: the kernels under test
    if edit is not None:
        edit(cfg)
    plant = build_system(cfg["plant"], key="plant")
    master = build_system(cfg["master"], key="master") if "master" in cfg else None
    ctrl = build_controller(cfg["controller"], master, plant)
    return cfg, plant, master, ctrl


def _run(
    name: str, compiled: bool, monkeypatch: Any, edit: Any = None, t_final: float = 0.6
) -> tuple[Any, Any]:
    with monkeypatch.context() as m:
        if not compiled:
            m.setattr(SynchronizingController, "_compiled_sample", lambda self: None)
        cfg, plant, master, ctrl = _build(name, edit)
        fused = [c._fused is not None for c in _controllers(ctrl)]
        assert all(fused) == compiled, fused
        kw: dict[str, Any] = {"t_final": t_final, "dt": float(cfg["run"].get("dt", 1e-3))}
        if master is not None:
            kw["master"] = master
        else:
            kw["reference"] = build_reference(cfg["reference"])
        return simulate(plant, ctrl, **kw), ctrl


def _same(a: Any, b: Any) -> None:
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(a.x, b.x)
    assert sorted(a.parts) == sorted(b.parts)
    for k in a.parts:
        np.testing.assert_array_equal(a.parts[k], b.parts[k], err_msg=k)


def _set(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(cfg: dict[str, Any]) -> None:
        node = cfg["controller"]
        *parents, last = path.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[last] = value

    return edit


VARIANTS = {
    "shipped": None,
    "sign compensator": _set("compensator.kind", "sign"),
    "saturation compensator": _set("compensator.kind", "saturation"),
    "no compensator": _set("compensator.enabled", False),
    "no predictor": _set("predictor.enabled", False),
    "no estimator": _set("estimator.enabled", False),
    "frozen estimator": _set("estimator.gamma", 0.0),
    "type-1 estimator": _set("estimator.network.kind", "type1"),
    "printed predictor": _set("predictor.kind", "printed"),  # eq. 51: its own step, 2 kernels
    # the time-delay estimate before the kernel; the composite law's step after it, in Python
    "composite estimator": _set("estimator.kind", "composite"),
    "tde estimator": _set("estimator.kind", "tde"),
    "tde estimator, extrapolated": lambda cfg: (
        _set("estimator.kind", "tde")(cfg),
        _set("estimator.tde", {"extrapolate": True})(cfg),
    ),
}


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_example1_compiled_sample_is_the_parts_bit_for_bit(variant: str, monkeypatch: Any) -> None:
    edit = VARIANTS[variant]
    ref, c_ref = _run("example1", False, monkeypatch, edit)
    got, c_got = _run("example1", True, monkeypatch, edit)
    _same(got, ref)
    assert np.ptp(ref.u) > 1.0  # the loop really acts
    # the parts' own state is what the kernel wrote
    if c_ref.theta is not None:
        np.testing.assert_array_equal(c_got.theta, c_ref.theta)
        np.testing.assert_array_equal(c_got.f_network.theta, c_ref.f_network.theta)
        assert np.any(c_got.theta != c_got._theta0) == (variant != "frozen estimator")
        s_ref, s_got = c_ref.f_network.snapshot(), c_got.f_network.snapshot()
        np.testing.assert_array_equal(s_got.z, s_ref.z)
        if c_ref._law is not None:  # the law counted every sample (its memory's ring slot)
            assert c_got._law.steps == c_ref._law.steps == ref.t.shape[0]
    if c_ref.nmpc is not None:
        last_ref, last_got = c_ref.nmpc.last, c_got.nmpc.last
        for field in last_ref._fields:
            a, b = getattr(last_got, field), getattr(last_ref, field)
            assert np.array_equal(a, b, equal_nan=True), field
        np.testing.assert_array_equal(c_got.nmpc.theta, c_ref.nmpc.theta)


def _no_radius(cfg: dict[str, Any]) -> None:
    cfg["controller"]["estimator"].pop("theta_radius")  # the projected law is not compiled


def test_tracking_compiled_bit_for_bit(monkeypatch: Any) -> None:
    """Example 3 (a tracking loop, one channel of a sampled plant), its law unprojected."""
    ref, _ = _run("example3", False, monkeypatch, _no_radius, t_final=0.5)
    got, _ = _run("example3", True, monkeypatch, _no_radius, t_final=0.5)
    _same(got, ref)
    assert np.ptp(ref.u) > 0.0


def test_example2_compiled_to_round_off(monkeypatch: Any) -> None:
    """Three channels, an estimator of 27 rules: numpy's dot product of ``theta^T zeta`` then
    sums in another order than the kernel's loop, so the two agree to round-off (measured:
    2e-12 relative in ``u`` over 0.3 s), not bit for bit."""
    ref, _ = _run("example2", False, monkeypatch, t_final=0.3)
    got, _ = _run("example2", True, monkeypatch, t_final=0.3)
    scale = float(np.max(np.abs(ref.u)))
    assert scale > 1.0
    np.testing.assert_allclose(got.u, ref.u, rtol=0.0, atol=1e-9 * scale)
    np.testing.assert_allclose(got.x, ref.x, rtol=1e-9, atol=1e-12)


def test_a_known_part_of_f_is_cancelled_in_the_compiled_sample(monkeypatch: Any) -> None:
    """The ideal estimator passes ``f_known`` (the plant's exact f) to the inner controller."""
    edit = _set("kind", "ideal_estimator")
    ref, _ = _run("example1", False, monkeypatch, edit)
    got, _ = _run("example1", True, monkeypatch, edit)
    _same(got, ref)


def test_parts_without_a_compiled_form_take_the_parts_path(monkeypatch: Any) -> None:
    _, _, _, ctrl = _build("example1", _set("estimator.theta_radius", 50.0))
    assert ctrl._fused is None  # the projected law steps in Python
    monkeypatch.setenv("FRACSYNC_JIT", "0")
    _, _, _, ctrl = _build("example1", None)
    assert ctrl._fused is None


def test_a_network_with_its_own_regressor_is_called_as_written() -> None:
    """A subclass that evaluates otherwise has no sample view: the controller calls it."""
    from fracsync.control.parts import build_f_network

    config = _build("example1", None)[3].config
    net = build_f_network(config)
    calls = []

    class Doubled(type(net)):  # type: ignore[misc]
        def regressor(self, x: Any) -> Any:
            calls.append(1)
            return 2.0 * super().regressor(x)

    net.__class__ = Doubled
    assert net.sample_view() is None
    ctrl = SynchronizingController(config, f_network=net)
    assert ctrl._fused is None
    ctrl(0.0, np.ones(2), np.zeros(2), np.zeros(2))
    assert calls == [1]


@pytest.mark.parametrize("kind", ["network", "composite", "tde"])
def test_a_copy_mid_run_continues_as_the_original(kind: str) -> None:
    """Pickling or copying drops the kernel's arguments; the copy rebuilds them from its own
    parts (the arrays must be the copy's, not the original's; the composite law's
    ``zeta_{k-1}`` and the time-delay estimate's memory carried over)."""
    _, _, _, ctrl = _build("example1", _set("estimator.kind", kind))
    rng = np.random.default_rng(3)
    x = rng.normal(size=(400, 2))
    y = rng.normal(size=(400, 2))
    dq = rng.normal(size=(400, 2))
    for n in range(200):
        ctrl(n * 1e-3, x[n], y[n], dq[n])
    twins = [pickle.loads(pickle.dumps(ctrl)), copy.deepcopy(ctrl)]
    for twin in twins:
        assert twin._fused is not None and twin._fused[0][0] is not ctrl._fused[0][0]
    for n in range(200, 400):
        u, parts = ctrl(n * 1e-3, x[n], y[n], dq[n])
        for twin in twins:
            assert twin(n * 1e-3, x[n], y[n], dq[n]) == (u, parts)
    for twin in twins:
        if kind != "tde":
            np.testing.assert_array_equal(twin.theta, ctrl.theta)


def test_a_copied_working_predictor_continues_as_the_original() -> None:
    """Its named parts are views of its float block: a copy rebinds them to its own block
    (before, a pickled predictor returned a stale ``u_p``)."""
    nm = _build("example1", None)[3].nmpc
    rng = np.random.default_rng(5)
    e = rng.normal(scale=0.1, size=(600, 2))
    uc, ur = rng.normal(size=600), rng.normal(size=600)
    for n in range(300):
        nm.step(e[n], uc[n], ur[n])
    twin = pickle.loads(pickle.dumps(nm))
    moved = []
    for n in range(300, 600):
        u_p = nm.step(e[n], uc[n], ur[n])
        assert twin.step(e[n], uc[n], ur[n]) == u_p
        moved.append(u_p)
    assert np.ptp(moved) > 0.0 and twin.u_p == nm.u_p and twin.skill == nm.skill


@pytest.mark.parametrize("variant", ["shipped", "no estimator"])
def test_a_non_finite_state_is_refused_as_by_the_parts(variant: str, monkeypatch: Any) -> None:
    """Refused by the estimator's regressor, or (no estimator) by the working predictor."""
    msgs = []
    for compiled in (False, True):
        with monkeypatch.context() as m:
            if not compiled:
                m.setattr(SynchronizingController, "_compiled_sample", lambda self: None)
            _, _, _, ctrl = _build("example1", VARIANTS[variant])
            with pytest.raises(ValueError, match="must be finite") as info:
                ctrl(0.0, np.array([np.nan, 0.0]), np.zeros(2), np.zeros(2))
            msgs.append(str(info.value))
    assert msgs[0] == msgs[1]


def test_the_timing_is_reported_as_one_part() -> None:
    _, _, _, ctrl = _build("example1", None)
    for n in range(5):
        ctrl(n * 1e-3, np.ones(2), np.zeros(2), np.zeros(2))
    tm = ctrl.timings
    assert tm["compiled_s"] > 0.0
    assert tm["fhat_s"] == tm["adaptive_law_s"] == tm["nmpc_s"] == 0.0
