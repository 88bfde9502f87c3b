"""The public Python API (docs/api.md), used as a user would: a script that starts SUMO itself,
adds an :class:`ActiveInferenceDriver` as a step listener and steps its own loop, with libsumo
and with traci. libsumo runs one simulation per process, so each script runs in a process of
its own, as the command line does (conftest)."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from conftest import REPO, SCENARIOS, read_csv, run_ok

NONCOMPLIANT = SCENARIOS / "lateral_incursion" / "noncompliant.sumocfg"
COMPLIANT = SCENARIOS / "lateral_incursion" / "compliant.sumocfg"

#: the loop of docs/api.md; {module}, {cfg}, {options}, {args}, {steps}, {each_step} and {finish}
#: are filled in by each test
USER_LOOP = """
import sys
import sumolib
{module}
from aif_controller import ActiveInferenceDriver

traci.start([sumolib.checkBinary("sumo"), "-c", {cfg!r}, "--seed", "0", {options}])
driver = ActiveInferenceDriver({args})
traci.addStepListener(driver)
steps = 0
while traci.simulation.getMinExpectedNumber() > 0 and steps < {steps}:
    {each_step}
    traci.simulationStep()
    steps += 1
{finish}
traci.close()
"""
MODULES = {"libsumo": "import libsumo as traci", "traci": "import traci"}


def user_script(tmp_path: Path, module: str, cfg: Path, args: str, steps: int = 10 ** 6,
                finish: str = "driver.finish()", options: str = "",
                each_step: str = "pass") -> subprocess.CompletedProcess:
    """Run the loop in ``tmp_path``: ``args`` are the listener's, ``options`` SUMO's (Python
    source), ``steps`` the most SUMO steps the loop makes, ``each_step`` a statement before
    each, ``finish`` its last statement."""
    code = USER_LOOP.format(module=MODULES[module], cfg=str(cfg), options=options, args=args,
                            steps=steps, finish=finish, each_step=each_step)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p))
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def run_trace(tmp_path_factory) -> bytes:
    """``aif-sumo run``'s trace.csv of the noncompliant lateral incursion, seed 0."""
    out = tmp_path_factory.mktemp("run") / "out"
    run_ok(NONCOMPLIANT, out, controller="active_inference", seed=0)
    return (out / "trace.csv").read_bytes()


@pytest.mark.parametrize("module", sorted(MODULES))
def test_a_user_loop_gives_runs_trace_byte_for_byte(tmp_path, run_trace, module):
    proc = user_script(tmp_path, module, NONCOMPLIANT, '"ego", "out"')
    assert proc.returncode == 0, proc.stderr
    ego = tmp_path / "out" / "ego"
    assert (ego / "trace.csv").read_bytes() == run_trace
    summary = read_csv(ego / "summary.csv")[0]
    assert summary["ego_id"] == "ego" and summary["outcome"] == "avoided"


def test_the_seed_is_the_simulations_unless_given(tmp_path, run_trace):
    # SUMO runs with --seed 0; the driver's own generator drawn from seed 1 plans otherwise
    proc = user_script(tmp_path, "libsumo", NONCOMPLIANT, '"ego", "out", seed=1')
    assert proc.returncode == 0, proc.stderr
    trace = (tmp_path / "out" / "ego" / "trace.csv").read_bytes()
    assert trace != run_trace
    assert read_csv(tmp_path / "out" / "ego" / "summary.csv")[0]["seed"] == "1"


def test_two_vehicles_each_with_its_own_driver_and_trace(tmp_path):
    # ego eastbound and other westbound, 200 m apart: each is driven and perceives the other
    proc = user_script(tmp_path, "libsumo", COMPLIANT, '["ego", "other"], "out"', steps=40)
    assert proc.returncode == 0, proc.stderr
    traces = {vid: read_csv(tmp_path / "out" / vid / "trace.csv") for vid in ("ego", "other")}
    summaries = {vid: read_csv(tmp_path / "out" / vid / "summary.csv")[0] for vid in traces}
    for vid, rows in traces.items():
        assert summaries[vid]["ego_id"] == vid
        assert summaries[vid]["end_reason"] == "end_time"  # finish() after 40 SUMO steps
        assert [int(r["step"]) for r in rows] == list(range(len(rows))) and len(rows) == 20
    xs = {vid: [float(r["ego_x"]) for r in rows] for vid, rows in traces.items()}
    assert xs["ego"][-1] > xs["ego"][0] + 20 and xs["other"][-1] < xs["other"][0] - 20
    # each sees the other, through SUMO, where the other's own driver put it
    for me, you in (("ego", "other"), ("other", "ego")):
        for mine, yours in zip(traces[me], traces[you]):
            assert mine["other_id"] == you
            assert float(mine["other_x"]) == pytest.approx(float(yours["ego_x"]), abs=1e-6)
            assert float(mine["other_y"]) == pytest.approx(float(yours["ego_y"]), abs=1e-6)


def test_a_vtype_drives_every_vehicle_of_it(tmp_path):
    # both vehicles of the compliant lateral incursion are of vType "car": as if both were named
    for name, args in (("named", '["ego", "other"], "named"'), ("typed", 'out_dir="typed", vtype="car"')):
        proc = user_script(tmp_path, "libsumo", COMPLIANT, args, steps=40)
        assert proc.returncode == 0, proc.stderr
    for vid in ("ego", "other"):
        typed = tmp_path / "typed" / vid / "trace.csv"
        assert typed.read_bytes() == (tmp_path / "named" / vid / "trace.csv").read_bytes()
    assert sorted(p.name for p in (tmp_path / "typed").iterdir()) == ["ego", "other"]


def test_traci_close_ends_the_drive_and_writes_it(tmp_path):
    # a loop that stops early and closes: traci removes the listener, which writes its results
    proc = user_script(tmp_path, "traci", NONCOMPLIANT, '"ego", "out"', steps=7, finish="")
    assert proc.returncode == 0, proc.stderr
    rows = read_csv(tmp_path / "out" / "ego" / "trace.csv")
    assert [r["step"] for r in rows] == ["0", "1", "2", "3"]
    assert read_csv(tmp_path / "out" / "ego" / "summary.csv")[0]["end_reason"] == "end_time"


def test_a_sumo_failure_mid_drive_keeps_the_rows_so_far(tmp_path):
    # from the 9th step on SUMO fails to give a vehicle's position, as a failing SUMO would
    fail = ("if steps == 8:\n"
            "        def broken(vid): raise traci.TraCIException('no position')\n"
            "        traci.vehicle.getPosition = broken")
    proc = user_script(tmp_path, "libsumo", NONCOMPLIANT, '"ego", "out"', each_step=fail)
    assert proc.returncode != 0
    kept = tmp_path / "out" / "ego" / "trace.incomplete.csv"
    assert "SimulationError: SUMO failed at t=0.800 s while reading vehicle 'other': no position" \
        f" (rows so far kept in {kept.relative_to(tmp_path)})" in proc.stderr
    assert [r["step"] for r in read_csv(kept)] == ["0", "1", "2", "3"]  # t = 0 to 0.6 s
    assert not (tmp_path / "out" / "ego" / "trace.csv").exists()


def test_a_simulation_without_the_vehicle_is_bad_input(tmp_path):
    proc = user_script(tmp_path, "libsumo", NONCOMPLIANT, '"nobody", "out"', steps=3)
    assert proc.returncode != 0
    assert ("UserError: ActiveInferenceDriver(vehicles=...): 'nobody': no <vehicle> or <trip> "
            "with that id") in proc.stderr


def test_a_step_length_that_does_not_divide_dt_is_bad_input(tmp_path):
    proc = user_script(tmp_path, "libsumo", NONCOMPLIANT, '"ego", "out"', steps=3,
                       options='"--step-length", "0.15"')
    assert proc.returncode != 0
    assert "SUMO runs with step-length 0.15 s" in proc.stderr
    assert not (tmp_path / "out" / "ego" / "trace.csv").exists()


@pytest.mark.parametrize("args,named", [
    (dict(vehicles="a/b", out_dir="out"), "vehicle id 'a/b'"),
    (dict(vehicles=["ego", "ego"], out_dir="out"), "several different ones"),
    (dict(vehicles="ego", out_dir="out", vtype="car"), "or a vType id"),
    (dict(vehicles="ego"), "out_dir=None"),
    (dict(vehicles="ego", out_dir="out", seed=-1), "seed=...) -1"),
    (dict(vehicles="ego", out_dir="out", overrides={"no_such": 1}), "overrides={'no_such'"),
    (dict(vehicles="ego", out_dir="out", controller="nope"), "nope"),
])
def test_bad_arguments_are_refused_before_the_simulation(args, named):
    from aif_controller import ActiveInferenceDriver
    from aif_controller.errors import UserError

    with pytest.raises(UserError) as info:
        ActiveInferenceDriver(**args)
    assert named in str(info.value)
