"""``--sumo-output``: SUMO's own FCD, SSM and tripinfo outputs, written by SUMO into the run
directory and nowhere else, whole or not at all (docs/outputs.md, SUMO's own outputs)."""
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from aif_controller.cosim.outputs import SUMO_OUTPUTS, parse_sumo_outputs
from aif_controller.cosim.sumo import SUMO_OUTPUT_OPTIONS
from aif_controller.errors import UserError
from aif_controller.experiments.batch import run_batch
from conftest import REPO, run_cli

BRAKING = ("lead_vehicle_braking", "v10_thw1.0")


def tree(root: Path) -> dict[str, tuple[int, int]]:
    """Every file below ``root``: relative path -> (size, mtime)."""
    out = {}
    for dirpath, _, names in os.walk(root):
        for name in names:
            path = Path(dirpath) / name
            st = path.lstat()
            out[str(path.relative_to(root))] = (st.st_size, st.st_mtime_ns)
    return out


def test_every_sumo_output_has_its_file_and_its_options():
    assert set(SUMO_OUTPUT_OPTIONS) == set(SUMO_OUTPUTS)
    assert parse_sumo_outputs("tripinfo, fcd,fcd") == ("fcd", "tripinfo")
    assert parse_sumo_outputs(None) == ()
    for bad, fragment in (("fcd,speed", "unknown output 'speed'"), ("fcd,", "an empty name"),
                          ("", "an empty name")):
        with pytest.raises(UserError, match=fragment) as info:
            parse_sumo_outputs(bad)
        assert str(info.value).startswith(f"--sumo-output {bad}:")
        assert "fcd, ssm, tripinfo" in str(info.value)


def test_sumo_writes_its_outputs_inside_out_only(tmp_path, scenario_copy):
    cfg = scenario_copy(*BRAKING)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    out = tmp_path / "out"
    before = {"scenario": tree(tmp_path / "scenarios"), "nets": tree(tmp_path / "sumo_nets"),
              "cwd": tree(cwd)}
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p))
    # the constant controller runs the ego into the braking lead: a conflict SSM logs
    proc = subprocess.run([sys.executable, "-m", "aif_controller", "run", str(cfg), "--out",
                           str(out), "--controller", "constant", "--sumo-output",
                           "fcd,ssm,tripinfo"], cwd=cwd, capture_output=True, text=True, env=env,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    after = {"scenario": tree(tmp_path / "scenarios"), "nets": tree(tmp_path / "sumo_nets"),
             "cwd": tree(cwd)}
    assert after == before
    assert sorted(tree(out)) == sorted([".aif-sumo.lock", "summary.csv", "sumo.log", "trace.csv",
                                        "sumo-fcd.xml", "sumo-ssm.xml", "sumo-tripinfo.xml"])
    # whole XML documents (SUMO closed them), with the ego in them
    fcd = ET.parse(out / "sumo-fcd.xml").getroot()
    assert fcd.tag == "fcd-export"
    assert {v.get("id") for v in fcd.iter("vehicle")} == {"ego", "lead"}
    ssm = ET.parse(out / "sumo-ssm.xml").getroot()
    conflicts = list(ssm.iter("conflict"))
    assert ("ego", "lead") in {(c.get("ego"), c.get("foe")) for c in conflicts}
    mine = next(c for c in conflicts if c.get("ego") == "ego")
    assert {"minTTC", "maxDRAC", "PET"} <= {child.tag for child in mine}
    assert float(mine.find("minTTC").get("value")) < 3.0
    assert ET.parse(out / "sumo-tripinfo.xml").getroot().tag == "tripinfos"

    # a run without them removes the earlier run's
    proc = run_cli("run", cfg, "--out", out, "--controller", "constant")
    assert proc.returncode == 0, proc.stderr
    assert not any(out.glob("sumo-*.xml"))


def test_an_unknown_output_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    proc = run_cli("run", REPO / "scenarios" / BRAKING[0] / f"{BRAKING[1]}.sumocfg", "--out", out,
                   "--sumo-output", "fcd,emissions")
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [
        "aif-sumo: error: --sumo-output fcd,emissions: unknown output 'emissions'; give a comma "
        "list of fcd, ssm, tripinfo"]
    assert not out.exists()


def test_a_failed_run_leaves_no_sumo_output(tmp_path):
    out = tmp_path / "out"
    proc = run_cli("run", REPO / "scenarios" / BRAKING[0] / f"{BRAKING[1]}.sumocfg", "--out", out,
                   "--controller", "constant", "--sumo-output", "fcd,ssm,tripinfo",
                   env={"AIF_SUMO_FAULT_AT_STEP": "10"})
    assert proc.returncode == 3, proc.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names == [".aif-sumo.lock", "sumo.log", "trace.incomplete.csv"], names


def test_an_interrupted_run_leaves_no_sumo_output(tmp_path):
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p))
    cfg = REPO / "scenarios" / BRAKING[0] / f"{BRAKING[1]}.sumocfg"
    proc = subprocess.Popen([sys.executable, "-m", "aif_controller", "run", str(cfg), "--out",
                             str(out), "--sumo-output", "fcd,ssm"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            # as from a shell: a test worker's ignored SIGINT is not inherited
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    # SUMO has opened its outputs once their temporary files exist; the driver runs for seconds
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(out.glob(".sumo-*.tmp"))) < 2:
        time.sleep(0.02)
    assert len(list(out.glob(".sumo-*.tmp"))) == 2
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert not any(out.glob("sumo-*")) and not any(out.glob(".sumo-*"))


def test_a_batch_passes_the_outputs_to_every_run(tmp_path):
    out = tmp_path / "batch"
    cfg = REPO / "scenarios" / BRAKING[0] / f"{BRAKING[1]}.sumocfg"
    summary = run_batch([cfg], runs=2, jobs=1, out=out, controller="constant", progress=False,
                        sumo_outputs=("ssm",))
    assert summary.error.isna().all()
    runs = sorted((out / "runs" / BRAKING[0] / BRAKING[1]).iterdir())
    assert [sorted(p.name for p in d.glob("sumo-*")) for d in runs] == [["sumo-ssm.xml"]] * 2
    for d in runs:
        assert any(c.get("ego") == "ego" for c in ET.parse(d / "sumo-ssm.xml").getroot().iter("conflict"))
