import math

import numpy as np
import pytest

from aif_controller.model.emotion import (
    LABELS, EmotionParams, ValenceTracker, arousal, binary_entropy, circumplex,
    collision_probability, common_horizon, kinematic_arousal, octant_index)


# ---------------------------------------------------------------- slow references

def slow_binary_entropy(p):
    return -sum(v * math.log(v) for v in (p, 1.0 - p) if v > 0.0)


def slow_collision_probability(weights, collides):
    total = 0.0
    for i, w in enumerate(weights):
        if any(bool(c) for c in collides[i]):
            total += w
    return total


def slow_valence(steps, g_now, refs, chosen, horizon, window, dt):
    """Plain-loop V, V^A, V^E over absolute steps, straight from the paper's set definitions."""
    predicted = {}  # (policy step s, absolute tau) -> g_prag
    policies = set()
    out = []
    for t in steps:
        common = list(range(t, t + horizon - window + 1))
        h_n = len(common)
        actual = g_now[t] + sum(refs[t][tau - t - 1] for tau in common if tau != t)
        actual /= h_n * dt
        values = []
        for n in range(1, window + 1):
            if t - n in policies:
                values.append(sum(predicted[(t - n, tau)] for tau in common))
        expected = sum(values) / (len(values) * h_n * dt) if values else actual
        policies.add(t)
        for k in range(horizon):
            predicted[(t, t + 1 + k)] = chosen[t][k]
        out.append((actual - expected, actual, expected))
    return out


# ---------------------------------------------------------------- entropy and arousal

def test_binary_entropy_endpoints_and_maximum():
    assert binary_entropy(0.0) == 0.0
    assert binary_entropy(1.0) == 0.0
    assert binary_entropy(0.5) == pytest.approx(math.log(2.0), abs=1e-15)
    with np.errstate(all="raise"):
        h = binary_entropy(np.array([0.0, 1.0]))
    np.testing.assert_array_equal(h, [0.0, 0.0])


def test_binary_entropy_matches_slow_reference():
    rng = np.random.default_rng(0)
    p = np.concatenate([rng.uniform(size=200), [0.0, 1.0, 1e-300, 1 - 1e-16]]).reshape(2, -1)
    h = binary_entropy(p)
    assert h.shape == p.shape
    np.testing.assert_allclose(h, np.vectorize(slow_binary_entropy)(p), rtol=1e-12, atol=1e-300)


def test_binary_entropy_rejects_out_of_range():
    for bad in (-0.1, 1.1, float("nan")):
        with pytest.raises(ValueError):
            binary_entropy(bad)


def test_arousal_ranges_and_factor():
    a, a_norm = arousal(0.5)
    assert a == pytest.approx(math.log(2.0) / 2)
    assert a_norm == pytest.approx(1.0)
    assert arousal(0.0) == (0.0, 0.0)
    assert arousal(1.0) == (0.0, 0.0)
    p = np.linspace(0.0, 1.0, 1001)
    a, a_norm = arousal(p)
    assert a.min() >= 0.0 and a.max() <= math.log(2.0) / 2
    assert a_norm.min() >= 0.0 and a_norm.max() <= 1.0
    assert a_norm.max() == pytest.approx(1.0)
    np.testing.assert_allclose(a, 0.5 * np.vectorize(slow_binary_entropy)(p), rtol=1e-12)
    np.testing.assert_allclose(a_norm, 2.0 * a / math.log(2.0), rtol=1e-12)


# ---------------------------------------------------------------- collision probability

def test_collision_probability_hand_example():
    w = np.array([0.5, 0.3, 0.2])
    c = np.array([[False, True, True],   # collides twice: counted once
                  [False, False, False],
                  [True, False, False]])
    assert collision_probability(w, c) == pytest.approx(0.7)


def test_collision_probability_matches_slow_loop():
    rng = np.random.default_rng(1)
    for _ in range(50):
        p_count, h = rng.integers(1, 80), rng.integers(1, 31)
        w = rng.uniform(size=p_count)
        w /= w.sum()
        c = rng.uniform(size=(p_count, h)) < rng.uniform(0.0, 0.2)
        got = collision_probability(w, c)
        assert isinstance(got, float)
        assert got == pytest.approx(slow_collision_probability(w, c), abs=1e-12)
        assert 0.0 <= got <= 1.0


def test_collision_probability_batched_over_policies():
    rng = np.random.default_rng(2)
    w = rng.uniform(size=10)
    w /= w.sum()
    c = rng.uniform(size=(4, 10, 6)) < 0.1
    got = collision_probability(w, c)
    assert got.shape == (4,)
    np.testing.assert_allclose(got, [slow_collision_probability(w, ci) for ci in c], atol=1e-12)


def test_collision_probability_rejects_bad_input():
    with pytest.raises(ValueError):
        collision_probability([0.5, 0.6], np.zeros((2, 3), bool))
    with pytest.raises(ValueError):
        collision_probability([0.5, 0.5], np.zeros((3, 3), bool))


# ---------------------------------------------------------------- circumplex

def point_at(angle_deg, radius=0.5, scale=1000.0):
    """(valence, arousal_norm) whose circumplex point lies at ``angle_deg``."""
    x, y = radius * math.cos(math.radians(angle_deg)), radius * math.sin(math.radians(angle_deg))
    return scale * math.atanh(x), (y + 1.0) / 2.0


def test_labels_at_octant_centres():
    for k, name in enumerate(LABELS):
        v, a = point_at(45.0 * k)
        x, y, angle, label = circumplex(v, a, 1000.0)
        assert label == name
        assert angle == pytest.approx(45.0 * k, abs=1e-9)


def test_labels_either_side_of_each_boundary():
    for k in range(8):
        boundary = 22.5 + 45.0 * k
        below = circumplex(*point_at(boundary - 1e-6), 1000.0)
        above = circumplex(*point_at(boundary + 1e-6), 1000.0)
        assert below[3] == LABELS[k]
        assert above[3] == LABELS[(k + 1) % 8]


def test_tie_rule_boundary_goes_counter_clockwise():
    for k in range(8):
        assert octant_index(22.5 + 45.0 * k) == (k + 1) % 8
    assert octant_index(-22.5) == 0
    assert octant_index(360.0) == 0


def test_circumplex_axes_and_angle_range():
    x, y, angle, label = circumplex(0.0, 0.0, 1000.0)
    assert (x, y, angle, label) == (0.0, -1.0, 270.0, "calm")
    x, y, angle, label = circumplex(-1e9, 1.0, 1000.0)
    assert x == -1.0 and y == 1.0 and angle == pytest.approx(135.0) and label == "angry"
    # A tiny negative y wraps to 360 - 1e-14, which rounds to 360.0 unless guarded.
    for a_norm in (0.5 - 1e-16, 0.5 - 1e-13):
        _, y, angle, label = circumplex(1e4, a_norm, 1000.0)
        assert y < 0.0 and 0.0 <= angle < 360.0 and label == "happy"
    _, _, angle, _ = circumplex(np.array([1e4]), np.array([0.5 - 1e-16]), 1000.0)
    assert 0.0 <= angle[0] < 360.0
    assert circumplex(0.0, 0.5, 1000.0)[2:] == (0.0, "happy")  # origin: atan2(0, 0) = 0


def test_circumplex_vectorised_matches_slow_reference():
    rng = np.random.default_rng(3)
    v = rng.normal(scale=2000.0, size=300)
    a = rng.uniform(size=300)
    x, y, angle, label = circumplex(v, a, 1000.0)
    for i in range(300):
        xs, ys = math.tanh(v[i] / 1000.0), 2.0 * a[i] - 1.0
        ang = math.degrees(math.atan2(ys, xs)) % 360.0
        assert x[i] == pytest.approx(xs) and y[i] == pytest.approx(ys)
        assert angle[i] == pytest.approx(ang, abs=1e-9)
        nearest = min(range(8), key=lambda k: min(abs(ang - 45.0 * k), 360.0 - abs(ang - 45.0 * k)))
        assert label[i] == LABELS[nearest]


def test_circumplex_scale_changes_x_only():
    x1, y1, _, _ = circumplex(500.0, 0.3, 1000.0)
    x2, y2, _, _ = circumplex(500.0, 0.3, 500.0)
    assert x1 == pytest.approx(math.tanh(0.5)) and x2 == pytest.approx(math.tanh(1.0))
    assert y1 == y2 == pytest.approx(-0.4)


# ---------------------------------------------------------------- kinematic arousal

def test_kinematic_arousal_closed_form():
    cov = np.diag([4.0, 0.25, 1e-2])
    expected = 0.5 * (3 * math.log(2 * math.pi * math.e) + math.log(4.0 * 0.25 * 1e-2))
    assert kinematic_arousal(cov) == pytest.approx(expected)
    # Univariate normal: 0.5 ln(2 pi e sigma^2).
    assert kinematic_arousal([[2.0 ** 2]]) == pytest.approx(0.5 * math.log(2 * math.pi * math.e * 4.0))


def test_kinematic_arousal_matches_slogdet_on_random_covariances():
    rng = np.random.default_rng(4)
    m = rng.normal(size=(20, 5, 5))
    cov = m @ np.swapaxes(m, -1, -2) + 0.1 * np.eye(5)
    got = kinematic_arousal(cov)
    assert got.shape == (20,)
    for i in range(20):
        sign, logdet = np.linalg.slogdet(2 * math.pi * math.e * cov[i])
        assert sign > 0
        assert got[i] == pytest.approx(0.5 * logdet)


def test_kinematic_arousal_degenerate_and_invalid():
    assert kinematic_arousal(np.diag([1.0, 0.0])) == -math.inf
    with pytest.raises(ValueError):
        kinematic_arousal(np.diag([1.0, -1.0]))
    with pytest.raises(ValueError):
        kinematic_arousal(np.ones((2, 3)))


# ---------------------------------------------------------------- valence

def encoded_policy(s, horizon):
    """Chosen policy at step s: entry k predicts step s+1+k and holds -(1000 s + that step)."""
    return -np.array([1000.0 * s + (s + 1 + k) for k in range(horizon)])


def encoded_reference(t, horizon):
    """Reference policy at t: entry k predicts step t+1+k and holds -10 (t+1+k)."""
    return -10.0 * np.arange(t + 1, t + 1 + horizon, dtype=float)


def test_common_horizon():
    assert list(common_horizon(7, 30, 5)) == list(range(7, 33))
    assert len(common_horizon(0, 30, 5)) == 26
    assert list(common_horizon(3, 4, 2)) == [3, 4, 5]
    assert list(common_horizon(3, 4, 4)) == [3]


def test_valence_hand_computed_windowing():
    """H = 4, N = 2, dt = 0.5: T = {t, t+1, t+2}, H_N = 3."""
    tracker = ValenceTracker(EmotionParams(emotion_window=2), horizon=4, dt=0.5)
    assert tracker.h_n == 3
    g_now = {0: -1.0, 1: -3.0, 2: -5.0, 3: -7.0}
    out = [tracker.update(t, g_now[t], encoded_reference(t, 4), encoded_policy(t, 4))
           for t in range(4)]

    # t = 0: nothing expected yet; V^A = (-1 + ref steps 1, 2 = -10 - 20) / 1.5.
    assert out[0]["valence_actual"] == pytest.approx(-31.0 / 1.5)
    assert out[0]["valence_expected"] == out[0]["valence_actual"]
    assert out[0]["valence"] == 0.0 and out[0]["valence_onestep"] == 0.0

    # t = 1: one past policy (0, predicted steps 1..4 = -1, -2, -3, -4), T = {1, 2, 3}:
    # its -1, -2, -3 are used, -4 dropped, and it is averaged over 1 policy, not N = 2.
    assert out[1]["valence_expected"] == pytest.approx(-6.0 / (1 * 3 * 0.5))
    assert out[1]["valence_actual"] == pytest.approx((-3.0 - 20.0 - 30.0) / 1.5)
    assert out[1]["valence_onestep"] == pytest.approx(-3.0 - (-1.0))

    # t = 3: T = {3, 4, 5}. Policy 2 predicted steps 3..6 -> -2003, -2004, -2005 (-2006 dropped);
    # policy 1 predicted steps 2..5 -> -1003, -1004, -1005 (-1002 dropped); policy 0 is out.
    v_e = (-2003 - 2004 - 2005 - 1003 - 1004 - 1005) / (2 * 3 * 0.5)
    assert v_e == -3008.0
    v_a = (-7.0 - 40.0 - 50.0) / 1.5  # now (step 3) + reference steps 4, 5; steps 6, 7 dropped
    assert out[3]["valence_expected"] == pytest.approx(v_e)
    assert out[3]["valence_actual"] == pytest.approx(v_a)
    assert out[3]["valence"] == pytest.approx(v_a - v_e)
    assert out[3]["valence_onestep"] == pytest.approx(-7.0 - (-2003.0))
    assert sorted(tracker.history) == [2, 3]


def test_valence_matches_slow_reference_on_random_inputs():
    rng = np.random.default_rng(5)
    for horizon, window, dt in [(30, 5, 0.2), (6, 1, 0.1), (5, 5, 0.25), (10, 3, 1.0)]:
        steps = list(range(40))
        g_now = {t: rng.normal() for t in steps}
        refs = {t: rng.normal(size=horizon) for t in steps}
        chosen = {t: rng.normal(size=horizon) for t in steps}
        tracker = ValenceTracker(EmotionParams(emotion_window=window), horizon, dt)
        ref_out = slow_valence(steps, g_now, refs, chosen, horizon, window, dt)
        for t, (v, v_a, v_e) in zip(steps, ref_out):
            got = tracker.update(t, g_now[t], refs[t], chosen[t])
            assert got["valence"] == pytest.approx(v, abs=1e-9)
            assert got["valence_actual"] == pytest.approx(v_a, abs=1e-9)
            assert got["valence_expected"] == pytest.approx(v_e, abs=1e-9)
            expected_onestep = g_now[t] - chosen[t - 1][0] if t > 0 else 0.0
            assert got["valence_onestep"] == pytest.approx(expected_onestep, abs=1e-12)


def test_expected_value_is_computed_before_the_current_policy_is_stored():
    tracker = ValenceTracker(EmotionParams(emotion_window=2), horizon=4, dt=1.0)
    tracker.update(0, 0.0, np.zeros(4), np.zeros(4))
    out = tracker.update(1, 0.0, np.zeros(4), np.full(4, -1e6))
    assert out["valence_expected"] == 0.0 and out["valence"] == 0.0


def test_start_up_averages_the_policies_there_are():
    """Each past policy predicts a constant; V^E is their mean, whatever N is."""
    tracker = ValenceTracker(EmotionParams(emotion_window=5), horizon=8, dt=0.5)
    h_n = 4
    consts = [-2.0, -4.0, -6.0, -8.0, -10.0, -12.0, -14.0]
    for t, c in enumerate(consts):
        out = tracker.update(t, 0.0, np.zeros(8), np.full(8, c))
        if t == 0:
            assert out["valence"] == 0.0
            continue
        used = consts[max(0, t - 5):t]
        assert out["valence_expected"] == pytest.approx(np.mean(used) * h_n / (h_n * 0.5))


def test_start_up_rule_after_a_gap():
    tracker = ValenceTracker(EmotionParams(emotion_window=2), horizon=4, dt=0.2)
    tracker.update(0, -1.0, np.full(4, -1.0), np.full(4, -50.0))
    out = tracker.update(3, -2.0, np.full(4, -3.0), np.full(4, -50.0))  # policies 1, 2 missing
    assert out["valence"] == 0.0 and out["valence_onestep"] == 0.0
    assert out["valence_expected"] == out["valence_actual"] == pytest.approx((-2.0 - 6.0) / 0.6)  # ref steps 4, 5
    out = tracker.update(4, -2.0, np.full(4, -3.0), np.full(4, -50.0))  # policy 3 present
    assert out["valence_expected"] == pytest.approx(-50.0 / 0.2)


def test_perfect_predictions_give_zero_valence():
    tracker = ValenceTracker(EmotionParams(), horizon=30, dt=0.2)
    for t in range(20):
        out = tracker.update(t, -3.0, np.full(30, -3.0), np.full(30, -3.0))
        assert out["valence"] == pytest.approx(0.0, abs=1e-9)
        assert out["valence_actual"] == pytest.approx(-15.0)


def test_dt_normalisation_same_per_second_values():
    """g_prag is a per-step value: at rate r per second it is r * dt per step. V must not see dt."""
    rng = np.random.default_rng(6)
    steps = 15
    rate_now = rng.normal(size=steps)
    rate_ref = rng.normal(size=(steps, 10))
    rate_chosen = rng.normal(size=(steps, 10))
    results = []
    for dt in (0.2, 0.1, 0.05):
        tracker = ValenceTracker(EmotionParams(emotion_window=3), horizon=10, dt=dt)
        results.append([tracker.update(t, rate_now[t] * dt, rate_ref[t] * dt, rate_chosen[t] * dt)
                        for t in range(steps)])
    for other in results[1:]:
        for r0, r1 in zip(results[0], other):
            for key in ("valence", "valence_actual", "valence_expected"):
                assert r1[key] == pytest.approx(r0[key], rel=1e-12, abs=1e-12)
    # The undivided one-step valence scales with dt instead.
    assert results[1][5]["valence_onestep"] == pytest.approx(0.5 * results[0][5]["valence_onestep"])
    # Same per-step values, half the dt: valence doubles.
    t1 = ValenceTracker(EmotionParams(emotion_window=3), horizon=10, dt=0.2)
    t2 = ValenceTracker(EmotionParams(emotion_window=3), horizon=10, dt=0.1)
    for t in range(steps):
        o1 = t1.update(t, rate_now[t], rate_ref[t], rate_chosen[t])
        o2 = t2.update(t, rate_now[t], rate_ref[t], rate_chosen[t])
        assert o2["valence"] == pytest.approx(2.0 * o1["valence"], abs=1e-12)


def test_window_equal_to_horizon():
    """N = H: T = {t}, H_N = 1; policy t-n's last used entry is its n-1."""
    tracker = ValenceTracker(EmotionParams(emotion_window=3), horizon=3, dt=1.0)
    for t in range(3):
        out = tracker.update(t, -float(t), np.full(3, -99.0), encoded_policy(t, 3))
    # t = 2: policy 1 entry 0 (step 2) = -1002, policy 0 entry 1 (step 2) = -2.
    assert out["valence_actual"] == -2.0
    assert out["valence_expected"] == pytest.approx((-1002.0 - 2.0) / 2)


def test_tracker_validation():
    with pytest.raises(ValueError):
        ValenceTracker(EmotionParams(emotion_window=5), horizon=4, dt=0.2)
    with pytest.raises(ValueError):
        ValenceTracker(EmotionParams(), horizon=30, dt=0.0)
    tracker = ValenceTracker(EmotionParams(), horizon=30, dt=0.2)
    with pytest.raises(ValueError):
        tracker.update(0, 0.0, np.zeros(29), np.zeros(30))
    with pytest.raises(ValueError):
        tracker.update(0, 0.0, np.zeros(30), np.full(30, np.nan))
    tracker.update(0, 0.0, np.zeros(30), np.zeros(30))
    with pytest.raises(ValueError):
        tracker.update(0, 0.0, np.zeros(30), np.zeros(30))


def test_tracker_copies_its_inputs():
    tracker = ValenceTracker(EmotionParams(emotion_window=1), horizon=2, dt=1.0)
    chosen = np.array([-1.0, -2.0])
    tracker.update(0, 0.0, np.zeros(2), chosen)
    chosen[:] = 0.0
    assert tracker.update(1, 0.0, np.zeros(2), np.zeros(2))["valence_expected"] == -1.5


def test_emotion_params_defaults_and_validation():
    p = EmotionParams()
    assert p.emotion_window == 5 and p.valence_scale == 500.0 and p.labels == LABELS
    for bad in ({"emotion_window": 0}, {"emotion_window": 2.5}, {"valence_scale": 0.0},
                {"valence_scale": float("inf")}, {"labels": ("a", "b")}):
        with pytest.raises(ValueError):
            EmotionParams(**bad)
