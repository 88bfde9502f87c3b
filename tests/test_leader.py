"""The trace's ``leader_id`` and ``leader_gap`` (docs/outputs.md): SUMO's leader of the ego and
the gap from the ego's front bumper to its rear bumper, measured against the vehicles' positions."""
from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys

from conftest import REPO, run_ok

#: the car_following scenario's vehicles are 4.2 m long (stop_and_go.rou.xml)
LENGTH = 4.2


def _bumper_gap(r: dict) -> float:
    """The straight distance from the ego's front bumper centre to the other vehicle's rear one,
    from the trace's centres and headings."""
    h, oh = float(r["ego_heading"]), float(r["other_heading"])
    fx = float(r["ego_x"]) + 0.5 * LENGTH * math.cos(h)
    fy = float(r["ego_y"]) + 0.5 * LENGTH * math.sin(h)
    rx = float(r["other_x"]) - 0.5 * LENGTH * math.cos(oh)
    ry = float(r["other_y"]) - 0.5 * LENGTH * math.sin(oh)
    return math.hypot(rx - fx, ry - fy)


def test_the_leader_is_the_lead_car_at_its_bumper_gap(scenario_copy, tmp_path):
    """The driver follows the lead car into the first bend and stops behind it: at every row
    the leader is the lead, its gap the bumpers' distance within 0.5 m (the gap is along the
    lane, the distance straight; SUMO's gap less the ego's minGap of 2.5 m would fail)."""
    cfg = scenario_copy("car_following", "stop_and_go")
    cfg.write_text(re.sub(r'<end value="[^"]*"/>', '<end value="12"/>', cfg.read_text()))
    trace, _ = run_ok(cfg, tmp_path / "out", controller="active_inference", seed=0)
    assert len(trace) >= 50
    for r in trace:
        assert r["leader_id"] == "lead", r["time"]
        assert r["other_id"] == "lead", r["time"]  # the focus, whose position the trace has
        assert abs(float(r["leader_gap"]) - _bumper_gap(r)) < 0.5, r["time"]
    gaps = [float(r["leader_gap"]) for r in trace]
    # the lead brakes to a stand in the bend: the gap closes from 35.8 m to a standing gap
    assert abs(gaps[0] - 35.8) < 1e-6 and min(gaps) < 15.0
    assert any(float(r["ego_y"]) > -1.0 for r in trace)  # into the bend (the lane at y = -1.75)


def test_no_leader_beyond_the_look_ahead_or_off_the_lanes(scenario_copy, tmp_path):
    """The adapter drops a leader beyond the look-ahead and has none for the front car; an ego
    driven straight on at the bend leaves the lanes, and SUMO then has no leader for it."""
    script = (
        "import json, sys\n"
        "from pathlib import Path\n"
        "from aif_controller.cosim.sumo import SumoAdapter\n"
        "with SumoAdapter(Path(sys.argv[1]), 0, Path(sys.argv[2])) as s:\n"
        "    s.start(); s.step()\n"
        "    print(json.dumps([s.leader('ego', 200.0), s.leader('ego', 35.0),"
        " s.leader('ego', 36.0), s.leader('lead', 200.0)]))\n")
    cfg = REPO / "scenarios" / "car_following" / "stop_and_go.sumocfg"
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-c", script, str(cfg), str(tmp_path / "sumo.log")],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    far, short, just, front = json.loads(proc.stdout.strip().splitlines()[-1])
    # fronts 60 m and 20 m along the lane, 4.2 m long: 35.8 m between the ego's front and the
    # lead's rear, after the 0.1 s step at 15 m/s both have moved by alike
    assert far[0] == "lead" and abs(far[1] - 35.8) < 1e-6
    assert short is None and just[0] == "lead"
    assert front is None
    cfg = scenario_copy("car_following", "stop_and_go")
    trace, _ = run_ok(cfg, tmp_path / "out", controller="constant", seed=0)
    off = [r for r in trace if r["ego_lane"] == ""]
    assert off and all(r["leader_id"] == "" and r["leader_gap"] == "" for r in off)
    assert all(r["leader_id"] == "lead" for r in trace if r["ego_lane"] == "east_0")
