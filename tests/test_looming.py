"""Looming perception (docs/model.md, "Looming perception"): the visual angle and its rate
against the geometry and its finite differences, the detection threshold, the epistemic value
against a Monte Carlo estimate of the information gain, and a belief that tracks a vehicle from
looming observations alone."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aif_controller.model import looming as lm
from aif_controller.model.driver import Driver, Percept
from aif_controller.model.params import resolve_params
from aif_controller.model.ego import Other
from aif_controller.model.road import Road
from reference import looming as r_looming

NET = Path(__file__).resolve().parents[1] / "sumo_nets" / "two_lane_road" / "two_lane_road.net.xml"
P = resolve_params([("observation_model", "looming", "test")]).driver
W = 1.8


def _random_pairs(rng, n):
    ego = np.column_stack([rng.uniform(-50, 50, n), rng.uniform(-50, 50, n), rng.uniform(-np.pi, np.pi, n),
                           rng.uniform(0, 25, n), np.zeros(n)])
    other = np.column_stack([ego[:, 0] + rng.uniform(-80, 80, n), ego[:, 1] + rng.uniform(-80, 80, n),
                             rng.uniform(-np.pi, np.pi, n), rng.uniform(0, 25, n)])
    return ego, other


def _moved(s, t):
    out = s.copy()
    out[..., 0] += t * s[..., 3] * np.cos(s[..., 2])
    out[..., 1] += t * s[..., 3] * np.sin(s[..., 2])
    return out


def test_visual_angle_is_the_angle_subtended_and_its_rate_the_finite_difference():
    ego, other = _random_pairs(np.random.default_rng(0), 200)
    phi, phi_dot, psi, rng = lm.angle_and_rate(ego, other, W)
    # the angle between the rays to the two edges of a width W across the line of sight
    r = other[:, :2] - ego[:, :2]
    n = np.column_stack([-r[:, 1], r[:, 0]]) / np.linalg.norm(r, axis=1)[:, None]
    a, b = r + 0.5 * W * n, r - 0.5 * W * n
    cos = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    assert np.allclose(phi, np.arccos(cos), rtol=1e-9, atol=1e-12)
    assert np.allclose(psi, np.arctan2(r[:, 1], r[:, 0]))
    h = 1e-4
    fd = (lm.angle_and_rate(_moved(ego, h), _moved(other, h), W)[0]
          - lm.angle_and_rate(_moved(ego, -h), _moved(other, -h), W)[0]) / (2 * h)
    assert np.allclose(phi_dot, fd, rtol=1e-5, atol=1e-9)
    assert np.any(phi_dot > 0) and np.any(phi_dot < 0)


@pytest.mark.parametrize("gap", [20.0, 60.0, 150.0])
def test_below_the_threshold_no_approach_is_seen(gap):
    # a lead vehicle gap m ahead, the ego closing in at just below and above the smallest
    # detectable closing speed phi_dot_0 (gap^2 + W^2/4) / W
    v_min = P.looming_threshold * (gap ** 2 + W ** 2 / 4) / W
    ego = np.array([0.0, 0.0, 0.0, 20.0, 0.0])
    for factor, seen in ((0.98, False), (1.02, True)):
        other = np.array([gap, 0.0, 0.0, 20.0 - factor * v_min])
        h = lm.mean_observation(ego, other, W, P)
        true = lm.angle_and_rate(ego, other, W)[1]
        assert true > 0  # it looms
        assert (h[2] == true) if seen else (h[2] == 0.0)
        assert h[1] == pytest.approx(2 * np.arctan(W / (2 * gap)))
    # moving away just as fast is seen too (the rate is negative)
    other = np.array([gap, 0.0, 0.0, 20.0 + 1.02 * v_min])
    assert lm.mean_observation(ego, other, W, P)[2] < -P.looming_threshold


def _mc_information_gain(hx, weights, params, rng, k=8000):
    """Monte Carlo estimate of I(s; o) for s the particles (weights) and o = h(s) + noise:
    E[ln p(o | s) - ln p(o)], p(o) the mixture over the particles."""
    sd = lm.sigma(params)
    i = rng.choice(len(hx), size=k, p=weights)
    o = hx[i] + sd * rng.standard_normal((k, 4))
    out = np.empty(k)
    for lo in range(0, k, 2000):
        d = lm.residual(o[lo:lo + 2000, None], hx[None])  # (2000, P, 4)
        ll = -0.5 * np.sum((d / sd) ** 2, axis=-1)
        top = ll.max(axis=1, keepdims=True)
        log_mix = top[:, 0] + np.log(np.exp(ll - top) @ weights)
        own = -0.5 * np.sum((lm.residual(o[lo:lo + 2000], hx[i[lo:lo + 2000]]) / sd) ** 2, axis=-1)
        out[lo:lo + 2000] = own - log_mix
    return out.mean(), out.std() / np.sqrt(k)


def test_epistemic_value_matches_monte_carlo_and_depends_on_the_policy():
    rng = np.random.default_rng(4)
    n, h = 800, 3
    # an oncoming car about 45 m ahead: its range, lateral position, speed and heading uncertain
    t = P.dt * np.arange(1, h + 1)
    traj = np.zeros((n, h, 7))
    x0 = 45.0 + rng.normal(0, 1.0, n)
    v = 17.0 + rng.normal(0, 1.0, n)
    traj[..., 0] = x0[:, None] - v[:, None] * t
    traj[..., 1] = 1.8 + rng.normal(0, 0.12, n)[:, None]
    traj[..., 2] = np.pi + rng.normal(0, 0.005, n)[:, None]
    traj[..., 3] = v[:, None]
    weights = np.full(n, 1.0 / n)
    other = Other("o", traj, weights, 4.2, W)
    # two policies: keep 17 m/s, or brake hard (farther away, so the same spread of the range
    # spreads the visual angle less)
    ego = np.zeros((2, h, 5))
    for m, a in enumerate((0.0, -8.0)):
        vel = np.maximum(17.0 + a * t, 0)
        ego[m, :, 0] = np.cumsum(vel * P.dt)
        ego[m, :, 3] = vel
    g = lm.epistemic_value(ego, [other], P)
    assert g.shape == (2, h)
    assert g[0, -1] > 1.05 * g[1, -1]  # the policy changes what the driver expects to learn
    for m, k in ((0, 0), (0, h - 1), (1, h - 1)):
        hx = lm.mean_observation(ego[m, k][None], traj[:, k], W, P)
        mc, se = _mc_information_gain(hx, weights, P, rng)
        assert g[m, k] == pytest.approx(mc, abs=4 * se + 0.03 * mc), (m, k, g[m, k], mc)


def test_below_the_threshold_the_rate_carries_no_information():
    rng = np.random.default_rng(8)
    n = 1000
    # a car 150 m ahead, slightly faster or slower than the ego: its rate below the threshold
    p = np.zeros((n, 1, 7))
    p[:, 0, 0] = 150.0 + rng.normal(0, 3.0, n)
    p[:, 0, 1] = rng.normal(0, 0.3, n)
    p[:, 0, 3] = 20.0 + rng.normal(0, 2.0, n)
    weights = np.full(n, 1.0 / n)
    ego = np.array([[[0.0, 0.0, 0.0, 20.0, 0.0]]])
    hx = lm.mean_observation(ego[0, 0], p[:, 0], W, P)
    assert np.all(hx[:, 2] == 0.0)
    g = lm.epistemic_value(ego, [Other("o", p, weights, 4.2, W)], P)[0, 0]
    mc, se = _mc_information_gain(hx, weights, P, rng)
    assert g == pytest.approx(mc, abs=4 * se + 0.03 * mc)
    # without the threshold the rate would have told the speed
    no_threshold = resolve_params([("observation_model", "looming", "t"), ("looming_threshold", "0", "t")]).driver
    assert lm.epistemic_value(ego, [Other("o", p, weights, 4.2, W)], no_threshold)[0, 0] > g + 0.005


def test_a_belief_from_looming_observations_tracks_an_oncoming_car():
    road = Road.from_net_file(NET)
    params = resolve_params([("observation_model", "looming", "test"), ("v_des", "17.88", "test")])
    d = Driver(road, params, 4.2, 1.72, 17.88, np.random.default_rng(0), np.random.default_rng(1),
               route=("east",))
    ego = np.array([0.0, -1.825, 0.0, 17.88, 0.0])
    other = np.array([120.0, 1.825, np.pi, 15.0])
    for k in range(13):  # from 120 m to 35 m apart
        if k:
            ego = r.ego_plan[0].copy()
            other = other + np.array([-15.0 * params.driver.dt, 0, 0, 0])
        r = d.step(k, ego, [Percept("o", other, 4.2, 1.72)])
        assert not r.values.belief_reset
    mean = d.tracked["o"].mean_state()
    assert abs(mean[0] - other[0]) < 1.5 and abs(mean[1] - other[1]) < 0.5
    assert abs(mean[3] - 15.0) < 2.0
    assert np.isfinite(r.values.g_epist) and r.values.g_epist > 0


def test_jacobian_is_the_finite_difference_of_the_observation():
    ego, other = _random_pairs(np.random.default_rng(2), 100)
    j = r_looming.analytic_jacobian(ego, other, W, P.looming_threshold)
    seen = np.abs(lm.angle_and_rate(ego, other, W)[1]) >= 1.5 * P.looming_threshold
    for c, h in enumerate((1e-4, 1e-4, 1e-6, 1e-4)):
        up, down = other.copy(), other.copy()
        up[:, c] += h
        down[:, c] -= h
        fd = lm.residual(lm.mean_observation(ego, up, W, P), lm.mean_observation(ego, down, W, P)) / (2 * h)
        assert np.allclose(j[seen, :, c], fd[seen], rtol=1e-4, atol=1e-9), c
    slow = lm.angle_and_rate(ego, other, W)[1]
    below = np.abs(slow) < P.looming_threshold
    assert np.all(j[below, 2] == 0.0)


def test_epistemic_kernel_matches_the_reference():
    rng = np.random.default_rng(6)
    for case in range(5):
        ego = np.zeros((7, 12, 5))
        ego[..., 0] = rng.uniform(-20, 20, (7, 12))
        ego[..., 1] = rng.uniform(-5, 5, (7, 12))
        ego[..., 2] = rng.uniform(-np.pi, np.pi, (7, 12))
        ego[..., 3] = rng.uniform(0, 25, (7, 12))
        traj = np.zeros((40, 12, 7))
        traj[..., 0] = rng.uniform(-100, 100) + rng.normal(0, 2, (40, 12))
        traj[..., 1] = rng.uniform(-100, 100) + rng.normal(0, 0.5, (40, 12))
        traj[..., 2] = rng.uniform(-np.pi, np.pi) + rng.normal(0, 0.05, (40, 12))
        traj[..., 3] = np.abs(rng.uniform(0, 25) + rng.normal(0, 1, (40, 12)))
        others = [Other("o", traj, rng.dirichlet(np.ones(40)), 4.2, W)]
        fast = lm.epistemic_value(ego, others, P)
        # the reference's Jacobian is the finite difference of the observation
        want = r_looming.epistemic_value(ego, others, lm.sigma(P), P.looming_threshold)
        assert np.allclose(fast, want, rtol=1e-5, atol=1e-7)
