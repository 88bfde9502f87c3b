"""Nothing is written outside the output directory: no symbolic link inside it is followed, the
bounds are checked before anything is planned, a file system that refuses a write is one line
(exit 2), and a directory of one kind is refused by the commands of another.

Batches and sweeps use the ``constant`` controller: the output tree is the point."""
import errno
import json
import os
import shutil
import time
from pathlib import Path

import pytest

from aif_controller import cli
from aif_controller.cosim import outputs
from aif_controller.cosim.outputs import OutputError, write_atomic
from conftest import read_csv, run_cli

ROOT = Path(__file__).resolve().parents[1]
LATERAL = ROOT / "scenarios" / "lateral_incursion" / "compliant.sumocfg"
RUN_DIR = ("runs", "lateral_incursion", "compliant", "seed0")


def one_error_line(proc_or_err, fragment):
    err = proc_or_err if isinstance(proc_or_err, str) else proc_or_err.stderr
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("aif-sumo: error: "), err
    assert fragment in lines[0], lines[0]
    return lines[0]


def batch(out, *extra, runs=2):
    return run_cli("batch", LATERAL, "--runs", runs, "--jobs", 1, "--out", out, "--controller",
                   "constant", "--no-progress", *extra)


@pytest.fixture(scope="module")
def finished_batch(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished") / "b"
    proc = batch(out)
    assert proc.returncode == 0, proc.stderr
    return out


def copy_batch(finished_batch, tmp_path):
    out = tmp_path / "b"
    shutil.copytree(finished_batch, out, symlinks=True)
    return out


# ------------------------------------------------------------------------------------ symlinks

def test_write_atomic_never_writes_through_a_link(tmp_path):
    target = tmp_path / "target.txt"
    target.write_text("keep")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "f.csv").symlink_to(target)
    with pytest.raises(OutputError, match="symbolic link"):
        write_atomic(tmp_path / "out" / "f.csv", b"new")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (tmp_path / "out" / "sub").symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(OutputError, match="sub: cannot write it: a symbolic link"):
        write_atomic(tmp_path / "out" / "sub" / "f.csv", b"new")
    assert target.read_text() == "keep" and not list(elsewhere.iterdir())
    assert write_atomic(tmp_path / "out" / "g.csv", b"ok").read_bytes() == b"ok"
    assert not list((tmp_path / "out").glob(".*.tmp"))


def test_a_run_refuses_a_sumo_log_link_and_leaves_its_target(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    out = tmp_path / "o"
    out.mkdir()
    (out / "sumo.log").symlink_to(victim)
    proc = run_cli("run", LATERAL, "--out", out, "--controller", "constant")
    assert proc.returncode == 2
    one_error_line(proc, f"{out / 'sumo.log'}: is a symbolic link")
    assert victim.read_text() == "precious\n"


def test_a_run_refuses_a_lock_link_and_creates_nothing(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / ".aif-sumo.lock").symlink_to(tmp_path / "created")
    proc = run_cli("run", LATERAL, "--out", out, "--controller", "constant")
    assert proc.returncode == 2
    one_error_line(proc, ".aif-sumo.lock: cannot write it: a symbolic link")
    assert not (tmp_path / "created").exists()


def test_a_resumed_batch_refuses_a_run_directory_replaced_by_a_link(finished_batch, tmp_path):
    out = copy_batch(finished_batch, tmp_path)
    run_dir = out.joinpath(*RUN_DIR)
    elsewhere = tmp_path / "elsewhere"
    shutil.copytree(run_dir, elsewhere)
    (elsewhere / "summary.csv").unlink()  # not finished: a resume would run it again
    before = {p.name: p.read_bytes() for p in elsewhere.iterdir()}
    shutil.rmtree(run_dir)
    run_dir.symlink_to(elsewhere, target_is_directory=True)
    proc = batch(out)
    assert proc.returncode == 2
    one_error_line(proc, f"{run_dir}: is a symbolic link")
    assert {p.name: p.read_bytes() for p in elsewhere.iterdir()} == before


def test_a_resumed_batch_refuses_a_result_file_replaced_by_a_link(finished_batch, tmp_path):
    out = copy_batch(finished_batch, tmp_path)
    victim = tmp_path / "victim.csv"
    victim.write_text("precious\n")
    (out / "traces.csv").unlink()
    (out / "traces.csv").symlink_to(victim)
    proc = batch(out)
    assert proc.returncode == 2
    one_error_line(proc, "traces.csv: is a symbolic link")
    assert victim.read_text() == "precious\n"


def _rename_scenario(out, old, new):
    for name in ("summary.csv", "traces.csv"):
        path = out / name
        path.write_text(path.read_text().replace(old, new))


def test_plot_refuses_a_scenario_column_that_leaves_the_batch(finished_batch, tmp_path, capsys):
    out = copy_batch(finished_batch, tmp_path / "deep" / "er")
    _rename_scenario(out, "lateral_incursion", "../../..")
    assert cli.main(["plot", str(out)]) == 2
    one_error_line(capsys.readouterr().err, "is not <scenario>/<variant>/seed<N>")
    assert not list(tmp_path.rglob("*.png"))


def test_plot_refuses_a_figures_link(finished_batch, tmp_path, capsys):
    out = copy_batch(finished_batch, tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (out / "figures").symlink_to(elsewhere, target_is_directory=True)
    assert cli.main(["plot", str(out)]) == 2
    one_error_line(capsys.readouterr().err, "figures: cannot write it: a symbolic link")
    assert not list(elsewhere.iterdir())


def test_plot_names_the_figures_of_an_over_long_scenario_by_a_hash(finished_batch, tmp_path,
                                                                     capsys):
    out = copy_batch(finished_batch, tmp_path)
    long_name = "s" * 250  # a file name of its own, but too long with "_trajectories.png"
    _rename_scenario(out, "lateral_incursion", long_name)
    assert cli.main(["plot", str(out)]) == 0, capsys.readouterr().err
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert len(figures) == 2 and all(len(n.encode()) <= 255 for n in figures)  # no emotion
    assert all(n.startswith("s" * 100) for n in figures)


# -------------------------------------------------------------------------------------- bounds

@pytest.mark.parametrize("argv, fragment", [
    (["batch", str(LATERAL), "--runs", "1000000000"], "--runs 1000000000: need 1 to 10000 runs"),
    (["batch", str(LATERAL), str(LATERAL.with_name("noncompliant.sumocfg")), "--runs", "10000"],
     "2 scenarios x --runs 10000 = 20000 runs"),
    (["sweep", str(LATERAL), "--vary", "v_des=" + ",".join(map(str, range(1, 1001))),
      "--vary", "surprise_threshold=" + ",".join(f"{k}e-6" for k in range(1, 1001)),
      "--runs", "1"], "a grid of 1000 x 1000 = 1000000 points, more than the 1000"),
    (["sweep", str(LATERAL), "--vary", "v_des=" + ",".join(map(str, range(1, 101))),
      "--runs", "2000"], "100 grid points x --runs 2000 = 200000 runs, more than the 100000"),
])
def test_bounds_are_refused_at_once(tmp_path, capsys, monkeypatch, argv, fragment):
    if "2 scenarios" in fragment:  # a lower total, so that two scenarios exceed it
        monkeypatch.setattr("aif_controller.experiments.batch.MAX_PLANNED_RUNS", 10_000)
    out = tmp_path / "o"
    t0 = time.perf_counter()
    code = cli.main([*argv, "--out", str(out), "--controller", "constant", "--no-progress"])
    assert code == 2
    one_error_line(capsys.readouterr().err, fragment)
    assert time.perf_counter() - t0 < 10
    assert not out.exists()


# ------------------------------------------------------------------------------------ OS errors

@pytest.mark.parametrize("code, fragment", [(errno.ENOSPC, "no space left"),
                                            (errno.EROFS, "read-only"),
                                            (errno.EACCES, "permission denied"),
                                            (errno.ENAMETOOLONG, "too long")])
def test_a_refused_write_is_one_line(finished_batch, tmp_path, capsys, monkeypatch, code, fragment):
    out = copy_batch(finished_batch, tmp_path)

    def refuse(fd, data):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(outputs.os, "write", refuse)
    assert cli.main(["plot", str(out)]) == 2
    monkeypatch.undo()
    one_error_line(capsys.readouterr().err, fragment)
    assert not list(out.rglob("*.tmp"))


def test_a_full_disk_loses_no_finished_run(tmp_path, capsys, monkeypatch):
    """The batch's own summary.csv cannot be written after the first run ended: one line, exit 2;
    the finished runs are kept, and the resume does not run them again."""
    out = tmp_path / "b"
    real_write = os.write
    calls = {"summary": 0}

    def write(fd, data):
        name = os.readlink(f"/proc/self/fd/{fd}")
        if os.path.basename(name).startswith(".summary.csv.") and Path(name).parent == out:
            calls["summary"] += 1
            if calls["summary"] > 1:  # the first, before any run, goes through
                raise OSError(errno.ENOSPC, "No space left on device")
        return real_write(fd, data)

    monkeypatch.setattr(outputs.os, "write", write)
    argv = ["batch", str(LATERAL), "--runs", "3", "--jobs", "1", "--out", str(out),
            "--controller", "constant", "--no-progress"]
    assert cli.main(argv) == 2
    monkeypatch.undo()
    one_error_line(capsys.readouterr().err, "summary.csv: cannot write it: no space left")
    done = sorted((out / "runs").glob("*/*/seed*/complete.json"))
    assert done, "no run finished before the disk was full"
    kept = {p: p.stat().st_mtime_ns for p in done}
    assert cli.main(argv) == 0
    assert {p: p.stat().st_mtime_ns for p in done} == kept  # not run again
    assert [r["seed"] for r in read_csv(out / "summary.csv")] == ["0", "1", "2"]


def test_an_over_long_sweep_out_is_one_line(tmp_path):
    out = tmp_path / ("x" * 300)
    proc = run_cli("sweep", LATERAL, "--vary", "v_des=10", "--runs", "1", "--out", out,
                   "--controller", "constant", "--no-progress")
    assert proc.returncode == 2
    one_error_line(proc, "too long")


def test_a_non_utf8_out_path_is_one_line(tmp_path):
    out = os.fsencode(tmp_path) + b"/caf\xe9"
    proc = run_cli("run", LATERAL, "--out", os.fsdecode(out), "--controller", "constant",
                   env={"LC_ALL": "C", "PYTHONUTF8": "0", "PYTHONCOERCECLOCALE": "0"})
    assert proc.returncode == 2, proc.stderr  # libsumo raised a TypeError here
    one_error_line(proc, "not valid text in this locale")


# --------------------------------------------------------------------------------- output kinds

def test_a_batch_refuses_a_sweep_directory_and_a_sweep_a_batch_one(finished_batch, tmp_path):
    sweep_out = tmp_path / "s"
    proc = run_cli("sweep", LATERAL, "--vary", "v_des=10", "--runs", "1", "--jobs", "1", "--out",
                   sweep_out, "--controller", "constant", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert (sweep_out / ".aif-sumo.kind").read_text() == "sweep\n"
    before = {p: p.read_bytes() for p in sweep_out.rglob("*") if p.is_file()}
    proc = batch(sweep_out)
    assert proc.returncode == 2
    one_error_line(proc, "holds a sweep, not a batch")
    assert {p: p.read_bytes() for p in sweep_out.rglob("*") if p.is_file()} == before
    out = copy_batch(finished_batch, tmp_path)
    assert (out / ".aif-sumo.kind").read_text() == "batch\n"
    proc = run_cli("sweep", LATERAL, "--vary", "v_des=10", "--runs", "1", "--out", out,
                   "--controller", "constant", "--no-progress")
    assert proc.returncode == 2
    one_error_line(proc, "holds a batch, not a sweep")
    # a sweep directory written before there were markers is still known by its batch.json
    (sweep_out / ".aif-sumo.kind").unlink()
    assert batch(sweep_out).returncode == 2


def test_a_damaged_predictions_file_is_run_again_and_refused_by_plot(tmp_path, capsys):
    out = tmp_path / "b"
    argv = ["batch", str(LATERAL), "--runs", "1", "--jobs", "1", "--out", str(out),
            "--controller", "constant", "--no-progress"]
    assert cli.main(argv) == 0
    run_dir = out.joinpath(*RUN_DIR)
    # the constant controller writes no predictions: stand in for the driver's, recorded as a
    # run records them
    import numpy as np

    from aif_controller.experiments.batch import record_completion, verify_run
    from aif_controller.experiments.batch import plan_runs

    spec = plan_runs([LATERAL], 1, out, "constant", None, ())[0]
    np.savez(run_dir / "predictions.npz", time=np.zeros(2), ego_plan=np.zeros((2, 3, 5)),
             other_pred=np.zeros((2, 4, 3, 2)), other_weights=np.ones((2, 4)))
    assert record_completion(spec) is None
    assert "predictions.npz" in json.loads((run_dir / "complete.json").read_text())
    assert verify_run(spec) is None
    assert cli.main(["plot", str(out)]) == 0
    capsys.readouterr()
    data = (run_dir / "predictions.npz").read_bytes()
    (run_dir / "predictions.npz").write_bytes(data[: len(data) // 2])  # truncated
    assert "predictions.npz changed" in verify_run(spec)
    assert cli.main(["plot", str(out)]) == 2
    one_error_line(capsys.readouterr().err, "predictions.npz: not the file the run wrote")
    assert cli.main(argv) == 0  # the resume runs it again
    assert verify_run(spec) is None and not (run_dir / "predictions.npz").exists()
