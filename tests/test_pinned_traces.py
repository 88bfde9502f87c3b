"""Pinned traces: the planner quantities of the first seconds of each shipped variant, seed 0.

A speed-up must not change what the model computes (docs/model.md, "Implementation and
speed"), so these traces must match the pinned values in ``pinned_traces.json`` within
floating-point noise. Each variant runs through the command line with the end time of a copy
of its sumocfg cut to ``END`` seconds, a few seconds of wall time each.

A DELIBERATE model change moves these numbers. Re-pin after it, and say so in the commit:

    AIF_REPIN=1 .venv/bin/python -m pytest tests/test_pinned_traces.py

rewrites ``tests/pinned_traces.json`` from the current code (the tests then pass trivially;
review the diff of the JSON file before committing it).
"""
from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path

import pytest

from conftest import run_ok

PINS = Path(__file__).with_name("pinned_traces.json")
#: simulated seconds per variant: long enough to cover the first replans and collision risks
END = {"lateral_incursion": 4.8, "intersection": 5.0}
VARIANTS = [(s, v) for s in END for v in ("compliant", "noncompliant")]
COLUMNS = ["ego_x", "ego_y", "ego_speed", "ego_accel", "ego_steer_rate", "g_prag", "p_collision",
           "surprise", "valence", "arousal"]
EXACT = ["replanned", "emotion"]
#: floating-point noise only: a real change of the model moves these values by far more
RTOL, ATOL = 1e-7, 1e-7
REPIN = os.environ.get("AIF_REPIN", "") not in ("", "0")


def _trace(scenario_copy, tmp_path, name: str, variant: str) -> list[dict]:
    cfg = scenario_copy(name, variant)
    text = re.sub(r'<end value="[^"]*"/>', f'<end value="{END[name]}"/>', cfg.read_text())
    cfg.write_text(text)
    trace, _ = run_ok(cfg, tmp_path / "out", controller="active_inference", seed=0)
    return [{c: r[c] for c in ["step", *COLUMNS, *EXACT]} for r in trace if r["emotion"]]


@pytest.mark.parametrize("name,variant", VARIANTS)
def test_trace_matches_pins(scenario_copy, tmp_path, name, variant):
    rows = _trace(scenario_copy, tmp_path, name, variant)
    key = f"{name}/{variant}"
    if REPIN:
        pins = json.loads(PINS.read_text()) if PINS.exists() else {}
        pins[key] = rows
        PINS.write_text(json.dumps(pins, indent=1, sort_keys=True) + "\n")
        return
    pinned = json.loads(PINS.read_text())[key]
    assert len(rows) == len(pinned) >= 20
    for got, want in zip(rows, pinned):
        assert got["step"] == want["step"]
        for c in EXACT:
            assert got[c] == want[c], (key, got["step"], c)
        for c in COLUMNS:
            g, w = float(got[c]), float(want[c])
            assert math.isclose(g, w, rel_tol=RTOL, abs_tol=ATOL), (key, got["step"], c, g, w)
