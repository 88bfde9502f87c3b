"""Shared helpers. libsumo runs one simulation per process, so every test that runs SUMO does it
in a subprocess through the command line (``python -m aif_controller ...``)."""
from __future__ import annotations

import csv
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "scenarios"
NETS = REPO / "sumo_nets"


def run_cli(*args, env: dict | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    """``python -m aif_controller ARGS`` in a fresh process; returns the completed process."""
    full_env = dict(os.environ)
    full_env["PYTHONPATH"] = str(REPO) + os.pathsep + full_env.get("PYTHONPATH", "")
    full_env.update(env or {})
    return subprocess.run([sys.executable, "-m", "aif_controller", *map(str, args)],
                          capture_output=True, text=True, env=full_env, timeout=timeout)


def read_csv(path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def run_ok(cfg, out, *extra, controller="constant", seed=0) -> tuple[list[dict], dict]:
    """Run a scenario that must succeed; its trace rows and summary row."""
    proc = run_cli("run", cfg, "--out", out, "--seed", seed, "--controller", controller, *extra)
    assert proc.returncode == 0, proc.stderr
    return read_csv(Path(out) / "trace.csv"), read_csv(Path(out) / "summary.csv")[0]


def pytest_sessionstart(session):
    """With parallel workers (pytest-xdist's ``-n``), compile the driver model's kernels once,
    before the workers start.

    numba's cache is a set of files per kernel, an index and the compiled code, written without
    a lock: workers compiling the same kernels at once in a fresh clone would race on each index.
    This hook runs in the controlling process before xdist's own (``trylast``) starts the workers;
    a warm cache makes it a load of about a second. A failure is left to the tests to report."""
    config = session.config
    if hasattr(config, "workerinput") or not config.pluginmanager.has_plugin("dsession"):
        return
    code = "from aif_controller.cosim.active_inference import prepare_kernels; prepare_kernels()"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p))
    subprocess.run([sys.executable, "-c", code], env=env, stdin=subprocess.DEVNULL,
                   capture_output=True)


@pytest.fixture
def scenario_copy(tmp_path):
    """A function copying a shipped scenario (and its net) into tmp_path, for editing in a test.

    Returns the path of the copied sumocfg; the net is copied to the same relative location.
    """
    def copy(name: str, variant: str) -> Path:
        src = SCENARIOS / name
        dst = tmp_path / "scenarios" / name
        shutil.copytree(src, dst)
        shutil.copytree(NETS, tmp_path / "sumo_nets", dirs_exist_ok=True)
        return dst / f"{variant}.sumocfg"
    return copy


def netconvert() -> str:
    """Path of netconvert from the eclipse-sumo package (or on PATH)."""
    from aif_controller.cosim.sumo_home import sumo_binary

    found = sumo_binary("netconvert")
    if not found:
        pytest.skip("netconvert not available")
    return found


def build_net(directory: Path, nodes: str, edges: str, connections: str | None = None,
              *options: str, name: str = "n") -> Path:
    """``directory/NAME.net.xml`` built by netconvert from plain-XML ``nodes``, ``edges`` and
    ``connections`` (file texts), without turnarounds, with extra netconvert ``options``."""
    files = {"nod": nodes, "edg": edges} | ({"con": connections} if connections else {})
    args = []
    for kind, text in files.items():
        (directory / f"{name}.{kind}.xml").write_text(text)
        args += [{"nod": "-n", "edg": "-e", "con": "-x"}[kind], f"{name}.{kind}.xml"]
    net = directory / f"{name}.net.xml"
    subprocess.run([netconvert(), *args, "--no-turnarounds", *options, "-o", net.name],
                   cwd=directory, check=True, capture_output=True)
    return net


@pytest.fixture
def python_sigint():
    """SIGINT handled as a command line's Python process handles it (``KeyboardInterrupt``),
    for a test that calls ``cli.main`` in-process: pytest-xdist's workers ignore SIGINT, and
    ``cli.main`` leaves an ignored SIGINT ignored, as a shell's background job expects."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
