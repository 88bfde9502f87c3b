"""Pragmatic and epistemic value, expected free energy and the cross-entropy policy search.

Sign conventions: ``g_prag`` is the log preference prior in residual form (its maximum is 0, so
every term is ≤ 0); ``g_epist`` ≥ 0 is the expected information gain; ``efe`` is
``G(pi) = -sum_tau [g_prag + alpha g_epist]`` and the policy with the LOWEST ``G`` wins.

Array axes: ``M`` candidate policies, ``H`` horizon steps, ``P`` particles. A policy is (H, 2) of
``(accel, steer_rate)``; ``policies`` (M, H, 2).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import kernels
from .kinematics import LIMITS, bicycle_step, rollout, wrap_angle
from .params import DriverParams
from .road import ALIGNED, COS_ALIGNED, Road
from .rules import StopLine, stop_line_term

#: the standard deviations of a CEM search never fall below this fraction of their start: a full
#: replan keeps searching (5 %), the one-action extension of the reference may settle (1 %)
REPLAN_STD_FLOOR = 0.05
EXTEND_STD_FLOOR = 0.01


@dataclass(frozen=True)
class Other:
    """Predictions of one other vehicle: ``traj`` (P, H, 7), ``weights`` (P,), its size (m)."""

    id: str
    traj: np.ndarray
    weights: np.ndarray
    length: float
    width: float


@dataclass(frozen=True)
class EgoModel:
    """What the ego's preferences need: its size, desired speed and the lanes of its route.

    ``route_segs``: the road segments of the ego's route lanes near it; ``road_segs``: every
    segment near it (for the drivable area).
    """

    road: Road
    length: float
    width: float
    v_des: float
    route_segs: np.ndarray
    road_segs: np.ndarray
    stop: StopLine | None = None  # the line a traffic rule makes the ego stop at (rules.py)


@dataclass
class Evaluation:
    """Per-step values of M policies: ``g_prag``, ``g_collision`` (M, H); ``efe`` (M,).

    ``hit`` (per other vehicle, (M, P) bool): the particle's predicted footprint overlaps the
    ego's at some step; ``ego_traj`` (M, H, 5).
    """

    g_prag: np.ndarray
    g_collision: np.ndarray
    efe: np.ndarray
    ego_traj: np.ndarray
    hit: list = field(default_factory=list)


def ego_terms(ego: EgoModel, states, actions, params: DriverParams) -> np.ndarray:
    """Ego-only log preferences (...,) of states (..., 5) reached under actions (..., 2).

    Speed, acceleration and steering-rate residuals; the triangular lane-position term against
    the route's lanes (0 on a lane centre, ``g_lane_change`` at its boundary, in an opposite lane or
    off the route); ``g_off_road`` where the centre is on no lane and no junction.
    """
    shape = states.shape[:-1]
    s = states.reshape(-1, 5)
    u = actions.reshape(-1, 2)
    g = -((s[:, 3] - ego.v_des) ** 2) / (2 * params.pref_sigma_speed ** 2)
    g -= u[:, 0] ** 2 / (2 * params.pref_sigma_accel ** 2)
    g -= u[:, 1] ** 2 / (2 * params.pref_sigma_steer_rate ** 2)
    g += lane_term(ego, s, params)
    g += stop_line_term(ego.stop, s, ego.length, params)
    return g.reshape(shape)


def lane_term(ego: EgoModel, s, params: DriverParams) -> np.ndarray:
    """Lane position and off-road terms (N,) for ego states (N, 5)."""
    road = ego.road
    out = np.zeros(len(s))
    if len(ego.route_segs):
        # min over the aligned route segments of min(dist / half width, 1), else 1 (a kernel)
        frac = kernels.lane_fraction(np.ascontiguousarray(s, dtype=float),
                                     road.seg_rows(ego.route_segs),
                                     np.ascontiguousarray(road.seg_heading[ego.route_segs]), ALIGNED)
        out += params.g_lane_change * frac
    else:
        out += params.g_lane_change
    if len(ego.road_segs):
        on = road.on_road(s[:, :2], ego.road_segs)
    else:
        on = np.zeros(len(s), dtype=bool)
    out += np.where(on, 0.0, params.g_off_road)
    return out


def ego_boxes(traj, length: float, width: float) -> np.ndarray:
    """Footprint boxes (..., 5) of states (..., 5)."""
    box = np.empty(traj.shape[:-1] + (5,))
    box[..., :3] = traj[..., :3]
    box[..., 3] = length
    box[..., 4] = width
    return box


def collision_terms(ego_traj, ego_len: float, ego_wid: float, others: list[Other],
                    params: DriverParams, step_slice=slice(None), already=None):
    """Collision part of ``g_prag`` (M, h) and per-vehicle hit masks (M, P).

    ``ego_traj`` (M, h, 5) are the ego's states at the horizon steps ``step_slice`` of the
    predictions. A particle counts once per trajectory, at its first overlap (footprints as
    :func:`~.geometry.obb_overlap` tests them), with weight ``w_i * g_C * severity``,
    ``severity = max(dv / severity_speed, severity_min)`` and ``dv`` the relative speed at
    impact. ``already``: per vehicle (M, P) or (1, P) masks of particles that collided at
    earlier steps (they are not counted again). The pairs are tested by
    :func:`.kernels.collision_step`.
    """
    m, h = ego_traj.shape[:2]
    g = np.zeros((m, h))
    hits = []
    ego = np.ascontiguousarray(ego_traj, dtype=float)
    for j, o in enumerate(others):
        traj = np.ascontiguousarray(o.traj[:, step_slice], dtype=float)  # (P, h, 7)
        before = (np.zeros((1, traj.shape[0]), dtype=bool) if already is None
                  else np.ascontiguousarray(already[j], dtype=bool))
        hits.append(kernels.collision_step(ego, float(ego_len), float(ego_wid), traj,
                                           float(o.length), float(o.width),
                                           np.ascontiguousarray(o.weights, dtype=float), before,
                                           params.g_collision, params.severity_speed,
                                           params.severity_min, g))
    return g, hits


def epistemic_value(others: list[Other], params: DriverParams, obs_var: np.ndarray) -> np.ndarray:
    """``g_epist`` (H,) summed over the other vehicles.

    Closed form from a moment-matched Gaussian of the predicted observations:
    ``1/2 ln det(Sigma_q + Sigma_obs) - 1/2 ln det(Sigma_obs)`` with ``Sigma_obs = diag(obs_var)``.
    With the Gaussian observation model it does not depend on the ego's policy.
    """
    if not others:
        return np.zeros(params.horizon)
    out = np.zeros(others[0].traj.shape[1])
    ld_obs = np.sum(np.log(obs_var))
    for o in others:
        x = o.traj[..., :4].transpose(1, 0, 2)  # (H, P, 4)
        w = o.weights
        mu = np.einsum("p,hpd->hd", w, x)
        d = x - mu[:, None]
        d[..., 2] = wrap_angle(d[..., 2])
        cov = np.einsum("p,hpd,hpe->hde", w, d, d) + np.diag(obs_var)[None]
        out += 0.5 * (np.linalg.slogdet(cov)[1] - ld_obs)
    return out


def evaluate(ego_state, policies, ego: EgoModel, others: list[Other], g_epist, params: DriverParams
             ) -> Evaluation:
    """Roll the ego out under ``policies`` (M, H, 2) and score them."""
    traj = rollout(ego_state, policies[..., 0], policies[..., 1], params.dt, ego.length)  # (M, H, 5)
    g_ego = ego_terms(ego, traj, policies, params)
    g_coll, hits = collision_terms(traj, ego.length, ego.width, others, params)
    g_prag = g_ego + g_coll
    efe = -(g_prag + params.epistemic_weight * g_epist[None]).sum(axis=1)
    return Evaluation(g_prag, g_coll, efe, traj, hits)


def interpolation_matrix(horizon: int, knots: int) -> np.ndarray:
    """(H, K) linear interpolation from K evenly spaced knots to H steps."""
    if knots == 1:
        return np.ones((horizon, 1))
    t = np.arange(horizon)
    kt = np.linspace(0, horizon - 1, knots)
    return np.clip(1.0 - np.abs(t[:, None] - kt[None]) / (kt[1] - kt[0]), 0.0, None)


def clip_policy(p):
    out = np.array(p, dtype=float, copy=True)
    out[..., 0] = np.clip(out[..., 0], -LIMITS.accel, LIMITS.accel)
    out[..., 1] = np.clip(out[..., 1], -LIMITS.steer_rate, LIMITS.steer_rate)
    return out


def cem_replan(ego_state, reference, ego: EgoModel, others: list[Other], g_epist,
               params: DriverParams, rng: np.random.Generator, iterations: int):
    """Cross-entropy search over whole policies around ``reference`` (H, 2).

    Candidates are ``base + W z`` with ``z`` (K, 2) knot offsets drawn from a Gaussian whose
    mean starts at 0; ``base`` is the better of the reference and :func:`route_following`, both
    always candidates themselves. The standard
    deviations start at ``cem_std_accel``, ``cem_std_steer_rate``; each iteration refits it to the
    ``cem_elites`` lowest-G samples. Returns the best policy seen (H, 2) and its G.
    """
    h, k = params.horizon, params.cem_knots
    W = interpolation_matrix(h, k)
    # anchor the search at the best of the reference, a policy that follows the route and two
    # swerves: offsets of a few knots around a straight reference rarely find a 90° turn or an
    # evasive swerve
    anchors = np.stack([reference, route_following(ego_state, ego, params)]
                       + [route_following(ego_state, ego, params, offset=o) for o in swerves(ego, params)])
    ev0 = evaluate(ego_state, anchors, ego, others, g_epist, params)
    base = int(np.argmin(ev0.efe))
    best, best_g = anchors[base], float(ev0.efe[base])
    reference = anchors[base]
    sd = np.tile([params.cem_std_accel, params.cem_std_steer_rate], (k, 1))

    def score(z):
        pol = clip_policy(reference[None] + np.einsum("hk,mkc->mhc", W, z))
        return pol, evaluate(ego_state, pol, ego, others, g_epist, params).efe

    return cem_search(score, np.zeros((k, 2)), sd, REPLAN_STD_FLOOR * sd, iterations, params, rng,
                      first=np.zeros((k, 2)), best=best, best_g=best_g)


def cem_search(score, mu, sd, floor, iterations: int, params: DriverParams,
               rng: np.random.Generator, clip=None, first=None, best=None, best_g=np.inf):
    """The cross-entropy loop shared by :func:`cem_replan` and :func:`extend_reference`.

    Each of ``iterations`` draws ``cem_samples`` samples ``z ~ N(mu, sd^2)`` (``mu``, ``sd`` of
    one sample's shape), passed through ``clip`` if given; in the first iteration sample 0 is
    ``first`` (always a candidate). ``score(z)`` returns ``(candidates, G)`` with ``G`` (S,), lower
    is better; the ``cem_elites`` lowest-G samples refit ``mu`` and ``sd``, ``sd`` never below
    ``floor``. Returns the best candidate seen and its G, starting from ``best``, ``best_g`` (a
    tie keeps the earlier one).
    """
    for it in range(iterations):
        z = mu + sd * rng.standard_normal((params.cem_samples,) + np.shape(mu))
        if clip is not None:
            z = clip(z)
        if it == 0 and first is not None:
            z[0] = first
        cand, g = score(z)
        order = np.argsort(g, kind="stable")
        if g[order[0]] < best_g:
            best_g, best = float(g[order[0]]), cand[order[0]]
        el = z[order[: params.cem_elites]]
        mu = el.mean(axis=0)
        sd = np.maximum(el.std(axis=0), floor)
    return best, best_g


#: the route-following policy closes a steering-angle error in about this time (s)
STEER_TIME = 0.4
#: natural frequency of its heading and lateral-offset correction (rad/s)
TRACK_FREQ = 1.0


def route_following(ego_state, ego: EgoModel, params: DriverParams, gain: float = 0.5,
                    offset=0.0) -> np.ndarray:
    """A policy (H, 2) that tracks the route's lanes at the desired speed.

    At each predicted step the reference is the nearest point of the route's lane centrelines
    (sampled every half metre) aligned with the ego within 60°. The desired yaw rate is the
    path's (``v kappa``) plus a critically damped correction of the heading error ``psi`` and the
    lateral offset ``e`` at ``TRACK_FREQ``; the steering angle that gives it is approached within
    ``STEER_TIME``, and the speed relaxes to ``v_des`` at ``gain`` (1/s), with |a| ≤ 1 m/s².
    ``offset`` (m, + to the left; a scalar or one value per step) shifts the tracked line
    sideways: an evasive swerve that returns to the lane. Without route lanes nearby the policy
    is all zero.
    """
    road, h, dt = ego.road, params.horizon, params.dt
    offset = np.broadcast_to(np.asarray(offset, float), (h,))
    out = np.zeros((h, 2))
    segs = ego.route_segs
    if len(segs) == 0:
        return out
    pts, heading, kappa = _route_samples(road, segs)
    dirs = np.stack([np.cos(heading), np.sin(heading)], axis=1)
    l_r = 0.5 * ego.length
    beta_max = np.arctan(0.5 * np.tan(LIMITS.steer))
    s = np.asarray(ego_state, float).copy()
    for k in range(h):
        c, sn = np.cos(s[2]), np.sin(s[2])
        # the nearest sample aligned with the ego (a kernel: this loop runs per replan)
        j = kernels.nearest_aligned(pts, dirs, float(s[0]), float(s[1]), float(c), float(sn),
                                    COS_ALIGNED)
        if j >= 0:
            rel = s[:2] - pts[j]
            e = -dirs[j, 1] * rel[0] + dirs[j, 0] * rel[1] - offset[k]  # + when left
            psi = wrap_angle(s[2] - heading[j])
            v = max(s[3], 1.0)
            # yaw rate of the path plus a critically damped correction of heading and offset
            rate = s[3] * kappa[j] - 2.0 * TRACK_FREQ * psi - TRACK_FREQ ** 2 * e / v
            beta = np.arcsin(np.clip(rate * l_r / v, -np.sin(beta_max), np.sin(beta_max)))
            delta = np.arctan(2.0 * np.tan(beta))
            out[k, 1] = np.clip((delta - s[4]) / STEER_TIME, -LIMITS.steer_rate, LIMITS.steer_rate)
        out[k, 0] = np.clip(gain * (ego.v_des - s[3]), -1.0, 1.0)
        s = bicycle_step(s, out[k, 0], out[k, 1], dt, ego.length)
    return out


def swerves(ego: EgoModel, params: DriverParams) -> list[np.ndarray]:
    """Offset profiles (H,) of two evasive swerves, one lane width to the left and to the right
    for the first half of the horizon, then back: seeds for the policy search, which would not
    find a swerve by perturbing a lane-keeping policy before the collision is certain."""
    h = params.horizon
    width = float(np.median(ego.road.lane_width)) if len(ego.road.lane_width) else 3.5
    profile = np.where(np.arange(h) < h // 2, 1.0, 0.0)
    return [width * profile, -width * profile]


def _route_samples(road: Road, segs: np.ndarray):
    """Points (N, 2) every half metre along ``segs``, their heading (N,) and the curvature (N,)
    of their lane there (heading change to the lane's next segment over the distance between
    the segments' midpoints; 0 on a lane's last segment)."""
    n = np.maximum(np.ceil(2.0 * road.seg_len[segs]).astype(int), 1)
    t = np.concatenate([np.arange(k) / k for k in n])
    idx = np.repeat(segs, n)
    pts = road.seg_a[idx] + (t * road.seg_len[idx])[:, None] * road.seg_dir[idx]
    nxt = np.minimum(segs + 1, len(road.seg_lane) - 1)
    same = road.seg_lane[nxt] == road.seg_lane[segs]
    turn = wrap_angle(road.seg_heading[nxt] - road.seg_heading[segs])
    kappa = np.where(same, turn / (0.5 * (road.seg_len[segs] + road.seg_len[nxt])), 0.0)
    return pts, road.seg_heading[idx], np.repeat(kappa, n)


def extend_reference(ego_state, previous, ego: EgoModel, others: list[Other], params: DriverParams,
                     rng: np.random.Generator):
    """The reference policy of this step: ``previous`` (H, 2) without its executed first action,
    plus one new last action chosen by a cross-entropy search.

    Only the last step depends on the new action, so the first H-1 steps are rolled out once and
    the candidates are scored on the final step alone (its ego terms and the collisions of
    particles that did not collide earlier), which gives the same ranking as scoring whole
    policies. The search starts at the previous last action; the repeated last action is always
    a candidate.
    """
    h = params.horizon
    prefix = previous[1:]
    pre_traj = rollout(ego_state, prefix[:, 0], prefix[:, 1], params.dt, ego.length)  # (H-1, 5)
    _, hits = collision_terms(pre_traj[None], ego.length, ego.width, others, params,
                              step_slice=slice(0, h - 1))
    sd = np.array([params.cem_std_accel, params.cem_std_steer_rate])
    last = pre_traj[-1]

    def score(cand):
        s = bicycle_step(last[None], cand[:, 0], cand[:, 1], params.dt, ego.length)  # (M, 5)
        g = ego_terms(ego, s, cand, params)
        gc, _ = collision_terms(s[:, None], ego.length, ego.width, others, params,
                                step_slice=slice(h - 1, h), already=hits)
        return cand, -(g + gc[:, 0])

    best, _ = cem_search(score, previous[-1].copy(), sd, EXTEND_STD_FLOOR * sd,
                         params.cem_iterations, params, rng, clip=clip_policy, first=previous[-1],
                         best=previous[-1].copy())
    return np.vstack([prefix, best[None]])
