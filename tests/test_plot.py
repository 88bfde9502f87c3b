"""Figures of a batch: which PNGs are written, from a small real batch (constant controller)."""
import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from aif_controller import cli
from aif_controller.experiments.batch import plan_runs, record_completion, run_batch
from aif_controller.experiments.plot import key_moments, plot_batch

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = [ROOT / "scenarios" / "lateral_incursion" / "noncompliant.sumocfg",
             ROOT / "scenarios" / "intersection" / "compliant.sumocfg"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def batch_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("batch")
    run_batch(SCENARIOS, runs=2, jobs=2, out=out, controller="constant", progress=False)
    return out


def png_size(path):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, path
    width, height = struct.unpack(">II", data[16:24])
    return width, height, len(data)


def coloured_fraction(path) -> float:
    """Fraction of the figure's pixels in a saturated colour: the data (lines, markers, patches),
    not the white background or the grey and black axes, grid and text."""
    from matplotlib.image import imread

    rgb = imread(path)[..., :3]
    return float(((rgb.max(axis=-1) - rgb.min(axis=-1)) > 0.25).mean())


def test_constant_controller_figures(batch_dir):
    """No emotion columns (constant controller): trajectories and kinematics only."""
    code = cli.main(["plot", str(batch_dir)])
    assert code == 0
    names = sorted(p.name for p in (batch_dir / "figures").glob("*.png"))
    assert names == ["intersection_kinematics.png", "intersection_trajectories.png",
                     "lateral_incursion_kinematics.png", "lateral_incursion_trajectories.png"]
    for name in names:
        w, h, size = png_size(batch_dir / "figures" / name)
        assert 300 < w <= 1400 and 200 < h <= 1400 and size < 400_000
        # the runs are drawn, not only empty axes
        assert coloured_fraction(batch_dir / "figures" / name) > 0.002, name


def test_emotion_figures_and_predictions(batch_dir, tmp_path):
    """With emotion columns and a predictions.npz, all four figures are drawn."""
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(batch_dir, out)
    traces = pd.read_csv(out / "traces.csv")
    rng = np.random.default_rng(0)
    n = len(traces)
    traces["valence"] = rng.normal(0, 50, n)
    traces["arousal_norm"] = rng.uniform(0, 1, n)
    traces["g_prag_collision"] = -rng.uniform(0, 1000, n)
    traces["emotion_x"] = np.tanh(traces.valence / 100)
    traces["emotion_y"] = 2 * traces.arousal_norm - 1
    traces["replanned"] = 0
    traces.loc[traces.index[5], "replanned"] = 1
    traces.to_csv(out / "traces.csv", index=False)
    run = traces[traces.run_id == "lateral_incursion/noncompliant/seed0"]
    T, H, P = len(run), 30, 75
    ego_plan = np.zeros((T, H, 5), np.float32)
    ego_plan[..., 0] = run.ego_x.to_numpy()[:, None] + np.arange(H) * 3.6
    ego_plan[..., 1] = run.ego_y.to_numpy()[:, None]
    other = np.zeros((T, P, H, 2), np.float32)
    other[..., 0] = run.other_x.to_numpy()[:, None, None] - np.arange(H) * 3.6
    other[..., 1] = run.other_y.to_numpy()[:, None, None] + rng.normal(0, 1, (T, P, 1))
    np.savez(out / "runs" / "lateral_incursion" / "noncompliant" / "seed0" / "predictions.npz",
             time=run.time.to_numpy(), ego_plan=ego_plan, other_pred=other,
             other_weights=np.full((T, P), 1 / P, np.float32))
    # recorded as a run records its files: plot draws only predictions whose checksum matches
    spec = plan_runs(SCENARIOS, 2, out, "constant", None, ())[0]
    assert spec.run_id == "lateral_incursion/noncompliant/seed0"
    assert record_completion(spec) is None

    written = plot_batch(out)
    emotion = (out / "figures" / "lateral_incursion_emotion.png").read_bytes()
    names = sorted(p.name for p in written)
    assert names == sorted(f"{s}_{k}.png" for s in ("lateral_incursion", "intersection")
                           for k in ("trajectories", "kinematics", "emotion", "circumplex"))
    for path in written:
        png_size(path)
        assert coloured_fraction(path) > 0.002, path.name
    assert key_moments(run)[0] == pytest.approx(float(run.time.iloc[5]))
    # the emotion figure draws the data: other valence values give another picture
    traces["valence"] = -traces["valence"].abs() * 3
    traces.to_csv(out / "traces.csv", index=False)
    plot_batch(out)
    assert (out / "figures" / "lateral_incursion_emotion.png").read_bytes() != emotion


def test_plot_without_batch_is_a_user_error(tmp_path, capsys):
    assert cli.main(["plot", str(tmp_path)]) == 2
    assert "traces.csv" in capsys.readouterr().err


def test_figures_drawn_in_processes_are_the_same_files(batch_dir, tmp_path):
    """plot_batch(jobs=2) draws each scenario in a process of its own: the same PNGs, byte for
    byte, in the same order as drawn one after the other here."""
    import shutil

    one, two = tmp_path / "one", tmp_path / "two"
    shutil.copytree(batch_dir, one)
    shutil.copytree(batch_dir, two)
    here, there = plot_batch(one), plot_batch(two, jobs=2)
    assert len(here) == 4 and [p.name for p in here] == [p.name for p in there]
    for a, b in zip(here, there):
        assert b.parent == two / "figures" and a.read_bytes() == b.read_bytes(), a.name
