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
    header = (tmp_path / "runs.csv").read_text().splitlines()[0].split(",")
    assert {"time_gap", "free_straight", "pet_n", "standstill"} <= set(header)
    assert "accels" not in header and "pets" not in header  # pooled by the table, not per row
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


def _bench():
    import importlib.util

    if "roads_bench" in sys.modules:
        return sys.modules["roads_bench"]
    spec = importlib.util.spec_from_file_location("roads_bench", BENCH)
    roads = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = roads  # (its dataclasses look their module up)
    spec.loader.exec_module(roads)
    return roads


def test_the_kinked_net_has_the_vertices_and_junctions_it_promises(tmp_path):
    """Every lane of the kinked net turns by 10-25 degrees at each inner vertex, 50-150 m apart
    (the lane's first and last segments end at a junction's edge), and the net has two priority
    junctions and one signalised one, with one or two lanes per edge."""
    import collections

    import sumolib
    roads = _bench()
    net = sumolib.net.readNet(str(roads.build_net("kinked", tmp_path)))
    kinds = collections.Counter(n.getType() for n in net.getNodes())
    assert kinds["priority"] == 2 and kinds["traffic_light"] == 1, kinds
    assert {e.getLaneNumber() for e in net.getEdges()} == {1, 2}
    n_vertices = 0
    for edge in net.getEdges():
        for lane in edge.getLanes():
            pts = np.array(lane.getShape())
            seg = np.diff(pts, axis=0)
            ang = np.degrees(np.arctan2(seg[:, 1], seg[:, 0]))
            turns = np.abs(np.mod(np.diff(ang) + 180.0, 360.0) - 180.0)
            assert len(turns) >= 1, lane.getID()
            assert ((turns > 9.9) & (turns < 25.1)).all(), (lane.getID(), turns)
            inner = np.hypot(seg[1:-1, 0], seg[1:-1, 1])  # between two inner vertices
            assert ((inner > 49.0) & (inner < 151.0)).all(), (lane.getID(), inner)
            n_vertices += len(turns)
    # a route back along the road it came on turns back; one on through a junction does not
    assert roads.turns_back(net, ["w_j1", "j1_w"])
    assert not roads.turns_back(net, ["w_j1", "j1_j2"])
    # the main road's 4 edges of 3 segments (1, 2, 2, 1 lanes), the 5 side arms' 2 segments, each
    # both ways
    assert n_vertices == 2 * (2 * (1 + 2 + 2 + 1) + 5)


def test_anchor_measures_on_a_synthetic_trace():
    """Acceleration, leader, steady following and post-encroachment time of traces whose values
    follow from the kinematics by hand."""
    roads = _bench()
    t = np.arange(0.0, 10.0, 0.2)
    # braking at 1.5 m/s^2 from 20 m/s
    acc = roads.accelerations(t, 20.0 - 1.5 * t)
    assert np.isnan(acc[0])
    np.testing.assert_allclose(acc[1:], -1.5, rtol=1e-9)
    # a collision instant repeats the time of the row before: no acceleration there
    acc = roads.accelerations(np.array([0.0, 0.2, 0.2, 0.4]), np.array([10.0, 9.8, 9.8, 9.6]))
    np.testing.assert_allclose(acc[[1, 3]], -1.0)
    assert np.isnan(acc[[0, 2]]).all()
    # the focus 12 m ahead (footprint gap) leads the ego; the same car in the next lane (3.2 m to
    # the left) or oncoming leads nothing
    n = len(t)
    x, y, h, v = 10.0 * t, np.zeros(n), np.zeros(n), np.full(n, 10.0)
    gap = np.full(n, 12.0)
    np.testing.assert_allclose(roads.focus_leader_gap(x, y, h, x + 16.6, y, h, gap), 12.0)
    assert np.isnan(roads.focus_leader_gap(x, y, h, x + 16.6, y + 3.2, h, gap)).all()
    assert np.isnan(roads.focus_leader_gap(x, y, h, x + 16.6, y, h + np.pi, gap)).all()
    # SUMO's leader "a" 12 m ahead at t = 0, pulling away at 0.5 m/s from the ego's steady
    # 10 m/s, until t = 6 s, then "b" at 20 m, closing at 2 m/s from t = 8 s: the ego follows
    # "a" steadily from the second row to 6 s (no closing speed at the first row), "b" from its
    # second row to 8 s; then "b" closes faster than 1 m/s
    ids = np.where(t < 6.0 - 1e-9, "a", "b")
    sumo_gap = np.where(ids == "a", 12.0 + 0.5 * t, 20.0 - 2.0 * np.clip(t - 8.0, 0.0, None))
    dv = roads.closing_speed(t, sumo_gap, ids)
    assert np.isnan(dv[0]) and np.isnan(dv[ids.tolist().index("b")])
    np.testing.assert_allclose(dv[(t > 0.1) & (t < 5.9)], 0.5, rtol=1e-9)
    np.testing.assert_allclose(dv[t > 8.1], -2.0, rtol=1e-9)
    follow = roads.steady_following(v, np.zeros(n), sumo_gap, dv)
    on_a = (t > 0.1) & (t < 5.9)
    on_b = (t > 6.1) & (t < 8.1)
    np.testing.assert_array_equal(follow, on_a | on_b)
    # the time gaps: (12 + 0.5 t) / 10 at rows 0.2 ... 5.8 s, 2.0 s at rows 6.2 ... 8.0 s
    rows_a = [0.2 * k for k in range(1, 30)]
    rows_b = [0.2 * k for k in range(31, 41)]
    expected = (sum((12.0 + 0.5 * tk) / 10.0 for tk in rows_a) + 2.0 * len(rows_b)) / (
        len(rows_a) + len(rows_b))
    assert abs(np.mean(sumo_gap[follow] / v[follow]) - expected) < 1e-9
    # no leader, or one beyond 4 s (50 m at 10 m/s), or the ego at 4 m/s: no following
    assert not roads.steady_following(v, np.zeros(n), np.full(n, np.nan), np.zeros(n)).any()
    assert not roads.steady_following(v, np.zeros(n), np.full(n, 50.0), np.zeros(n)).any()
    assert not roads.steady_following(np.full(n, 4.0), np.zeros(n), sumo_gap, dv).any()
    assert not roads.steady_following(v, np.full(n, 0.6), sumo_gap, dv).any()
    # 60 m ahead at 10 m/s is free flow (beyond 50 m and 4 s is 40 m), 30 m is not
    clear, ruled = np.ones(n, bool), np.zeros(n, bool)
    assert roads.free_flow(v, np.full(n, 60.0), ruled, clear).all()
    assert not roads.free_flow(v, np.full(n, 30.0), ruled, clear).any()
    # the ego northbound on x = 0 through a junction, its centre at (0, 0) at t = 5 s, 10 m/s; an
    # eastbound car's centre there at t = 7 s, 10 m/s: the ego's rear leaves the point at
    # 5 + 2.1 / 10 s, the car's front reaches it at 7 - 2.5 / 10 s: 1.54 s
    ex, ey = np.zeros(n), 10.0 * (t - 5.0)
    lanes = np.where(np.abs(ey) < 8.0, ":j_0_0", "a_0")
    ox, oy = 10.0 * (t - 7.0), np.zeros(n)
    oid = np.full(n, "car")
    pets = roads.post_encroachment(t, ex, ey, v, np.char.startswith(lanes, ":"), oid, ox, oy, v)
    np.testing.assert_allclose(pets, [2.0 - 0.21 - 0.25], atol=1e-9)
    # a car whose path meets the ego's at 10 degrees (a lane change beside it) does not cross it
    ang = np.radians(10.0)
    pets = roads.post_encroachment(t, ex, ey, v, np.char.startswith(lanes, ":"), oid,
                                   np.sin(ang) * 10.0 * (t - 7.0), np.cos(ang) * 10.0 * (t - 7.0), v)
    assert pets == []
    # the same car a rear-end behind on the ego's path crosses nothing
    assert roads.post_encroachment(t, ex, ey, v, np.char.startswith(lanes, ":"), oid,
                                   ex, ey - 15.0, v) == []


def test_a_lane_turns_where_its_shape_bends():
    """``_shape_turn`` sums the vertex turns within a window: an L of 90 degrees at 100 m."""
    roads = _bench()
    shape = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 50.0]])
    assert abs(roads._shape_turn(shape, 80.0, 120.0) - 90.0) < 1e-9
    assert roads._shape_turn(shape, 0.0, 60.0) == 0.0
