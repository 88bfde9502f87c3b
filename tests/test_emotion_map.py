"""``aif-sumo plot --map``: the emotion map over the net, from a real short run of the driver."""
from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from aif_controller.experiments import emotion_map as em

from conftest import NETS, SCENARIOS, run_cli

END = 9  # s of simulated time: the approach, the crossing car's threat (from 5 s) and the wait


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A run of the driver on a copy of ``scenarios/intersection`` (the crossing car that does not
    yield) cut to ``END`` s."""
    tmp = tmp_path_factory.mktemp("emap")
    shutil.copytree(SCENARIOS / "intersection", tmp / "scenarios" / "intersection")
    shutil.copytree(NETS, tmp / "sumo_nets")
    cfg = tmp / "scenarios" / "intersection" / "noncompliant.sumocfg"
    text = cfg.read_text()
    assert '<end value="15"/>' in text
    cfg.write_text(text.replace('<end value="15"/>', f'<end value="{END}"/>'))
    out = tmp / "run"
    proc = run_cli("run", cfg, "--out", out, timeout=900)
    assert proc.returncode == 0, proc.stderr
    return out


def _trace(run_dir: Path) -> pd.DataFrame:
    return pd.read_csv(run_dir / "trace.csv")


def _error_line(proc) -> str:
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("aif-sumo: error: "), proc.stderr
    return lines[0]


def _cell_means(df: pd.DataFrame, column: str, cell: float, min_count: int) -> dict:
    """{(x_low, y_low): mean} of the cells with at least ``min_count`` values, by pandas."""
    df = df[df[column].notna()]
    keys = [(math.floor(x / cell), math.floor(y / cell)) for x, y in zip(df.ego_x, df.ego_y)]
    groups = df.assign(i=[k[0] for k in keys], j=[k[1] for k in keys]).groupby(["i", "j"])[column]
    stats = groups.agg(["mean", "count"])
    stats = stats[stats["count"] >= min_count]
    return {(i * cell, j * cell): m for (i, j), m in stats["mean"].items()}


def _plotted_cells(ax) -> dict:
    """{(x_low, y_low): value} of the cells the panel's mesh colours (the unmasked ones)."""
    from matplotlib.collections import QuadMesh

    mesh = next(c for c in ax.collections if isinstance(c, QuadMesh))
    coords = mesh.get_coordinates()  # (ny+1, nx+1, 2) corners
    values = mesh.get_array()
    values = values.reshape(coords.shape[0] - 1, coords.shape[1] - 1)
    return {(float(coords[j, i, 0]), float(coords[j, i, 1])): float(values[j, i])
            for j in range(values.shape[0]) for i in range(values.shape[1])
            if not np.ma.is_masked(values[j, i])}


def test_bin_means_against_a_loop():
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-20, 15, 400), rng.uniform(-7, 9, 400)
    v = rng.normal(size=400)
    v[rng.random(400) < 0.2] = np.nan
    xe, ye, mean = em.bin_means(x, y, v, 3.0, 4)
    cells: dict = {}
    for xi, yi, vi in zip(x, y, v):
        if not math.isnan(vi):
            cells.setdefault((math.floor(xi / 3.0), math.floor(yi / 3.0)), []).append(vi)
    expect = {k: sum(s) / len(s) for k, s in cells.items() if len(s) >= 4}
    got = {(round(xe[i] / 3.0), round(ye[j] / 3.0)): mean[j, i]
           for j in range(mean.shape[0]) for i in range(mean.shape[1]) if not np.isnan(mean[j, i])}
    assert got.keys() == expect.keys()
    for k in expect:
        assert got[k] == pytest.approx(expect[k], rel=1e-12)


@pytest.mark.slow
def test_one_run_is_drawn_as_its_points(run_dir):
    proc = run_cli("plot", "--map", run_dir)
    assert proc.returncode == 0, proc.stderr
    figure = run_dir / em.FIGURE
    assert proc.stdout.strip() == str(figure)
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    df = _trace(run_dir)
    assert df.arousal_norm.max() > 0.1 and df.valence.min() < -1.0  # something to map
    data = em.read_traces(run_dir)
    assert data.net.name == "priority_crossing.net.xml"
    fig = em.draw_map(data)
    for ax, (column, *_) in zip(fig.axes, em.PANELS):
        points = ax.collections[-1]
        keep = df[column].notna()
        assert keep.sum() > 10
        np.testing.assert_array_equal(points.get_offsets(), df[keep][["ego_x", "ego_y"]].to_numpy())
        np.testing.assert_array_equal(points.get_array(), df[keep][column].to_numpy())
        # the view is the path and its margin, not the whole net
        lo, hi = ax.get_xlim()
        assert lo <= df.ego_x.min() - em.MARGIN + 1e-9 and hi >= df.ego_x.max() + em.MARGIN - 1e-9
        assert hi - lo <= max(df.ego_x.max() - df.ego_x.min() + 2 * em.MARGIN, em.LEAST_SPAN) + 1e-6
    valence_norm = fig.axes[1].collections[-1].norm
    assert valence_norm.vcenter == 0.0 and valence_norm.vmin == -valence_norm.vmax


@pytest.mark.slow
def test_a_tree_of_traces_is_drawn_as_cell_means(run_dir, tmp_path):
    """Two runs, one of them a vehicle's sub-directory: each cell the mean over both."""
    df = _trace(run_dir)
    tree = tmp_path / "tree"
    shutil.copytree(run_dir, tree / "a")
    # another driver's feelings on every third step of the same path: cells of one row are left out
    other = df.iloc[::3].copy()
    other["valence"] = -0.5 * other["valence"] - 0.1
    other["arousal_norm"] = 1.0 - other["arousal_norm"]
    (tree / "b" / "veh1").mkdir(parents=True)
    other.to_csv(tree / "b" / "veh1" / "trace.csv", index=False)
    # the net from the scenario the traces name, beside the tree as scenarios/<scenario>/
    shutil.copytree(run_dir.parent / "scenarios", tmp_path / "scenarios")
    shutil.copytree(run_dir.parent / "sumo_nets", tmp_path / "sumo_nets")

    out = tmp_path / "map.png"
    proc = run_cli("plot", "--map", tree, "--cell", 4, "--min-count", 3, "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert not (tree / em.FIGURE).exists()

    data = em.read_traces(tree)
    assert [p.relative_to(tree).as_posix() for p in data.sources] == ["a/trace.csv",
                                                                      "b/veh1/trace.csv"]
    both = pd.concat([df, other])
    fig = em.draw_map(data, cell=4.0, min_count=3)
    for ax, (column, *_) in zip(fig.axes, em.PANELS):
        expect = _cell_means(both, column, 4.0, 3)
        got = _plotted_cells(ax)
        assert len(expect) > 3 and len(_cell_means(both, column, 4.0, 1)) > len(expect)
        assert got.keys() == expect.keys()
        for k in expect:
            assert got[k] == pytest.approx(expect[k], rel=1e-9, abs=1e-12)


@pytest.mark.slow
def test_bad_input_is_one_line(run_dir, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert str(empty) in _error_line(run_cli("plot", "--map", empty))

    missing = tmp_path / "nowhere.net.xml"
    line = _error_line(run_cli("plot", "--map", run_dir, "--net", missing))
    assert str(missing) in line and "--net" in line

    lost = tmp_path / "lost"
    lost.mkdir()
    df = _trace(run_dir)
    df.assign(scenario="nosuchscenario").to_csv(lost / "trace.csv", index=False)
    line = _error_line(run_cli("plot", "--map", lost))
    assert "nosuchscenario/noncompliant" in line and "--net" in line

    calm = tmp_path / "calm"
    calm.mkdir()
    df.assign(valence=np.nan, arousal_norm=np.nan).to_csv(calm / "trace.csv", index=False)
    assert "valence" in _error_line(run_cli("plot", "--map", calm, "--net", missing))

    assert "--cell" in _error_line(run_cli("plot", "--map", run_dir, "--cell", 0))
    assert "--map" in _error_line(run_cli("plot"))
