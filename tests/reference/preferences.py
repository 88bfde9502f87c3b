"""The ego's own log preferences (docs/model.md, Preferences; Curves and turns; Standing inside
a junction; Choosing the lane; Traffic rules' stop-line term), one state at a time.

- Huber residual ``f_q(x) = -x^2 / (2 sigma^2)`` for ``|x| <= q``, ``-(2 q |x| - q^2) / (2 sigma^2)``
  beyond; the speed term is ``f`` of the shortfall from ``v_des`` below ``v_t`` plus ``f`` of the
  excess over ``v_t``, ``v_t = min(v_des, sqrt(a_lat / |kappa|))`` on a curve.
- Lane term ``g_LC min(1, d / half)`` against the nearest aligned (within 60 degrees) route
  segment (by ``d / half``, also beyond 1: its curvature is the route's there), ``d`` the distance to the arc the segment stands for (the road's rounded corners: a
  chord of curvature ``kappa`` starts half its turn before its heading), ``half`` its half width,
  times ``junction_lane_width_factor`` on a junction's lane; plus standing in a junction, the lane
  choice and ``g_LL`` off road.
"""
from __future__ import annotations

import math

import numpy as np
import shapely

from .geometry import segment_distance, wrap

ALIGNED = math.radians(60.0)
STARTING_ACCEL = 0.5
#: the stop-line term's tolerance past the line (m) and the speed (m/s) below which a state stands
LINE_TOLERANCE, STOPPED_SPEED = 1e-6, 0.3
DEAD_END_EXTENSION = 500.0


def huber(x: float, sigma: float, q: float) -> float:
    x = abs(x)
    return -(x * x if x <= q else 2.0 * q * x - q * q) / (2.0 * sigma * sigma)


def curve_speed(kappa: float, a_lat: float) -> float:
    return math.sqrt(a_lat / abs(kappa)) if kappa != 0.0 else math.inf


def speed_term(v: float, v_des: float, params, v_curve: float = math.inf) -> float:
    vt = min(v_des, v_curve)
    sd, q = params.pref_sigma_speed, params.pref_speed_quadratic_max
    return huber(v_des - min(v, vt), sd, q) + huber(max(v - vt, 0.0), sd, q)


def segment_arc(road, g: int) -> tuple[float, float]:
    """The heading at segment ``g``'s start and the curvature of the arc it stands for: the lane's
    path curvature there, the chord's heading less half the chord's turn."""
    k = float(road.seg_kappa[g])
    return road.seg_heading[g] - 0.5 * k * road.seg_len[g], k


def lane_curvature(road, g: int) -> float:
    """The lane's path curvature at segment ``g`` (the road's rounded corners)."""
    return float(road.seg_kappa[g])


def lane_end(road, lane: int) -> float:
    """The arc length of a lane's end, a dead end's before its extension."""
    last = np.nonzero(road.seg_lane == lane)[0][-1]
    end = road.seg_s0[last] + road.seg_len[last]
    dead = not road.lane_links[lane] and not road.lane_ids[lane].startswith(":")
    return float(end - (DEAD_END_EXTENSION if dead else 0.0))


def on_road(road, segs, x: float, y: float) -> bool:
    """The centre within the half width of a lane segment, or inside a junction's area."""
    for g in segs:
        d, _ = segment_distance(x, y, *road.seg_a[g], *road.seg_dir[g], road.seg_len[g])
        if d <= road.seg_half_width[g]:
            return True
    return any(shapely.contains_xy(j.area, x, y) for j in road.junctions)


#: fractions of the half width this close are a tie (two segments equally near: behind a
#: polyline's vertex both segments' feet are the vertex)
TIE = 1e-9


def lane_term(ego, states, params, accel=None, tied=None):
    """The lane, junction-standing, lane-choice and off-road terms (N,) and the curvature (N,)
    of the nearest aligned route lane (NaN where none is aligned): of the segment with the
    smallest fraction of its half width, the first of equal ones, as the package takes it
    (beyond every aligned lane's half width all fractions are 1 and that is the first route
    segment, not the nearest aligned one: ``test_curvature_beyond_the_half_width_...``,
    expected to fail). ``tied`` (N,) bool, if
    given, is set where another segment of another curvature is as near within ``TIE``: the
    docs' "nearest" does not say which of them counts, and rounding decides in the package."""
    road, segs = ego.road, list(ego.route_segs)
    line = params.line_standing_distance if ego.line_standing is None else ego.line_standing
    out, kap = np.zeros(len(states)), np.full(len(states), np.nan)
    for i, s in enumerate(np.asarray(states, float)):
        x, y, th, v = s[:4]
        g = 0.0
        if segs:
            fracs, feet = [], []
            for q in segs:
                internal = road.lane_ids[road.seg_lane[q]].startswith(":")
                half = road.seg_half_width[q] * (params.junction_lane_width_factor if internal else 1.0)
                d, t = segment_distance(x, y, *road.seg_a[q], *road.seg_dir[q], road.seg_len[q],
                                        segment_arc(road, q)[1])
                aligned = abs(wrap(th - road.seg_heading[q])) <= ALIGNED
                fracs.append(d / half if aligned else math.inf)
                feet.append((t, aligned))
            j = int(np.argmin(fracs))  # the first of the nearest, beyond the half width too
            q, frac, t = segs[j], min(fracs[j], 1.0), feet[j][0]
            if tied is not None:
                tied[i] = fracs[j] < math.inf and any(
                    f <= fracs[j] + TIE and lane_curvature(road, r) != lane_curvature(road, q)
                    for f, r in zip(fracs, segs) if r != q)
            g += params.g_lane_change * frac
            if any(a for _, a in feet):
                kap[i] = lane_curvature(road, q)
            lane = road.seg_lane[q]
            internal = road.lane_ids[lane].startswith(":")
            arc = road.seg_s0[q] + t
            stop_arc = road.lane_length[lane] if road.lane_links[lane] and not internal else math.inf
            front_in = arc + 0.5 * ego.length > stop_arc - line and ego.stop is None
            a = 0.0 if accel is None else accel[i]
            if (internal or front_in) and frac < 1.0 and v < params.junction_standing_speed \
                    and a < STARTING_ACCEL:
                g += params.g_junction_standing
            if ego.off_route is not None and ego.off_route[lane] and frac < 1.0:
                left = lane_end(road, lane) - arc
                g += params.g_lane_choice * (1.0 if left <= params.lane_choice_distance
                                             else params.lane_choice_distance / left)
        else:
            g += params.g_lane_change
        if not on_road(road, ego.road_segs, x, y):
            g += params.g_off_road
        out[i] = g
    return out, kap


def stop_line_term(stop, states, length, params) -> np.ndarray:
    """``g_stop_line`` where the front is past the line or too fast to stop before it at
    ``row_comfort_decel`` (moving), else 0."""
    out = np.zeros(len(states))
    if stop is None:
        return out
    for i, s in enumerate(states):
        fx = s[0] + 0.5 * length * math.cos(s[2])
        fy = s[1] + 0.5 * length * math.sin(s[2])
        gap = (stop.point[0] - fx) * stop.direction[0] + (stop.point[1] - fy) * stop.direction[1]
        v = max(s[3], 0.0)
        fast = v * v > 2.0 * params.row_comfort_decel * max(gap, 0.0) and v > STOPPED_SPEED
        out[i] = params.g_stop_line if gap < -LINE_TOLERANCE or fast else 0.0
    return out


def ego_terms(ego, states, actions, params, speed_weight: float = 1.0, tied=None):
    """The ego terms (...,) of states (..., 5) reached under actions (..., 2), and the route
    lane's curvature (...,); ``tied`` (...,) as :func:`lane_term`'s."""
    shape = states.shape[:-1]
    s, u = states.reshape(-1, 5), actions.reshape(-1, 2)
    flat = None if tied is None else np.zeros(len(s), dtype=bool)
    g_lane, kap = lane_term(ego, s, params, accel=u[:, 0], tied=flat)
    if tied is not None:
        tied[...] = flat.reshape(shape)
    stop = stop_line_term(ego.stop, s, ego.length, params)
    out = np.empty(len(s))
    for i in range(len(s)):
        k = 0.0 if np.isnan(kap[i]) else kap[i]
        g = speed_weight * speed_term(s[i, 3], ego.v_des, params,
                                      curve_speed(k, params.comfort_lateral_accel))
        g += huber(u[i, 0], params.pref_sigma_accel, params.pref_accel_quadratic_max)
        g += huber(u[i, 1], params.pref_sigma_steer_rate, params.pref_steer_rate_quadratic_max)
        out[i] = g + g_lane[i] + stop[i]
    return out.reshape(shape), kap.reshape(shape)
