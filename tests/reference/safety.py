"""The safety preference (docs/model.md, Safety preference), every pair of an ego state and a
particle computed, in single precision as the model computes it.

The ego's path is the circle of curvature ``kappa`` (the route lane's where finite, else the
steering angle's ``sin(beta) / l_r``) through its position along its heading. A point at
``(x, y)`` in the ego's frame has the signed distance ``d`` to that circle and the arc length
``s`` along it to its foot (``s = x`` on a straight path); it is in the path when
``|d| <= half widths + safety_lateral_margin``, not behind the ego (``s >= -half lengths``),
within the half circle. With the ego's speed ``v_e`` held for ``t_r`` and then braking at
``b``, and the particle's speed ``v_o`` along the path there braking at ``a`` (lead, crossing
or oncoming by the heading against the path: within 60 degrees, beyond 120, between), the
least gap is the minimum of the piecewise quadratic gap over time, and
``deficit = max(0, safety_min_gap - least gap)``; contact: in the path without the margin with
``s <= half lengths``. The term of a step: ``g_safety sum_i w_i u_i``, ``u = min(1, deficit /
safety_deficit_scale)``, ``u = 1`` from a particle's first contact on, plus the standstill's
speed term with the probability of a contact by then.
"""
from __future__ import annotations

import math

import numpy as np

from .preferences import speed_term

F = np.float32


def path_coordinates(ego, kappa, px, py):
    """``s``, ``d``, the path's heading at the foot and ``valid`` (in front of the circle's
    centre line) of a point ``(px, py)`` for an ego state (5,) on a path of curvature ``kappa``;
    every operation in single precision."""
    x0, y0, th = F(ego[0]), F(ego[1]), F(ego[2])
    dx, dy = F(px) - x0, F(py) - y0
    c, sn = np.cos(th), np.sin(th)
    x = c * dx + sn * dy
    y = -sn * dx + c * dy
    k = F(kappa)
    u = F(1.0) - k * y
    q = F(np.hypot(u, k * x))
    # the distance to the circle, in a form that stays exact as kappa -> 0
    d = (F(2.0) * y - k * (x * x + y * y)) / (F(1.0) + q)
    if abs(k) < 1e-9:
        return x, d, th, u > 0
    ang = F(np.arctan2(k * x, u))
    return ang / k, d, th + ang, u > 0


def least_gap(s, cos_rel, vo, ve, half_len, params):
    """The least gap (m) of the worst case, single precision."""
    lead, oncoming, crossing = params.safety_decel_lead, params.safety_decel_oncoming, params.safety_decel_crossing
    a = F(lead if cos_rel > 0.5 else (oncoming if cos_rel < -0.5 else crossing))
    b, tr = F(params.safety_brake), F(params.safety_response_time)
    gap0 = s - F(half_len)
    ego_stop = ve * tr + ve * ve / (F(2.0) * b)
    # at the start, and once both have stopped (an oncoming particle comes its own stopping
    # distance on)
    least = min(gap0, gap0 + vo * abs(vo) / (F(2.0) * a) - ego_stop)
    if vo > 0 and a < b:
        # where the speeds become equal while both brake, if that is within the braking phase
        hi = min(tr + ve / b, vo / a)
        if hi >= tr:
            t2 = min(max((ve + b * tr - vo) / (b - a), tr), max(hi, tr))
            tb = t2 - tr
            least = min(least, gap0 + vo * t2 - F(0.5) * a * t2 * t2 - ve * t2 + F(0.5) * b * tb * tb)
    return least


def deficit_pairs(ego_traj, ego_len, ego_wid, traj, o_len, o_wid, params, kappa=None):
    """Deficits (M, H, P) (m) and contacts (M, H, P) of every pair."""
    m, h = ego_traj.shape[:2]
    n = traj.shape[0]
    wheelbase = params.wheelbase_ratio * ego_len
    half_len, half_wid = 0.5 * (ego_len + o_len), 0.5 * (ego_wid + o_wid)
    deficit = np.zeros((m, h, n), dtype=F)
    contact = np.zeros((m, h, n), dtype=bool)
    for i in range(m):
        for k in range(h):
            e = ego_traj[i, k].astype(F)
            kap = None if kappa is None else kappa[i, k]
            if kap is None or not np.isfinite(kap):
                kap = np.sin(np.arctan(F(0.5) * np.tan(e[4]))) / F(0.5 * wheelbase)
            ve = F(e[3])
            for j in range(n):
                o = traj[j, k].astype(F)
                s, d, path_heading, valid = path_coordinates(e, kap, o[0], o[1])
                ahead = valid and s >= -F(half_len)
                if ahead and abs(d) <= F(half_wid) and s <= F(half_len):
                    contact[i, k, j] = True
                if not (ahead and abs(d) <= F(half_wid + params.safety_lateral_margin)):
                    continue
                cos_rel = F(np.cos(F(o[2]) - path_heading))
                vo = F(o[3]) * cos_rel
                least = least_gap(s, cos_rel, vo, ve, half_len, params)
                deficit[i, k, j] = max(F(params.safety_min_gap) - least, F(0.0))
    return deficit, contact


def safety_terms(ego_traj, ego_len, ego_wid, v_des, others, params, step_slice=slice(None),
                 collided=None, kappa=None) -> np.ndarray:
    """The safety part of ``g_prag`` (M, h), the collision's standstill included."""
    m, h = ego_traj.shape[:2]
    g = np.zeros((m, h))
    free = np.ones((m, h))
    for j, o in enumerate(others):
        deficit, contact = deficit_pairs(ego_traj, ego_len, ego_wid, o.traj[:, step_slice],
                                         o.length, o.width, params, kappa)
        for i in range(m):
            seen = np.zeros(len(o.weights), dtype=bool) if collided is None else \
                collided[j][0 if len(collided[j]) == 1 else i].copy()
            for k in range(h):
                seen |= contact[i, k]
                u = np.where(seen, 1.0, np.minimum(deficit[i, k] / F(params.safety_deficit_scale), 1.0))
                g[i, k] += params.g_safety * float(u @ o.weights)
                free[i, k] *= 1.0 - min(float(seen @ o.weights), 1.0)
    for i in range(m):
        for k in range(h):
            v = ego_traj[i, k, 3]
            g[i, k] += (1.0 - free[i, k]) * (speed_term(0.0, v_des, params) - speed_term(v, v_des, params))
    return g
