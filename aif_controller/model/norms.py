"""Norm compliance of other vehicles' states, derived from the SUMO network.

Each norm scores a state 1 (compliant), ``norm_p_marginal`` (a marginal violation) or
``norm_p_gross`` (a gross violation). Two norms are scored and ``p_n`` is their product
(``p_n = p_lane · p_row``; docs/model.md, Transition model):

- lane keeping: the footprint inside a lane aligned with the vehicle → 1; the centre in such a lane
  but the footprint across its boundary → marginal; the centre in no aligned lane (in a lane of the
  opposite direction, or off the road) → gross;
- right of way: on a lane whose link must yield (SUMO link states ``m``, ``s``, ``w``, or ``=``
  with the foe coming from the right) while the ego approaches on a major link, the vehicle must be
  able to stop before the stop line: required deceleration ``v^2 / (2 gap)`` ≤ ``row_comfort_decel``
  → 1, ≤ ``row_max_decel`` → marginal, beyond, or front already past the line → gross. A vehicle
  facing a red light owes its stop line in the same way.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import kernels
from .params import DriverParams
from .road import COS_ALIGNED, MAJOR_STATES, SIGNAL_RED, YIELD_STATES, Road

#: how close (m) the ego must be to a junction for a yielding vehicle to owe it the right of way
ROW_RANGE = 120.0
#: a vehicle stopped this close past its stop line (m) still counts as having stopped
STOP_TOLERANCE = 0.5


@dataclass(frozen=True)
class NormContext:
    """What the norms of one other vehicle depend on, fixed over one planning step.

    ``segs``: lane segments near the vehicle; ``row_segs``: the segments of its approach lane when
    it owes the ego the right of way (else empty); ``stop_s``: arc length of that lane's stop line.
    """

    segs: np.ndarray
    row_segs: np.ndarray
    stop_s: float
    length: float
    width: float
    #: its segments as the kernels read them, per road (:meth:`arrays`)
    cache: dict = field(default_factory=dict, init=False, compare=False, repr=False)

    def arrays(self, road: Road) -> tuple:
        """The lane segments ``seg`` (K, 6) (:meth:`Road.seg_rows`), the stop-line lane ``row``
        (R, 7) and its arc lengths ``row_s0`` (R,) as :mod:`.kernels` reads them, computed once
        (the update, the prediction and the trust cap of a vehicle share them)."""
        out = self.cache.get(id(road))
        if out is None or out[0] is not road:
            row = self.row_segs
            out = (road, np.ascontiguousarray(road.seg_rows(self.segs)),
                   np.ascontiguousarray(np.column_stack(
                       [road.seg_a[row], road.seg_dir[row], road.seg_len[row],
                        road.seg_b[row]]).reshape(-1, 7)),
                   np.ascontiguousarray(road.seg_s0[row], dtype=float))
            self.cache[id(road)] = out
        return out[1:]


def norm_context(road: Road, state, length: float, width: float, ego_state, ego_links: dict[int, str],
                 reach: float, signals=None) -> NormContext:
    """Build the :class:`NormContext` of a vehicle at ``state`` (x, y, theta, v, ...).

    ``ego_links``: junction index -> the state of the ego's link through it (see
    :meth:`Road.route_link`); ``reach``: radius (m) around the vehicle that its predictions cover;
    ``signals``: live traffic-light link states, (incoming lane, outgoing lane) -> SUMO signal
    character. A vehicle whose every signalised link is red owes the stop line like a vehicle
    that must give way, whether the ego is near or not.
    """
    xy = np.asarray(state[:2], float)
    # only lanes the vehicle may drive on can make it compliant: the others need not be scored
    lane = road.lane_at(xy, float(state[2]))
    segs = road.segments_ahead(xy, float(state[2]), reach, lane=lane)
    row_segs = np.zeros(0, dtype=int)
    stop_s = 0.0
    if lane >= 0 and not road.lane_internal[lane]:
        j = road.lane_to_junction[lane]
        states = set(road.lane_links[lane])
        ego_link = ego_links.get(j, "")
        if j >= 0 and ego_link and _ego_approaches(road, j, ego_state):
            must_yield = bool(states & YIELD_STATES) and ego_link in MAJOR_STATES
            if not must_yield and "=" in states and ego_link == "=":
                # right before left: yield to a foe coming from the right
                rel = np.asarray(ego_state[:2], float) - xy
                must_yield = np.cos(state[2]) * rel[1] - np.sin(state[2]) * rel[0] < 0
            if must_yield:
                row_segs = road.lane_segments(lane)
                stop_s = road.lane_end(lane)
        live = [signals[c.key] for c in road.lane_conns[lane] if c.key in signals] if signals else []
        if not len(row_segs) and live and all(c in SIGNAL_RED for c in live):
            row_segs = road.lane_segments(lane)
            stop_s = road.lane_end(lane)
    return NormContext(segs, row_segs, stop_s, length, width)


def _ego_approaches(road: Road, j: int, ego_state) -> bool:
    jn = road.junctions[j]
    rel = jn.centre - np.asarray(ego_state[:2], float)
    dist = float(np.hypot(*rel))
    if dist > ROW_RANGE:
        return False
    heading = np.array([np.cos(ego_state[2]), np.sin(ego_state[2])])
    # approaching while the junction is ahead; until the ego has cleared the junction area
    return bool(rel @ heading > 0 or dist < jn.radius + 2.5)


def state_compliance(road: Road, ctx: NormContext, state, params: DriverParams) -> float:
    """The norm compliance ``p_n`` of one state (>= 4,) of a vehicle in its norm context
    (docs/model.md, "Transition model"), computed by :func:`.kernels.state_compliance`."""
    seg, row, row_s0 = ctx.arrays(road)
    return float(kernels.state_compliance(
        float(state[0]), float(state[1]), float(state[2]), float(state[3]), seg, row, row_s0,
        float(ctx.stop_s), float(ctx.length), float(ctx.width), COS_ALIGNED,
        float(params.row_comfort_decel), float(params.row_max_decel),
        float(params.norm_p_marginal), float(params.norm_p_gross)))
