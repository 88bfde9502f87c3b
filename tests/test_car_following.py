"""A SUMO lead vehicle that slows down, stops and drives on: the ego follows it at a safe gap,
stops behind it and drives on to the end of its route (docs/scenarios.md, Car following; the
safety preference of docs/model.md). Real runs of the shipped scenario, seeds 0-9."""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import pandas as pd
import pytest

from conftest import SCENARIOS, run_cli

SEEDS = range(10)
CONFIG = SCENARIOS / "car_following" / "stop_and_go.sumocfg"


def _run(tmp_path, seed):
    out = tmp_path / f"seed{seed}"
    proc = run_cli("run", CONFIG, "--out", out, "--seed", str(seed), timeout=600)
    assert proc.returncode == 0, proc.stderr
    return pd.read_csv(out / "summary.csv").iloc[0], pd.read_csv(out / "trace.csv")


@pytest.mark.slow
def test_the_ego_follows_a_lead_that_stops_and_drives_on_without_a_collision(tmp_path):
    with ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(lambda s: _run(tmp_path, s), SEEDS))
    for seed, (summary, trace) in zip(SEEDS, runs):
        assert summary.outcome != "collision", seed
        # it keeps a gap (bumper to bumper, the lead ahead in its lane) while the lead stops
        assert summary.min_distance >= 2.0, (seed, summary.min_distance)
        # it slows down behind the stopping lead ...
        assert trace.ego_speed.min() < 5.0, (seed, trace.ego_speed.min())
        # ... and drives on after it to the end of its trip, faster than half its desired speed
        assert summary.end_reason == "ego_arrived", (seed, summary.end_reason)
        assert trace.ego_speed.iloc[-1] > 8.0, (seed, trace.ego_speed.iloc[-1])
