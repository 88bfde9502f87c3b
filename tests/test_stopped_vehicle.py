"""A car stopped in the ego's lane: the ego stops behind it, never into it (docs/model.md,
"Safety preference"). Real runs: the shipped scenario ``scenarios/stopped_vehicle/``, seeds 0-9,
and approaches at 5, 10 and 15 m/s on a straight and a curved road, seeds 0-9 spread over the
six combinations (from 20 m/s on the ego may pass the car instead, too closely: docs/model.md,
"Known limits")."""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pandas as pd
import pytest

from conftest import NETS, SCENARIOS, read_csv, run_cli

SEEDS = range(10)
#: seed s approaches at SPEEDS[s % 3] on ROADS[s % 2]: every combination at least once
SPEEDS = (5.0, 10.0, 15.0)

#: speedFactor 1.6: a departure at 25 m/s is legal on both roads (limits 17.88 and 16.67 m/s).
#: The stopped car comes first: SUMO inserts in file order and would hold it back while a fast
#: ego is close behind; decel 9 m/s^2 lets SUMO insert the ego 72.5 m behind it at 25 m/s.
ROUTES = """<routes>
    <vType id="car" vClass="passenger" length="4.2" width="1.72" minGap="2.5" accel="2.6"
           decel="9.0" emergencyDecel="9.0" sigma="0" maxSpeed="30" speedFactor="1.6" speedDev="0"/>
    <vehicle id="stopped" type="car" depart="0" departLane="0" departPos="{car_pos}" departSpeed="0">
        <route edges="{edge}"/>
        <stop lane="{edge}_0" endPos="{car_pos}" duration="1000"/>
    </vehicle>
    <vehicle id="ego" type="car" depart="0" departLane="0" departPos="{ego_pos}" departSpeed="{v}">
        <route edges="{edge}"/>
        <param key="aif.controller" value="active_inference"/>
        <param key="aif.v_des" value="{v}"/>
    </vehicle>
</routes>
"""
CONFIG = """<configuration>
    <input><net-file value="{net}"/><route-files value="r.rou.xml"/></input>
    <time><begin value="0"/><end value="{end}"/><step-length value="0.1"/></time>
    <processing><time-to-teleport value="-1"/><collision.action value="warn"/>
        <collision.mingap-factor value="0"/></processing>
    <report><no-step-log value="true"/></report>
</configuration>
"""
#: (net, edge, front bumper of the stopped car along the lane): on the straight road, and
#: inside the first bend (radius 150 m, 100-178 m along the lane) of the curved one
ROADS = {"straight": (NETS / "two_lane_road" / "two_lane_road.net.xml", "east", 420.0),
         "curved": (NETS / "bendy_road" / "bendy_road.net.xml", "east", 165.0)}


def _approach(tmp_path: Path, seed: int):
    """Run one approach; its speed, road, trace (planning steps) and summary."""
    road = list(ROADS)[seed % 2]
    net, edge, car_pos = ROADS[road]
    v = SPEEDS[seed % len(SPEEDS)]
    gap = 10.0 + 2.5 * v  # front bumper to front bumper at the start: 22.5 to 72.5 m
    d = tmp_path / f"{road}_{seed}"
    d.mkdir()
    (d / "r.rou.xml").write_text(ROUTES.format(ego_pos=car_pos - gap, car_pos=car_pos, v=v, edge=edge))
    (d / "c.sumocfg").write_text(CONFIG.format(net=net, end=round(gap / v + 12.0, 1)))
    proc = run_cli("run", d / "c.sumocfg", "--out", d / "out", "--seed", seed, timeout=300)
    assert proc.returncode == 0, proc.stderr
    trace = pd.read_csv(d / "out" / "trace.csv")
    return v, road, trace, read_csv(d / "out" / "summary.csv")[0]


def _stops_behind(trace: pd.DataFrame, summary: dict, what: str, end_speed: float = 1.0):
    assert summary["outcome"] != "collision", what
    assert summary["sumo_collisions"] == "", what
    assert (trace.other_gap > 0.5).all(), what  # never closer than half a metre
    end = trace.iloc[-1]
    assert end.ego_speed < end_speed, what  # (nearly) stopped ...
    assert end.other_gap < 12.0, what  # ... behind the car, close to it


def test_the_ego_stops_behind_a_stopped_car_at_any_approach_speed(tmp_path):
    with ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(lambda s: _approach(tmp_path, s), SEEDS))
    for seed, (v, road, trace, summary) in zip(SEEDS, runs):
        what = f"{road} seed {seed} at {v} m/s"
        _stops_behind(trace, summary, what)


def test_stopped_vehicle_scenario_seeds_0_to_9(tmp_path):
    cfg = SCENARIOS / "stopped_vehicle" / "bend.sumocfg"
    proc = run_cli("batch", cfg, "--runs", len(SEEDS), "--jobs", 2, "--out", tmp_path, "--no-progress",
                   timeout=900)
    assert proc.returncode == 0, proc.stderr
    traces = pd.read_csv(tmp_path / "traces.csv")
    for s in read_csv(tmp_path / "summary.csv"):
        trace = traces[(traces.seed == int(s["seed"])) & traces.emotion.notna()]
        # the last metres it creeps: below 1.5 m/s, at most 12 m behind at the end
        _stops_behind(trace, s, f"seed {s['seed']}", end_speed=1.5)
        # it keeps its desired speed of 15 m/s through the first bend (radius 150 m, 1.5 m/s^2;
        # x from 100 to 175 m); on the straight after it the approach to the stopped car may begin
        bends = trace[(trace.ego_x > 100.0) & (trace.ego_x < 175.0)]
        assert bends.ego_speed.min() > 0.9 * 15.0, s["seed"]
