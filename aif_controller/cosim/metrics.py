"""Ground-truth metrics of a run, from the true states SUMO and the runner report.

Pure functions of :class:`~.interface.VehicleView` objects; the runner calls :func:`measure` once
per SUMO step and keeps the result for the trace row, and :class:`Tally` accumulates what the
summary needs.

- gap: the distance between the ego's footprint and another vehicle's (oriented rectangles), 0
  where they overlap;
- collision: the two footprints overlap (separating axis theorem, :func:`obb_overlap`);
- conflict: extrapolating both at constant velocity (speed and heading held), their footprints
  would overlap within ``CONFLICT_HORIZON`` = 3.0 s (sampled every ``CONFLICT_SAMPLE`` = 0.1 s);
- relative speed: the norm of the difference of the two velocity vectors.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely

from ..model.geometry import obb_corners, obb_overlap, separated
from .interface import VehicleView

CONFLICT_HORIZON = 3.0  # s
CONFLICT_SAMPLE = 0.1  # s
_EPS = 1e-9


def _boxes(ego: VehicleView, others: Sequence[VehicleView]) -> np.ndarray:
    """Footprint boxes (1 + n, 5): the ego's, then each other vehicle's."""
    return np.array([ego.box] + [o.box for o in others])


def gaps(ego: VehicleView, others: Sequence[VehicleView], boxes: np.ndarray | None = None) -> np.ndarray:
    """Footprint gaps (n,) in m between the ego and each other vehicle; 0 where they overlap.

    ``boxes``: :func:`_boxes` of the same vehicles, if the caller has them."""
    if not others:
        return np.zeros(0)
    polys = shapely.polygons(obb_corners(_boxes(ego, others) if boxes is None else boxes))
    return np.asarray(shapely.distance(polys[0], polys[1:]), dtype=float)


def overlaps(ego: VehicleView, others: Sequence[VehicleView], boxes: np.ndarray | None = None) -> np.ndarray:
    """(n,) bool: the ego's footprint overlaps each other vehicle's."""
    if not others:
        return np.zeros(0, dtype=bool)
    boxes = _boxes(ego, others) if boxes is None else boxes
    return obb_overlap(boxes[:1], boxes[1:])


_TAU = np.arange(0.0, CONFLICT_HORIZON + _EPS, CONFLICT_SAMPLE)[:, None]  # (T, 1) s
_REACH = float(_TAU[-1, 0])
_MARGIN = 1e-3  # m, far beyond the rounding of the extrapolated positions


def _out_of_reach(ego: VehicleView, others: Sequence[VehicleView]) -> bool:
    """No other vehicle's bounding circle can meet the ego's within the horizon: their centres
    close by at most ``(|v_ego| + |v_other|) * tau``, so :func:`conflicts` is False for all."""
    ex, ey, ev = float(ego.state[0]), float(ego.state[1]), abs(float(ego.state[3]))
    er = 0.5 * math.hypot(ego.length, ego.width)
    for o in others:
        d = math.hypot(float(o.state[0]) - ex, float(o.state[1]) - ey)
        reach = _REACH * (ev + abs(float(o.state[3]))) + er + 0.5 * math.hypot(o.length, o.width)
        if not d > reach + _MARGIN:  # (NaN: not provably apart)
            return False
    return True


def conflicts(ego: VehicleView, others: Sequence[VehicleView]) -> np.ndarray:
    """(n,) bool: would the footprints overlap within CONFLICT_HORIZON at constant velocity?

    Both footprints are extrapolated to the times ``tau`` (every CONFLICT_SAMPLE s) and tested
    with the arithmetic of :func:`~aif_controller.model.geometry.obb_overlap` (a bounding-circle
    test, then the separating axes) on every (time, vehicle) pair at once; vehicles that cannot
    come within reach of each other are not extrapolated at all (:func:`_out_of_reach`).
    """
    n = len(others)
    if not n or _out_of_reach(ego, others):
        return np.zeros(n, dtype=bool)
    tau = _TAU
    e = ego.state[None, :]  # (1, 5)
    s = np.array([o.state for o in others])  # (n, 5)
    length = np.array([o.length for o in others])
    width = np.array([o.width for o in others])
    xa = e[:, 0] + tau * e[:, 3] * np.cos(e[:, 2])  # (T, 1)
    ya = e[:, 1] + tau * e[:, 3] * np.sin(e[:, 2])
    xb = s[:, 0] + tau * s[:, 3] * np.cos(s[:, 2])  # (T, n)
    yb = s[:, 1] + tau * s[:, 3] * np.sin(s[:, 2])
    dx = xb - xa
    dy = yb - ya
    la, wa = np.float64(ego.length), np.float64(ego.width)
    ra = 0.5 * np.hypot(la, wa)
    rb = 0.5 * np.hypot(length, width)
    near = dx * dx + dy * dy <= (ra + rb) ** 2
    if not near.any():
        return np.zeros(n, dtype=bool)
    # the separating axes on every pair (the headings and sizes hold over the horizon)
    sep = separated(dx, dy, np.cos(e[:, 2]), np.sin(e[:, 2]), 0.5 * la, 0.5 * wa,
                    np.cos(s[:, 2]), np.sin(s[:, 2]), 0.5 * length, 0.5 * width)
    return (near & ~sep).any(axis=0)


def relative_speed(a: VehicleView, b: VehicleView) -> float:
    """Norm of the relative velocity (m/s)."""
    va = a.state[3] * np.array([math.cos(a.state[2]), math.sin(a.state[2])])
    vb = b.state[3] * np.array([math.cos(b.state[2]), math.sin(b.state[2])])
    return float(np.hypot(*(va - vb)))


@dataclass(frozen=True)
class Truth:
    """The ground truth at one instant: per other vehicle (n,), in the order of ``others``."""

    gaps: np.ndarray
    conflicts: np.ndarray
    overlaps: np.ndarray


def measure(ego: VehicleView, others: Sequence[VehicleView]) -> Truth:
    """Gaps, conflicts and overlaps of the ego with every other vehicle, computed once."""
    if not others:
        return Truth(gaps(ego, others), conflicts(ego, others), overlaps(ego, others))
    boxes = _boxes(ego, others)
    return Truth(gaps(ego, others, boxes), conflicts(ego, others), overlaps(ego, others, boxes))


@dataclass
class Tally:
    """What the summary needs, accumulated over the run."""

    collision: dict | None = None  # time, with, speed, x, y of the first collision
    first_conflict_time: float | None = None
    min_distance: float = math.inf
    sumo_collisions: list = field(default_factory=list)
    end_reason: str = ""
    end_time: float = math.nan

    def add(self, t: float, ego: VehicleView, others: Sequence[VehicleView], truth: Truth) -> bool:
        """Account for the ground truth at ``t``; True on a collision (the first one is kept)."""
        if not others:
            return False
        self.min_distance = min(self.min_distance, float(truth.gaps.min()))
        if self.first_conflict_time is None and truth.conflicts.any():
            self.first_conflict_time = t
        hits = np.nonzero(truth.overlaps)[0]
        if hits.size:
            o = others[int(hits[0])]
            self.collision = {"time": t, "with": o.id, "speed": relative_speed(ego, o),
                              "x": float(ego.state[0]), "y": float(ego.state[1])}
            return True
        return False
