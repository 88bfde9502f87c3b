"""The production kernels against the independent references of ``tests/reference`` on random
inputs (``tests/reference/README.md``). A reference computes its concept by its own plain
route from ``docs/model.md``; every production call goes through ``reference.production``."""
from __future__ import annotations

import math
import zlib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from reference import collision as r_collision
from reference import geometry as r_geometry
from reference import kinematics as r_kin
from reference import looming as r_looming
from reference import motor as r_motor
from reference import norms as r_norms
from reference import prediction as r_pred
from reference import preferences as r_pref
from reference import route as r_route
from reference import safety as r_safety
from reference import search as r_search
from reference import ttc as r_ttc
from reference import production as prod
from reference.compare import close_single

ROOT = Path(__file__).resolve().parents[1]
NETS = {"road": ROOT / "sumo_nets" / "two_lane_road" / "two_lane_road.net.xml",
        "crossing": ROOT / "sumo_nets" / "priority_crossing" / "priority_crossing.net.xml"}
BENDY = ROOT / "sumo_nets" / "bendy_road" / "bendy_road.net.xml"
P = prod.default_params()
_ROADS: dict = {}


def road_of(net):
    if net not in _ROADS:
        _ROADS[net] = prod.road(NETS[net])
    return _ROADS[net]


def seeded(*key) -> np.random.Generator:
    return np.random.default_rng(zlib.crc32(repr(key).encode()))


def random_case(road, rng, row: bool, n: int = 40):
    """Particles (n, 7) spread around a random point of a random normal lane, heading along it
    or not, and the norm context of that lane (its stop line owed when ``row``)."""
    lanes = [li for li in range(len(road.lane_ids)) if not road.lane_internal[li]]
    lane = int(rng.choice(lanes))
    segs = np.nonzero(road.seg_lane == lane)[0]
    k = int(rng.choice(segs))
    t = rng.uniform(0, road.seg_len[k])
    centre = road.seg_a[k] + t * road.seg_dir[k]
    heading = road.seg_heading[k] + rng.choice([0.0, 0.0, np.pi, 1.2])
    p = np.zeros((n, 7))
    p[:, :2] = centre + rng.normal(0, rng.choice([0.2, 1.0, 3.0]), (n, 2))
    p[:, 2] = heading + rng.normal(0, 0.1, n)
    p[:, 3] = np.abs(rng.normal(rng.choice([0.2, 8.0, 18.0]), 2.0, n))
    p[:, 4] = rng.normal(0, 0.05, n)
    p[:, 5] = rng.normal(0, 1.0, n)
    p[:, 6] = rng.normal(0, 0.1, n)
    near = np.nonzero(np.hypot(*(road.seg_a - centre).T) < 80.0)[0]
    last = segs[-1]
    stop_s = float(road.seg_s0[last] + road.seg_len[last])  # the lane's end
    ctx = prod.norm_context(near, segs if row else np.zeros(0, dtype=int),
                            stop_s if row else 0.0, 4.2, 1.72)
    return p, ctx


# -- the lane frame ---------------------------------------------------------------------------
@pytest.mark.parametrize("net", ["road", "crossing", "bendy"])
def test_lane_frame_is_the_reference(net):
    """The road's distance of points to lane segments (to the chords, and to the arcs through
    their ends) and the arc length of their feet, for points beside, before and beyond
    segments of straight and bent lanes: the one point-to-segment foot the norms, the lane
    term and the stop gaps stand on."""
    road = prod.road(BENDY) if net == "bendy" else road_of(net)
    rng = seeded("frame", net)
    beyond = 0
    for _ in range(5):
        segs = rng.choice(len(road.seg_a), size=min(12, len(road.seg_a)), replace=False)
        k = rng.choice(segs)
        pts = road.seg_a[k] + rng.normal(0, 1.0, 2) * road.seg_len[k] + rng.normal(0, 6.0, (60, 2))
        kappa = rng.normal(0, 0.05, len(segs))
        for kap in (None, kappa):
            dist, s = prod.lane_frame(road, pts, segs, kap)
            want, t = r_geometry.segment_distance(
                pts[:, 0, None], pts[:, 1, None], road.seg_a[segs, 0][None], road.seg_a[segs, 1][None],
                road.seg_dir[segs, 0][None], road.seg_dir[segs, 1][None], road.seg_len[segs][None],
                0.0 if kap is None else kap[None])
            np.testing.assert_allclose(dist, want, rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(s, road.seg_s0[segs][None] + t, rtol=1e-12, atol=1e-9)
            beyond += int((t == road.seg_len[segs][None]).sum())
    assert beyond > 0  # feet clamped to the segments' ends


# -- norms and prediction ---------------------------------------------------------------------
@pytest.mark.parametrize("net", list(NETS))
@pytest.mark.parametrize("row", [False, True], ids=["lane", "row"])
def test_state_compliance_is_the_reference(net, row):
    """The trust cap's compliance of one state, every level and product seen."""
    road = road_of(net)
    rng = seeded("compliance", net, row)
    seen = set()
    for _ in range(25):
        p, ctx = random_case(road, rng, row)
        want = r_norms.compliance(road, ctx, p, P)
        got = [prod.state_compliance(road, ctx, s, P) for s in p]
        np.testing.assert_array_equal(got, want)
        seen |= set(want)
    levels = {1.0, P.norm_p_marginal, P.norm_p_gross}
    assert levels <= seen
    if row and net == "crossing":
        assert seen - levels  # products of the two norms


CASES = [(net, row, cap, la) for net in NETS for row in (False, True)
         for cap in (1.0, P.norm_p_marginal, P.norm_p_gross) for la in (2.0, 0.0)]


@pytest.mark.parametrize("net,row,cap,lookahead", CASES)
def test_candidates_and_transition_are_the_reference(net, row, cap, lookahead):
    """The norm-scored candidates and the drawn transition, from the same generator state,
    with and without a stop line, trusted, capped and no longer trusted, with and without
    look-ahead."""
    road = road_of(net)
    params = replace(P, norm_lookahead=lookahead)
    rng = seeded("candidates", net, row, cap, lookahead)
    for trial in range(3):
        p, ctx = random_case(road, rng, row, n=20)
        walk = dict(steer_walk=bool(trial % 2), accel_decay=0.9, steer_decay=(1.0, 0.8)[trial % 2])
        model = prod.transition_model(road, ctx, cap, 1.5, 0.3, params, **walk)
        seed = int(rng.integers(2**32))
        s_ref, sc_ref = r_pred.candidates(road, ctx, cap, p, np.random.default_rng(seed), 1.5,
                                          0.3, params, **walk)
        s_new, sc_new = prod.candidates(model, p, np.random.default_rng(seed))
        np.testing.assert_allclose(s_new, s_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(sc_new, sc_ref)
        t_ref = r_pred.transition(road, ctx, cap, p, np.random.default_rng(seed), 1.5, 0.3,
                                  params, **walk)
        t_new = prod.transition(model, p, np.random.default_rng(seed))
        np.testing.assert_allclose(t_new, t_ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("net", list(NETS))
def test_predict_is_the_reference(net):
    """Whole predictions over 8 steps, trusted, before a stop line, and no longer trusted (the
    held steering angle decays); the generator left where the reference leaves it."""
    road = road_of(net)
    rng = seeded("predict", net)
    for row, cap in ((False, 1.0), (True, 1.0), (False, P.norm_p_gross)):
        p, ctx = random_case(road, rng, row, n=30)
        ra, rb = np.random.default_rng(3), np.random.default_rng(3)
        want = r_pred.predict(road, ctx, cap, p, 8, P, ra)
        got = prod.predict(p, road, ctx, cap, 8, P, rb, 4.2, 1.72)
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-10)
        assert ra.bit_generator.state == rb.bit_generator.state


def test_log_likelihood_is_the_reference():
    rng = seeded("loglik")
    for _ in range(10):
        obs = np.array([*rng.normal(0, 50, 2), rng.uniform(-np.pi, np.pi), rng.uniform(0, 20)])
        s = np.empty((300, 7))
        s[:, :2] = obs[:2] + rng.normal(0, rng.choice([0.1, 1.0, 10.0]), (300, 2))
        s[:, 2] = obs[2] + rng.normal(0, rng.choice([0.01, 3.0]), 300)
        s[:, 3:] = rng.normal(obs[3], 1.0, (300, 4))
        np.testing.assert_allclose(prod.log_likelihood(obs, s, P), r_pred.log_likelihood(obs, s, P),
                                   rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("seed", range(2))
def test_compiled_generator_draws_numpys_numbers(seed):
    """The compiled PCG64 and ziggurat draw what numpy's own generator draws (numpy is the
    reference), normals then uniforms step by step, and leave it where numpy does."""
    rng, ref_rng = np.random.default_rng(seed), np.random.default_rng(seed)
    for g in (rng, ref_rng):
        g.standard_normal(seed)
        g.integers(0, 10, dtype=np.uint32)  # leaves a buffered uint32
    for uniforms in (True, False):
        z, u = prod.pcg64_draws(rng, 75, 32, 200, uniforms)
        for k in range(200):
            np.testing.assert_array_equal(z[k], ref_rng.standard_normal((2, 75, 32)))
            if uniforms:
                np.testing.assert_array_equal(u[k], ref_rng.random(75))
        assert rng.bit_generator.state == ref_rng.bit_generator.state


# -- kinematics and motor ---------------------------------------------------------------------
@pytest.mark.parametrize("ego", [False, True], ids=["other", "ego-grip"])
def test_rollout_is_the_bicycle_step(ego):
    """Rollouts (the ego's with its tyres' grip, binding at speed) are H reference steps, and
    so is one step of the package's step function; controls beyond the limits too."""
    rng = seeded("rollout", ego)
    grip = r_kin.EGO_GRIP if ego else math.inf
    bound = 0
    for _ in range(6):
        state = np.array([*rng.normal(0, 50, 2), rng.uniform(-4, 4), rng.uniform(0, 25),
                          rng.normal(0, 0.2)])
        accel, steer = rng.normal(0, 5.0, (4, 20)), rng.normal(0, 1.0, (4, 20))
        wb = rng.choice([2.52, 4.2])
        got = prod.rollout(state, accel, steer, 0.2, wb, ego)
        for r in range(4):
            want = r_kin.rollout(state, accel[r], steer[r], 0.2, wb, grip)
            np.testing.assert_allclose(got[r], want, rtol=1e-12, atol=1e-12)
            free = r_kin.rollout(state, accel[r], steer[r], 0.2, wb)
            bound += int((np.abs(free[:, 4] - want[:, 4]) > 1e-12).sum())
        one = prod.bicycle_step(state, accel[0, 0], steer[0, 0], 0.2, wb, ego)
        np.testing.assert_allclose(one, r_kin.step(state, accel[0, 0], steer[0, 0], 0.2, wb, grip),
                                   rtol=1e-12, atol=1e-12)
    assert (bound > 0) == ego


@pytest.mark.parametrize("hold", [0.0, 0.2, 0.5])
def test_motor_filter_is_the_reference(hold):
    """The pedal hold and the jerk limit, from either pedal, mid-hold and none yet."""
    rng = seeded("motor", hold)
    params = replace(P, pedal_hold_time=hold)
    for a_prev, side, held in ((0.0, 0, 0), (1.5, 1, 0), (-2.0, -1, 0), (-0.1, 1, 1)):
        a = rng.choice([-9.0, -6.0, -0.3, -0.1, 0.0, 0.2, 3.0], (6, 25)) + rng.normal(0, 0.5, (6, 25)) \
            * (rng.random((6, 25)) < 0.5)
        got = prod.motor_apply(a, a_prev, side, held, params)
        want, _, _ = r_motor.motor_filter(a, a_prev, side, held, params.pedal_hold_accel, hold,
                                          params.jerk_max, params.dt)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(2))
def test_executed_rollout_is_the_motor_filter_and_the_steps(seed):
    """A policy evaluation's executed controls and the ego's states from them."""
    rng = seeded("executed", seed)
    road = road_of("road")
    m, h = 6, P.horizon
    state = np.array([3.0, -1.0, 0.4, rng.uniform(0, 15), 0.05])
    policies = np.stack([rng.normal(0, 4.0, (m, h)), rng.normal(0, 1.0, (m, h))], axis=-1)
    for pedals in (prod.MotorState(), prod.MotorState(1.5, 1, 0), prod.MotorState(-2.0, -1, 0)):
        ego = prod.ego_model(road, 4.2, 1.72, 15.0, np.zeros(0, dtype=int), np.zeros(0, dtype=int),
                             pedals=pedals)
        done, traj = prod.executed_rollout(state, policies, ego, P)
        a, _, _ = r_motor.motor_filter(policies[..., 0], pedals.accel, pedals.side, pedals.held,
                                       P.pedal_hold_accel, P.pedal_hold_time, P.jerk_max, P.dt)
        np.testing.assert_allclose(done[..., 0], a, rtol=0, atol=1e-12)
        for r in range(m):
            want = r_kin.rollout(state, done[r, :, 0], done[r, :, 1], P.dt,
                                 P.wheelbase_ratio * 4.2, r_kin.EGO_GRIP)
            np.testing.assert_allclose(traj[r], want, rtol=1e-12, atol=1e-10)


# -- collision and safety ---------------------------------------------------------------------
def collision_case(rng, m=12, h=12, n=20, vehicles=2):
    ego = np.zeros((m, h, 5))
    ego[..., 0] = np.linspace(0, 40, h)[None] + rng.normal(0, 1.0, (m, 1))
    ego[..., 1] = rng.normal(0, 1.5, (m, h))
    ego[..., 2] = rng.normal(0, 0.3, (m, h))
    ego[..., 3] = rng.uniform(5, 20, (m, h))
    others = []
    for k in range(vehicles):
        traj = np.zeros((n, h, 7))
        traj[..., 0] = np.linspace(60 - 10 * k, 0, h)[None] + rng.normal(0, 2.0, (n, 1))
        traj[..., 1] = rng.normal(0, 2.0, (n, h))
        traj[..., 2] = np.pi + rng.normal(0, 0.5, (n, h))
        traj[..., 3] = rng.uniform(0, 20, (n, h))
        others.append(prod.other(f"v{k}", traj, rng.dirichlet(np.ones(n)), 4.2 + k, 1.72 + 0.3 * k))
    return ego, others


@pytest.mark.parametrize("cost", ["first", "running_min"])
@pytest.mark.parametrize("seed", range(3))
def test_collision_terms_are_the_reference(seed, cost):
    """First overlaps, their severity and the hit masks, whole horizons and slices, with
    particles hit before the first step; counted once or as a running minimum."""
    rng = seeded("collision", seed)
    params = replace(P, collision_cost=cost)
    ego, others = collision_case(rng)
    h, n = ego.shape[1], len(others[0].weights)
    for step_slice, already in ((slice(None), None),
                                (slice(h - 1, h), [rng.random((1, n)) < 0.3 for _ in others]),
                                (slice(0, h - 1), [rng.random((len(ego), n)) < 0.2 for _ in others])):
        e = ego[:, : len(range(h)[step_slice])]
        g_ref, hits_ref = r_collision.collision_terms(e, 4.2, 1.72, others, params, step_slice,
                                                      already)
        g, hits = prod.collision_terms(e, 4.2, 1.72, others, params, step_slice, already)
        np.testing.assert_allclose(g, g_ref, rtol=1e-12, atol=1e-9)
        for a, b in zip(hits, hits_ref):
            np.testing.assert_array_equal(a, b)
        if step_slice == slice(None):
            assert (g_ref < 0).any() and (g_ref == 0).any()
            if cost == "running_min":  # a hit costs on, and a later overlap is more severe
                assert (np.diff(g_ref, axis=1) < 0).any() and (np.diff(g_ref, axis=1) == 0).any()
                assert ((g_ref < 0).sum(axis=1) > 1).any()


def lead_case(rng, m=10, h=10, n=30):
    """Ego states along x and one vehicle's particles ahead, beside, behind, level with it and
    coming the other way, some slower and some faster than the ego."""
    ego = np.zeros((m, h, 5))
    ego[..., 0] = np.linspace(0, 30, h)[None] + rng.normal(0, 1.0, (m, 1))
    ego[..., 1] = rng.normal(0, 0.5, (m, h))
    ego[..., 2] = rng.normal(0, 0.2, (m, h))
    ego[..., 3] = rng.uniform(5, 25, (m, h))
    traj = np.zeros((n, h, 7))
    traj[..., 0] = ego[:1, :, 0] + rng.uniform(-10, 60, (n, 1)) + rng.normal(0, 1.0, (n, h))
    traj[..., 1] = rng.choice([0.0, 0.0, 1.5, 3.2, -2.8], (n, 1)) + rng.normal(0, 0.3, (n, h))
    traj[..., 2] = rng.choice([0.0, 0.0, 0.0, 0.9, 1.2, np.pi], (n, 1)) + rng.normal(0, 0.1, (n, h))
    traj[..., 3] = rng.uniform(0, 20, (n, h))
    return ego, prod.other("lead", traj, rng.dirichlet(np.ones(n)), 4.5, 1.8)


@pytest.mark.parametrize("seed", range(3))
def test_inverse_ttc_terms_are_the_reference(seed):
    """The one-sided inverse-TTC preference of particles ahead, whole horizons and a slice;
    off at its default."""
    rng = seeded("inverse ttc", seed)
    ego, lead = lead_case(rng)
    params = replace(P, g_inverse_ttc=-rng.uniform(1, 100), pref_inverse_ttc=rng.uniform(0.1, 0.4))
    h = ego.shape[1]
    for step_slice in (slice(None), slice(h - 1, h)):
        e = ego[:, : len(range(h)[step_slice])]
        want = r_ttc.inverse_ttc_terms(e, 4.2, 1.72, [lead], params, step_slice)
        got = prod.inverse_ttc_terms(e, 4.2, 1.72, [lead], params, step_slice)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
        if step_slice == slice(None):
            assert (want < 0).any() and (want == 0).any()
    assert not prod.inverse_ttc_terms(ego, 4.2, 1.72, [lead], P).any()


def safety_case(rng, m=12, h=8, n=25, far=80.0):
    """Ego states, steered and straight, and one vehicle's particles ahead, far from the
    origin at times; lane curvatures with NaN (off the route) for some."""
    origin = rng.choice([0.0, 3000.0])
    ego = np.zeros((m, h, 5))
    ego[..., 0] = origin + np.linspace(0, 40, h)[None] + rng.normal(0, 2.0, (m, 1))
    ego[..., 1] = origin + rng.normal(0, 2.0, (m, h))
    ego[..., 2] = rng.normal(0, 0.5, (m, h))
    ego[..., 3] = rng.uniform(0, 20, (m, h))
    ego[..., 4] = rng.choice([0.0, 0.02, -0.3, 0.6], (m, h))
    traj = np.zeros((n, h, 7))
    traj[..., 0] = origin + rng.uniform(-20, far, (n, h))
    traj[..., 1] = origin + rng.normal(0, 4.0, (n, h))
    traj[..., 2] = rng.uniform(-np.pi, np.pi, (n, h))
    traj[..., 3] = rng.uniform(0, 20, (n, h))
    kappa = np.where(rng.random((m, h)) < 0.3, np.nan, rng.choice([0.0, 0.01, -0.1], (m, h)))
    return ego, traj, kappa


@pytest.mark.parametrize("seed", range(4))
def test_safety_deficits_are_every_pair(seed):
    rng = seeded("deficit", seed)
    ego, traj, kappa = safety_case(rng)
    for k in (None, kappa):
        want_d, want_c = r_safety.deficit_pairs(ego, 4.2, 1.72, traj, 4.5, 1.8, P, k)
        got_d, got_c = prod.safety_deficit(ego, 4.2, 1.72, traj, 4.5, 1.8, P, k)
        close_single(got_d, want_d, P.safety_min_gap)
        np.testing.assert_array_equal(got_c, want_c)
        assert (want_d > 0).any() and (want_d == 0).any() and want_c.any()


@pytest.mark.parametrize("seed", range(3))
def test_safety_terms_are_the_reference(seed):
    """The safety part of ``g_prag`` with the collision's standstill, over two vehicles,
    whole horizons and the last step, with particles in contact before it."""
    rng = seeded("safety", seed)
    ego, traj, kappa = safety_case(rng)
    _, traj2, _ = safety_case(rng)
    traj2[..., :2] += ego[0, 0, :2] - traj2[0, 0, :2] + 10.0
    others = [prod.other("a", traj, rng.dirichlet(np.ones(len(traj))), 4.5, 1.8),
              prod.other("b", traj2, rng.dirichlet(np.ones(len(traj2))), 4.2, 1.72)]
    h = ego.shape[1]
    for step_slice, collided in ((slice(None), None),
                                 (slice(h - 1, h), [rng.random((1, len(o.weights))) < 0.2
                                                    for o in others])):
        e = ego[:, : len(range(h)[step_slice])]
        k = kappa[:, : e.shape[1]]
        want = r_safety.safety_terms(e, 4.2, 1.72, 15.0, others, P, step_slice, collided, k)
        got = prod.safety_terms(e, 4.2, 1.72, 15.0, others, P, step_slice, collided, k)
        close_single(got, want, abs(P.g_safety))
        assert (want < 0).any()


# -- preferences and route following ----------------------------------------------------------
def ego_case(road, rng, trial, stop=None):
    centre = road.seg_a[rng.integers(len(road.seg_a))]
    near = np.nonzero(np.hypot(*(road.seg_a - centre).T) < 60.0)[0]
    route = near[rng.random(len(near)) < 0.5] if trial < 5 else near[:0]
    off = (rng.random(len(road.lane_ids)) < 0.3) & ~road.lane_internal if trial % 3 else None
    ego = prod.ego_model(road, 4.2, 1.72, rng.uniform(5, 20), route, near,
                         stop(centre) if stop and trial % 2 else None, off_route=off)
    return ego, centre, near


@pytest.mark.parametrize("net", list(NETS))
def test_ego_terms_are_the_reference(net):
    """Speed (with the route's curves), comfort, lane (arcs, junction widening, standing in a
    junction, the lane choice), off-road and stop-line terms, and the route lane's curvature:
    states on and off the route, aligned and not, standing and moving, at a cost-to-go weight."""
    road = road_of(net)
    rng = seeded("ego", net)
    kinds = set()
    for trial in range(6):
        ego, centre, near = ego_case(road, rng, trial,
                                     lambda c: prod.stop_line(c, [1.0, 0.0], "red"))
        s = np.zeros((4, 30, 5))
        s[..., :2] = centre + rng.normal(0, 8.0, (4, 30, 2))
        heading = road.seg_heading[rng.choice(near)] if len(near) else 0.0
        s[..., 2] = np.where(rng.random((4, 30)) < 0.6, heading + rng.normal(0, 0.3, (4, 30)),
                             rng.uniform(-4, 4, (4, 30)))
        s[..., 3] = rng.choice([0.0, 0.5, 3.0, 12.0, 25.0]) + rng.uniform(0.0, 2.0, (4, 30))
        s[..., 4] = rng.normal(0, 0.1, (4, 30))
        u = rng.normal(0, 2.0, (4, 30, 2)) * rng.choice([0.01, 1.0], (4, 30, 1))
        for params, weight in ((P, 1.0), (replace(P, junction_lane_width_factor=1.0), 3.7)):
            tied = np.zeros(s.shape[:-1], dtype=bool)
            want, want_k = r_pref.ego_terms(ego, s, u, params, weight, tied)
            got, got_k = prod.ego_terms(ego, s, u, params, weight)
            # behind a polyline's vertex two segments are as near: either curvature may count
            assert tied.mean() < 0.25
            np.testing.assert_allclose(got[~tied], want[~tied], rtol=1e-12, atol=1e-8)
            np.testing.assert_allclose(got_k[~tied], want_k[~tied], rtol=1e-12, atol=1e-15)
            lane, _ = r_pref.lane_term(ego, s.reshape(-1, 5), params)
            g_lane, _ = prod.lane_term(ego, s.reshape(-1, 5), params)
            np.testing.assert_allclose(g_lane, lane, rtol=1e-12, atol=1e-8)
            kinds |= {"lane" if ((lane < 0) & (lane > params.g_lane_change)).any() else "",
                      "standing" if (lane <= params.g_lane_change + params.g_junction_standing + 1e-9).any() else "",
                      "off-road" if (lane <= params.g_off_road).any() else "",
                      "curve" if np.nanmax(np.abs(want_k), initial=0) > 1e-6 else ""}
    assert {"lane", "off-road"} <= kinds and (net == "road" or {"curve", "standing"} <= kinds)


def test_curvature_beyond_the_half_width_is_the_nearest_aligned_lanes():
    """The route lane's curvature (the safety path's, docs/model.md) is the nearest aligned
    lane's also where the ego is more than half a lane width off it, in a swerve on a bend."""
    road = prod.road(BENDY)
    segs = np.nonzero(road.seg_lane == 0)[0]
    g = segs[5]  # on the bend; the lane starts straight
    left = np.array([-road.seg_dir[g, 1], road.seg_dir[g, 0]])
    centre = road.seg_a[g] + 0.5 * road.seg_len[g] * road.seg_dir[g]
    ego = prod.ego_model(road, 4.2, 1.72, 15.0, segs, segs)
    for off in (1.0, 2.5):
        state = np.array([[*(centre + off * left), road.seg_heading[g], 10.0, 0.0]])
        _, kappa = prod.lane_term(ego, state, P)
        assert kappa[0] == pytest.approx(r_pref.lane_curvature(road, g), rel=1e-9), off


@pytest.mark.parametrize("net", list(NETS))
def test_route_following_is_the_reference(net):
    """The replan's route-following anchors (speed gains, swerves, braking), stepped together,
    are the reference's policies one by one."""
    road = road_of(net)
    rng = seeded("route", net)
    gain = prod.ROUTE["speed_gain"]
    swerve = 3.0 * (np.arange(P.horizon) < 15)
    specs = ([(gain, 0.0, None), (0.2, 0.0, None), (gain, swerve, None), (gain, -swerve, None)]
             + [(gain, 0.0, b) for b in prod.ROUTE["brake_anchors"]])
    steered = 0.0
    for trial in range(4):
        k = rng.integers(len(road.seg_a))
        near = np.nonzero(np.hypot(*(road.seg_a - road.seg_a[k]).T) < 120.0)[0]
        route = near[road.seg_lane[near] == road.seg_lane[k]] if trial < 3 else near[:0]
        ego = prod.ego_model(road, 4.2, 1.72, 15.0, route, near)
        start = np.array([*(road.seg_a[k] + rng.normal(0, 1.0, 2)),
                          road.seg_heading[k] + rng.normal(0, 0.2), rng.uniform(0, 18),
                          rng.normal(0, 0.1)])
        many = prod.route_following(start, ego, P, specs)
        np.testing.assert_array_equal(prod.route_following(start, ego, P, specs[2:3])[0], many[2])
        for got, (g, offset, brake) in zip(many, specs):
            want = r_route.route_following(start, ego, P, g, offset, brake)
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
        steered = max(steered, float(np.abs(many[..., 1]).max()))
    assert steered > 0


# -- search and looming -----------------------------------------------------------------------
@pytest.mark.parametrize("published", [False, True])
@pytest.mark.parametrize("seed", range(2))
def test_evaluation_is_the_reference(seed, published):
    """A policy evaluation: the motor limits, the ego's steps, the ego, collision and safety
    terms (on the route lane's curvature, the comfort only without a contact) and the EFE with
    its epistemic part, for policies from braking hard to accelerating past two vehicles; at the
    defaults, and with the collision's running minimum and the inverse-TTC preference."""
    rng = seeded("evaluate", seed)
    params = (replace(P, collision_cost="running_min", g_inverse_ttc=-50.0) if published
              else P)
    road = road_of("crossing")
    k = int(rng.integers(len(road.seg_a)))
    near = np.nonzero(np.hypot(*(road.seg_a - road.seg_a[k]).T) < 80.0)[0]
    route = near[road.seg_lane[near] == road.seg_lane[k]]
    ego = prod.ego_model(road, 4.2, 1.72, 13.0, route, near,
                         pedals=prod.MotorState(rng.uniform(-2, 2), int(rng.choice([-1, 1])), 0))
    start = np.array([*road.seg_a[k], road.seg_heading[k], rng.uniform(5, 12), 0.0])
    h, m, n = params.horizon, 24, 15
    policies = np.stack([rng.normal(0, 3.0, (m, h)), rng.normal(0, 0.2, (m, h))], axis=-1)
    policies[0, :, 0] = -8.0
    ahead = start[:2] + np.array([np.cos(start[2]), np.sin(start[2])]) * np.linspace(15, 0, h)[:, None]
    others = []
    for j in range(2):
        traj = np.zeros((n, h, 7))
        traj[..., :2] = ahead[None] + rng.normal(0, 1.5, (n, 1, 2)) + [j * 3.0, 0.0]
        traj[..., 2] = start[2] + np.pi * j + rng.normal(0, 0.1, (n, h))
        traj[..., 3] = rng.uniform(0, 8, (n, h))
        others.append(prod.other(f"v{j}", traj, rng.dirichlet(np.ones(n)), 4.5, 1.8))
    g_epist = rng.uniform(0, 3, h)
    got_prag, got_efe = prod.evaluate(start, policies, ego, others, g_epist, params)
    tied = np.zeros((m, h), dtype=bool)
    want_prag, want_efe = r_search.evaluate(start, policies, ego, others, g_epist, params, tied)
    # a policy through a tie of two lane segments (where a rounded corner's arc meets a
    # straight, the curvature jumps) may take either's curvature
    clear = ~tied.any(axis=1)
    assert clear.sum() >= 3
    close_single(got_prag[clear], want_prag[clear], abs(params.g_safety))
    close_single(got_efe[clear], want_efe[clear], h * abs(params.g_safety))
    # the epistemic part alone: the same policies without it differ by its sum
    _, plain = prod.evaluate(start, policies, ego, others, np.zeros(h), params)
    np.testing.assert_allclose(got_efe - plain, -params.epistemic_weight * g_epist.sum(), rtol=1e-9)
    assert (want_prag.min(axis=1) < -1000).any()  # the vehicles weigh on some policies


@pytest.mark.parametrize("knots", [1, 2, 6, 30])
def test_knot_policies_are_the_reference(knots):
    rng = seeded("knots", knots)
    h = P.horizon
    reference = np.column_stack([rng.normal(0, 3, h), rng.normal(0, 0.5, h)])
    z = rng.normal(0, 3.0, (20, knots, 2))
    np.testing.assert_allclose(prod.knot_policies(reference, knots, z, h),
                               r_search.knot_policies(reference, knots, z), rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_cem_search_is_the_reference(seed):
    """The cross-entropy loop on a quadratic cost over knot offsets: the same draws, elites,
    refits and best candidate, with a forced first sample and the floor binding."""
    rng = seeded("cem", seed)
    k = P.cem_knots
    target = rng.normal(0, 1.0, (k, 2))

    def score(z):
        g = ((z - target) ** 2).sum(axis=(1, 2)) + 0.0 * z[:, 0, 0]
        return z.copy(), g

    sd = np.tile([P.cem_std_accel, P.cem_std_steer_rate], (k, 1))
    floor = 0.3 * sd
    got, got_g = prod.cem_search(score, np.zeros((k, 2)), sd, floor, 6, P,
                                 np.random.default_rng(seed), first=np.zeros((k, 2)))
    want, want_g = r_search.cem_search(score, np.zeros((k, 2)), sd, floor, 6, P.cem_samples,
                                       P.cem_elites, np.random.default_rng(seed),
                                       first=np.zeros((k, 2)))
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert got_g == pytest.approx(want_g, rel=1e-12)


def test_looming_observation_and_epistemic_value_are_the_reference():
    """The looming observation, and ``g_epist`` from finite differences of it at the
    predicted mean, below and above the detection threshold."""
    rng = seeded("looming")
    sigma = np.array([P.obs_sigma_bearing, P.obs_sigma_visual_angle, P.obs_sigma_looming,
                      P.obs_sigma_heading])
    below = 0
    for _ in range(4):
        ego = np.zeros((3, 6, 5))
        ego[..., 0] = rng.uniform(-20, 20, (3, 6))
        ego[..., 1] = rng.uniform(-5, 5, (3, 6))
        ego[..., 2] = rng.uniform(-np.pi, np.pi, (3, 6))
        ego[..., 3] = rng.uniform(0, 25, (3, 6))
        traj = np.zeros((30, 6, 7))
        traj[..., 0] = rng.uniform(-100, 100) + rng.normal(0, 2, (30, 6))
        traj[..., 1] = rng.uniform(-100, 100) + rng.normal(0, 0.5, (30, 6))
        traj[..., 2] = rng.uniform(-np.pi, np.pi) + rng.normal(0, 0.05, (30, 6))
        traj[..., 3] = np.abs(rng.uniform(0, 25) + rng.normal(0, 1, (30, 6)))
        others = [prod.other("o", traj, rng.dirichlet(np.ones(30)), 4.2, 1.8)]
        got = prod.looming_epistemic_value(ego, others, P)
        want = r_looming.epistemic_value(ego, others, sigma, P.looming_threshold)
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-7)
        obs = prod.looming_observation(ego[0], traj[0], 1.8, P)
        for t in range(6):
            ref_obs = r_looming.observation(ego[0, t], traj[0, t], 1.8, P.looming_threshold)
            np.testing.assert_allclose(obs[t], ref_obs, rtol=1e-12, atol=1e-15)
            below += ref_obs[2] == 0.0
    assert below > 0
