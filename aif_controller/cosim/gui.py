"""The live view of ``aif-sumo run --gui``: what sumo-gui shows of the driver at every planning step.

Everything is drawn through :class:`~.sumo.SumoAdapter` (traci backend), as SUMO polygons and POIs
and vehicle colours, and updated once per planning step from the controller's
:class:`~.interface.DriverView` (``docs/authoring.md``, "4. Watch it in sumo-gui"):

- the ego in the colour of its circumplex label (:data:`LABEL_COLOURS`);
- its planned path, a polyline of the predicted footprint centres (:data:`PATH_COLOUR`);
- for each perceived vehicle, a thinned subset of its particles: the :data:`PARTICLES_SHOWN`
  heaviest, each at every :data:`HORIZON_STRIDE`-th step of the horizon, as small squares
  (:data:`PARTICLE_COLOUR`);
- each perceived vehicle coloured by the driver's judgement of it (:data:`COMPLIANCE_COLOURS`):
  compliant (``c_t = 1``), marginal, or trust lost (``c_t <= norm_p_gross``);
- a text POI beside the ego with valence, normalised arousal and the label.

Every polygon and POI is removed when the run ends. The view follows the ego, :data:`VIEW_WIDTH`
m across (:meth:`LiveView.start`), with the scheme of :func:`write_view_settings`, unless the
sumocfg names its own ``gui-settings-file``: then its view settings are left alone.

Screenshots. With ``screenshots`` set, each planning step asks sumo-gui for
``DIR/step<NNNNN>.png`` (``<NNNNN>``: the trace's ``step``). sumo-gui renders a requested
screenshot at the end of the next simulation step, so the file of step N shows the world one SUMO
step (``step-length``) after the trace row of step N, and exists once that step has run; the file
of the last step is written by one extra simulation step after the run has ended.
"""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np

from ..errors import UserError

# RGBA per circumplex label (docs/authoring.md lists them): hues around the circle as the labels
# go round it, none of them used by anything else the view draws
LABEL_COLOURS: dict[str, tuple[int, int, int, int]] = {
    "happy": (255, 215, 0, 255),      # yellow
    "excited": (255, 128, 0, 255),    # orange
    "alert": (255, 40, 40, 255),      # red
    "angry": (140, 0, 0, 255),        # dark red
    "sad": (40, 90, 255, 255),        # blue
    "depressed": (110, 40, 170, 255),  # purple
    "calm": (0, 190, 190, 255),       # teal
    "relaxed": (40, 190, 40, 255),    # green
}
UNKNOWN_LABEL_COLOUR = (255, 255, 255, 255)  # a label outside the eight (a renamed octant)
PATH_COLOUR = (255, 0, 255, 255)  # magenta
PARTICLE_COLOUR = (150, 210, 255, 255)  # pale blue
COMPLIANCE_COLOURS = {"compliant": (128, 128, 128, 255), "marginal": (230, 200, 150, 255),
                      "trust_lost": (255, 255, 255, 255)}
TEXT_COLOUR = (0, 0, 0, 255)
PARTICLES_SHOWN = 12
HORIZON_STRIDE = 5  # steps: one square per second of the 0.2 s horizon
PARTICLE_SIZE = 0.35  # m, side of a particle's square
PATH_WIDTH = 0.25  # m
TEXT_OFFSET = 4.0  # m to the ego's left
VIEW_WIDTH = 100.0  # m across the view when it follows the ego: a car is some 40 px long
LAYER = 110  # above roads and vehicles
SCHEME = "aif-sumo"
WINDOW_SIZE = "1000,640"
SETTINGS_FILE = "sumo-gui.settings.xml"
PREFIX = "aif."


def check_display() -> None:
    """UserError unless a window can be opened (Linux: an X or Wayland display)."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                 or os.environ.get("WAYLAND_DISPLAY")):
        raise UserError("--gui: no display (DISPLAY is not set); run it on a desktop, or "
                        "headless under xvfb-run, or drop --gui")


def write_view_settings(path: Path) -> Path:
    """The sumo-gui scheme the live view uses: real vehicle shapes, POI text shown."""
    path.write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<!-- the live view of aif-sumo run (its option gui) -->
<viewsettings>
    <scheme name="{SCHEME}">
        <background backgroundColor="white" showGrid="0"/>
        <vehicles vehicleMode="0" vehicleQuality="2" vehicle_minSize="1" vehicle_exaggeration="1"/>
        <pois poiTextParam="PARAM_TEXT" poi_minSize="0" poi_exaggeration="1" poiText_show="1"
              poiText_size="26" poiText_color="0,0,0" poiText_bgColor="255,255,255,200"
              poiText_constantSize="0" poiName_show="0" poiType_show="0"/>
        <polys polyName_show="0" polyType_show="0"/>
        <legend showSizeLegend="1"/>
    </scheme>
</viewsettings>
""", encoding="utf-8")
    return path


def gui_options(scenario, out_dir: Path) -> tuple[dict[str, str], bool]:
    """sumo-gui options of a run and whether the view follows the ego: it does, with this
    module's scheme (written to ``out_dir/sumo-gui.settings.xml``), unless the sumocfg sets its
    own ``gui-settings-file``."""
    options = {"window-size": WINDOW_SIZE}
    follow = "gui-settings-file" not in scenario.config_options
    if follow:
        options["gui-settings-file"] = str(write_view_settings(Path(out_dir) / SETTINGS_FILE))
    return options, follow


def label_colour(label: str) -> tuple[int, int, int, int]:
    return LABEL_COLOURS.get(label, UNKNOWN_LABEL_COLOUR)


def compliance_colour(prediction) -> tuple[int, int, int, int]:
    if prediction.trust_lost:
        return COMPLIANCE_COLOURS["trust_lost"]
    return COMPLIANCE_COLOURS["compliant" if prediction.compliance >= 1.0 else "marginal"]


def thin_particles(positions: np.ndarray, weights: np.ndarray, shown: int = PARTICLES_SHOWN,
                   stride: int = HORIZON_STRIDE) -> np.ndarray:
    """(K, 2) the drawn points: the ``shown`` heaviest particles (ties: lower index first) of
    ``positions`` (P, H, 2), each at horizon steps ``stride-1, 2*stride-1, ...``."""
    order = np.argsort(-np.asarray(weights), kind="stable")[:shown]
    steps = np.arange(stride - 1, positions.shape[1], stride)
    return positions[order][:, steps].reshape(-1, 2)


def _square(x: float, y: float, side: float):
    h = 0.5 * side
    return [(x - h, y - h), (x + h, y - h), (x + h, y + h), (x - h, y + h)]


def emotion_text(view) -> str:
    return f"valence {view.valence:.0f}/s  arousal {view.arousal_norm:.2f}  {view.label}"


class LiveView:
    """Draws the controller's :class:`~.interface.DriverView` into sumo-gui (module docstring)."""

    def __init__(self, sumo, ego_id: str, follow: bool, net_boundary, screenshots: Path | None = None):
        self.sumo = sumo
        self.ego_id = ego_id
        self.follow = follow
        self.screenshots = Path(screenshots) if screenshots is not None else None
        self.pending: Path | None = None
        xmin, ymin, xmax, ymax = net_boundary
        span = max(xmax - xmin, ymax - ymin)
        # sumo-gui's zoom 100 % fits the whole net into the view
        self.zoom = 100.0 * span / VIEW_WIDTH if math.isfinite(span) and span > 0 else None
        self._particles: dict[str, int] = {}  # vehicle id -> squares drawn

    def start(self) -> None:
        """Choose the scheme and follow the ego, :data:`VIEW_WIDTH` m across.

        sumo-gui's zoom 100 % fits the net into the view by whichever side is tighter, and the
        view's shape (the window less its bars) decides which: a net as tall as it is wide is
        fitted by its height, and a zoom set from the net's span alone shows some 2.7 times
        VIEW_WIDTH across (266 m on ``sumo_nets/priority_crossing``). So the width the zoom
        shows is read back and the zoom scaled by it once: the width shown is inversely
        proportional to the zoom."""
        if self.screenshots is not None:
            self.screenshots.mkdir(parents=True, exist_ok=True)
        if self.follow:
            self.sumo.set_schema(SCHEME)
            self.sumo.track(self.ego_id, self.zoom)
            if self.zoom is not None:
                x0, _, x1, _ = self.sumo.view_boundary()
                if math.isfinite(x1 - x0) and x1 > x0:
                    self.zoom *= (x1 - x0) / VIEW_WIDTH
                    self.sumo.track(self.ego_id, self.zoom)

    def update(self, step: int, ego_state, decision) -> None:
        """Redraw for one planning step (``ego_state``: (5,) the ego, model conventions)."""
        view = getattr(decision, "view", None)
        if view is not None:
            self._draw(ego_state, view)
        if self.screenshots is not None:
            self.pending = self.screenshots / f"step{step:05d}.png"
            self.sumo.screenshot(self.pending)

    def _draw(self, ego_state, view) -> None:
        sumo = self.sumo
        if view.label:
            sumo.set_color(self.ego_id, label_colour(view.label))
        path = np.asarray(view.planned_path, float)[:, :2]
        if len(path):
            shape = np.vstack([np.asarray(ego_state[:2], float)[None], path])
            sumo.draw_polygon(f"{PREFIX}path", shape, PATH_COLOUR, fill=False, layer=LAYER,
                              line_width=PATH_WIDTH)
        seen = set()
        for pred in view.predictions:
            seen.add(pred.id)
            sumo.set_color(pred.id, compliance_colour(pred))
            points = thin_particles(np.asarray(pred.positions), np.asarray(pred.weights))
            for k, (x, y) in enumerate(points):
                sumo.draw_polygon(f"{PREFIX}particle.{pred.id}.{k}", _square(x, y, PARTICLE_SIZE),
                                  PARTICLE_COLOUR, fill=True, layer=LAYER - 1)
            for k in range(len(points), self._particles.get(pred.id, 0)):
                sumo.remove_polygon(f"{PREFIX}particle.{pred.id}.{k}")
            self._particles[pred.id] = len(points)
        for vid in set(self._particles) - seen:  # no longer perceived
            for k in range(self._particles.pop(vid)):
                sumo.remove_polygon(f"{PREFIX}particle.{vid}.{k}")
        x, y, theta = float(ego_state[0]), float(ego_state[1]), float(ego_state[2])
        tx, ty = x - TEXT_OFFSET * math.sin(theta), y + TEXT_OFFSET * math.cos(theta)
        sumo.draw_poi(f"{PREFIX}emotion", tx, ty, (0, 0, 0, 0), emotion_text(view), layer=LAYER + 1)

    def finish(self, flush: bool) -> None:
        """Write the last screenshot (one more simulation step, if ``flush``) and remove every
        polygon and POI the view drew."""
        if flush and self.pending is not None and not self.pending.exists():
            self.sumo.step()
        polygons, pois = self.sumo.drawn()
        for pid in sorted(polygons):
            self.sumo.remove_polygon(pid)
        for pid in sorted(pois):
            self.sumo.remove_poi(pid)
