"""The lane frame of a point: its distance to a lane segment, the nearest aligned route point,
and the angle wrap every kernel shares.

A lane segment row is ``(ax, ay, dx, dy, length, half_width)``: its start, its unit direction,
its length (m) and its half width (m), as ``Road.segs`` holds them.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def lane_foot(px, py, ax, ay, dx, dy, length):
    """The point ``(px, py)`` in the frame of the lane segment from ``(ax, ay)`` along the unit
    vector ``(dx, dy)`` for ``length`` (m): ``proj``, its distance along the segment's line from
    the start (m); ``t``, that clamped to the segment, the arc length of its foot (m); ``left``,
    its signed lateral offset from the line (m, + to the left); ``r2``, its squared distance
    from the start (m^2); ``d2``, its squared distance from the segment (m^2),
    ``|rel - t d|^2 = r2 - 2 t proj + t^2``. Every kernel and :meth:`.Road.frame` (through
    :func:`lane_foot_arrays`) take a point's lane frame from here."""
    rx = px - ax
    ry = py - ay
    proj = rx * dx + ry * dy
    t = min(max(proj, 0.0), length)
    r2 = rx * rx + ry * ry
    return proj, t, ry * dx - rx * dy, r2, max(r2 - t * (2.0 * proj - t), 0.0)


def lane_foot_arrays(px, py, ax, ay, dx, dy, length):
    """:func:`lane_foot` of arrays (broadcasting), the same operations in the same order."""
    rx = px - ax
    ry = py - ay
    proj = rx * dx + ry * dy
    t = np.clip(proj, 0.0, length)
    r2 = rx * rx + ry * ry
    return proj, t, ry * dx - rx * dy, r2, np.maximum(r2 - t * (2.0 * proj - t), 0.0)


@njit(cache=True)
def _seg_dist(px, py, seg, k):
    """Distance of (px, py) to segment row ``k`` of ``seg`` (:func:`lane_foot`)."""
    return math.sqrt(lane_foot(px, py, seg[k, 0], seg[k, 1], seg[k, 2], seg[k, 3], seg[k, 4])[4])


@njit(cache=True)
def on_lanes(points, seg):
    """(N,) True where a point of ``points`` (N, >= 2) is within the half width of a segment of
    ``seg`` (K, 6). The segment that held the point before is tried first (the points of a
    trajectory follow each other; which segment holds a point does not change the answer)."""
    n = points.shape[0]
    k_n = seg.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    last = 0
    for i in range(n):
        if k_n > 0 and _seg_dist(points[i, 0], points[i, 1], seg, last) <= seg[last, 5]:
            out[i] = True
            continue
        for k in range(k_n):
            if k != last and _seg_dist(points[i, 0], points[i, 1], seg, k) <= seg[k, 5]:
                out[i] = True
                last = k
                break
    return out


@njit(cache=True)
def points_box(points):
    """The box ``lo``, ``hi`` (2,) of ``points`` (N >= 1, >= 2): their least and largest
    coordinates (a NaN point leaves its NaN in the box or not)."""
    lo = np.empty(2)
    hi = np.empty(2)
    for c in range(2):
        a = b = points[0, c]
        for i in range(1, points.shape[0]):
            x = points[i, c]
            a = min(a, x)
            b = max(b, x)
        lo[c], hi[c] = a, b
    return lo, hi


@njit(cache=True, inline="always")
def _nearest_in(pts, dirs, lo, hi, x, y, c, s, cos_aligned, best, jb):
    """The search of :func:`nearest_aligned` (and of :func:`nearest_blocks`, block by block)
    over the samples ``lo`` to ``hi``, from the best so far ``(best, jb)`` and its squared
    distance (``jb`` -1: none yet): the least squared distance wins, and of equal ones the
    lowest index (which, searching in index order from none, is the first)."""
    for j in range(lo, hi):
        if dirs[j, 0] * c + dirs[j, 1] * s >= cos_aligned:
            rx = x - pts[j, 0]
            ry = y - pts[j, 1]
            d2 = rx * rx + ry * ry
            if d2 < best or jb < 0 or (d2 == best and j < jb):
                best, jb = d2, j
    return best, jb


@njit(cache=True)
def nearest_aligned(pts, dirs, x, y, c, s, cos_aligned):
    """Index of the point of ``pts`` (N, 2) nearest (x, y) among those whose direction
    ``dirs`` (N, 2) is within the alignment of the heading (c, s) = (cos, sin), or -1: the
    reference point of ``anchors.route_following`` (ties: the first)."""
    return _nearest_in(pts, dirs, 0, pts.shape[0], x, y, c, s, cos_aligned, np.inf, -1)[1]


@njit(cache=True, inline="always")
def _wrap(a):
    """``kinematics.wrap_angle`` of one angle (numpy's and Python's float remainder agree)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True, inline="always")
def _within(d, limit):
    """``abs(_wrap(d)) <= limit`` for ``0 <= limit <= 3``, without the remainder where
    ``|d| <= 3`` and more than 1e-12 from ``limit``: there ``d + pi`` lies in ``[0, 2 pi)``, so
    :func:`_wrap` only adds and subtracts pi, which moves ``d`` by less than 1e-15."""
    a = abs(d)
    if a <= 3.0:
        if a <= limit - 1e-12:
            return True
        if a >= limit + 1e-12:
            return False
    return abs(_wrap(d)) <= limit
