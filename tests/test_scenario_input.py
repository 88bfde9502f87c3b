"""Scenario input that SUMO loads but the run cannot use is refused with one line and exit 2,
by ``run`` and ``check`` alike: a departure SUMO makes non-finite or off the lane, a vehicle size
that is not a finite positive number, a vehicle id used twice; and a scenario SUMO cannot load
is refused with SUMO's own reason."""
import os
import tempfile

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
