"""The preference terms of the expected free energy: speed, comfort, standstill, lane and the
safety term's weight (``planner``; docs/model.md, "Preferences").
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from .frame import _within, lane_foot


#: columns of the route-segment rows of :func:`ego_terms` (``preferences._lane_rows``)
(LANE_AX, LANE_AY, LANE_DX, LANE_DY, LANE_LEN, LANE_S0, LANE_ARC, LANE_HEADING, LANE_HALF,
 LANE_KAPPA, LANE_INTERNAL, LANE_STOP, LANE_LEAVE) = range(13)



class Comfort(NamedTuple):
    """The comfort terms' parameters (``params.DriverParams.kernel``): ``sigma2_*`` =
    ``2 sigma^2`` and ``q_*`` the Huber knees of the speed (m/s), acceleration (m/s^2) and
    steering-rate (rad/s) terms."""

    sigma2_v: float
    q_v: float
    sigma2_a: float
    q_a: float
    sigma2_w: float
    q_w: float


@njit(cache=True, inline="always")
def _comfort(x, sigma2, q):
    """A comfort residual of one value, ``-x^2 / sigma2`` up to ``|x| = q`` and linear beyond
    (a Huber loss, docs/model.md "Preferences"); ``sigma2`` = ``2 sigma^2``."""
    x = abs(x)
    return -(x * x if x <= q else 2.0 * q * x - q * q) / sigma2


@njit(cache=True, inline="always")
def _speed(v, v_des, v_curve, sigma2, q):
    """The speed term of one speed ``v`` where the route's curve allows ``v_curve``: the
    shortfall from ``v_des`` up to ``v_t = min(v_des, v_curve)`` and the excess over ``v_t``,
    each by :func:`_comfort` (docs/model.md, "Preferences")."""
    vt = v_des if v_des <= v_curve else v_curve
    short = v_des - (v if v <= vt else vt)
    excess = max(v - vt, 0.0)
    return _comfort(short, sigma2, q) + _comfort(excess, sigma2, q)


@njit(cache=True)
def standstill(g, free, v, v_des, sigma2, q):
    """Add to the safety term ``g`` (M, H) the collision's end of the trip: ``(1 - free)
    (speed_term(0) - speed_term(v))`` with ``free`` (M, H) the probability of no contact so far
    and ``v`` (M, H) the ego's speeds, as ``safety.safety_terms`` computed it in numpy."""
    st0 = _speed(0.0, v_des, np.inf, sigma2, q)
    m, h = g.shape
    for i in range(m):
        for k in range(h):
            # with no contact so far and a finite speed the term is a zero, which leaves g as
            # it is (unless g is -0, which a +0 would turn into +0)
            if (free[i, k] == 1.0 and abs(v[i, k]) < np.inf
                    and (g[i, k] != 0.0 or math.copysign(1.0, g[i, k]) > 0.0)):
                continue
            g[i, k] += (1.0 - free[i, k]) * (st0 - _speed(v[i, k], v_des, np.inf, sigma2, q))


@njit(cache=True)
def safety_add(g, free, u_sum, seen_sum, g_safety):
    """One vehicle's part of ``safety.safety_terms``, as its numpy code computed it: ``g +=
    g_safety * u_sum`` and ``free *= 1 - minimum(seen_sum, 1)``, all (M, H)."""
    m, h = g.shape
    for i in range(m):
        for k in range(h):
            g[i, k] += g_safety * u_sum[i, k]
            s = seen_sum[i, k]
            free[i, k] *= 1.0 - (1.0 if s >= 1.0 else s)  # numpy.minimum: a NaN stays


@njit(cache=True)
def safety_end(g, free, free0, traj, actions, v_des, comfort):
    """The end of ``safety.safety_terms``, as its numpy code computed it: the collision's end
    of the trip (:func:`standstill`, the speeds of ``traj`` (M, H, >= 4)), and where some
    contact is possible (``free`` (M, H) or ``free0`` (M, 1), the probabilities of none so far
    and before the first step, below 1) and ``actions`` (M, H, 2) are given (M > 0), their
    comfort residuals counted only in the futures without a contact: ``g -= (1 - free_end)
    (g_accel + g_steer)`` with ``free_end = free[:, H - 1]``; ``comfort`` the :class:`Comfort`
    record."""
    sigma2_v, q_v, sigma2_a, q_a, sigma2_w, q_w = comfort
    standstill(g, free, traj[:, :, 3], v_des, sigma2_v, q_v)
    m, h = g.shape
    if actions.shape[0] == 0:
        return
    ended = False
    for i in range(m):
        ended = ended or free0[i, 0] < 1.0
        for k in range(h):
            ended = ended or free[i, k] < 1.0
    if not ended:
        return
    for i in range(m):
        hit = 1.0 - free[i, h - 1]
        for k in range(h):
            g[i, k] -= hit * (_comfort(actions[i, k, 0], sigma2_a, q_a)
                              + _comfort(actions[i, k, 1], sigma2_w, q_w))


@njit(cache=True)
def lane_terms(s, accel, rows, on, half_length, stop_none, aligned, g_lane_change, g_standing,
               standing_speed, start_accel, g_off_road, g_choice, choice_distance, line_distance):
    """``preferences.lane_term`` of states ``s`` (N, >= 4): the lane, junction-standing and
    off-road terms (N,) and the curvature (N,) of the nearest aligned route lane (NaN where
    none is; the nearest by distance over half width, also beyond it), and the lane-choice
    term. ``rows``
    (K, 13): the route's
    segments (columns ``LANE_*``: start, direction, length, arc length of the start, the arc's
    curvature (:meth:`~aif_controller.model.road.Road.frame`), heading, half width (widened in
    junctions), the lane's curvature, 1 on a junction's lane, the arc length of its stop line,
    the arc length by which a lane off the route must be left (inf on the others));
    ``on`` (N,): on a lane or junction (``Road.on_road``); ``half_length`` half the ego's
    length; ``stop_none``: no rule makes the ego stop; a state slower than ``standing_speed``
    stands unless reached accelerating at ``start_accel`` or more (``accel`` (N,)), in the
    junction too with its front within ``line_distance`` (m) of the stop line; ``g_choice`` times
    ``min(1, choice_distance / d)`` on a lane off the route, ``d`` (m) before its end."""
    n = s.shape[0]
    k_n = rows.shape[0]
    out = np.empty(n)
    kap = np.empty(n)
    for i in range(n):
        px, py, th, v = s[i, 0], s[i, 1], s[i, 2], s[i, 3]
        g = 0.0
        if k_n > 0:
            # the nearest aligned segment by its distance over its half width, also beyond the
            # half width (its curvature is the route's there); the term is that, at most 1
            near = np.inf
            jb = -1
            tb = 0.0
            any_aligned = False
            for k in range(k_n):
                dx, dy, ln = rows[k, LANE_DX], rows[k, LANE_DY], rows[k, LANE_LEN]
                proj, t, left, _, _ = lane_foot(px, py, rows[k, LANE_AX], rows[k, LANE_AY], dx,
                                                dy, ln)
                if _within(th - rows[k, LANE_HEADING], aligned):
                    any_aligned = True
                    lat = left + 0.5 * rows[k, LANE_ARC] * t * (ln - t)
                    e = proj - t
                    frac = math.sqrt(e * e + lat * lat) / rows[k, LANE_HALF]
                else:
                    frac = np.inf
                if jb < 0 or frac < near:  # numpy's argmin: the first smallest
                    near, jb, tb = frac, k, t
            best = min(near, 1.0)
            g = g + g_lane_change * best
            kap[i] = rows[jb, LANE_KAPPA] if any_aligned else np.nan
            front_in = (rows[jb, LANE_S0] + tb + half_length > rows[jb, LANE_STOP] - line_distance
                        and stop_none)
            inside = (rows[jb, LANE_INTERNAL] != 0.0 or front_in) and best < 1.0
            standing = v < standing_speed and accel[i] < start_accel
            g = g + (g_standing if inside and standing else 0.0)
            leave = rows[jb, LANE_LEAVE]
            if leave < np.inf and best < 1.0:
                d = leave - (rows[jb, LANE_S0] + tb)
                g = g + (g_choice if d <= choice_distance else g_choice * (choice_distance / d))
        else:
            g = g + g_lane_change
            kap[i] = np.nan
        out[i] = g + (0.0 if on[i] else g_off_road)
    return out, kap


@njit(cache=True)
def ego_terms(s, u, g_lane, kappa, v_des, speed_weight, a_lat, comfort):
    """``preferences.ego_terms`` but the stop-line term (N,), operation for operation as the numpy
    code: the speed term (``speed_term`` with ``curve_speed`` of ``kappa``, NaN as 0) times
    ``speed_weight``, the comfort terms of the actions ``u`` (N, 2) and ``g_lane`` (N,) of
    :func:`lane_terms`; ``comfort`` the :class:`Comfort` record."""
    sigma2_v, q_v, sigma2_a, q_a, sigma2_w, q_w = comfort
    n = s.shape[0]
    out = np.empty(n)
    for i in range(n):
        k = kappa[i]
        k = 0.0 if np.isnan(k) else abs(k)
        v_curve = math.sqrt(a_lat / k) if k > 0.0 else np.inf
        g = speed_weight * _speed(s[i, 3], v_des, v_curve, sigma2_v, q_v)
        g += _comfort(u[i, 0], sigma2_a, q_a)
        g += _comfort(u[i, 1], sigma2_w, q_w)
        out[i] = g + g_lane[i]
    return out
