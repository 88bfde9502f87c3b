"""Plane geometry shared by the references: angle wrap, the point-to-segment foot, the lane
centre drawn as an arc, oriented boxes and their overlap."""
from __future__ import annotations

import math

import numpy as np


def wrap(a: float) -> float:
    """An angle (rad) in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def foot(px, py, ax, ay, dx, dy, length):
    """The foot of the point ``(px, py)`` on the segment from ``(ax, ay)`` along the unit
    direction ``(dx, dy)`` over ``length`` (arrays broadcast): ``(t, along, left)``, ``t`` the
    foot's distance from the start clamped to ``[0, length]``, ``along`` the unclamped
    projection, ``left`` the signed offset (m, + to the left of the direction)."""
    rx, ry = px - ax, py - ay
    along = rx * dx + ry * dy
    left = ry * dx - rx * dy
    return np.minimum(np.maximum(along, 0.0), length), along, left


def segment_distance(px, py, ax, ay, dx, dy, length, kappa=0.0):
    """Distance (m) from a point to a segment (arrays broadcast), or with curvature ``kappa``
    (1/m, + to the left) to the circular arc through the segment's ends, whose offset from the
    chord at ``t`` is ``kappa t (L - t) / 2`` to the right of a left bend (docs/model.md,
    Preferences: the arc through each segment's ends), and the foot's distance ``t`` along the
    segment."""
    t, _, _ = foot(px, py, ax, ay, dx, dy, length)
    cx, cy = arc_point(ax, ay, dx, dy, length, kappa, t)
    return np.hypot(px - cx, py - cy), t


def arc_point(ax, ay, dx, dy, length, kappa, t):
    """The point at ``t`` along the chord of the arc of curvature ``kappa`` (1/m, + to the
    left) through a segment's ends: on the chord, moved to its left by the sag
    ``-kappa t (L - t) / 2`` (the arc of a left bend lies right of its chord)."""
    sag = -0.5 * kappa * t * (length - t)
    return ax + t * dx - sag * dy, ay + t * dy + sag * dx


def box_corners(x: float, y: float, theta: float, length: float, width: float) -> np.ndarray:
    """The four corners (4, 2) of a footprint centred at ``(x, y)`` heading ``theta``."""
    c, s = math.cos(theta), math.sin(theta)
    out = []
    for fl, fw in ((1, 1), (1, -1), (-1, -1), (-1, 1)):
        lx, ly = 0.5 * length * fl, 0.5 * width * fw
        out.append((x + c * lx - s * ly, y + s * lx + c * ly))
    return np.array(out)


def boxes_overlap(a, b) -> bool:
    """Whether two footprints ``(x, y, theta, length, width)`` overlap (touching counts): no
    axis of either box separates their corners' projections."""
    ca, cb = box_corners(*a), box_corners(*b)
    for th in (a[2], a[2] + 0.5 * math.pi, b[2], b[2] + 0.5 * math.pi):
        ax = np.array([math.cos(th), math.sin(th)])
        pa, pb = ca @ ax, cb @ ax
        if pa.max() < pb.min() or pb.max() < pa.min():
            return False
    return True
