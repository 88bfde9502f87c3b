"""The lead-braking strategy of a run (``collision_avoidance.strategy``) on hand-built traces of
each kind."""
import math

import numpy as np
import pandas as pd
import pytest

from aif_controller.experiments.papers import collision_avoidance as ca

DT = 0.2
T = np.round(np.arange(0.0, 8.0 + 1e-9, DT), 10)
LANE_Y = -1.825  # the ego's lane centre on the lead-braking net (docs/scenarios.md)


def trace(lateral=None, accel=None, delta=None, ego_ahead=False, heading=None, collision_at=None,
          rotate=0.0):
    """A lead-braking trace at 15 m/s: the lead 20 m ahead in the ego's lane brakes at 6 m/s^2
    after 0.8 s; ``lateral`` (m, + left of the lane centre), ``accel`` (m/s^2, integrated into
    the ego's speed and position), ``delta`` (rad) and ``heading`` (rad, relative to the road)
    are the ego's per row (functions of time); ``ego_ahead``: it drives past the lead. The
    whole scene is turned by ``rotate`` (rad) about the origin."""
    n = len(T)
    lat = np.array([lateral(t) for t in T]) if lateral else np.zeros(n)
    acc = np.array([accel(t) for t in T]) if accel else np.zeros(n)
    dl = np.array([delta(t) for t in T]) if delta else np.zeros(n)
    hd = np.array([heading(t) for t in T]) if heading else np.zeros(n)
    lead_v = np.where(T <= 0.8, 15.0, np.maximum(15.0 - 6.0 * (T - 0.8), 0.0))
    lead_x = 20.0 + np.concatenate([[0.0], np.cumsum(0.5 * (lead_v[1:] + lead_v[:-1]) * DT)])
    ego_v = np.maximum(15.0 + np.concatenate([[0.0], np.cumsum(acc[:-1] * DT)]), 0.0)
    ego_x = np.concatenate([[0.0], np.cumsum(0.5 * (ego_v[1:] + ego_v[:-1]) * DT)])
    if ego_ahead:  # past the lead's standstill at x = 50.75
        ego_x = np.where(T < 4.0, 15.0 * T, 30.0 + 10.0 * T)
    ex, ey = ego_x, LANE_Y + lat
    ox, oy = lead_x, np.full(n, LANE_Y)
    c, s = math.cos(rotate), math.sin(rotate)
    rows = pd.DataFrame({
        "scenario": "lead_vehicle_braking", "time": T,
        "ego_x": ex * c - ey * s, "ego_y": ex * s + ey * c, "ego_heading": hd + rotate,
        "ego_speed": ego_v, "ego_accel": acc, "ego_delta": dl,
        "other_x": ox * c - oy * s, "other_y": ox * s + oy * c,
        "other_heading": rotate, "other_speed": lead_v, "other_gap": lead_x - ego_x - 4.2,
        "collision": 0})
    if collision_at is not None:
        k = int(np.searchsorted(T, collision_at))
        rows = rows.iloc[:k + 1].copy()
        rows.loc[rows.index[-1], "collision"] = 1
    return rows


def brake_from(t0, a=-6.0):
    return lambda t: a if t >= t0 else 0.0


def ramp(t0, t1, value):
    """0 before t0, ``value`` from t1, linear between."""
    return lambda t: value * min(max((t - t0) / (t1 - t0), 0.0), 1.0)


def swerve(offset, **kw):
    """The ego moves ``offset`` m across (+ left) from 1.4 s to 2.4 s, steering 0.02 rad to it."""
    return dict(lateral=ramp(1.4, 2.4, offset), delta=lambda t: 0.02 if 1.4 <= t <= 1.8 else 0.0,
                **kw)


KINDS = {
    # steering inside its lane is lane keeping, not a steer
    "brake only": dict(accel=brake_from(1.4), delta=lambda t: 0.02 if 1.6 <= t <= 2.0 else 0.0,
                       lateral=ramp(1.6, 2.6, 0.9)),
    "brake + steer": dict(accel=brake_from(1.4), delta=lambda t: 0.02 if 1.6 <= t <= 2.0 else 0.0,
                          lateral=ramp(1.6, 2.6, 1.0)),
    # across the lane line and back behind the lead: not a lane change, it did not pass
    "brake + steer ": dict(accel=brake_from(1.4), lateral=lambda t: ramp(1.6, 2.6, 2.5)(t)
                           - ramp(3.0, 4.0, 2.5)(t)),
    "lane change": dict(accel=brake_from(1.2, -1.5), lateral=ramp(1.2, 3.0, 3.65), ego_ahead=True,
                        delta=lambda t: 0.03 if 1.2 <= t <= 1.6 else 0.0),
    "collision": dict(accel=brake_from(1.4), collision_at=2.4),
    "left the road": swerve(-1.0, accel=brake_from(1.4)),
    "steer only": dict(delta=lambda t: 0.02 if 1.6 <= t <= 2.0 else 0.0,
                       lateral=ramp(1.6, 2.6, 1.0)),
    "neither": dict(),
}


@pytest.mark.parametrize("rotate", [0.0, 1.1, -2.5])
@pytest.mark.parametrize("kind", list(KINDS))
def test_each_kind_of_trace_is_classified_as_built(kind, rotate):
    # the road's direction must not matter: a swapped sign in the lane frame turns a left lane
    # change into a departure to the right
    assert ca.strategy(trace(rotate=rotate, **KINDS[kind])) == kind.strip()


def test_braking_is_below_the_threshold_and_after_the_onset():
    assert ca.strategy(trace(accel=brake_from(1.4, -1.0))) == "neither"  # at -1.0: not below
    assert ca.strategy(trace(accel=brake_from(1.4, -1.01))) == "brake only"
    # braking that ends before the lead brakes is no response to it
    assert ca.strategy(trace(accel=lambda t: -3.0 if t < 0.6 else 0.0)) == "neither"


def test_the_road_edge_is_the_footprints():
    # 0.8 m right of the lane centre the right side is 0.8 + 0.86 = 1.66 m off it: on the road
    # (the edge at 1.825); at 1.0 m it is 1.86 m off: beyond
    assert ca.strategy(trace(**swerve(-0.8))) == "neither"  # in its lane, which has no shoulder
    assert ca.strategy(trace(**swerve(-0.8, accel=brake_from(1.4)))) == "brake only"
    assert ca.strategy(trace(**swerve(-1.0))) == "left the road"
    # turned 0.3 rad at 0.7 m right of the centre: its rear corner reaches 0.7 + 2.1 sin 0.3 +
    # 0.86 cos 0.3 = 2.14 m, beyond the edge, though the centre and a straight footprint are not
    turned = swerve(-0.7, heading=lambda t: -0.3 if 2.4 <= t <= 3.0 else 0.0)
    assert ca.strategy(trace(**turned)) == "left the road"
    assert ca.strategy(trace(**swerve(-0.7))) == "neither"
    # the far edge of the adjacent lane, 1.5 lane widths (5.475 m) left of the ego's lane centre:
    # the left side at 4.7 + 0.86 m is beyond it, at 4.5 + 0.86 m not
    assert ca.strategy(trace(**swerve(4.7, ego_ahead=True))) == "left the road"
    assert ca.strategy(trace(**swerve(4.5, ego_ahead=True))) == "lane change"


def test_leaving_the_lane_is_the_footprints():
    # 0.9 m left of the lane centre the left side is at 0.9 + 0.86 = 1.76 m, inside the lane
    # line at 1.825 m; at 1.0 m it is at 1.86 m, across it
    assert ca.strategy(trace(**swerve(0.9, accel=brake_from(1.4)))) == "brake only"
    assert ca.strategy(trace(**swerve(1.0, accel=brake_from(1.4)))) == "brake + steer"
    assert ca.strategy(trace(**swerve(1.0))) == "steer only"


def test_the_lane_line_must_be_crossed_by_the_centre():
    # 1.7 m left of its lane centre the ego's centre is still in its lane (the line at 1.825)
    assert ca.strategy(trace(**swerve(1.7, accel=brake_from(1.4), ego_ahead=True))) == "brake + steer"
    assert ca.strategy(trace(**swerve(1.95, accel=brake_from(1.4), ego_ahead=True))) == "lane change"
