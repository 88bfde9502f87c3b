"""The emotion signals of real runs of the shipped scenarios (docs/emotion.md, docs/findings.md).

One seeded run of each of the four variants, with the active inference driver; the assertions
read the traces the command line wrote.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytestmark = pytest.mark.slow  # four runs of the driver in one batch (the suite's second longest)

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = [ROOT / "scenarios" / s / f"{v}.sumocfg"
            for s in ("lateral_incursion", "intersection") for v in ("compliant", "noncompliant")]
EMOTION_COLUMNS = ["p_collision", "valence", "valence_actual", "valence_expected", "valence_onestep",
                   "arousal", "arousal_norm", "arousal_kinematic", "emotion_x", "emotion_y",
                   "emotion_angle"]


@pytest.fixture(scope="module")
def traces(tmp_path_factory):
    out = tmp_path_factory.mktemp("findings")
    r = subprocess.run([sys.executable, "-m", "aif_controller", "batch", *map(str, VARIANTS),
                        "--runs", "1", "--jobs", "2", "--out", str(out), "--no-progress"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    t = pd.read_csv(out / "traces.csv")
    return {(s, v): g for (s, v), g in t.groupby(["scenario", "variant"])}


def test_every_row_has_every_emotion_column_finite(traces):
    for key, g in traces.items():
        planned = g[g.emotion.notna()]
        # every planning step; only a collision row between two steps has no controller values
        assert len(planned) >= len(g) - 1, key
        assert np.isfinite(planned[EMOTION_COLUMNS].to_numpy(float)).all(), key
        assert set(planned.emotion) <= {"happy", "excited", "alert", "angry", "sad", "depressed",
                                        "calm", "relaxed"}


@pytest.mark.parametrize("scenario", ["lateral_incursion", "intersection"])
def test_non_compliance_lowers_valence_and_raises_arousal(traces, scenario):
    ok, bad = traces[(scenario, "compliant")], traces[(scenario, "noncompliant")]
    assert bad.valence.min() < ok.valence.min()
    assert bad.arousal_norm.max() > ok.arousal_norm.max()
    # at some step the violation is both unpleasant and arousing: the circumplex's upper left
    # (angry, or sad above the horizontal axis), which the compliant run never reaches
    def upset(g):
        return ((g.emotion_x <= -0.25) & (g.emotion_y > 0)).any()
    assert upset(bad) and not upset(ok)


def test_compliant_intersection_stays_calm(traces):
    g = traces[("intersection", "compliant")].dropna(subset=["emotion"])
    assert (g.arousal_norm < 0.2).mean() > 0.9
    assert (g.emotion == "calm").mean() > 0.9
