"""The live view: what it draws (against a recording adapter), and a real sumo-gui run under Xvfb
that gives the headless run's trace and shows the ego in its label's colour."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from aif_controller.cosim.interface import Decision, DriverView
from aif_controller.cosim.gui import (COMPLIANCE_COLOURS, HORIZON_STRIDE, LABEL_COLOURS,
                                      PARTICLES_SHOWN, VIEW_WIDTH, LiveView, thin_particles)
from aif_controller.model.driver import OtherPrediction
from conftest import REPO, SCENARIOS, read_csv, run_cli

LI = SCENARIOS / "lateral_incursion" / "noncompliant.sumocfg"


class RecordingSumo:
    """The drawing part of SumoAdapter's API, recording what is drawn."""

    def __init__(self, fitted_width=600.0):
        self.polygons, self.pois, self.colours, self.calls = {}, {}, {}, []
        self.fitted_width = fitted_width  # m across at zoom 100 %: the net fitted by its tighter side
        self.zoom = 100.0

    def set_color(self, vid, rgba):
        self.colours[vid] = rgba

    def draw_polygon(self, pid, shape, rgba, fill, layer, line_width=0.1):
        self.polygons[pid] = (np.asarray(shape), rgba, fill)

    def remove_polygon(self, pid):
        del self.polygons[pid]

    def draw_poi(self, pid, x, y, rgba, text, layer):
        self.pois[pid] = (x, y, text)

    def remove_poi(self, pid):
        del self.pois[pid]

    def drawn(self):
        return set(self.polygons), set(self.pois)

    def set_schema(self, name):
        self.calls.append(("schema", name))

    def track(self, vid, zoom=None):
        self.calls.append(("track", vid, zoom))
        if zoom is not None:
            self.zoom = zoom

    def view_boundary(self):
        half = 0.5 * self.fitted_width * 100.0 / self.zoom  # the width shown ∝ 1 / zoom
        return (-half, -0.4 * half, half, 0.4 * half)

    def screenshot(self, path):
        self.calls.append(("screenshot", path))

    def step(self):
        self.calls.append(("step",))


def test_thin_particles_matches_a_loop():
    rng = np.random.default_rng(3)
    pos, w = rng.normal(size=(40, 30, 2)), rng.random(40)
    got = thin_particles(pos, w, shown=7, stride=5)
    heaviest = sorted(range(40), key=lambda i: -w[i])[:7]
    expected = [pos[i, k] for i in heaviest for k in range(4, 30, 5)]
    assert np.array_equal(got, np.array(expected))


def test_live_view_draws_and_removes_everything():
    sumo = RecordingSumo()
    view = LiveView(sumo, "ego", follow=True, net_boundary=(-100, -5, 500, 5))
    view.start()
    assert sumo.calls[0] == ("schema", "aif-sumo") and sumo.calls[1][:2] == ("track", "ego")
    rng = np.random.default_rng(0)
    preds = (OtherPrediction("a", rng.normal(size=(75, 30, 2)), np.full(75, 1 / 75), 1.0, False),
             OtherPrediction("b", rng.normal(size=(75, 30, 2)), np.full(75, 1 / 75), 1e-5, True))
    path = np.c_[np.linspace(1, 30, 30), np.zeros(30)]
    dv = DriverView(path, preds, valence=-120.0, arousal_norm=0.8, label="alert")
    view.update(3, np.array([0.0, 0.0, 0.0, 10.0, 0.0]), Decision(0.0, 0.0, view=dv))
    squares = PARTICLES_SHOWN * (30 // HORIZON_STRIDE)
    assert len([p for p in sumo.polygons if p.startswith("aif.particle.a.")]) == squares
    assert sumo.colours == {"ego": LABEL_COLOURS["alert"], "a": COMPLIANCE_COLOURS["compliant"],
                            "b": COMPLIANCE_COLOURS["trust_lost"]}
    shape, _, fill = sumo.polygons["aif.path"]
    assert not fill and np.array_equal(shape[1:], path) and np.array_equal(shape[0], [0, 0])
    x, y, text = sumo.pois["aif.emotion"]
    assert y > 0 and "-120" in text and "0.80" in text and "alert" in text  # beside, to its left
    # a vehicle no longer perceived loses its particles
    view.update(4, np.zeros(5), Decision(0.0, 0.0, view=DriverView(path, preds[:1], 0.0, 0.1, "calm")))
    assert not [p for p in sumo.polygons if p.startswith("aif.particle.b.")]
    assert sumo.colours["ego"] == LABEL_COLOURS["calm"]
    view.finish(flush=True)
    assert sumo.drawn() == (set(), set())


@pytest.mark.parametrize("net_boundary, fitted_width", [
    ((-100, -5, 500, 5), 612.0),     # a long road: fitted by its length
    ((-200, -200, 200, 200), 985.0),  # a crossing: fitted by its height, the view wider than it
])
def test_the_view_follows_the_ego_about_100_m_across(net_boundary, fitted_width):
    sumo = RecordingSumo(fitted_width)
    LiveView(sumo, "ego", follow=True, net_boundary=net_boundary).start()
    x0, _, x1, _ = sumo.view_boundary()
    assert x1 - x0 == pytest.approx(VIEW_WIDTH) and 80.0 <= VIEW_WIDTH <= 120.0
    assert sumo.calls[-1][:2] == ("track", "ego")


_VIEW_PROBE = """
import json, sys
from aif_controller.cosim import gui
update = gui.LiveView.update
def probe(self, step, ego_state, decision):
    update(self, step, ego_state, decision)
    print(json.dumps([step, *map(float, ego_state[:2]), *self.sumo.view_boundary()]), file=sys.stderr)
gui.LiveView.update = probe
from aif_controller.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_the_gui_shows_100_m_around_the_ego_on_a_crossing(tmp_path):
    """sumo-gui fits sumo_nets/priority_crossing (as tall as it is wide) by its height: a zoom
    from the net's span alone showed 266 m across."""
    import json

    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = _gui_run(["run", SCENARIOS / "intersection" / "compliant.sumocfg", "--out", tmp_path / "o",
                     "--controller", "constant", "--gui"], env, program=("-c", _VIEW_PROBE))
    assert proc.returncode == 0, proc.stderr
    views = [json.loads(line) for line in proc.stderr.splitlines() if line.startswith("[")]
    assert len(views) > 10
    for step, x, y, x0, y0, x1, y1 in views[1:]:
        assert x1 - x0 == pytest.approx(VIEW_WIDTH, rel=0.02), step
    # tracking centres the view as sumo-gui draws frames that follow the vehicle, which it does
    # in its own time: on a loaded machine the view lags a few planning steps at times (seen at
    # the start and at the end of a run), but it follows the ego through the run
    off = [step for step, x, y, x0, y0, x1, y1 in views[1:]
           if not (abs(x - 0.5 * (x0 + x1)) < 10.0 and abs(y - 0.5 * (y0 + y1)) < 10.0)]
    assert len(off) <= 0.1 * len(views), off


def test_gui_without_display_is_one_line(tmp_path):
    proc = run_cli("run", LI, "--out", tmp_path / "o", "--gui", env={"DISPLAY": "", "WAYLAND_DISPLAY": ""})
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--gui" in lines[0] and "DISPLAY" in lines[0], proc.stderr


def _gui_run(args, env, program=("-m", "aif_controller")):
    cmd = [sys.executable, *program, *map(str, args)]
    if not os.environ.get("DISPLAY"):
        if not shutil.which("xvfb-run"):
            pytest.skip("no display and no xvfb-run (.ci/run installs xvfb)")
        cmd = ["xvfb-run", "-a", "-s", "-screen 0 1280x800x24"] + cmd
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)


def _near_centre(png: Path, rgba, half=40, tol=12) -> int:
    """Pixels of colour ``rgba`` within ``half`` px of the image centre: where the view that
    follows the ego puts it."""
    from PIL import Image

    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    h, w, _ = img.shape
    box = img[h // 2 - half:h // 2 + half, w // 2 - half:w // 2 + half]
    return int((np.abs(box - np.array(rgba[:3])).max(axis=-1) <= tol).sum())


def test_gui_run_gives_the_headless_trace_and_shows_the_label(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    shots = tmp_path / "shots"
    proc = _gui_run(["run", LI, "--out", tmp_path / "gui", "--seed", 1, "--gui-screenshots", shots], env)
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("run", LI, "--out", tmp_path / "headless", "--seed", 1)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "gui" / "trace.csv").read_bytes() == (tmp_path / "headless" / "trace.csv").read_bytes()

    rows = [r for r in read_csv(tmp_path / "gui" / "trace.csv") if r["emotion"]]
    assert sorted(p.name for p in shots.glob("*.png")) == [f"step{int(r['step']):05d}.png" for r in rows]
    # the first step of two different labels: each screenshot shows the ego in its own colour
    first: dict[str, int] = {}
    for r in rows[1:]:
        first.setdefault(r["emotion"], int(r["step"]))
    assert len(first) >= 2, first
    for label, step in list(first.items())[:2]:
        png = shots / f"step{step:05d}.png"
        counts = {lab: _near_centre(png, c) for lab, c in LABEL_COLOURS.items()}
        assert counts[label] >= 30, (label, step, counts)
        assert counts[label] > 3 * max(n for lab, n in counts.items() if lab != label), (label, counts)


def test_the_view_is_left_alone_when_the_sumocfg_has_view_settings(tmp_path):
    from types import SimpleNamespace

    from aif_controller.cosim.gui import SETTINGS_FILE, gui_options

    options, follow = gui_options(SimpleNamespace(config_options=frozenset({"net-file"})), tmp_path)
    assert follow and Path(options["gui-settings-file"]) == tmp_path / SETTINGS_FILE
    assert "poiText_show=\"1\"" in (tmp_path / SETTINGS_FILE).read_text()
    options, follow = gui_options(SimpleNamespace(config_options=frozenset({"gui-settings-file"})),
                                  tmp_path / "x")
    assert not follow and "gui-settings-file" not in options
    sumo = RecordingSumo()
    LiveView(sumo, "ego", follow=False, net_boundary=(0, 0, 10, 10)).start()
    assert sumo.calls == []
