"""The ego's own preference terms of ``g_prag`` (docs/model.md, "Preferences"): speed, comfort,
lane position, junction standing, off-road and lane choice, and the arrays of the route's
segments they are scored against.

Sign convention: every term is a log preference in residual form, ≤ 0 (its maximum is 0).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels, motor
from .ego import EgoModel
from .kinematics import EGO_LIMITS, wrap_angle
from .params import DriverParams
from .road import ALIGNED, Road
from .rules import stop_line_term


@dataclass(frozen=True)
class _KernelArgs:
    """The scalar arguments of a policy evaluation's kernels for one ego and its parameters,
    each as the code that passed it computed it (a policy search evaluates many policies with
    the same): ``rollout``, those of :func:`.kernels.executed_rollout` after the policies
    (None where the wheelbase is not one number, :func:`_executed_rollout`); ``v_des``;
    ``a_lat``, the curve speed's lateral acceleration; ``lane_terms``, those of
    :func:`.kernels.lane_terms` after ``on``. (The parameters alone are
    :attr:`.DriverParams.kernel`.)"""

    rollout: tuple | None
    v_des: float
    a_lat: float
    lane_terms: tuple


def _kernel_args(ego: EgoModel, params: DriverParams) -> _KernelArgs:
    """The :class:`_KernelArgs` of ``ego`` and ``params``, kept with ``ego`` with the
    ``params`` they were computed from (a driver evaluates its ego with one set)."""
    kept = ego.kernel_args.get("args")
    if kept is not None and kept[0] is params:
        return kept[1]
    p, m = params, ego.pedals
    rollout = None
    if np.ndim(ego.wheelbase) == 0:
        rollout = (float(m.accel), int(m.side), int(m.held), float(p.pedal_hold_accel),
                   motor.hold_steps(p), float(p.jerk_max * p.dt), float(p.dt),
                   float(EGO_LIMITS.accel), float(EGO_LIMITS.steer_rate),
                   float(EGO_LIMITS.steer), float(0.5 * np.asarray(ego.wheelbase, dtype=float)),
                   float(EGO_LIMITS.lateral_accel))
    out = _KernelArgs(
        rollout, float(ego.v_des), float(p.comfort_lateral_accel),
        (0.5 * ego.length, ego.stop is None, ALIGNED, float(p.g_lane_change),
         float(p.g_junction_standing), float(p.junction_standing_speed), STARTING_ACCEL,
         float(p.g_off_road), float(p.g_lane_choice), float(p.lane_choice_distance),
         float(p.line_standing_distance if ego.line_standing is None else ego.line_standing)))
    ego.kernel_args["args"] = (params, out)
    return out


def ego_terms(ego: EgoModel, states, actions, params: DriverParams, speed_weight: float = 1.0
              ) -> np.ndarray:
    """Ego-only log preferences (...,) of states (..., 5) reached under actions (..., 2).

    Speed (with the :func:`curve_speed` of the route there), acceleration and steering-rate
    residuals (Huber losses, docs/model.md "Preferences"); the triangular lane-position term against
    the route's lanes (0 on a lane centre, ``g_lane_change`` at its boundary, in an opposite lane or
    off the route); ``g_off_road`` where the centre is on no lane and no junction.
    ``speed_weight`` scales the speed term (a cost-to-go, :func:`relax_reference`).
    """
    return _ego_terms(ego, states, actions, params, speed_weight)[0]


def _ego_terms(ego: EgoModel, states, actions, params: DriverParams, speed_weight: float = 1.0):
    """:func:`ego_terms` (...,) and the route lane's curvature (...,) of :func:`lane_term`,
    computed by :func:`.kernels.ego_terms`."""
    shape = states.shape[:-1]
    s = np.ascontiguousarray(states.reshape(-1, 5), dtype=float)
    u = np.ascontiguousarray(actions.reshape(-1, 2), dtype=float)
    g_lane, kappa = lane_term(ego, s, params, accel=u[:, 0])
    a = _kernel_args(ego, params)
    g = kernels.ego_terms(s, u, g_lane, kappa, a.v_des, float(speed_weight), a.a_lat,
                          params.kernel.comfort)
    if ego.stop is None:
        g += 0.0  # stop_line_term's zeros (which turn a -0 into +0)
    else:
        g += stop_line_term(ego.stop, s, ego.length, params)
    return g.reshape(shape), kappa.reshape(shape)


def curve_speed(kappa, params: DriverParams):
    """The speed (broadcasts, m/s) at which a route curve of curvature ``kappa`` (1/m) needs the
    lateral acceleration ``comfort_lateral_accel``: ``sqrt(a_lat / |kappa|)``, inf on a straight."""
    k = np.abs(np.asarray(kappa, float))
    with np.errstate(divide="ignore"):
        return np.sqrt(params.comfort_lateral_accel / k)


#: a state reached accelerating at this rate or more (m/s^2) is starting up, not standing, however
#: slow (docs/model.md, Standing inside a junction)
STARTING_ACCEL = 0.5


def lane_term(ego: EgoModel, s, params: DriverParams, accel=None):
    """Lane position, junction-standing and off-road terms (N,) for ego states (N, 5), and the
    curvature (N,) (1/m) of the nearest aligned route lane at each state
    (:func:`segment_curvature`; NaN off the route).

    ``g_lane_change`` times the distance to the nearest route lane aligned with the ego (to the
    arc through its segment's ends, :meth:`Road.frame`) over its half width, at most 1 (1 off
    the route); a junction has no lane markings, so its notional lanes are
    ``junction_lane_width_factor`` wider. ``g_junction_standing`` is added where the ego is
    slower than ``junction_standing_speed``, unless it got there accelerating at
    ``STARTING_ACCEL`` or more (``accel`` (N,), the acceleration that led to each state; None:
    none did), with its footprint inside a junction, which blocks
    it: the centre on an internal lane, or the front past the stop line of a lane that leads
    into a junction or within ``ego.line_standing`` of it (``line_standing_distance``, up to
    the rear of a vehicle ahead on the ego's lane), but not while a rule tells the ego to wait
    at that line (a nose over the line at red waits there rather than enter; with no rule,
    nothing the ego could wait for is ahead of it there). ``g_off_road`` where the centre is on no lane
    and no junction. ``g_lane_choice`` times ``min(1, lane_choice_distance / d)`` where the
    nearest route lane does not lead to the route's next edge and ends ``d`` metres ahead
    (``docs/model.md``, Choosing the lane). Computed by :func:`.kernels.lane_terms`."""
    road = ego.road
    s = np.ascontiguousarray(s, dtype=float)
    if len(ego.road_segs):
        rows = ego.road_rows.get("road")
        if rows is None:
            rows = ego.road_rows["road"] = road.seg_rows(ego.road_segs)
        on = road.on_road(s, ego.road_segs, rows=rows)
    else:
        on = np.zeros(len(s), dtype=bool)
    accel = np.zeros(len(s)) if accel is None else np.ascontiguousarray(accel, dtype=float)
    return kernels.lane_terms(s, accel, _lane_rows(ego, params), on,
                              *_kernel_args(ego, params).lane_terms)


def _lane_rows(ego: EgoModel, params: DriverParams) -> np.ndarray:
    """The route's segments as the rows (K, 13) of :func:`.kernels.lane_terms` (columns
    ``kernels.LANE_*``), kept with ``ego`` per ``junction_lane_width_factor`` (a policy search
    scores many states against the same segments)."""
    factor = float(params.junction_lane_width_factor)
    rows = ego.lane_rows.get(factor)
    if rows is None:
        road, segs = ego.road, ego.route_segs
        internal = road.lane_internal[road.seg_lane[segs]]
        # a junction has no lane markings: its notional lanes are wider
        half = road.seg_half_width[segs] * np.where(internal, params.junction_lane_width_factor,
                                                    1.0)
        rows = np.ascontiguousarray(np.column_stack(
            [road.seg_a[segs], road.seg_dir[segs], road.seg_len[segs], road.seg_s0[segs],
             segment_arc(road, segs)[1], road.seg_heading[segs], half,
             segment_curvature(road, segs), internal.astype(float),
             _stop_line_arc(road)[road.seg_lane[segs]],
             _leave_arc(road, ego.off_route)[road.seg_lane[segs]]]).reshape(-1, 13))
        ego.lane_rows[factor] = rows
    return rows


def _stop_line_arc(road: Road) -> np.ndarray:
    """(n_lanes,) the arc length of the stop line of each normal lane that leads into a junction
    (its end); inf for internal lanes and dead ends."""
    arc = getattr(road, "_stop_line_arcs", None)
    if arc is None:
        leads = np.array([bool(road.lane_links[i]) for i in range(len(road.lane_ids))], dtype=bool)
        arc = np.where(leads & ~road.lane_internal, road.lane_length, np.inf)
        road._stop_line_arcs = arc
    return arc


def _leave_arc(road: Road, off_route: np.ndarray | None) -> np.ndarray:
    """(n_lanes,) the arc length of the end (:meth:`.Road.lane_end`) of each lane in
    ``off_route``, which the ego must leave by there; inf for the other lanes."""
    out = np.full(len(road.lane_ids), np.inf)
    if off_route is not None:
        for li in np.nonzero(off_route)[0]:
            out[li] = road.lane_end(int(li))
    return out


def segment_curvature(road: Road, segs: np.ndarray) -> np.ndarray:
    """Curvature (K,) (1/m, + to the left) of the lane's path at segments ``segs``
    (:attr:`.Road.seg_kappa`, ``docs/model.md``, The drivable centreline)."""
    return road.seg_kappa[segs]


def segment_arc(road: Road, segs: np.ndarray):
    """The lane's path along segments ``segs`` (K,) drawn as arcs: the heading (K,) at each
    segment's start and the curvature (K,) (1/m, + to the left) that turns it into the heading at
    the segment's end. A straight keeps its heading; a chord of a rounded corner
    (:func:`.centreline.smooth`) starts half its turn before the chord's own heading. Both are used
    for the route's points (:func:`_route_samples`) and the lane term's distances
    (:meth:`Road.frame` with ``kappa``)."""
    kappa = road.seg_kappa[segs]
    return road.seg_heading[segs] - 0.5 * kappa * road.seg_len[segs], kappa
