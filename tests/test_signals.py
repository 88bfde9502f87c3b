"""SIGTERM is handled as Ctrl-C is: the runs in flight are stopped before the lock is released,
the aggregates are written, a sweep's scratch copies are removed, and the exit code is 143; a
resume then completes with nothing lost and the aggregates of an uninterrupted run.

Every batch and sweep here uses the ``constant`` controller: the machinery is the point."""
import fcntl
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from aif_controller.cosim.outputs import claim_directory
from aif_controller.experiments.plot import load_batch
from aif_controller.experiments.sweep import SCRATCH_PREFIX

ROOT = Path(__file__).resolve().parents[1]
LATERAL = ROOT / "scenarios" / "lateral_incursion" / "compliant.sumocfg"
#: runs of a batch or a sweep: a batch of RUNS seeds, a sweep of two points of RUNS // 2 seeds each
#: (as many runs to interrupt as in the batch; more seeds per point exercise nothing new)
RUNS = 6


def env(tmp):
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), e.get("PYTHONPATH")) if p)
    e["TMPDIR"] = str(tmp)  # the scratch directories of a sweep land here, watched by the test
    return e


def command(kind, out):
    tail = ["--jobs", "2", "--out", str(out), "--controller", "constant", "--no-progress"]
    if kind == "batch":
        return ["batch", str(LATERAL), "--runs", str(RUNS), *tail]
    return ["sweep", str(LATERAL), "--vary", "v_des=10,12", "--runs", str(RUNS // 2), *tail]


def start(kind, out, tmp):
    return subprocess.Popen([sys.executable, "-m", "aif_controller", *command(kind, out)],
                            env=env(tmp), start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def finished(out):
    return sorted(p.parent for p in (out / "runs").glob("**/seed*/complete.json"))


def run_files(out):
    """Every file under the run directories with its size and modification time."""
    return {p: (p.stat().st_size, p.stat().st_mtime_ns) for p in (out / "runs").rglob("*")
            if p.is_file()} if (out / "runs").is_dir() else {}


def wait_for(proc, condition, what, timeout=90):
    deadline = time.monotonic() + timeout
    while not condition():
        if proc.poll() is not None:
            pytest.fail(f"ended before {what}: {proc.communicate()}")
        assert time.monotonic() < deadline, f"not {what} within {timeout} s"
        time.sleep(0.01)


def comparable(path):
    frame = pd.read_csv(path, keep_default_na=False, dtype=str)
    return frame.drop(columns=[c for c in ("wall_seconds",) if c in frame.columns])


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The aggregates of uninterrupted runs: {kind: (summary, traces)}."""
    refs = {}
    for kind in ("batch", "sweep"):
        tmp = tmp_path_factory.mktemp(f"ref_{kind}")
        out = tmp / "out"
        proc = subprocess.run([sys.executable, "-m", "aif_controller", *command(kind, out)],
                              env=env(tmp), capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        refs[kind] = (comparable(out / "summary.csv"), comparable(out / "traces.csv"))
    return refs


MOMENTS = {
    "planning": lambda out, tmp: lambda: (out / "batch.json").exists() or any(
        tmp.glob(SCRATCH_PREFIX + "*")),
    "first run": lambda out, tmp: lambda: len(finished(out)) >= 1,
    "half the runs": lambda out, tmp: lambda: len(finished(out)) >= RUNS // 2,
}


@pytest.mark.parametrize("moment", list(MOMENTS))
@pytest.mark.parametrize("kind", ["batch", "sweep"])
def test_sigterm_stops_cleanly_and_a_resume_loses_nothing(kind, moment, tmp_path, reference):
    out = tmp_path / "out"
    proc = start(kind, out, tmp_path)
    wait_for(proc, MOMENTS[moment](out, tmp_path), moment)
    os.kill(proc.pid, signal.SIGTERM)  # the batch process alone, as a service manager would
    _, err = proc.communicate(timeout=60)
    total = RUNS
    done = finished(out)
    if proc.returncode == 0:
        pytest.skip("the batch ended before the signal arrived")
    assert proc.returncode == 143, err
    assert err.strip().splitlines() == ["aif-sumo: terminated (SIGTERM)"], err
    assert len(done) < total
    # the lock is released, and no run process writes on after the batch process ended
    with claim_directory(out):
        pass
    files = run_files(out)
    time.sleep(1.5)
    assert run_files(out) == files
    assert not list(tmp_path.glob(SCRATCH_PREFIX + "*")), "scratch copies left behind"
    if (out / "summary.csv").exists():
        traces, summary = load_batch(out)  # consistent: exactly the finished runs
        assert set(traces.run_id) == set(summary.run_id[summary.outcome != "error"])
        assert len(set(traces.run_id)) == len(done)
    resumed = subprocess.run([sys.executable, "-m", "aif_controller", *command(kind, out)],
                             env=env(tmp_path), capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert len(finished(out)) == total
    summary, traces = reference[kind]
    pd.testing.assert_frame_equal(comparable(out / "summary.csv"), summary)
    pd.testing.assert_frame_equal(comparable(out / "traces.csv"), traces)


def test_sigint_is_still_exit_130_with_one_line(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "aif_controller", *command("batch", out)],
                            env=env(tmp_path), start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    wait_for(proc, lambda: len(finished(out)) >= 1, "a run finished")
    os.killpg(proc.pid, signal.SIGINT)  # the whole process group, as Ctrl-C does
    _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.skip("the batch ended before the signal arrived")
    assert proc.returncode == 130
    assert err.strip().splitlines() == ["aif-sumo: interrupted"], err
    assert (out / "traces.csv").is_file()


def test_a_sweep_removes_the_scratch_a_killed_one_left(tmp_path):
    stale = tmp_path / f"{SCRATCH_PREFIX}stale"
    stale.mkdir()
    (stale / ".aif-sumo.lock").touch()
    (stale / "0").mkdir()
    held = tmp_path / f"{SCRATCH_PREFIX}held"  # a sweep still planning in it
    held.mkdir()
    fd = os.open(held / ".aif-sumo.lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        out = tmp_path / "out"
        proc = subprocess.run([sys.executable, "-m", "aif_controller", "sweep", str(LATERAL),
                               "--vary", "v_des=10", "--runs", "1", "--jobs", "1", "--out", str(out),
                               "--controller", "constant", "--no-progress"],
                              env=env(tmp_path), capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        assert not stale.exists()
        assert held.is_dir()
    finally:
        os.close(fd)


@pytest.fixture(scope="module")
def cold_package(tmp_path_factory):
    """A copy of the package without its compiled kernels: a run of it compiles them first, as
    the first run after an install does."""
    root = tmp_path_factory.mktemp("cold")
    shutil.copytree(ROOT / "aif_controller", root / "aif_controller",
                    ignore=shutil.ignore_patterns("__pycache__"))
    return root


@pytest.mark.slow
@pytest.mark.parametrize("after", [0.5, 2.0, 10.0])
def test_ctrl_c_while_the_kernels_compile_is_exit_130_with_one_line(cold_package, tmp_path, after):
    # numba, interrupted in the middle of compiling or caching a kernel, reports the interrupt as
    # a RuntimeError or a SystemError: the command line must still say one line and exit 130
    for cache in cold_package.rglob("__pycache__"):
        shutil.rmtree(cache, ignore_errors=True)
    e = env(tmp_path)
    e["PYTHONPATH"] = str(cold_package)
    proc = subprocess.Popen([sys.executable, "-m", "aif_controller", "run",
                             str(ROOT / "scenarios" / "lateral_incursion" / "noncompliant.sumocfg"),
                             "--out", str(tmp_path / "out")],
                            cwd=cold_package, env=e, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    # counted from the first kernel numba has cached, not from the start: on a busy machine (or
    # beside another test worker) the import alone can take longer than half a second, and an
    # interrupt there reaches Python before the command line handles it
    kernels = cold_package / "aif_controller" / "model" / "kernels" / "__pycache__"
    wait_for(proc, lambda: any(kernels.glob("*.nbi")), "the kernels started compiling", timeout=120)
    time.sleep(after)
    assert proc.poll() is None, "the run ended before the signal: the kernels were not compiling"
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert err.strip().splitlines() == ["aif-sumo: interrupted"], err[-2000:]


@pytest.mark.slow
def test_the_first_run_compiles_in_two_processes_and_says_so_on_a_terminal(cold_package, tmp_path):
    import pty

    for cache in cold_package.rglob("__pycache__"):
        shutil.rmtree(cache, ignore_errors=True)
    e = env(tmp_path)
    e["PYTHONPATH"] = str(cold_package)
    master, slave = pty.openpty()
    code = ("from aif_controller.cosim.active_inference import prepare_kernels\n"
            "from aif_controller.model.kernels import warmup\n"
            "assert not warmup.cached()\n"
            "prepare_kernels()\n"
            "assert warmup.cached()\n")
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=cold_package, env=e, stderr=slave,
                            stdout=subprocess.DEVNULL)
    os.close(slave)
    chunks = []

    def read():  # as a terminal does while the run writes: a full pty blocks its writer
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # the terminal's other end is closed and drained
                break
            if not chunk:
                break
            chunks.append(chunk)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        proc.wait(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(timeout=60)
    os.close(master)
    told = b"".join(chunks)
    assert proc.returncode == 0, told.decode()
    # a terminal's line ends in "\r\n"; the progress rewrites the first in place with "\r"
    lines = told.decode().replace("\r\n", "\n").strip().split("\n")
    assert len(lines) == 2, lines
    frames = lines[0].split("\r")
    assert all(f.startswith("aif-sumo: compiling the driver's kernels (first run only, about ")
               for f in frames), frames
    counts = [tuple(map(int, re.search(r"(\d+)/(\d+) kernels, (\d+) s$", f).groups()))
              for f in frames]
    assert len(counts) >= 3, frames  # said at the start, at least once a second, at the end
    done = [c[0] for c in counts]
    assert done == sorted(done) and done[0] < done[-1] == counts[-1][1] > 0, frames
    assert lines[1].startswith("aif-sumo: compiled in "), lines
    # both halves are in the cache: the next process loads them
    loaded = subprocess.run([sys.executable, "-c", "from aif_controller.model.kernels import warmup;"
                             "import sys; sys.exit(0 if warmup.cached() else 1)"],
                            cwd=cold_package, env=e, timeout=120)
    assert loaded.returncode == 0


@pytest.mark.parametrize("signum, code, line", [(signal.SIGINT, 130, "aif-sumo: interrupted"),
                                                (signal.SIGTERM, 143, "aif-sumo: terminated (SIGTERM)")])
def test_a_signal_that_arrives_inside_a_ctypes_callback_is_still_one_line(monkeypatch, capsys,
                                                                          python_sigint, signum,
                                                                          code, line):
    # numba's compiler calls back into Python through ctypes; Python prints an exception raised
    # there as "Exception ignored ..." with a traceback, and drops it
    import argparse
    import ctypes

    from aif_controller import cli

    finished = []

    def command(args):
        callback = ctypes.CFUNCTYPE(None)(lambda: signal.raise_signal(signum))
        callback()
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:  # the dropped signal must come back to the main flow
            time.sleep(0.01)
        finished.append(True)
        return 0

    parser = argparse.ArgumentParser()
    parser.set_defaults(func=command)
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    # Python's own hook, which prints to stderr (pytest's turns the print into a warning)
    monkeypatch.setattr(sys, "unraisablehook", sys.__unraisablehook__)
    assert cli.main([]) == code
    assert not finished, "the interrupt was dropped: the command ran on to its end"
    assert capsys.readouterr().err.strip().splitlines() == [line]
