"""The safety preference and the other terms of the preference prior (docs/model.md,
"Preferences"): the vectorised kernel against a slow reference, hand-computed values of every
term, and the choice of the planner when every candidate collides."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from aif_controller.model.params import resolve_params
from aif_controller.model.anchors import holds, route_following, route_offset
from aif_controller.model.collision import collision_terms
from aif_controller.model.ego import EgoModel, Other
from aif_controller.model.planner import cem_replan, evaluate
from aif_controller.model import kernels
from aif_controller.model.preferences import curve_speed, ego_terms, lane_term, STARTING_ACCEL
from aif_controller.model.safety import safety_terms
from reference.production import safety_deficit
from aif_controller.model.road import Road
from aif_controller.model.rules import StopLine

ROOT = Path(__file__).resolve().parents[1]
P = resolve_params().driver
L, W = 4.2, 1.72


@pytest.fixture(scope="module")
def road():
    return Road.from_net_file(ROOT / "sumo_nets" / "two_lane_road" / "two_lane_road.net.xml")


def _slow_deficit(ego, other, params, o_len=L, o_wid=W):
    """One ego state (5,) and one other state (>= 4,): (deficit, in_path) by brute force.

    The path is sampled every centimetre along the circle the steering angle gives, up to a
    quarter turn ahead (the near half circle); the worst case is integrated in time steps of
    0.1 ms."""
    x0, y0, th, ve, delta = ego
    kappa = math.sin(math.atan(0.5 * math.tan(delta))) / (0.5 * params.wheelbase_ratio * L)
    end = 200.0 if abs(kappa) < 1e-9 else min(200.0, 0.5 * math.pi / abs(kappa))
    s = np.arange(-20.0, end, 0.01)
    if abs(kappa) < 1e-9:
        px, py, ph = s, np.zeros_like(s), np.zeros_like(s)
    else:
        px, py, ph = np.sin(kappa * s) / kappa, (1 - np.cos(kappa * s)) / kappa, kappa * s
    c, sn = math.cos(th), math.sin(th)
    dx, dy = other[0] - x0, other[1] - y0
    lx, ly = c * dx + sn * dy, -sn * dx + c * dy
    j = int(np.argmin((px - lx) ** 2 + (py - ly) ** 2))
    d = -math.sin(ph[j]) * (lx - px[j]) + math.cos(ph[j]) * (ly - py[j])
    sj = s[j]
    if j == len(s) - 1:  # beyond the quarter turn
        return 0.0, False
    half_len, half_wid = 0.5 * (L + o_len), 0.5 * (W + o_wid)
    if not (sj >= -half_len and abs(d) <= half_wid + params.safety_lateral_margin):
        return 0.0, False
    cos_rel = math.cos(other[2] - th - ph[j])
    vo = other[3] * cos_rel
    a = (params.safety_decel_lead if cos_rel > 0.5 else
         params.safety_decel_oncoming if cos_rel < -0.5 else params.safety_decel_crossing)
    dt = 1e-4
    xe, xo, v1, v2, t, gap = 0.0, sj - half_len, ve, vo, 0.0, sj - half_len
    while v1 > 0 or v2 != 0:
        if t >= params.safety_response_time:
            v1 = max(v1 - params.safety_brake * dt, 0.0)
        v2 = math.copysign(max(abs(v2) - a * dt, 0.0), v2)
        xe += v1 * dt
        xo += v2 * dt
        t += dt
        gap = min(gap, xo - xe)
    return max(params.safety_min_gap - gap, 0.0), True


def test_safety_deficit_matches_a_slow_reference():
    rng = np.random.default_rng(11)
    m, h, n = 3, 4, 12
    ego = np.zeros((m, h, 5))
    ego[..., 0] = rng.uniform(-5, 5, (m, h))
    ego[..., 1] = rng.uniform(-2, 2, (m, h))
    ego[..., 2] = rng.uniform(-0.3, 0.3, (m, h))
    ego[..., 3] = rng.uniform(0, 25, (m, h))
    ego[..., 4] = rng.choice([0.0, 0.02, -0.04, 0.08], (m, h))
    traj = np.zeros((n, h, 7))
    traj[..., 0] = rng.uniform(-3, 60, (n, h))
    traj[..., 1] = rng.uniform(-4, 4, (n, h))
    traj[..., 2] = rng.uniform(-np.pi, np.pi, (n, h))
    traj[..., 3] = rng.uniform(0, 25, (n, h))
    fast, _ = safety_deficit(ego, L, W, traj, L, W, P)
    checked = in_path = 0
    for i in range(m):
        for k in range(h):
            for p in range(n):
                slow, inside = _slow_deficit(ego[i, k], traj[p, k], P)
                assert fast[i, k, p] == pytest.approx(slow, abs=0.02), (i, k, p)
                checked += 1
                in_path += inside
    assert in_path > 10  # the random states exercise the in-path branch too


def _state(x, y=0.0, heading=0.0, v=0.0, delta=0.0):
    return np.array([[[x, y, heading, v, delta]]], dtype=float)


def _particle(x, y=0.0, heading=0.0, v=0.0):
    return np.array([[[x, y, heading, v, 0.0, 0.0, 0.0]]])


def test_safety_deficit_by_hand():
    # a stopped car 30 m ahead (centre to centre): gap 25.8 m; at 15 m/s the ego needs
    # 15 * 1 + 15^2 / 16 = 29.06 m plus the 2 m minimum gap: 5.26 m short
    d, _ = safety_deficit(_state(0, v=15), L, W, _particle(30), L, W, P)
    assert d[0, 0, 0] == pytest.approx(15 + 225 / 16 + 2 - 25.8, abs=1e-4)
    # the same car moving at 15 m/s and braking at 8 m/s^2: the ego loses only its response
    # distance, 15 m, and keeps 10.8 m > 2 m: safe
    d, _ = safety_deficit(_state(0, v=15), L, W, _particle(30, v=15), L, W, P)
    assert d[0, 0, 0] == 0.0
    # an oncoming car at 15 m/s 80 m ahead: it needs 225 / 8 = 28.1 m to stop, the ego 29.06 m:
    # 75.8 - 57.2 = 18.6 m left: safe; at 50 m it is 50 - 4.2 - 57.19 - 2 short
    d, _ = safety_deficit(_state(0, v=15), L, W, _particle(80, heading=np.pi, v=15), L, W, P)
    assert d[0, 0, 0] == 0.0
    d, _ = safety_deficit(_state(0, v=15), L, W, _particle(50, heading=np.pi, v=15), L, W, P)
    assert d[0, 0, 0] == pytest.approx(15 + 225 / 16 + 225 / 8 + 2 - 45.8, abs=1e-3)
    # in the next lane (3.65 m to the left) it is out of the path
    d, _ = safety_deficit(_state(0, v=15), L, W, _particle(50, 3.65, np.pi, 15), L, W, P)
    assert d[0, 0, 0] == 0.0
    # on a left bend the path curves towards a car the straight line would miss
    delta = math.atan(2 * math.tan(math.asin(0.5 * P.wheelbase_ratio * L / 100.0)))  # radius 100 m
    x, y = 100 * math.sin(0.3), 100 * (1 - math.cos(0.3))  # 30 m along the arc
    d, _ = safety_deficit(_state(0, v=15, delta=delta), L, W, _particle(x, y, 0.3), L, W, P)
    assert d[0, 0, 0] == pytest.approx(15 + 225 / 16 + 2 - 25.8, abs=0.02)
    d, _ = safety_deficit(_state(0, v=15), L, W, _particle(x, y, 0.3), L, W, P)
    assert d[0, 0, 0] == 0.0


def test_every_term_of_the_preference_prior_by_hand(road):
    near = road.segments_near([0.0, -1.825], 200.0)
    route = near[[road.lane_ids[road.seg_lane[s]] == "east_0" for s in near]]
    ego = EgoModel(road, L, W, 15.0, route, near)

    def g(x, y, v, a=0.0, w=0.0, heading=0.0):
        return float(ego_terms(ego, np.array([[x, y, heading, v, 0.0]]), np.array([[a, w]]), P)[0])

    assert g(0, -1.825, 15) == pytest.approx(0.0)  # on the lane centre at v_des: the maximum
    assert g(0, -1.825, 14) == pytest.approx(-1 / (2 * 0.5 ** 2))  # speed: -2
    assert g(0, -1.825, 15, a=1.0) == pytest.approx(-1 / (2 * 0.1 ** 2))  # acceleration: -50
    assert g(0, -1.825, 15, a=-3.0) == pytest.approx(-(2 * 3 - 1) / (2 * 0.1 ** 2))  # linear: -250
    assert g(0, -1.825, 15, w=0.05) == pytest.approx(-0.0025 / (2 * 0.02 ** 2))  # steering rate: -3.125
    assert g(0, -1.825, 15, w=-0.1) == pytest.approx(-(2 * 0.05 * 0.1 - 0.0025) / (2 * 0.02 ** 2))  # -9.375
    # a curve of radius 10 m allows sqrt(2.5 * 10) = 5 m/s: the shortfall from v_des counts up to
    # 5 m/s, the excess beyond; standing still costs as much as anywhere
    v_c = float(curve_speed(0.1, P))
    assert v_c == pytest.approx(5.0)
    comfort = P.kernel.comfort

    def speed_term(v, v_des, _params, v_curve=np.inf):  # the kernels' speed term of one speed
        return kernels.preferences._speed(v, v_des, float(v_curve), comfort.sigma2_v, comfort.q_v)

    assert float(speed_term(5.0, 15.0, P, v_c)) == pytest.approx(-100 / (2 * 0.5 ** 2))
    assert float(speed_term(7.0, 15.0, P, v_c)) == pytest.approx(-(100 + 4) / (2 * 0.5 ** 2))
    assert float(speed_term(0.0, 15.0, P, v_c)) == pytest.approx(float(speed_term(0.0, 15.0, P)))
    assert float(speed_term(15.0, 15.0, P, curve_speed(0.0, P))) == 0.0
    # beyond 10 m/s of shortfall the speed term grows linearly: standing at v_des = 25 m/s costs
    # (2 * 10 * 25 - 100) / (2 * 0.5^2) = 800, less than the opposite lane (1000)
    assert float(speed_term(0.0, 25.0, P)) == pytest.approx(-800.0)
    assert g(0, -1.825 + 0.9125, 15) == pytest.approx(0.5 * P.g_lane_change)  # half-way to the edge
    assert g(0, 1.825, 15) == pytest.approx(P.g_lane_change)  # opposite lane
    assert g(0, 10.0, 15) == pytest.approx(P.g_lane_change + P.g_off_road)  # off the road
    # collision: once, at the first overlap, weight x g_C x max(dv / 10, 0.2)
    ego_traj = np.array([[[0, -1.825, 0, 15, 0], [3, -1.825, 0, 15, 0]]], dtype=float)
    traj = np.array([[[3.5, -1.825, 0, 0, 0, 0, 0]] * 2])
    other = Other("o", traj, np.array([1.0]), L, W)
    gc, _ = collision_terms(ego_traj, L, W, [other], P)
    assert gc[0].tolist() == pytest.approx([P.g_collision * 1.5, 0.0])
    # safety: in contact at both steps, a full violation at both (it does not end on impact),
    # and the trip has ended: the speed counts as a standstill's, -(2*10*15 - 100) / (2 * 0.5^2)
    gs = safety_terms(ego_traj, L, W, 15.0, [other], P)
    assert gs[0].tolist() == pytest.approx([P.g_safety - 400.0, P.g_safety - 400.0])
    # 20 m ahead at 10 m/s: 10 + 100/16 + 2 - 15.8 = 2.45 m short, u = 2.45 / 5
    far = Other("o", np.array([[[20.0, -1.825, 0, 0, 0, 0, 0]]]), np.array([1.0]), L, W)
    gs = safety_terms(np.array([[[0, -1.825, 0, 10, 0]]], dtype=float), L, W, 10.0, [far], P)
    assert gs[0, 0] == pytest.approx(P.g_safety * 2.45 / P.safety_deficit_scale, rel=1e-4)
    assert P.g_safety < 0 and P.g_collision < 0 and P.g_lane_change < 0 and P.g_off_road < 0


def _oncoming_lorry(road, distance: float):
    """The ego at 17.88 m/s in east_0 and an oncoming lorry as wide as the road (10 m x 9 m), its
    centre ``distance`` m ahead at 17.88 m/s, its particles spread over 1 m across: the ego's
    state, its EgoModel and the lorry."""
    ego_state = np.array([0.0, -1.825, 0.0, 17.88, 0.0])
    near = road.segments_near(ego_state[:2], 200.0)
    route = near[[road.lane_ids[road.seg_lane[s]] == "east_0" for s in near]]
    ego = EgoModel(road, L, W, 17.88, route, near)
    n = 11
    t = P.dt * np.arange(1, P.horizon + 1)
    traj = np.zeros((n, P.horizon, 7))
    traj[..., 0] = distance - 17.88 * t[None]
    traj[..., 1] = np.linspace(-0.5, 0.5, n)[:, None]
    traj[..., 2] = np.pi
    traj[..., 3] = 17.88
    return ego_state, ego, [Other("o", traj, np.full(n, 1 / n), 10.0, 9.0)]


@pytest.mark.parametrize("y0", [-1.825 + 2.1, -1.825 - 1.2])
def test_holds_keep_the_present_lateral_offset_then_return(road, y0):
    """An ego 2.1 m left (half in the opposite lane) or 1.2 m right of its lane centre: each
    hold keeps that offset for its duration (docs/model.md, Policy search and surprise), then
    heads back to the lane; within 0.5 m of the centre there is none."""
    ego_state = np.array([0.0, y0, 0.0, 15.0, 0.0])
    near = road.segments_near(ego_state[:2], 200.0)
    ego = EgoModel(road, L, W, 15.0, near[[road.lane_ids[road.seg_lane[s]] == "east_0"
                                           for s in near]], near)
    assert route_offset(ego_state, ego) == pytest.approx(y0 + 1.825, abs=1e-6)
    profiles = holds(ego_state, ego, P)
    assert len(profiles) == 3
    for profile, steps in zip(profiles, (5, 10, 15)):
        np.testing.assert_allclose(profile[:steps], y0 + 1.825)
        assert np.all(profile[steps:] == 0.0)
        traj = evaluate(ego_state, route_following(ego_state, ego, P, offset=profile)[None], ego,
                        [], np.zeros(P.horizon), P).ego_traj[0]
        assert np.all(np.abs(traj[:steps, 1] - y0) < 0.05)  # held
        assert abs(traj[-1, 1] + 1.825) < 0.5 * abs(y0 + 1.825)  # and on the way back
    near_centre = ego_state.copy()
    near_centre[1] = -1.825 + 0.4
    assert holds(near_centre, ego, P) == []


def test_when_every_candidate_collides_the_chosen_policy_brakes(road):
    # an oncoming lorry as wide as the road, its centre 50 m ahead, closes at 36 m/s: no swerve
    # misses it, and only braking lowers the impact speed (the impact comes after 1.2 s; the
    # jerk limit takes 0.6 s of them to build up the braking, docs/model.md "Motor limits")
    ego_state, ego, others = _oncoming_lorry(road, 50.0)
    keep = np.zeros((P.horizon, 2))
    chosen, _ = cem_replan(ego_state, keep, ego, others, np.zeros(P.horizon), P,
                           np.random.default_rng(0), P.cem_iterations_replan)
    ev = evaluate(ego_state, np.stack([chosen, keep]), ego, others, np.zeros(P.horizon), P)
    assert all(h.all() for h in ev.hit[0])  # every particle is hit by both
    # it brakes from the start as hard as the jerk limit allows
    assert np.all(ev.policies[0, :3, 0] <= -P.jerk_max * P.dt * np.arange(1, 4) + 0.5)
    # and its impact comes later and slower than keeping the speed
    first = np.argmax(ev.g_collision != 0, axis=1)
    assert first[0] > first[1]
    assert ev.ego_traj[0, first[0], 3] < ev.ego_traj[1, first[1], 3] - 3.0


@pytest.mark.parametrize("distance", [20.0, 30.0, 40.0])
def test_a_certain_collision_is_mitigated_not_driven_into(road, distance):
    """The oncoming lorry of the test above, 0.2 to 1 s away: every candidate collides, and the
    chosen policy's impact speed is no higher than hard braking's. Before the comfort terms
    after a predicted contact counted as a standstill's (none), the braking beyond the impact
    cost more than the lower impact speed saved, and the ego hit it at 17.88 m/s without
    braking (hard braking: 10.2 to 16.4 m/s)."""
    ego_state, ego, others = _oncoming_lorry(road, distance)
    keep = np.zeros((P.horizon, 2))
    chosen, _ = cem_replan(ego_state, keep, ego, others, np.zeros(P.horizon), P,
                           np.random.default_rng(0), P.cem_iterations_replan)
    hard = route_following(ego_state, ego, P, brake=8.0)
    ev = evaluate(ego_state, np.stack([chosen, hard]), ego, others, np.zeros(P.horizon), P)
    assert all(h.all() for h in ev.hit[0])  # both hit every particle
    first = np.argmax(ev.g_collision != 0, axis=1)
    impact = ev.ego_traj[np.arange(2), first, 3]
    assert impact[0] <= impact[1] + 0.1
    assert impact[1] < 17.88 - 1.0  # braking does lower it


def test_comfort_counts_only_in_the_futures_without_a_contact():
    """With the probability q of a contact somewhere in the horizon, every action's comfort
    residual is removed with weight q (docs/model.md, Safety preference): in a future that ends
    in a crash, braking costs nothing."""
    ego_traj = np.array([[[0, -1.825, 0, 15, 0], [3, -1.825, 0, 15, 0], [6, -1.825, 0, 15, 0]]],
                        dtype=float)
    # one particle in contact from step 0, one 200 m away; weights 0.25 and 0.75
    traj = np.array([[[3.5, -1.825, 0, 0, 0, 0, 0]] * 3, [[206.0, -1.825, 0, 0, 0, 0, 0]] * 3])
    other = Other("o", traj, np.array([0.25, 0.75]), L, W)
    actions = np.array([[[-2.0, 0.0], [-3.0, 0.0], [-4.0, 0.1]]])
    plain = safety_terms(ego_traj, L, W, 15.0, [other], P)
    with_actions = safety_terms(ego_traj, L, W, 15.0, [other], P, actions=actions)
    g_a = -(2 * 1 * np.array([2.0, 3.0, 4.0]) - 1) / (2 * P.pref_sigma_accel ** 2)
    g_w = np.array([0.0, 0.0, -(2 * 0.05 * 0.1 - 0.0025) / (2 * P.pref_sigma_steer_rate ** 2)])
    np.testing.assert_allclose(with_actions[0] - plain[0], -0.25 * (g_a + g_w))
    # a contact only at the last step removes them all the same
    late = np.array([[[60.0, -1.825, 0, 0, 0, 0, 0]] * 2 + [[9.5, -1.825, 0, 0, 0, 0, 0]]])
    other = Other("o", late, np.array([1.0]), L, W)
    plain = safety_terms(ego_traj, L, W, 15.0, [other], P)
    with_actions = safety_terms(ego_traj, L, W, 15.0, [other], P, actions=actions)
    np.testing.assert_allclose(with_actions[0] - plain[0], -(g_a + g_w))


def test_standing_inside_a_junction_costs_g_junction_standing():
    road = Road.from_net_file(ROOT / "sumo_nets" / "priority_crossing" / "priority_crossing.net.xml")
    lanes = np.array(road.lane_ids)
    internal = np.flatnonzero(np.char.startswith(lanes[road.seg_lane], ":"))
    g = internal[np.argmax(road.seg_len[internal])]  # the longest junction segment
    approach = np.flatnonzero(~np.char.startswith(lanes[road.seg_lane], ":"))[0]
    route = np.array([g, approach])
    ego = EgoModel(road, L, W, 10.0, route, route)

    def lane_g(seg, v):
        mid = road.seg_a[seg] + 0.5 * road.seg_len[seg] * road.seg_dir[seg]
        state = np.array([[mid[0], mid[1], road.seg_heading[seg], v, 0.0]])
        return float(lane_term(ego, state, P)[0][0])

    # on the junction's lane centre: nothing below the standing speed but the standing term
    assert lane_g(g, 0.5) - lane_g(g, 2.0) == pytest.approx(P.g_junction_standing)
    assert lane_g(g, P.junction_standing_speed) == pytest.approx(lane_g(g, 2.0))
    # on a normal lane standing costs nothing of its own
    assert lane_g(approach, 0.0) == pytest.approx(lane_g(approach, 2.0))

    # starting up is not standing: a slow state reached accelerating at STARTING_ACCEL or more
    # costs nothing, one reached coasting or braking does
    mid = road.seg_a[g] + 0.5 * road.seg_len[g] * road.seg_dir[g]
    slow = np.array([[mid[0], mid[1], road.seg_heading[g], 0.5, 0.0]] * 3)
    accel = np.array([STARTING_ACCEL, STARTING_ACCEL - 0.01, -2.0])
    got = lane_term(ego, slow, P, accel=accel)[0] - lane_g(g, 2.0)
    np.testing.assert_allclose(got, [0.0, P.g_junction_standing, P.g_junction_standing], atol=1e-9)


def test_standing_with_the_front_over_a_stop_line_costs_only_without_a_rule_to_wait():
    """The front past the stop line, or within ``line_standing_distance`` before it, counts as in
    the junction, unless a rule (red, stop, yield) tells the ego to wait at that line: then
    entering is no cheaper than waiting there."""
    road = Road.from_net_file(ROOT / "sumo_nets" / "priority_crossing" / "priority_crossing.net.xml")
    lane = road.lane_index("west_in_0")
    segs = road.lane_segments(lane)
    end = road.seg_b[segs[-1]]
    d = road.seg_dir[segs[-1]]
    state = np.array([[*(end - (0.5 * L - 0.2) * d), np.arctan2(d[1], d[0]), 0.0, 0.0]])
    red = StopLine(end, d, "red")
    for stop, cost in ((None, P.g_junction_standing), (red, 0.0)):
        ego = EgoModel(road, L, W, 10.0, segs, segs, stop)
        moving = state.copy()
        moving[0, 3] = 2.0
        standing_g = lane_term(ego, state, P)[0][0] - lane_term(ego, moving, P)[0][0]
        assert standing_g == pytest.approx(cost)
    # and so does the front within line_standing_distance before the line without a rule (at
    # the line, nothing on its lane is ahead of the ego to wait for); farther back, nothing
    heading = np.arctan2(d[1], d[0])
    for front_gap, rule_free_cost in ((P.line_standing_distance - 0.1, P.g_junction_standing),
                                      (P.line_standing_distance + 0.1, 0.0)):
        at = np.array([[*(end - (0.5 * L + front_gap) * d), heading, 0.0, 0.0]])
        moving = at.copy()
        moving[0, 3] = 2.0
        for stop, cost in ((None, rule_free_cost), (red, 0.0)):
            ego = EgoModel(road, L, W, 10.0, segs, segs, stop)
            standing_g = lane_term(ego, at, P)[0][0] - lane_term(ego, moving, P)[0][0]
            assert standing_g == pytest.approx(cost), (front_gap, stop)
