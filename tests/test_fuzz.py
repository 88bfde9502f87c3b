"""Property: whatever a scenario's XML or a --set value says, ``aif-sumo run`` ends with exit 0,
2 or 3, and any error is one line on stderr, never a traceback.

Random mutations of a shipped scenario (attributes set to odd values, elements removed or
duplicated, ``aif.*`` params added) and random ``--set`` values, a few hundred cases. They run in
two worker processes (``python tests/test_fuzz.py --worker SEED N``), each looping over its cases
through ``cli.main`` in-process: one crash of SUMO would end only a worker, and the test names the
case it was running.
"""
from __future__ import annotations

import contextlib
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CASES_PER_WORKER = 200
VALUES = ["", "-1", "0", "1e9", "-1e9", "nan", "inf", "abc", "0.0666", "1e-9", "3", "2.5", "ego",
          "east", "west", "car", "eastbound", "lateral_incursion", "sigmoid", "linear", "true",
          "active_inference", "constant", "x" * 300]
SET_NAMES = ["dt", "horizon", "particles", "v_des", "emotion_window", "g_collision", "cem_samples",
             "cem_elites", "cem_knots", "surprise_rate", "valence_scale", "norm_candidates",
             "perception_range", "save_predictions", "reference_extension", "nonexistent"]
PARAM_KEYS = ["aif.v_des", "aif.horizon", "aif.maneuver", "aif.maneuver.steepness",
              "aif.maneuver.lateral_offset", "aif.maneuver.duration", "aif.maneuver.trigger_ttc",
              "aif.maneuver.profile", "aif.controller", "aif.unknown", "aif.dt"]


def mutate(root: ET.Element, rng: random.Random) -> None:
    elems = [e for e in root.iter() if e is not root]
    e = rng.choice(elems)
    kind = rng.randrange(5)
    parent = next(p for p in root.iter() if e in list(p))
    if kind == 0 and e.attrib:
        e.set(rng.choice(sorted(e.attrib)), rng.choice(VALUES))
    elif kind == 1:
        parent.remove(e)
    elif kind == 2:
        parent.append(ET.fromstring(ET.tostring(e)))
    elif kind == 3:
        ET.SubElement(e, "param", key=rng.choice(PARAM_KEYS), value=rng.choice(VALUES))
    elif e.attrib:
        del e.attrib[rng.choice(sorted(e.attrib))]


def one_case(rng: random.Random, base: Path, work: Path, case: int) -> dict:
    from aif_controller import cli

    cfg_src, rou_src = base / "noncompliant.sumocfg", base / "noncompliant.rou.xml"
    cfg, rou = work / "noncompliant.sumocfg", work / "noncompliant.rou.xml"
    shutil.copy(cfg_src, cfg)
    shutil.copy(rou_src, rou)
    for _ in range(rng.randint(0, 2)):
        path = rng.choice([cfg, rou, rou])
        tree = ET.parse(path)
        mutate(tree.getroot(), rng)
        tree.write(path)
    args = ["run", str(cfg), "--out", str(work / f"out{case}"), "--seed", str(rng.choice([0, 1, 7]))]
    ai = rng.random() < 0.2
    if not ai:
        args += ["--controller", "constant"]
    for _ in range(rng.randint(0, 2)):  # mostly plausible numbers, so that many runs do run
        value = f"{10 ** rng.uniform(-3, 4):.4g}" if rng.random() < 0.7 else rng.choice(VALUES)
        args += ["--set", f"{rng.choice(SET_NAMES)}={value}"]
    if ai:  # a short run of the driver: 0.6 s of simulated time
        text = cfg.read_text().replace('<end value="3"/>', '<end value="0.6"/>')
        cfg.write_text(text)
    err = tempfile.TemporaryFile()
    saved = os.dup(2)
    os.dup2(err.fileno(), 2)
    result = {"case": case, "args": args[1:]}
    try:
        with contextlib.redirect_stdout(open(os.devnull, "w")):
            try:
                result["code"] = cli.main(args)
            except SystemExit as exc:
                result["code"] = exc.code
            except BaseException as exc:  # the property fails: report it
                import traceback
                result["code"] = None
                result["exception"] = "".join(traceback.format_exception(exc))[-2000:]
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)
    err.seek(0)
    result["stderr"] = err.read().decode(errors="replace")
    return result


def worker(seed: int, n: int) -> None:
    sys.path.insert(0, str(REPO))
    rng = random.Random(seed)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        shutil.copytree(REPO / "sumo_nets", tmp / "sumo_nets")
        base = tmp / "scenarios" / "base"
        shutil.copytree(REPO / "scenarios" / "lateral_incursion", base)
        cfg = base / "noncompliant.sumocfg"
        cfg.write_text(cfg.read_text().replace('<end value="12"/>', '<end value="3"/>'))
        work = tmp / "scenarios" / "lateral_incursion"
        work.mkdir()
        for case in range(n):
            print(json.dumps(one_case(rng, base, work, case)), flush=True)


def test_random_mutations_end_in_a_documented_exit_code_and_one_line():
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    procs = [subprocess.Popen([sys.executable, __file__, "--worker", str(seed), str(CASES_PER_WORKER)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
             for seed in (1, 2)]
    results, codes = [], {}
    for proc in procs:
        out, err = proc.communicate(timeout=300)
        lines = [json.loads(ln) for ln in out.splitlines() if ln.startswith("{")]
        assert proc.returncode == 0 and len(lines) == CASES_PER_WORKER, (
            f"worker died (code {proc.returncode}) after case {lines[-1] if lines else None}: "
            f"{err[-2000:]}")
        results += lines
    for r in results:
        assert "exception" not in r, r
        assert r["code"] in (0, 2, 3), r
        stderr = [ln for ln in r["stderr"].splitlines() if ln.strip()]
        assert "Traceback" not in r["stderr"], r
        if r["code"] == 0:
            assert not [ln for ln in stderr if ln.startswith("aif-sumo:")], r
        else:
            assert len(stderr) == 1 and stderr[0].startswith("aif-sumo: error: "), r
        codes[r["code"]] = codes.get(r["code"], 0) + 1
    assert codes.get(0, 0) >= 20 and codes.get(2, 0) >= 20, codes  # both kinds were exercised


if __name__ == "__main__" and sys.argv[1:2] == ["--worker"]:
    worker(int(sys.argv[2]), int(sys.argv[3]))
