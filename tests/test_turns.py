"""Turns through a junction from a standstill (docs/model.md, "Curves and turns"): real runs
on the shipped priority crossing."""
from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from aif_controller.model.driver import Driver
from aif_controller.model.kinematics import EGO_LIMITS, bicycle_step
from aif_controller.model.params import Params
from aif_controller.model.road import Road
from conftest import NETS, build_net, run_cli

CONFIG = """<configuration>
    <input><net-file value="{net}"/><route-files value="r.rou.xml"/></input>
    <time><begin value="0"/><end value="{end}"/><step-length value="0.1"/></time>
    <processing><time-to-teleport value="-1"/><collision.action value="warn"/></processing>
    <report><no-step-log value="true"/></report>
</configuration>
"""
EGO = """<routes>
    <vType id="car" vClass="passenger" length="4.2" width="1.72" sigma="0" speedFactor="1"
           speedDev="0" maxSpeed="30"/>
    <vehicle id="ego" type="car" depart="0" departLane="{lane}" departPos="{pos}" departSpeed="{v}">
        <route edges="{route}"/>
        <param key="aif.controller" value="active_inference"/>{extra}
    </vehicle>
</routes>
"""
#: a 90° turn from a standstill completes within this time (s): on the exit lane, 5 m into it,
#: heading along it within 0.15 rad
TURN_TIME = 14.0


def _run(d: Path, net, route: str, pos: float, v: float, end: float, extra: str = "",
         lane: int = 0):
    d.mkdir()
    (d / "r.rou.xml").write_text(EGO.format(pos=pos, v=v, route=route, extra=extra, lane=lane))
    (d / "c.sumocfg").write_text(CONFIG.format(net=net, end=end))
    proc = run_cli("run", d / "c.sumocfg", "--out", d / "out", timeout=300)
    assert proc.returncode == 0, proc.stderr
    return pd.read_csv(d / "out" / "trace.csv")


def test_left_and_right_turns_from_a_standstill(tmp_path):
    # priority_crossing: the ego stands 4.6 m before the junction on west_in (lane limit
    # 13.89 m/s, its desired speed) and turns right (south) or left (north)
    net = NETS / "priority_crossing" / "priority_crossing.net.xml"
    turns = {"right": ("west_in south_out", -math.pi / 2), "left": ("west_in north_out", math.pi / 2)}
    with ThreadPoolExecutor(2) as pool:
        traces = dict(zip(turns, pool.map(
            lambda k: _run(tmp_path / k, net, turns[k][0], 140.0, 0.0, TURN_TIME), turns)))
    for name, t in traces.items():
        heading = turns[name][1]
        end = t.iloc[-1]
        exit_edge = turns[name][0].split()[1]
        assert end.ego_lane.startswith(exit_edge), name
        assert abs(end.ego_y) > 7.5 + 5.0, name  # 5 m into the exit lane
        assert abs(math.remainder(end.ego_heading - heading, 2 * math.pi)) < 0.15, name
        # never stopped on the junction's internal lane (its exit is free)
        inside = t[t.ego_lane.str.startswith(":")]
        assert len(inside) and (inside.ego_speed > 0.3).all(), name


#: a 120° junction: the major road A -> C -> B turns right by 120° through SUMO's internal lane
#: of 9.2 m and about 4.3 m radius (the spider net's right turns), a minor arm joins from N
TIGHT_NODES = """<nodes>
    <node id="C" x="0" y="0" type="priority"/>
    <node id="A" x="-50.00" y="-86.60"/><node id="B" x="50.00" y="-86.60"/><node id="N" x="0" y="100"/>
</nodes>
"""
TIGHT_EDGES = """<edges>
    <edge id="AC" from="A" to="C" numLanes="1" speed="13.89" priority="2"/>
    <edge id="CA" from="C" to="A" numLanes="1" speed="13.89" priority="2"/>
    <edge id="CB" from="C" to="B" numLanes="1" speed="13.89" priority="2"/>
    <edge id="BC" from="B" to="C" numLanes="1" speed="13.89" priority="2"/>
    <edge id="NC" from="N" to="C" numLanes="1" speed="13.89" priority="1"/>
    <edge id="CN" from="C" to="N" numLanes="1" speed="13.89" priority="1"/>
</edges>
"""
#: the ego leaves the tight turn's internal lane (9.2 m) within this time of entering it (s);
#: measured 3.0-3.6 s from 10 m/s and 3.8-6.6 s from a standstill (seeds 0-5)
TIGHT_TURN_TIME = 8.0


def test_tight_right_turn_from_a_standstill_and_from_speed(tmp_path):
    # docs/model.md, Kinematics: with the wheelbase of the car's length (smallest radius 6.5 m)
    # the ego stood at the entry of this turn for good (roads benchmark, spider seed 0); and
    # with its front at the line it stood there while the start-up through the line counted
    # as standing in the junction (docs/model.md, Standing inside a junction)
    net = build_net(tmp_path, TIGHT_NODES, TIGHT_EDGES)
    # AC_0 is 90.5 m long: the ego departs with its front 5.7 m before its end at rest, 0.2 m
    # before it at rest (where a queue's first car waits), or 46.5 m before it at 10 m/s
    runs = {"standstill": (84.8, 0.0, 14.0), "at the line": (90.3, 0.0, 16.0),
            "speed": (44.0, 10.0, 14.0)}
    with ThreadPoolExecutor(2) as pool:
        traces = dict(zip(runs, pool.map(
            lambda k: _run(tmp_path / k, net, "AC CB", *runs[k]), runs)))
    for name, t in traces.items():
        inside = t[t.ego_lane.str.startswith(":")]
        assert len(inside), name
        after = t[t.time > inside.time.iloc[0]]
        left = after[after.ego_lane == "CB_0"]
        assert len(left), f"{name}: still in the junction at {t.time.iloc[-1]:.1f} s"
        assert left.time.iloc[0] - inside.time.iloc[0] <= TIGHT_TURN_TIME, name
        assert (inside.ego_speed > 0.3).all(), name  # never stopped inside
        end = t.iloc[-1]
        assert abs(math.remainder(end.ego_heading - math.radians(-60), 2 * math.pi)) < 0.15, name


#: the spider net's 3-way junctions: a minor arm A -> J meets a ring R2 - J - R6 (the major
#: road, its edges at 120° to the arm); the arm's right turn onto J -> R6 is a 120° turn through
#: an internal lane of 9.2 m, a give-way link (m)
ARM_NODES = """<nodes>
    <node id="J" x="0" y="0" type="priority"/>
    <node id="A" x="-100" y="0"/><node id="R2" x="-150" y="259.81"/><node id="R6" x="-150" y="-259.81"/>
</nodes>
"""
ARM_EDGES = """<edges>
    <edge id="AJ" from="A" to="J" numLanes="1" speed="13.89" priority="1"/>
    <edge id="JA" from="J" to="A" numLanes="1" speed="13.89" priority="1"/>
    <edge id="R2J" from="R2" to="J" numLanes="1" speed="13.89" priority="2"/>
    <edge id="JR2" from="J" to="R2" numLanes="1" speed="13.89" priority="2"/>
    <edge id="R6J" from="R6" to="J" numLanes="1" speed="13.89" priority="2"/>
    <edge id="JR6" from="J" to="R6" numLanes="1" speed="13.89" priority="2"/>
</edges>
"""


@pytest.mark.parametrize("gap", [0.01, 0.5, 2.01, 8.0])
def test_the_ego_moves_off_a_give_way_line_with_nothing_coming(tmp_path, gap):
    # docs/model.md, Standing inside a junction: at rest with its front GAP m before the
    # give-way line of the 120° turn, the road free and no rule telling it to wait, the ego
    # stood: the turn's steering and lane terms cost more over the horizon than the speed it
    # gains, and a start put off to the horizon's end costs nothing there (the roads
    # benchmark's spider seed 5 stood 60 s at the line of C1D1_0; 1 cm from the line this
    # ego stood 8 s and more). With the front near the line standing counts as in the
    # junction: it moves off at once and turns
    net = build_net(tmp_path, ARM_NODES, ARM_EDGES)
    road = Road.from_net_file(net)
    segs = road.lane_segments(road.lane_index("AJ_0"))
    end, d = road.seg_b[segs[-1]], road.seg_dir[segs[-1]]
    params = Params()
    driver = Driver(road, params, 4.2, 1.72, 13.89, *np.random.default_rng(0).spawn(2),
                    route=("AJ", "JR6"))
    s = np.array([*(end - (2.1 + gap) * d), math.atan2(d[1], d[0]), 0.0, 0.1])
    speeds, lanes = [], []
    for k in range(30):  # 6 s
        r = driver.step(k, s, [], {})
        assert r.values.rule == ""  # nothing to give way to
        s = bicycle_step(s, r.accel, r.steer_rate, params.driver.dt, driver.wheelbase,
                         EGO_LIMITS)
        speeds.append(s[3])
        lanes.append(road.lane_ids[road.lane_at(s[:2], float(s[2]))])
    assert max(speeds[:10]) > 0.5, speeds[:10]  # moving within 2 s
    assert any(lane.startswith(":") for lane in lanes), lanes[-1]  # into the junction
    assert min(speeds[lanes.index(next(x for x in lanes if x.startswith(":"))):]) > 0.3


def test_the_ego_drives_to_the_end_of_its_route_and_arrives(tmp_path):
    # the route west_in ends at the junction's stop line (x = -7.5 m): SUMO does not let a
    # vehicle it does not drive arrive, and the model has no lane beyond its route, so without
    # the route's end the ego stopped short of the line and stood there (docs/model.md, The end
    # of the route); arrivalPos="100" ends the trip 100 m along the edge (x = -50 m)
    net = NETS / "priority_crossing" / "priority_crossing.net.xml"
    cases = {"end": "", "at100": ' arrivalPos="100"'}
    def one(name):
        d = tmp_path / name
        d.mkdir()
        (d / "r.rou.xml").write_text(EGO.format(pos=20.0, v=10.0, route="west_in", extra="", lane=0)
                                     .replace('departSpeed="10.0"', 'departSpeed="10.0"' + cases[name]))
        (d / "c.sumocfg").write_text(CONFIG.format(net=net, end=40))
        proc = run_cli("run", d / "c.sumocfg", "--out", d / "out", timeout=300)
        assert proc.returncode == 0, proc.stderr
        return pd.read_csv(d / "out" / "summary.csv").iloc[0], pd.read_csv(d / "out" / "trace.csv")
    with ThreadPoolExecutor(2) as pool:
        (s_end, t_end), (s_100, t_100) = pool.map(one, cases)
    for s, t, x_front in ((s_end, t_end, -7.5), (s_100, t_100, -50.0)):
        assert s.end_reason == "ego_arrived", (x_front, s.end_reason)
        last = t.iloc[-1]
        # it drove through its destination rather than stopping before it
        assert last.ego_speed > 5.0, (x_front, last.ego_speed)
        front = last.ego_x + 2.1
        assert x_front - 0.2 * last.ego_speed - 0.5 <= front <= x_front + 0.5, (x_front, front)
    assert s_100.end_time < s_end.end_time


#: a crossing whose two-lane approach WC leads right from lane 0 only and left from lane 1 only
#: (both go straight on); the other arms have one lane each way
CHOICE_NODES = """<nodes>
    <node id="C" x="0" y="0" type="priority"/>
    <node id="W" x="-250" y="0"/><node id="E" x="100" y="0"/>
    <node id="N" x="0" y="100"/><node id="S" x="0" y="-100"/>
</nodes>
"""
CHOICE_EDGES = """<edges>
    <edge id="WC" from="W" to="C" numLanes="2" speed="13.89" priority="2"/>
    <edge id="CE" from="C" to="E" numLanes="1" speed="13.89" priority="2"/>
    <edge id="CN" from="C" to="N" numLanes="1" speed="13.89" priority="1"/>
    <edge id="CS" from="C" to="S" numLanes="1" speed="13.89" priority="1"/>
</edges>
"""
CHOICE_CONNECTIONS = """<connections>
    <connection from="WC" to="CS" fromLane="0" toLane="0"/>
    <connection from="WC" to="CE" fromLane="0" toLane="0"/>
    <connection from="WC" to="CE" fromLane="1" toLane="0"/>
    <connection from="WC" to="CN" fromLane="1" toLane="0"/>
</connections>
"""


def test_the_ego_changes_to_the_lane_its_turn_needs_before_the_junction(tmp_path):
    # docs/model.md, Choosing the lane: departing 100 m before the stop line in the lane that
    # does not lead to its next edge, the ego changes lanes before the line and turns; without
    # the lane-choice term it kept its lane and either stood at the line or went straight on
    net = build_net(tmp_path, CHOICE_NODES, CHOICE_EDGES, CHOICE_CONNECTIONS)
    # WC is about 243 m long to its stop line: the ego departs 143 m along it at 10 m/s
    runs = {"right": ("WC CS", 1, "CS_0"), "left": ("WC CN", 0, "CN_0")}

    with ThreadPoolExecutor(2) as pool:
        traces = dict(zip(runs, pool.map(
            lambda k: _run(tmp_path / k, net, runs[k][0], 143.0, 10.0, 25.0, lane=runs[k][1]), runs)))
    for name, t in traces.items():
        route, lane, exit_lane = runs[name]
        on_wc = t[t.ego_lane.str.startswith("WC_")]
        last = on_wc.iloc[-1]
        assert last.ego_lane == f"WC_{1 - lane}", f"{name}: reached the junction on {last.ego_lane}"
        assert (t.ego_lane == exit_lane).any(), f"{name}: never on {exit_lane} ({t.ego_lane.iloc[-1]})"
        assert not t.ego_lane.str.startswith("CE").any(), name
