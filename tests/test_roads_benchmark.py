"""The roads benchmark's command line rejects bad input with one line and exit 2."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO

BENCH = REPO / "benchmarks" / "roads.py"


@pytest.mark.parametrize("args, names", [
    (["--nets", "grid,moon"], "--nets"),
    (["--seeds", "0"], "--seeds"),
    (["--duration", "5"], "--duration"),
    (["--period", "0"], "--period"),
])
def test_bad_options_give_one_line_and_exit_2(tmp_path, args, names):
    proc = subprocess.run([sys.executable, str(BENCH), *args, "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and names in lines[0] and "Traceback" not in proc.stderr


def test_a_short_highway_run_goes_through_end_to_end(tmp_path):
    proc = subprocess.run([sys.executable, str(BENCH), "--nets", "highway", "--seeds", "1",
                           "--duration", "10", "--warmup", "0", "--jobs", "1", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    row = next(line for line in proc.stdout.splitlines() if line.startswith("| highway"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1:3] == ["1", "0"], row  # one run, none failed
    assert (tmp_path / "runs.csv").exists() and (tmp_path / "roads.md").exists()
    # cars without a departSpeed of their own (those starting inside the net) depart standing:
    # SUMO's own default is "avg"
    assert '<default.departspeed value="0"/>' in (tmp_path / "runs" / "highway" / "seed0" /
                                                   "run.sumocfg").read_text()


def test_sumo_traffic_enters_at_speed_only_from_the_fringe(tmp_path):
    # random seed 4 of the benchmark: a car departing in the middle of the net at departSpeed
    # "max" appeared at 15.9 m/s 0.5 m behind the ego, which had just changed into its lane
    import xml.etree.ElementTree as ET

    import sumolib
    sys.path.insert(0, str(BENCH.parent))
    import roads
    net = roads.build_net("grid", tmp_path)
    routes = tmp_path / "traffic.rou.xml"
    roads.random_trips(net, routes, 3, 0.0, 60.0, 1.0, "t", 50.0)
    sumo_net = sumolib.net.readNet(str(net))
    kinds = set()
    for veh in ET.parse(routes).getroot().iter("vehicle"):
        first = sumo_net.getEdge(veh.find("route").get("edges").split()[0])
        fringe = first.is_fringe()
        kinds.add(fringe)
        assert (veh.get("departSpeed") == "max") == fringe, (veh.get("id"), first.getID())
    assert kinds == {True, False}  # both kinds of start were drawn
    # on the highway every trip starts and ends at the fringe: none is inserted standing
    # inside the motorway's traffic
    net = roads.build_net("highway", tmp_path)
    roads.random_trips(net, routes, 3, 0.0, 120.0, 1.0, "t", 50.0, "highway" in roads.FRINGE_ONLY)
    sumo_net = sumolib.net.readNet(str(net))
    vehicles = list(ET.parse(routes).getroot().iter("vehicle"))
    assert len(vehicles) > 50
    for veh in vehicles:
        edges = veh.find("route").get("edges").split()
        assert sumo_net.getEdge(edges[0]).is_fringe() and sumo_net.getEdge(edges[-1]).is_fringe()
        assert veh.get("departSpeed") == "max"


def test_lateral_acceleration_is_speed_times_yaw_rate():
    """The benchmark's lateral acceleration of a trace: v^2 / R on a circle of radius R driven
    at speed v, across the heading's wrap at pi, and 0 on a straight line."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("roads_bench", BENCH)
    roads = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = roads  # (its dataclasses look their module up)
    spec.loader.exec_module(roads)
    t = np.arange(0.0, 10.0, 0.2)
    v = np.full(len(t), 15.0)
    heading = np.mod(3.0 + v * t / 60.0 + np.pi, 2.0 * np.pi) - np.pi  # R = 60 m, wraps at pi
    np.testing.assert_allclose(roads.lateral_accel(t, heading, v), 15.0 ** 2 / 60.0, rtol=1e-9)
    np.testing.assert_allclose(roads.lateral_accel(t, np.full(len(t), 0.3), v), 0.0)
