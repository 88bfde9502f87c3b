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

from .preferences import huber, speed_term

F = np.float32


def path_coordinates(x0, y0, th, kappa, px, py):
    """``s``, ``d``, the path's heading at the foot and ``valid`` (in front of the circle's
    centre line) of points ``(px, py)`` for ego positions ``(x0, y0)``, headings ``th`` and
    path curvatures ``kappa`` (arrays that broadcast), every operation in single precision."""
    dx, dy = px - x0, py - y0
    c, sn = np.cos(th), np.sin(th)
    x = c * dx + sn * dy
    y = -sn * dx + c * dy
    u = F(1.0) - kappa * y
    q = np.hypot(u, kappa * x)
    # the distance to the circle, in a form that stays exact as kappa -> 0
    d = (F(2.0) * y - kappa * (x * x + y * y)) / (F(1.0) + q)
    straight = np.abs(kappa) < 1e-9
    ang = np.arctan2(kappa * x, u)
    s = np.where(straight, x, ang / np.where(straight, F(1.0), kappa))
    return s, d, th + np.where(straight, F(0.0), ang), u > 0


def least_gap(s, cos_rel, vo, ve, half_len, params):
    """The least gap (m) of the worst case, elementwise, single precision."""
    a = np.where(cos_rel > 0.5, F(params.safety_decel_lead),
                 np.where(cos_rel < -0.5, F(params.safety_decel_oncoming),
                          F(params.safety_decel_crossing)))
    b, tr = F(params.safety_brake), F(params.safety_response_time)
    gap0 = s - F(half_len)
    ego_stop = ve * tr + ve * ve / (F(2.0) * b)
    # at the start, and once both have stopped (an oncoming particle comes its own stopping
    # distance on)
    least = np.minimum(gap0, gap0 + vo * np.abs(vo) / (F(2.0) * a) - ego_stop)
    # where the speeds become equal while both brake, if that is within the braking phase
    both = (vo > 0) & (a < b)
    hi = np.minimum(tr + ve / b, np.where(both, vo / a, F(0.0)))
    t2 = np.clip((ve + b * tr - vo) / np.where(both, b - a, F(1.0)), tr, np.maximum(hi, tr))
    tb = t2 - tr
    g2 = gap0 + vo * t2 - F(0.5) * a * t2 * t2 - ve * t2 + F(0.5) * b * tb * tb
    return np.where(both & (hi >= tr), np.minimum(least, g2), least)


def deficit_pairs(ego_traj, ego_len, ego_wid, traj, o_len, o_wid, params, kappa=None):
    """Deficits (M, H, P) (m) and contacts (M, H, P) of every pair."""
    e = np.asarray(ego_traj, dtype=F)[:, :, None, :]  # (M, H, 1, 5)
    o = np.asarray(traj, dtype=F).transpose(1, 0, 2)[None]  # (1, H, P, >= 4)
    wheelbase = F(params.wheelbase_ratio * ego_len)
    k_steer = np.sin(np.arctan(F(0.5) * np.tan(e[..., 4]))) / (F(0.5) * wheelbase)
    kap = k_steer if kappa is None else np.where(
        np.isfinite(kappa)[:, :, None], np.asarray(kappa, dtype=F)[:, :, None], k_steer).astype(F)
    half_len, half_wid = F(0.5 * (ego_len + o_len)), F(0.5 * (ego_wid + o_wid))
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        s, d, path_heading, valid = path_coordinates(e[..., 0], e[..., 1], e[..., 2], kap,
                                                     o[..., 0], o[..., 1])
        ahead = valid & (s >= -half_len)
        in_path = ahead & (np.abs(d) <= half_wid + F(params.safety_lateral_margin))
        contact = ahead & (np.abs(d) <= half_wid) & (s <= half_len)
        cos_rel = np.cos(o[..., 2] - path_heading)
        vo = o[..., 3] * cos_rel
        least = least_gap(s, cos_rel, vo, e[..., 3], half_len, params)
        deficit = np.where(in_path, np.maximum(F(params.safety_min_gap) - least, F(0.0)), F(0.0))
    return deficit.astype(F), contact


def safety_terms(ego_traj, ego_len, ego_wid, v_des, others, params, step_slice=slice(None),
                 collided=None, kappa=None, actions=None) -> np.ndarray:
    """The safety part of ``g_prag`` (M, h), the collision's standstill included; with
    ``actions`` (M, h, 2) the comfort residuals of the actions count only in the futures
    without a contact (removed with the probability of a contact by the horizon's end)."""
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
            if actions is not None:
                g[i, k] -= (1.0 - free[i, -1]) * (
                    huber(actions[i, k, 0], params.pref_sigma_accel, params.pref_accel_quadratic_max)
                    + huber(actions[i, k, 1], params.pref_sigma_steer_rate,
                            params.pref_steer_rate_quadratic_max))
    return g


def sums(ego_traj, ego_len, ego_wid, traj, o_len, o_wid, weights, collided, params, kappa=None,
         pairs=None):
    """One vehicle's ``u_sum`` and ``seen_sum`` (M, H): per ego state, over the particles in
    index order, ``w`` of a particle in contact by then (or in ``collided`` (M or 1, P) before
    the first step), ``min(deficit / scale, 1) w`` of the others; ``pairs``: the
    :func:`deficit_pairs` where the caller has them."""
    deficit, contact = pairs or deficit_pairs(ego_traj, ego_len, ego_wid, traj, o_len, o_wid,
                                              params, kappa)
    m, h, n = deficit.shape
    u_sum, seen_sum = np.zeros((m, h)), np.zeros((m, h))
    for i in range(m):
        seen = collided[0 if len(collided) == 1 else i].copy()
        for k in range(h):
            seen |= contact[i, k]
            for j in range(n):
                if seen[j]:
                    u_sum[i, k] += weights[j]
                    seen_sum[i, k] += weights[j]
                elif deficit[i, k, j] > 0:
                    u_sum[i, k] += min(float(deficit[i, k, j]) / params.safety_deficit_scale, 1.0) * weights[j]
    return u_sum, seen_sum


def accumulate(ego_traj, v_des, vehicle_sums, befores, weights, params, actions=None):
    """The safety term (M, H) from each vehicle's ``(u_sum, seen_sum)``: ``g_safety u_sum``;
    the standstill's speed term with the probability of a contact by each step; with
    ``actions`` (M, H, 2), the comfort residuals of every step removed with the probability of
    a contact by the horizon's end (or before its first step, ``befores``)."""
    m, h = ego_traj.shape[:2]
    g = np.zeros((m, h))
    free = np.ones((m, h))
    for (u_sum, seen_sum), before, w in zip(vehicle_sums, befores, weights):
        g += params.g_safety * u_sum
        free *= 1.0 - np.minimum(seen_sum, 1.0)
    for i in range(m):
        for k in range(h):
            v = ego_traj[i, k, 3]
            g[i, k] += (1.0 - free[i, k]) * (speed_term(0.0, v_des, params) - speed_term(v, v_des, params))
    if actions is not None:
        for i in range(m):
            hit = 1.0 - free[i, -1]
            for k in range(h):
                g[i, k] -= hit * (huber(actions[i, k, 0], params.pref_sigma_accel, params.pref_accel_quadratic_max)
                                  + huber(actions[i, k, 1], params.pref_sigma_steer_rate,
                                          params.pref_steer_rate_quadratic_max))
    return g


def ego_box(ego_traj):
    """The box (lo (H, 2), hi (H, 2)) of the ego's positions at each step over the policies,
    and the top speed (0 at least; NaN where a speed is)."""
    m, h = ego_traj.shape[:2]
    lo, hi = np.full((h, 2), np.inf), np.full((h, 2), -np.inf)
    top = 0.0
    for k in range(h):
        for i in range(m):
            for c in range(2):
                x = ego_traj[i, k, c]
                lo[k, c] = x if (np.isnan(x) or x < lo[k, c]) and not np.isnan(lo[k, c]) else lo[k, c]
                hi[k, c] = x if (np.isnan(x) or x > hi[k, c]) and not np.isnan(hi[k, c]) else hi[k, c]
            v = ego_traj[i, k, 3]
            top = v if (np.isnan(v) or v > top) and not np.isnan(top) else top
    return lo, hi, top


def path_kappa(ego_traj, wheelbase, kappa):
    """The path's curvature (...): ``kappa`` where finite, else the steering angle's
    ``sin(atan(tan(delta) / 2)) / (wheelbase / 2)``, in the states' precision."""
    delta = ego_traj[..., 4]
    k_steer = np.sin(np.arctan(0.5 * np.tan(delta))) / (0.5 * wheelbase)
    return np.where(np.isfinite(kappa), kappa, k_steer).astype(k_steer.dtype)


def near(lo, hi, sx, sy, srad, sreach, reach) -> bool:
    """Whether some step's circle of particles (centre ``(sx, sy)``, radius ``srad``) comes
    within ``reach + sreach`` (with a margin of 1e-4 relative and absolute) of that step's box
    ``lo``, ``hi`` of the ego's states."""
    for k in range(len(lo)):
        if math.isnan(sx[k]) or math.isnan(sy[k]):
            continue  # a NaN centre is near nothing
        dx = max(lo[k, 0] - sx[k], sx[k] - hi[k, 0], 0.0)
        dy = max(lo[k, 1] - sy[k], sy[k] - hi[k, 1], 0.0)
        if math.hypot(dx, dy) - srad[k] <= (reach + sreach[k]) * (1.0 + 1e-4) + 1e-4:
            return True
    return False
