"""Slow references: the plain numpy implementations that the compiled kernels of
``aif_controller.model.kernels`` replaced, kept as they were, to test the kernels against."""
from __future__ import annotations

import numpy as np

from aif_controller.model import kernels
from aif_controller.model.belief import (Belief, Transition, norm_action, obs_sigma, step_sigmas,
                                         steer_decay)
from aif_controller.model.geometry import obb_overlap
from aif_controller.model.kinematics import EGO_LIMITS, LIMITS, bicycle_step, wrap_angle
from aif_controller.model.norms import NormContext, compliance
from aif_controller.model.params import DriverParams
from aif_controller.model.planner import (CURVE_DECEL, SPEED_GAIN, STARTING_ACCEL, STEER_TIME,
                                          TRACK_FREQ, EgoModel, _internal, _stop_line_arc, comfort_term, curve_speed,
                                          segment_arc, segment_curvature, speed_term,
                                          Other, _route_samples, ego_boxes)
from aif_controller.model.road import ALIGNED, COS_ALIGNED, Road
from aif_controller.model.rules import stop_line_term


def candidates(model: Transition, particles, rng: np.random.Generator):
    """The ``M_n`` norm-scored control candidates of each particle (P, 7).

    Controls are drawn from the kinematic random walk ``a' ~ N(a, sigma_accel^2)``,
    ``omega' ~ N(omega, sigma_steer_rate^2)`` (the steering rate around zero with
    ``steer_walk=False``: a steering angle that is held rather than drifting; the acceleration's
    walk starts from ``accel_decay * a``, which with ``accel_decay < 1`` pulls it back towards
    constant speed unless the norms keep it) and stepped with
    the bicycle model. A candidate's score is ``min(p_n, cap)``, its compliance being that of the
    state it reaches and of the states it leads to within ``norm_lookahead`` seconds with its
    acceleration and steering angle held: judged one step ahead only, a vehicle drifting out of
    its lane cannot be told from one turning back into it.

    Returns ``(states (P, M, 7), score (P, M))``.
    """
    road, ctx, cap, params = model.road, model.ctx, model.cap, model.params
    sigma_accel, sigma_steer_rate = model.sigma_accel, model.sigma_steer_rate
    steer_walk, accel_decay = model.steer_walk, model.accel_decay
    n, m = len(particles), params.norm_candidates
    a0 = accel_decay * particles[:, 5, None]
    w0 = (particles[:, 6, None] if steer_walk
          else -(1.0 - model.steer_decay) * particles[:, 4, None] / params.dt)
    a = np.clip(a0 + sigma_accel * rng.standard_normal((n, m)), -LIMITS.accel, LIMITS.accel)
    w = np.clip(w0 + sigma_steer_rate * rng.standard_normal((n, m)), -LIMITS.steer_rate, LIMITS.steer_rate)
    norm_action(model, particles, a)
    nxt = bicycle_step(particles[:, None, :5], a, w, params.dt, ctx.length)  # (P, M, 5)
    states = np.concatenate([nxt, a[..., None], w[..., None]], axis=-1)
    if cap <= params.norm_p_gross:
        # trust is lost: every candidate scores the cap, whatever its compliance
        return states, np.full((n, m), cap)
    judged = [nxt]
    if params.norm_lookahead > 0:
        for _ in range(2):
            judged.append(bicycle_step(judged[-1], a, 0.0, 0.5 * params.norm_lookahead, ctx.length))
    # one call for the state and its look-ahead states: the same work, a third of the overhead
    p_n = compliance(road, ctx, np.concatenate(judged).reshape(-1, 5), params)
    score = p_n.reshape(len(judged), n, m).min(axis=0)
    return states, np.minimum(score, cap)


def draw_normals(rng: np.random.Generator, n: int, m: int, steps: int, uniforms: bool):
    """The random numbers of ``steps`` norm-conditioned steps, drawn as the numpy code drew them
    step by step: the normals of the accelerations and of the steering rates (2, n, m), then
    with ``uniforms`` the ``n`` uniforms of the pick. Returns ``z`` (steps, 2, n, m) and ``u``
    (steps, n) ((steps, 0) without ``uniforms``)."""
    z = np.empty((steps, 2, n, m))
    u = np.empty((steps, n if uniforms else 0))
    for k in range(steps):
        z[k] = rng.standard_normal((2, n, m))
        if uniforms:
            u[k] = rng.random(n)
    return z, u


def log_likelihood(obs, particles, params: DriverParams) -> np.ndarray:
    """(P,) log p(o | s) up to a constant, the heading difference wrapped."""
    d = np.asarray(obs, float)[None] - particles[:, :4]
    d[:, 2] = wrap_angle(d[:, 2])
    return -0.5 * np.sum((d / obs_sigma(params)) ** 2, axis=1)


def _pick(weights, rng: np.random.Generator) -> np.ndarray:
    """One column index per row of non-negative ``weights`` (P, M), in proportion to them."""
    cum = np.cumsum(weights, axis=1)
    u = rng.random(len(weights)) * cum[:, -1]
    return np.minimum((cum < u[:, None]).sum(axis=1), weights.shape[1] - 1)


def transition(model: Transition, particles, rng: np.random.Generator) -> np.ndarray:
    """One norm-conditioned step of ``particles`` (P, 7) → (P, 7): one of each particle's
    :func:`candidates`, drawn in proportion to its score ``min(p_n(s'), cap)``."""
    states, score = candidates(model, particles, rng)
    return states[np.arange(len(states)), _pick(score, rng)]


def predict(belief: Belief, road: Road, ctx: NormContext, cap: float, horizon: int,
            params: DriverParams, rng: np.random.Generator) -> np.ndarray:
    """Norm-conditioned predictions (P, H, 7) of every particle over the horizon.

    The random walk is scaled by ``prediction_noise_scale``. With ``prediction_steering =
    "hold"`` (the default) the steering rate is drawn around zero rather than walking on: the
    prediction expects a vehicle to hold its steering angle, as a human driver does; the
    acceleration keeps walking, so that the norms can make a prediction brake for a stop line,
    but decays towards zero with the time constant ``prediction_accel_decay_time`` where nothing
    holds it: a walk left alone would have a followed car stop or speed off within the horizon.
    Predictions do not depend on the ego's policy, so one set serves every candidate policy of a
    planning step.
    """
    sa, sw = step_sigmas(params, params.prediction_noise_scale)
    out = np.empty((len(belief.particles), horizon, 7))
    p = belief.particles
    steer_walk = params.prediction_steering == "walk"
    tau = params.prediction_accel_decay_time
    decay = float(np.exp(-params.dt / tau)) if tau > 0 else 1.0
    model = Transition(road, ctx, cap, sa, sw, params, steer_walk=steer_walk, accel_decay=decay,
                       steer_decay=steer_decay(cap, params))
    for k in range(horizon):
        p = transition(model, p, rng)
        out[:, k] = p
    return out


def collision_terms(ego_traj, ego_len: float, ego_wid: float, others: list[Other],
                    params: DriverParams, step_slice=slice(None), already=None):
    """Collision part of ``g_prag`` (M, h) and per-vehicle hit masks (M, P).

    ``ego_traj`` (M, h, 5) are the ego's states at the horizon steps ``step_slice`` of the
    predictions. A particle counts once per trajectory, at its first overlap, with weight
    ``w_i * g_C * severity``, ``severity = max(dv / severity_speed, severity_min)`` and ``dv`` the
    relative speed at impact. ``already``: per vehicle (M, P) or (1, P) masks of particles that
    collided at earlier steps (they are not counted again).
    """
    m, h = ego_traj.shape[:2]
    g = np.zeros((m, h))
    hits = []
    ebox = ego_boxes(ego_traj, ego_len, ego_wid)[:, :, None, :]  # (M, h, 1, 5)
    evel = ego_traj[..., 3, None] * np.stack([np.cos(ego_traj[..., 2]), np.sin(ego_traj[..., 2])], -1)
    for j, o in enumerate(others):
        traj = o.traj[:, step_slice]  # (P, h, 7)
        pbox = np.empty((1, traj.shape[1], traj.shape[0], 5))
        pbox[0, :, :, :3] = traj[:, :, :3].transpose(1, 0, 2)
        pbox[..., 3] = o.length
        pbox[..., 4] = o.width
        overlap = obb_overlap(ebox, pbox)  # (M, h, P)
        before = np.zeros((m, 1, overlap.shape[2]), dtype=bool) if already is None else already[j][:, None, :]
        seen = np.logical_or.accumulate(overlap, axis=1)
        first = overlap & ~before & ~np.concatenate([np.zeros_like(seen[:, :1]), seen[:, :-1]], axis=1)
        ix = np.nonzero(first)
        if len(ix[0]):
            pv = traj[ix[2], ix[1]]
            pvel = pv[:, 3, None] * np.stack([np.cos(pv[:, 2]), np.sin(pv[:, 2])], -1)
            dv = np.hypot(*(evel[ix[0], ix[1]] - pvel).T)
            sev = np.maximum(dv / params.severity_speed, params.severity_min)
            np.add.at(g, (ix[0], ix[1]), params.g_collision * sev * o.weights[ix[2]])
        hits.append(seen[:, -1] | before[:, 0])
    return g, hits


def lane_term(ego, s, params):
    """Lane position and off-road terms (N,) for ego states (N, 5)."""
    from aif_controller.model.kinematics import wrap_angle
    from aif_controller.model.planner import segment_arc
    from aif_controller.model.road import ALIGNED

    road = ego.road
    out = np.zeros(len(s))
    if len(ego.route_segs):
        # the distance to the arc through each segment's ends, point by point
        dist = np.zeros((len(s), len(ego.route_segs)))
        kappa = segment_arc(road, ego.route_segs)[1]
        for i, (x, y) in enumerate(s[:, :2]):
            for k, g in enumerate(ego.route_segs):
                a, d, L = road.seg_a[g], road.seg_dir[g], road.seg_len[g]
                rel = np.array([x, y]) - a
                u = min(max(rel @ d, 0.0), L)
                centre = a + u * d - 0.5 * kappa[k] * u * (L - u) * np.array([-d[1], d[0]])
                dist[i, k] = np.hypot(*(np.array([x, y]) - centre))
        aligned = np.abs(wrap_angle(s[:, 2, None] - road.seg_heading[ego.route_segs][None])) <= ALIGNED
        half = road.seg_half_width[ego.route_segs][None]
        fracs = np.where(aligned, np.minimum(dist / half, 1.0), 1.0)
        frac = fracs.min(axis=1)
        out += params.g_lane_change * frac
        # standing (slower than junction_standing_speed) on a junction's lane, the nearest, or
        # with the front past the end of a lane that leads into a junction, or within
        # line_standing_distance of it
        for i in range(len(s)):
            g = ego.route_segs[int(np.argmin(fracs[i]))]
            li = road.seg_lane[g]
            lane = road.lane_ids[li]
            a, d = road.seg_a[g], road.seg_dir[g]
            along = road.seg_s0[g] + min(max((s[i, :2] - a) @ d, 0.0), road.seg_len[g])
            front_in = (not lane.startswith(":") and bool(road.lane_links[li])
                        and along + 0.5 * ego.length > road.lane_length[li] - params.line_standing_distance
                        and ego.stop is None)
            if ((lane.startswith(":") or front_in) and frac[i] < 1.0
                    and s[i, 3] < params.junction_standing_speed):
                out[i] += params.g_junction_standing
            # on a lane that does not lead to the route's next edge: the closer its end, the
            # dearer, in full within lane_choice_distance
            if ego.off_route is not None and ego.off_route[li] and frac[i] < 1.0:
                left = road.lane_end(int(li)) - along
                out[i] += params.g_lane_choice * min(1.0, params.lane_choice_distance / left) \
                    if left > 0 else params.g_lane_choice
    else:
        out += params.g_lane_change
    if len(ego.road_segs):
        dist, _ = road.frame(s[:, :2], ego.road_segs)
        on = road.on_road(s[:, :2], ego.road_segs, dist=dist)
    else:
        on = np.zeros(len(s), dtype=bool)
    out += np.where(on, 0.0, params.g_off_road)
    return out



def nearest_aligned(pts, dirs, x, y, c, s, cos_aligned) -> int:
    """The plain search of ``kernels.nearest_aligned`` in numpy: the index of the point of
    ``pts`` (N, 2) nearest (x, y) among those aligned with the heading (c, s), or -1."""
    ok = dirs @ np.array([c, s]) >= cos_aligned
    if not ok.any():
        return -1
    rel = np.array([x, y]) - pts
    return int(np.argmin(np.where(ok, rel[:, 0] ** 2 + rel[:, 1] ** 2, np.inf)))


def path_frame(ego_traj, wheelbase: float, points, kappa=None):
    """``planner.path_frame`` as it was, over the whole broadcast shape."""
    x0, y0, th, delta = (ego_traj[..., i] for i in (0, 1, 2, 4))
    k_steer = np.sin(np.arctan(0.5 * np.tan(delta))) / (0.5 * wheelbase)
    kappa = k_steer if kappa is None else np.where(np.isfinite(kappa), kappa, k_steer).astype(k_steer.dtype)
    dx, dy = points[..., 0] - x0, points[..., 1] - y0
    c, sn = np.cos(th), np.sin(th)
    x, y = c * dx + sn * dy, -sn * dx + c * dy
    u = 1.0 - kappa * y
    q = np.hypot(u, kappa * x)
    d = (2.0 * y - kappa * (x * x + y * y)) / (1.0 + q)
    straight = np.abs(kappa) < 1e-9
    ang = kernels.libm_arctan2(kappa * x, u)
    s = np.where(straight, x, ang / np.where(straight, 1.0, kappa))
    return s, d, th + np.where(straight, 0.0, ang), u > 0


def safety_deficit_pairs(ego_traj, ego_len, ego_wid, traj, o_len, o_wid, p: DriverParams, kappa=None):
    """``planner._safety_deficit`` as it was: every (ego state, particle) pair computed, in
    single precision; (M, H, P) deficits and contacts."""
    traj = np.asarray(traj, dtype=np.float32)
    ego_traj = np.asarray(ego_traj, dtype=np.float32)
    pts = traj[:, :, :2].transpose(1, 0, 2)[None]  # (1, H, P, 2)
    k = None if kappa is None else np.asarray(kappa, dtype=np.float32)[:, :, None]
    s, d, path_heading, valid = path_frame(ego_traj[:, :, None, :], p.wheelbase_ratio * ego_len, pts, k)
    half_len = 0.5 * (ego_len + o_len)
    half_wid = 0.5 * (ego_wid + o_wid)
    ahead = valid & (s >= -half_len)
    ad = np.abs(d)
    in_path = ahead & (ad <= half_wid + p.safety_lateral_margin)
    contact = ahead & (ad <= half_wid) & (s <= half_len)
    if not in_path.any():
        return np.zeros(in_path.shape), contact
    gap0 = s - half_len
    cos_rel = np.cos(traj[:, :, 2].T[None] - path_heading)
    vo = traj[:, :, 3].T[None] * cos_rel  # signed speed along the path
    a = np.where(cos_rel > 0.5, p.safety_decel_lead,
                 np.where(cos_rel < -0.5, p.safety_decel_oncoming, p.safety_decel_crossing))
    ve = ego_traj[:, :, 3, None]  # (M, H, 1)
    b, tr = p.safety_brake, p.safety_response_time
    ego_stop = ve * tr + ve * ve / (2.0 * b)
    gap_min = np.minimum(gap0, gap0 + vo * np.abs(vo) / (2.0 * a) - ego_stop)
    both = in_path & (vo > 0) & (a < b)
    if both.any():
        t2 = (ve + b * tr - vo) / np.where(both, b - a, 1.0)
        hi = np.minimum(tr + ve / b, np.where(both, vo / a, 0.0))
        t2 = np.clip(t2, tr, np.maximum(hi, tr))  # within the phase in which both brake
        tb = t2 - tr
        g2 = gap0 + vo * t2 - 0.5 * a * t2 * t2 - ve * t2 + 0.5 * b * tb * tb
        gap_min = np.where(both & (hi >= tr), np.minimum(gap_min, g2), gap_min)
    deficit = np.where(in_path, np.maximum(p.safety_min_gap - gap_min, 0.0), 0.0)
    return deficit, contact




def safety_sums(ego_traj, ego_len, ego_wid, traj, o_len, o_wid, weights, collided,
                p: DriverParams, kappa=None):
    """``u_sum`` and ``seen_sum`` (M, H) of ``kernels.safety_sums`` from every pair's deficit and
    contact (:func:`safety_deficit_pairs`) in a plain loop: per ego state, over the particles
    in index order, ``w`` of a particle in contact by then (or in ``collided`` (M or 1, P)
    before the first step), ``min(deficit / scale, 1) w`` (float32 ``u``) of the others."""
    deficit, contact = safety_deficit_pairs(ego_traj, ego_len, ego_wid, traj, o_len, o_wid, p,
                                            kappa)
    deficit = np.asarray(deficit, dtype=np.float32)
    m, h, n = deficit.shape
    scale = np.float32(p.safety_deficit_scale)
    u_sum, seen_sum = np.zeros((m, h)), np.zeros((m, h))
    for i in range(m):
        seen = collided[0 if len(collided) == 1 else i].copy()
        for k in range(h):
            seen |= contact[i, k]
            acc = acc_seen = 0.0
            for j in range(n):
                if seen[j]:
                    acc += weights[j]
                    acc_seen += weights[j]
                elif deficit[i, k, j] > 0:
                    acc += float(min(deficit[i, k, j] / scale, np.float32(1.0))) * weights[j]
            u_sum[i, k], seen_sum[i, k] = acc, acc_seen
    return u_sum, seen_sum

def safety_terms(ego_traj, ego_len: float, ego_wid: float, v_des: float, others: list[Other],
                 params: DriverParams, step_slice=slice(None), collided=None, kappa=None):
    """``planner.safety_terms`` as it was: every pair's deficit and contact in dense (M, h, P)
    arrays (:func:`safety_deficit_pairs`), the contacts seen by each step accumulated along the
    horizon and the weighted sums over the particles as matrix products."""
    from aif_controller.model.planner import speed_term

    m, h = ego_traj.shape[:2]
    g = np.zeros((m, h))
    free = np.ones((m, h))
    for j, o in enumerate(others):
        deficit, contact = safety_deficit_pairs(ego_traj, ego_len, ego_wid, o.traj[:, step_slice],
                                                o.length, o.width, params, kappa)
        u = np.minimum(np.asarray(deficit, dtype=np.float32) / params.safety_deficit_scale, 1.0)
        seen = np.logical_or.accumulate(contact, axis=1)
        if collided is not None:
            seen = seen | collided[j][:, None, :]
        u = np.where(seen, 1.0, u)
        g += params.g_safety * (u @ o.weights)
        free *= 1.0 - np.minimum(seen @ o.weights, 1.0)
    v = ego_traj[..., 3]
    g += (1.0 - free) * (speed_term(0.0, v_des, params) - speed_term(v, v_des, params))
    return g


def safety_accumulate(ego_traj, v_des: float, sums, befores, weights, params: DriverParams,
                      actions=None):
    """The numpy code of ``planner.safety_terms`` around the vehicles' sums, as it was: each
    vehicle's ``u_sum``, ``seen_sum`` (M, H) (``sums``) and its particles in contact before the
    first step (``befores``, (M or 1, P)) added, then the standstill and, with ``actions``
    (M, H, 2), their comfort residuals in the futures with a contact."""
    from aif_controller.model.planner import action_terms

    m, h = ego_traj.shape[:2]
    g = np.zeros((m, h))
    free = np.ones((m, h))
    free0 = np.ones((m, 1))
    for (u_sum, seen_sum), before, w in zip(sums, befores, weights):
        g += params.g_safety * u_sum
        free *= 1.0 - np.minimum(seen_sum, 1.0)
        free0 = free0 * (1.0 - np.minimum(before @ w, 1.0))[:, None]
    kernels_standstill(g, free, ego_traj[..., 3], v_des, params)
    if actions is not None and (np.any(free < 1.0) or np.any(free0 < 1.0)):
        hit = 1.0 - free[:, -1:]  # a contact somewhere in the horizon
        g_accel, g_steer = action_terms(actions, params)
        g -= hit * (g_accel + g_steer)
    return g


def kernels_standstill(g, free, v, v_des: float, params: DriverParams) -> None:
    """The collision's end of the trip added to ``g`` in numpy (``kernels.standstill``)."""
    from aif_controller.model.planner import speed_term

    g += (1.0 - free) * (speed_term(0.0, v_des, params) - speed_term(v, v_des, params))


def route_following(ego_state, ego: EgoModel, params: DriverParams, gain: float = SPEED_GAIN,
                    offset=0.0, brake: float | None = None) -> np.ndarray:
    """``planner.route_following`` as it was: one policy, a Python loop of H steps."""
    road, h, dt = ego.road, params.horizon, params.dt
    offset = np.broadcast_to(np.asarray(offset, float), (h,))
    out = np.zeros((h, 2))
    segs = ego.route_segs
    if len(segs) == 0:
        if brake is not None:
            v = float(ego_state[3]) - brake * dt * np.arange(h)
            out[:, 0] = np.where(v > 0, -np.minimum(brake, np.maximum(v, 0) / dt), 0.0)
        return out
    pts, heading, kappa = _route_samples(road, segs)
    dirs = np.stack([np.cos(heading), np.sin(heading)], axis=1)
    l_r = 0.5 * ego.wheelbase
    beta_max = kernels.libm_slip(LIMITS.steer)
    s = np.asarray(ego_state, float).copy()
    for k in range(h):
        c, sn = np.cos(s[2]), np.sin(s[2])
        # the nearest sample aligned with the ego
        j = nearest_aligned(pts, dirs, float(s[0]), float(s[1]), float(c), float(sn), COS_ALIGNED)
        if j >= 0:
            rel = s[:2] - pts[j]
            e = -dirs[j, 1] * rel[0] + dirs[j, 0] * rel[1] - offset[k]  # + when left
            # the course against the path: the heading plus the slip angle at the centre
            # (l_r kappa in a steady turn), less the half step's turn that the Euler step
            # (positions move along the old heading) lags behind; the heading alone left the
            # car 0.3 m off the lane centre on a 60 m bend
            slip = kernels.libm_slip(s[4])
            psi = wrap_angle(s[2] + slip - heading[j] - 0.5 * dt * s[3] * np.sin(slip) / l_r)
            v = max(s[3], 1.0)
            # the path's curvature where the ego will be once the steering angle has followed
            fwd = s[:2] + s[3] * STEER_TIME * np.array([c, sn]) - pts
            ok = dirs @ np.array([c, sn]) >= COS_ALIGNED
            j2 = np.argmin(np.where(ok, fwd[:, 0] ** 2 + fwd[:, 1] ** 2, np.inf))
            # yaw rate of the path plus a critically damped correction of heading and offset
            rate = s[3] * kappa[j2] - 2.0 * TRACK_FREQ * psi - TRACK_FREQ ** 2 * e / v
            beta = kernels.libm_arcsin(np.clip(rate * l_r / v, -np.sin(beta_max), np.sin(beta_max)))
            delta = kernels.libm_arctan(2.0 * kernels.libm_tan(beta))
            out[k, 1] = np.clip((delta - s[4]) / STEER_TIME, -LIMITS.steer_rate, LIMITS.steer_rate)
        if brake is None:
            target = min(ego.v_des, _curve_speed(s, pts, dirs, kappa, params))
            out[k, 0] = np.clip(gain * (target - s[3]), -CURVE_DECEL, 1.0)
        else:
            out[k, 0] = -min(brake, s[3] / dt)
        s = bicycle_step(s, out[k, 0], out[k, 1], dt, ego.wheelbase, EGO_LIMITS)
    return out


def _curve_speed(s, pts, dirs, kappa, params: DriverParams) -> float:
    """``planner.route_following``'s curve speed as it was."""
    rel = pts - s[:2]
    ahead = rel @ np.array([np.cos(s[2]), np.sin(s[2])])
    reach = s[3] * s[3] / (2.0 * CURVE_DECEL) + s[3] + 5.0
    near = (ahead > 0) & (np.einsum("ij,ij->i", rel, rel) <= reach * reach)
    k = float(np.abs(kappa[near]).max(initial=0.0))
    return float(np.sqrt(params.comfort_lateral_accel / k)) if k > 0 else np.inf


def motor_filter(a_cmd, a_prev: float, side: int, held: int, a0: float, hold_time: float,
                 jerk: float, dt: float):
    """The pedal hold and the jerk limit (docs/model.md, "Motor limits") one step at a time in
    plain Python: the executed accelerations (N, H), and each row's last pedal and the steps it
    has held ``a0`` since (N,)."""
    n_hold = int(np.ceil(hold_time / dt - 1e-9))
    out = np.zeros(np.shape(a_cmd))
    sides, helds = [], []
    for i, row in enumerate(np.asarray(a_cmd, float)):
        a, pedal, at_a0 = a_prev, side, held
        for k, cmd in enumerate(row):
            target = min(max(cmd, a - jerk * dt), a + jerk * dt)
            new_pedal = 0 if target == a0 else (1 if target > a0 else -1)
            switching = pedal != 0 and new_pedal != 0 and new_pedal != pedal
            if switching and at_a0 < n_hold:
                target, new_pedal = a0, 0
            if new_pedal == 0:
                at_a0 = min(at_a0 + 1, max(n_hold, at_a0))
            else:
                pedal, at_a0 = new_pedal, 0
            a = target
            out[i, k] = a
        sides.append(pedal)
        helds.append(at_a0)
    return out, np.array(sides), np.array(helds)


def jacobian(ego, other, width, params) -> np.ndarray:
    """``∂h/∂s`` (..., 4, 4) of the observation ``h = (ψ, φ, φ̇*, θ)`` with respect to the other
    vehicle's ``s = (x, y, θ, v)``, at ego states (..., 5) and other states (..., >= 4).

    With ``r`` the offset to the other vehicle, ``Δ = |r|``, ``r̂ = r / Δ``, ``u`` the relative
    velocity, ``Δ̇ = r̂ · u``, ``k = -w / (Δ² + w²/4)`` (``φ̇ = k Δ̇``):
    ``∂ψ/∂r = (-r_y, r_x) / Δ²``, ``∂φ/∂r = k r̂``,
    ``∂φ̇/∂r = Δ̇ (dk/dΔ) r̂ + k (u - Δ̇ r̂) / Δ`` with ``dk/dΔ = 2 w Δ / (Δ² + w²/4)²``,
    ``∂φ̇/∂θ = k v r̂ · (-sin θ, cos θ)``, ``∂φ̇/∂v = k r̂ · (cos θ, sin θ)``, ``∂θ/∂θ = 1``.
    Below the detection threshold ``φ̇*`` is constant (0) and its row is zero.
    """
    ego, other = np.asarray(ego, float), np.asarray(other, float)
    rx, ry = other[..., 0] - ego[..., 0], other[..., 1] - ego[..., 1]
    rng = np.maximum(np.hypot(rx, ry), 0.1)
    ex, ey = rx / rng, ry / rng
    c, sn = np.cos(other[..., 2]), np.sin(other[..., 2])
    ux = other[..., 3] * c - ego[..., 3] * np.cos(ego[..., 2])
    uy = other[..., 3] * sn - ego[..., 3] * np.sin(ego[..., 2])
    rate = ex * ux + ey * uy
    q = rng * rng + 0.25 * width * width
    k = -width / q
    dk = 2.0 * width * rng / (q * q)
    seen = np.abs(k * rate) >= params.looming_threshold
    j = np.zeros(np.broadcast_shapes(rx.shape, other[..., 3].shape) + (4, 4))
    j[..., 0, 0], j[..., 0, 1] = -ry / (rng * rng), rx / (rng * rng)
    j[..., 1, 0], j[..., 1, 1] = k * ex, k * ey
    j[..., 2, 0] = np.where(seen, rate * dk * ex + k * (ux - rate * ex) / rng, 0.0)
    j[..., 2, 1] = np.where(seen, rate * dk * ey + k * (uy - rate * ey) / rng, 0.0)
    j[..., 2, 2] = np.where(seen, k * other[..., 3] * (-ex * sn + ey * c), 0.0)
    j[..., 2, 3] = np.where(seen, k * (ex * c + ey * sn), 0.0)
    j[..., 3, 2] = 1.0
    return j


def looming_epistemic_value(ego_traj, others, params):
    """The looming ``g_epist`` (M, H) in numpy: ``J Σ Jᵀ + R`` with :func:`jacobian` at each
    vehicle's predicted mean, ``slogdet``."""
    from aif_controller.model import looming as lm
    m, h = ego_traj.shape[:2]
    out = np.zeros((m, h))
    r = np.diag(lm.sigma(params) ** 2)
    for o in others:
        mu, cov = lm.moments(o.traj[:, :h], o.weights)
        j = jacobian(ego_traj, mu[None], o.width, params)  # (M, H, 4, 4)
        c = j @ cov[None] @ np.swapaxes(j, -1, -2) + r
        out += 0.5 * (np.linalg.slogdet(c)[1] - np.sum(np.log(np.diag(r))))
    return out


def ego_terms_numpy(ego: EgoModel, states, actions, params: DriverParams, speed_weight: float = 1.0):
    """``planner._ego_terms`` as it was, in numpy: the ego terms (...,) and the route lane's
    curvature (...,) (:func:`lane_term_numpy`)."""
    shape = states.shape[:-1]
    s = states.reshape(-1, 5)
    u = actions.reshape(-1, 2)
    g_lane, kappa = lane_term_numpy(ego, s, params, accel=u[:, 0])
    g = speed_weight * speed_term(s[:, 3], ego.v_des, params, curve_speed(np.nan_to_num(kappa), params))
    g += comfort_term(u[:, 0], params.pref_sigma_accel, params.pref_accel_quadratic_max)
    g += comfort_term(u[:, 1], params.pref_sigma_steer_rate, params.pref_steer_rate_quadratic_max)
    g += g_lane
    g += stop_line_term(ego.stop, s, ego.length, params)
    return g.reshape(shape), kappa.reshape(shape)


def lane_term_numpy(ego: EgoModel, s, params: DriverParams, accel=None):
    """``planner.lane_term`` as it was, in numpy: the lane, junction-standing and off-road
    terms (N,) and the route lane's curvature (N,); ``accel`` (N,) the acceleration that led to
    each state (None: 0)."""
    road = ego.road
    out = np.zeros(len(s))
    kappa = np.full(len(s), np.nan)
    if len(ego.route_segs):
        segs = ego.route_segs
        seg_kappa = segment_curvature(road, segs)
        dist, along = road.frame(s[:, :2], segs, kappa=segment_arc(road, segs)[1])
        aligned = np.abs(wrap_angle(s[:, 2, None] - road.seg_heading[segs][None])) <= ALIGNED
        # a junction has no lane markings: its notional lanes are wider
        half = (road.seg_half_width[segs] * np.where(_internal(road)[road.seg_lane[segs]],
                                                     params.junction_lane_width_factor, 1.0))[None]
        frac = np.where(aligned, np.minimum(dist / half, 1.0), 1.0)
        j = frac.argmin(axis=1)
        fj = frac[np.arange(len(s)), j]
        out += params.g_lane_change * fj
        kappa = np.where(aligned.any(axis=1), seg_kappa[j], np.nan)
        # standing inside a junction blocks it: the footprint inside it (the centre on an
        # internal lane, or the front past the stop line of a lane that leads into a junction;
        # not while a rule tells the ego to wait at that line: a nose over the line at red
        # waits there rather than enter)
        lane = road.seg_lane[segs[j]]
        front_in = ((along[np.arange(len(s)), j] + 0.5 * ego.length
                     > _stop_line_arc(road)[lane] - params.line_standing_distance)
                    & (ego.stop is None))
        inside = (_internal(road)[lane] | front_in) & (fj < 1.0)
        # slow, and not starting up (reached accelerating at STARTING_ACCEL or more)
        standing = (s[:, 3] < params.junction_standing_speed) & (
            (np.zeros(len(s)) if accel is None else np.asarray(accel)) < STARTING_ACCEL)
        out += np.where(inside & standing, params.g_junction_standing, 0.0)
        if ego.off_route is not None:
            left = (np.array([road.lane_end(int(li)) for li in lane])
                    - along[np.arange(len(s)), j])
            w = np.where(left <= params.lane_choice_distance, 1.0,
                         params.lane_choice_distance / np.maximum(left, 1e-300))
            out += np.where(ego.off_route[lane] & (fj < 1.0), params.g_lane_choice * w, 0.0)
    else:
        out += params.g_lane_change
    if len(ego.road_segs):
        on = road.on_road(s[:, :2], ego.road_segs)
    else:
        on = np.zeros(len(s), dtype=bool)
    out += np.where(on, 0.0, params.g_off_road)
    return out, kappa


def ego_box(ego_traj):
    """``planner._ego_path``'s box of the ego's positions at each step and its top speed, as
    it was computed in numpy."""
    return (ego_traj[..., :2].min(axis=0), ego_traj[..., :2].max(axis=0),
            float(np.max(ego_traj[..., 3], initial=0.0)))


def path_kappa(ego_traj, wheelbase: float, kappa):
    """The curvature of ``planner._path_circle`` as it was computed: the steering angle's of
    every state, where ``kappa`` is not finite."""
    delta = ego_traj[..., 4]
    k_steer = np.sin(np.arctan(0.5 * np.tan(delta))) / (0.5 * wheelbase)
    return np.where(np.isfinite(kappa), kappa, k_steer).astype(k_steer.dtype)


def near(lo, hi, sx, sy, srad, sreach, reach):
    """``planner._near``'s test as numpy computed it: the circle of each step's particles
    against the box ``lo``, ``hi`` (H, 2) of the ego's states."""
    c = np.stack([sx, sy], axis=1)
    out = np.maximum(np.maximum(lo - c, c - hi), 0.0)  # (H, 2)
    return bool((np.hypot(out[:, 0], out[:, 1]) - srad <= (reach + sreach) * (1.0 + 1e-4)
                 + 1e-4).any())
