"""The route-following policy (docs/model.md, Policy search and surprise), one step at a time.

The route's lane centrelines are sampled every half metre (``ceil(2 L)`` samples per segment,
from its start) on the arcs through each segment's ends, each sample with the arc's heading and
its lane's curvature there. At each step: the nearest sample aligned with the ego (within 60
degrees; the first of equally near ones) gives the lateral offset ``e`` (+ left, less the
tracked ``offset``) and the course error ``psi`` (heading plus the slip angle at the centre less
the half step's turn the Euler step lags, against the sample's heading); the yaw rate wanted is
``v kappa - 2 f psi - f^2 e / max(v, 1)`` with ``f = 1 rad/s`` and ``kappa`` the curvature of
the aligned sample nearest where the ego will be after ``STEER_TIME``; the steering angle that
gives it is approached within ``STEER_TIME``. The speed relaxes to ``min(v_des, curve speed of
the sharpest curve ahead within reach)`` at ``gain`` within ``[-2, 1] m/s^2``, or with
``brake`` brakes at that rate until stopped. The ego's step (its grip included) moves it on.
"""
from __future__ import annotations

import math

import numpy as np

from . import kinematics as kin
from .geometry import arc_point, wrap
from .preferences import lane_curvature, segment_arc

COS_ALIGNED = math.cos(math.radians(60.0))
STEER_TIME, TRACK_FREQ, CURVE_DECEL = 0.4, 1.0, 2.0


def samples(road, segs):
    """Points (N, 2), headings (N,) and curvatures (N,) every half metre along ``segs``."""
    pts, heading, kappa = [], [], []
    for g in segs:
        n = max(math.ceil(2.0 * road.seg_len[g]), 1)
        start, arc = segment_arc(road, g)
        ax, ay = road.seg_a[g]
        dx, dy = road.seg_dir[g]
        L = road.seg_len[g]
        k_lane = lane_curvature(road, g)
        for i in range(n):
            u = i / n * L
            pts.append(arc_point(ax, ay, dx, dy, L, arc, u))
            heading.append(start + arc * u)
            kappa.append(k_lane)
    return np.array(pts).reshape(-1, 2), np.array(heading), np.array(kappa)


def nearest_aligned(pts, dirs, x, y, c, s) -> int:
    """The index of the sample nearest ``(x, y)`` among those within 60 degrees of the
    heading ``(c, s)`` (the first of equally near ones), or -1."""
    aligned = dirs[:, 0] * c + dirs[:, 1] * s >= COS_ALIGNED
    if not aligned.any():
        return -1
    d2 = (x - pts[:, 0]) ** 2 + (y - pts[:, 1]) ** 2
    return int(np.argmin(np.where(aligned, d2, np.inf)))


def sharpest_ahead(pts, kappa, x, y, c, s, v) -> float:
    """The largest ``|kappa|`` of the samples ahead within ``v^2 / (2 CURVE_DECEL) + v + 5`` m."""
    reach = v * v / (2.0 * CURVE_DECEL) + v + 5.0
    rx, ry = pts[:, 0] - x, pts[:, 1] - y
    ahead = (rx * c + ry * s > 0) & (rx * rx + ry * ry <= reach * reach)
    return float(np.abs(kappa[ahead]).max(initial=0.0))


def route_following(state, ego, params, gain: float, offset=0.0, brake=None) -> np.ndarray:
    """One policy (H, 2)."""
    h, dt = params.horizon, params.dt
    offset = np.broadcast_to(np.asarray(offset, float), (h,))
    out = np.zeros((h, 2))
    if len(ego.route_segs) == 0:
        v = float(state[3])
        for k in range(h):
            if brake is not None and v - brake * dt * k > 0:
                out[k, 0] = -min(brake, (v - brake * dt * k) / dt)
        return out
    pts, heading, kappa = samples(ego.road, ego.route_segs)
    dirs = np.column_stack([np.cos(heading), np.sin(heading)])
    l_r = 0.5 * ego.wheelbase
    sin_beta_max = math.sin(kin.slip(kin.STEER))
    s = np.asarray(state, float).copy()
    for k in range(h):
        x, y, th, v, d = s
        c, sn = math.cos(th), math.sin(th)
        j = nearest_aligned(pts, dirs, x, y, c, sn)
        if j >= 0:
            e = -dirs[j, 1] * (x - pts[j, 0]) + dirs[j, 0] * (y - pts[j, 1]) - offset[k]
            b = kin.slip(d)
            psi = wrap(th + b - heading[j] - 0.5 * dt * v * math.sin(b) / l_r)
            vv = max(v, 1.0)
            j2 = nearest_aligned(pts, dirs, x + v * STEER_TIME * c, y + v * STEER_TIME * sn, c, sn)
            rate = v * kappa[j2] - 2.0 * TRACK_FREQ * psi - TRACK_FREQ ** 2 * e / vv
            beta = math.asin(min(max(rate * l_r / vv, -sin_beta_max), sin_beta_max))
            delta = math.atan(2.0 * math.tan(beta))
            out[k, 1] = min(max((delta - d) / STEER_TIME, -kin.STEER_RATE), kin.STEER_RATE)
        if brake is None:
            k_ahead = sharpest_ahead(pts, kappa, x, y, c, sn, v)
            target = min(ego.v_des, math.sqrt(params.comfort_lateral_accel / k_ahead)
                         if k_ahead > 0 else math.inf)
            out[k, 0] = min(max(gain * (target - v), -CURVE_DECEL), 1.0)
        else:
            out[k, 0] = -min(brake, v / dt)
        s = kin.step(s, out[k, 0], out[k, 1], dt, ego.wheelbase, kin.EGO_GRIP)
    return out
