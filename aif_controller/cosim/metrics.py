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

from ..model.geometry import obb_corners, obb_overlap
from .interface import VehicleView

CONFLICT_HORIZON = 3.0  # s
CONFLICT_SAMPLE = 0.1  # s
_EPS = 1e-9


def gaps(ego: VehicleView, others: Sequence[VehicleView]) -> np.ndarray:
    """Footprint gaps (n,) in m between the ego and each other vehicle; 0 where they overlap."""
    if not others:
        return np.zeros(0)
    polys = shapely.polygons(obb_corners(np.array([o.box for o in others])))
    return np.asarray(shapely.distance(shapely.polygons(obb_corners(ego.box)), polys), dtype=float)


def overlaps(ego: VehicleView, others: Sequence[VehicleView]) -> np.ndarray:
    """(n,) bool: the ego's footprint overlaps each other vehicle's."""
    if not others:
        return np.zeros(0, dtype=bool)
    return obb_overlap(ego.box[None, :], np.array([o.box for o in others]))


def conflicts(ego: VehicleView, others: Sequence[VehicleView]) -> np.ndarray:
    """(n,) bool: would the footprints overlap within CONFLICT_HORIZON at constant velocity?"""
    if not others:
        return np.zeros(0, dtype=bool)
    tau = np.arange(0.0, CONFLICT_HORIZON + _EPS, CONFLICT_SAMPLE)[:, None]  # (T, 1)

    def extrapolate(vehicles):
        s = np.array([v.state for v in vehicles])  # (n, 5)
        size = np.array([[v.length, v.width] for v in vehicles])
        x = s[:, 0] + tau * s[:, 3] * np.cos(s[:, 2])
        y = s[:, 1] + tau * s[:, 3] * np.sin(s[:, 2])
        theta = np.broadcast_to(s[:, 2], x.shape)
        return np.stack([x, y, theta, np.broadcast_to(size[:, 0], x.shape),
                         np.broadcast_to(size[:, 1], x.shape)], axis=-1)  # (T, n, 5)

    return obb_overlap(extrapolate([ego]), extrapolate(others)).any(axis=0)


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
    return Truth(gaps(ego, others), conflicts(ego, others), overlaps(ego, others))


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
