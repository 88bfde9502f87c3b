"""The compiled kernels' own properties: their ways of computing one quantity agree, their
culling drops no pair that counts, and where a test compares them with a plain computation of
the quantity, the independent references of ``tests/reference`` are that computation (the
whole kernels against them: ``tests/test_against_reference.py``)."""
from __future__ import annotations

import math
import zlib
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from reference import collision as r_collision
from reference.compare import close_single
from reference import motor as r_motor
from reference import prediction as r_pred
from reference import preferences as r_pref
from reference import route as r_route
from reference import safety as r_safety
from aif_controller.model import belief as bf
from aif_controller.model.kinematics import LIMITS
from aif_controller.model.norms import NormContext
from aif_controller.model.params import resolve_params
from aif_controller.model.road import Road

ROOT = Path(__file__).resolve().parents[1]
NETS = {"road": ROOT / "sumo_nets" / "two_lane_road" / "two_lane_road.net.xml",
        "crossing": ROOT / "sumo_nets" / "priority_crossing" / "priority_crossing.net.xml"}
P = resolve_params().driver


def random_case(road: Road, rng: np.random.Generator, row: bool, n: int = 40):
    """Particles (n, 7) spread around a random point of a random lane, heading along it or
    not, and the norm context of that lane (its stop line to respect when ``row``)."""
    lanes = [li for li in range(len(road.lane_ids)) if not road.lane_internal[li]]
    lane = int(rng.choice(lanes))
    segs = road.lane_segments(lane)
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
    near = road.segments_near(centre, 80.0)
    ctx = NormContext(near, road.lane_segments(lane) if row else np.zeros(0, dtype=int),
                      road.lane_end(lane) if row else 0.0, 4.2, 1.72)
    return p, ctx


def ref_candidates(model, p, rng):
    """The reference's candidates of the particles ``p`` under the transition ``model``."""
    return r_pred.candidates(model.road, model.ctx, model.cap, p, rng, model.sigma_accel,
                             model.sigma_steer_rate, model.params, steer_walk=model.steer_walk,
                             accel_decay=model.accel_decay, steer_decay=model.steer_decay)


def test_a_generator_other_than_pcg64_is_refused():
    from aif_controller.model import kernels
    with pytest.raises(TypeError, match="PCG64"):
        kernels.pcg64_state(np.random.Generator(np.random.MT19937(0)))


def test_without_the_ziggurat_tables_the_draws_say_so(monkeypatch):
    # numba.np.random._constants is not public API: a numba without it cannot draw numpy's
    # numbers, and says what to install (docs/model.md, Implementation and speed)
    from aif_controller.model import kernels
    monkeypatch.setattr(kernels.rng, "_zig", None)
    with pytest.raises(RuntimeError, match="ziggurat"):
        kernels.pcg64_state(np.random.default_rng(0))


@pytest.mark.parametrize("seed", range(4))
def test_collision_terms_match_the_reference(seed):
    from aif_controller.model.collision import collision_terms
    from aif_controller.model.ego import Other

    rng = np.random.default_rng(seed)
    m, h, n = 20, 12, 30
    ego = np.zeros((m, h, 5))
    ego[..., 0] = np.linspace(0, 40, h)[None] + rng.normal(0, 1.0, (m, 1))
    ego[..., 1] = rng.normal(0, 1.5, (m, h))
    ego[..., 2] = rng.normal(0, 0.3, (m, h))
    ego[..., 3] = rng.uniform(5, 20, (m, h))
    others = []
    for k in range(3):
        traj = np.zeros((n, h, 7))
        traj[..., 0] = np.linspace(60 - 10 * k, 0, h)[None] + rng.normal(0, 2.0, (n, 1))
        traj[..., 1] = rng.normal(0, 2.0, (n, h))
        traj[..., 2] = np.pi + rng.normal(0, 0.5, (n, h))
        traj[..., 3] = rng.uniform(0, 20, (n, h))
        others.append(Other(f"v{k}", traj, rng.dirichlet(np.ones(n)), 4.2 + k, 1.72))
    for step_slice, already in ((slice(None), None),
                                (slice(h - 1, h), [rng.random((1, n)) < 0.3 for _ in others]),
                                (slice(0, h - 1), None)):
        e = ego[:, : len(range(h)[step_slice])]
        g_ref, hits_ref = r_collision.collision_terms(e, 4.2, 1.72, others, P, step_slice,
                                                      already)
        g_new, hits_new = collision_terms(e, 4.2, 1.72, others, P, step_slice, already)
        np.testing.assert_allclose(g_new, g_ref, rtol=1e-12, atol=1e-9)
        for a, b in zip(hits_new, hits_ref):
            np.testing.assert_array_equal(a, b)
        if step_slice == slice(None):
            assert (g_ref < 0).any() and (g_ref == 0).any()  # hits and misses both tested
        # again, with the headings' cosines and sines kept from the first call: the same bits
        g_again, hits_again = collision_terms(e, 4.2, 1.72, others, P, step_slice, already)
        np.testing.assert_array_equal(g_again, g_new)
        for a, b in zip(hits_again, hits_new):
            np.testing.assert_array_equal(a, b)
    kept_all = []
    for o in others:
        for key, trig in o.cache.items():
            if key[0] == "trig":
                heading = o.traj[:, slice(*key[1:]), 2]
                kept = np.isfinite(trig[..., 0])
                np.testing.assert_array_equal(
                    trig[kept], [(math.cos(a), math.sin(a)) for a in heading[kept]])
                kept_all.append(kept.ravel())
    kept_all = np.concatenate(kept_all)
    assert kept_all.any() and not kept_all.all()  # only the pairs that needed them


@pytest.mark.parametrize("grip", [False, True], ids=["free", "grip"])
@pytest.mark.parametrize("shape", [(), (7,), (3, 4)])
def test_rollout_matches_stepping(shape, grip):
    """The rollout (one compiled call) is H steps of
    ``bicycle_step``, to the last bit, with the ego's grip (binding at speed) and without."""
    from aif_controller.model.kinematics import EGO_LIMITS, LIMITS, bicycle_step, rollout

    limits = EGO_LIMITS if grip else LIMITS
    rng = np.random.default_rng(len(shape))
    h = 25
    state = np.array([3.0, -1.0, 0.4, 12.0, 0.05])
    accel = rng.normal(0, 4.0, shape + (h,))  # some beyond the limits
    steer_rate = rng.normal(0, 1.0, shape + (h,))
    got = rollout(state, accel, steer_rate, 0.2, 4.2, limits)
    s = np.broadcast_to(state, shape + (5,))
    bound = 0
    for k in range(h):  # the plain definition: H steps of bicycle_step
        free = bicycle_step(s, accel[..., k], steer_rate[..., k], 0.2, 4.2)
        s = bicycle_step(s, accel[..., k], steer_rate[..., k], 0.2, 4.2, limits)
        np.testing.assert_array_equal(got[..., k, :], s)
        bound += int((free[..., 4] != s[..., 4]).sum())
    assert (bound > 0) == grip


@pytest.mark.parametrize("seed", range(3))
def test_executed_rollout_matches_the_motor_filter_and_stepping(seed, monkeypatch):
    """A policy evaluation's executed policies and rollout in one call
    (``planner._executed_rollout``) are the plain-Python motor filter (``reference.motor``)
    and H steps of ``bicycle_step``, to the last bit, from pedal states on either pedal and
    mid-hold, with commands that cross the hold's acceleration and exceed the jerk and the
    actuation limits; and the same as the two calls it replaced (``executed``, ``rollout``)."""
    from aif_controller.model import kernels
    from aif_controller.model.kinematics import EGO_LIMITS, bicycle_step
    from aif_controller.model.motor import MotorState
    from aif_controller.model.ego import EgoModel
    from aif_controller.model.planner import executed, _executed_rollout
    from aif_controller.model.kinematics import rollout

    rng = np.random.default_rng(seed)
    road = Road.from_net_file(NETS["road"])
    m, h = 12, 20
    state = np.array([3.0, -1.0, 0.4, rng.uniform(0, 15), 0.05])
    policies = np.stack([rng.normal(0, 4.0, (m, h)), rng.normal(0, 1.0, (m, h))], axis=-1)
    policies[: m // 2, :, 0] = rng.choice([-0.3, -0.1, 0.2, 3.0, -9.0], (m // 2, h))
    for pedals in (MotorState(), MotorState(1.5, 1, 0), MotorState(-2.0, -1, 0),
                   MotorState(-0.1, 1, 1)):
        ego = EgoModel(road, 4.2, 1.72, 15.0, np.zeros(0, dtype=int), np.zeros(0, dtype=int),
                       pedals=pedals)
        done, traj, box = _executed_rollout(state, policies, ego, P)
        for a, b in zip(box, r_safety.ego_box(traj)):
            np.testing.assert_array_equal(a, b)
        a, _, _ = r_motor.motor_filter(policies[..., 0], pedals.accel, pedals.side, pedals.held,
                                       P.pedal_hold_accel, P.pedal_hold_time, P.jerk_max, P.dt)
        np.testing.assert_array_equal(done[..., 0], a)
        np.testing.assert_array_equal(done[..., 1], policies[..., 1])
        s = np.broadcast_to(state, (m, 5))
        for k in range(h):  # the ego's steps, within the tyres' grip
            s = bicycle_step(s, done[:, k, 0], done[:, k, 1], P.dt, ego.wheelbase, EGO_LIMITS)
            np.testing.assert_array_equal(traj[:, k], s)
        old = executed(policies, ego, P)
        np.testing.assert_array_equal(done, old)
        np.testing.assert_array_equal(
            traj, rollout(state, old[..., 0], old[..., 1], P.dt, ego.wheelbase, EGO_LIMITS))
        assert (done[..., 0] != policies[..., 0]).any()  # the motor limits acted


def test_within_is_the_wrapped_test():
    """The lane term's alignment test without the remainder (``kernels.frame._within``) is
    ``abs(wrap_angle(d)) <= limit`` for every ``d``: at the limit to within 1e-16 of it, near
    3 and pi, beyond a turn, NaN and infinite."""
    from aif_controller.model import kernels
    from aif_controller.model.kinematics import wrap_angle
    from aif_controller.model.road import ALIGNED

    rng = np.random.default_rng(4)
    near = [lim + sign * off for lim in (ALIGNED, 3.0, np.pi) for sign in (-1, 1)
            for off in (0.0, 1e-16, 1e-15, 1e-13, 1e-12, 2e-12, 1e-11)]
    ds = np.concatenate([near, -np.array(near), rng.uniform(-20, 20, 2000),
                         [np.nan, np.inf, -np.inf, 2 * np.pi - ALIGNED, -2 * np.pi + ALIGNED]])
    ds = np.concatenate([ds, ds + 2 * np.pi, ds - 4 * np.pi])
    for limit in (ALIGNED, 0.0, 0.5):
        got = [kernels.frame._within(float(d), limit) for d in ds]
        with np.errstate(invalid="ignore"):  # the remainder of an infinite angle
            want = [bool(abs(wrap_angle(d)) <= limit) for d in ds]
        assert got == want
        assert limit == 0.0 or (any(got) and not all(got))


@pytest.mark.parametrize("net", list(NETS))
def test_route_lookup_by_blocks_is_the_plain_search(net):
    """The route look-ups through the samples' blocks give the indices and curvatures of the
    plain search over every sample: the nearest aligned sample of points near and far from
    the route (the lowest index among samples as near, which the samples repeated twice
    make common), and the sharpest curve ahead within the reach."""
    from aif_controller.model import kernels
    from aif_controller.model.anchors import CURVE_DECEL, _route_samples
    from aif_controller.model.road import COS_ALIGNED

    road = Road.from_net_file(NETS[net])
    rng = np.random.default_rng(5)
    curved = 0
    for trial in range(6):
        k = rng.integers(len(road.seg_a))
        near = road.segments_near(road.seg_a[k], 150.0)
        pts, heading, kappa = _route_samples(road, near if trial < 3 else
                                             near[road.seg_lane[near] == road.seg_lane[k]])
        if trial % 2:  # every sample twice: ties in every block
            pts, heading, kappa = (np.concatenate([a, a]) for a in (pts, heading, kappa))
        pts, kappa = np.ascontiguousarray(pts), np.ascontiguousarray(kappa)
        dirs = np.ascontiguousarray(np.stack([np.cos(heading), np.sin(heading)], axis=1))
        size = int(rng.choice([1, 3, kernels.ROUTE_BLOCK]))
        blocks = kernels.route_blocks(pts, kappa, size)
        assert len(blocks) == -(-len(pts) // size)
        a = 200
        s = np.column_stack([pts[rng.integers(len(pts), size=a)] + rng.normal(0, 8.0, (a, 2)),
                             rng.uniform(-np.pi, np.pi, a), rng.uniform(0, 25, a), np.zeros(a)])
        s[:20, :2] = pts[rng.integers(len(pts), size=20)]  # on a sample: a tie at distance 0
        c, sn = np.cos(s[:, 2]), np.sin(s[:, 2])
        fx, fy = s[:, 0] + 30.0 * c, s[:, 1] + 30.0 * sn
        j, j2, k_ahead = kernels.route_lookup(pts, dirs, kappa, blocks, size, s, c, sn, fx, fy,
                                              COS_ALIGNED, CURVE_DECEL)
        for i in range(a):
            assert j[i] == r_route.nearest_aligned(pts, dirs, s[i, 0], s[i, 1], c[i], sn[i])
            assert j2[i] == r_route.nearest_aligned(pts, dirs, fx[i], fy[i], c[i], sn[i])
            v = s[i, 3]
            reach = v * v / (2.0 * CURVE_DECEL) + v + 5.0
            rel = pts - s[i, :2]
            ahead = (rel @ np.array([c[i], sn[i]]) > 0) & (rel[:, 0] ** 2 + rel[:, 1] ** 2
                                                             <= reach * reach)
            assert k_ahead[i] == (np.abs(kappa[ahead]).max() if ahead.any() else 0.0)
        curved += int((k_ahead > 0).sum())
        assert (j >= 0).any()
        # a sample that is not finite: every sample is searched in turn
        bad = pts.copy()
        bad[0] = np.nan
        assert kernels.route_blocks(bad, kappa, size).shape == (0, 5)
    assert curved > 0 or net == "road"  # the curves ahead are exercised (the road is straight)


def safety_case(rng, m: int, h: int = 10, n: int = 30, far: float = 80.0):
    """Ego states (M, H, 5), steered and straight, one vehicle's particles spread over
    ``-20..far`` m ahead (P, H, 7), the same bunched around one of them (whole groups culled),
    and lane curvatures (M, H), NaN (off the route) for some; far from the origin at times."""
    origin = rng.choice([0.0, 3000.0])
    ego = np.zeros((m, h, 5))
    ego[..., 0] = origin + np.linspace(0, 40, h)[None] + rng.normal(0, 2.0, (m, 1))
    ego[..., 1] = origin + rng.normal(0, 2.0, (m, h))
    ego[..., 2] = rng.normal(0, 0.5, (m, h))
    ego[..., 3] = rng.uniform(0, 20, (m, h))
    ego[..., 4] = rng.choice([0.0, 1e-12, 0.02, -0.3, 0.6], (m, h))
    traj = np.zeros((n, h, 7))
    traj[..., 0] = origin + rng.uniform(-20, far, (n, h))
    traj[..., 1] = origin + rng.normal(0, 4.0, (n, h))
    traj[..., 2] = rng.uniform(-np.pi, np.pi, (n, h))
    traj[..., 3] = rng.uniform(0, 20, (n, h))
    bunch = traj.copy()
    bunch[..., :2] = traj[:1, :, :2] + rng.normal(0, 0.5, (n, h, 2))
    kappa = np.where(rng.random((m, h)) < 0.3, np.nan, rng.choice([0.0, 0.01, -0.1, 1e-10], (m, h)))
    return ego, traj, bunch, kappa


@pytest.mark.parametrize("seed,m,far", [(0, 40, 80.0), (1, 40, 80.0), (2, 40, 300.0),
                                        (3, 3, 80.0), (4, 3, 300.0)])
def test_safety_deficit_matches_every_pair(seed, m, far):
    """The deficits of the pairs :func:`kernels.safety_path` keeps and
    :func:`kernels.gap_deficits` computes are those of every pair of the reference
    (``reference.safety``), to single precision's rounding, for steered and lane-curvature paths, far from the origin too, with particles
    grouped (many ego states) and not (few), up to 300 m ahead (the gap's bound skips them)."""
    from reference.production import safety_deficit as _safety_deficit

    rng = np.random.default_rng(seed)
    ego, traj, bunch, kappa = safety_case(rng, m, far=far)
    in_path = 0
    for k, traj in ((None, traj), (kappa, traj), (None, bunch), (kappa, bunch)):
        want_d, want_c = r_safety.deficit_pairs(ego, 4.2, 1.72, traj, 4.5, 1.8, P, k)
        got_d, got_c = _safety_deficit(ego, 4.2, 1.72, traj, 4.5, 1.8, P, k)
        close_single(got_d, want_d, P.safety_min_gap)
        np.testing.assert_array_equal(got_c, want_c)
        in_path += int((want_d > 0).sum())
    assert in_path > 20 and (want_d == 0).mean() > 0.5  # both branches exercised


@pytest.mark.parametrize("seed", range(4))
def test_boxes_cull_no_pair_on_a_straight_path(seed):
    """On a straight path (curvature 0) the safety term culls a vehicle's particles by the
    boxes of their groups in the frame of the step's axis (``kernels.safety._box_near``): no particle
    of a pair with a deficit or a contact among every pair of the reference is culled, for
    clouds elongated along random directions with their edges at the lateral reach, behind the
    ego and at the far end of the gap's bound, far from the origin too; most particles are
    culled, and both deficits and contacts are exercised."""
    from aif_controller.model import kernels
    from aif_controller.model.safety import _ego_path, _particles
    from reference.production import safety_deficit as _safety_deficit

    rng = np.random.default_rng(10 + seed)
    m, h, n = 40, 8, 40
    half_len, half_wid = 0.5 * (4.2 + 4.5), 0.5 * (1.72 + 1.8)
    lateral = half_wid + P.safety_lateral_margin
    origin = rng.choice([0.0, 3000.0])
    th = rng.uniform(-np.pi, np.pi)
    ego = np.zeros((m, h, 5))
    along = np.linspace(0, 40, h)[None] + rng.normal(0, 2.0, (m, 1))
    ego[..., 2] = th + rng.normal(0, 0.05, (m, h))
    ego[..., 0] = origin + along * np.cos(th)
    ego[..., 1] = origin + along * np.sin(th)
    ego[..., 3] = rng.uniform(0, 20, (m, h))  # a steering angle of 0: straight paths
    traj = np.zeros((n, h, 7))
    phi = th + rng.choice([0.0, 0.1, np.pi / 2, rng.uniform(-np.pi, np.pi)])
    ahead = rng.uniform(-10, 120, h)  # from behind the ego to beyond the gap's bound
    side = rng.choice([-1.0, 1.0]) * (lateral + rng.uniform(-1.0, 1.5, h))
    ahead[:2], side[:2] = rng.uniform(-2, 2, 2), half_wid + rng.uniform(-1.0, 0.5, 2)  # touching
    spread = rng.normal(0, 1, (n, h, 2)) * [rng.uniform(1, 10), rng.uniform(0.1, 1)]
    cx = ego[0, :, 0] + ahead * np.cos(th) - side * np.sin(th)
    cy = ego[0, :, 1] + ahead * np.sin(th) + side * np.cos(th)
    traj[..., 0] = cx + spread[..., 0] * np.cos(phi) - spread[..., 1] * np.sin(phi)
    traj[..., 1] = cy + spread[..., 0] * np.sin(phi) + spread[..., 1] * np.cos(phi)
    traj[..., 2] = phi + rng.choice([0.0, np.pi, 1.2], (n, 1))
    traj[..., 3] = rng.uniform(0, 20, (n, h))
    want_d, want_c = r_safety.deficit_pairs(ego, 4.2, 1.72, traj, 4.5, 1.8, P)
    got_d, got_c = _safety_deficit(ego, 4.2, 1.72, traj, 4.5, 1.8, P)
    close_single(got_d, want_d, P.safety_min_gap)
    np.testing.assert_array_equal(got_c, want_c)
    assert (want_d > 0).sum() > 20 and want_c.sum() > 0
    path = _ego_path(ego, 4.2, P)
    size, members, grp, step = _particles(traj, m, P)[3]
    assert (path.kappa == 0).all()
    cand, flag = np.empty(n, dtype=np.int64), np.zeros(n, dtype=bool)
    culled = 0
    for only in (False, True):
        needed = (want_c if only else (want_d > 0) | want_c)
        for i in range(m):
            for k in range(h):
                v = np.float64(path.ve[i, k])
                stop = v * P.safety_response_time + v * v / (2.0 * P.safety_brake)
                row = (path.x0[i, k], path.y0[i, k], path.c[i, k], path.sn[i, k],
                       path.kappa[i, k], stop, np.float32(half_len), np.float32(half_wid),
                       np.float32(lateral), P.safety_min_gap, only)
                nc = (0 if kernels.safety._step_culled(step, k, *row)
                      else kernels.safety._row_candidates(size, members, grp, step, k, *row, cand, flag))
                kept = np.zeros(n, dtype=bool)
                kept[cand[:nc]] = True
                assert not (needed[i, k] & ~kept).any()
                culled += n - nc
    assert culled > 0.5 * 2 * m * h * n


@pytest.mark.parametrize("net", list(NETS))
def test_on_lanes_matches_numpy(net):
    """The points on a lane (:func:`kernels.on_lanes`, which tries the segment of the point
    before first) are those whose distance to some segment (``Road.frame``) is within its half
    width, for trajectories and scattered points."""
    from aif_controller.model import kernels

    road = Road.from_net_file(NETS[net])
    rng = np.random.default_rng(5)
    for _ in range(5):
        centre = road.seg_a[rng.integers(len(road.seg_a))]
        segs = road.segments_near(centre, 60.0)
        walk = centre + np.cumsum(rng.normal(0, 1.5, (300, 2)), axis=0)
        for pts in (walk, centre + rng.normal(0, 10.0, (300, 2))):
            want = (road.frame(pts, segs)[0] <= road.seg_half_width[segs][None]).any(axis=1)
            got = kernels.on_lanes(np.ascontiguousarray(pts), road.seg_rows(segs))
            np.testing.assert_array_equal(got, want)
            assert want.any() and not want.all()


@pytest.mark.parametrize("net", list(NETS))
def test_on_road_tests_every_junction_near(net):
    """``Road.on_road``, which skips the junctions where the box of the points is too far from
    them, against every junction's area tested as before (the junctions near the points'
    mean within the points' spread); from points and from states (x, y first) with the
    segments' rows given, a NaN point among them at times."""
    import shapely

    from aif_controller.model.road import _spread

    road = Road.from_net_file(NETS[net])
    rng = np.random.default_rng(9)
    hits = skipped = 0
    for k in range(40):
        centre = (road.junctions[k % len(road.junctions)].centre if k % 2 and road.junctions
                  else road.seg_a[rng.integers(len(road.seg_a))])
        spread = rng.choice([0.5, 5.0, 30.0])
        if k % 4 == 1 and road.junctions:  # a small cloud near a junction's edge
            j = road.junctions[k % len(road.junctions)]
            a = rng.uniform(-np.pi, np.pi)
            centre = j.centre + rng.uniform(0.5, 1.1) * j.radius * np.array([np.cos(a), np.sin(a)])
            spread = 0.3
        segs = road.segments_near(centre, 60.0)
        pts = centre + rng.normal(0, spread, (rng.integers(1, 200), 2))
        if k % 7 == 3:
            pts[rng.integers(len(pts))] = np.nan
        want = (road.frame(pts, segs)[0] <= road.seg_half_width[segs][None]).any(axis=1)
        for j in road.junctions_near(pts.mean(axis=0), 0.0, spread=_spread(pts)):
            want |= shapely.contains_xy(road.junctions[j].area, pts[:, 0], pts[:, 1])
        got = road.on_road(pts, segs)
        np.testing.assert_array_equal(got, want)
        states = np.column_stack([pts, rng.normal(0, 1, (len(pts), 3))])
        np.testing.assert_array_equal(road.on_road(states, segs, rows=road.seg_rows(segs)),
                                      want)
        hits += int(want.sum())
        skipped += bool(road.junctions) and not road._junction_in_box(pts)
    assert hits > 0
    assert not road.junctions or 0 < skipped < 40  # the box's shortcut taken, and not


def test_standstill_matches_numpy():
    """The collision's end of the trip in the safety term (:func:`kernels.standstill`) is the
    reference's ``(1 - free) (speed_term(0) - speed_term(v))`` added element by element, to the
    last bit: signed zeros and NaN speeds too."""
    from aif_controller.model import kernels

    rng = np.random.default_rng(3)
    for v_des in (0.0, 8.0, 17.88, 30.0):
        v = rng.uniform(0, 35, (50, 30)) * rng.choice([0.0, 1.0], (50, 30), p=[0.1, 0.9])
        free = np.where(rng.random((50, 30)) < 0.5, 1.0, rng.random((50, 30)))
        g = rng.normal(0, 100, (50, 30)) * rng.choice([0.0, -0.0, 1.0], (50, 30))
        v[0, :3] = np.nan, np.inf, v_des
        st0 = r_pref.speed_term(0.0, v_des, P)
        want = np.array([[gik + (1.0 - fik) * (st0 - r_pref.speed_term(vik, v_des, P))
                          for gik, fik, vik in zip(*rows)] for rows in zip(g, free, v)])
        kernels.standstill(g, free, v, v_des, 2 * P.pref_sigma_speed ** 2,
                           P.pref_speed_quadratic_max)
        np.testing.assert_array_equal(g, want)
        np.testing.assert_array_equal(np.signbit(g), np.signbit(want))


@pytest.mark.parametrize("seed", range(3))
def test_safety_accumulation_matches_numpy(seed):
    """The safety term's sums over the vehicles, the standstill and the comfort of the actions
    after a contact (:func:`kernels.safety_add`, :func:`kernels.safety_end`) are the
    reference's (``reference.safety.accumulate``): sums above 1,
    particles in contact before the first step for all policies or each, actions beyond the
    comfort terms' knees, a NaN, without actions, and with no contact at all."""
    from aif_controller.model import kernels

    rng = np.random.default_rng(seed)
    m, h, n = 30, 12, 20
    traj = rng.normal(0, 10, (m, h, 5))
    traj[..., 3] = rng.uniform(0, 30, (m, h))
    actions = rng.normal(0, 3, (m, h, 2))
    weights = [rng.dirichlet(np.ones(n)) for _ in range(3)]
    for contact in (True, False):
        sums = [(np.where(rng.random((m, h)) < 0.5, 0.0, rng.uniform(0, 1.5, (m, h))),
                 np.where((rng.random((m, h)) < 0.5) | (not contact), 0.0,
                          rng.uniform(0, 1.3, (m, h)))) for _ in weights]
        if contact:
            sums[0][1][0, 3] = np.nan  # numpy.minimum keeps a NaN
        befores = [np.zeros((1, n), dtype=bool), rng.random((1, n)) < 0.2 * contact,
                   rng.random((m, n)) < 0.1 * contact]
        for act in (actions, None):
            want = r_safety.accumulate(traj, 15.0, sums, befores, weights, P, act)
            g, free, free0 = np.zeros((m, h)), np.ones((m, h)), np.ones((m, 1))
            for (u_sum, seen_sum), before, w in zip(sums, befores, weights):
                kernels.safety_add(g, free, u_sum, seen_sum, P.g_safety)
                free0 = free0 * (1.0 - np.minimum(before @ w, 1.0))[:, None]
            kernels.safety_end(g, free, free0, traj,
                               np.zeros((0, h, 2)) if act is None else act, 15.0,
                               P.kernel.comfort)
            np.testing.assert_array_equal(g, want)
            assert (free < 1).any() == contact


@pytest.mark.parametrize("knots", [1, 2, 6, 11])
def test_knot_policies_match_numpy(knots):
    """A replan's candidates from their knot offsets (:func:`kernels.knot_policies`) are
    ``clip_policy(reference + einsum(W, z))``, to the last bit, signed zeros too, and with
    offsets of zero, of -0, infinite and NaN (the knots of zero weight added there)."""
    from aif_controller.model import kernels
    from aif_controller.model.kinematics import LIMITS
    from aif_controller.model.planner import clip_policy, interpolation_matrix

    rng = np.random.default_rng(knots)
    w = interpolation_matrix(30, knots)
    reference = rng.normal(0, 2.0, (30, 2)) * rng.choice([0.0, 1.0], (30, 2))
    for scale in (0.01, 1.0, 30.0):
        z = rng.normal(0, scale, (100, knots, 2))
        z[0], z[1], z[2, -1, 0], z[3, 0, 1] = 0.0, -0.0, np.inf, np.nan
        with np.errstate(invalid="ignore"):  # an infinite offset times a zero weight
            want = clip_policy(reference[None] + np.einsum("hk,mkc->mhc", w, z))
        got = kernels.knot_policies(reference, w, z, LIMITS.accel, LIMITS.steer_rate)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(np.signbit(got), np.signbit(want))


@pytest.mark.parametrize("seed", range(4))
def test_touched_are_the_contacts(seed):
    """The particles a policy's first steps touch, from the pairs in contact alone
    (``safety._touched``), are those with a contact among every pair of the reference."""
    from aif_controller.model.ego import EgoModel, Other
    from aif_controller.model.safety import _touched

    rng = np.random.default_rng(seed)
    ego_traj, traj, bunch, _ = safety_case(rng, 1, h=12, n=40, far=40.0)
    traj[:20, :, :2] = ego_traj[0, None, :, :2] + rng.normal(0, 2.0, (20, 12, 2))
    road = Road.from_net_file(NETS["road"])
    ego = EgoModel(road, 4.2, 1.72, 15.0, np.zeros(0, dtype=int), np.zeros(0, dtype=int))
    others = [Other("a", traj, np.full(40, 1 / 40), 4.5, 1.8),
              Other("b", bunch, np.full(40, 1 / 40), 4.2, 1.72)]
    got = _touched(ego_traj[:, :11], ego, others, P)
    touched = 0
    for o, mask in zip(others, got):
        want = r_safety.deficit_pairs(ego_traj[:, :11], 4.2, 1.72, o.traj[:, :11], o.length,
                                      o.width, P)[1].any(axis=1)
        np.testing.assert_array_equal(mask, want)
        touched += int(want.sum())
    assert touched > 0


@pytest.mark.parametrize("seed", range(3))
def test_safety_terms_match_the_reference(seed):
    """The safety term from the kept pairs' sums (:func:`kernels.safety_sums`) against the
    reference's every pair (``reference.safety.safety_terms``), to single precision's rounding,
    for whole horizons and for the last step with particles already in contact before it, per
    policy or for all."""
    from aif_controller.model.ego import Other
    from aif_controller.model.safety import safety_terms

    rng = np.random.default_rng(seed)
    m, h, n = 40, 10, 30
    ego, traj, bunch, kappa = safety_case(rng, m, h, n)
    others = [Other("a", traj, rng.dirichlet(np.ones(n)), 4.5, 1.8),
              Other("b", bunch, rng.dirichlet(np.ones(n)), 4.2, 1.72)]
    wb = P.wheelbase_ratio * 4.2
    for step_slice, collided in ((slice(None), None),
                                 (slice(h - 1, h), [rng.random((1, n)) < 0.2 for _ in others]),
                                 (slice(h - 1, h), [rng.random((m, n)) < 0.2 for _ in others])):
        e = ego[:, step_slice]
        k = kappa[:, step_slice]
        want = r_safety.safety_terms(e, 4.2, 1.72, 15.0, others, P, step_slice, collided, k)
        got = safety_terms(e, 4.2, 1.72, 15.0, others, P, step_slice, collided, k, wb)
        close_single(got, want, abs(P.g_safety))
        assert (want < 0).any()


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("from_rows", [True, False], ids=["rows", "pairs"])
def test_safety_sums_match_every_pair(seed, from_rows, monkeypatch):
    """The safety term's sums of one vehicle (``safety._safety_sums``), straight from the pairs
    (:func:`kernels.safety_rows`, :func:`kernels.safety_finish`) and from the kept pairs
    (:func:`kernels.safety_sums`), are those of the reference's every pair in a plain loop in
    particle order, to single precision's rounding: particles in contact before the first step or by then, deficits across
    0 and the full violation (``u = 1``), headings across every class of deceleration; the
    rows' undecided pairs and their decided ones both exercised."""
    from aif_controller.model import kernels
    from aif_controller.model.ego import Other
    from aif_controller.model.safety import _ego_path, _near, _safety_sums, _vehicle_particles

    if from_rows and not kernels.cos_tol_holds():
        pytest.skip("numpy's single-precision cosine is not as accurate as safety_rows assumes")
    monkeypatch.setattr(kernels.safety, "_COS_TOL", from_rows)
    rows = kernels.safety_rows
    calls = []
    monkeypatch.setattr(kernels, "safety_rows", lambda *a: calls.append(rows(*a)) or calls[-1])
    rng = np.random.default_rng(seed)
    m, h, n = 40, 10, 30
    ego, traj, bunch, kappa = safety_case(rng, m, h, n)
    # oncoming, leading and crossing particles in the ego's lane, from touching to far ahead
    traj[: n // 2, :, 1] = ego[0, :, 1][None] + rng.normal(0, 1.0, (n // 2, h))
    traj[: n // 2, :, 2] = rng.choice([0.0, np.pi, 1.2, -2.1, np.pi / 3], (n // 2, 1))
    # ego states along a straight lane and one vehicle's particles
    # bunched ahead in it, oncoming, leading or crossing, their gaps from touching to far
    along = ego.copy()
    along[..., 1] = rng.normal(0, 0.3, (m, h))
    along[..., 2] = rng.normal(0, 0.01, (m, h))
    lane = np.zeros((n, h, 7))
    lane[..., 0] = ego[0, :, 0][None] + rng.uniform(0, 90, h)[None] + rng.normal(0, 0.3, (n, h))
    lane[..., 1] = rng.normal(0, 0.3, (n, h))
    lane[..., 2] = rng.choice([np.pi, 0.0, 1.5], h)[None] + rng.normal(0, 0.05, (n, h))
    lane[..., 3] = rng.uniform(0, 20, (n, h))
    # ... and out of reach at every other step: those rows hold the particles in contact
    apart = lane.copy()
    apart[:, 1::2, 0] += 1000.0
    wb = P.wheelbase_ratio * 4.2
    decided = undecided = 0
    for e, o_traj, k in ((ego, traj, None), (ego, traj, kappa), (ego, bunch, kappa),
                         (along, lane, np.zeros((m, h))), (along, apart, np.zeros((m, h)))):
        weights = rng.dirichlet(np.ones(n))
        other = Other("a", o_traj, weights, 4.5, 1.8)
        pairs = r_safety.deficit_pairs(e, 4.2, 1.72, o_traj, 4.5, 1.8, P, k)
        for collided in (np.zeros((1, n), dtype=bool), rng.random((1, n)) < 0.2,
                         rng.random((m, n)) < 0.1):
            path = _ego_path(e, 4.2, P, k, wb)
            got = _safety_sums(path, 4.2, 1.72, other, slice(None), P, collided)
            want = r_safety.sums(e, 4.2, 1.72, o_traj, 4.5, 1.8, weights, collided, P, k,
                                 pairs=pairs)
            close_single(got[0], want[0], 1.0)
            np.testing.assert_allclose(got[1], want[1], rtol=1e-12, atol=1e-12)
            assert (want[0] > 0).any() and ((want[0] > 0) & (want[1] < want[0])).any()
            if o_traj is apart:  # the steps out of reach are skipped, their contacts kept
                near = _near(path, 4.2, 1.72, 4.5, 1.8,
                             _vehicle_particles(other, slice(None), m, P)[3], P, steps=True)
                assert near[::2].all() and not near[1::2].any()
                assert collided.any() <= (want[1][:, 1::2] > 0).any()
            if calls:
                u_sum, _, ri, _, _, _, need = calls.pop()[:7]
                undecided += int(need.sum())
                decided += int((u_sum > 0).sum())
    assert not from_rows or (decided > 20 and undecided > 20)


@pytest.mark.parametrize("seed", range(3))
def test_ego_path_matches_numpy(seed):
    """The box of the ego's states (:func:`kernels.ego_box`) and the paths' curvatures
    (``safety._path_circle``, the steering angle's only where off the route) are the
    reference's, to the last bit: NaN states, one policy, states all on the route, all off it and some."""
    from aif_controller.model import kernels
    from aif_controller.model.safety import _path_circle

    rng = np.random.default_rng(seed)
    for m, h in ((1, 30), (40, 10), (100, 30)):
        traj = rng.normal(0, 50, (m, h, 5))
        traj[..., 3] = rng.uniform(-1, 20, (m, h))
        traj[..., 4] = rng.normal(0, 0.3, (m, h))
        nan = traj.copy()
        nan[rng.random((m, h, 5)) < 0.02] = np.nan
        for t in (traj, nan, -np.abs(traj)):
            got, want = kernels.ego_box(np.ascontiguousarray(t)), r_safety.ego_box(t)
            np.testing.assert_array_equal(got[0], want[0])
            np.testing.assert_array_equal(got[1], want[1])
            assert got[2] == want[2] or (np.isnan(got[2]) and np.isnan(want[2]))
        e32 = traj.astype(np.float32)[:, :, None, :]
        for share, wb in ((0.0, 2.6), (0.3, 2.6), (1.0, 2.6), (0.3, np.float64(2.6))):
            kappa = np.where(rng.random((m, h)) < share, np.nan, rng.normal(0, 0.05, (m, h)))
            k = kappa.astype(np.float32)[:, :, None]
            got = _path_circle(e32, wb, k)[5]
            want = r_safety.path_kappa(e32, wb, k)
            assert got.dtype == want.dtype
            np.testing.assert_array_equal(got, want)



@pytest.mark.parametrize("seed", range(3))
def test_ego_path_casts_match_numpy(seed):
    """The path arrays of ``safety._ego_path`` from one compiled pass (:func:`kernels.ego_path`,
    the steering angle's curvature off the route in numpy) are those of the numpy casts and
    ``safety._path_circle`` over (M, H, 1), to the last bit and in dtype: NaN states, a
    curvature of -0, one beyond single precision's range and ones at the straight test's
    bound of 1e-9 (in single precision), states all on the route, all off it and some."""
    from aif_controller.model.safety import _ego_path, _path_circle

    rng = np.random.default_rng(seed)
    tol = np.float32(1e-9)
    edge = [-0.0, float(tol), float(np.nextafter(tol, np.float32(1))), 9.999999999e-10,
            float(np.nextafter(tol, np.float32(0))), 1e39]
    for m, h in ((1, 30), (40, 10), (100, 30)):
        traj = rng.normal(0, 50, (m, h, 5))
        traj[..., 3] = rng.uniform(-1, 20, (m, h))
        traj[..., 4] = rng.normal(0, 0.3, (m, h)) * rng.choice([0.0, 1.0], (m, h), p=[0.1, 0.9])
        traj[rng.random((m, h, 5)) < 0.02] = np.nan
        for share in (0.0, 0.3, 1.0):
            kappa = np.where(rng.random((m, h)) < share, np.nan, rng.normal(0, 0.05, (m, h)))
            flat = kappa.reshape(-1)
            flat[:len(edge)] = edge[:len(flat)]
            if share:
                flat[-1] = np.inf
            got = _ego_path(traj, 4.2, P, kappa, 2.6, box=(None, None, 0.0))
            e32 = traj.astype(np.float32)
            with np.errstate(over="ignore"):  # 1e39 in single precision
                k32 = kappa.astype(np.float32)[:, :, None]
            want = [np.ascontiguousarray(a[..., 0]) for a in
                    _path_circle(e32[:, :, None, :], 2.6, k32)]
            want += [np.abs(want[5]) < 1e-9, np.ascontiguousarray(e32[:, :, 3])]
            for name, w in zip(("x0", "y0", "th", "c", "sn", "kappa", "straight", "ve"), want):
                g = getattr(got, name)
                assert g.dtype == w.dtype and g.flags.c_contiguous, name
                np.testing.assert_array_equal(g, w, err_msg=name)
                np.testing.assert_array_equal(np.signbit(g), np.signbit(w), err_msg=name)
            assert got.straight.any() and not got.straight.all()


@pytest.mark.parametrize("seed", range(3))
def test_evaluation_sums_match_numpy(seed):
    """The end of a policy evaluation (:func:`kernels.evaluation_sums`) is the numpy code it
    replaced, to the last bit: ``g_prag`` and the terms zeroed from the route's end on
    (``planner.arrived``), and the efe with ``numpy.sum``'s pairwise order (horizons across
    its blocks of 8 and its split beyond 128), signed zeros, NaN and infinities, the gaussian
    ``g_epist`` as a broadcast view and the looming one per policy."""
    from aif_controller.model import kernels

    rng = np.random.default_rng(seed)
    for m, h in ((1, 30), (100, 30), (7, 1), (5, 7), (5, 8), (5, 17), (3, 129), (3, 300)):
        terms = [rng.normal(0, 10.0 ** rng.integers(-3, 6), (m, h))
                 * rng.choice([0.0, -0.0, 1.0], (m, h), p=[0.1, 0.1, 0.8]) for _ in range(3)]
        terms[1][0, 0], terms[2][-1, -1] = np.nan, -np.inf
        reached = rng.random((m, h)) < 0.05
        for ge in (np.broadcast_to(rng.uniform(0, 3, h), (m, h)), rng.uniform(0, 3, (m, h))):
            for weight in (0.0, 0.7):
                for done in (None, reached):
                    g_ego, g_coll, g_safe = (t.copy() for t in terms)
                    with np.errstate(invalid="ignore"):  # NaN and inf terms
                        want_prag = g_ego + g_coll + g_safe
                        want = [want_prag, g_coll, g_safe]
                        if done is not None:
                            ended = np.logical_or.accumulate(done, axis=1)
                            want = [np.where(ended, 0.0, g) for g in want]
                        want_efe = -(want[0] + weight * ge).sum(axis=1)
                    g_prag, efe = kernels.evaluation_sums(
                        g_ego, g_coll, g_safe, np.zeros((0, 0), dtype=bool) if done is None
                        else done, ge, weight)
                    for got, w in zip((g_prag, g_coll, g_safe, efe), want + [want_efe]):
                        np.testing.assert_array_equal(got, w)
                        np.testing.assert_array_equal(np.signbit(got), np.signbit(w))


@pytest.mark.parametrize("seed", range(3))
def test_cem_refit_matches_numpy(seed):
    """A cross-entropy iteration's refit (:func:`kernels.cem_refit`) is the numpy code it
    replaced, to the last bit: the first of the stable argsort and the elites' mean and
    standard deviation above the floor, with ties (0 and -0 too), NaN values, fewer samples
    than elites, one elite, a NaN sample and a floor above some deviations."""
    from aif_controller.model import kernels

    rng = np.random.default_rng(seed)
    for s, shape in ((100, (5, 2)), (100, (2,)), (7, (3, 2)), (1, (2,)), (40, (11, 2))):
        for trial in range(20):
            z = rng.normal(0, 10.0 ** rng.integers(-4, 4), (s,) + shape)
            g = rng.normal(0, 100, s)
            if trial % 2:
                g = np.round(g / 50) * 50  # ties
                g[rng.random(s) < 0.1] = -0.0
            if trial % 3 == 0:
                g[rng.random(s) < 0.2] = np.nan
            floor = rng.uniform(0, 2 * np.abs(z).mean(), shape)
            if trial % 5 == 4:
                z[rng.integers(s)] = np.nan
            for n_el in (1, 10, 200):
                order = np.argsort(g, kind="stable")
                el = z[order[:n_el]]
                want_mu = el.mean(axis=0)
                want_sd = np.maximum(el.std(axis=0), floor)
                top, mu, sd = kernels.cem_refit(z.reshape(s, -1), g, n_el, floor.reshape(-1))
                assert top == order[0]
                for got, w in ((mu, want_mu), (sd, want_sd)):
                    np.testing.assert_array_equal(got.reshape(shape), w)
                    np.testing.assert_array_equal(np.signbit(got.reshape(shape)), np.signbit(w))

def test_pair_path_on_a_straight_line_is_the_general_formula():
    """On a straight line (curvature 0) :func:`kernels.safety._pair_path` skips the hypot and the
    division: the same verdict, ``s`` and ``|d|`` as the general formula in single precision,
    for points on and off the path, behind the ego, and at infinite, huge and NaN offsets,
    where the general formula's ``0 * (x^2 + y^2)`` is NaN."""
    from aif_controller.model import kernels

    rng = np.random.default_rng(5)
    pts = rng.normal(0, 6, (1, 400, 2)).astype(np.float32)
    pts[0, :8] = [[np.inf, 0], [-np.inf, 0], [0, np.inf], [np.nan, 0], [2e19, 0.5],
                  [0.5, 2e19], [-1e19, 0.1], [3.0, -0.0]]
    f32 = np.float32
    lateral, neg_half_len = f32(2.22), f32(-4.3)
    seen = {True: 0, False: 0}
    for ax, ay, th in ((0.0, 0.0, 0.0), (1.5, -2.0, 0.7), (-3.0, 1.0, -2.9)):
        cc, ss = f32(np.cos(th)), f32(np.sin(th))
        for j in range(pts.shape[1]):
            got = kernels.safety._pair_path(pts, 0, j, f32(ax), f32(ay), cc, ss, f32(0.0), True,
                                     lateral, neg_half_len)
            with np.errstate(all="ignore"):
                dx, dy = pts[0, j, 0] - f32(ax), pts[0, j, 1] - f32(ay)
                x, y = cc * dx + ss * dy, -ss * dx + cc * dy
                u = f32(1.0) - f32(0.0) * y
                d = (f32(2.0) * y - f32(0.0) * (x * x + y * y)) / (f32(1.0) + f32(1.0))
            inside = bool(u > 0 and abs(d) <= lateral and x >= neg_half_len)
            assert got[0] == inside, (j, pts[0, j], got)
            if inside:
                assert got[1] == x and abs(got[2]) == abs(d) and got[3] == 0
            seen[inside] += 1
    assert seen[True] > 100 and seen[False] > 100


def test_near_box_matches_numpy():
    """Whether a vehicle's particles come within reach of the ego's states
    (:func:`kernels.near_box`), and at which steps (:func:`kernels.near_steps`), as the
    reference decides it, near the edge of the reach and with NaN."""
    from aif_controller.model import kernels

    rng = np.random.default_rng(5)
    decided = set()
    for trial in range(400):
        h = int(rng.integers(1, 31))
        lo = rng.normal(0, 30, (h, 2))
        hi = lo + rng.uniform(0, 20, (h, 2))
        sx, sy = rng.normal(0, 40, h), rng.normal(0, 40, h)
        srad, sreach = rng.uniform(0, 5, h), rng.uniform(0, 30, h)
        if trial % 5 == 0:
            sx[rng.random(h) < 0.3] = np.nan
        reach = float(rng.uniform(0, 40))
        want = r_safety.near(lo, hi, sx, sy, srad, sreach, reach)
        assert kernels.near_box(lo, hi, sx, sy, srad, sreach, reach) == want
        decided.add(want)
        steps = kernels.near_steps(lo, hi, sx, sy, srad, sreach, reach)
        assert [bool(x) for x in steps] == [
            r_safety.near(lo[k:k + 1], hi[k:k + 1], sx[k:k + 1], sy[k:k + 1], srad[k:k + 1],
                     sreach[k:k + 1], reach) for k in range(h)]
    assert decided == {True, False}


def test_particles_of_a_slice_are_the_sliced_ones():
    """A vehicle's particles as the safety term reads them at some horizon steps
    (``safety._vehicle_particles``, sliced from the whole horizon) are those computed from
    the predictions at those steps alone."""
    from aif_controller.model.ego import Other
    from aif_controller.model.safety import _particles, _vehicle_particles

    rng = np.random.default_rng(6)
    traj = rng.normal(0, 20, (30, 12, 7))
    o = Other("a", traj, np.full(30, 1 / 30), 4.5, 1.8)
    for steps in (slice(None), slice(0, 11), slice(11, 12)):
        for m in (1, 40):
            got = _vehicle_particles(o, steps, m, P)
            want = _particles(traj[:, steps], m, P)
            flat = [(a, b) for a, b in zip(got, want) if not isinstance(a, tuple)]
            flat += [(a, b) for ga, gb in zip(got, want) if isinstance(ga, tuple)
                     for a, b in zip(ga, gb)]
            for a, b in flat:
                np.testing.assert_array_equal(a, b)
                assert np.ndim(a) == 0 or a.flags.c_contiguous
    assert any(key[:3] == (None, None, None) for key in o.cache)


@pytest.mark.parametrize("single", [True, False])
def test_lane_bounds_decide_as_the_states(single):
    """The bounds that score a candidate without its states (``kernels.norms._lane_bounds``) against
    the plain scores of those states (``reference.prediction.candidates``): every value they decide
    is the plain one; with one segment in reach they decide compliant, marginal and gross
    candidates (most of them), with more only compliant ones. The same from the steering
    angles, the slip angles bounded without a library call (``kernels.norms._slip_bound``): nearly
    as many decided."""
    from aif_controller.model import kernels

    road = Road.from_net_file(NETS["road"])
    rng = np.random.default_rng(17 + single)
    params = replace(P, norm_p_marginal=0.25, norm_p_gross=0.125)  # exact in binary
    args = None
    decided, values, decided_steer = 0, set(), 0
    for trial in range(8):
        k = int(rng.integers(len(road.seg_a)))
        n = 60
        p = np.zeros((n, 7))
        t = rng.uniform(5.0, road.seg_len[k] - 60.0, n)
        lateral = rng.normal(0.0, 0.8, n)
        normal = np.array([-road.seg_dir[k, 1], road.seg_dir[k, 0]])
        p[:, :2] = road.seg_a[k] + t[:, None] * road.seg_dir[k] + lateral[:, None] * normal
        p[:, 2] = road.seg_heading[k] + rng.normal(0, 0.02, n)
        p[:, 3] = rng.uniform(0.0, 25.0, n)
        p[:, 4] = rng.normal(0, 0.01, n)
        p[:, 5] = rng.normal(0, 1.0, n)
        segs = np.array([k]) if single else road.segments_near(road.seg_a[k], 800.0)
        ctx = NormContext(segs, np.zeros(0, dtype=int), 0.0, 4.2, 1.72)
        model = bf.Transition(road, ctx, 1.0, 1.5, 0.1, params, steer_walk=False)
        seed = int(rng.integers(2**32))
        _, want = ref_candidates(model, p, np.random.default_rng(seed))
        # the reference's draws: numpy's normals (2, P, M); no stop line, so no norm action
        z = np.random.default_rng(seed).standard_normal((2, n, P.norm_candidates))
        a, _, d1 = kernels.controls(p, z, *bf._control_args(model), params.dt,
                                    LIMITS.accel, LIMITS.steer_rate, LIMITS.steer)
        beta = kernels.libm_slip(d1)
        norms, vehicle = model.params.kernel.norms, model.vehicle
        dt, la_dt, n_la, length, width = (norms.dt, norms.la_dt, norms.n_la, vehicle.length,
                                          vehicle.width)
        q = np.empty(a.shape[1])
        seg = road.seg_rows(np.array([k]))[0]
        for i in range(n):
            rx, ry = p[i, 0] - seg[0], p[i, 1] - seg[1]
            c, s = np.cos(p[i, 2]), np.sin(p[i, 2])
            frame = (rx * seg[2] + ry * seg[3], ry * seg[2] - rx * seg[3],
                     np.arctan2(s * seg[2] - c * seg[3], c * seg[2] + s * seg[3]), p[i, 3])
            kernels.norms._lane_bounds(*frame, a[i], beta[i], dt, la_dt, n_la, length, width, seg[4],
                                 seg[5], single, params.norm_p_marginal, params.norm_p_gross, q)
            ok = q >= 0
            np.testing.assert_array_equal(q[ok], want[i, ok])
            decided += int(ok.sum())
            values |= set(q[ok])
            q2 = np.empty_like(q)
            kernels.norms._lane_bounds(*frame, a[i], d1[i], dt, la_dt, n_la, length, width, seg[4],
                                 seg[5], single, params.norm_p_marginal, params.norm_p_gross, q2,
                                 True)
            np.testing.assert_array_equal(q2[q2 >= 0], want[i, q2 >= 0])
            decided_steer += int((q2 >= 0).sum())
    assert decided > (0.8 if single else 0.3) * 8 * 60 * P.norm_candidates
    assert values == ({1.0, 0.25, 0.125} if single else {1.0})
    assert decided_steer >= decided - 8 * 60 // 2


def test_slip_bound_bounds_the_slip_angle():
    """``kernels.norms._slip_bound`` against the slip angle, over every steering angle."""
    from aif_controller.model import kernels
    d = np.concatenate([np.linspace(-0.6, 0.6, 200001), np.geomspace(1e-12, 0.6, 5000)])
    want = kernels.libm_slip(d)
    for x, w in zip(d, want):
        b, eps = kernels.norms._slip_bound(x)
        assert abs(b - w) <= eps
        b, eps = kernels.norms._slip_bound(-x)
        assert abs(b + w) <= eps


def stop_line_case(road: Road, rng: np.random.Generator, n: int = 40):
    """Particles (n, 7) of a vehicle on a random lane with its end as the stop line to respect,
    from 60 m before the line to 10 m past it (along the lane, or beyond its end), at speeds
    from standing to 20 m/s: every branch of the right of way, and its thresholds near."""
    lanes = [li for li in range(len(road.lane_ids)) if not road.lane_internal[li]]
    lane = int(rng.choice(lanes))
    segs = road.lane_segments(lane)
    end = road.lane_end(lane)
    s = end - rng.uniform(-10.0, 60.0)
    s = float(np.clip(s, 0.0, end + 10.0))
    k = segs[min(np.searchsorted(road.seg_s0[segs], s, side="right") - 1, len(segs) - 1)]
    k = segs[0] if k < 0 else k
    centre = road.seg_a[k] + (s - road.seg_s0[k]) * road.seg_dir[k]
    p = np.zeros((n, 7))
    p[:, :2] = centre + rng.normal(0, rng.choice([0.05, 0.5, 2.0]), (n, 2))
    p[:, 2] = road.seg_heading[k] + rng.normal(0, rng.choice([0.02, 0.3]), n)
    p[:, 3] = rng.choice([0.0, 0.3, 1.0]) * rng.uniform(0.0, 20.0, n)
    p[:, 4] = rng.normal(0, 0.03, n)
    p[:, 5] = rng.normal(0, 2.0, n)
    p[:, 6] = rng.normal(0, 0.05, n)
    ctx = NormContext(road.segments_near(centre, 80.0), segs, end, 4.2, 1.72)
    return p, ctx


def stop_line_models(seed: int, n: int):
    """60 :func:`stop_line_case` cases on the crossing net: the generator (its draws go on in
    the test), the particles and the kernels' arguments by name."""
    road = Road.from_net_file(NETS["crossing"])
    rng = np.random.default_rng(seed)
    for _ in range(60):
        p, ctx = stop_line_case(road, rng, n=n)
        model = bf.Transition(road, ctx, 1.0, 1.5, 0.3, P)
        nm, v = P.kernel.norms, model.vehicle
        yield rng, p, SimpleNamespace(
            dt=nm.dt, la=nm.la_dt, n_la=nm.n_la, length=v.length, width=v.width, seg=v.seg,
            row=v.row, row_s0=v.row_s0, stop_s=v.stop_s, cos_al=nm.cos_aligned,
            comfort=nm.comfort, max_decel=nm.max_decel, pm=nm.p_marg, pg=nm.p_gross, cap=v.cap,
            a_max=nm.a_max)


@pytest.mark.parametrize("net", list(NETS))
def test_scores_before_a_stop_line_match_the_reference(net):
    """Near a stop line the compiled scores decide the right of way from approximate states
    and leave whole candidates to the lane's bounds where the line cannot lower them
    (``kernels.norms._row_decide``, ``kernels.norms._row_free``): the same scores as the
    reference's, and the same states to 1e-12, with every product of the two norms."""
    road = Road.from_net_file(NETS[net])
    rng = np.random.default_rng(zlib.crc32(net.encode()) + 5)
    scores = set()
    for trial in range(40):
        p, ctx = stop_line_case(road, rng)
        model = bf.Transition(road, ctx, 1.0, 1.5, 0.3, P, steer_walk=bool(trial % 2),
                              accel_decay=0.9, steer_decay=1.0)
        seed = int(rng.integers(2**32))
        s_ref, sc_ref = ref_candidates(model, p, np.random.default_rng(seed))
        s_new, sc_new = bf.candidates(model, p, np.random.default_rng(seed))
        np.testing.assert_allclose(s_new, s_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(sc_new, sc_ref)
        scores |= set(np.unique(sc_ref))
    levels = {1.0, P.norm_p_marginal, P.norm_p_gross}
    assert {a * b for a in levels for b in levels} <= scores | {P.norm_p_gross ** 2}


def test_row_decide_is_the_right_of_way_of_every_nearby_position():
    """``kernels.norms._row_decide`` of a position, where it decides, is ``_row_p`` of every position
    within ``POS_TOL`` of it; and it decides most positions (not only the far ones)."""
    from aif_controller.model import kernels as K

    decided = total = 0
    seen = set()
    for rng, p, k in stop_line_models(11, 20):
        args = (k.row, k.row_s0, k.stop_s, k.length, k.comfort, k.max_decel, k.pm, k.pg)
        for x, y, _th, v, *_ in p:
            got = K.norms._row_decide(x, y, v, *args)
            total += 1
            if got < 0:
                continue
            decided += 1
            seen.add(got)
            for dx, dy in rng.uniform(-K.norms.POS_TOL, K.norms.POS_TOL, (8, 2)):
                assert K.norms._row_p(x + dx, y + dy, v, *args) == got
    assert decided > 0.95 * total
    assert seen == {1.0, P.norm_p_marginal, P.norm_p_gross}


def test_row_free_candidates_stay_at_one():
    """Every judged state of a candidate that ``kernels.norms._row_free`` leaves to the lane alone has
    the right of way's value 1 (its states stepped as ``kernels.norms._score_exact`` steps them, in
    any direction); and some candidates near the line are not free."""
    from aif_controller.model import kernels as K

    n_free = n_all = 0
    for rng, p, k in stop_line_models(12, 10):
        dt, la, n_la, a_max = k.dt, k.la, k.n_la, k.a_max
        args = (k.row, k.row_s0, k.stop_s, k.length, k.comfort, k.max_decel, k.pm, k.pg)
        for x, y, th, v, *_ in p:
            a = rng.uniform(-a_max, a_max, 16)
            free = np.empty(16, dtype=bool)
            n_free += K.norms._row_free(x, y, v, a, dt, la, n_la, k.row, k.row_s0, k.stop_s,
                                  k.length, k.comfort, np.empty(len(k.row) + 1), free)
            n_all += 16
            for aj, ok in zip(a, free):
                if not ok:
                    continue
                heading = th + rng.uniform(-np.pi, np.pi)  # any path of that length
                vs = max(v + dt * aj, 0.0)
                xs, ys = x + dt * vs * np.cos(heading), y + dt * vs * np.sin(heading)
                for step in range(n_la + 1):
                    if step:
                        vs = max(vs + la * aj, 0.0)
                        xs, ys = xs + la * vs * np.cos(heading), ys + la * vs * np.sin(heading)
                    assert K.norms._row_p(xs, ys, vs, *args) == 1.0
    assert 0.1 * n_all < n_free < 0.9 * n_all
