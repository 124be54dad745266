"""The network's layers (eqs. 12-17), its state, and its one-sample vs sequence paths."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from fracsync.fuzzy import RNT1FNN, RNT2FNN, rule_firing


def _net(rec="convex", lam=0.4, n=3, N=2, seed=0, **kw):
    rng = np.random.default_rng(seed)
    c = np.sort(rng.uniform(-1, 1, size=(n, N)), axis=1)
    s_lo = rng.uniform(0.3, 0.8, size=(n, N))
    return RNT2FNN(
        c,
        (s_lo, 1.5 * s_lo),
        input_sigma=(0.05, 0.2),
        recurrence=rec,
        recurrent_weight=lam if rec != "none" else 0.0,
        **kw,
    )


def test_rule_order_is_itertools_product_and_firing_is_the_product():
    net = _net("none", n=3, N=3)
    assert net.n_rules == 27
    assert [tuple(r) for r in net.rules] == list(itertools.product(range(3), repeat=3))
    x = np.array([0.1, -0.4, 0.8])
    ev = net.evaluate(x)
    for l, p in enumerate(net.rules):
        lo = np.prod([ev.lower[i, p[i]] for i in range(3)])
        up = np.prod([ev.upper[i, p[i]] for i in range(3)])
        assert ev.firing_lower[l] == pytest.approx(lo, rel=1e-14)
        assert ev.firing_upper[l] == pytest.approx(up, rel=1e-14)
    s = ev.firing_lower + ev.firing_upper
    assert np.allclose(ev.zeta, s / s.sum(), rtol=1e-14, atol=0)
    assert np.allclose(net.regressor(x), ev.zeta, rtol=1e-14, atol=1e-16)


def test_rule_firing_last_input_fastest():
    mu = np.array([[1.0, 2.0], [10.0, 20.0]])
    assert np.array_equal(rule_firing(mu), [10.0, 20.0, 20.0, 40.0])


def test_normalisations():
    x = np.array([0.2, 0.1, -0.3])
    z1 = _net("none").regressor(x)
    z2 = _net("none", normalization="paper").regressor(x)
    assert z1.sum() == pytest.approx(1.0, abs=1e-14)
    assert np.allclose(z2, 0.5 * z1, rtol=1e-15, atol=0)


@pytest.mark.parametrize("rec", ["convex", "paper"])
def test_recurrence_matches_eq_12_by_hand(rec):
    # Separate weights can cross the two recurrences; then the pair is re-ordered per MF.
    lam_lo, lam_up = (0.3, 0.6) if rec == "convex" else (0.8, 0.1)
    net = RNT2FNN(
        [[-1.0, 1.0], [0.0, 2.0]],
        (0.5, 0.9),
        input_sigma=(0.1, 0.3),
        recurrence=rec,
        recurrent_weight=(lam_lo, lam_up),
    )
    X = np.random.default_rng(1).uniform(-2, 2, size=(40, 2))
    g_lo, g_up = net.memberships(X)
    raw_lo, raw_up = np.empty_like(g_lo), np.empty_like(g_up)
    for t in range(len(X)):
        if rec == "convex":
            p_lo = g_lo[t] if t == 0 else raw_lo[t - 1]
            p_up = g_up[t] if t == 0 else raw_up[t - 1]
            raw_lo[t] = (1 - lam_lo) * g_lo[t] + lam_lo * p_lo
            raw_up[t] = (1 - lam_up) * g_up[t] + lam_up * p_up
        else:
            p_lo = 0.0 if t == 0 else raw_lo[t - 1]
            p_up = 0.0 if t == 0 else raw_up[t - 1]
            raw_lo[t] = lam_lo * p_lo + g_lo[t]
            raw_up[t] = lam_up * p_up + g_up[t]
    want_lo, want_up = np.minimum(raw_lo, raw_up), np.maximum(raw_lo, raw_up)
    assert np.any(raw_lo > raw_up)  # the crossing this test is about does happen
    ev = net.evaluate(X)
    assert np.allclose(ev.lower, want_lo, rtol=1e-13, atol=1e-15)
    assert np.allclose(ev.upper, want_up, rtol=1e-13, atol=1e-15)
    net.reset()
    seq = np.array([net.evaluate(x).lower for x in X])
    assert np.allclose(seq, want_lo, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("rec", ["none", "convex", "paper"])
def test_sequence_equals_successive_calls_and_leaves_the_same_state(rec):
    net = _net(rec)
    X = np.random.default_rng(2).uniform(-2, 2, size=(30, 3))
    one = np.array([net.regressor(x) for x in X])
    after_one = net.regressor(X[:5])
    net.reset()
    many = net.regressor(X)
    after_many = net.regressor(X[:5])
    assert np.allclose(one, many, rtol=1e-13, atol=1e-15)
    assert np.allclose(after_one, after_many, rtol=1e-13, atol=1e-15)
    net.reset()
    assert np.allclose(net.peek(X), many, rtol=1e-13, atol=1e-15)


def test_first_call_after_reset_is_the_static_network():
    static = _net("none").regressor(np.array([0.3, 0.2, -0.1]))
    for rec in ("convex", "paper"):
        net = _net(rec, lam=0.7)
        net.regressor(np.array([5.0, 5.0, 5.0]))
        net.reset()
        assert np.allclose(net.regressor(np.array([0.3, 0.2, -0.1])), static, atol=1e-15)


def test_recurrence_changes_the_output():
    x0, x1 = np.array([1.0, 1.0, 1.0]), np.array([-1.0, -1.0, -1.0])
    net = _net("convex", lam=0.5)
    net.regressor(x0)
    with_memory = net.regressor(x1)
    assert not np.allclose(with_memory, _net("none").regressor(x1), atol=1e-6)


def test_peek_does_not_advance():
    net = _net("convex")
    X = np.random.default_rng(3).uniform(-1, 1, size=(6, 3))
    for x in X[:3]:
        net.regressor(x)
    p1 = net.peek(X[3])
    p2 = net.peek(X[3])
    assert np.array_equal(p1, p2)
    assert np.array_equal(net.regressor(X[3]), p1)
    assert not np.array_equal(net.peek(X[3]), p1)  # the state did move on the regressor call


def test_snapshot_restore_rewinds_any_number_of_times():
    net = _net("paper", lam=0.5)
    net.theta = np.arange(net.n_rules, dtype=float)
    rng = np.random.default_rng(4)
    for x in rng.uniform(-1, 1, size=(5, 3)):
        net.predict(x)
    snap = net.snapshot()
    roll = rng.uniform(-1, 1, size=(10, 3))  # Np = 10 steps forward
    first = [net.predict(x) for x in roll]
    for _ in range(2):
        net.restore(snap)
        assert [net.predict(x) for x in roll] == first
    fresh = _net("paper", lam=0.5)
    fresh.restore(fresh.snapshot())  # not started: restores "not started"
    net.restore(fresh.snapshot())
    assert np.allclose(net.regressor(roll[0]), fresh.regressor(roll[0]), atol=1e-15)
    with pytest.raises(ValueError, match="snap"):
        net.restore(_net("paper", n=2).snapshot())
    with pytest.raises(ValueError, match="snap"):
        net.restore("not a snapshot")  # type: ignore[arg-type]


@pytest.mark.parametrize("rec", ["none", "convex", "paper"])
def test_no_rule_fires_gives_zeros_not_nan(rec):
    net = _net(rec)
    net.theta = np.ones(net.n_rules)
    far = np.array([1e6, 0.0, 0.0])
    with np.errstate(invalid="raise", divide="raise", over="raise"):
        zeta = net.regressor(far)
    assert np.array_equal(zeta, np.zeros(net.n_rules))
    assert _net(rec).predict(far) == 0.0
    assert np.array_equal(_net(rec).regressor(np.array([far, far])), np.zeros((2, net.n_rules)))
    assert np.array_equal(_net(rec).regressor(np.array([np.inf, 0.0, 0.0])), zeta)


def test_nan_input_is_refused_and_the_state_does_not_move():
    net = _net("convex")
    net.regressor(np.array([0.1, 0.2, 0.3]))
    snap = net.snapshot()
    with pytest.raises(ValueError, match=r"^x must"):
        net.regressor(np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match=r"^x must"):
        net.regressor(np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]]))
    assert snap.z is not None
    after = net.snapshot()
    assert after.z is not None
    assert np.array_equal(after.z, snap.z)


def test_predict_is_theta_dot_regressor():
    net, twin = _net("convex"), _net("convex")
    theta = np.random.default_rng(5).normal(size=net.n_rules)
    net.theta = theta
    for x in np.random.default_rng(6).uniform(-1, 1, size=(10, 3)):
        assert net.predict(x) == pytest.approx(float(theta @ twin.regressor(x)), abs=1e-14)
    t = net.theta
    t[0] = 99.0  # the getter returns a copy
    assert net.theta[0] == theta[0]


def test_type1_is_type2_with_equal_widths_and_normalised_firing():
    c = [[-1.0, 0.0, 1.0], [-2.0, 0.0, 2.0]]
    t1 = RNT1FNN(c, 0.7, input_sigma=0.2, recurrent_weight=0.3)
    t2 = RNT2FNN(c, (0.7, 0.7), input_sigma=(0.2, 0.2), recurrent_weight=0.3)
    X = np.random.default_rng(8).uniform(-2, 2, size=(20, 2))
    z1 = t1.regressor(X)
    assert np.array_equal(z1, t2.regressor(X))
    t1.reset()
    F = rule_firing(t1.evaluate(X).lower)
    assert np.allclose(z1, F / F.sum(axis=1, keepdims=True), rtol=1e-14, atol=0)


def test_example_1_network():
    net = RNT2FNN([[-10, 0, 10], [-10, 0, 10]], (5.0, 10.0), input_sigma=(0.01, 0.1))
    assert (net.n_inputs, net.n_mfs, net.n_rules) == (2, 3, 9)
    z = net.regressor([0.0, 0.0])
    assert int(np.argmax(z)) == 4  # rule (centre, centre)
    assert repr(net).startswith("RNT2FNN(n_inputs=2")


@pytest.mark.parametrize("rec", ["none", "convex"])
def test_long_sequences_cross_chunk_boundaries_unchanged(rec):
    net = _net(rec, n=2, N=3)
    X = np.random.default_rng(9).uniform(-2, 2, size=(9000, 2))  # > 2 chunks of 4096
    peeked = net.peek(X)
    many = net.regressor(X)
    after = net.regressor(X[:2])
    net.reset()
    one = np.array([net.regressor(x) for x in X])
    assert np.array_equal(peeked, many)
    assert np.allclose(many, one, rtol=1e-13, atol=1e-15)
    assert np.allclose(after, net.regressor(X[:2]), rtol=1e-13, atol=1e-15)


def test_theta_setter_copies_and_the_getter_hands_out_copies():
    # the fast path copies into the network's own array: neither side aliases the other
    net = _net("paper", lam=0.5)
    v = np.arange(net.n_rules, dtype=float)
    net.theta = v
    v[:] = -1.0
    got = net.theta
    assert np.array_equal(got, np.arange(net.n_rules, dtype=float))
    got[:] = 5.0
    assert np.array_equal(net.theta, np.arange(net.n_rules, dtype=float))
    with pytest.raises(ValueError, match="finite"):
        net.theta = np.full(net.n_rules, np.nan)


@pytest.mark.parametrize("use_jit", [False, True])
@pytest.mark.parametrize("lam", [0.6, (0.5, 0.8)])  # one recurrence, and crossed (re-ordered)
@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copied_recurrent_network_continues_as_the_original(use_jit, lam, how):
    """The one-sample buffers are views (of the recurrent state among them): a copy rebinds
    them to its own arrays, so its state does not fork from what its kernel writes."""
    import copy
    import pickle

    from fracsync._jit import jit_available

    if use_jit and not jit_available():
        pytest.skip("FRACSYNC_NO_JIT is set")
    rng = np.random.default_rng(4)
    x = rng.normal(size=(60, 2))
    w = np.broadcast_to(np.asarray(lam, dtype=float).reshape(-1, 1, 1), (2, 2, 3)).copy()
    net = RNT2FNN(np.tile([-1.0, 0.0, 1.0], (2, 1)), (0.5, 0.8), recurrent_weight=w)
    net.use_jit = use_jit
    for k in range(30):
        net.regressor(x[k])
    twin = pickle.loads(pickle.dumps(net)) if how == "pickle" else copy.deepcopy(net)
    for k in range(30, 60):
        np.testing.assert_array_equal(twin.regressor(x[k]), net.regressor(x[k]))
    np.testing.assert_array_equal(twin.snapshot().z, net.snapshot().z)
