"""The path a driver drives along a lane: SUMO's lane polyline with its corners rounded by arcs
that stay within the lane (``docs/model.md``, The drivable centreline).

A SUMO lane's ``shape`` is a polyline. netconvert keeps an edge's vertices as they are drawn, and
an OSM way arrives with vertices wherever the mapper clicked: a 14 deg corner every 100 m is
common. A polyline has infinite curvature at each vertex, and no car follows it: a driver takes
the corner as an arc. Each interior vertex is replaced by the circular arc tangent to its two
segments whose radius is the largest such that

- the arc comes no farther than ``offset`` (m) from the vertex (its middle is the farthest point:
  ``R (1 / cos(d / 2) - 1)`` for a turn of ``d`` rad), and
- it starts and ends on its two segments, within the half of each that it shares with the
  neighbouring vertex (all of a lane's first or last segment, whose far end is the lane's end):
  ``R tan(d / 2)`` at most that length.

The lane's two ends stay where SUMO puts them (a stop line, the start of a junction's internal
lane), and so do its headings there. Each arc is drawn as chords of at most ``MAX_CHORD_TURN``
rad and ``MAX_CHORD`` m, none shorter than ``MIN_CHORD`` m unless the arc is; every segment carries the curvature of the path it stands for (0 on the
straights, about ``1 / R`` signed on an arc's chords: the chord's turn over its length), so that the curvature is piecewise constant
along the path, and a speed that follows it (``sqrt(a_lat / |kappa|)``) is known ahead of each
arc.
"""
from __future__ import annotations

import math

import numpy as np

#: an arc's chords each turn by at most this (rad) and are at most this long (m), but are no
#: shorter than MIN_CHORD (m) where the arc is long enough: a chord carries its arc's curvature,
#: and the lane term measures to that arc, so short chords would add segments and nothing else
MAX_CHORD_TURN = math.radians(3.0)
MAX_CHORD = 5.0
MIN_CHORD = 2.0
#: a vertex turning by less than this (rad) is left as it is
MIN_TURN = 1e-4


def smooth(shape, offset: float):
    """The rounded path of a polyline ``shape`` (N, 2), N >= 2, within ``offset`` (m, >= 0) of its
    vertices.

    Returns ``points`` (M, 2) and ``kappa`` (M - 1,): the path's vertices (the first and last are
    ``shape``'s) and the curvature (1/m, + to the left) of the path each of its segments stands
    for (the turn of a chord of an arc over its length, ``1 / R`` within 1 % for a chord turning
    by up to 28 deg). Consecutive duplicate points of ``shape`` are dropped first."""
    pts = np.asarray(shape, dtype=float)[:, :2]
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.hypot(*(pts[1:] - pts[:-1]).T) > 1e-6
    pts = pts[keep]
    if len(pts) < 3 or offset <= 0.0:
        return pts, np.zeros(max(len(pts) - 1, 0))
    d = pts[1:] - pts[:-1]
    length = np.hypot(d[:, 0], d[:, 1])
    u = d / length[:, None]
    heading = np.arctan2(u[:, 1], u[:, 0])
    turn = np.angle(np.exp(1j * (heading[1:] - heading[:-1])))  # (N - 2,) at interior vertices
    # the share of each segment an arc may use: half, but all of a lane's first or last segment
    share = 0.5 * length
    share[0] = length[0] if len(length) > 2 else 0.5 * length[0]
    share[-1] = length[-1] if len(length) > 2 else 0.5 * length[-1]
    if len(length) == 2:
        share[:] = length
    out_pts = [pts[0]]
    out_kappa: list[float] = []
    for i, dt in enumerate(turn):
        v = pts[i + 1]
        half = 0.5 * abs(dt)
        if abs(dt) < MIN_TURN or half >= 0.5 * math.pi - 1e-9:
            # a straight on, or a turn back on itself: the vertex stays a vertex
            out_pts.append(v)
            out_kappa.append(0.0)
            continue
        radius = offset / (1.0 / math.cos(half) - 1.0)
        radius = min(radius, min(share[i], share[i + 1]) / math.tan(half))
        tangent = radius * math.tan(half)
        start = v - tangent * u[i]
        end = v + tangent * u[i + 1]
        # the straight up to the arc
        out_pts.append(start)
        out_kappa.append(0.0)
        arc = radius * abs(dt)
        n = max(1, min(math.ceil(abs(dt) / MAX_CHORD_TURN), math.floor(arc / MIN_CHORD)),
                math.ceil(arc / MAX_CHORD))
        sign = 1.0 if dt > 0.0 else -1.0
        normal = np.array([-u[i, 1], u[i, 0]]) * sign  # towards the arc's centre
        centre = start + radius * normal
        a0 = math.atan2(start[1] - centre[1], start[0] - centre[0])
        # a chord of the arc turning by phi is 2 R sin(phi / 2) long: its curvature phi / length
        # turns its heading into the arc's at both ends exactly
        phi = abs(dt) / n
        chord_kappa = sign * phi / (2.0 * radius * math.sin(0.5 * phi))
        for k in range(1, n + 1):
            a = a0 + sign * abs(dt) * k / n
            out_pts.append(centre + radius * np.array([math.cos(a), math.sin(a)]))
            out_kappa.append(chord_kappa)
        out_pts[-1] = end  # (the same point, without the rounding of the angles)
    out_pts.append(pts[-1])
    out_kappa.append(0.0)
    points = np.asarray(out_pts)
    kappa = np.asarray(out_kappa)
    # an arc that uses all of a segment leaves a zero-length straight: drop it
    seg = np.hypot(*(points[1:] - points[:-1]).T)
    keep = seg > 1e-6
    return np.vstack([points[:1], points[1:][keep]]), kappa[keep]


#: the width (m) of the car a lane's corners are rounded for, and the margin (m) it keeps from the
#: lane's edges on the arc
NOMINAL_WIDTH = 1.8
EDGE_MARGIN = 0.1


def lane_offset(width: float) -> float:
    """How far (m) a lane of ``width`` (m) lets its path's arcs come from its vertices: as far as
    a car of ``NOMINAL_WIDTH`` stays ``EDGE_MARGIN`` inside the lane's edge, 0 on a lane too narrow
    for that."""
    return max(0.0, 0.5 * (float(width) - NOMINAL_WIDTH) - EDGE_MARGIN)
