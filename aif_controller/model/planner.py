"""Pragmatic and epistemic value, expected free energy and the cross-entropy policy search.

Sign conventions: ``g_prag`` is the log preference prior in residual form (its maximum is 0, so
every term is ≤ 0); ``g_epist`` ≥ 0 is the expected information gain; ``efe`` is
``G(pi) = -sum_tau [g_prag + alpha g_epist]`` and the policy with the LOWEST ``G`` wins.

Array axes: ``M`` candidate policies, ``H`` horizon steps, ``P`` particles. A policy is (H, 2) of
``(accel, steer_rate)``; ``policies`` (M, H, 2).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from . import kernels, looming, motor
from .kinematics import EGO_LIMITS, LIMITS, bicycle_step, rollout, wrap_angle
from .params import DriverParams
from .road import ALIGNED, COS_ALIGNED, Road, RouteEnd
from .rules import StopLine, stop_line_term

#: the standard deviations of a CEM search never fall below this fraction of their start: a full
#: replan keeps searching (5 %), the one-action extension of the reference may settle (1 %)
REPLAN_STD_FLOOR = 0.05
EXTEND_STD_FLOOR = 0.01


@dataclass(frozen=True)
class Other:
    """Predictions of one other vehicle: ``traj`` (P, H, 7), ``weights`` (P,), its size (m)."""

    id: str
    traj: np.ndarray
    weights: np.ndarray
    length: float
    width: float
    #: the particles as the safety term's kernel reads them, per horizon slice (:func:`_particles`)
    cache: dict = field(default_factory=dict, init=False, compare=False, repr=False)


@dataclass(frozen=True)
class EgoModel:
    """What the ego's preferences need: its size, desired speed and the lanes of its route.

    ``route_segs``: the road segments of the ego's route lanes near it; ``road_segs``: every
    segment near it (for the drivable area). ``wheelbase`` (m) moves it (:func:`.bicycle_step`);
    None: the default ``wheelbase_ratio`` times ``length``.
    """

    road: Road
    length: float
    width: float
    v_des: float
    route_segs: np.ndarray
    road_segs: np.ndarray
    stop: StopLine | None = None  # the line a traffic rule makes the ego stop at (rules.py)
    pedals: motor.MotorState = motor.MotorState()  # the pedal state its policies start from
    wheelbase: float | None = None
    route_end: RouteEnd | None = None  # where the trip ends (None: beyond the horizon's reach)
    #: (n_lanes,) True for the route's lanes that do not lead to its next edge
    #: (:meth:`.Road.lanes_off_route`); None: every route lane leads on
    off_route: np.ndarray | None = None
    #: with no rule to wait, the front this close to the stop line (m) stands in the junction
    #: (the lane term); None: ``line_standing_distance``
    line_standing: float | None = None
    #: the route's segments as the lane term's kernel reads them (:func:`_lane_rows`)
    lane_rows: dict = field(default_factory=dict, init=False, compare=False, repr=False)
    #: ``road_segs`` as the off-road test's kernel reads them (:meth:`.Road.seg_rows`), under
    #: the key ``"road"`` once computed
    road_rows: dict = field(default_factory=dict, init=False, compare=False, repr=False)
    #: the route's samples as the route-following policy tracks them (:func:`_route_track`),
    #: under the key ``"track"`` once computed
    route_track: dict = field(default_factory=dict, init=False, compare=False, repr=False)
    #: the scalar arguments of a policy evaluation's kernels (:func:`_kernel_args`), under the
    #: key ``id(params)`` with the ``params`` they were computed from
    kernel_args: dict = field(default_factory=dict, init=False, compare=False, repr=False)

    def __post_init__(self):
        if self.wheelbase is None:
            object.__setattr__(self, "wheelbase", DriverParams().wheelbase_ratio * self.length)


def share_segment_arrays(ego: EgoModel, previous: EgoModel | None) -> EgoModel:
    """``ego`` with the arrays derived from its segments (:attr:`EgoModel.lane_rows`,
    :attr:`EgoModel.route_track`, :attr:`EgoModel.road_rows`) taken from ``previous`` (an
    earlier step's) where they were derived from the same segments of the same road (and the
    same lanes off the route): a step's segments are mostly the last step's, and the arrays
    depend on nothing else. Returns ``ego``."""
    if previous is None or previous.road is not ego.road:
        return ego
    if (previous.off_route is ego.off_route
            and np.array_equal(previous.route_segs, ego.route_segs)):
        object.__setattr__(ego, "lane_rows", previous.lane_rows)
        object.__setattr__(ego, "route_track", previous.route_track)
    if np.array_equal(previous.road_segs, ego.road_segs):
        object.__setattr__(ego, "road_rows", previous.road_rows)
    return ego


@dataclass
class Evaluation:
    """Per-step values of M policies: ``g_prag``, ``g_collision``, ``g_safety`` (M, H); ``efe`` (M,).

    ``hit`` (per other vehicle, (M, P) bool): the particle's predicted footprint overlaps the
    ego's at some step; ``ego_traj`` (M, H, 5); ``policies`` (M, H, 2): the controls as
    executed, the accelerations through the motor limits (:func:`~.motor.apply`);
    ``g_epist`` (M, H) the epistemic value of each policy's steps.
    """

    g_prag: np.ndarray
    g_collision: np.ndarray
    efe: np.ndarray
    ego_traj: np.ndarray
    hit: list = field(default_factory=list)
    g_safety: np.ndarray | None = None
    policies: np.ndarray | None = None
    g_epist: np.ndarray | None = None  # (M, H)


@dataclass(frozen=True)
class _KernelArgs:
    """The scalar arguments of a policy evaluation's kernels for one ego and its parameters,
    each as the code that passed it computed it (a policy search evaluates many policies with
    the same): ``rollout``, those of :func:`.kernels.executed_rollout` after the policies
    (None where the wheelbase is not one number, :func:`_executed_rollout`); ``v_des``;
    ``a_lat``, the curve speed's lateral acceleration; ``comfort``, ``2 sigma^2`` and the Huber
    knee of the speed, acceleration and steering-rate terms (:func:`.kernels.ego_terms`,
    :func:`.kernels.safety_end`); ``lane_terms``, those of :func:`.kernels.lane_terms` after
    ``on``."""

    rollout: tuple | None
    v_des: float
    a_lat: float
    comfort: tuple
    lane_terms: tuple


def _kernel_args(ego: EgoModel, params: DriverParams) -> _KernelArgs:
    """The :class:`_KernelArgs` of ``ego`` and ``params``, kept with ``ego`` (per ``params``,
    by identity)."""
    kept = ego.kernel_args.get(id(params))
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
        (2 * p.pref_sigma_speed ** 2, float(p.pref_speed_quadratic_max),
         2 * p.pref_sigma_accel ** 2, float(p.pref_accel_quadratic_max),
         2 * p.pref_sigma_steer_rate ** 2, float(p.pref_steer_rate_quadratic_max)),
        (0.5 * ego.length, ego.stop is None, ALIGNED, float(p.g_lane_change),
         float(p.g_junction_standing), float(p.junction_standing_speed), STARTING_ACCEL,
         float(p.g_off_road), float(p.g_lane_choice), float(p.lane_choice_distance),
         float(p.line_standing_distance if ego.line_standing is None else ego.line_standing)))
    ego.kernel_args[id(params)] = (params, out)
    return out


def ego_terms(ego: EgoModel, states, actions, params: DriverParams, speed_weight: float = 1.0
              ) -> np.ndarray:
    """Ego-only log preferences (...,) of states (..., 5) reached under actions (..., 2).

    Speed (:func:`speed_term`, with the :func:`curve_speed` of the route there), acceleration and steering-rate
    residuals (:func:`comfort_term`); the triangular lane-position term against
    the route's lanes (0 on a lane centre, ``g_lane_change`` at its boundary, in an opposite lane or
    off the route); ``g_off_road`` where the centre is on no lane and no junction.
    ``speed_weight`` scales the speed term (a cost-to-go, :func:`relax_reference`).
    """
    return _ego_terms(ego, states, actions, params, speed_weight)[0]


def _ego_terms(ego: EgoModel, states, actions, params: DriverParams, speed_weight: float = 1.0):
    """:func:`ego_terms` (...,) and the route lane's curvature (...,) of :func:`lane_term`,
    computed by :func:`.kernels.ego_terms` operation for operation as :func:`speed_term`,
    :func:`curve_speed` and :func:`comfort_term` compute them."""
    shape = states.shape[:-1]
    s = np.ascontiguousarray(states.reshape(-1, 5), dtype=float)
    u = np.ascontiguousarray(actions.reshape(-1, 2), dtype=float)
    g_lane, kappa = lane_term(ego, s, params, accel=u[:, 0])
    a = _kernel_args(ego, params)
    g = kernels.ego_terms(s, u, g_lane, kappa, a.v_des, float(speed_weight), a.a_lat, *a.comfort)
    if ego.stop is None:
        g += 0.0  # stop_line_term's zeros (which turn a -0 into +0)
    else:
        g += stop_line_term(ego.stop, s, ego.length, params)
    return g.reshape(shape), kappa.reshape(shape)


def action_terms(actions, params: DriverParams):
    """The comfort residuals of the acceleration and of the steering rate (each (...,)) of
    ``actions`` (..., 2) (:func:`comfort_term`, ``docs/model.md`` Preferences).
    The kernels compute it in :mod:`.kernels.preferences`; this numpy form serves
    ``tests/slow_reference.py`` until that is replaced.
    """
    return (comfort_term(actions[..., 0], params.pref_sigma_accel, params.pref_accel_quadratic_max),
            comfort_term(actions[..., 1], params.pref_sigma_steer_rate,
                         params.pref_steer_rate_quadratic_max))


def curve_speed(kappa, params: DriverParams):
    """The speed (broadcasts, m/s) at which a route curve of curvature ``kappa`` (1/m) needs the
    lateral acceleration ``comfort_lateral_accel``: ``sqrt(a_lat / |kappa|)``, inf on a straight."""
    k = np.abs(np.asarray(kappa, float))
    with np.errstate(divide="ignore"):
        return np.sqrt(params.comfort_lateral_accel / k)


def speed_term(v, v_des: float, params: DriverParams, v_curve=np.inf):
    """The speed residual (broadcasts), :func:`comfort_term` of the speed error with
    ``pref_sigma_speed`` and ``pref_speed_quadratic_max``: ``-(v - v_des)^2 / (2 sigma_v^2)``
    where the route is straight enough for ``v_des``. Where a curve allows only
    ``v_t = v_curve < v_des`` (:func:`curve_speed`), the shortfall from ``v_des`` counts up to
    ``v_t`` and the excess over ``v_t`` counts beyond, ``-[f(v_des - min(v, v_t)) + f(max(v -
    v_t, 0))]``: the ego prefers ``v_t`` in the curve, and standing still costs the same
    everywhere, in a curve too (a lower ``v_des`` there would make a junction a cheap place to
    stop).
    The kernels compute it in :mod:`.kernels.preferences`; this numpy form serves
    ``tests/slow_reference.py`` until that is replaced.
    """
    v = np.asarray(v, float)
    vt = np.minimum(v_des, v_curve)
    short = v_des - np.minimum(v, vt)
    excess = np.maximum(v - vt, 0.0)
    sd, q = params.pref_sigma_speed, params.pref_speed_quadratic_max
    return comfort_term(short, sd, q) + comfort_term(excess, sd, q)


def comfort_term(x, sigma: float, quadratic_max: float):
    """A comfort residual (broadcasts): ``-x^2 / (2 sigma^2)`` up to ``|x| = quadratic_max``
    (``q``), growing linearly beyond with the slope it has there (a Huber loss),
    ``-(2 q |x| - q^2) / (2 sigma^2)``: hard braking or brisk steering is unpleasant, not
    unthinkable.
    The kernels compute it in :mod:`.kernels.preferences`; this numpy form serves
    ``tests/slow_reference.py`` until that is replaced.
    """
    x = np.abs(np.asarray(x))
    q = quadratic_max
    return -np.where(x <= q, x * x, 2 * q * x - q * q) / (2 * sigma ** 2)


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
        internal = _internal(road)[road.seg_lane[segs]]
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


def _internal(road: Road) -> np.ndarray:
    """(n_lanes,) True for the lanes inside junctions (SUMO's internal lanes, ids ``:...``)."""
    mask = getattr(road, "_internal_lanes", None)
    if mask is None:
        mask = np.array([lid.startswith(":") for lid in road.lane_ids], dtype=bool)
        road._internal_lanes = mask
    return mask


def _stop_line_arc(road: Road) -> np.ndarray:
    """(n_lanes,) the arc length of the stop line of each normal lane that leads into a junction
    (its end); inf for internal lanes and dead ends."""
    arc = getattr(road, "_stop_line_arcs", None)
    if arc is None:
        leads = np.array([bool(road.lane_links[i]) for i in range(len(road.lane_ids))], dtype=bool)
        arc = np.where(leads & ~_internal(road), road.lane_length, np.inf)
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
    """Curvature (K,) (1/m, + to the left) of the lane at segments ``segs``: the heading change
    to the lane's next segment over the distance between the segments' midpoints, the mean with
    the previous segment's where it has one (a polyline's bends are shared by the two segments
    that meet there); 0 on a one-segment lane."""
    n = len(road.seg_lane)
    nxt = np.minimum(segs + 1, n - 1)
    prv = np.maximum(segs - 1, 0)
    has_n = (road.seg_lane[nxt] == road.seg_lane[segs]) & (nxt != segs)
    has_p = (road.seg_lane[prv] == road.seg_lane[segs]) & (prv != segs)
    k_n = wrap_angle(road.seg_heading[nxt] - road.seg_heading[segs]) / (0.5 * (road.seg_len[segs] + road.seg_len[nxt]))
    k_p = wrap_angle(road.seg_heading[segs] - road.seg_heading[prv]) / (0.5 * (road.seg_len[segs] + road.seg_len[prv]))
    total = np.where(has_n, k_n, 0.0) + np.where(has_p, k_p, 0.0)
    count = has_n.astype(int) + has_p.astype(int)
    return np.where(count > 0, total / np.maximum(count, 1), 0.0)


def segment_arc(road: Road, segs: np.ndarray):
    """The lane centre along segments ``segs`` (K,) drawn as arcs: the heading (K,) at each
    segment's start and the curvature (K,) (1/m, + to the left) that turns it into the heading at
    the segment's end. A polyline point's heading is the mean of the two segments meeting there;
    a lane's first and last points keep their segment's own heading (the lane before or after is
    another lane). Both are used for the route's points (:func:`_route_samples`) and the lane
    term's distances (:meth:`Road.frame` with ``kappa``)."""
    n = len(road.seg_lane)
    nxt = np.minimum(segs + 1, n - 1)
    prv = np.maximum(segs - 1, 0)
    has_n = (road.seg_lane[nxt] == road.seg_lane[segs]) & (nxt != segs)
    has_p = (road.seg_lane[prv] == road.seg_lane[segs]) & (prv != segs)
    h = road.seg_heading[segs]
    start = h - np.where(has_p, 0.5 * wrap_angle(h - road.seg_heading[prv]), 0.0)
    end = h + np.where(has_n, 0.5 * wrap_angle(road.seg_heading[nxt] - h), 0.0)
    return start, wrap_angle(end - start) / np.maximum(road.seg_len[segs], 1e-9)


def ego_boxes(traj, length: float, width: float) -> np.ndarray:
    """Footprint boxes (..., 5) of states (..., 5). (Serves ``tests/slow_reference.py``
    until that is replaced.)"""
    box = np.empty(traj.shape[:-1] + (5,))
    box[..., :3] = traj[..., :3]
    box[..., 3] = length
    box[..., 4] = width
    return box


def collision_terms(ego_traj, ego_len: float, ego_wid: float, others: list[Other],
                    params: DriverParams, step_slice=slice(None), already=None):
    """Collision part of ``g_prag`` (M, h) and per-vehicle hit masks (M, P).

    ``ego_traj`` (M, h, 5) are the ego's states at the horizon steps ``step_slice`` of the
    predictions. A particle counts once per trajectory, at its first overlap (footprints as
    :func:`~.geometry.obb_overlap` tests them), with weight ``w_i * g_C * severity``,
    ``severity = max(dv / severity_speed, severity_min)`` and ``dv`` the relative speed at
    impact. ``already``: per vehicle (M, P) or (1, P) masks of particles that collided at
    earlier steps (they are not counted again). The pairs are tested by
    :func:`.kernels.collision_step`.
    """
    m, h = ego_traj.shape[:2]
    g = np.zeros((m, h))
    hits = []
    ego = np.ascontiguousarray(ego_traj, dtype=float)
    consts = (params.g_collision, params.severity_speed, params.severity_min)
    for j, o in enumerate(others):
        traj, size, weights, none, trig = _collision_inputs(o, step_slice)
        before = none if already is None else np.ascontiguousarray(already[j], dtype=bool)
        hits.append(kernels.collision_step(ego, float(ego_len), float(ego_wid), traj, *size,
                                           weights, before, *consts, g, trig))
    return g, hits


def _collision_inputs(o: Other, step_slice: slice) -> tuple:
    """What :func:`.kernels.collision_step` reads of ``o`` at the steps ``step_slice``, kept
    with ``o`` (a policy search tests the same particles in every iteration): the particles
    (P, h, 7) contiguous, the size, the weights, :func:`_none_collided` and the
    :func:`_heading_trig`."""
    key = ("collision", step_slice.start, step_slice.stop, step_slice.step)
    out = o.cache.get(key)
    if out is None:
        traj = np.ascontiguousarray(o.traj[:, step_slice], dtype=float)  # (P, h, 7)
        out = o.cache[key] = (traj, (float(o.length), float(o.width)),
                              np.ascontiguousarray(o.weights, dtype=float), _none_collided(o),
                              _heading_trig(o, step_slice))
    return out


def _heading_trig(o: Other, step_slice: slice) -> np.ndarray:
    """The cosines and sines (P, h, 2) of ``o``'s predicted headings at the steps
    ``step_slice`` that :func:`.kernels.collision_step` has needed so far (NaN for the
    others), kept with ``o``: a policy search tests the same particles in every iteration."""
    key = ("trig", step_slice.start, step_slice.stop, step_slice.step)
    trig = o.cache.get(key)
    if trig is None:
        trig = o.cache[key] = np.full(o.traj[:, step_slice].shape[:2] + (2,), np.nan)
    return trig


def _path_circle(ego_traj, wheelbase: float, kappa=None):
    """The path ahead of each state of ``ego_traj`` (..., 5) against which the safety test
    measures a particle: its start ``x0``, ``y0``, heading ``th`` with its cosine and sine, and
    curvature, each (...).

    The path is the circle the ego drives with its current steering angle (curvature
    ``kappa = sin(beta) / l_r``, ``l_r = wheelbase / 2``, ``beta = atan(tan(delta) / 2)``, a
    straight line at ``delta = 0``), or where ``kappa`` (broadcasting like ``ego_traj[..., 0]``)
    is finite, the circle of that curvature: the route lane's, so that the path follows the lane
    rather than a steering angle that overshoots it. A point's arc length ``s`` along it and
    signed lateral offset ``d`` (+ left) are computed by :func:`.kernels.safety_path`; it is
    False beyond the half circle.
    """
    x0, y0, th, delta = (ego_traj[..., i] for i in (0, 1, 2, 4))
    if kappa is not None and np.shape(kappa) == delta.shape:
        # the steering angle's curvature only where the state is off the route (elementwise,
        # so the same values as over every state)
        kap = np.asarray(kappa).astype(np.result_type(delta, 0.5 * wheelbase))
        off = ~np.isfinite(kap)
        if off.any():
            kap[off] = np.sin(np.arctan(0.5 * np.tan(delta[off]))) / (0.5 * wheelbase)
        return x0, y0, th, np.cos(th), np.sin(th), kap
    k_steer = np.sin(np.arctan(0.5 * np.tan(delta))) / (0.5 * wheelbase)
    kappa = k_steer if kappa is None else np.where(np.isfinite(kappa), kappa, k_steer).astype(k_steer.dtype)
    return x0, y0, th, np.cos(th), np.sin(th), kappa


@dataclass(frozen=True)
class EgoPath:
    """The ego's side of the safety test, shared by every vehicle: the path of each of its
    states (M, H) as :func:`_path_circle` gives it, in single precision and contiguous, as
    :func:`.kernels.safety_path` reads it (``x0``, ``y0``, ``th``, ``c``, ``sn``, ``kappa``,
    ``straight`` where ``|kappa| < 1e-9``, the speeds ``ve``), and the box of its positions
    at each step ``lo``, ``hi`` (H, 2) and its top speed ``v_max``, in double precision."""

    x0: np.ndarray
    y0: np.ndarray
    th: np.ndarray
    c: np.ndarray
    sn: np.ndarray
    kappa: np.ndarray
    straight: np.ndarray
    ve: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    v_max: float


def _ego_path(ego_traj, ego_len: float, p: DriverParams, kappa=None, wheelbase=None,
              box=None) -> EgoPath:
    """The :class:`EgoPath` of ego states (M, H, 5); ``kappa`` (M, H) and ``wheelbase`` (m,
    None: ``wheelbase_ratio`` times ``ego_len``) as in :func:`safety_terms`; ``box``: their
    :func:`.kernels.ego_box` where the caller has it."""
    if wheelbase is None:
        wheelbase = p.wheelbase_ratio * ego_len
    lo, hi, v_max = (kernels.ego_box(np.ascontiguousarray(ego_traj, dtype=float)) if box is None
                     else box)
    if (kappa is not None and type(wheelbase) is float and np.ndim(ego_traj) == 3
            and np.shape(kappa) == np.shape(ego_traj)[:2]):
        # the casts in one compiled pass (:func:`.kernels.ego_path`); a Python float wheelbase
        # keeps the steering angle's curvature in single precision, as below
        out, straight, off = kernels.ego_path(np.ascontiguousarray(ego_traj, dtype=float),
                                              np.ascontiguousarray(kappa, dtype=float))
        x0, y0, th, ve, kap = out[0], out[1], out[2], out[3], out[4]
        if len(off):
            delta = out[5].reshape(-1)[:len(off)].copy()  # (a fresh array, as delta[off] was)
            # the steering angle's curvature where the state is off the route, as below
            k_off = np.sin(np.arctan(0.5 * np.tan(delta))) / (0.5 * wheelbase)
            kap.reshape(-1)[off] = k_off
            straight.reshape(-1)[off] = np.abs(k_off) < 1e-9
        # numpy's single-precision cosine and sine (vectorised, not the C library's)
        return EgoPath(x0, y0, th, np.cos(th), np.sin(th), kap, straight, ve, lo, hi, v_max)
    # single precision: half the memory traffic; positions of a net a few km across keep mm
    e32 = np.asarray(ego_traj, dtype=np.float32)
    k = None if kappa is None else np.asarray(kappa, dtype=np.float32)[:, :, None]
    # the path of every ego state, as _path_circle computes it over (M, H, P)
    x0, y0, th, c, sn, kap = (np.ascontiguousarray(a[..., 0]) for a in
                              _path_circle(e32[:, :, None, :], wheelbase, k))
    return EgoPath(x0, y0, th, c, sn, kap, np.abs(kap) < 1e-9, np.ascontiguousarray(e32[:, :, 3]),
                   lo, hi, v_max)


def _particles(traj, m: int, p: DriverParams) -> tuple:
    """The particles ``traj`` (P, H, >= 4) as :func:`.kernels.safety_path` reads them: their
    positions (H, P, 2), headings and speeds (H, P) in single precision and their
    :func:`.kernels.particle_groups` (groups of ``SAFETY_GROUP`` for M >= 8 ego policies, else
    one); then the cosines and sines (H, P) of the headings in double precision
    (:func:`.kernels.safety_rows`)."""
    t32 = np.asarray(traj, dtype=np.float32)
    pts = np.ascontiguousarray(t32[:, :, :2].transpose(1, 0, 2))
    o_speed = np.ascontiguousarray(t32[:, :, 3].T)
    heading = np.ascontiguousarray(t32[:, :, 2].T)
    size = kernels.SAFETY_GROUP if m >= 8 else max(len(t32), 1)
    h64 = heading.astype(float)
    groups = kernels.particle_groups(pts, o_speed, float(_decel_min(p)), size)
    h_cos, h_sin = np.cos(h64), np.sin(h64)
    return pts, heading, o_speed, groups, h_cos, h_sin


def _vehicle_particles(o: Other, step_slice: slice, m: int, p: DriverParams) -> tuple:
    """:func:`_particles` of ``o``'s predictions at the steps ``step_slice``, kept with ``o``:
    a policy search looks at the same particles in every iteration."""
    key = (step_slice.start, step_slice.stop, step_slice.step, m >= 8, _decel_min(p))
    out = o.cache.get(key)
    if out is None:
        # each step's arrays and groups are the step's alone: those of the whole horizon,
        # sliced, are the slice's (computed whole for one group a step, which costs little more)
        whole = (None, None, None) + key[3:]
        full = o.cache.get(whole)
        if full is None and m < 8:
            full = o.cache[whole] = _particles(o.traj, m, p)
        out = o.cache[key] = (_particles(o.traj[:, step_slice], m, p) if full is None
                              else _sliced(full, step_slice))
    return out


def _sliced(parts: tuple, steps: slice) -> tuple:
    """:func:`_particles`'s arrays at the horizon steps ``steps`` (the first axis of each)."""
    cut = (lambda a: np.ascontiguousarray(a[steps]))
    pts, heading, speed, groups, h_cos, h_sin = parts
    return (cut(pts), cut(heading), cut(speed), (groups[0], *map(cut, groups[1:])), cut(h_cos),
            cut(h_sin))


def _near(path: EgoPath, ego_len, ego_wid, o_len, o_wid, groups, p: DriverParams,
          steps: bool = False):
    """False where no particle comes within reach of the box of the ego's states at any step
    (the circle of each step's particles against that box, ``kernels.particle_groups``): the
    distance less the half sizes, the lateral margin, ``safety_min_gap`` and both stopping
    distances (with a relative margin of 1e-4); then no pair has a deficit or a contact.
    ``steps``: the test at each step instead, (H,) bool (:func:`.kernels.near_steps`)."""
    step = groups[3]
    sx, sy, srad, sreach = (step[:, c] for c in (kernels.GRP_X, kernels.GRP_Y,
                                                kernels.GRP_RAD, kernels.GRP_REACH))
    reach = (0.5 * (ego_len + o_len + ego_wid + o_wid) + p.safety_lateral_margin + p.safety_min_gap
             + _stop_distance(path.v_max, p.safety_brake, p.safety_response_time))
    test = kernels.near_steps if steps else kernels.near_box
    return test(path.lo, path.hi, sx, sy, srad, sreach, reach)


def _decel_min(p: DriverParams) -> float:
    """The lowest braking the safety test grants another vehicle (m/s^2)."""
    return min(p.safety_decel_lead, p.safety_decel_crossing, p.safety_decel_oncoming)


def _stop_distance(v: float, decel: float, response: float) -> float:
    return v * response + v * v / (2.0 * decel)


def _safety_values(path: EgoPath, ego_len, ego_wid, o: Other, step_slice: slice,
                   p: DriverParams, contact_only: bool = False):
    """The pairs of :func:`_safety_pairs` of the ego's states and ``o``'s particles at the
    steps ``step_slice`` that may have a deficit or a contact (every other pair has neither):
    ego-state indices ``mi``, ``hi`` into (M, H), particle indices ``j`` and their deficits
    (float32) and contacts (N,), in row-major order; none where the vehicle is out of reach
    (:func:`_near`). ``contact_only``: the pairs in contact alone, and no deficits (None)."""
    parts = _vehicle_particles(o, step_slice, path.x0.shape[0], p)
    if not _near(path, ego_len, ego_wid, o.length, o.width, parts[3], p):
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty, np.zeros(0, dtype=np.float32), np.zeros(0, dtype=bool)
    return _safety_pairs(path, ego_len, ego_wid, parts, o.length, o.width, p, contact_only)


def _safety_sums(path: EgoPath, ego_len, ego_wid, o: Other, step_slice: slice,
                 p: DriverParams, before):
    """The sums of :func:`.kernels.safety_sums` (``u_sum``, ``seen_sum``, each (M, H)) of the
    pairs of :func:`_safety_values`, with ``before`` (M or 1, P) the particles in contact
    before the first step; None where there is nothing to add (no pair, none in contact).
    Where numpy's single-precision cosine is as accurate as :func:`.kernels.safety_rows`
    assumes (:func:`.kernels.cos_tol`), the sums come straight from the pairs, with numpy's
    cosine only for the pairs it does not decide without it (:func:`.kernels.safety_finish`)."""
    weights, scale, half_len, rows_args, finish_args = _safety_args(o, ego_len, ego_wid, p)
    m, h = path.x0.shape
    parts = _vehicle_particles(o, step_slice, m, p)
    near = (_near(path, ego_len, ego_wid, o.length, o.width, parts[3], p, steps=True)
            if kernels.cos_tol() else None)
    if near is not None and near.any():
        pts, o_heading, o_speed, groups, h_cos, h_sin = parts
        u_sum, seen_sum, ri, rk, start, ej, need, s, rel = kernels.safety_rows(
            path.x0, path.y0, path.th, path.c, path.sn, path.kappa, path.straight, pts,
            o_heading, o_speed, groups, path.ve, *rows_args, weights, before, scale, h_cos,
            h_sin, near)
        if len(ri):
            # numpy's single-precision cosine (a vectorised one, not the C library's)
            kernels.safety_finish(u_sum, ri, rk, start, ej, need, s, np.cos(rel), o_speed,
                                  path.ve, weights, half_len, *finish_args, scale)
        return u_sum, seen_sum
    mi, hi, pj, dv, cv = _safety_values(path, ego_len, ego_wid, o, step_slice, p)
    if len(mi) == 0 and not before.any():
        return None
    return kernels.safety_sums(mi, hi, pj, dv, cv, weights, before, scale, m, h)


def _safety_args(o: Other, ego_len, ego_wid, p: DriverParams) -> tuple:
    """The arguments of :func:`.kernels.safety_rows` and :func:`.kernels.safety_finish` that do
    not change in a policy search, as :func:`_safety_sums` computed them, kept with ``o`` (per
    ego size and ``p``, by identity): the weights, ``safety_deficit_scale``, the half length
    (float32), those of ``safety_rows`` from the half length to the decelerations and those of
    ``safety_finish`` from ``safety_min_gap`` to the response time."""
    key = ("safety", ego_len, ego_wid, id(p))
    kept = o.cache.get(key)
    if kept is not None and kept[0] is p:
        return kept[1]
    half_len = np.float32(0.5 * (ego_len + o.length))
    half_wid = 0.5 * (ego_wid + o.width)
    decel = (float(p.safety_decel_lead), float(p.safety_decel_oncoming),
             float(p.safety_decel_crossing))
    out = (np.ascontiguousarray(o.weights, dtype=float), float(p.safety_deficit_scale),
           half_len,
           (half_len, np.float32(half_wid), np.float32(half_wid + p.safety_lateral_margin),
            float(p.safety_min_gap), float(_decel_min(p)), float(p.safety_brake),
            float(p.safety_response_time), *decel),
           (float(p.safety_min_gap), *decel, float(p.safety_brake),
            float(p.safety_response_time)))
    o.cache[key] = (p, out)
    return out


def _touched(ego_traj, ego: EgoModel, others: list[Other], params: DriverParams) -> list:
    """Per vehicle the (1, P) mask of the particles that the ego's states (1, h, 5) touch at
    some step of the safety test (:func:`_safety_pairs`) (``ego_traj`` at the first h predicted steps),
    from the pairs in contact alone."""
    h = ego_traj.shape[1]
    path = _ego_path(ego_traj, ego.length, params, wheelbase=ego.wheelbase) if others else None
    out = []
    for o in others:
        j = _safety_values(path, ego.length, ego.width, o, slice(0, h), params,
                           contact_only=True)[2]
        mask = np.zeros((1, o.traj.shape[0]), dtype=bool)
        mask[0, j] = True
        out.append(mask)
    return out


def _safety_pairs(path: EgoPath, ego_len, ego_wid, parts, o_len, o_wid, p: DriverParams,
                  contact_only: bool = False):
    """The safety preference's test at every predicted step: the deficits (m) and contacts of
    the pairs that may have either (:func:`.kernels.safety_path`): ego-state indices ``mi``,
    ``hi``, particle indices ``j`` and their deficits (float32) and contacts (N,), in row-major
    order; every other pair has neither. ``parts``: the particles' :func:`_particles`.
    ``contact_only``: the pairs in contact alone, and no deficits (None).

    ``path``: the ego's predicted states (M, H); ``parts``: one vehicle's predicted particles
    (P, H). For a particle in the ego's path (:func:`_path_circle`; lateral offset
    within the half widths plus ``safety_lateral_margin``, not behind the ego), the ego holds its
    speed ``v_e`` for ``safety_response_time`` ``t_r`` and then brakes at ``safety_brake`` ``b``,
    while the particle, with speed ``v_o`` along the path (negative when it comes towards the
    ego), brakes at ``a = |a_OV,min|``: ``safety_decel_lead`` when it heads the ego's way
    (within 60°), ``safety_decel_oncoming`` when it heads against it, ``safety_decel_crossing``
    otherwise. ``deficit = max(0, safety_min_gap - min_t gap(t))``: 0 where the ego could still
    stop with the minimum gap left, or out of the path.

    The gap is piecewise quadratic in t and its minimum is exact: at t = 0, at the end (both
    stopped: ``gap0 + sign(v_o) v_o^2 / (2a) - v_e t_r - v_e^2 / (2b)``), or, when ``v_o > 0``
    and ``b > a``, where the speeds become equal with both braking,
    ``t2 = (v_e + b t_r - v_o) / (b - a)``. ``contact`` (M, H, P): in the path without the
    margin and with a gap ≤ 0 (touching). Computed in single precision, each value the one the
    numpy form over every pair gives (``tests/slow_reference.py``).
    """
    pts, o_heading, o_speed, groups = parts[:4]
    half_len = np.float32(0.5 * (ego_len + o_len))
    half_wid = 0.5 * (ego_wid + o_wid)
    mi, hi, j, s, rel, cv = kernels.safety_path(
        path.x0, path.y0, path.th, path.c, path.sn, path.kappa, path.straight, pts, o_heading,
        o_speed, groups, path.ve, half_len, np.float32(half_wid),
        np.float32(half_wid + p.safety_lateral_margin), float(p.safety_min_gap),
        float(_decel_min(p)), float(p.safety_brake), float(p.safety_response_time),
        contact_only)
    if contact_only:
        return mi, hi, j, None, cv
    # numpy's single-precision cosine (a vectorised one, not the C library's)
    dv = kernels.gap_deficits(hi, j, mi, s, np.cos(rel), o_speed, path.ve, half_len,
                              float(p.safety_min_gap), float(p.safety_decel_lead),
                              float(p.safety_decel_oncoming), float(p.safety_decel_crossing),
                              float(p.safety_brake), float(p.safety_response_time))
    return mi, hi, j, dv, cv


def safety_terms(ego_traj, ego_len: float, ego_wid: float, v_des: float, others: list[Other],
                 params: DriverParams, step_slice=slice(None), collided=None, kappa=None,
                 wheelbase=None, actions=None, box=None, args=None) -> np.ndarray:
    """Safety part of ``g_prag`` (M, H).

    ``g_safety * sum_i w_i u_i`` over every vehicle's particles, with
    ``u = min(1, deficit / safety_deficit_scale)`` (:func:`_safety_pairs`) and ``u = 1`` from a
    particle's first contact on: a collision does not end the violation. A collision also ends
    the trip: with ``q`` the probability that the ego has been in contact with some particle by
    step tau, the step's speed residual counts as a standstill's with probability ``q``, i.e.
    ``q * (speed_term(0) - speed_term(v))`` is added; a predicted crash does not drive on
    through the other vehicle at ``v_des``. With ``actions`` (M, h, 2), the actions leading to
    the states, their comfort residuals (:func:`action_terms`) count only in the futures
    without a contact: with ``q_H`` the probability of a contact by the horizon's last step,
    ``q_H * (g_accel + g_steer)`` is subtracted at every step, so that when a crash is
    predicted, braking that lowers the impact speed is not charged for.

    ``ego_traj`` (M, h, 5) holds the horizon steps ``step_slice`` of the predictions;
    ``collided``: per vehicle (M, P) or (1, P) masks of particles already in contact before its
    first step; ``kappa`` (M, h): the route lane's curvature at each state, NaN off the route
    (:func:`_path_circle`); ``wheelbase`` (m; None: ``wheelbase_ratio`` times ``ego_len``) gives
    the path's curvature where ``kappa`` is not finite; ``box``: the
    :func:`.kernels.ego_box` of ``ego_traj``, ``args`` the ego's :class:`_KernelArgs` with
    ``params``, where the caller has them.
    """
    m, h = ego_traj.shape[:2]
    g = np.zeros((m, h))
    free = np.empty((m, h))  # probability of no contact so far
    free.fill(1.0)
    free0 = np.empty((m, 1))  # probability of no contact before the first step
    free0.fill(1.0)
    path = _ego_path(ego_traj, ego_len, params, kappa, wheelbase, box) if others else None
    for j, o in enumerate(others):
        before = (_none_collided(o) if collided is None
                  else np.ascontiguousarray(collided[j], dtype=bool))
        sums = _safety_sums(path, ego_len, ego_wid, o, step_slice, params, before)
        if sums is None:
            continue  # no deficit, no contact: nothing to add
        u_sum, seen_sum = sums
        kernels.safety_add(g, free, u_sum, seen_sum, float(params.g_safety))
        if collided is not None or not _finite_weights(o):
            # (with none collided and finite weights, a product of ones)
            free0 = free0 * (1.0 - np.minimum(before @ o.weights, 1.0))[:, None]
    # the standstill, and the actions' comfort residuals (action_terms) once the trip has ended
    p = params
    comfort = (args.comfort if args is not None else
               (2 * p.pref_sigma_speed ** 2, float(p.pref_speed_quadratic_max),
                2 * p.pref_sigma_accel ** 2, float(p.pref_accel_quadratic_max),
                2 * p.pref_sigma_steer_rate ** 2, float(p.pref_steer_rate_quadratic_max)))
    kernels.safety_end(g, free, np.ascontiguousarray(free0, dtype=float),
                       np.ascontiguousarray(ego_traj, dtype=float),
                       np.zeros((0, h, 2)) if actions is None
                       else np.ascontiguousarray(actions, dtype=float),
                       float(v_des), *comfort)
    return g


def _none_collided(o: Other) -> np.ndarray:
    """The (1, P) mask of no particle of ``o`` in contact (read only), kept with ``o``."""
    out = o.cache.get("none collided")
    if out is None:
        out = o.cache["none collided"] = np.zeros((1, len(o.weights)), dtype=bool)
    return out


def _finite_weights(o: Other) -> bool:
    """Whether every weight of ``o`` is finite, kept with ``o``: then a mask of no particle
    times the weights is 0 (a NaN or infinite weight would make it NaN)."""
    out = o.cache.get("finite weights")
    if out is None:
        out = o.cache["finite weights"] = bool(np.isfinite(o.weights).all())
    return out


def epistemic_value(others: list[Other], params: DriverParams, obs_var: np.ndarray) -> np.ndarray:
    """``g_epist`` (H,) summed over the other vehicles, with the Gaussian observation model.

    Closed form from a moment-matched Gaussian of the predicted observations:
    ``1/2 ln det(Sigma_q + Sigma_obs) - 1/2 ln det(Sigma_obs)`` with ``Sigma_obs = diag(obs_var)``.
    It does not depend on the ego's policy (the looming model's does:
    :func:`policy_epistemic_value`).
    """
    if not others:
        return np.zeros(params.horizon)
    out = np.zeros(others[0].traj.shape[1])
    ld_obs = np.sum(np.log(obs_var))
    for o in others:
        x = o.traj[..., :4].transpose(1, 0, 2)  # (H, P, 4)
        w = o.weights
        mu = np.einsum("p,hpd->hd", w, x)
        d = x - mu[:, None]
        d[..., 2] = wrap_angle(d[..., 2])
        cov = np.einsum("p,hpd,hpe->hde", w, d, d) + np.diag(obs_var)[None]
        out += 0.5 * (np.linalg.slogdet(cov)[1] - ld_obs)
    return out


def evaluate(ego_state, policies, ego: EgoModel, others: list[Other], g_epist, params: DriverParams
             ) -> Evaluation:
    """Roll the ego out under ``policies`` (M, H, 2), their accelerations executed through the
    motor limits from ``ego.pedals``, and score them."""
    # (M, H, 2), (M, H, 5) and the box of the states
    policies, traj, box = _executed_rollout(ego_state, policies, ego, params)
    g_ego, kappa = _ego_terms(ego, traj, policies, params)
    g_coll, hits = collision_terms(traj, ego.length, ego.width, others, params)
    kappa = kappa if others else None
    g_safe = safety_terms(traj, ego.length, ego.width, ego.v_des, others, params, kappa=kappa,
                          wheelbase=ego.wheelbase, actions=policies, box=box,
                          args=_kernel_args(ego, params))
    g_epist = policy_epistemic_value(traj, others, g_epist, params)
    # g_prag = g_ego + g_coll + g_safe, each 0 once arrived(), and the efe, compiled
    reached = (_NO_STEPS if ego.route_end is None
               else np.ascontiguousarray(ego.route_end.reached(traj, ego.length)))
    g_prag, efe = kernels.evaluation_sums(g_ego, g_coll, g_safe, reached, g_epist,
                                          float(params.epistemic_weight))
    return Evaluation(g_prag, g_coll, efe, traj, hits, g_safe, policies, g_epist)


#: no step reaches the route's end (:func:`.kernels.evaluation_sums`)
_NO_STEPS = np.zeros((0, 0), dtype=bool)


def arrived(ego: EgoModel, traj) -> np.ndarray | None:
    """(M, H) True from the step on which the ego's predicted states ``traj`` (M, H, 5) reach the
    end of its route (:meth:`.RouteEnd.reached`), where SUMO lets it arrive and its trip ends:
    no preference counts there any more (``docs/model.md``, The end of the route). None when
    the route's end is out of reach."""
    if ego.route_end is None:
        return None
    return np.logical_or.accumulate(ego.route_end.reached(traj, ego.length), axis=1)


def policy_epistemic_value(ego_traj, others: list[Other], g_epist, params: DriverParams) -> np.ndarray:
    """``g_epist`` (M, h) of the ego's predicted states ``ego_traj`` (M, h, 5): with the Gaussian
    observation model the policy-independent ``g_epist`` (h,) of :func:`epistemic_value` for
    every policy; with ``observation_model = "looming"`` the information gain of the looming
    observations expected from each policy's states (:func:`.looming.epistemic_value`)."""
    m, h = ego_traj.shape[:2]
    if params.observation_model == "looming" and others and params.epistemic_weight > 0:
        return looming.epistemic_value(ego_traj, others, params)
    if type(g_epist) is not np.ndarray or g_epist.dtype != float:
        return np.broadcast_to(np.asarray(g_epist, float)[:h], (m, h))
    # a policy search asks for the same view (of g_epist's memory) in every iteration
    kept = _EPIST_VIEW[0]
    if kept is None or kept[0] is not g_epist or kept[1] != (m, h):
        kept = _EPIST_VIEW[0] = (g_epist, (m, h), np.broadcast_to(g_epist[:h], (m, h)))
    return kept[2]


#: the last view of :func:`policy_epistemic_value`: the ``g_epist`` it views, (M, h), the view
_EPIST_VIEW: list = [None]


def _executed_rollout(ego_state, policies, ego: EgoModel, params: DriverParams):
    """:func:`executed` ``policies`` (M, H, 2), the states (M, H, 5) they reach from
    ``ego_state`` (5,) (:func:`.kinematics.rollout`) and their :func:`.kernels.ego_box`; in
    one compiled call (:func:`.kernels.executed_rollout`) for one start state and a wheelbase."""
    state = np.asarray(ego_state, dtype=float)
    pol = np.asarray(policies, dtype=float)
    args = _kernel_args(ego, params).rollout  # None: a wheelbase per state
    if state.shape == (5,) and pol.ndim == 3 and args is not None:
        done, traj, lo, hi, v_max = kernels.executed_rollout(state, np.ascontiguousarray(pol),
                                                             *args)
        return done, traj, (lo, hi, v_max)
    done = executed(pol, ego, params)
    traj = rollout(state, done[..., 0], done[..., 1], params.dt, ego.wheelbase, EGO_LIMITS)
    return done, traj, kernels.ego_box(np.ascontiguousarray(traj, dtype=float))


def executed(policies, ego: EgoModel, params: DriverParams) -> np.ndarray:
    """``policies`` (..., H, 2) with their accelerations as the driver's foot executes them from
    the pedal state ``ego.pedals`` (:func:`.motor.apply`); the steering rates unchanged."""
    out = np.array(policies, dtype=float, copy=True)
    out[..., 0] = motor.apply(ego.pedals, out[..., 0], params)
    return out


def interpolation_matrix(horizon: int, knots: int) -> np.ndarray:
    """(H, K) linear interpolation from K evenly spaced knots to H steps."""
    if knots == 1:
        return np.ones((horizon, 1))
    t = np.arange(horizon)
    kt = np.linspace(0, horizon - 1, knots)
    return np.clip(1.0 - np.abs(t[:, None] - kt[None]) / (kt[1] - kt[0]), 0.0, None)


def clip_policy(p):
    out = np.array(p, dtype=float, copy=True)
    out[..., 0] = np.clip(out[..., 0], -LIMITS.accel, LIMITS.accel)
    out[..., 1] = np.clip(out[..., 1], -LIMITS.steer_rate, LIMITS.steer_rate)
    return out


def cem_replan(ego_state, reference, ego: EgoModel, others: list[Other], g_epist,
               params: DriverParams, rng: np.random.Generator, iterations: int):
    """Cross-entropy search over whole policies around ``reference`` (H, 2).

    Candidates are ``base + W z`` with ``z`` (K, 2) knot offsets drawn from a Gaussian whose
    mean starts at 0; ``base`` is the best of the anchors, all candidates themselves: the
    reference, :func:`route_following` at its own speed gain and at the
    :func:`preferred_speed_gain` and along the lanes that lead on (:func:`_leading_on`), the
    two :func:`swerves` and, with other vehicles
    perceived, braking along the route at each of ``BRAKE_ANCHORS``. The standard
    deviations start at ``cem_std_accel``, ``cem_std_steer_rate``; each iteration refits it to the
    ``cem_elites`` lowest-G samples. Returns the best policy seen (H, 2) and its G.
    """
    h, k = params.horizon, params.cem_knots
    W = interpolation_matrix(h, k)
    # anchor the search at the best of the reference, policies that follow the route (one
    # approaching v_des as the preferences would, one along the lanes that lead on where a
    # lane near the ego does not), two swerves and braking along the route
    # (gently, comfortably, hard): offsets of a few knots around a straight reference rarely
    # find a 90° turn, an evasive swerve, a gentle change of speed or a stop behind a car, and
    # when every candidate collides, hard braking gives the lowest impact speed
    specs = ([(SPEED_GAIN, 0.0, None), (preferred_speed_gain(params), 0.0, None)]
             + ([(SPEED_GAIN, 0.0, b) for b in BRAKE_ANCHORS] if others else [])
             + [(SPEED_GAIN, o, None) for o in swerves(ego, params) + holds(ego_state, ego, params)])
    anchors = [reference[None], route_following_many(ego_state, ego, params, specs)]
    leading = _leading_on(ego)
    if leading is not None:  # a lane change onto the lanes that lead on along the route
        anchors.append(route_following_many(ego_state, leading, params, specs[:1]))
    anchors = np.concatenate(anchors)
    ev0 = evaluate(ego_state, anchors, ego, others, g_epist, params)
    base = int(np.argmin(ev0.efe))
    best, best_g = anchors[base], float(ev0.efe[base])
    reference = anchors[base]
    sd = np.tile([params.cem_std_accel, params.cem_std_steer_rate], (k, 1))

    def score(z):
        # clip_policy(reference[None] + np.einsum("hk,mkc->mhc", W, z)), compiled
        pol = kernels.knot_policies(np.ascontiguousarray(reference, dtype=float), W,
                                    np.ascontiguousarray(z, dtype=float), float(LIMITS.accel),
                                    float(LIMITS.steer_rate))
        return pol, evaluate(ego_state, pol, ego, others, g_epist, params).efe

    return cem_search(score, np.zeros((k, 2)), sd, REPLAN_STD_FLOOR * sd, iterations, params, rng,
                      first=np.zeros((k, 2)), best=best, best_g=best_g)


def cem_search(score, mu, sd, floor, iterations: int, params: DriverParams,
               rng: np.random.Generator, clip=None, first=None, best=None, best_g=np.inf):
    """The cross-entropy loop shared by :func:`cem_replan` and :func:`extend_reference`.

    Each of ``iterations`` draws ``cem_samples`` samples ``z ~ N(mu, sd^2)`` (``mu``, ``sd`` of
    one sample's shape), passed through ``clip`` if given; in the first iteration sample 0 is
    ``first`` (always a candidate). ``score(z)`` returns ``(candidates, G)`` with ``G`` (S,), lower
    is better; the ``cem_elites`` lowest-G samples refit ``mu`` and ``sd``, ``sd`` never below
    ``floor``. Returns the best candidate seen and its G, starting from ``best``, ``best_g`` (a
    tie keeps the earlier one).
    """
    shape = np.shape(mu)
    if shape:  # the refit's floor as :func:`.kernels.cem_refit` reads it
        floor_flat = np.ascontiguousarray(np.broadcast_to(floor, shape), dtype=float).reshape(-1)
    for it in range(iterations):
        z = mu + sd * rng.standard_normal((params.cem_samples,) + shape)
        if clip is not None:
            z = clip(z)
        if it == 0 and first is not None:
            z[0] = first
        cand, g = score(z)
        if not shape:
            order = np.argsort(g, kind="stable")
            if g[order[0]] < best_g:
                best_g, best = float(g[order[0]]), cand[order[0]]
            el = z[order[: params.cem_elites]]
            mu = el.mean(axis=0)
            sd = np.maximum(el.std(axis=0), floor)
            continue
        # the same in one compiled call (numpy's sums along a slow axis, in sample order)
        top, mu, sd = kernels.cem_refit(
            np.ascontiguousarray(z, dtype=float).reshape(len(z), -1),
            np.ascontiguousarray(g, dtype=float), int(params.cem_elites), floor_flat)
        if g[top] < best_g:
            best_g, best = float(g[top]), cand[top]
        mu, sd = mu.reshape(shape), sd.reshape(shape)
    return best, best_g


def _leading_on(ego: EgoModel) -> EgoModel | None:
    """``ego`` with only the route segments of lanes that lead on along the route, where some
    near it do not (:attr:`EgoModel.off_route`); None where all do, or none does."""
    if ego.off_route is None or len(ego.route_segs) == 0:
        return None
    off = ego.off_route[ego.road.seg_lane[ego.route_segs]]
    if not off.any() or off.all():
        return None
    return replace(ego, route_segs=ego.route_segs[~off])


def preferred_speed_gain(params: DriverParams) -> float:
    """The rate (1/s) at which the speed and acceleration preferences alone would close a speed
    error: for the cost rate ``e^2 / (2 sigma_v^2) + a^2 / (2 sigma_a^2)`` with ``de/dt = -a`` the
    optimal control is ``a = (sigma_a / sigma_v) e`` (a scalar LQR). With the paper's
    ``sigma_a = 0.1``, ``sigma_v = 0.5`` it is 0.2 /s: a gentle approach to a new speed limit,
    which the search, sampling knots at ``cem_std_accel``, does not find by itself."""
    return params.pref_sigma_accel / params.pref_sigma_speed


#: the route-following policy closes a steering-angle error in about this time (s)
STEER_TIME = 0.4
#: natural frequency of its heading and lateral-offset correction (rad/s)
TRACK_FREQ = 1.0


#: the braking anchors of a replan (m/s^2): gentle, comfortable, and the actuation limit, which
#: gives the lowest impact speed when every candidate collides
BRAKE_ANCHORS = (1.0, 3.0, LIMITS.accel)
#: the route-following policy relaxes its speed to the target at this rate (1/s)
SPEED_GAIN = 0.5


def route_following(ego_state, ego: EgoModel, params: DriverParams, gain: float = SPEED_GAIN,
                    offset=0.0, brake: float | None = None) -> np.ndarray:
    """A policy (H, 2) that tracks the route's lanes at the desired speed.

    At each predicted step the reference is the nearest point of the route's lane centrelines
    (sampled every half metre) aligned with the ego within 60°. The desired yaw rate is the
    path's (``v kappa``, with the curvature where the ego will be after ``STEER_TIME``) plus a critically damped correction of the heading error ``psi`` and the
    lateral offset ``e`` at ``TRACK_FREQ``; the steering angle that gives it is approached within
    ``STEER_TIME``, and the speed relaxes to ``v_des`` at ``gain`` (1/s), with |a| ≤ 1 m/s²,
    or, before a curve sharper than ``v_des`` allows (the sharpest route curve ahead within the
    distance needed to slow down to it at ``CURVE_DECEL``, plus 1 s and 5 m), to the curve's
    comfortable speed, braking at up to ``CURVE_DECEL``.
    ``offset`` (m, + to the left; a scalar or one value per step) shifts the tracked line
    sideways: an evasive swerve that returns to the lane. ``brake`` (m/s², > 0): brake at this
    rate until stopped instead of relaxing to ``v_des``. Without route lanes nearby the policy
    steers straight.
    """
    return route_following_many(ego_state, ego, params, [(gain, offset, brake)])[0]


def route_following_many(ego_state, ego: EgoModel, params: DriverParams, specs) -> np.ndarray:
    """:func:`route_following` policies (A, H, 2) for ``specs``, A tuples ``(gain, offset,
    brake)``, stepped together: every numpy call of a horizon step serves them all, elementwise,
    so each policy is the one :func:`route_following` computes alone."""
    h, dt = params.horizon, params.dt
    n = len(specs)
    gain = np.array([float(g) for g, _, _ in specs])
    offset = np.stack([np.broadcast_to(np.asarray(o, float), (h,)) for _, o, _ in specs])
    brake = np.array([np.nan if b is None else float(b) for _, _, b in specs])
    braking = np.isfinite(brake)
    out = np.zeros((n, h, 2))
    segs = ego.route_segs
    if len(segs) == 0:
        for i in np.nonzero(braking)[0]:
            v = float(ego_state[3]) - brake[i] * dt * np.arange(h)
            out[i, :, 0] = np.where(v > 0, -np.minimum(brake[i], np.maximum(v, 0) / dt), 0.0)
        return out
    pts, heading, kappa, dirs, blocks = _route_track(ego)
    l_r = 0.5 * ego.wheelbase
    # every step of every policy in one compiled call
    return kernels.route_following(
        np.ascontiguousarray(ego_state, dtype=float), np.ascontiguousarray(pts),
        np.ascontiguousarray(dirs), np.ascontiguousarray(heading, dtype=float),
        np.ascontiguousarray(kappa, dtype=float), blocks, kernels.ROUTE_BLOCK, gain,
        np.ascontiguousarray(offset),
        brake, h, float(dt), float(l_r), float(ego.v_des),
        float(params.comfort_lateral_accel), STEER_TIME, TRACK_FREQ, COS_ALIGNED,
        CURVE_DECEL, EGO_LIMITS.accel, EGO_LIMITS.steer_rate, EGO_LIMITS.steer,
        EGO_LIMITS.lateral_accel)


#: the route-following policy slows down for a curve at up to this rate (m/s^2)
CURVE_DECEL = 2.0


def swerves(ego: EgoModel, params: DriverParams) -> list[np.ndarray]:
    """Offset profiles (H,) of two evasive swerves, one lane width to the left and to the right
    for the first half of the horizon, then back: seeds for the policy search, which would not
    find a swerve by perturbing a lane-keeping policy before the collision is certain."""
    h = params.horizon
    width = float(np.median(ego.road.lane_width)) if len(ego.road.lane_width) else 3.5
    profile = np.where(np.arange(h) < h // 2, 1.0, 0.0)
    return [width * profile, -width * profile]


#: the durations (s) for which the :func:`holds` anchors keep the ego's lateral offset
HOLD_TIMES = (1.0, 2.0, 3.0)
#: ... from this offset (m) from the route's lane centre on
HOLD_MIN_OFFSET = 0.5


def route_offset(ego_state, ego: EgoModel) -> float:
    """The ego's lateral offset (m, + to the left) from the route's lane centreline, as
    :func:`route_following` measures it (the nearest route sample aligned with the ego); 0
    without route lanes nearby or none aligned."""
    if len(ego.route_segs) == 0:
        return 0.0
    pts, heading, kappa, dirs, blocks = _route_track(ego)
    s = np.asarray(ego_state, float)[None]
    c, sn = np.cos(s[:, 2]), np.sin(s[:, 2])
    j = kernels.route_lookup(pts, dirs, kappa, blocks, kernels.ROUTE_BLOCK, s, c, sn, s[:, 0],
                             s[:, 1], COS_ALIGNED, CURVE_DECEL)[0][0]
    if j < 0:
        return 0.0
    rel = s[0, :2] - pts[j]
    return float(-dirs[j, 1] * rel[0] + dirs[j, 0] * rel[1])


def holds(ego_state, ego: EgoModel, params: DriverParams) -> list[np.ndarray]:
    """Offset profiles (H,) that keep the ego's present lateral offset from its route lane
    (:func:`route_offset`) for each of ``HOLD_TIMES``, then return to the lane; none where the
    ego is within ``HOLD_MIN_OFFSET`` of the lane centre. Seeds for the policy search: half-way
    through a swerve, the route-following anchors pull back into the lane at once and the
    :func:`swerves` go a full lane width out, while what clears an obstacle alongside is often
    to stay where the ego is until it has passed (``docs/model.md``, Policy search and surprise)."""
    e0 = route_offset(ego_state, ego)
    if abs(e0) < HOLD_MIN_OFFSET:
        return []
    k = np.arange(params.horizon)
    return [np.where(k < round(t / params.dt), e0, 0.0) for t in HOLD_TIMES]


def _route_track(ego: EgoModel):
    """:func:`_route_samples` of ``ego.route_segs`` (points, headings, curvatures), the
    headings' unit vectors (N, 2) and the samples' :func:`.kernels.route_blocks`, kept with
    ``ego``: a replan's :func:`route_offset` and its anchors track the same samples."""
    out = ego.route_track.get("track")
    if out is None:
        pts, heading, kappa = _route_samples(ego.road, ego.route_segs)
        pts = np.ascontiguousarray(pts, dtype=float)
        kappa = np.ascontiguousarray(kappa, dtype=float)
        dirs = np.ascontiguousarray(np.stack([np.cos(heading), np.sin(heading)], axis=1))
        out = ego.route_track["track"] = (pts, heading, kappa, dirs,
                                          kernels.route_blocks(pts, kappa, kernels.ROUTE_BLOCK))
    return out


def _route_samples(road: Road, segs: np.ndarray):
    """Points (N, 2) every half metre along ``segs``, their heading (N,) and the curvature (N,)
    of their lane there (:func:`segment_curvature`). On a bend the points lie on the arcs of
    :func:`segment_arc` and the heading turns along them, so that a tracking policy does not see
    the polyline's corners."""
    n = np.maximum(np.ceil(2.0 * road.seg_len[segs]).astype(int), 1)
    t = np.concatenate([np.arange(k) / k for k in n])
    idx = np.repeat(segs, n)
    start, arc = (np.repeat(a, n) for a in segment_arc(road, segs))
    length = road.seg_len[idx]
    u = t * length
    d = road.seg_dir[idx]
    sag = -0.5 * arc * u * (length - u)  # the arc of a left bend lies right of its chord
    pts = road.seg_a[idx] + u[:, None] * d + sag[:, None] * np.stack([-d[:, 1], d[:, 0]], axis=1)
    return pts, start + arc * u, np.repeat(segment_curvature(road, segs), n)


def _last_step(o: Other, h: int) -> Other:
    return Other(o.id, o.traj[:, h - 1:h], o.weights, o.length, o.width)


def _tail(ego_state, previous, ego: EgoModel, others: list[Other], params: DriverParams,
          speed_weight: float = 1.0):
    """What scores a new last action of ``previous`` (H, 2) shifted by one step: the prefix
    (H-1, 2), the state it reaches (5,) and ``score(cand)`` for candidate last actions (M, 2),
    returning ``(cand, G)`` with the final step's ego terms (the speed term times
    ``speed_weight``), the collisions of particles that did not collide earlier, the safety
    term and, with looming perception, the epistemic value, which ranks whole policies that
    differ in their last action alone. The prefix and the candidates are executed through the
    motor limits (:func:`executed`; the candidates from the pedal state the prefix leaves)."""
    h = params.horizon
    prefix = previous[1:]
    done = executed(prefix, ego, params)
    pedals = motor.after(ego.pedals, prefix[:, 0], params)
    pre_traj = rollout(ego_state, done[:, 0], done[:, 1], params.dt, ego.wheelbase,
                       EGO_LIMITS)  # (H-1, 5)
    _, hits = collision_terms(pre_traj[None], ego.length, ego.width, others, params,
                              step_slice=slice(0, h - 1))
    touched = _touched(pre_traj[None], ego, others, params)
    last = pre_traj[-1]
    ended = arrived(ego, pre_traj[None])
    over = ended is not None and bool(ended[0, -1])  # the trip ends within the prefix

    def score(cand):
        act = cand.copy()
        act[:, 0] = motor.apply(pedals, cand[:, :1], params)[:, 0]
        s = bicycle_step(last[None], act[:, 0], act[:, 1], params.dt, ego.wheelbase,
                         EGO_LIMITS)  # (M, 5)
        g = ego_terms(ego, s, act, params, speed_weight=speed_weight)
        gc, _ = collision_terms(s[:, None], ego.length, ego.width, others, params,
                                step_slice=slice(h - 1, h), already=hits)
        gs = safety_terms(s[:, None], ego.length, ego.width, ego.v_des, others, params,
                          step_slice=slice(h - 1, h), collided=touched, wheelbase=ego.wheelbase,
                          actions=act[:, None])
        ge = policy_epistemic_value(s[:, None], [_last_step(o, h) for o in others], np.zeros(1), params)
        g_prag = g + gc[:, 0] + gs[:, 0]
        if ego.route_end is not None:
            g_prag = np.where(over | ego.route_end.reached(s, ego.length), 0.0, g_prag)
        return cand, -(g_prag + params.epistemic_weight * ge[:, 0])

    score.pedals = pedals  # the pedal state the prefix leaves (motor.py)
    return prefix, last, score


def relax_reference(ego_state, previous, ego: EgoModel, others: list[Other], params: DriverParams
                    ) -> np.ndarray:
    """The reference policy of this step: ``previous`` (H, 2) without its executed first action,
    plus the better of two last actions, both holding the steering angle: zero, or one that
    closes the speed error at the end of the horizon as :func:`route_following` does (at
    ``SPEED_GAIN``, |a| <= 1 m/s^2), towards ``v_des`` or the comfortable speed of the route's
    curve there (:func:`curve_speed`). They are ranked on the final step (:func:`_tail`) with the
    speed error's cost-to-go: closed at ``SPEED_GAIN`` ``k`` after the horizon, an error ``e``
    costs ``(1/(2 sigma_v^2) + k^2/(2 sigma_a^2)) e^2 / (2 k dt)`` more, which the speed term
    counts by a weight of ``1 + (1 + k^2 sigma_v^2 / sigma_a^2) / (2 k dt)``. So on a free road
    the speed error closes, and before an obstacle the safety term keeps the zero action. A zero
    last action alone left a speed error to the next replan, which a quiet road never brings."""
    k, sv, sa = SPEED_GAIN, params.pref_sigma_speed, params.pref_sigma_accel
    weight = 1.0 + (1.0 + (k * sv / sa) ** 2) / (2.0 * k * params.dt)
    prefix, last, score = _tail(ego_state, previous, ego, others, params, speed_weight=weight)
    kappa = lane_term(ego, last[None], params)[1]
    target = min(ego.v_des, float(curve_speed(np.nan_to_num(kappa), params)[0]))
    accel = float(np.clip(k * (target - last[3]), -1.0, 1.0))
    # on the brake, with the speed error asking for more braking, the zero action would mean
    # the accelerator and the pedal-transition hold (motor.py): braking and the hold then
    # alternated from step to step, and the speed error closed at half the rate
    braking = score.pedals.side < 0 and accel < params.pedal_hold_accel
    cand, g = score(np.array([[accel, 0.0]] if braking else [[accel, 0.0], [0.0, 0.0]]))
    return np.vstack([prefix, cand[int(np.argmin(g))][None]])


def extend_reference(ego_state, previous, ego: EgoModel, others: list[Other], params: DriverParams,
                     rng: np.random.Generator):
    """The reference policy of this step: ``previous`` (H, 2) without its executed first action,
    plus one new last action chosen by a cross-entropy search.

    Only the last step depends on the new action, so the first H-1 steps are rolled out once and
    the candidates are scored on the final step alone (:func:`_tail`: its ego terms and the
    collisions of particles that did not collide earlier), which gives the same ranking as
    scoring whole policies. The search starts at the previous last action; the repeated last
    action is always a candidate.
    """
    prefix, _, score = _tail(ego_state, previous, ego, others, params)
    sd = np.array([params.cem_std_accel, params.cem_std_steer_rate])
    best, _ = cem_search(score, previous[-1].copy(), sd, EXTEND_STD_FLOOR * sd,
                         params.cem_iterations, params, rng, clip=clip_policy, first=previous[-1],
                         best=previous[-1].copy())
    return np.vstack([prefix, best[None]])
