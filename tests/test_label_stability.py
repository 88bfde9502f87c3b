"""The label's stability (``docs/emotion.md``, Label stability) as the emotion report and the
roads benchmark give it, recomputed here from the runs' traces by a plain count."""
from __future__ import annotations

import math
import subprocess
import sys

import pytest

from aif_controller import cli
from aif_controller.experiments.findings import label_changes

from conftest import REPO, read_csv
from test_ca_report import first_table
from test_report import table_after


def plain_changes(rows):
    """(changes, changes per minute) of one trace's rows: the label's changes between labelled
    planning steps, over the minutes from the first labelled step to the last."""
    labelled = [(float(r["time"]), r["emotion"]) for r in rows if r["emotion"] != ""]
    changes = sum(a[1] != b[1] for a, b in zip(labelled, labelled[1:]))
    return changes, changes / ((labelled[-1][0] - labelled[0][0]) / 60.0)


@pytest.mark.slow
def test_the_emotion_report_counts_each_runs_label_changes(tmp_path):
    assert cli.main(["reproduce", "--out", str(tmp_path), "--runs", "2", "--jobs", "2",
                     "--no-progress", "--no-predictions"]) == 0
    rows = {(r["scenario"], r["variant"]): r
            for r in first_table((tmp_path / "report.md").read_text(), "## Label stability")}
    for scenario in ("lateral_incursion", "intersection"):
        for variant in ("compliant", "noncompliant"):
            trace = read_csv(tmp_path / "runs" / scenario / variant / "seed0" / "trace.csv")
            changes, per_min = plain_changes(trace)
            row = rows[(scenario, variant)]
            assert row["n"] == "1"
            assert float(row["label changes"]) == changes
            assert float(row["changes / min"]) == pytest.approx(per_min, abs=0.05)
            assert row["≤ 2 changes"] == ("100 %" if changes <= 2 else "0 %")


def test_the_roads_benchmark_gives_the_label_changes_per_minute(tmp_path):
    proc = subprocess.run([sys.executable, str(REPO / "benchmarks" / "roads.py"), "--nets", "highway",
                           "--seeds", "1", "--duration", "10", "--warmup", "0", "--jobs", "1",
                           "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    run = read_csv(tmp_path / "runs.csv")[0]
    trace = [r for r in read_csv(tmp_path / "runs" / "highway" / "seed0" / "trace.csv")
             if r.get("v_des", "") != ""]
    changes, per_min = plain_changes(trace)
    assert float(run["label_changes"]) == changes
    assert float(run["label_changes_per_min"]) == pytest.approx(per_min, rel=1e-9)
    cell = table_after((tmp_path / "roads.md").read_text(), "\n")[0]["label changes / min"]
    assert cell == f"{per_min:.1f}"


def test_label_changes_skip_missing_labels():
    labels = ["calm", "calm", None, "calm", "alert", float("nan"), "alert", "calm", ""]
    times = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6]
    changes, per_min = label_changes(labels, times)
    # calm -> alert -> calm; the minutes from the first labelled step (0 s) to the last (1.4 s)
    assert changes == 2 and per_min == pytest.approx(2 / (1.4 / 60))
    assert label_changes(["calm"] * 4, [0.0, 0.2, 0.4, 0.6]) == (0.0, 0.0)
    assert all(math.isnan(x) for x in label_changes([None, ""], [0.0, 0.2]))
