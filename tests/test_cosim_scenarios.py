"""The shipped scenarios run headless in SUMO (each run in its own process, see conftest)."""
import math
import re

import numpy as np
import pytest

from aif_controller.cosim.outputs import TRACE_COLUMNS, TRACE_EXTRA_COLUMNS

from conftest import SCENARIOS, read_csv, run_cli, run_ok

VARIANTS = [("lateral_incursion", "noncompliant"), ("lateral_incursion", "compliant"),
            ("intersection", "noncompliant"), ("intersection", "compliant")]
_cache: dict = {}


@pytest.fixture(scope="module")
def outcome(tmp_path_factory):
    """Run (and remember) a scenario with a controller: its trace rows and summary row."""
    def get(name, variant, controller="constant"):
        key = (name, variant, controller)
        if key not in _cache:
            out = tmp_path_factory.mktemp(f"{name}_{variant}_{controller}")
            _cache[key] = run_ok(SCENARIOS / name / f"{variant}.sumocfg", out, controller=controller)
        return _cache[key]
    return get


def num(value):
    return float(value) if value != "" else math.nan


@pytest.mark.parametrize("name,variant", VARIANTS)
def test_constant_controller_shows_which_variants_are_collision_courses(outcome, name, variant):
    trace, summary = outcome(name, variant)
    expected = "collision" if variant == "noncompliant" else "no_conflict"
    assert summary["outcome"] == expected
    assert summary["run_id"] == f"{name}/{variant}/seed0"
    assert (summary["scenario"], summary["variant"], summary["controller"]) == (name, variant, "constant")
    if expected == "collision":
        assert trace[-1]["collision"] == "1" and num(summary["collision_time"]) == num(trace[-1]["time"])
        assert summary["collision_with"] == "other" and num(summary["min_distance"]) == 0.0
        assert num(summary["collision_speed"]) > 10.0
    else:
        assert all(r["collision"] == "0" for r in trace) and summary["collision_time"] == ""
        assert num(summary["min_distance"]) > 1.0 and summary["end_reason"] == "end_time"
    # the constant controller keeps speed and heading: the ego's speed never changes
    assert {r["ego_speed"] for r in trace} == {trace[0]["ego_speed"]}
    assert {r["ego_y"] for r in trace} == {trace[0]["ego_y"]}
    # no planner: its columns stay empty, never made up
    for column in ("g_prag", "replanned", "valence", "arousal", "emotion"):
        assert {r[column] for r in trace} == {""}
    assert summary["n_replans"] == "" and summary["min_valence"] == ""


def test_trace_layout(outcome):
    trace, _ = outcome("lateral_incursion", "compliant")
    header = list(trace[0])
    contract = list(TRACE_COLUMNS + TRACE_EXTRA_COLUMNS)
    assert header[:len(contract)] == contract  # every column, in the documented order
    assert header[len(contract):] == []  # the constant controller adds no columns of its own
    times = [float(r["time"]) for r in trace]
    assert times[0] == 0.0 and times[-1] == pytest.approx(12.0) and len(trace) == 61
    assert all(b - a == pytest.approx(0.2) for a, b in zip(times, times[1:]))
    assert [int(r["step"]) for r in trace] == list(range(61))
    first = trace[0]  # footprint centre and math heading, not SUMO's front bumper and angle
    assert num(first["ego_x"]) == pytest.approx(0.0, abs=1e-9) and num(first["ego_y"]) == -1.825
    assert num(first["ego_heading"]) == 0.0
    assert num(first["other_x"]) == pytest.approx(200.0) and abs(num(first["other_heading"])) == pytest.approx(math.pi)


def test_lateral_incursion_is_scripted_into_the_ego_lane(outcome):
    trace, summary = outcome("lateral_incursion", "noncompliant")
    ys = [num(r["other_y"]) for r in trace]
    assert ys[0] == pytest.approx(1.825) and ys[1] == pytest.approx(1.825)  # before the trigger (~0.3 s)
    assert ys[3] < 1.825 - 1e-3  # 0.6 s: under way
    assert min(ys) == pytest.approx(1.825 - 4.15)
    assert 0.0 < num(summary["first_conflict_time"]) < num(summary["collision_time"])


def test_ego_is_seen_by_sumo_drivers_at_the_junction(outcome, scenario_copy, tmp_path):
    """In the compliant intersection the other vehicle gives way to the ego driven by the plugin,
    and it does so because of the ego: with the ego starting late it does not slow down."""
    trace, summary = outcome("intersection", "compliant")

    def other_before_junction(rows):
        return [r for r in rows if r["other_id"] == "other" and num(r["other_y"]) < -8.0]

    speeds = [num(r["other_speed"]) for r in other_before_junction(trace)]
    assert min(speeds) < 6.0
    ego_cross = next(float(r["time"]) for r in trace if num(r["ego_x"]) > 1.75 + 2.1 + 0.86)
    other_enter = next(float(r["time"]) for r in trace if num(r["other_y"]) > -1.75 - 2.1 - 0.86)
    assert ego_cross < other_enter  # the ego has cleared the other's lane before it gets there
    assert summary["outcome"] == "no_conflict"

    # the same scenario with the ego starting 80 m further back: no foe to give way to
    cfg = scenario_copy("intersection", "compliant")
    routes = cfg.with_name("compliant.rou.xml")
    text, n = re.subn(r'(<vehicle id="ego"[^>]*?)departPos="87.1"', r'\1departPos="7.1"',
                      routes.read_text())
    assert n == 1
    routes.write_text(text)
    far_trace, _ = run_ok(cfg, tmp_path / "far")
    assert num(far_trace[0]["ego_x"]) == pytest.approx(-145.0)
    far_speeds = [num(r["other_speed"]) for r in other_before_junction(far_trace)]
    assert min(far_speeds) > 9.5


@pytest.mark.parametrize("name,variant", VARIANTS)
def test_sumo_controller_drives_the_ego(outcome, name, variant):
    trace, summary = outcome(name, variant, controller="sumo")
    assert summary["controller"] == "sumo"
    # SUMO's driver keeps its lane and speed: it neither evades the incursion nor expects the
    # priority violation, so the non-compliant variants are collisions, as with `constant`
    expected = "collision" if variant == "noncompliant" else "no_conflict"
    assert summary["outcome"] == expected
    if expected == "collision":
        assert trace[-1]["collision"] == "1" and summary["collision_with"] == "other"
        assert num(summary["collision_time"]) == num(trace[-1]["time"])
    else:
        assert {r["collision"] for r in trace} == {"0"} and summary["end_reason"] == "end_time"
        assert num(summary["min_distance"]) > 1.0
    assert all(r["ego_lane"] != "" for r in trace)  # SUMO keeps it on its lanes
    assert {r["ego_steer_rate"] for r in trace} == {""}  # SUMO has no steering rate to report


def test_same_seed_gives_byte_identical_outputs(tmp_path):
    cfg = SCENARIOS / "lateral_incursion" / "noncompliant.sumocfg"
    outs = []
    for i in range(2):
        out = tmp_path / f"run{i}"
        proc = run_cli("run", cfg, "--out", out, "--seed", 5, "--controller", "constant")
        assert proc.returncode == 0, proc.stderr
        outs.append(out)
    assert (outs[0] / "trace.csv").read_bytes() == (outs[1] / "trace.csv").read_bytes()
    s0, s1 = (read_csv(o / "summary.csv")[0] for o in outs)
    s0.pop("wall_seconds"), s1.pop("wall_seconds")  # the one column that measures the machine
    assert s0 == s1 and s0["seed"] == "5" and s0["run_id"].endswith("/seed5")


def test_cli_prints_where_the_outputs_are(tmp_path):
    proc = run_cli("run", SCENARIOS / "intersection" / "noncompliant.sumocfg", "--out", tmp_path,
                   "--controller", "constant")
    assert proc.returncode == 0, proc.stderr
    assert str(tmp_path / "trace.csv") in proc.stdout and str(tmp_path / "summary.csv") in proc.stdout
    assert "intersection/noncompliant/seed0: collision at t=" in proc.stdout


def test_the_ego_moves_as_its_plan_says(outcome):
    """With SUMO at 0.1 s and the driver at 0.2 s, a planning step moves the ego by one step of
    the driver's own model (docs/model.md, Kinematics): from one trace row to the next the
    ego's centre moves on the straight line of the Euler step, at the new speed along the old
    heading plus the new slip angle. Integrated in SUMO's two 0.1 s steps instead, it drifted
    by centimetres from that line wherever its heading changed (the swerve here)."""
    trace, _ = outcome("lateral_incursion", "noncompliant", "active_inference")
    rows = trace[:-1]  # the last row is the one after the end (or the collision)
    x, y, th, v, delta = (np.array([num(r[c]) for r in rows]) for c in
                          ("ego_x", "ego_y", "ego_heading", "ego_speed", "ego_delta"))
    dt = np.diff([num(r["time"]) for r in rows])
    assert np.allclose(dt, 0.2)
    beta = np.arctan(0.5 * np.tan(delta[1:]))
    np.testing.assert_allclose(np.diff(x), dt * v[1:] * np.cos(th[:-1] + beta), atol=1e-5)
    np.testing.assert_allclose(np.diff(y), dt * v[1:] * np.sin(th[:-1] + beta), atol=1e-5)
    assert np.abs(np.diff(th)).max() > 0.01  # it did turn
