"""The findings toolkit both paper reports share (``experiments/findings.py``), on synthetic traces:
the brake threshold each paper words its own way, the planning rows, the label sequences and
the evaluation of a table of checks."""
import math
import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd

from aif_controller.cosim.outputs import FAILED, OUTCOMES
from aif_controller.cosim.sumo_xml import DEMAND_TAGS, ONE_VEHICLE_TAGS, local_tag, params_of
from aif_controller.experiments import findings
from aif_controller.experiments.papers import collision_avoidance, emotion


def _trace(accel, **columns):
    """One run's trace: the ego 10 m/s east, the other vehicle braking from t = 0.4 s on."""
    n = len(accel)
    t = 0.2 * np.arange(n)
    frame = {"run_id": "r", "time": t, "ego_x": 10 * t, "ego_y": 0.0, "ego_heading": 0.0,
             "ego_speed": 10.0, "ego_accel": accel, "other_x": 30 + 10 * t, "other_y": 0.0,
             "other_heading": 0.0, "other_speed": np.where(t > 0.3, 8.0, 10.0),
             "other_gap": 20.0, "collision": 0}
    frame.update(columns)
    return pd.DataFrame(frame)


def test_brakes_at_the_threshold_is_each_papers_wording():
    accel = np.array([-0.99, -1.0, -1.01])
    assert findings.brakes(accel, inclusive=True).tolist() == [False, True, True]
    assert findings.brakes(accel, inclusive=False).tolist() == [False, False, True]


def test_a_step_at_exactly_minus_one_is_a_brake_for_one_paper_only():
    """The motor gives exactly -1.0 m/s² at some steps of real runs: the emotion paper's brake
    time (``ego_accel ≤ −1``) is that step, the collision-avoidance paper's brake response
    (below −1) the next one."""
    tr = _trace([0.0, 0.0, 0.0, 0.0, -1.0, -1.5, -2.0, 0.0])
    assert emotion.trace_measures(tr)["brake_time"] == tr.time[4]
    m = collision_avoidance.response_measures(tr)
    assert m["onset"] == tr.time[1]  # the last step before the other vehicle's speed changes
    assert m["brake_time"] == tr.time[5]
    assert math.isclose(m["brake_rt"], tr.time[5] - tr.time[1])


def test_the_collision_instant_is_no_planning_step():
    tr = _trace([0.0, -0.5, -3.0], collision=[0, 0, 1])
    assert len(findings.plan_rows(tr)) == 2
    assert math.isnan(findings.first(findings.plan_rows(tr), findings.brakes(
        findings.plan_rows(tr).ego_accel, inclusive=True))[0])
    assert findings.first(tr, pd.Series([np.nan, False, True]))[1] == 2  # NaN counts as False


def test_label_sequences_merge_repeats_and_keep_the_order():
    tr = _trace([0.0] * 6, emotion=["calm", "calm", "angry", None, "angry", "relaxed"])
    assert findings.label_sequence(tr) == ("calm", "angry", "relaxed")
    assert findings.label_sequence(_trace([0.0])) == ()
    assert findings.subsequence(("calm", "angry", "sad", "relaxed"), ("angry", "relaxed"))
    assert not findings.subsequence(("relaxed", "angry"), ("angry", "relaxed"))


def test_evaluate_selects_the_rows_runs():
    m = pd.DataFrame({"run_id": list("abcd"), "scenario": ["s", "s", "s", "t"],
                      "variant": ["x", "x", "y", "x"],
                      "outcome": ["collision", "avoided", "avoided", "collision"]})
    seen = []

    def measure(d, others=None):
        seen.append((list(d.run_id), None if others is None else list(others.run_id)))
        return "measured", len(d) > 1

    checks = [findings.Check("s", "x", "all of x", "c", measure, of_variant="x"),
              findings.Check("s", "x", "x collided", "c", measure, of_variant="x", runs="collision",
                             against=True),
              findings.Check("s", "both", "no collision", "c", measure, runs="no_collision"),
              findings.Check("u", "x", "nowhere", "c", measure, paper="1 s")]
    found = findings.evaluate(checks, m)
    assert seen == [(["a", "b"], None), (["a"], ["b"]), (["b", "c"], None)]
    assert [f.verdict for f in found] == ["yes", "**no**", "yes", "n/a"]
    assert found[3].measured == "no runs" and found[3].paper == "1 s"


def test_outcome_names_once():
    assert OUTCOMES == ("collision", "avoided", "no_conflict") and FAILED not in OUTCOMES
    summary = pd.DataFrame({"scenario": "s", "variant": ["x", "x", "y"],
                            "outcome": ["collision", FAILED, "avoided"]})
    text = findings.outcome_table(summary).splitlines()
    assert text[0] == "| scenario | variant | runs | collision | avoided | no_conflict | error |"
    assert text[2:] == ["| s | x | 2 | 1 | 0 | 0 | 1 |", "| s | y | 1 | 0 | 1 | 0 | 0 |"]


def test_sumo_xml_names():
    root = ET.fromstring('<routes xmlns="http://sumo.dlr.de/xsd/routes_file.xsd">'
                         '<vehicle id="v"><param key="aif.controller" value="constant"/>'
                         '<!-- a comment --></vehicle></routes>',
                         parser=ET.XMLParser(target=ET.TreeBuilder(insert_comments=True)))
    vehicle = root[0]
    assert local_tag(root.tag) == "routes" and local_tag(vehicle.tag) == "vehicle"
    assert local_tag(vehicle[1].tag) == ""  # a comment
    assert params_of(vehicle) == {"aif.controller": "constant"}
    assert set(ONE_VEHICLE_TAGS) < set(DEMAND_TAGS) and "flow" in DEMAND_TAGS
    assert "flow" not in ONE_VEHICLE_TAGS  # the ego is one vehicle
