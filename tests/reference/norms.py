"""The two norms of the driver's model of other vehicles (docs/model.md, Transition model),
``p_n = p_lane * p_row``, each 1, ``norm_p_marginal`` or ``norm_p_gross``.

- Lane keeping: of the lane segments the vehicle may drive on (the norm context's), those
  within 60 degrees of its heading are aligned; the footprint inside one (centre distance plus
  the footprint's half extent across the segment within its half width) scores 1, the centre
  inside one the marginal value, else the gross value.
- Right of way (where a stop line is owed): the gap from the front bumper to the stop line
  along the approach lane; the deceleration ``v^2 / (2 gap)`` needed to stop there within
  ``row_comfort_decel`` scores 1, within ``row_max_decel`` the marginal value, else (or past the
  line) the gross value; a vehicle slower than 0.5 m/s less than 0.5 m past the line has stopped
  and scores 1.
"""
from __future__ import annotations

import math

import numpy as np

from .geometry import segment_distance

COS_ALIGNED = math.cos(math.radians(60.0))
#: a vehicle this slow (m/s) at most this far past its line (m) has stopped there
STOPPED_SPEED, STOP_TOLERANCE = 0.5, 0.5


def lane_compliance(road, segs, states, length, width, p_marg, p_gross) -> np.ndarray:
    """``p_lane`` (N,) of states (N, >= 3) against the lane segments ``segs``."""
    states = np.asarray(states, float)
    segs = np.asarray(segs, int)
    if len(segs) == 0:
        return np.full(len(states), p_gross)
    ax, ay = road.seg_a[segs, 0][None], road.seg_a[segs, 1][None]
    dx, dy = road.seg_dir[segs, 0][None], road.seg_dir[segs, 1][None]
    seg_len, half = road.seg_len[segs][None], road.seg_half_width[segs][None]
    x, y, th = (states[:, i, None] for i in range(3))
    dist, _ = segment_distance(x, y, ax, ay, dx, dy, seg_len)
    cos_rel = np.cos(th) * dx + np.sin(th) * dy
    sin_rel = np.sin(th) * dx - np.cos(th) * dy
    centre = (cos_rel >= COS_ALIGNED) & (dist <= half)
    extent = 0.5 * length * np.abs(sin_rel) + 0.5 * width * np.abs(cos_rel)
    inside = (centre & (dist + extent <= half)).any(axis=1)
    return np.where(inside, 1.0, np.where(centre.any(axis=1), p_marg, p_gross))


def stop_gap(road, row_segs, stop_s: float, states, length: float) -> np.ndarray:
    """The gap (N,) (m) from the front bumper to the stop line at arc length ``stop_s`` of the
    approach lane ``row_segs``: the centre's arc length on the nearest segment (the first of
    equally near ones), beyond the lane's end along its last segment's direction."""
    states = np.asarray(states, float)
    g = np.asarray(row_segs, int)
    x, y = states[:, 0, None], states[:, 1, None]
    d, t = segment_distance(x, y, road.seg_a[g, 0][None], road.seg_a[g, 1][None],
                            road.seg_dir[g, 0][None], road.seg_dir[g, 1][None],
                            road.seg_len[g][None])
    k = np.argmin(d, axis=1)  # the first of equally near ones
    rows = np.arange(len(states))
    arc = road.seg_s0[g][k] + t[rows, k]
    last = int(g[-1])
    lane_end = road.seg_s0[last] + road.seg_len[last]
    bx, by = road.seg_b[last]
    beyond = np.maximum((states[:, 0] - bx) * road.seg_dir[last, 0]
                        + (states[:, 1] - by) * road.seg_dir[last, 1], 0.0)
    # past the lane's end: the distance beyond its last point
    arc = np.where(arc >= lane_end - 1e-9, arc + beyond, arc)
    return stop_s - (arc + 0.5 * length)


def row_compliance(gap, v, comfort, max_decel, p_marg, p_gross) -> np.ndarray:
    """``p_row`` (N,) of gaps (N,) (m) and speeds (N,) (m/s)."""
    out = np.empty(len(gap))
    for i, (g, s) in enumerate(zip(gap, v)):
        s = max(s, 0.0)
        if s < STOPPED_SPEED and g > -STOP_TOLERANCE:
            out[i] = 1.0
            continue
        need = s * s / (2.0 * g) if g > 0 else math.inf
        out[i] = 1.0 if need <= comfort else (p_marg if need <= max_decel else p_gross)
    return out


def compliance(road, ctx, states, params) -> np.ndarray:
    """``p_n`` (N,) of states (N, >= 4) of a vehicle with norm context ``ctx`` (its lane
    segments ``segs``, its approach lane ``row_segs`` and stop line ``stop_s``, its size)."""
    p = lane_compliance(road, ctx.segs, states, ctx.length, ctx.width, params.norm_p_marginal,
                        params.norm_p_gross)
    if len(ctx.row_segs):
        gap = stop_gap(road, ctx.row_segs, ctx.stop_s, states, ctx.length)
        p = p * row_compliance(gap, np.asarray(states)[:, 3], params.row_comfort_decel,
                               params.row_max_decel, params.norm_p_marginal, params.norm_p_gross)
    return p
