"""Finished results survive bad input: a run or batch refused with exit 2 leaves the results
already in its output directory as they were, and says why in one line."""
import pytest

from test_cli_errors import LI, assert_user_error, edit, run


def result_bytes(out, names=("trace.csv", "summary.csv")):
    return {name: (out / name).read_bytes() for name in names}


def bad_additional(cfg):
    """The scenario with an additional file SUMO refuses at load (a stop on no lane)."""
    cfg.with_name("add.xml").write_text(
        '<additional><busStop id="x" lane="nolane_0" startPos="1" endPos="10"/></additional>\n')
    edit(cfg, r'(<route-files value="[^"]*"/>)', r'\1<additional-files value="add.xml"/>')
    return cfg


def blocked_ego(cfg):
    """The scenario with a parked vehicle on the ego's start: the ego never departs."""
    edit(cfg.with_name("noncompliant.rou.xml"), r'(\s*<vehicle id="ego")',
         r'\n<vehicle id="blocker" type="car" route="eastbound" depart="0" departPos="102.1" '
         r'departSpeed="0"><stop lane="east_0" endPos="103" duration="1000"/></vehicle>\1')
    return cfg


@pytest.mark.parametrize("damage, fragment", [(bad_additional, "SUMO could not load"),
                                              (blocked_ego, "never departed")])
def test_a_run_refused_before_it_starts_keeps_the_earlier_results(scenario_copy, tmp_path,
                                                                  damage, fragment):
    out = tmp_path / "o"
    assert run(LI, out).returncode == 0
    before = result_bytes(out)
    cfg = damage(scenario_copy("lateral_incursion", "noncompliant"))
    assert_user_error(run(cfg, out, "--ego", "ego"), fragment)
    assert result_bytes(out) == before
