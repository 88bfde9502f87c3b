"""Every bad input the command line can meet ends in one line on stderr and a documented exit code
(README "Exit codes"): SUMO options a scenario may not set, output directories, step lengths,
absurd parameters and manoeuvres, damaged batch files and CSVs. Most run in this process through
``cli.main``; SUMO is started only where the check needs it, with the ``constant`` controller."""
from __future__ import annotations

import gzip
import re
import shutil
from pathlib import Path

import pytest

from aif_controller import cli
from aif_controller.cosim.outputs import claim_directory
from aif_controller.cosim.scenario import check_sumo_options, load_scenario
from aif_controller.errors import UserError
from aif_controller.model.params import RANGES, Params, resolve_params
from conftest import NETS, SCENARIOS, read_csv, run_cli

LI = SCENARIOS / "lateral_incursion" / "noncompliant.sumocfg"


def main(capfd, *args) -> tuple[int, list[str]]:
    """``aif-sumo ARGS`` in this process: the exit code and the lines on stderr."""
    try:
        code = cli.main([str(a) for a in args])
    except SystemExit as exc:  # argparse
        code = exc.code
    err = capfd.readouterr().err
    assert "Traceback" not in err
    return code, [ln for ln in err.splitlines() if ln.strip()]


def assert_error(capfd, code, *args_and_fragments):
    args = [a for a in args_and_fragments if not isinstance(a, tuple)]
    fragments = next((a for a in args_and_fragments if isinstance(a, tuple)), ())
    got, lines = main(capfd, *args)
    assert got == code, (got, lines)
    assert len(lines) == 1 and lines[0].startswith("aif-sumo: error: "), lines
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


@pytest.fixture
def li(tmp_path):
    """A copy of the non-compliant lateral incursion, ended at 3 s (cheap to run)."""
    dst = tmp_path / "scenarios" / "lateral_incursion"
    shutil.copytree(SCENARIOS / "lateral_incursion", dst)
    shutil.copytree(NETS, tmp_path / "sumo_nets")
    cfg = dst / "noncompliant.sumocfg"
    cfg.write_text(cfg.read_text().replace('<end value="12"/>', '<end value="3"/>'))
    return cfg


def add_option(cfg: Path, name: str, value: str) -> Path:
    text = cfg.read_text()
    assert "</time>" in text
    cfg.write_text(text.replace("</time>", f'    <{name} value="{value}"/>\n    </time>'))
    return cfg


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))


# -- SUMO options a sumocfg may not set -------------------------------------------------------
@pytest.mark.parametrize("name,value,why", [
    ("remote-port", "8813", "TraCI server"), ("num-clients", "2", "TraCI server"),
    ("start", "true", "sumo-gui"), ("delay", "100", "sumo-gui"),
    ("gui-settings-file", "x.xml", "sumo-gui"), ("fcd-output", "/tmp/fcd.xml", "outside the run"),
    ("tripinfo-output", "t.xml", "outside the run"), ("netstate-dump", "n.xml", "outside the run"),
    ("log", "l.txt", "outside the run"), ("save-configuration", "c.sumocfg", "exit"),
    ("save-state.times", "1", "outside the run"), ("random", "true", "--seed"),
])
def test_sumocfg_options_that_open_ports_or_write_elsewhere_are_refused(li, name, value, why, capfd,
                                                                        tmp_path):
    add_option(li, name, value)
    assert_error(capfd, 2, "run", li, "--out", tmp_path / "o", "--controller", "constant",
                 (f"<{name}>", why))


def test_the_option_check_takes_a_gui_runs_allowances(tmp_path):
    cfg = tmp_path / "x.sumocfg"
    options = {"start": "true", "delay": "50", "net-file": "n.net.xml"}
    with pytest.raises(UserError, match="<start>"):
        check_sumo_options(options, cfg)
    check_sumo_options(options, cfg, allow=frozenset({"start", "delay"}))


def test_remote_port_fails_at_once_rather_than_listening(li, tmp_path):
    add_option(li, "remote-port", "0")
    proc = run_cli("run", li, "--out", tmp_path / "o", timeout=60)
    assert proc.returncode == 2 and "<remote-port>" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_sumo_reason_is_in_the_load_error(li, capfd, tmp_path):
    """SUMO reports a bad option value and loads on without it: bad input, in SUMO's words."""
    add_option(li, "lateral-resolution", "abc")
    assert_error(capfd, 2, "run", li, "--out", tmp_path / "o", "--controller", "constant",
                 ("lateral-resolution", "'abc' is not a valid float"))


# -- output directories ------------------------------------------------------------------------
def test_a_held_run_directory_is_refused(capfd, tmp_path):
    out = tmp_path / "o"
    with claim_directory(out):
        assert_error(capfd, 2, "run", LI, "--out", out, "--controller", "constant",
                     ("another aif-sumo run",))
    assert not (out / "trace.csv").exists()


def test_a_held_batch_directory_is_refused(capfd, tmp_path):
    out = tmp_path / "b"
    with claim_directory(out):
        assert_error(capfd, 2, "batch", LI, "--runs", "1", "--jobs", "1", "--out", out,
                     "--controller", "constant", "--no-progress", ("another aif-sumo run",))


@pytest.mark.parametrize("where", ["", "/dev/null", "/proc/aif-sumo/x", "under-a-file"])
def test_output_paths_that_cannot_be_created(where, capfd, tmp_path):
    if where == "under-a-file":
        (tmp_path / "file").write_text("x")
        where = str(tmp_path / "file" / "sub")
    assert_error(capfd, 2, "run", LI, "--out", where, "--controller", "constant", ("--out",))


# -- step length and time ----------------------------------------------------------------------
def test_a_step_length_sumo_rounds_is_refused(li, capfd, tmp_path):
    edit(li, '<step-length value="0.1"/>', '<step-length value="0.0666666666"/>')
    assert_error(capfd, 2, "run", li, "--out", tmp_path / "o", "--controller", "constant",
                 ("step-length 0.067", "dt = 0.2"))


def test_dt_longer_than_the_scenario_is_refused(li, capfd, tmp_path):
    edit(li, '<end value="3"/>', '<end value="0.6"/>')
    assert_error(capfd, 2, "run", li, "--out", tmp_path / "o", "--controller", "constant",
                 "--set", "dt=1", "--set", "horizon=10", ("less than one planning step",))


# -- parameters --------------------------------------------------------------------------------
@pytest.mark.parametrize("assignment,name", [
    ("dt=inf", "dt"), ("emotion_window=30", "emotion_window"), ("v_des=inf", "v_des"),
    ("v_des=-3", "v_des"), ("horizon=1000000", "horizon"), ("g_collision=nan", "g_collision"),
    ("particles=100000", "particles"), ("norm_candidates=257", "norm_candidates"),
    ("dt=0.0005", "dt"), ("surprise_rate=-1", "surprise_rate"), ("horizon=1.5", "horizon"),
])
def test_absurd_set_values_are_refused_naming_the_parameter(assignment, name, capfd, tmp_path):
    line = assert_error(capfd, 2, "run", LI, "--out", tmp_path / "o", "--set", assignment,
                        ("--set", name))
    assert not (tmp_path / "o").exists(), line  # refused before anything is written


def test_one_step_is_bounded_in_memory_and_time():
    resolve_params([("particles", "1000", "--set"), ("cem_samples", "100", "--set")])
    with pytest.raises(UserError, match=r"--set: cem_samples × horizon × particles must be at most"):
        resolve_params([("particles", "1000", "--set"), ("cem_samples", "200", "--set")])
    with pytest.raises(UserError, match=r"particles × norm_candidates"):
        resolve_params([("particles", "1000", "--set"), ("norm_candidates", "64", "--set")])


def test_every_numeric_parameter_has_a_documented_range(capfd):
    import dataclasses

    p = Params()
    for group in (p.driver, p.emotion):
        for f in dataclasses.fields(group):
            value = getattr(group, f.name)
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                assert f.name in RANGES and value in RANGES[f.name], f.name
    code, _ = main(capfd, "params")
    assert code == 0


@pytest.mark.parametrize("seed", ["-1", "2147483648"])
def test_seed_outside_sumos_range(seed, capfd, tmp_path):
    assert_error(capfd, 2, "run", LI, "--out", tmp_path / "o", "--seed", seed,
                 ("--seed", "[0, 2147483647]"))


# -- the route file ----------------------------------------------------------------------------
def test_a_disconnected_ego_route_is_bad_input_naming_the_route_file(li, capfd, tmp_path):
    edit(li.with_name("noncompliant.rou.xml"), '<route id="eastbound" edges="east"/>',
         '<route id="eastbound" edges="east west"/>')
    assert_error(capfd, 2, "run", li, "--out", tmp_path / "o", "--controller", "constant",
                 ("noncompliant.rou.xml", "No connection between edge"))


def test_an_impossible_depart_lane_is_bad_input_naming_the_route_file(li, capfd, tmp_path):
    edit(li.with_name("noncompliant.rou.xml"), 'departLane="0"', 'departLane="5"')
    assert_error(capfd, 2, "run", li, "--out", tmp_path / "o", "--controller", "constant",
                 ("noncompliant.rou.xml", "departLane"))


def test_maneuver_keys_without_a_maneuver_are_an_error(li, capfd, tmp_path):
    edit(li.with_name("noncompliant.rou.xml"),
         '<param key="aif.maneuver" value="lateral_incursion"/>', '')
    assert_error(capfd, 2, "run", li, "--out", tmp_path / "o", "--controller", "constant",
                 ("noncompliant.rou.xml", "without aif.maneuver"))


@pytest.mark.parametrize("key,value", [("lateral_offset", "1e9"), ("steepness", "1e6"),
                                       ("duration", "1e9"), ("trigger_ttc", "inf")])
def test_absurd_maneuver_values_are_refused(li, key, value, capfd, tmp_path):
    rou = li.with_name("noncompliant.rou.xml")
    text = rou.read_text()
    new, n = re.subn(rf'key="aif\.maneuver\.{key}" value="[^"]*"',
                     f'key="aif.maneuver.{key}" value="{value}"', text)
    if not n:
        new = text.replace('<param key="aif.maneuver" value="lateral_incursion"/>',
                           f'<param key="aif.maneuver" value="lateral_incursion"/>'
                           f'<param key="aif.maneuver.{key}" value="{value}"/>')
    rou.write_text(new)
    assert_error(capfd, 2, "run", li, "--out", tmp_path / "o", "--controller", "constant",
                 ("noncompliant.rou.xml", f"aif.maneuver.{key}"))


def test_the_ego_marker_must_name_a_controller(li, capfd, tmp_path):
    edit(li.with_name("noncompliant.rou.xml"), 'value="active_inference"', 'value="autopilot"')
    assert_error(capfd, 2, "run", li, "--out", tmp_path / "o", "--controller", "constant",
                 ("noncompliant.rou.xml", "'autopilot'", "names no controller"))


def test_gzipped_route_and_net_files_are_read(li, capfd, tmp_path):
    rou = li.with_name("noncompliant.rou.xml")
    net = tmp_path / "sumo_nets" / "two_lane_road" / "two_lane_road.net.xml"
    for path in (rou, net):
        path.with_name(path.name + ".gz").write_bytes(gzip.compress(path.read_bytes()))
        path.unlink()
    edit(li, "noncompliant.rou.xml", "noncompliant.rou.xml.gz")
    edit(li, "two_lane_road.net.xml", "two_lane_road.net.xml.gz")
    assert load_scenario(li).ego_id == "ego"
    code, lines = main(capfd, "run", li, "--out", tmp_path / "o", "--controller", "constant")
    assert code == 0, lines
    assert len(read_csv(tmp_path / "o" / "trace.csv")) == 16  # 0 .. 3 s every 0.2 s


# -- plot and batch ----------------------------------------------------------------------------
@pytest.mark.parametrize("trace,summary", [
    ("", ""), ("run_id,time\nx,1\n", "run_id,scenario,variant,seed,outcome\nx,a,b,0,avoided\n"),
    ("run_id,time,ego_x,ego_y,ego_heading,ego_speed,ego_accel\nx,1,2,3,0,1,abc\n",
     "run_id,scenario,variant,seed,outcome\nx,a,b,0,avoided\n"),
    (b"\x89\xff\x00garbage".decode("latin-1"), "run_id\n"),
])
def test_plot_refuses_damaged_csvs(trace, summary, capfd, tmp_path):
    (tmp_path / "traces.csv").write_text(trace, encoding="latin-1")
    (tmp_path / "summary.csv").write_text(summary)
    assert_error(capfd, 2, "plot", tmp_path, (".csv",))


@pytest.mark.parametrize("address", ["tcp://localhost", "localhost", "tcp://:8786", "tcp://h:port"])
def test_scheduler_without_a_port(address, capfd, tmp_path):
    assert_error(capfd, 2, "batch", LI, "--runs", "1", "--out", tmp_path / "b", "--executor",
                 "dask", "--scheduler", address, ("--scheduler",))
    assert_error(capfd, 2, "sweep", LI, "--vary", "horizon=20,30", "--runs", "1", "--out",
                 tmp_path / "s", "--executor", "dask", "--scheduler", address, ("--scheduler",))


def test_batch_resume_reruns_damaged_runs(li, tmp_path):
    out = tmp_path / "b"
    args = ("batch", li, "--runs", "3", "--jobs", "2", "--out", out, "--controller", "constant",
            "--no-progress")
    assert run_cli(*args).returncode == 0
    runs = out / "runs" / "lateral_incursion" / "noncompliant"
    good = {s: (runs / f"seed{s}" / "trace.csv").read_bytes() for s in range(3)}
    aggregate = (out / "traces.csv").read_bytes()
    before = [{k: v for k, v in r.items() if k != "wall_seconds"} for r in read_csv(out / "summary.csv")]
    summary = runs / "seed0" / "summary.csv"
    summary.write_bytes(summary.read_bytes()[:-40])  # truncated
    (runs / "seed1" / "trace.csv").unlink()  # deleted
    tr = runs / "seed2" / "trace.csv"
    tr.write_bytes(tr.read_bytes().replace(b"\n", b"\n\x00", 1))  # changed bytes
    proc = run_cli(*args)
    assert proc.returncode == 0, proc.stderr
    for s in range(3):
        assert (runs / f"seed{s}" / "trace.csv").read_bytes() == good[s]
        assert (runs / f"seed{s}" / "complete.json").is_file()
    assert (out / "traces.csv").read_bytes() == aggregate
    after = [{k: v for k, v in r.items() if k != "wall_seconds"} for r in read_csv(out / "summary.csv")]
    assert after == before and all(r["n_steps"] == "16" and r["error"] == "" for r in after)


# -- the README's reproducibility claim --------------------------------------------------------
def test_the_active_inference_driver_gives_byte_identical_traces(capfd, tmp_path):
    cfg = SCENARIOS / "lateral_incursion" / "noncompliant.sumocfg"
    for out in ("a", "b"):
        code, lines = main(capfd, "run", cfg, "--out", tmp_path / out, "--seed", "1")
        assert code == 0, lines
    a, b = (tmp_path / "a" / "trace.csv").read_bytes(), (tmp_path / "b" / "trace.csv").read_bytes()
    assert a == b
    rows = read_csv(tmp_path / "a" / "trace.csv")
    assert any(r["replanned"] == "1" for r in rows) and all(r["valence"] for r in rows[:-1])
    sa, sb = (read_csv(tmp_path / d / "summary.csv")[0] for d in ("a", "b"))
    sa.pop("wall_seconds"), sb.pop("wall_seconds")
    assert sa == sb
