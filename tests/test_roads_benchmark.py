"""The roads benchmark's command line rejects bad input with one line and exit 2."""
from __future__ import annotations

import subprocess
import sys

import pytest

from conftest import REPO

BENCH = REPO / "benchmarks" / "roads.py"


@pytest.mark.parametrize("args, names", [
    (["--nets", "grid,moon"], "--nets"),
    (["--seeds", "0"], "--seeds"),
    (["--duration", "5"], "--duration"),
    (["--period", "0"], "--period"),
])
def test_bad_options_give_one_line_and_exit_2(tmp_path, args, names):
    proc = subprocess.run([sys.executable, str(BENCH), *args, "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and names in lines[0] and "Traceback" not in proc.stderr


def test_a_short_highway_run_goes_through_end_to_end(tmp_path):
    proc = subprocess.run([sys.executable, str(BENCH), "--nets", "highway", "--seeds", "1",
                           "--duration", "10", "--warmup", "0", "--jobs", "1", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    row = next(line for line in proc.stdout.splitlines() if line.startswith("| highway"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1:3] == ["1", "0"], row  # one run, none failed
    assert (tmp_path / "runs.csv").exists() and (tmp_path / "roads.md").exists()
