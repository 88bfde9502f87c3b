"""Ground-truth metrics of a run, from the true states SUMO and the runner report.

Pure functions of :class:`~.interface.VehicleView` objects; the runner calls :func:`measure` once
per SUMO step and keeps the result for the trace row, and :class:`Tally` accumulates what the
summary needs.

- gap: the distance between the ego's footprint and another vehicle's (oriented rectangles), 0
  where they overlap;
- collision: the two footprints overlap (separating axis theorem, :func:`obb_overlap`);
- conflict: extrapolating both at constant velocity (speed and heading held), their footprints
  would overlap within ``CONFLICT_HORIZON`` = 3.0 s (sampled every ``CONFLICT_SAMPLE`` = 0.1 s);
- relative speed: the norm of the difference of the two velocity vectors;
- an insertion into the ego: SUMO inserted a vehicle whose footprint overlaps the ego's, or in the
  path of one of the two closer than that one could stop (:func:`inserted_into`);
- standing unexplained, junction entries on red and against the right of way, SUMO's collision
  records of the ego and whether the footprints saw them: :class:`Tally` (``docs/outputs.md``).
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
#: the ego stands below this speed (m/s)
STANDING_SPEED = 0.1
#: a vehicle in the ego's path at most this footprint gap (m) ahead explains its standing: a
#: queue's standstill gap (SUMO's minGap is 2.5 m) with room for the driver's own margin
LEADER_GAP = 5.0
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


def _in_path(a: VehicleView, b: VehicleView) -> bool:
    """Is ``b``'s centre ahead of ``a``'s along ``a``'s heading, within the sum of their half
    widths of ``a``'s centre line?"""
    c, s = math.cos(float(a.state[2])), math.sin(float(a.state[2]))
    dx, dy = float(b.state[0] - a.state[0]), float(b.state[1] - a.state[1])
    return dx * c + dy * s > 0.0 and abs(dy * c - dx * s) < 0.5 * (a.width + b.width)


def inserted_into(ego: VehicleView, other: VehicleView, clearances) -> bool:
    """Did SUMO insert ``other`` into the ego (``docs/architecture.md``, Insertions beside the ego)?

    True when their footprints overlap or touch, or when one is in the path of the other
    (:func:`_in_path`) closer (footprint gap, m) than the follower's secure gap: its ``minGap``
    plus how much farther it needs to stop than the leader, ``v_f^2 / (2 b_f) - v_l^2 / (2 b_l)``
    (at least 0) with each one's ``decel`` ``b``; SUMO's own insertion rule, with the ego
    counted. ``clearances``: ((minGap m, decel m/s^2) of the ego, of ``other``)."""
    gap = float(gaps(ego, [other])[0])
    if not gap > 0.0:
        return True

    def braking(view: VehicleView, decel: float) -> float:
        v = max(float(view.state[3]), 0.0)
        return v * v / (2.0 * max(decel, _EPS))

    pairs = ((other, clearances[1], ego, clearances[0]), (ego, clearances[0], other, clearances[1]))
    for follower, (min_gap, b_f), leader, (_, b_l) in pairs:
        need = min_gap + max(braking(follower, b_f) - braking(leader, b_l), 0.0)
        if _in_path(follower, leader) and gap < need:
            return True
    return False


def leader_near(ego: VehicleView, others: Sequence[VehicleView], gaps_: np.ndarray) -> bool:
    """Is some other vehicle in the ego's path (:func:`_in_path`) at most ``LEADER_GAP`` m
    (footprint gap ``gaps_``, (n,)) ahead?"""
    return any(g <= LEADER_GAP and _in_path(ego, o) for o, g in zip(others, gaps_))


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
    """What the summary needs, accumulated over the run (``docs/outputs.md``).

    The runner calls :meth:`sumo_step` and then :meth:`add` once per SUMO step, :meth:`stand`
    once per planning step, and counts junction entries and insertions taken back itself."""

    collision: dict | None = None  # time, with, speed, x, y of the first collision
    first_conflict_time: float | None = None
    min_distance: float = math.inf
    min_distance_vehicle: str | None = None
    sumo_collisions: list = field(default_factory=list)
    end_reason: str = ""
    end_time: float = math.nan
    depart_time: float = math.nan  # s, the ego's first state
    #: SUMO's collisions of the ego with another vehicle, one per episode (records of the same
    #: pair at consecutive SUMO steps): {"with", "time", "step"} of its first and last record
    sumo_ego_collisions: list = field(default_factory=list)
    insertions_deferred: int = 0
    red_lights_entered: int = 0
    right_of_way_violations: int = 0
    #: s standing with nothing to explain it; None while the controller reports no rules
    standing_unexplained: float | None = None
    _steps: int = 0
    _touching: dict = field(default_factory=dict)  # other id -> its episode, recorded last step
    _standing_since: float | None = None  # time of the last planning step it stood unexplained

    def sumo_step(self, ego_id: str, records: list[dict], taken_back=frozenset()) -> None:
        """Keep one SUMO step's collision records; those of the ego with a vehicle other than
        one just ``taken_back`` (an insertion into the ego, counted apart) open or extend an
        episode of that pair."""
        self._steps += 1
        self.sumo_collisions.extend(records)
        touching = {}
        for r in records:
            if ego_id not in (r["collider"], r["victim"]):
                continue
            other = r["victim"] if r["collider"] == ego_id else r["collider"]
            if other in taken_back or other in touching:
                continue
            episode = self._touching.get(other)
            if episode is None:
                episode = {"with": other, "time": r["time"], "step": self._steps}
                self.sumo_ego_collisions.append(episode)
            episode["last_step"] = self._steps
            touching[other] = episode
        self._touching = touching

    def unseen(self) -> int:
        """SUMO's collision episodes of the ego that the footprints did not see: all but one
        with the vehicle of the footprint collision that lasted to its step or the one before."""
        c = self.collision
        return sum(not (c is not None and e["with"] == c["with"] and
                        e["last_step"] >= c["step"] - 1) for e in self.sumo_ego_collisions)

    def add(self, t: float, ego: VehicleView, others: Sequence[VehicleView], truth: Truth) -> bool:
        """Account for the ground truth at ``t``; True on a collision (the first one is kept)."""
        if not others:
            return False
        k = int(np.argmin(truth.gaps))
        if float(truth.gaps[k]) < self.min_distance:
            self.min_distance, self.min_distance_vehicle = float(truth.gaps[k]), others[k].id
        if self.first_conflict_time is None and truth.conflicts.any():
            self.first_conflict_time = t
        hits = np.nonzero(truth.overlaps)[0]
        if hits.size:
            o = others[int(hits[0])]
            self.collision = {"time": t, "with": o.id, "speed": relative_speed(ego, o),
                              "x": float(ego.state[0]), "y": float(ego.state[1]),
                              "step": self._steps}
            return True
        return False

    def stand(self, t: float, ego: VehicleView, rule: str | None, leader: bool) -> None:
        """Account for the planning step at ``t``: the time since the last one counts as standing
        unexplained when the ego stood (below ``STANDING_SPEED``) at both, and at the last one
        had no ``rule`` to wait for (None: the controller reports none) and no leader near."""
        standing = float(ego.state[3]) < STANDING_SPEED
        if rule is None:
            return
        if self.standing_unexplained is None:
            self.standing_unexplained = 0.0
        if standing and self._standing_since is not None:
            self.standing_unexplained += t - self._standing_since
        self._standing_since = t if standing and not rule and not leader else None
