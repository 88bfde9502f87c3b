"""What a policy's value depends on, shared by every term of the expected free energy: the ego
(:class:`EgoModel`: its size, desired speed, route and the pedal state its policies start from)
and each other vehicle's predictions (:class:`Other`).

Array axes: ``M`` candidate policies, ``H`` horizon steps, ``P`` particles.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import motor
from .params import DriverParams
from .road import Road, RouteEnd
from .rules import StopLine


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
    #: the scalar arguments of a policy evaluation's kernels (``preferences._kernel_args``),
    #: under the key ``"args"`` with the ``params`` they were computed from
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
