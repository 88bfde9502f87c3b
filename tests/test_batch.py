"""Batches: aggregation, resume after an interruption, failing runs, the dask executor.

Every batch here uses the ``constant`` controller (well under a second of simulation per run), so
what is tested is the batch machinery, not the driver model.
"""
import csv
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from aif_controller import cli
from aif_controller.experiments.batch import run_batch

ROOT = Path(__file__).resolve().parents[1]
LATERAL = ROOT / "scenarios" / "lateral_incursion" / "compliant.sumocfg"
INTERSECTION = ROOT / "scenarios" / "intersection" / "noncompliant.sumocfg"


def read_csv_rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def run_dirs(out):
    """Finished runs: their completion (checksums) is recorded; a run killed between writing its
    summary and recording it is not finished and runs again."""
    return sorted(p.parent for p in (out / "runs").glob("*/*/seed*/complete.json"))


def batch_cmd(out, runs, jobs=1, scenarios=(LATERAL,)):
    return [sys.executable, "-m", "aif_controller", "batch", *map(str, scenarios), "--runs", str(runs),
            "--jobs", str(jobs), "--out", str(out), "--controller", "constant", "--no-progress"]


def env():
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), e.get("PYTHONPATH")) if p)
    return e


def test_batch_writes_aggregates(tmp_path):
    summary = run_batch([LATERAL, INTERSECTION], runs=2, jobs=2, out=tmp_path, controller="constant",
                        progress=False)
    expected = [f"{s}/{v}/seed{k}" for s, v in (("lateral_incursion", "compliant"),
                                                ("intersection", "noncompliant")) for k in (0, 1)]
    assert list(summary.run_id) == expected
    assert list(summary.seed) == [0, 1, 0, 1]
    # constant speed and heading: no conflict on the compliant road, a crash at the junction
    assert list(summary.outcome) == ["no_conflict", "no_conflict", "collision", "collision"]
    assert summary.error.isna().all()

    rows = read_csv_rows(tmp_path / "summary.csv")
    assert [r["run_id"] for r in rows] == expected
    header = next(csv.reader(open(tmp_path / "summary.csv")))
    assert header[:5] == ["run_id", "scenario", "variant", "seed", "outcome"] and header[-1] == "error"

    traces = read_csv_rows(tmp_path / "traces.csv")
    per_run = []
    for rid in expected:
        run_dir = tmp_path / "runs" / rid
        assert (run_dir / "trace.csv").is_file() and (run_dir / "summary.csv").is_file()
        per_run += read_csv_rows(run_dir / "trace.csv")
    assert traces == per_run  # same rows, same text, batch order
    assert [r["run_id"] for r in traces].count(expected[0]) == int(summary.n_steps[0])


def _start_and_wait(out, runs):
    # SIGINT at its default: a shell that starts the test suite in the background hands its
    # children SIGINT ignored, and the batch would then run to its end
    proc = subprocess.Popen(batch_cmd(out, runs), env=env(), start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    while not run_dirs(out):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no run finished within 60 s"
        time.sleep(0.02)
    return proc


def _mtimes(dirs):
    return {d: ((d / "summary.csv").stat().st_mtime_ns, (d / "trace.csv").stat().st_mtime_ns)
            for d in dirs}


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_interrupted_batch_resumes_without_redoing_finished_runs(tmp_path, sig):
    runs = 10
    proc = _start_and_wait(tmp_path, runs)
    os.killpg(proc.pid, sig)  # the whole process group, as Ctrl-C (SIGINT) or a hard kill would
    _, err = proc.communicate(timeout=60)
    finished = run_dirs(tmp_path)
    assert 1 <= len(finished) < runs, "the interruption came too late to test a resume"
    if sig == signal.SIGINT:
        assert proc.returncode == 130, err
        # the aggregates were written on the way out and hold exactly the finished runs
        traces = pd.read_csv(tmp_path / "traces.csv")
        done = {f"lateral_incursion/compliant/{d.name}" for d in finished}
        assert set(traces.run_id) == done
    before = _mtimes(finished)
    time.sleep(0.05)

    summary = run_batch([LATERAL], runs=runs, jobs=2, out=tmp_path, controller="constant",
                        progress=False)
    assert _mtimes(finished) == before  # not redone
    assert len(run_dirs(tmp_path)) == runs
    assert list(summary.seed) == list(range(runs))
    assert (summary.outcome == "no_conflict").all()
    traces = pd.read_csv(tmp_path / "traces.csv")
    reference = pd.read_csv(tmp_path / "runs" / "lateral_incursion" / "compliant" / "seed0" / "trace.csv")
    for seed in range(runs):
        tr = traces[traces.seed == seed].reset_index(drop=True)
        assert len(tr) == summary.n_steps[seed]
        # the same scenario with the constant controller: identical rows but for the ids
        pd.testing.assert_frame_equal(tr.drop(columns=["run_id", "seed"]),
                                      reference.drop(columns=["run_id", "seed"]))
    assert not list(tmp_path.rglob("*.tmp"))


def test_failing_run_is_recorded_and_batch_goes_on(tmp_path, capsys):
    broken = tmp_path / "broken_scenario"
    broken.mkdir()
    (broken / "bad.sumocfg").write_text(
        '<configuration><input><net-file value="missing.net.xml"/>'
        '<route-files value="missing.rou.xml"/></input></configuration>\n')
    out = tmp_path / "out"
    code = cli.main(["batch", str(broken / "bad.sumocfg"), str(LATERAL), "--runs", "2", "--jobs", "2",
                     "--out", str(out), "--controller", "constant", "--no-progress"])
    assert code == 1  # some runs failed
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary.run_id) == ["broken_scenario/bad/seed0", "broken_scenario/bad/seed1",
                                    "lateral_incursion/compliant/seed0",
                                    "lateral_incursion/compliant/seed1"]
    assert list(summary.outcome) == ["error", "error", "no_conflict", "no_conflict"]
    for seed in (0, 1):
        message = (out / "runs" / "broken_scenario" / "bad" / f"seed{seed}" / "error.txt").read_text()
        assert "missing.net.xml" in message
        assert summary.error[seed] == message.strip()
        assert not (out / "runs" / "broken_scenario" / "bad" / f"seed{seed}" / "summary.csv").exists()
    assert summary.error[2:].isna().all()
    traces = pd.read_csv(out / "traces.csv")
    assert set(traces.run_id) == {"lateral_incursion/compliant/seed0", "lateral_incursion/compliant/seed1"}
    assert "missing.net.xml" in capsys.readouterr().err

    # a failed run is not finished: fixing the scenario and re-running retries it
    (broken / "bad.sumocfg").write_text(LATERAL.read_text().replace(
        '"../../sumo_nets/', f'"{ROOT}/sumo_nets/').replace('"compliant.rou.xml"',
                                                              f'"{LATERAL.parent}/compliant.rou.xml"'))
    summary = run_batch([broken / "bad.sumocfg", LATERAL], runs=2, jobs=2, out=out,
                        controller="constant", progress=False)
    assert list(summary.outcome) == ["no_conflict"] * 4, summary.error.tolist()
    assert not (out / "runs" / "broken_scenario" / "bad" / "seed0" / "error.txt").exists()


def test_resume_refuses_other_settings(tmp_path):
    run_batch([LATERAL], runs=1, jobs=1, out=tmp_path, controller="constant", progress=False)
    with pytest.raises(cli.UserError, match="resuming would mix"):
        run_batch([LATERAL], runs=1, jobs=1, out=tmp_path, controller="sumo", progress=False)


def test_dask_executor_equals_local(tmp_path):
    distributed = pytest.importorskip("distributed")
    local = run_batch([LATERAL, INTERSECTION], runs=2, jobs=2, out=tmp_path / "local",
                      controller="constant", progress=False)
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = run_batch([LATERAL, INTERSECTION], runs=2, jobs=2, out=tmp_path / "dask",
                           controller="constant", executor="dask", client=client, progress=False)
    assert len(local) == 4
    pd.testing.assert_frame_equal(local.drop(columns=["wall_seconds"]),
                                  remote.drop(columns=["wall_seconds"]))
    assert ((tmp_path / "local" / "traces.csv").read_bytes()
            == (tmp_path / "dask" / "traces.csv").read_bytes())
    for rid in local.run_id:
        assert ((tmp_path / "local" / "runs" / rid / "trace.csv").read_bytes()
                == (tmp_path / "dask" / "runs" / rid / "trace.csv").read_bytes())


def test_a_reused_run_process_writes_the_bytes_of_a_fresh_one(tmp_path, scenario_copy):
    """With one job, one process runs both runs, one after the other: the second run's files
    are the bytes of the same run in a fresh process, with the driver model (its kernels, its
    generators) and SUMO both started again."""
    from conftest import run_cli

    cfg = scenario_copy("intersection", "noncompliant")
    cfg.write_text(re.sub(r'<end value="[^"]*"/>', '<end value="5"/>', cfg.read_text()))
    run_batch([cfg], runs=2, jobs=1, out=tmp_path / "batch", controller="active_inference",
              progress=False)
    proc = run_cli("run", cfg, "--out", tmp_path / "fresh", "--seed", 1)
    assert proc.returncode == 0, proc.stderr
    reused = tmp_path / "batch" / "runs" / "intersection" / "noncompliant" / "seed1"
    fresh = (tmp_path / "fresh" / "trace.csv").read_bytes()
    assert len(fresh.splitlines()) > 20
    assert (reused / "trace.csv").read_bytes() == fresh


def _finished_run(tmp_path, seed, columns, rows):
    """A run directory with a trace of ``columns`` and its summary, checked and recorded as
    finished (the files a run writes, without running one)."""
    from aif_controller.cosim.outputs import SUMMARY_COLUMNS, write_csv_atomic
    from aif_controller.experiments.batch import RunSpec, record_completion

    spec = RunSpec("x.sumocfg", "sc", "var", seed, str(tmp_path / "runs" / f"seed{seed}"),
                   "constant", None, ())
    trace = [dict(zip(columns, values), run_id=spec.run_id) for values in rows]
    write_csv_atomic(Path(spec.run_dir) / "trace.csv", trace, ["run_id"] + list(columns))
    summary = {c: "" for c in SUMMARY_COLUMNS} | {"run_id": spec.run_id, "outcome": "avoided",
                                                   "n_steps": len(rows), "end_reason": "end_time"}
    write_csv_atomic(Path(spec.run_dir) / "summary.csv", [summary], list(SUMMARY_COLUMNS) + ["end_reason", "n_steps"])
    assert record_completion(spec) is None
    return spec


def test_traces_aggregate_is_the_runs_rows_as_text(tmp_path):
    """OUT/traces.csv holds every finished run's rows as they are in its trace.csv, under the
    union of the columns, whether the runs share their columns (copied) or not (rewritten)."""
    from aif_controller.cosim.outputs import TRACE_COLUMNS, TRACE_EXTRA_COLUMNS, column_order
    from aif_controller.experiments.batch import csv_bytes, read_rows, write_traces

    base = [c for c in TRACE_COLUMNS + TRACE_EXTRA_COLUMNS if c != "run_id"]
    values = [[f"{i}.{k}" if k % 3 else ("a, \"quoted\" field" if i else "") for k, _ in enumerate(base)]
              for i in range(3)]
    for name, extra in (("same", [[], []]), ("mixed", [[], ["link_state"]])):
        out = tmp_path / name
        specs = [_finished_run(out, seed, base + more, [v + ["G"] * len(more) for v in values])
                 for seed, more in enumerate(extra)]
        path = write_traces(out, specs)
        parts = [read_rows(Path(s.run_dir) / "trace.csv") for s in specs]
        columns = column_order([h for h, _ in parts], TRACE_COLUMNS + TRACE_EXTRA_COLUMNS)
        assert path.read_bytes() == csv_bytes(columns, (r for _, rows in parts for r in rows)), name
        header, rows = read_rows(path)
        assert header == columns and len(rows) == 6


def test_a_scenario_beyond_the_simulated_time_bound_is_refused_before_any_run(scenario_copy, tmp_path):
    cfg = scenario_copy("lateral_incursion", "compliant")
    cfg.write_text(cfg.read_text().replace('<end value="12"/>', '<end value="700"/>'))
    proc = subprocess.run(batch_cmd(tmp_path / "b", 1, scenarios=(cfg,)), capture_output=True,
                          text=True, env=env(), timeout=300)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(cfg) in lines[0] and "--max-sim-time 700" in lines[0], lines
    assert not (tmp_path / "b").exists()
    # asked for, the bound reaches the runs: the ego arrives long before 700 s
    proc = subprocess.run(batch_cmd(tmp_path / "b", 1, scenarios=(cfg,)) + ["--max-sim-time", "700"],
                          capture_output=True, text=True, env=env(), timeout=300)
    assert proc.returncode == 0, proc.stderr
    end_reason = read_csv_rows(tmp_path / "b" / "summary.csv")[0]["end_reason"]
    assert end_reason in ("ego_arrived", "ego_left_net"), end_reason
