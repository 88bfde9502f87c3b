"""Scenario input that SUMO loads but the run cannot use is refused with one line and exit 2,
by ``run`` and ``check`` alike: a departure SUMO makes non-finite or off the lane, a vehicle size
that is not a finite positive number, a vehicle id used twice; and a scenario SUMO cannot load
is refused with SUMO's own reason."""

import pytest

from conftest import run_cli
from test_check import check, warnings
from test_cli_errors import assert_user_error, edit, run

EGO = r'(<vehicle id="ego"[^>]*?)departSpeed="17.88"'
OTHER = r'(<vehicle id="other"[^>]*?)departSpeed="17.88"'


@pytest.fixture
def li(scenario_copy):
    """The lateral incursion scenario's sumocfg and route file, copied for editing."""
    cfg = scenario_copy("lateral_incursion", "noncompliant")
    return cfg, cfg.with_name("noncompliant.rou.xml")


def check_error(cfg, *fragments):
    proc = check(cfg)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    errors = [ln for ln in warnings(proc) if ln.startswith("error:")] or proc.stderr.splitlines()
    assert len(errors) == 1 and all(f in errors[0] for f in fragments), (fragments, errors)


# -- vehicle ids -------------------------------------------------------------------------------

def test_duplicate_vehicle_id(li, tmp_path):
    cfg, routes = li
    edit(routes, r'<vehicle id="other"', '<vehicle id="ego"')
    fragments = ("noncompliant.rou.xml", "duplicate id 'ego'", "its own id")
    msg = assert_user_error(run(cfg, tmp_path / "o"), *fragments)
    assert "no ego vehicle" not in msg
    assert_user_error(run_cli("check", cfg), *fragments)


def test_duplicate_id_across_files_and_element_kinds(li, tmp_path):
    cfg, routes = li
    extra = cfg.with_name("extra.rou.xml")
    extra.write_text('<routes>\n  <flow id="other" type="car" route="westbound" begin="0" '
                     'end="5" number="2"/>\n</routes>\n')
    edit(cfg, r'value="noncompliant.rou.xml"', 'value="noncompliant.rou.xml, extra.rou.xml"')
    assert_user_error(run(cfg, tmp_path / "o"), "extra.rou.xml: duplicate id 'other'",
                      "a <flow> here and a <vehicle> before it in ", "noncompliant.rou.xml")


# -- vehicle sizes -----------------------------------------------------------------------------

@pytest.mark.parametrize("attribute, value", [("length", "nan"), ("length", "inf"),
                                              ("width", "nan"), ("width", "-inf"),
                                              ("width", "0")])
def test_vtype_size_that_is_not_a_finite_positive_number(li, tmp_path, attribute, value):
    cfg, routes = li
    size = {"length": "4.2", "width": "1.7", attribute: value}
    edit(routes, r'(\s*<vehicle id="ego")',
         rf'\n<vType id="bad" length="{size["length"]}" width="{size["width"]}"/>\1')
    edit(routes, r'<vehicle id="other" type="car"', '<vehicle id="other" type="bad"')
    fragments = ("noncompliant.rou.xml", "vType 'bad' (used by 'other')",
                 f"has {attribute} '{value}'", f'set {attribute}="..."')
    assert_user_error(run(cfg, tmp_path / "o"), *fragments)
    assert_user_error(run_cli("check", cfg), *fragments)


def test_other_vehicles_may_be_of_any_finite_positive_size(li, tmp_path):
    cfg, routes = li
    edit(routes, r'(\s*<vehicle id="ego")', r'\n<vType id="long" length="1000" width="0.01"/>\1')
    edit(routes, r'<vehicle id="other" type="car"', '<vehicle id="other" type="long"')
    proc = run(cfg, tmp_path / "o")
    assert proc.returncode == 0, proc.stderr


# -- the ego's departure -----------------------------------------------------------------------

@pytest.mark.parametrize("attribute, value, message", [
    ("departSpeed", "nan", "a speed of nan m/s"),
    ("departPos", "nan", "front bumper at nan m along its lane 'east_0' of 600 m"),
    ("departPosLat", "nan", "its centre at (nan, nan) m"),
    ("departPosLat", "100", "100.00 m beside the centre line of its lane 'east_0'"),
])
def test_ego_departure_that_is_not_finite_or_off_its_lane(li, tmp_path, attribute, value, message):
    """SUMO accepts these and inserts the ego with a speed or position that is nan (or beside
    the road): the driver cannot start from it, whichever controller drives."""
    cfg, routes = li
    replacement = (rf'\1departSpeed="{value}"' if attribute == "departSpeed" else
                   rf'\1departSpeed="17.88" {attribute}="{value}"')
    if attribute == "departPos":
        edit(routes, r'(<vehicle id="ego"[^>]*?)departPos="102.1"', rf'\1departPos="{value}"')
    else:
        edit(routes, EGO, replacement)
    out = tmp_path / "o"
    for controller in ("constant", "sumo"):
        assert_user_error(run_cli("run", cfg, "--out", out, "--controller", controller),
                          "noncompliant.rou.xml", "SUMO inserted the ego 'ego' with", message,
                          f"({attribute} '{value}')", f"set {attribute} to")
    assert not (out / "summary.csv").exists()


def test_check_reports_a_non_finite_departure(li):
    cfg, routes = li
    edit(routes, EGO, r'\1departSpeed="nan"')
    check_error(cfg, "noncompliant.rou.xml", "the ego 'ego'", "(departSpeed 'nan')")


def test_ego_at_the_end_of_its_lane_still_runs(li, tmp_path):
    """departPos="-1" is 1 m before the end of the edge, a position SUMO documents."""
    cfg, routes = li
    edit(routes, r'(<vehicle id="ego"[^>]*?)departPos="102.1"', r'\1departPos="-1"')
    proc = run(cfg, tmp_path / "o")
    assert proc.returncode == 0, proc.stderr


def test_other_vehicle_departing_with_a_speed_that_is_not_finite(li, tmp_path):
    cfg, routes = li
    edit(routes, OTHER, r'\1departSpeed="nan"')
    assert_user_error(run_cli("run", cfg, "--out", tmp_path / "o"), "noncompliant.rou.xml",
                      "vehicle 'other' (vType 'car') has speed nan", "departSpeed")


# -- SUMO's reason for not loading a scenario --------------------------------------------------

def test_step_length_below_sumo_minimum_names_sumo_reason(li, tmp_path):
    cfg, _ = li
    edit(cfg, r'<step-length value="0.1"/>', '<step-length value="0.0001"/>')
    msg = assert_user_error(run(cfg, tmp_path / "o"), "noncompliant.sumocfg",
                            "SUMO could not load the scenario", "the minimum step-length is 0.001")
    assert "Process Error" not in msg


def test_additional_file_sumo_refuses_names_sumo_reason(li, tmp_path):
    cfg, _ = li
    cfg.with_name("stops.add.xml").write_text(
        '<additional><busStop id="x" lane="nolane_0" startPos="1" endPos="10"/></additional>\n')
    edit(cfg, r'(\s*<route-files )', r'\n<additional-files value="stops.add.xml"/>\1')
    msg = assert_user_error(run(cfg, tmp_path / "o"), "SUMO could not load the scenario",
                            "The lane nolane_0 to use within the busStop 'x' is not known")
    assert "Process Error" not in msg
    check_error(cfg, "busStop 'x'")


def test_captured_sumo_errors_keep_their_location_lines():
    from aif_controller.cosim.sumo import _errors_in, _summary

    errors = _errors_in("Error:\n continued\n"
                        "Error: unexpected end of input\n In file 'a.add.xml'\n"
                        " At line/column 2/43.\n\nError: invalid byte\nError:  (At line/column 2/1).\n"
                        "Warning: ignored\n indented, not an error\n")
    assert errors == ["unexpected end of input In file 'a.add.xml' At line/column 2/43.",
                      "invalid byte (At line/column 2/1)."]
    assert _summary(["a", "b.", "c", "d", "e"]) == "a. b. c. (and 2 more SUMO errors)"
