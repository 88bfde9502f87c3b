"""The collision-avoidance paper's scenarios (docs/scenarios.md): the braking and failure-to-yield
manoeuvre kinds, their parsing, and each new scenario run with the constant controller."""
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from aif_controller.cosim.maneuvers import (ManeuverSpec, ScriptedManeuver, braking_state,
                                            ego_time_to_arrival, parse_maneuver)
from aif_controller.errors import UserError

from conftest import SCENARIOS, run_cli, run_ok

LVB = SCENARIOS / "lead_vehicle_braking"


def _reference_braking(v0, decel, jerk, tau_end, h=1e-4):
    """Euler integration of the jerk-limited braking, the obvious way."""
    v, s, a, t = v0, 0.0, 0.0, 0.0
    out = []
    while t <= tau_end + 1e-12:
        out.append((t, s, v))
        a = max(a - jerk * h, -decel)
        v_new = max(v + a * h, 0.0)
        s += 0.5 * (v + v_new) * h
        v, t = v_new, t + h
    return np.array(out)


@pytest.mark.parametrize("v0,decel,jerk", [(25.0, 6.0, 10.0), (10.0, 6.0, 10.0), (1.0, 6.0, 10.0),
                                           (15.0, 3.0, 50.0)])
def test_braking_trajectory_against_integration(v0, decel, jerk):
    spec = ManeuverSpec(kind="braking", decel=decel, jerk=jerk)
    ref = _reference_braking(v0, decel, jerk, 6.0)
    x, y, theta, v = braking_state(spec, (10.0, -1.825, 0.0, v0), ref[:, 0])
    assert np.allclose(x - 10.0, ref[:, 1], atol=2e-3)
    assert np.allclose(v, ref[:, 2], atol=2e-3)
    assert np.all(y == -1.825) and np.all(theta == 0.0) and np.all(np.diff(x) >= -1e-12)
    accel = np.diff(v) / np.diff(ref[:, 0])
    assert accel.min() >= -decel - 1e-6  # never harder than decel
    assert np.all(np.diff(accel) >= -jerk * 1.01 * np.diff(ref[1:, 0]) - 1e-6)  # jerk-limited
    assert v[-1] == 0.0


def test_braking_follows_the_trigger_heading():
    spec = ManeuverSpec(kind="braking")
    x, y, theta, v = braking_state(spec, (0.0, 0.0, math.pi / 2, 10.0), np.array([0.0, 1.0, 9.0]))
    assert np.allclose(x, 0.0, atol=1e-9) and y[0] == 0 and v[2] == 0.0
    assert y[1] == pytest.approx(10 * 0.6 - 10 * 0.6 ** 3 / 6 + 8.2 * 0.4 - 3 * 0.4 ** 2)
    assert y[2] == pytest.approx(10 * 0.6 - 10 * 0.6 ** 3 / 6 + (10 - 1.8) ** 2 / 12)


def test_triggers_of_the_new_kinds():
    ego = np.array([-50.0, -1.75, 0.0, 10.0])
    braking = ScriptedManeuver("lead", ManeuverSpec(kind="braking", trigger_time=0.8))
    assert not braking.check_trigger(0.7, ego, 4.2, ego, 4.2)
    assert braking.check_trigger(0.8, ego + 1, 4.2, ego, 4.2) and braking.scripted
    other = np.array([1.75, -9.7, math.pi / 2, 0.0])
    # the ego's front bumper at -47.9, the other's centre at x = 1.75: 49.65 m at 10 m/s
    assert ego_time_to_arrival(other, ego, 4.2) == pytest.approx(4.965)
    assert ego_time_to_arrival(other, ego * [1, 1, 1, 0], 4.2) == math.inf  # standing ego
    assert ego_time_to_arrival(other, np.array([5.0, -1.75, 0.0, 10.0]), 4.2) == math.inf  # passed
    fty = ScriptedManeuver("other", ManeuverSpec(kind="failure_to_yield", trigger_tta=4.0))
    assert not fty.scripted
    assert not fty.check_trigger(1.0, other, 4.2, ego, 4.2)
    assert fty.check_trigger(1.1, other, 4.2, ego + [10, 0, 0, 0], 4.2) and fty.active


def test_parse_the_new_kinds_and_their_errors():
    spec = parse_maneuver({"aif.maneuver": "braking", "aif.maneuver.decel": "8",
                           "aif.maneuver.trigger_time": "2"}, "r.rou.xml")
    assert (spec.kind, spec.decel, spec.jerk, spec.trigger_time) == ("braking", 8.0, 10.0, 2.0)
    spec = parse_maneuver({"aif.maneuver": "failure_to_yield", "aif.maneuver.hold_speed": "0"}, "r")
    assert (spec.trigger_tta, spec.hold_speed) == (4.0, 0.0)
    bad = [({"aif.maneuver": "braking", "aif.maneuver.decel": "0"}, "'aif.maneuver.decel' must be a number in (0, 15]"),
           ({"aif.maneuver": "braking", "aif.maneuver.jerk": "-1"}, "in (0, 1000]"),
           ({"aif.maneuver": "braking", "aif.maneuver.trigger_time": "nan"}, "in [0, 1e+07]"),
           ({"aif.maneuver": "failure_to_yield", "aif.maneuver.trigger_tta": "0"}, "in (0, 60]"),
           ({"aif.maneuver": "failure_to_yield", "aif.maneuver.hold_speed": "-3"}, "in [0, 70]"),
           ({"aif.maneuver": "braking", "aif.maneuver.lateral_offset": "2"},
            "'aif.maneuver.lateral_offset' does not apply to manoeuvre 'braking'"),
           ({"aif.maneuver": "lateral_incursion", "aif.maneuver.trigger_tta": "2"},
            "does not apply to manoeuvre 'lateral_incursion'")]
    for params, message in bad:
        with pytest.raises(UserError, match=re.escape(message)):
            parse_maneuver(params, "r.rou.xml: vehicle 'x'")


@pytest.mark.parametrize("edit,message", [
    (('key="aif.maneuver.decel" value="6"', 'key="aif.maneuver.decel" value="60"'),
     "param 'aif.maneuver.decel' must be a number in (0, 15]"),
    (('key="aif.maneuver.jerk"', 'key="aif.maneuver.duration"'),
     "param 'aif.maneuver.duration' does not apply to manoeuvre 'braking'"),
])
def test_bad_braking_values_exit_2_naming_file_and_key(scenario_copy, tmp_path, edit, message):
    cfg = scenario_copy("lead_vehicle_braking", "v10_thw1.0")
    rou = cfg.with_name("v10_thw1.0.rou.xml")
    text = rou.read_text()
    assert edit[0] in text
    rou.write_text(text.replace(edit[0], edit[1]))
    for command in ("run", "check"):
        args = (command, cfg) + (("--out", tmp_path / "o") if command == "run" else ())
        proc = run_cli(*args)
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in proc.stderr
        assert "v10_thw1.0.rou.xml: vehicle 'lead'" in lines[0] and message in lines[0]


def test_generated_conditions_match_their_generator(tmp_path):
    """The 28 committed lead-braking conditions are exactly what generate.py writes."""
    subprocess.run([sys.executable, str(LVB / "generate.py"), str(tmp_path)], check=True,
                   capture_output=True)
    made = sorted(p.name for p in tmp_path.iterdir())
    shipped = sorted(p.name for p in LVB.iterdir() if p.name != "generate.py" and p.is_file())
    assert made == shipped and len(made) == 56
    for name in made:
        assert (tmp_path / name).read_text() == (LVB / name).read_text(), name


def _num(v):
    return float(v) if v != "" else math.nan


# (scenario, variant): every new scenario is a collision course for the constant controller
COURSES = [("lead_vehicle_braking", "v10_thw0.5"), ("lead_vehicle_braking", "v25_thw3.5"),
           ("lateral_incursion", "shallow"), ("lateral_incursion", "medium"),
           ("right_turn_conflict", "stopped"), ("right_turn_conflict", "rolling")]


@pytest.mark.parametrize("name,variant", COURSES)
def test_new_scenarios_run_and_the_constant_baseline_collides(tmp_path, name, variant):
    trace, summary = run_ok(SCENARIOS / name / f"{variant}.sumocfg", tmp_path, controller="constant")
    assert summary["outcome"] == "collision" and trace[-1]["collision"] == "1"
    assert summary["collision_with"] in ("lead", "other")
    t = np.array([_num(r["time"]) for r in trace])
    v_other = np.array([_num(r["other_speed"]) for r in trace])
    if name == "lead_vehicle_braking":
        v0 = v_other[0]
        assert np.all(v_other[t <= 0.8 + 1e-9] == v0)  # steady until the trigger at 0.8 s
        # once the 0.6 s jerk ramp is over, -6 m/s^2 down to a standstill
        ramp_done = (t >= 1.6) & (v_other > 0)
        dv = np.diff(v_other)[ramp_done[1:] & ramp_done[:-1]]
        assert dv.size and np.allclose(dv, -6.0 * 0.2, atol=1e-6)
    if variant == "stopped":
        start = t[np.argmax(v_other > 0)]
        assert np.all(v_other[t < start] == 0.0) and 1.7 <= start <= 2.1  # the ego 4 s away
    if variant == "rolling":
        moved = t[np.argmax(v_other > 3.0 + 1e-6)]
        assert np.all(v_other[t < moved] == pytest.approx(3.0)) and 4.2 <= moved <= 4.6


def test_a_swerve_past_the_stopping_lead_stays_out_until_it_has_passed(tmp_path):
    """v25_thw2.0, seed 29: the ego swerves half into the opposite lane to pass the lead, which
    stops in its lane. When no anchor of a replan kept the present lateral offset
    (planner.holds), the ego steered back before it had passed and hit the lead at 19.7 m/s."""
    trace, summary = run_ok(LVB / "v25_thw2.0.sumocfg", tmp_path, controller="active_inference",
                            seed=29)
    assert summary["outcome"] != "collision", summary
    assert max(_num(r["ego_y"]) for r in trace) > -0.5  # it did pass beside the lead
    assert float(summary["min_distance"]) > 0.2


def test_check_describes_the_new_kinds():
    proc = run_cli("check", SCENARIOS / "right_turn_conflict" / "stopped.sumocfg")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert ("other: failure_to_yield, standing until the ego's time to arrival at it falls to 4 s"
            in proc.stdout)
    assert "no warnings" in proc.stdout


def test_every_condition_of_the_experiment_loads_with_its_manoeuvre():
    """All 33 sumocfgs of the experiment read without SUMO, each with the manoeuvre it needs."""
    from aif_controller.cosim.scenario import load_scenario
    from aif_controller.experiments.papers.collision_avoidance import experiment_configs

    kinds = {"lead_vehicle_braking": "braking", "lateral_incursion": "lateral_incursion",
             "right_turn_conflict": "failure_to_yield"}
    cfgs = experiment_configs()
    assert len(cfgs) == 33
    for cfg, _ in cfgs:
        sc = load_scenario(cfg)
        (spec,) = sc.maneuvers.values()
        assert spec.kind == kinds[sc.name] and sc.ego_id == "ego"
        if sc.name == "lead_vehicle_braking":
            v = float(sc.variant.split("_")[0][1:])
            assert {n: val for n, val, _ in sc.ego_overrides}["v_des"] == f"{v:g}"
            assert (spec.trigger_time, spec.decel, spec.jerk) == (0.8, 6.0, 10.0)
