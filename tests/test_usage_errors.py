"""Usage errors and parameter values take the one-line error form of every other bad input."""
import pytest

from aif_controller.cli import main
from aif_controller.errors import UserError
from aif_controller.model.params import resolve_params
from conftest import SCENARIOS, run_cli

LI = SCENARIOS / "lateral_incursion" / "noncompliant.sumocfg"


@pytest.mark.parametrize("args, names", [
    (("run", str(LI), "--out", "unused", "--seed", "abc"), ("run", "--seed", "abc")),
    (("run",), ("run", "required", "--out")),
    (("batch", str(LI), "--out", "unused", "--runs", "two"), ("batch", "--runs", "two")),
    (("nosuch",), ("nosuch", "choose from")),
    (("run", str(LI), "--out", "unused", "--zzz"), ("run", "unrecognized option --zzz")),
    (("run", str(LI), "extra", "--out", "unused"), ("run", "unrecognized arguments: extra")),
])
def test_a_usage_error_is_one_line_exit_2(args, names):
    proc = run_cli(*args)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2
    assert len(lines) == 1 and lines[0].startswith("aif-sumo: error: "), proc.stderr
    assert all(n in lines[0] for n in names) and "--help" in lines[0]


@pytest.mark.parametrize("args, line", [
    # the mistyped option is named before the missing --out it stands for
    (("run", "x.sumocfg", "--outt", "d"), "run: unrecognized option --outt; did you mean --out?"),
    (("run", "x.sumocfg", "--out", "d", "--sed=3"), "run: unrecognized option --sed; did you mean --seed?"),
    (("check", "x.sumocfg", "--controller", "sumo"),
     "check: unrecognized option --controller; see `aif-sumo check --help`"),
    (("batch", "x.sumocfg", "--out", "d", "--runz", "3"), "batch: unrecognized option --runz; did you mean --runs?"),
    (("sweep", "x.sumocfg", "--out", "d", "--vray", "a=1,2"), "sweep: unrecognized option --vray; did you mean --vary?"),
    (("--verison",), "unrecognized option --verison; did you mean --version?"),
    (("rnu", "x.sumocfg"), "unknown command 'rnu' (choose from run, check, batch, sweep, plot, "
                           "reproduce, params); did you mean run?"),
])
def test_a_mistyped_option_or_command_names_the_closest_one(args, line, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(list(args))
    lines = capsys.readouterr().err.strip().splitlines()
    assert exit_.value.code == 2 and lines == [f"aif-sumo: error: {line}"]


@pytest.mark.parametrize("args", [
    ("run", "x.sumocfg", "--ou", "d", "--seed", "-1"),  # a prefix and a negative number are argparse's
    ("run", "x.sumocfg", "--out", "d", "--set", "horizon=-3"),
    ("run", "x.sumocfg", "--out", "d", "--", "--outt"),  # after --, a word is an argument
])
def test_what_argparse_reads_is_not_called_a_mistyped_option(args, capsys):
    try:
        main(list(args))
    except SystemExit:
        pass
    assert "unrecognized option" not in capsys.readouterr().err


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


def test_params_lists_a_unit_and_a_meaning_for_every_parameter(capsys):
    """`aif-sumo params` prints each parameter's unit ("1" for a plain number, "count", "choice",
    ...) and its one-line meaning: none is blank."""
    from aif_controller.model.params import describe_parameters

    assert main(["params"]) == 0
    lines = capsys.readouterr().out.splitlines()
    header = lines[0]
    unit_at, default_at, meaning_at = (header.index(c) for c in ("unit", "default", "meaning"))
    rows = {line.split()[0]: line for line in lines[1:] if line.strip() and not line.startswith(("Also", "Set"))}
    assert sorted(rows) == sorted(name for name, _, _ in describe_parameters())
    for name, line in rows.items():
        assert line[unit_at:default_at].strip() and " " not in line[unit_at:default_at].strip(), name
        assert line[meaning_at - 2:meaning_at] == "  " and line[meaning_at:].strip(), name
