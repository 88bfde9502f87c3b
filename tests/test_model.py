"""The driver model on the shipped straight road, without SUMO: belief, norms, planner, surprise."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely

from aif_controller.model import belief as bf
from aif_controller.model.driver import Driver, Percept
from aif_controller.model.norms import NormContext, norm_context, state_compliance
from aif_controller.model.params import resolve_params
from aif_controller.model.anchors import _route_track
from aif_controller.model.collision import collision_terms
from aif_controller.model.ego import EgoModel, Other, share_segment_arrays
from aif_controller.model.planner import evaluate, extend_reference
from aif_controller.model.preferences import _lane_rows
from aif_controller.model.road import Road
from reference.geometry import box_corners, boxes_overlap

ROOT = Path(__file__).resolve().parents[1]
ROAD_NET = ROOT / "sumo_nets" / "two_lane_road" / "two_lane_road.net.xml"
P = resolve_params().driver


@pytest.fixture(scope="module")
def road():
    return Road.from_net_file(ROAD_NET)


def oncoming(x, y=1.825):
    return np.array([x, y, np.pi, 17.88])


def test_particle_filter_tracks_constant_velocity(road):
    rng = np.random.default_rng(1)
    obs_rng = np.random.default_rng(2)
    ego = np.array([0.0, -1.825, 0.0, 17.88, 0.0])
    truth = oncoming(150.0)
    b = None
    errors = []
    for k in range(25):
        truth = truth + np.array([-17.88 * P.dt, 0, 0, 0])
        obs = bf.observe(truth, P, obs_rng)
        ctx = norm_context(road, obs, 4.2, 1.72, ego, {}, 130.0)
        cap = state_compliance(road, ctx, obs, P)
        if b is None:
            b = bf.init_belief(obs, P, rng, 4.2, 1.72)
        else:
            b, reset = bf.update(b, obs, road, ctx, cap, P, rng)
            assert not reset
        m = b.mean_state()
        errors.append(np.hypot(*(m[:2] - truth[:2])))
        assert abs(m[3] - truth[3]) < 1.0
    # stated error: the posterior mean stays within 0.5 m of the truth after the first second
    assert max(errors[5:]) < 0.5


def test_all_weights_underflow_resets_without_nan(road):
    rng = np.random.default_rng(0)
    obs = oncoming(100.0)
    ctx = norm_context(road, obs, 4.2, 1.72, np.zeros(5), {}, 130.0)
    b = bf.init_belief(obs, P, rng, 4.2, 1.72)
    far = oncoming(40.0)  # 60 m away from every particle: every weight underflows
    b2, reset = bf.update(b, far, road, ctx, 1.0, P, rng)
    assert reset
    assert np.all(np.isfinite(b2.particles)) and np.all(np.isfinite(b2.weights))
    assert abs(b2.mean_state()[0] - 40.0) < 1.0


def _predict(road, obs, ego, seed=0):
    rng = np.random.default_rng(seed)
    ctx = norm_context(road, obs, 4.2, 1.72, ego, {}, 130.0)
    cap = state_compliance(road, ctx, obs, P)
    b = bf.init_belief(obs, P, rng, 4.2, 1.72)
    return cap, bf.predict(b, road, ctx, cap, P.horizon, P, rng)


def test_compliant_predictions_stay_in_lane_and_violation_loses_trust(road):
    ego = np.array([0.0, -1.825, 0.0, 17.88, 0.0])
    cap_ok, in_lane = _predict(road, oncoming(150.0), ego)
    assert cap_ok == 1.0
    y = in_lane[:, :, 1]
    # compliant: (almost) every predicted centre stays in the westbound lane over 6 s
    assert np.mean((y > 0.0) & (y < 3.65)) > 0.95
    # across the centre line (centre in the opposite lane): gross violation, kinematic predictions
    cap_bad, crossed = _predict(road, np.array([150.0, -0.3, np.pi - 0.1, 17.88]), ego)
    assert cap_bad == P.norm_p_gross
    spread_ok = in_lane[:, -1, 1].std()
    spread_bad = crossed[:, -1, 1].std()
    assert spread_bad > 3 * spread_ok


def test_compliance_matches_a_shapely_reference(road):
    rng = np.random.default_rng(3)
    states = np.c_[rng.uniform(0, 300, 400), rng.uniform(-6, 6, 400),
                   rng.choice([0.0, np.pi], 400) + rng.normal(0, 0.2, 400), np.full(400, 10.0)]
    # every lane of the road scored (norm_context keeps only the lanes ahead of one vehicle)
    ctx = NormContext(np.arange(len(road.seg_a)), np.zeros(0, dtype=int), 0.0, 4.2, 1.72)
    fast = [state_compliance(road, ctx, s, P) for s in states]
    east = shapely.box(-600, -3.65, 1000, 0.0)
    west = shapely.box(-600, 0.0, 1000, 3.65)
    for s, f in zip(states, fast):
        foot = shapely.Polygon(box_corners(*s[:3], 4.2, 1.72))
        eastbound = np.cos(s[2]) > np.cos(np.radians(60))
        westbound = np.cos(s[2]) < -np.cos(np.radians(60))
        own = east if eastbound else west if westbound else None
        centre = shapely.Point(s[:2])
        if own is None or not own.covers(centre):
            expected = P.norm_p_gross
        elif own.covers(foot):
            expected = 1.0
        else:
            expected = P.norm_p_marginal
        assert f == expected, (s, f, expected)


def _slow_collision(ego_traj, other, params):
    m, h = ego_traj.shape[:2]
    g = np.zeros((m, h))
    for i in range(m):
        for p in range(other.traj.shape[0]):
            for k in range(h):
                e = ego_traj[i, k]
                q = other.traj[p, k]
                a = shapely.Polygon(box_corners(*e[:3], 4.2, 1.72))
                b = shapely.Polygon(box_corners(*q[:3], other.length, other.width))
                if a.intersects(b):
                    dv = np.hypot(e[3] * np.cos(e[2]) - q[3] * np.cos(q[2]),
                                  e[3] * np.sin(e[2]) - q[3] * np.sin(q[2]))
                    sev = max(dv / params.severity_speed, params.severity_min)
                    g[i, k] += params.g_collision * sev * other.weights[p]
                    break
    return g


def test_collision_terms_match_slow_reference():
    rng = np.random.default_rng(4)
    m, h, n = 6, 8, 20
    ego = np.zeros((m, h, 5))
    ego[..., 0] = np.linspace(0, 20, h)[None] + rng.normal(0, 1, (m, 1))
    ego[..., 1] = rng.normal(0, 1, (m, 1))
    ego[..., 2] = rng.normal(0, 0.3, (m, 1))
    ego[..., 3] = 10.0
    traj = np.zeros((n, h, 7))
    traj[..., 0] = np.linspace(20, 0, h)[None] + rng.normal(0, 1, (n, 1))
    traj[..., 1] = rng.normal(0, 1.5, (n, 1))
    traj[..., 2] = np.pi + rng.normal(0, 0.3, (n, 1))
    traj[..., 3] = 8.0
    w = rng.random(n)
    other = Other("o", traj, w / w.sum(), 4.2, 1.72)
    fast, hits = collision_terms(ego, 4.2, 1.72, [other], P)
    assert np.allclose(fast, _slow_collision(ego, other, P))
    slow_hits = np.array([[any(boxes_overlap((*ego[i, k, :3], 4.2, 1.72), (*traj[p, k, :3], 4.2, 1.72))
                                for k in range(h)) for p in range(n)] for i in range(m)])
    assert np.array_equal(hits[0], slow_hits)


def _ego_model(road, x):
    near = road.segments_near([x, -1.825], 200.0)
    route = near[[road.lane_ids[road.seg_lane[s]] == "east_0" for s in near]]
    return EgoModel(road, 4.2, 1.72, 17.88, route, near)


def test_a_step_shares_the_last_steps_segment_arrays_only_for_the_same_segments(road):
    """A step's ego model takes the lane term's rows, the route's samples and the off-road
    rows of the last step's where its segments are the same, and computes its own where they
    differ; a driver's steps are the same with or without the sharing."""
    a, b = _ego_model(road, 0.0), _ego_model(road, 0.0)
    rows, track = _lane_rows(a, P), _route_track(a)
    a.road_rows["road"] = road.seg_rows(a.road_segs)
    assert share_segment_arrays(b, a) is b
    assert _lane_rows(b, P) is rows and _route_track(b) is track
    assert b.road_rows is a.road_rows
    far = _ego_model(road, 400.0)  # other segments near
    assert not np.array_equal(far.route_segs, a.route_segs)
    share_segment_arrays(far, a)
    assert far.lane_rows is not a.lane_rows and far.route_track is not a.route_track
    assert far.road_rows is not a.road_rows
    assert _lane_rows(far, P).shape[0] == len(far.route_segs)

    def drive(share):
        import aif_controller.model.driver as drv
        d = Driver(road, resolve_params(), 4.2, 1.72, 17.88, np.random.default_rng(0),
                   np.random.default_rng(1), route=("east",))
        old = drv.share_segment_arrays
        drv.share_segment_arrays = share
        try:
            ego, out = np.array([0.0, -1.825, 0.0, 17.88, 0.0]), []
            for k in range(12):
                o = Percept("o", np.array([90.0 - 17.88 * P.dt * k, 1.0, np.pi, 17.88]), 4.2,
                            1.72)
                r = d.step(k, ego, [o])
                out.append((r.accel, r.steer_rate, r.values.efe, r.values.g_prag))
                ego = ego + np.array([17.88 * P.dt, 0, 0, 0, 0])
        finally:
            drv.share_segment_arrays = old
        return out

    shared = []

    def counting(ego, previous):
        out = share_segment_arrays(ego, previous)
        shared.append(previous is not None and out.lane_rows is previous.lane_rows)
        return out

    assert drive(counting) == drive(lambda ego, previous: ego)
    assert any(shared)  # the sharing is exercised


def test_extend_reference_scores_like_whole_policies(road):
    # the appended action is chosen on the last step alone; check that ranking on whole policies
    rng = np.random.default_rng(5)
    ego_state = np.array([0.0, -1.825, 0.0, 17.88, 0.0])
    traj = np.zeros((30, P.horizon, 7))
    traj[..., 0] = 110.0 - 17.88 * P.dt * np.arange(1, P.horizon + 1)[None] + rng.normal(0, 2, (30, 1))
    traj[..., 1] = -1.825 + rng.normal(0, 1, (30, 1))
    traj[..., 2] = np.pi
    traj[..., 3] = 17.88
    others = [Other("o", traj, np.full(30, 1 / 30), 4.2, 1.72)]
    prev = np.zeros((P.horizon, 2))
    prev[:, 0] = -1.0
    ego = _ego_model(road, 0.0)
    new = extend_reference(ego_state, prev, ego, others, P, rng)
    assert np.allclose(new[:-1], prev[1:])
    cands = np.repeat(new[None], 50, axis=0)
    cands[1:, -1, 0] = rng.uniform(-8, 8, 49)
    cands[1:, -1, 1] = rng.uniform(-1.2, 1.2, 49)
    efe = evaluate(ego_state, cands, ego, others, np.zeros(P.horizon), P).efe
    assert efe[0] <= efe.min() + 1e-6 * abs(efe.min())


def test_policy_search_avoids_a_stopped_vehicle(road):
    ego = np.array([0.0, -1.825, 0.0, 17.88, 0.0])
    stopped = Percept("stopped", np.array([60.0, -1.825, 0.0, 0.0]), 4.2, 1.72)

    def first_step(threshold, collision_p="0.5"):
        params = resolve_params([("surprise_threshold", threshold, "test"),
                                 ("replan_collision_p", collision_p, "test")])
        d = Driver(road, params, 4.2, 1.72, 17.88, np.random.default_rng(0),
                   np.random.default_rng(1), route=("east",))
        return d.step(0, ego, [stopped])

    keep = first_step("1e9", "2")  # never replans: keeps speed and lane
    r = first_step("1e-9")  # replans at once
    assert keep.values.replanned == 0 and keep.values.p_collision > 0.9
    assert r.values.replanned == 1
    assert r.accel < -0.5 or abs(r.steer_rate) > 0.01
    assert r.values.p_collision < keep.values.p_collision
    assert r.values.efe < keep.values.efe


def _toward_a_stopped_car(road, overrides, steps):
    """The driver's step results towards a car stopped 60 m ahead in its lane, from 17.88 m/s,
    with a surprise that never reaches its threshold (``overrides``: more parameters), each step
    from the state its plan predicted."""
    stopped = Percept("stopped", np.array([60.0, -1.825, 0.0, 0.0]), 4.2, 1.72)
    params = resolve_params([("surprise_threshold", "1e12", "test")]
                            + [(k, v, "test") for k, v in overrides])
    d = Driver(road, params, 4.2, 1.72, 17.88, np.random.default_rng(0),
               np.random.default_rng(1), route=("east",))
    state = np.array([0.0, -1.825, 0.0, 17.88, 0.0])
    for k in range(steps):
        r = d.step(k, state, [stopped])
        yield r
        state = r.ego_plan[0].copy()


def test_a_plan_predicted_to_collide_is_replanned_however_little_the_surprise(road):
    """docs/model.md, Policy search and surprise: with a surprise that never reaches its
    threshold the driver still replans once its plan is predicted to collide, and stops short of
    the stopped car; with the trigger off (the paper's model) it drives into it."""
    def drive(collision_p):
        replans, gap = 0, np.inf
        for r in _toward_a_stopped_car(road, [("replan_collision_p", collision_p)], 60):
            replans += r.values.replanned
            s = r.ego_plan[0]
            gap = min(gap, 60.0 - 4.2 - s[0] if abs(s[1] + 1.825) < 1.72 else np.inf)
        return replans, gap

    replans, gap = drive("0.5")
    assert replans >= 1 and gap > 0.0
    replans, gap = drive("2")
    assert replans == 0 and gap < 0.0


def test_the_collision_trigger_waits_its_reaction_time(road):
    """``replan_collision_time``: the plan must have been predicted to collide on every step of
    that long before the trigger replans; the stopped car is predicted hit from the first step."""
    def first_replan(wait):
        for k, r in enumerate(_toward_a_stopped_car(
                road, [("replan_collision_time", wait)], 10)):
            if r.values.replanned:
                return k
            assert r.values.p_collision >= 0.5
        return None

    assert first_replan("0") == 0
    assert first_replan("0.4") == 2


def test_surprise_triggers_a_replan_on_a_collision_course_but_not_on_an_empty_road(road):
    ego0 = np.array([0.0, -1.825, 0.0, 17.88, 0.0])

    def drive(percepts_at, steps):
        params = resolve_params([("replan_collision_p", "2", "test")])  # the surprise alone
        d = Driver(road, params, 4.2, 1.72, 17.88, np.random.default_rng(0),
                   np.random.default_rng(1), route=("east",))
        ego = ego0.copy()
        for k in range(steps):
            r = d.step(k, ego, percepts_at(k))
            if r.values.replanned:
                return k
            ego = ego + np.array([17.88 * P.dt, 0, 0, 0, 0])
        return None

    assert drive(lambda k: [], 30) is None
    head_on = lambda k: [Percept("o", np.array([120.0 - 17.88 * P.dt * k, -1.825, np.pi, 17.88]), 4.2, 1.72)]
    assert drive(head_on, 17) is not None


def test_the_predictions_of_a_vehicle_no_longer_trusted_straighten_out(road):
    """docs/model.md, Transition model: once trust is lost the predicted steering angle decays
    (prediction_steer_decay_time); held, the belief's uncertainty about it (about 0.008 rad)
    fanned an oncoming car driving straight in the ego's lane over both lanes within 3 s."""
    rng = np.random.default_rng(5)
    n = P.particles
    p = np.zeros((n, 7))
    p[:, 0] = 140.0 + 0.1 * rng.standard_normal(n)
    p[:, 1] = -2.325 + 0.1 * rng.standard_normal(n)  # in the ego's lane, heading west
    p[:, 2] = np.pi + 0.003 * rng.standard_normal(n)
    p[:, 3] = 17.88
    p[:, 4] = 0.008 * rng.standard_normal(n)
    belief = bf.Belief(p, np.full(n, 1.0 / n), 4.2, 1.72)
    ego = np.array([60.0, -1.825, 0.0, 15.0, 0.0])
    ctx = norm_context(road, p[0, :4], 4.2, 1.72, ego, {}, 130.0)

    def spread(tau):
        params = resolve_params([("prediction_steer_decay_time", tau, "test")]).driver
        traj = bf.predict(belief, road, ctx, params.norm_p_gross, params.horizon, params,
                          np.random.default_rng(0))
        q10, q90 = np.percentile(traj[:, 14, 1], [10, 90])  # 3 s ahead
        return q90 - q10

    assert spread("1") < 3.5  # decaying: half as wide as held
    assert spread("0") > 5.0  # held: over most of the 7.3 m road


def test_the_route_end_is_a_line_across_its_last_edge_at_the_arrival_position():
    from aif_controller.model.road import DEAD_END_EXTENSION, Road
    road = Road.from_net_file(ROOT / "sumo_nets" / "priority_crossing" / "priority_crossing.net.xml")
    end = road.route_end(("west_in",))  # lane west_in_0: (-150, -1.75) -> (-7.5, -1.75)
    np.testing.assert_allclose(end.point, [-7.5, -1.75], atol=1e-6)
    np.testing.assert_allclose(end.direction, [1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(road.route_end(("west_in",), 100.0).point, [-50.0, -1.75], atol=1e-6)
    np.testing.assert_allclose(road.route_end(("west_in",), -20.0).point, [-27.5, -1.75], atol=1e-6)
    np.testing.assert_allclose(road.route_end(("west_in",), 1e6).point, end.point)  # clamped
    # the front bumper (4.2 m car: centre + 2.1 m) past the line, across the edge's width
    states = np.array([[-9.7, -1.75, 0, 5], [-9.5, -1.75, 0, 5], [-5.0, -1.75, 0, 5],
                       [-9.5, -1.75 - 7.0, 0, 5], [-9.5 + end.DEPTH + 1.0, -1.75, 0, 5],
                       [-5.5, -1.75, np.pi, 5]])
    assert end.reached(states, 4.2).tolist() == [False, True, True, False, False, False]
    # a dead end's line is where the net ends, not at the end of its extension
    dead = [li for li in range(len(road.lane_ids))
            if not road.lane_internal[li] and not road.lane_links[li]][0]
    e = road.route_end((road.lane_edge[dead],))
    segs = road.lane_segments(dead)
    far = road.seg_b[segs[-1]]
    assert abs(np.hypot(*(far - e.point)) - DEAD_END_EXTENSION) < 1e-6


def test_no_preference_counts_once_a_predicted_trip_has_ended():
    from aif_controller.model.ego import EgoModel
    from aif_controller.model.planner import arrived, evaluate
    from aif_controller.model.road import Road
    road = Road.from_net_file(ROOT / "sumo_nets" / "priority_crossing" / "priority_crossing.net.xml")
    near = road.segments_near(np.array([-30.0, -1.75]), 80.0)
    route = near[np.isin(road.seg_lane[near], [road.lane_index("west_in_0")])]
    ego_state = np.array([-30.0, -1.75, 0.0, 10.0, 0.0])
    policy = np.zeros((1, resolve_params([]).driver.horizon, 2))
    p = resolve_params([]).driver
    plain = evaluate(ego_state, policy, EgoModel(road, 4.2, 1.72, 10.0, route, near), [], np.zeros(p.horizon), p)
    ego = EgoModel(road, 4.2, 1.72, 10.0, route, near, route_end=road.route_end(("west_in",)))
    ev = evaluate(ego_state, policy, ego, [], np.zeros(p.horizon), p)
    done = arrived(ego, ev.ego_traj)[0]
    # at 10 m/s the front (x = -27.9) reaches the line at x = -7.5 after 2.04 s: step 10 (t = 2.2 s)
    assert not done[:10].any() and done[10:].all()
    np.testing.assert_array_equal(ev.g_prag[0, :10], plain.g_prag[0, :10])
    assert (ev.g_prag[0, 10:] == 0).all()
    assert plain.g_prag[0, 12:].min() < -100  # beyond the route the lane term counted
