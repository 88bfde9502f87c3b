"""The reproduction report, from a small real batch of the paper's scenarios (constant controller)."""
import re

import pandas as pd
import pytest

from aif_controller import cli
from aif_controller.experiments.papers import emotion as report


@pytest.fixture(scope="module")
def repro_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    code = cli.main(["reproduce", "--out", str(out), "--runs", "4", "--jobs", "2",
                     "--controller", "constant", "--no-progress"])
    assert code == 0
    return out


def table_after(text, heading):
    section = text.split(heading, 1)[1]
    rows = [ln for ln in section.splitlines() if ln.startswith("|")]
    header = [c.strip() for c in rows[0].strip("|").split("|")]
    body = []
    for ln in rows[2:]:
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", ln.strip().strip("|"))]
        body.append(dict(zip(header, cells)))
        if ln is rows[-1]:
            break
    return body


def test_outcome_counts_match_summary(repro_dir):
    text = (repro_dir / "report.md").read_text()
    summary = pd.read_csv(repro_dir / "summary.csv")
    assert len(summary) == 8  # 2 scenarios x 2 variants x 2 seeds
    rows = table_after(text, "## Outcomes")[:4]
    assert {(r["scenario"], r["variant"]) for r in rows} == {
        (s, v) for s in report.PAPER_SCENARIOS for v in report.PAPER_VARIANTS}
    for r in rows:
        g = summary[(summary.scenario == r["scenario"]) & (summary.variant == r["variant"])]
        assert int(r["runs"]) == len(g) == 2
        for outcome in ("collision", "avoided", "no_conflict", "error"):
            assert int(r[outcome]) == int((g.outcome == outcome).sum()), (r, outcome)
    assert "wall time:" in text
    assert "figures/lateral_incursion_trajectories.png" in text


def test_findings_are_checked_on_the_runs(repro_dir):
    text = (repro_dir / "report.md").read_text()
    rows = table_after(text, "## The paper's findings")
    by = {(r["scenario"], r["variant"], r["paper"]): r for r in rows}
    summary = pd.read_csv(repro_dir / "summary.csv")
    # keeping speed and heading: no collision on the compliant road ...
    lc = by[("lateral_incursion", "compliant", "no collision")]
    assert lc["holds"] == "yes" and lc["measured"] == "0 of 2 runs collided"
    # ... and a crash at the junction in every run, so "some runs" (not all) does not hold
    n_coll = int(((summary.scenario == "intersection") & (summary.variant == "noncompliant")
                  & (summary.outcome == "collision")).sum())
    some = by[("intersection", "noncompliant", "some runs end in a collision")]
    assert some["measured"] == f"{n_coll} of 2 runs collided"
    assert some["holds"] == ("yes" if 0 < n_coll < 2 else "**no**")
    # the constant controller computes no emotion: those findings cannot be checked, never pass
    arousal = by[("lateral_incursion", "noncompliant", "arousal peaks near 3.8 s")]
    assert arousal["holds"] == "n/a"
    assert all(r["criterion"] for r in rows)


def test_findings_on_synthetic_measures():
    """Thresholds cut both ways: a peak at the paper's time holds, one far from it does not."""
    def measures(peak_time):
        return pd.DataFrame({
            "run_id": ["a", "b"], "scenario": "lateral_incursion", "variant": "noncompliant",
            "outcome": "avoided", "peak_arousal": 0.9, "peak_arousal_time": peak_time,
            "labels": [("calm", "angry", "relaxed")] * 2})

    def verdict(m):
        return {f.statement: f.holds for f in report.findings(m)}["arousal peaks near 3.8 s"]

    # the report's table states the criterion "3.8 ± 1 s": just inside holds, just outside
    # does not, either side (a looser or tighter tolerance, or a one-sided test, fails here)
    for off in (0.0, 0.95, -0.95):
        assert verdict(measures(3.8 + off)) is True, off
    for off in (1.05, -1.05, 2.2):
        assert verdict(measures(3.8 + off)) is False, off
