"""Bad input gives one line on stderr naming the file or parameter, exit code 2, no traceback;
SUMO failing mid-run gives exit code 3 and keeps the rows so far."""
import os
import re
import signal
import time

import pytest

from conftest import SCENARIOS, read_csv, run_cli

LI = SCENARIOS / "lateral_incursion" / "noncompliant.sumocfg"


def assert_user_error(proc, *fragments, code=2):
    assert proc.returncode == code, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("aif-sumo: error: ")
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


def run(cfg, out, *extra):
    return run_cli("run", cfg, "--out", out, "--controller", "constant", *extra)


def edit(path, pattern, replacement, count=1):
    text, n = re.subn(pattern, replacement, path.read_text(), count=count)
    assert n >= 1, pattern
    path.write_text(text)


def test_missing_sumocfg(tmp_path):
    assert_user_error(run(tmp_path / "nope.sumocfg", tmp_path / "o"), "nope.sumocfg", "not found")


def test_malformed_sumocfg_names_file_and_line(tmp_path):
    cfg = tmp_path / "bad.sumocfg"
    cfg.write_text('<configuration>\n  <input>\n    <net-file value="x.net.xml">\n  </input>\n'
                   '</configuration>\n')
    assert_user_error(run(cfg, tmp_path / "o"), "bad.sumocfg:4:", "malformed XML")


def test_missing_net(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    (tmp_path / "sumo_nets" / "two_lane_road" / "two_lane_road.net.xml").unlink()
    assert_user_error(run(cfg, tmp_path / "o"), "two_lane_road.net.xml", "net file not found")


def test_broken_net(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    net = tmp_path / "sumo_nets" / "two_lane_road" / "two_lane_road.net.xml"
    net.write_text(net.read_text()[:700])  # truncated mid-file
    assert_user_error(run(cfg, tmp_path / "o"), "two_lane_road.net.xml", "malformed XML")


def test_not_a_net(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    net = tmp_path / "sumo_nets" / "two_lane_road" / "two_lane_road.net.xml"
    net.write_text('<net version="1.20"></net>\n')
    assert_user_error(run(cfg, tmp_path / "o"), "two_lane_road.net.xml", "no edges")


def test_net_without_a_lane_for_passenger_cars(scenario_copy, tmp_path):
    # SUMO drives a truck there; the driver model needs lanes a car may use
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    net = tmp_path / "sumo_nets" / "two_lane_road" / "two_lane_road.net.xml"
    edit(net, r'<lane id="(\w+)" index="0"', r'<lane id="\1" index="0" allow="truck"', count=0)
    edit(tmp_path / "scenarios" / "lateral_incursion" / "noncompliant.rou.xml",
         'vClass="passenger"', 'vClass="truck"', count=0)
    for controller in ("active_inference", "constant"):
        proc = run_cli("run", cfg, "--out", tmp_path / controller, "--controller", controller)
        assert_user_error(proc, "two_lane_road.net.xml", "lanes for passenger cars")


def test_malformed_route_file(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    edit(cfg.with_name("noncompliant.rou.xml"), r"</routes>", "</route>")
    assert_user_error(run(cfg, tmp_path / "o"), "noncompliant.rou.xml:", "malformed XML")


def test_route_without_ego_says_how_to_mark_one(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    edit(cfg.with_name("noncompliant.rou.xml"), r'<param key="aif.controller"[^>]*/>', "")
    assert_user_error(run(cfg, tmp_path / "o"), "noncompliant.rou.xml", "no ego vehicle",
                      '<param key="aif.controller" value="active_inference"/>', "--ego")


def test_two_egos(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    edit(cfg.with_name("noncompliant.rou.xml"), r'(<vehicle id="other"[^>]*>)',
         r'\1<param key="aif.controller" value="active_inference"/>')
    msg = assert_user_error(run(cfg, tmp_path / "o"), "noncompliant.rou.xml", "2 vehicles carry aif.controller")
    assert "ego" in msg and "other" in msg
    # --ego resolves the ambiguity
    proc = run(cfg, tmp_path / "o", "--ego", "ego")
    assert proc.returncode == 0, proc.stderr


def test_unknown_ego_id(tmp_path):
    line = assert_user_error(run(LI, tmp_path / "o", "--ego", "ghost"), "--ego ghost",
                             "noncompliant.rou.xml", "marked with aif.controller: 'ego'")
    assert "did you mean" not in line and "'other'" not in line


def test_unknown_ego_id_lists_the_marked_vehicles_and_the_closest_id(scenario_copy):
    from aif_controller.cosim.scenario import load_scenario
    from aif_controller.errors import UserError

    cfg = scenario_copy("lateral_incursion", "noncompliant")
    edit(cfg.with_name("noncompliant.rou.xml"), r'(<vehicle id="other"[^>]*>)',
         r'\1<param key="aif.controller" value="sumo"/>')
    with pytest.raises(UserError) as err:
        load_scenario(cfg, ego="othr")
    assert str(err.value).endswith("did you mean 'other'? marked with aif.controller: 'ego', 'other'")


def test_unknown_ego_id_without_a_marked_one_lists_the_ids_in_file_order(scenario_copy):
    from aif_controller.cosim.scenario import EGO_IDS_SHOWN, load_scenario
    from aif_controller.errors import UserError

    cfg = scenario_copy("lateral_incursion", "noncompliant")
    routes = cfg.with_name("noncompliant.rou.xml")
    edit(routes, r'<param key="aif.controller"[^>]*/>', "")
    ids = [f"car{k}" for k in (9, 3, 12, 1, 7, 10, 2, 11, 5, 4)]  # not in sorted order, as text or number
    edit(routes, r"</routes>", "".join(f'<vehicle id="{v}" type="car" route="eastbound" '
                                       f'depart="{k}"/>' for k, v in enumerate(ids)) + "</routes>")
    with pytest.raises(UserError) as err:
        load_scenario(cfg, ego="nobody")
    every = ["ego", "other", *ids]
    shown = ", ".join(repr(v) for v in every[:EGO_IDS_SHOWN])
    assert str(err.value).endswith(f"none is marked with aif.controller; vehicles in file order: "
                                   f"{shown}, ... ({len(every)} in all)")


def test_ego_departing_after_the_end(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    edit(cfg.with_name("noncompliant.rou.xml"), r'(<vehicle id="ego"[^>]*?)depart="0"', r'\1depart="100"')
    edit(cfg.with_name("noncompliant.rou.xml"), r'(<vehicle id="other"[^>]*?)depart="0"', r'\1depart="100"')
    assert_user_error(run(cfg, tmp_path / "o"), "noncompliant.rou.xml", "'ego' departs at 100 s",
                      "never depart")


def test_ego_arrival_position_that_is_not_a_number(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    edit(cfg.with_name("noncompliant.rou.xml"), r'(<vehicle id="ego"[^>]*?)depart="0"',
         r'\1depart="0" arrivalPos="end"')
    assert_user_error(run(cfg, tmp_path / "o"), "noncompliant.rou.xml", "arrivalPos 'end'",
                      "'max' or 'random'")


def test_ego_that_sumo_cannot_insert(scenario_copy, tmp_path):
    """A parked vehicle blocks the ego's start for the whole run: it never departs."""
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    routes = cfg.with_name("noncompliant.rou.xml")
    edit(routes, r'(\s*<vehicle id="ego")',
         r'\n<vehicle id="blocker" type="car" route="eastbound" depart="0" departPos="102.1" '
         r'departSpeed="0"><stop lane="east_0" endPos="103" duration="1000"/></vehicle>\1')
    out = tmp_path / "o"
    assert_user_error(run(cfg, out, "--ego", "ego"), "'ego' never departed", "noncompliant.sumocfg")
    assert not (out / "summary.csv").exists() and not (out / "trace.csv").exists()


@pytest.mark.parametrize("size, message", [(("0.001", "1.72"), "length 0.001 m"),
                                           (("4.2", "50"), "width 50 m"),
                                           (("40", "1.72"), "length 40 m")])
def test_ego_of_an_absurd_size(scenario_copy, tmp_path, size, message):
    """An ego the driver model is not built for (its vType's length or width out of range) is
    bad input, whichever controller drives it; another vehicle of that size is SUMO's affair."""
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    routes = cfg.with_name("noncompliant.rou.xml")
    edit(routes, r'(\s*<vehicle id="ego")',
         rf'\n<vType id="odd" length="{size[0]}" width="{size[1]}"/>\1')
    text = routes.read_text()
    routes.write_text(text.replace('<vehicle id="ego" type="car"', '<vehicle id="ego" type="odd"'))
    out = tmp_path / "o"
    assert_user_error(run(cfg, out), "noncompliant.rou.xml", f"'ego' has {message}",
                      "vType 'odd'", f"set the vType's {message.split()[0]}")
    assert not (out / "summary.csv").exists()
    routes.write_text(text.replace('<vehicle id="other" type="car"',
                                   '<vehicle id="other" type="odd"'))
    assert run(cfg, tmp_path / "o2").returncode == 0


def test_unknown_set_name(tmp_path):
    assert_user_error(run(LI, tmp_path / "o", "--set", "horizn=10"), "--set", "'horizn'",
                      "did you mean 'horizon'")


def test_wrong_typed_set_value(tmp_path):
    assert_user_error(run(LI, tmp_path / "o", "--set", "particles=lots"), "--set", "'particles'",
                      "expects an integer", "'lots'")


def test_unknown_route_param_names_route_file(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    edit(cfg.with_name("noncompliant.rou.xml"), r'<param key="aif.v_des"', '<param key="aif.v_dez"')
    assert_user_error(run(cfg, tmp_path / "o"), "noncompliant.rou.xml", "vehicle 'ego'", "'v_dez'")


def test_bad_maneuver_param_names_route_file(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    edit(cfg.with_name("noncompliant.rou.xml"), r'aif\.maneuver\.duration" value="2.5"',
         'aif.maneuver.duration" value="-2"')
    assert_user_error(run(cfg, tmp_path / "o"), "noncompliant.rou.xml", "vehicle 'other'",
                      "aif.maneuver.duration", "in (0, 60]")
    edit(cfg.with_name("noncompliant.rou.xml"), r'aif\.maneuver\.duration"', 'aif.maneuver.durtion"')
    assert_user_error(run(cfg, tmp_path / "o"), "unknown manoeuvre parameter 'aif.maneuver.durtion'")


def test_step_length_must_divide_dt(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    edit(cfg, r'<step-length value="0.1"/>', '<step-length value="0.15"/>')
    assert_user_error(run(cfg, tmp_path / "o"), "noncompliant.sumocfg", "does not divide", "dt = 0.2")


def test_unknown_controller(tmp_path):
    assert_user_error(run_cli("run", LI, "--out", tmp_path, "--controller", "autopilot"),
                      "--controller autopilot", "constant")


def test_default_controller_is_active_inference(tmp_path):
    import importlib.util
    if importlib.util.find_spec("aif_controller.cosim.active_inference") is not None:
        pytest.skip("the active inference controller is installed; its own tests cover it")
    assert_user_error(run_cli("run", LI, "--out", tmp_path), "active_inference", "--controller constant")


def test_sumo_failure_mid_run_keeps_the_rows(tmp_path):
    out = tmp_path / "o"
    proc = run_cli("run", LI, "--out", out, "--controller", "constant",
                   env={"AIF_SUMO_FAULT_AT_STEP": "25"})
    msg = assert_user_error(proc, "SUMO failed at t=", "fault injected", code=3)
    assert "trace.incomplete.csv" in msg
    rows = read_csv(out / "trace.incomplete.csv")
    assert len(rows) == 12 and rows[-1]["time"] == "2.2"  # step 25 is in planning step 12 (2.4 s)
    assert not (out / "trace.csv").exists() and not (out / "summary.csv").exists()


def test_a_failed_run_leaves_no_stale_outputs(tmp_path):
    out = tmp_path / "o"
    assert run(LI, out).returncode == 0 and (out / "summary.csv").exists()
    proc = run_cli("run", LI, "--out", out, "--controller", "constant", env={"AIF_SUMO_FAULT_AT_STEP": "3"})
    assert proc.returncode == 3
    assert not (out / "summary.csv").exists() and not (out / "trace.csv").exists()


def test_params_lists_every_parameter():
    from aif_controller.model.params import describe_parameters
    proc = run_cli("params")
    assert proc.returncode == 0, proc.stderr
    for name, _, value in describe_parameters():
        assert re.search(rf"^{name}\s", proc.stdout, re.M), name
    # name, group, valid range, unit, default and meaning, from the field's declaration
    assert re.search(r"^horizon\s+driver\s+\[1, 150\]\s+steps\s+30\s+H, actions per policy", proc.stdout,
                     re.M)
    assert re.search(r"^v_des\s+driver\s+\[0, 70\] or nan\s+m/s\s+nan\s+desired speed",
                     proc.stdout, re.M)


def test_keyboard_interrupt_exits_130_quietly(monkeypatch, capsys):
    from aif_controller import cli
    from aif_controller.cosim import runner

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "run_scenario", interrupted)
    assert cli.main(["run", str(LI), "--out", "unused", "--controller", "constant"]) == 130
    assert "Traceback" not in capsys.readouterr().err


@pytest.mark.parametrize("signum,code,line", [(signal.SIGINT, 130, "aif-sumo: interrupted"),
                                               (signal.SIGTERM, 143, "aif-sumo: terminated (SIGTERM)")])
@pytest.mark.parametrize("turned_into", [RuntimeError, SystemError])
def test_a_signal_that_a_library_turns_into_another_error_still_exits_by_the_signal(
        monkeypatch, capsys, python_sigint, signum, code, line, turned_into):
    # numba, interrupted while it compiles or caches a kernel, reports the KeyboardInterrupt as
    # a RuntimeError ("no compiled object yet") or a SystemError ("returned a result with an
    # exception set")
    from aif_controller import cli
    from aif_controller.cosim import runner

    def swallowed(*args, **kwargs):
        try:
            os.kill(os.getpid(), signum)
            time.sleep(5)  # the handler raises here
        except KeyboardInterrupt:
            raise turned_into("no compiled object yet") from None

    monkeypatch.setattr(runner, "run_scenario", swallowed)
    assert cli.main(["run", str(LI), "--out", "unused", "--controller", "constant"]) == code
    assert capsys.readouterr().err.strip().splitlines() == [line]


def test_usage_errors_are_argparse_exit_2():
    proc = run_cli("run")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
