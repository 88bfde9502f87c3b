"""Finished results survive bad input: a run or batch refused with exit 2 leaves the results
already in its output directory as they were, and says why in one line."""
import shutil

import pytest

from aif_controller import cli
from conftest import SCENARIOS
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


@pytest.mark.parametrize("command", [["batch"], ["sweep", "--vary", "v_des=10,12"]])
@pytest.mark.parametrize("setting, fragment", [("horizon=0", "horizon must be in"),
                                               ("nosuch=1", "unknown parameter 'nosuch'"),
                                               ("horizon=x", "expects an integer")])
def test_batch_with_a_bad_set_fails_before_writing(tmp_path, capsys, command, setting, fragment):
    out = tmp_path / "b"
    code = cli.main([command[0], str(LI), *command[1:], "--runs", "1", "--jobs", "1", "--out",
                     str(out), "--controller", "constant", "--no-progress", "--set", setting])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("aif-sumo: error: --set") and fragment in err[0]
    assert not out.exists()


@pytest.mark.parametrize("paper", ["emotion", "collision-avoidance"])
def test_reproduce_with_a_bad_set_fails_before_writing(tmp_path, capsys, paper):
    out = tmp_path / "r"
    extra = ["--only", "lead_vehicle_braking/v10_*"] if paper == "collision-avoidance" else []
    code = cli.main(["reproduce", "--paper", paper, "--out", str(out), "--runs", "2", "--jobs", "1",
                     "--no-progress", "--set", "horizon=0", *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("aif-sumo: error: --set") and "horizon must be in" in err[0]
    assert not out.exists()


def test_a_set_valid_with_the_scenarios_own_params_is_accepted(scenario_copy, tmp_path):
    """``--set`` is checked together with the ego's ``aif.*`` params, as ``run`` checks it."""
    from aif_controller.experiments.batch import check_overrides

    cfg = scenario_copy("lateral_incursion", "noncompliant")
    edit(cfg.with_name("noncompliant.rou.xml"), r'(<vehicle id="ego"[^>]*>)',
         r'\1<param key="aif.horizon" value="40"/>')
    check_overrides([cfg], None, [("cem_knots", "35", "--set")])
    with pytest.raises(cli.UserError, match="--set"):
        check_overrides([SCENARIOS / "lateral_incursion" / "compliant.sumocfg"], None,
                        [("cem_knots", "35", "--set")])


@pytest.fixture(scope="module")
def finished_batch(tmp_path_factory):
    """A finished batch directory (two runs) to copy and damage."""
    from aif_controller.experiments.batch import run_batch

    out = tmp_path_factory.mktemp("batch") / "b"
    run_batch([LI], runs=2, jobs=1, out=out, controller="constant", progress=False)
    return out


def snapshot(out):
    return {p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


SEED0 = "runs/lateral_incursion/noncompliant/seed0"


def as_directory(path):
    path.unlink()
    path.mkdir()


def as_file(path):
    shutil.rmtree(path)
    path.write_text("")


@pytest.mark.parametrize("name, damage, found", [
    ("summary.csv", as_directory, "is a directory"), ("traces.csv", as_directory, "is a directory"),
    ("batch.json", as_directory, "is a directory"),
    (f"{SEED0}/summary.csv", as_directory, "is a directory"),
    (f"{SEED0}/complete.json", as_directory, "is a directory"),
    (f"{SEED0}/trace.csv", as_directory, "is a directory"),
    (SEED0, as_file, "is a file"), ("runs", as_file, "is a file")])
def test_resuming_a_damaged_batch_directory_is_refused_untouched(finished_batch, tmp_path, capsys,
                                                                 name, damage, found):
    out = tmp_path / "b"
    shutil.copytree(finished_batch, out)
    damage(out / name)
    before = snapshot(out)
    code = cli.main(["batch", str(LI), "--runs", "2", "--jobs", "1", "--out", str(out),
                     "--controller", "constant", "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(f"aif-sumo: error: {out / name}: {found}") and "remove it" in err[0]
    assert snapshot(out) == before


def test_a_run_refuses_a_directory_in_place_of_its_trace(tmp_path):
    out = tmp_path / "o"
    assert run(LI, out).returncode == 0
    as_directory(out / "trace.csv")
    before = result_bytes(out, ("summary.csv",))
    assert_user_error(run(LI, out), f"{out / 'trace.csv'}: is a directory", "remove it")
    assert result_bytes(out, ("summary.csv",)) == before
