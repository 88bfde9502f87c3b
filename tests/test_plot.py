"""Figures of a batch: which PNGs are written, from a small real batch (constant controller)."""
import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from aif_controller import cli
from aif_controller.experiments.batch import plan_runs, record_completion, run_batch
from aif_controller.experiments.plot import (ego_lateral, key_moments, lane_offsets, load_batch,
                                             other_paths, plot_batch, scenario_net)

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


# ------------------------------------------------------------------ lateral position, other vehicles

def plain_lane_offset(px, py, shape):
    """Signed distance of one point from a polyline, by plain Python: the nearest segment, and the
    side of that segment's direction."""
    best = None
    for (ax, ay), (bx, by) in zip(shape[:-1], shape[1:]):
        dx, dy = bx - ax, by - ay
        t = max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy)))
        fx, fy = ax + t * dx, ay + t * dy
        dist = ((px - fx) ** 2 + (py - fy) ** 2) ** 0.5
        side = dx * (py - ay) - dy * (px - ax)
        if best is None or dist < best[0]:
            best = (dist, side)
    return best[0] if best[1] >= 0 else -best[0]


def test_lane_offsets_against_a_plain_reference():
    rng = np.random.default_rng(3)
    heading = np.cumsum(rng.uniform(-0.5, 0.5, 6))  # a gently bending lane of six segments
    steps = rng.uniform(5, 15, 6)[:, None] * np.column_stack([np.cos(heading), np.sin(heading)])
    shape = np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])
    other = np.array([[0.0, 50.0], [10.0, 50.0]])
    n = 400
    x = rng.uniform(shape[:, 0].min() - 10, shape[:, 0].max() + 10, n)
    y = rng.uniform(shape[:, 1].min() - 10, shape[:, 1].max() + 10, n)
    lanes = rng.choice(["bend", "straight", ""], n)
    got = lane_offsets(x, y, lanes, {"bend": shape, "straight": other})
    for k in range(n):
        if lanes[k] == "":
            assert np.isnan(got[k])
            continue
        want = plain_lane_offset(x[k], y[k], shape if lanes[k] == "bend" else other)
        assert got[k] == pytest.approx(want, abs=1e-6), (k, x[k], y[k], lanes[k])


@pytest.fixture(scope="module")
def bendy_batch(tmp_path_factory):
    """SUMO's own driver keeps the lane's centre along the bends of car_following."""
    out = tmp_path_factory.mktemp("bendy")
    run_batch([ROOT / "scenarios" / "car_following" / "stop_and_go.sumocfg"], runs=1, jobs=1,
              out=out, controller="sumo", progress=False)
    return out


def test_the_lateral_position_is_measured_from_the_lane_not_the_start(bendy_batch):
    traces, _ = load_batch(bendy_batch)
    net = scenario_net(bendy_batch, "car_following")
    assert net is not None
    lateral, label = ego_lateral(traces, net)
    assert "lane" in label
    on_lane = traces.ego_lane.notna()
    assert on_lane.mean() > 0.9 and lateral[on_lane].notna().all()
    assert lateral[on_lane].abs().max() < 0.3
    # in the starting pose's frame the bends move the ego by metres
    from_start, start_label = ego_lateral(traces, None)
    assert "starting pose" in start_label and from_start.abs().max() > 5.0


def test_without_the_net_the_lateral_position_says_it_is_from_the_start(batch_dir, tmp_path):
    import shutil

    out = tmp_path / "moved"
    shutil.copytree(batch_dir, out)
    (out / "batch.json").write_text("{}")  # the scenarios it names are gone
    assert scenario_net(out, "lateral_incursion") is None
    assert scenario_net(batch_dir, "lateral_incursion") is not None
    traces, _ = load_batch(batch_dir)
    li = traces[traces.scenario == "lateral_incursion"]
    lateral, _ = ego_lateral(li, scenario_net(batch_dir, "lateral_incursion"))
    # the ego departs on the centre of the eastbound lane, y = -1.825 (sumo_nets/two_lane_road)
    assert lateral.iloc[0] == pytest.approx(0.0, abs=0.01)


def test_each_other_vehicle_gets_its_own_line():
    nan = float("nan")
    trace = pd.DataFrame({"other_id": ["a", "a", "b", "b", "a", None, "b"],
                          "other_x": [0.0, 1.0, 10.0, 11.0, 2.0, nan, 12.0],
                          "other_y": [5.0, 5.0, -5.0, -5.0, 5.0, nan, -5.0]})
    paths = other_paths(trace)
    assert len(paths) == 2
    (ax, ay), (bx, by) = paths
    np.testing.assert_array_equal(ax, [0.0, 1.0, nan, nan, 2.0])
    np.testing.assert_array_equal(ay, [5.0, 5.0, nan, nan, 5.0])
    np.testing.assert_array_equal(bx, [10.0, 11.0, nan, nan, 12.0])
    np.testing.assert_array_equal(by, [-5.0, -5.0, nan, nan, -5.0])
