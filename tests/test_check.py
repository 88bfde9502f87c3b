"""``aif-sumo check``: the report of a clean scenario, and every warning, each with its exit code."""
import re
import subprocess

import pytest

from conftest import SCENARIOS, netconvert, run_cli


def edit(path, pattern, replacement):
    text, n = re.subn(pattern, replacement, path.read_text(), count=1)
    assert n == 1, pattern
    path.write_text(text)


def check(cfg, *extra):
    proc = run_cli("check", cfg, *extra)
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc


def warnings(proc):
    return [ln for ln in proc.stdout.splitlines() if ln.startswith(("warning:", "error:"))]


def test_clean_scenario_report():
    proc = check(SCENARIOS / "intersection" / "noncompliant.sumocfg", "--set", "horizon=20")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout
    assert "ego: 'ego' in" in out and 'marked with <param key="aif.controller"' in out
    assert "horizon = 20 (default 30; from --set)" in out
    assert re.search(r"v_des = 10 \(default nan; from .*noncompliant.rou.xml: vehicle 'ego' param 'aif.v_des'\)", out)
    assert "jmIgnoreFoeProb=1 (vType)" in out and "junctionModel.ignoreIDs=ego (vehicle param)" in out
    assert "scripted manoeuvres: none" in out and out.rstrip().endswith("no warnings")
    assert not warnings(proc)


def test_maneuver_and_ego_option(scenario_copy):
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    edit(cfg.with_name("noncompliant.rou.xml"), r'speedDev="0"/>',
         'speedDev="0"><param key="aif.horizon" value="25"/></vType>')
    proc = check(cfg, "--ego", "ego")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "chosen with --ego" in proc.stdout
    assert "horizon = 25 (default 30; from " in proc.stdout and "vType 'car' param 'aif.horizon'" in proc.stdout
    assert "other: lateral_incursion, starts when its time-to-collision with the ego falls to 5.15 s" in proc.stdout


def test_step_length_that_does_not_divide_dt(scenario_copy):
    cfg = scenario_copy("lateral_incursion", "compliant")
    edit(cfg, r'<step-length value="0.1"/>', '<step-length value="0.15"/>')
    proc = check(cfg)
    assert proc.returncode == 2  # the run refuses it, so it is also an error
    w = warnings(proc)
    assert any(ln.startswith("warning:") and "step-length 0.15 s does not divide" in ln for ln in w), w
    assert any(ln.startswith("error:") for ln in w), w


def test_vtype_without_width(scenario_copy):
    cfg = scenario_copy("lateral_incursion", "compliant")
    edit(cfg.with_name("compliant.rou.xml"), r' width="1.72"', "")
    proc = check(cfg)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert [ln for ln in warnings(proc) if "vType 'car' has no width" in ln], warnings(proc)


def test_ego_that_never_meets_another_vehicle(scenario_copy):
    cfg = scenario_copy("lateral_incursion", "compliant")
    # the other car starts behind the ego (centre x = -50) and drives away from it, westbound
    edit(cfg.with_name("compliant.rou.xml"), r'departPos="302.1"', 'departPos="552.1"')
    proc = check(cfg)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert [ln for ln in warnings(proc) if "never meets another vehicle" in ln], warnings(proc)


def test_ego_route_not_connected(scenario_copy):
    cfg = scenario_copy("intersection", "compliant")
    edit(cfg.with_name("compliant.rou.xml"), r'edges="west_in east_out"', 'edges="west_in south_in"')
    proc = check(cfg)
    w = warnings(proc)
    assert [ln for ln in w if "route is not connected: no connection from edge 'west_in' to edge 'south_in'" in ln], w
    assert proc.returncode == 2  # SUMO refuses such a route: the dry run fails too


def test_net_built_without_disable_normalization(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "compliant")
    net_dir = tmp_path / "sumo_nets" / "two_lane_road"
    subprocess.run([netconvert(), "--node-files", "two_lane_road.nod.xml", "--edge-files",
                    "two_lane_road.edg.xml", "--no-turnarounds", "--precision", "3",
                    "--output-file", "normalized.net.xml"], cwd=net_dir, check=True,
                   capture_output=True)
    edit(cfg, r"two_lane_road\.net\.xml", "normalized.net.xml")
    proc = check(cfg)
    w = warnings(proc)
    assert [ln for ln in w if "built without --offset.disable-normalization" in ln and "(100, " in ln], w
    assert proc.returncode == 1, proc.stdout


def test_error_before_sumo_is_one_line(tmp_path):
    proc = check(tmp_path / "missing.sumocfg")
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
