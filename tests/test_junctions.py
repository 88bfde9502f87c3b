"""Junctions as a careful driver treats them (docs/model.md, Traffic rules of the ego): a foe
crossing the ego's path on the junction, a car standing in its way through the junction, a red
light just past it, and gaps long enough to cross wide junctions."""
from __future__ import annotations

import numpy as np
import pytest

from aif_controller.model.params import DriverParams
from aif_controller.model.road import Road
from aif_controller.model.rules import CLEAR_ACCEL, Rules, Seen

from conftest import NETS, build_net

P = DriverParams()
L = 4.2
PRIORITY_NET = NETS / "priority_crossing" / "priority_crossing.net.xml"
STOP_X = -7.5  # west_in's stop line (x)


def eastbound(front_x: float, v: float) -> np.ndarray:
    return np.array([front_x - L / 2, -1.75, 0.0, v, 0.0])


def link(road: Road, key):
    return next(c for c in road.lane_conns[road.lane_index(key[0])] if c.key == key)


def on_lane(road: Road, lane_id: str, frac: float, v: float) -> Seen:
    """A vehicle at ``frac`` of a lane's length along it, heading along it, at ``v`` (m/s)."""
    segs = road.lane_segments(road.lane_index(lane_id))
    s = frac * road.lane_length[road.lane_index(lane_id)]
    k = segs[min(int(np.searchsorted(road.seg_s0[segs], s, side="right")) - 1, len(segs) - 1)]
    xy = road.seg_a[k] + (s - road.seg_s0[k]) * road.seg_dir[k]
    return Seen(np.array([*xy, road.seg_heading[k], v]), L)


def test_the_net_names_the_foes_and_internal_lanes_of_each_link():
    road = Road.from_net_file(PRIORITY_NET)
    straight = link(road, ("west_in_0", "east_out_0"))
    assert straight.via and all(road.lane_internal[road.lane_index(l)] for l in straight.via)
    # the crossing straight on is a foe; the right turn from the opposite side is not
    assert ("south_in_0", "north_out_0") in straight.foes
    assert ("east_in_0", "north_out_0") not in straight.foes
    # a prohibitor is a foe
    minor = link(road, ("south_in_0", "north_out_0"))
    assert set(minor.prohibitors) <= set(minor.foes) and minor.prohibitors
    # a left turn through an internal junction (where it waits for the oncoming traffic) drives
    # through two internal lanes
    signal = Road.from_net_file(NETS / "signal_crossing" / "signal_crossing.net.xml")
    assert len(link(signal, ("south_in_0", "west_out_0")).via) == 2


def test_the_ego_with_the_right_of_way_does_not_enter_while_a_foe_crosses_its_path():
    road = Road.from_net_file(PRIORITY_NET)
    route = ("west_in", "east_out")
    foe_link = link(road, ("south_in_0", "north_out_0"))
    crossing = on_lane(road, foe_link.via[0], 0.4, 6.0)
    stop, _ = Rules(road, route, L).update(eastbound(-40.0, 10.0), {}, [crossing], P)
    assert stop is not None and stop.reason == "crossing"
    assert stop.point[0] < STOP_X  # before the line, not in the conflict area
    # a vehicle turning right from the opposite side does not cross the ego's path
    right = link(road, ("east_in_0", "north_out_0"))
    assert Rules(road, route, L).update(
        eastbound(-40.0, 10.0), {}, [on_lane(road, right.via[0], 0.5, 6.0)], P)[0] is None
    # too close to stop comfortably (10 m/s, 4 m before the line): the preferences brake
    assert Rules(road, route, L).update(eastbound(STOP_X - 4.0, 10.0), {}, [crossing], P)[0] is None


def test_a_car_standing_in_the_ego_s_way_through_the_junction_makes_it_wait_behind_the_line():
    road = Road.from_net_file(PRIORITY_NET)
    route = ("west_in", "east_out")
    straight = link(road, ("west_in_0", "east_out_0"))
    waiting = on_lane(road, straight.via[0], 0.5, 0.0)  # a car stopped in the middle
    stop, _ = Rules(road, route, L).update(eastbound(-40.0, 10.0), {}, [waiting], P)
    assert stop is not None and stop.reason == "blocked"
    assert stop.point[0] < STOP_X
    # moving through, it is followed, not waited for
    moving = on_lane(road, straight.via[0], 0.5, 5.0)
    assert Rules(road, route, L).update(eastbound(-40.0, 10.0), {}, [moving], P)[0] is None
    # a car standing on an internal lane away from the ego's path does not block it
    far = on_lane(road, link(road, ("north_in_0", "west_out_0")).via[0], 0.5, 0.0)
    assert Rules(road, route, L).update(eastbound(-40.0, 10.0), {}, [far], P)[0] is None


SHORT_NODES = """<nodes>
  <node id="w" x="-200" y="0"/> <node id="j1" x="0" y="0" type="priority"/>
  <node id="j2" x="{gap}" y="0" type="traffic_light"/> <node id="e" x="{far}" y="0"/>
  <node id="n1" x="0" y="150"/> <node id="s1" x="0" y="-150"/>
  <node id="n2" x="{gap}" y="150"/> <node id="s2" x="{gap}" y="-150"/>
</nodes>"""
SHORT_EDGES = """<edges>
  <edge id="w_j1" from="w" to="j1" priority="3" numLanes="1" speed="13.9"/>
  <edge id="j1_j2" from="j1" to="j2" priority="3" numLanes="1" speed="13.9"/>
  <edge id="j2_e" from="j2" to="e" priority="3" numLanes="1" speed="13.9"/>
  <edge id="n1_j1" from="n1" to="j1" priority="1" numLanes="1" speed="13.9"/>
  <edge id="j1_s1" from="j1" to="s1" priority="1" numLanes="1" speed="13.9"/>
  <edge id="n2_j2" from="n2" to="j2" priority="1" numLanes="1" speed="13.9"/>
  <edge id="j2_s2" from="j2" to="s2" priority="1" numLanes="1" speed="13.9"/>
</edges>"""


@pytest.mark.parametrize("gap, blocked", [(16.0, True), (60.0, False)])
def test_a_red_just_past_a_junction_keeps_the_ego_out_of_it(tmp_path, gap, blocked):
    net = build_net(tmp_path, SHORT_NODES.format(gap=gap, far=gap + 200.0), SHORT_EDGES)
    road = Road(__import__("sumolib").net.readNet(str(net), withInternal=True), str(net))
    route = ("w_j1", "j1_j2", "j2_e")
    between = road.lane_index("j1_j2_0")
    room = road.lane_end(between) - road.lane_offset[between]
    assert (room < L + 2.0) == blocked  # the lane between the junctions is shorter than the car
    # j2's link along the route is red
    red = {c.key: "r" for c in road.lane_conns[between]}
    x0 = road.seg_b[road.lane_segments(road.lane_index("w_j1_0"))[-1]][0]
    state = np.array([x0 - 40.0 - L / 2, road.seg_a[road.lane_segments(road.lane_index("w_j1_0"))[0]][1],
                      0.0, 10.0, 0.0])
    stop, _ = Rules(road, route, L).update(state, red, [], P)
    if blocked:
        assert stop is not None and stop.reason == "blocked" and stop.point[0] < x0
    else:
        assert stop is None
        # green: no wait either way
    assert Rules(road, route, L).update(state, {k: "G" for k in red}, [], P)[0] is None


def test_the_gap_a_yielding_ego_needs_covers_crossing_a_wide_junction():
    road = Road.from_net_file(PRIORITY_NET)
    route = ("south_in", "north_out")
    rules = Rules(road, route, L)
    minor = [link(road, ("south_in_0", "north_out_0"))]
    via = sum(road.lane_length[road.lane_index(l)] for l in minor[0].via)
    # from a standstill at the line: rear past the internal lanes at CLEAR_ACCEL
    t = rules.clear_time(minor, 0.0, 0.0, 13.9)
    assert t == pytest.approx(np.sqrt(2.0 * (via + L) / CLEAR_ACCEL))
    # up to the limit, then at it
    t = rules.clear_time(minor, 100.0, 0.0, 5.0)
    t_top = 5.0 / CLEAR_ACCEL
    assert t == pytest.approx(t_top + (100.0 + via + L - 0.5 * CLEAR_ACCEL * t_top ** 2) / 5.0)

    def minor_ego(front_y, v):
        return np.array([1.75, front_y - L / 2, np.pi / 2, v, 0.0])

    # a foe 7 s from its line: beyond yield_gap (6 s), but a standing ego needs longer than that
    # to clear a junction with 60 m of internal lanes; with this one's it does not
    foe = Seen(np.array([-7.5 - 70.0, -1.75, 0.0, 10.0]), L)
    assert P.yield_gap < 7.0
    assert rules.clear_time(minor, 0.5, 0.0, 13.9) + 1.0 < 7.0
    assert Rules(road, route, L).update(minor_ego(-8.0, 0.0), {}, [foe], P)[0] is None
    wide = Rules(road, route, L)
    wide.clear_time = lambda links, gap, v, v_limit: np.sqrt(2.0 * (gap + 60.0 + L) / CLEAR_ACCEL)
    stop, _ = wide.update(minor_ego(-8.0, 0.0), {}, [foe], P)
    assert stop is not None and stop.reason == "yield"
