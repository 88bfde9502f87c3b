"""Usage errors and parameter values take the one-line error form of every other bad input."""
import pytest

from aif_controller.errors import UserError
from aif_controller.model.params import resolve_params
from conftest import SCENARIOS, run_cli

LI = SCENARIOS / "lateral_incursion" / "noncompliant.sumocfg"


@pytest.mark.parametrize("args, names", [
    (("run", str(LI), "--out", "unused", "--seed", "abc"), ("run", "--seed", "abc")),
    (("run",), ("run", "required", "--out")),
    (("batch", str(LI), "--out", "unused", "--runs", "two"), ("batch", "--runs", "two")),
    (("nosuch",), ("nosuch", "choose from")),
])
def test_a_usage_error_is_one_line_exit_2(args, names):
    proc = run_cli(*args)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2
    assert len(lines) == 1 and lines[0].startswith("aif-sumo: error: "), proc.stderr
    assert all(n in lines[0] for n in names) and "--help" in lines[0]


@pytest.mark.parametrize("name, text", [("horizon", "1_0"), ("dt", "0.2_0"),
                                        ("v_des", "1_7.5")])
def test_a_number_with_an_underscore_is_refused(name, text):
    # Python's int() and float() read "1_0" as 10
    with pytest.raises(UserError, match=f"parameter '{name}' expects"):
        resolve_params([(name, text, "--set")])


def test_plain_numbers_still_parse():
    p = resolve_params([("horizon", "10", "--set"), ("dt", "0.1", "--set"),
                        ("v_des", " 17.5 ", "--set")])
    assert (p.driver.horizon, p.driver.dt, p.driver.v_des) == (10, 0.1, 17.5)


def test_a_bad_grid_point_is_named_by_its_values_not_by_a_scratch_copy(tmp_path):
    out = tmp_path / "sweep"
    proc = run_cli("sweep", str(LI), "--vary", "vehicle:ego:param:aif.horizon=10,9999",
                   "--runs", "1", "--jobs", "1", "--out", str(out))
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "--vary grid point vehicle:ego:param:aif.horizon=9999: noncompliant.rou.xml" in lines[0]
    assert "aif-sweep-" not in lines[0] and not out.exists()
