"""The anchors of a replan (docs/model.md, "Policy search and surprise"): route-following policies
at two speed gains, braking along the route, two swerves and the holds of the ego's lateral
offset, from which the cross-entropy search starts.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from . import kernels
from .ego import EgoModel
from .kinematics import EGO_LIMITS, LIMITS
from .params import DriverParams
from .preferences import segment_arc, segment_curvature
from .road import COS_ALIGNED, Road


def _leading_on(ego: EgoModel) -> EgoModel | None:
    """``ego`` with only the route segments of lanes that lead on along the route, where some
    near it do not (:attr:`EgoModel.off_route`); None where all do, or none does."""
    if ego.off_route is None or len(ego.route_segs) == 0:
        return None
    off = ego.off_route[ego.road.seg_lane[ego.route_segs]]
    if not off.any() or off.all():
        return None
    return replace(ego, route_segs=ego.route_segs[~off])


def preferred_speed_gain(params: DriverParams) -> float:
    """The rate (1/s) at which the speed and acceleration preferences alone would close a speed
    error: for the cost rate ``e^2 / (2 sigma_v^2) + a^2 / (2 sigma_a^2)`` with ``de/dt = -a`` the
    optimal control is ``a = (sigma_a / sigma_v) e`` (a scalar LQR). With the paper's
    ``sigma_a = 0.1``, ``sigma_v = 0.5`` it is 0.2 /s: a gentle approach to a new speed limit,
    which the search, sampling knots at ``cem_std_accel``, does not find by itself."""
    return params.pref_sigma_accel / params.pref_sigma_speed


#: the route-following policy closes a steering-angle error in about this time (s)
STEER_TIME = 0.4
#: natural frequency of its heading and lateral-offset correction (rad/s)
TRACK_FREQ = 1.0


#: the braking anchors of a replan (m/s^2): gentle, comfortable, and the actuation limit, which
#: gives the lowest impact speed when every candidate collides
BRAKE_ANCHORS = (1.0, 3.0, LIMITS.accel)
#: the route-following policy relaxes its speed to the target at this rate (1/s)
SPEED_GAIN = 0.5


def route_following(ego_state, ego: EgoModel, params: DriverParams, gain: float = SPEED_GAIN,
                    offset=0.0, brake: float | None = None) -> np.ndarray:
    """A policy (H, 2) that tracks the route's lanes at the desired speed.

    At each predicted step the reference is the nearest point of the route's lane centrelines
    (sampled every half metre) aligned with the ego within 60°. The desired yaw rate is the
    path's (``v kappa``, with the curvature where the ego will be after ``STEER_TIME``) plus a critically damped correction of the heading error ``psi`` and the
    lateral offset ``e`` at ``TRACK_FREQ``; the steering angle that gives it is approached within
    ``STEER_TIME``, and the speed relaxes to ``v_des`` at ``gain`` (1/s), with |a| ≤ 1 m/s²,
    or, before a curve sharper than ``v_des`` allows (the sharpest route curve ahead within the
    distance needed to slow down to it at ``CURVE_DECEL``, plus 1 s and 5 m), to the curve's
    comfortable speed, braking at up to ``CURVE_DECEL``.
    ``offset`` (m, + to the left; a scalar or one value per step) shifts the tracked line
    sideways: an evasive swerve that returns to the lane. ``brake`` (m/s², > 0): brake at this
    rate until stopped instead of relaxing to ``v_des``. Without route lanes nearby the policy
    steers straight.
    """
    return route_following_many(ego_state, ego, params, [(gain, offset, brake)])[0]


def route_following_many(ego_state, ego: EgoModel, params: DriverParams, specs) -> np.ndarray:
    """:func:`route_following` policies (A, H, 2) for ``specs``, A tuples ``(gain, offset,
    brake)``, stepped together: every numpy call of a horizon step serves them all, elementwise,
    so each policy is the one :func:`route_following` computes alone."""
    h, dt = params.horizon, params.dt
    n = len(specs)
    gain = np.array([float(g) for g, _, _ in specs])
    offset = np.stack([np.broadcast_to(np.asarray(o, float), (h,)) for _, o, _ in specs])
    brake = np.array([np.nan if b is None else float(b) for _, _, b in specs])
    braking = np.isfinite(brake)
    out = np.zeros((n, h, 2))
    segs = ego.route_segs
    if len(segs) == 0:
        for i in np.nonzero(braking)[0]:
            v = float(ego_state[3]) - brake[i] * dt * np.arange(h)
            out[i, :, 0] = np.where(v > 0, -np.minimum(brake[i], np.maximum(v, 0) / dt), 0.0)
        return out
    pts, heading, kappa, dirs, blocks = _route_track(ego)
    l_r = 0.5 * ego.wheelbase
    # every step of every policy in one compiled call
    return kernels.route_following(
        np.ascontiguousarray(ego_state, dtype=float), np.ascontiguousarray(pts),
        np.ascontiguousarray(dirs), np.ascontiguousarray(heading, dtype=float),
        np.ascontiguousarray(kappa, dtype=float), blocks, kernels.ROUTE_BLOCK, gain,
        np.ascontiguousarray(offset),
        brake, h, float(dt), float(l_r), float(ego.v_des),
        float(params.comfort_lateral_accel), STEER_TIME, TRACK_FREQ, COS_ALIGNED,
        CURVE_DECEL, EGO_LIMITS.accel, EGO_LIMITS.steer_rate, EGO_LIMITS.steer,
        EGO_LIMITS.lateral_accel)


#: the route-following policy slows down for a curve at up to this rate (m/s^2)
CURVE_DECEL = 2.0


def swerves(ego: EgoModel, params: DriverParams) -> list[np.ndarray]:
    """Offset profiles (H,) of two evasive swerves, one lane width to the left and to the right
    for the first half of the horizon, then back: seeds for the policy search, which would not
    find a swerve by perturbing a lane-keeping policy before the collision is certain."""
    h = params.horizon
    width = float(np.median(ego.road.lane_width)) if len(ego.road.lane_width) else 3.5
    profile = np.where(np.arange(h) < h // 2, 1.0, 0.0)
    return [width * profile, -width * profile]


#: the durations (s) for which the :func:`holds` anchors keep the ego's lateral offset
HOLD_TIMES = (1.0, 2.0, 3.0)
#: ... from this offset (m) from the route's lane centre on
HOLD_MIN_OFFSET = 0.5


def route_offset(ego_state, ego: EgoModel) -> float:
    """The ego's lateral offset (m, + to the left) from the route's lane centreline, as
    :func:`route_following` measures it (the nearest route sample aligned with the ego); 0
    without route lanes nearby or none aligned."""
    if len(ego.route_segs) == 0:
        return 0.0
    pts, heading, kappa, dirs, blocks = _route_track(ego)
    s = np.asarray(ego_state, float)[None]
    c, sn = np.cos(s[:, 2]), np.sin(s[:, 2])
    j = kernels.route_lookup(pts, dirs, kappa, blocks, kernels.ROUTE_BLOCK, s, c, sn, s[:, 0],
                             s[:, 1], COS_ALIGNED, CURVE_DECEL)[0][0]
    if j < 0:
        return 0.0
    rel = s[0, :2] - pts[j]
    return float(-dirs[j, 1] * rel[0] + dirs[j, 0] * rel[1])


def holds(ego_state, ego: EgoModel, params: DriverParams) -> list[np.ndarray]:
    """Offset profiles (H,) that keep the ego's present lateral offset from its route lane
    (:func:`route_offset`) for each of ``HOLD_TIMES``, then return to the lane; none where the
    ego is within ``HOLD_MIN_OFFSET`` of the lane centre. Seeds for the policy search: half-way
    through a swerve, the route-following anchors pull back into the lane at once and the
    :func:`swerves` go a full lane width out, while what clears an obstacle alongside is often
    to stay where the ego is until it has passed (``docs/model.md``, Policy search and surprise)."""
    e0 = route_offset(ego_state, ego)
    if abs(e0) < HOLD_MIN_OFFSET:
        return []
    k = np.arange(params.horizon)
    return [np.where(k < round(t / params.dt), e0, 0.0) for t in HOLD_TIMES]


def _route_track(ego: EgoModel):
    """:func:`_route_samples` of ``ego.route_segs`` (points, headings, curvatures), the
    headings' unit vectors (N, 2) and the samples' :func:`.kernels.route_blocks`, kept with
    ``ego``: a replan's :func:`route_offset` and its anchors track the same samples."""
    out = ego.route_track.get("track")
    if out is None:
        pts, heading, kappa = _route_samples(ego.road, ego.route_segs)
        pts = np.ascontiguousarray(pts, dtype=float)
        kappa = np.ascontiguousarray(kappa, dtype=float)
        dirs = np.ascontiguousarray(np.stack([np.cos(heading), np.sin(heading)], axis=1))
        out = ego.route_track["track"] = (pts, heading, kappa, dirs,
                                          kernels.route_blocks(pts, kappa, kernels.ROUTE_BLOCK))
    return out


def _route_samples(road: Road, segs: np.ndarray):
    """Points (N, 2) every half metre along ``segs``, their heading (N,) and the curvature (N,)
    of their lane there (:func:`segment_curvature`). On a bend the points lie on the arcs of
    :func:`segment_arc` and the heading turns along them, so that a tracking policy does not see
    the polyline's corners."""
    n = np.maximum(np.ceil(2.0 * road.seg_len[segs]).astype(int), 1)
    t = np.concatenate([np.arange(k) / k for k in n])
    idx = np.repeat(segs, n)
    start, arc = (np.repeat(a, n) for a in segment_arc(road, segs))
    length = road.seg_len[idx]
    u = t * length
    d = road.seg_dir[idx]
    sag = -0.5 * arc * u * (length - u)  # the arc of a left bend lies right of its chord
    pts = road.seg_a[idx] + u[:, None] * d + sag[:, None] * np.stack([-d[:, 1], d[:, 0]], axis=1)
    return pts, start + arc * u, np.repeat(segment_curvature(road, segs), n)
