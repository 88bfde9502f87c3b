"""SUMO's insertions beside the ego (docs/architecture.md, Insertions beside the ego): SUMO does
not count an ego half in the next lane when it inserts a car there; the runner takes such a car
back and asks for it again once the ego has left its place."""
import numpy as np
import pytest

from aif_controller.cosim.interface import VehicleView
from aif_controller.cosim.metrics import inserted_into
from conftest import build_net, read_csv, run_ok

NODES = '<nodes><node id="a" x="0" y="0"/><node id="b" x="300" y="0"/></nodes>'
EDGES = '<edges><edge id="e" from="a" to="b" numLanes="2" speed="13.9"/></edges>'
CLEAR = ((2.5, 4.5), (2.5, 4.5))  # (minGap m, decel m/s^2) of the ego and the other


def view(vid, x, y=0.0, speed=0.0):
    return VehicleView(vid, np.array([x, y, 0.0, speed, 0.0]), 0.0, 4.5, 1.8, "e_0")


def test_the_insertion_rule():
    ego = view("ego", 0.0, speed=0.0)
    assert inserted_into(ego, view("o", 1.0, y=1.5), CLEAR)  # overlapping footprints
    assert inserted_into(ego, view("o", -6.5, y=0.5), CLEAR)  # 2 m behind, standing: < minGap
    assert not inserted_into(ego, view("o", -7.5), CLEAR)  # 3 m behind, standing
    # 3 m behind at 10 m/s: it needs minGap + 10^2 / (2 * 4.5) = 13.6 m
    assert inserted_into(ego, view("o", -7.5, speed=10.0), CLEAR)
    assert not inserted_into(ego, view("o", -18.6, speed=10.0), CLEAR)
    # the next lane beside it: not in its path
    assert not inserted_into(ego, view("o", -5.0, y=3.2, speed=10.0), CLEAR)
    # in front of an ego at 10 m/s, standing: the ego's own stopping distance counts
    moving = view("ego", 0.0, speed=10.0)
    assert inserted_into(moving, view("o", 10.0), CLEAR)
    # both at 10 m/s, 3 m apart: the secure gap is minGap alone
    assert not inserted_into(moving, view("o", 7.6, speed=10.0), CLEAR)


def scenario(tmp_path, ego_lat: float):
    """The ego stands almost still on lane 0 (2 m/s), its centre ``ego_lat`` m left of the
    lane's centre line; a car slower than the ego is due to depart on lane 1 at 1 s where the
    ego's front is then, and to stop for 2 s further on."""
    build_net(tmp_path, NODES, EDGES)
    (tmp_path / "r.rou.xml").write_text(
        '<routes><vType id="car" length="4.5" width="1.8" minGap="2.5" sigma="0" decel="4.5"/>'
        '<vType id="slow" length="4.5" width="1.8" minGap="2.5" sigma="0" decel="4.5" '
        'maxSpeed="1.5"/>'
        '<vehicle id="ego" type="car" depart="0" departLane="0" departPos="50" '
        f'departPosLat="{ego_lat:g}" departSpeed="2"><route edges="e"/>'
        '<param key="aif.controller" value="constant"/></vehicle>'
        '<vehicle id="late" type="slow" depart="1" departLane="1" departPos="52" departSpeed="0">'
        '<route edges="e"/><stop lane="e_1" endPos="60" duration="2"/></vehicle></routes>')
    cfg = tmp_path / "s.sumocfg"
    cfg.write_text('<configuration><input><net-file value="n.net.xml"/><route-files '
                   'value="r.rou.xml"/></input><time><end value="30"/><step-length '
                   'value="0.1"/></time></configuration>')
    return cfg


def test_a_car_due_to_depart_where_the_ego_stands_is_not_placed_into_it(tmp_path):
    # the ego's footprint reaches 0.8 m into lane 1; SUMO maps it to lane 0 and, without this
    # rule, inserts 'late' into it at 1 s (a footprint collision at 1 s)
    rows, s = run_ok(scenario(tmp_path, 1.5), tmp_path / "out")
    assert s["outcome"] != "collision", s
    assert s["insertions_deferred"] == "1", s
    assert s["sumo_ego_collisions"] == "0"
    late = [r for r in rows if r["other_id"] == "late"]
    assert late, "the car taken back was never inserted again"
    first = late[0]
    # it came back once the ego was a minGap ahead of its place, at its recorded position
    assert float(first["time"]) > 2.0
    assert float(first["other_gap"]) >= 2.5 - 1e-6
    assert float(first["other_y"]) == pytest.approx(-1.6, abs=0.01)  # lane 1's centre
    assert float(s["min_distance"]) >= 2.5 - 1e-6
    # its stop came back with it: it stands with its front at 60 m for 2 s
    stood = [r for r in late if float(r["other_speed"]) < 0.01 and float(r["other_x"]) > 57.0]
    assert len(stood) * 0.2 >= 1.6


def test_a_car_departing_beside_an_ego_inside_its_own_lane_departs_on_time(tmp_path):
    rows, s = run_ok(scenario(tmp_path, 0.0), tmp_path / "out")
    assert s["insertions_deferred"] == "0"
    late = [r for r in rows if r["other_id"] == "late"]
    assert late and float(late[0]["time"]) == pytest.approx(1.0, abs=0.21)
    assert read_csv(tmp_path / "out" / "summary.csv")[0]["outcome"] != "collision"
