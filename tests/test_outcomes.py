"""The summary's outcomes beyond the footprints (docs/outputs.md, "What a traffic engineer
counts" and "SUMO's collisions of the ego"): the Tally's counting on hand-made inputs, then runs
on the shipped crossings and a two-lane road built with netconvert."""
import math
import shutil

import numpy as np
import pytest

from aif_controller.cosim.interface import VehicleView
from aif_controller.cosim.metrics import LEADER_GAP, Tally, leader_near, measure
from conftest import NETS, build_net, read_csv, run_cli, run_ok

CAR = '<vType id="car" length="4.5" width="1.8" minGap="2.5" sigma="0" decel="4.5" maxSpeed="10"/>'
EGO = '<param key="aif.controller" value="constant"/>'


def view(vid, x, y=0.0, heading=0.0, speed=0.0, length=4.5, width=1.8):
    return VehicleView(vid, np.array([x, y, heading, speed, 0.0]), 0.0, length, width, "e_0")


def record(t, collider, victim):
    return {"time": t, "collider": collider, "victim": victim, "type": "collision", "lane": "e_0",
            "collider_speed": 0.0, "victim_speed": 0.0}


# -- the tally, on hand-made inputs ------------------------------------------------------------

def test_sumo_records_of_one_touch_are_one_collision_and_unseen_without_a_footprint_overlap():
    tally = Tally()
    ego = view("ego", 0.0)
    far = [view("a", 30.0), view("b", 60.0)]
    for step, records in enumerate([[record(0.0, "ego", "a")], [record(0.1, "a", "ego")], [],
                                    [record(0.3, "ego", "a"), record(0.3, "b", "c")]]):
        tally.sumo_step("ego", records)
        assert not tally.add(0.1 * step, ego, far, measure(ego, far))
    # two episodes with 'a' (a step without a record between them); 'b' hit 'c', not the ego
    assert [e["with"] for e in tally.sumo_ego_collisions] == ["a", "a"]
    assert tally.unseen() == 2
    assert len(tally.sumo_collisions) == 4  # the listing keeps every record


def test_a_sumo_record_at_the_footprint_collision_is_seen_and_an_insertion_is_counted_apart():
    tally = Tally()
    ego = view("ego", 0.0)
    tally.sumo_step("ego", [record(0.0, "new", "ego")], taken_back={"new"})
    assert tally.sumo_ego_collisions == []
    touching = [view("a", 4.0)]  # footprints overlap by 0.5 m
    tally.sumo_step("ego", [record(0.1, "ego", "a")])
    assert tally.add(0.1, ego, touching, measure(ego, touching))
    assert len(tally.sumo_ego_collisions) == 1 and tally.unseen() == 0
    # a record with another vehicle at the same step is not the one the footprints saw
    tally2 = Tally()
    tally2.sumo_step("ego", [record(0.1, "ego", "b")])
    assert tally2.add(0.1, ego, touching, measure(ego, touching))
    assert tally2.unseen() == 1


def test_min_distance_names_its_vehicle():
    tally = Tally()
    ego = view("ego", 0.0)
    for others in ([view("a", 20.0), view("b", 10.0)], [view("a", 8.0), view("b", 12.0)],
                   [view("a", 30.0), view("b", 9.0)]):
        tally.add(0.0, ego, others, measure(ego, others))
    assert tally.min_distance == pytest.approx(8.0 - 4.5)
    assert tally.min_distance_vehicle == "a"


def test_standing_counts_only_without_a_rule_and_without_a_leader_near():
    tally = Tally()
    stood, moving = view("ego", 0.0), view("ego", 0.0, speed=1.0)
    steps = [(0.0, moving, "", False), (0.2, stood, "", False), (0.4, stood, "", False),
             (0.6, stood, "red", False), (0.8, stood, "", True), (1.0, stood, "", False),
             (1.2, stood, "", False), (1.4, moving, "", False)]
    for t, ego, rule, leader in steps:
        tally.stand(t, ego, rule, leader)
    # 0.2-0.4 and 0.4-0.6 (unexplained at 0.2 and 0.4), 1.0-1.2; not after the rule, the leader,
    # nor from 1.2 to 1.4, where it moves again
    assert tally.standing_unexplained == pytest.approx(0.6)
    untold = Tally()
    for t, ego, _, _ in steps:
        untold.stand(t, ego, None, False)
    assert untold.standing_unexplained is None  # a controller without rules: not known


def test_a_leader_is_near_only_ahead_in_the_path_within_the_gap():
    ego = view("ego", 0.0)
    cases = {"ahead": (view("o", 4.5 + LEADER_GAP - 0.1), True),
             "too far": (view("o", 4.5 + LEADER_GAP + 0.1), False),
             "behind": (view("o", -6.0), False),
             "next lane": (view("o", 6.0, y=3.2), False)}
    for name, (other, near) in cases.items():
        truth = measure(ego, [other])
        assert leader_near(ego, [other], truth.gaps) is near, name


# -- runs ------------------------------------------------------------------------------------

def scenario(tmp_path, net: str, vehicles: str, end: float = 40.0):
    shutil.copy(NETS / net / f"{net}.net.xml", tmp_path / "n.net.xml")
    (tmp_path / "r.rou.xml").write_text(f"<routes>{CAR}{vehicles}</routes>")
    cfg = tmp_path / "s.sumocfg"
    cfg.write_text('<configuration><input><net-file value="n.net.xml"/><route-files '
                   f'value="r.rou.xml"/></input><time><end value="{end:g}"/><step-length '
                   'value="0.1"/></time></configuration>')
    return cfg


def ego(route: str, pos: float, speed: float, depart: float = 0.0) -> str:
    return (f'<vehicle id="ego" type="car" depart="{depart:g}" departPos="{pos:g}" '
            f'departSpeed="{speed:g}"><route edges="{route}"/>{EGO}</vehicle>')


def test_a_red_light_entered_is_counted_and_a_trip_that_arrives_has_its_travel_time(tmp_path):
    # the y axis has red for the first 25 s; the constant controller drives through it
    cfg = scenario(tmp_path, "signal_crossing", ego("south_in north_out", 80.0, 10.0, depart=1.0),
                   end=60.0)
    rows, s = run_ok(cfg, tmp_path / "constant")
    assert s["end_reason"] == "ego_arrived" and s["arrived"] == "1"
    assert float(s["travel_time"]) == pytest.approx(float(s["end_time"]) - 1.0)
    assert float(s["travel_time"]) == pytest.approx(float(rows[-1]["time"]) - float(rows[0]["time"]), abs=0.2)
    assert s["red_lights_entered"] == "1" and s["right_of_way_violations"] == "0"
    assert s["standing_unexplained_s"] == ""  # the constant controller reports no rules
    # SUMO's driver waits for the green: no red entered
    _, s = run_ok(cfg, tmp_path / "sumo", controller="sumo")
    assert s["arrived"] == "1" and s["red_lights_entered"] == "0"
    assert float(s["travel_time"]) > 25.0 - 1.0


def test_a_trip_that_does_not_arrive_has_no_travel_time(tmp_path):
    cfg = scenario(tmp_path, "signal_crossing", ego("south_in north_out", 80.0, 10.0), end=5.0)
    _, s = run_ok(cfg, tmp_path / "out")
    assert s["end_reason"] == "end_time" and s["arrived"] == "0" and s["travel_time"] == ""


@pytest.mark.parametrize("foe_depart, violations", [(0.0, "1"), (8.0, "0")])
def test_entering_a_minor_link_while_a_car_with_the_right_of_way_comes_is_counted(
        tmp_path, foe_depart, violations):
    # the ego reaches the give-way line about 4.4 s after departing; a foe departing with it is
    # about 4 s from its own line then (within yield_gap), one departing at 8 s is not there yet
    foe = (f'<vehicle id="foe" type="car" depart="{foe_depart:g}" departPos="60" '
           'departSpeed="10"><route edges="west_in east_out"/></vehicle>')
    cfg = scenario(tmp_path, "priority_crossing", ego("south_in north_out", 100.0, 10.0) + foe)
    _, s = run_ok(cfg, tmp_path / "out")
    assert s["right_of_way_violations"] == violations, s
    assert s["red_lights_entered"] == "0"


def test_sumo_collision_beside_the_footprints_is_reported_with_a_warning(tmp_path):
    """An ego 1.5 m left of its lane's centre passes a narrow car standing on that lane: SUMO,
    testing positions along the lane, records a collision; the footprints stay 0.1 m apart."""
    nodes = '<nodes><node id="a" x="0" y="0"/><node id="b" x="300" y="0"/></nodes>'
    edges = '<edges><edge id="e" from="a" to="b" numLanes="2" speed="13.9"/></edges>'
    build_net(tmp_path, nodes, edges)
    (tmp_path / "r.rou.xml").write_text(
        f'<routes>{CAR}<vType id="narrow" length="2" width="1.0" sigma="0"/>'
        '<vehicle id="ego" type="car" depart="0" departLane="0" departPos="20" departPosLat="1.5" '
        f'departSpeed="10"><route edges="e"/>{EGO}</vehicle>'
        '<vehicle id="narrow" type="narrow" depart="0" departLane="0" departPos="80" departSpeed="0">'
        '<route edges="e"/><stop lane="e_0" endPos="80" duration="100"/></vehicle></routes>')
    cfg = tmp_path / "s.sumocfg"
    cfg.write_text('<configuration><input><net-file value="n.net.xml"/><route-files '
                   'value="r.rou.xml"/></input><time><end value="12"/><step-length '
                   'value="0.1"/></time></configuration>')
    proc = run_cli("run", cfg, "--out", tmp_path / "out", "--controller", "constant")
    assert proc.returncode == 0, proc.stderr
    s = read_csv(tmp_path / "out" / "summary.csv")[0]
    assert s["outcome"] != "collision"
    assert float(s["min_distance"]) == pytest.approx(0.1, abs=1e-6)
    assert s["min_distance_vehicle"] == "narrow"
    assert s["sumo_ego_collisions"] == "1" and s["sumo_ego_collisions_unseen"] == "1", s
    assert "narrow" in s["sumo_collisions"]
    last = proc.stdout.strip().splitlines()[-1]
    assert "warning: SUMO recorded 1 collision of the ego that the footprints did not see" in last


@pytest.mark.slow
def test_standing_at_a_red_light_is_explained(tmp_path):
    """The driver stops at the red of the y axis (0-25 s) and waits: standing, explained."""
    cfg = scenario(tmp_path, "signal_crossing", ego("south_in north_out", 125.0, 4.0)
                   .replace("constant", "active_inference"), end=24.0)
    rows, s = run_ok(cfg, tmp_path / "out", controller="active_inference")
    stood = [r for r in rows if float(r["ego_speed"]) < 0.1]
    assert len(stood) * 0.2 > 3.0 and {r["rule"] for r in stood} == {"red"}
    assert s["red_lights_entered"] == "0"
    assert float(s["standing_unexplained_s"]) == 0.0
    assert math.isfinite(float(s["min_valence"]))


# -- batch and sweep -----------------------------------------------------------------------------

def test_a_sweep_point_counts_arrivals_travel_times_and_sums_the_counts():
    from aif_controller.experiments.sweep import _traffic_counts

    rows = [{"arrived": "1", "travel_time": "20", "standing_unexplained_s": "0",
             "red_lights_entered": "1", "right_of_way_violations": "0",
             "sumo_ego_collisions_unseen": "2", "insertions_deferred": "0"},
            {"arrived": "0", "travel_time": "", "standing_unexplained_s": "3.5",
             "red_lights_entered": "1", "right_of_way_violations": "1",
             "sumo_ego_collisions_unseen": "0", "insertions_deferred": "1"},
            {"arrived": "1", "travel_time": "30", "standing_unexplained_s": "",
             "red_lights_entered": "0", "right_of_way_violations": "0",
             "sumo_ego_collisions_unseen": "0", "insertions_deferred": "0"}]
    c = _traffic_counts(rows)
    assert c["arrival_rate"] == pytest.approx(2 / 3)
    assert c["mean_travel_time"] == pytest.approx(25.0)  # over the runs that arrived
    assert c["mean_standing_unexplained_s"] == pytest.approx(1.75)  # over the runs that have it
    assert (c["red_lights_entered"], c["right_of_way_violations"], c["sumo_ego_collisions_unseen"],
            c["insertions_deferred"]) == (2, 1, 2, 1)
    old = _traffic_counts([{"outcome": "avoided"}])  # a summary from before these columns
    assert all(math.isnan(v) for v in old.values())


def test_the_batch_line_counts_arrivals_and_warns_of_unseen_sumo_collisions():
    import pandas as pd

    from aif_controller.experiments.batch import summary_line

    frame = pd.DataFrame({"outcome": ["avoided", "no_conflict", "error"],
                          "arrived": [1.0, 0.0, math.nan],
                          "sumo_ego_collisions_unseen": [0.0, 2.0, math.nan]})
    line = summary_line(frame)
    assert line.startswith("3 runs: 0 collision, 1 avoided, 1 no_conflict, 1 error; 1 arrived")
    assert "warning: in 1 run SUMO recorded collisions of the ego" in line
    assert "warning" not in summary_line(frame.assign(sumo_ego_collisions_unseen=0.0))
