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
