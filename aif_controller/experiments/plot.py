"""Figures of a batch: ``aif-sumo plot DIR`` writes PNGs into ``DIR/figures/``.

Per scenario (the trace's ``scenario`` column) and per *group*, a variant and an outcome
(``noncompliant · avoided``), four figures:

- ``<scenario>_trajectories.png``: top-down x–y paths of the ego and of each other vehicle the
  driver watched (``other_id``: a line of its own per vehicle, broken where the driver watched
  another; equal aspect, the road drawn from the net when ``DIR/batch.json`` names the
  scenario), one panel per group; where the group's first run has ``predictions.npz`` (``--save-predictions``), its
  planned ego path and the particle predictions of the other vehicle at up to three key moments
  (first replans, peak arousal), particles shaded by weight.
- ``<scenario>_kinematics.png``: the ego's speed and lateral position over time: its signed
  offset (m, left positive) from the centreline of the lane SUMO maps it to (``ego_lane``, the
  lane's shape from the net), empty where it is on no lane; where the net cannot be read (a
  moved scenario) or the trace has no ``ego_lane``, its offset from its starting pose instead,
  and the axis says so.
- ``<scenario>_emotion.png``: valence, arousal (``arousal_norm``, in [0, 1]) and
  ``g_prag_collision`` over time.
- ``<scenario>_circumplex.png``: (``emotion_x``, ``emotion_y``) trajectories over the circumplex
  with the eight octant labels, one panel per group.

Time series: a thin line per run and a bold line for the group's mean (at each time, over the
runs still running). Columns a controller does not fill (the ``constant`` controller has no
emotion) are left out; a figure with nothing to show is not written.

``predictions.npz`` keys: ``time`` (T,), ``ego_plan`` (T, H, 5) planned ego states,
``other_pred`` (T, P, H, 2) particle positions of the trace's other vehicle, ``other_weights``
(T, P); NaN where there was no other vehicle.
"""
from __future__ import annotations

import io
import math
import re
from pathlib import Path

import numpy as np

from ..cosim.outputs import FAILED, OUTCOMES, make_directory, write_atomic
from ..cosim.scenario import load_scenario
from ..errors import UserError
from ..model.emotion import LABELS
from .batch import load_state

DPI = 90
FIGURES_DIR = "figures"
# octant of each label, in degrees: 0 happy, 45 excited, ..., 315 relaxed (docs/emotion.md)
LABEL_ANGLES = {label: 45.0 * k for k, label in enumerate(LABELS)}
_OUTCOME_ORDER = OUTCOMES[::-1] + (FAILED,)  # the groups from the calmest
# colour of a (variant, outcome) group: compliant in cool, non-compliant in warm colours
GROUP_COLOURS = {
    ("compliant", "no_conflict"): "#1f77b4", ("compliant", "avoided"): "#17becf",
    ("compliant", "collision"): "#9467bd", ("noncompliant", "no_conflict"): "#2ca02c",
    ("noncompliant", "avoided"): "#ff7f0e", ("noncompliant", "collision"): "#d62728",
}
_PALETTE = ("#1f77b4", "#2ca02c", "#d62728", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf")
EGO_COLOUR, OTHER_COLOUR = "#1f4e9c", "#c0392b"


# ------------------------------------------------------------------------------------- helpers

def _has(df, column: str) -> bool:
    return column in df.columns and df[column].notna().any()


def _groups(runs):
    """[(label, colour, run_ids)] of one scenario's summary rows, ordered by variant, outcome."""
    keys = sorted({(r.variant, r.outcome) for r in runs.itertuples()},
                  key=lambda k: (k[0], _OUTCOME_ORDER.index(k[1]) if k[1] in _OUTCOME_ORDER else 9))
    out = []
    for i, (variant, outcome) in enumerate(keys):
        ids = list(runs[(runs.variant == variant) & (runs.outcome == outcome)].run_id)
        colour = GROUP_COLOURS.get((variant, outcome), _PALETTE[i % len(_PALETTE)])
        out.append((f"{variant} · {outcome} (n={len(ids)})", colour, ids))
    return out


def _save(fig, path: Path) -> Path:
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=DPI, format="png")
    return write_atomic(path, buffer.getvalue())


def _figure(width: float, height: float):
    from matplotlib.figure import Figure  # no pyplot: no global state, no GUI backend

    return Figure(figsize=(width, height), dpi=DPI, layout="constrained")


def _lines(ax, curves, colours, lw: float, alpha: float) -> None:
    """One thin line per ``(x, y)`` curve, in the colour of ``colours`` (one, or one per curve),
    all in one collection: the picture of one ``ax.plot`` per curve in that order (the same caps,
    joins and gaps at NaN), drawn and laid out as one artist."""
    from matplotlib.collections import LineCollection

    segments = [np.column_stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)])
                for x, y in curves]
    if segments:
        ax.add_collection(LineCollection(segments, colors=colours, linewidths=lw, alpha=alpha,
                                         capstyle="projecting", joinstyle="round"))


def _mean_series(traces, column: str):
    """Mean of ``column`` over runs at each time (times on the planning grid)."""
    t = traces["time"].round(6)
    mean = traces.groupby(t)[column].mean()
    return mean.index.to_numpy(), mean.to_numpy()


def _start_offset(trace) -> np.ndarray:
    """Ego's lateral position (m) relative to its first pose, left positive."""
    x0, y0, th0 = trace.ego_x.iloc[0], trace.ego_y.iloc[0], trace.ego_heading.iloc[0]
    return (-(trace.ego_x - x0) * math.sin(th0) + (trace.ego_y - y0) * math.cos(th0)).to_numpy()


def lane_offsets(x, y, lanes, shapes: dict) -> np.ndarray:
    """Signed distance (m, left of the lane's direction positive) of the points ``x``, ``y`` (N,)
    from the centreline of their lane ``lanes`` (N,) ids, whose polylines are ``shapes``
    (id -> (K, 2)); NaN where the lane is not in ``shapes`` (an empty ``ego_lane``). The distance
    is shapely's, to the nearest point of the polyline; the side is that of the polyline's
    direction there (shapely, not the model's lane frame: the figures do not load its kernels)."""
    import shapely

    x, y = np.asarray(x, float), np.asarray(y, float)
    lanes = np.asarray(lanes, dtype=object)
    out = np.full(len(x), np.nan)
    for lane in dict.fromkeys(lanes):
        shape = shapes.get(lane)
        if shape is None or len(shape) < 2:
            continue
        rows = np.nonzero(lanes == lane)[0]
        line = shapely.LineString(shape)
        points = shapely.points(x[rows], y[rows])
        s = shapely.line_locate_point(line, points)
        step = min(0.05, line.length / 2)  # m: the direction of the polyline at the foot
        ahead = shapely.get_coordinates(shapely.line_interpolate_point(line, np.minimum(s + step, line.length)))
        behind = shapely.get_coordinates(shapely.line_interpolate_point(line, np.maximum(s - step, 0.0)))
        foot = shapely.get_coordinates(shapely.line_interpolate_point(line, s))
        d = ahead - behind
        side = d[:, 0] * (y[rows] - foot[:, 1]) - d[:, 1] * (x[rows] - foot[:, 0])
        out[rows] = np.copysign(shapely.distance(line, points), side)
    return out


def ego_lateral(traces, net) -> tuple[object, str]:
    """``(lateral, label)``: the ego's lateral position (m) at each row of ``traces`` (a Series on
    its index) and the axis label saying what it is measured from: its lane's centreline
    (:func:`lane_offsets`, lanes from ``net``, a sumolib net) where ``net`` and the trace's
    ``ego_lane`` are there, else its starting pose, run by run."""
    import pandas as pd

    if net is not None and "ego_lane" in traces.columns:
        lanes = traces.ego_lane.astype(object).where(traces.ego_lane.notna(), "").astype(str)
        shapes = {}
        for lane in dict.fromkeys(lanes):
            try:
                shapes[lane] = np.asarray(net.getLane(lane).getShape(), float)
            except (KeyError, ValueError, IndexError):  # "" (no lane), or a lane of another net
                pass
        return (pd.Series(lane_offsets(traces.ego_x, traces.ego_y, lanes, shapes),
                          index=traces.index),
                "ego offset from its lane's\ncentreline (m), left +")
    return (pd.concat([pd.Series(_start_offset(g), index=g.index)
                       for _, g in traces.groupby("run_id", sort=False)]),
            "ego lateral position from its\nstarting pose (m), left +")


def other_paths(trace) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(x, y)`` of each other vehicle in one run's ``trace``, one per ``other_id`` in the order
    the driver first watched them: its positions where it was the driver's focus, NaN in the
    rows between where the driver watched another (a line of its own, broken there, not one
    line jumping from car to car). A trace without ``other_id`` gives one path of them all."""
    x, y = trace.other_x.to_numpy(float), trace.other_y.to_numpy(float)
    if "other_id" not in trace.columns:
        return [(x, y)]
    ids = trace.other_id.to_numpy(dtype=object)
    seen = trace.other_id.notna().to_numpy() & np.isfinite(x) & np.isfinite(y)
    paths = []
    for vid in dict.fromkeys(ids[seen]):
        rows = np.nonzero(seen & (ids == vid))[0]
        span = slice(rows[0], rows[-1] + 1)
        mine = seen[span] & (ids[span] == vid)
        paths.append((np.where(mine, x[span], np.nan), np.where(mine, y[span], np.nan)))
    return paths


def scenario_net(out: Path, scenario: str):
    """The sumolib net of the scenario (``DIR/batch.json`` names its sumocfg), or None where it
    cannot be read (a moved or changed scenario): the net only adds the road and the lanes to
    figures that are drawn without it too."""
    cfgs = [cfg for key, cfg in load_state(out).get("scenarios", {}).items()
            if key.split("/")[0] == scenario]
    for cfg in cfgs:
        try:
            import sumolib

            # the net as the model reads it (model.road.load_net), without importing the model
            return sumolib.net.readNet(str(Path(load_scenario(Path(cfg)).net_file).resolve()),
                                       withInternal=True)
        except Exception:
            continue
    return None


def _plan_axes(ax, xlim, ylim) -> None:
    """A plan view's axes: ``xlim``, ``ylim`` (m), metres equal on both."""
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal", adjustable="box")
    ax.tick_params(labelsize=7)
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)", fontsize=8)


def _road_patches(net, internal: bool = False):
    """Lane polygons and junction shapes ``[(x, y)]`` of a sumolib net (the junctions' internal
    lanes too with ``internal``, which needs a net read ``withInternal``), or [] without one."""
    if net is None:
        return []
    from shapely.geometry import LineString

    shapes = []
    for edge in net.getEdges(withInternal=internal):
        for lane in edge.getLanes():
            poly = LineString(lane.getShape()).buffer(lane.getWidth() / 2, cap_style="flat")
            if poly.geom_type == "Polygon":
                shapes.append(np.asarray(poly.exterior.coords))
    for node in net.getNodes():
        shape = node.getShape()
        if len(shape) >= 3:
            shapes.append(np.asarray(shape))
    return shapes


def _span(lo: float, hi: float, pad: float, least: float) -> tuple[float, float]:
    lo, hi = lo - pad, hi + pad
    if hi - lo < least:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - least / 2, mid + least / 2
    return lo, hi


def _load_predictions(run_dir: Path):
    """The ``predictions.npz`` of a run, None if it has none, or a UserError if it is damaged:
    not the bytes whose checksum the run recorded in ``complete.json``, or not readable as the
    arrays of the module docstring. A damaged file is refused, not left out of a figure whose
    legend would still name it."""
    import hashlib
    import json
    import zipfile

    path = run_dir / "predictions.npz"
    if not path.is_file():
        return None
    fix = ("re-run the `aif-sumo batch` (or `sweep`) command that wrote it: it runs a run whose "
           "files are damaged again")
    try:
        data = path.read_bytes()
        recorded = json.loads((run_dir / "complete.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise UserError(f"{path}: cannot check it against complete.json ({type(exc).__name__}); "
                        f"{fix}") from None
    if not isinstance(recorded, dict) or recorded.get("predictions.npz") != \
            hashlib.sha256(data).hexdigest():
        raise UserError(f"{path}: not the file the run wrote (its checksum differs from "
                        f"complete.json's); {fix}")
    try:
        with np.load(io.BytesIO(data)) as npz:
            pred = {k: npz[k] for k in ("time", "ego_plan", "other_pred", "other_weights")}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise UserError(f"{path}: damaged ({type(exc).__name__}); {fix}") from None
    if pred["ego_plan"].ndim != 3 or pred["other_pred"].ndim != 4:
        raise UserError(f"{path}: ego_plan or other_pred has the wrong shape; {fix}")
    return pred


#: bytes of a figure's file name the file systems take (NAME_MAX), less the longest suffix
_MAX_STEM = 255 - len("._trajectories.png.12345678.tmp")


def figure_stem(scenario: str) -> str:
    """The start of a scenario's figure names: the scenario itself, or, where that would be too
    long a file name, its first characters and a hash of the whole (the figure's title names it
    in full)."""
    import hashlib

    if len(scenario.encode("utf-8", "surrogateescape")) <= _MAX_STEM:
        return scenario
    digest = hashlib.sha256(scenario.encode("utf-8", "surrogateescape")).hexdigest()[:12]
    head = scenario.encode("utf-8", "surrogateescape")[:_MAX_STEM - 13].decode("utf-8", "ignore")
    return f"{head}-{digest}"


def key_moments(trace, limit: int = 3) -> list[float]:
    """Times worth showing predictions at: the first replans and the arousal peak, else spread."""
    times = []
    if _has(trace, "replanned"):
        times += list(trace.time[trace.replanned.fillna(0).astype(float) > 0][:2])
    if _has(trace, "arousal_norm") and trace.arousal_norm.max() > 0:
        times.append(float(trace.time[trace.arousal_norm.idxmax()]))
    times = sorted({round(float(t), 6) for t in times})[:limit]
    if not times:
        span = trace.time.to_numpy()
        times = [float(span[int(f * (len(span) - 1))]) for f in (0.2, 0.45, 0.7)][:limit]
    return times


# ------------------------------------------------------------------------------------- figures

def plot_trajectories(out: Path, scenario: str, traces, runs, path: Path, net=None) -> Path | None:
    groups = _groups(runs)
    if not groups:
        return None
    data = traces[traces.run_id.isin(runs.run_id)]
    by_run = dict(tuple(data.groupby("run_id", sort=False)))
    xs = np.concatenate([data.ego_x.dropna(), data.other_x.dropna()])
    ys = np.concatenate([data.ego_y.dropna(), data.other_y.dropna()])
    xlim = _span(xs.min(), xs.max(), pad=6.0, least=20.0)
    ylim = _span(ys.min(), ys.max(), pad=6.0, least=20.0)
    aspect = (ylim[1] - ylim[0]) / (xlim[1] - xlim[0])
    wide = aspect < 0.35  # a long straight road: one panel per row
    ncols = 1 if wide else min(3, len(groups))
    nrows = math.ceil(len(groups) / ncols)
    panel_w = 10.5 if wide else 4.2
    panel_h = min(6.0, panel_w * aspect) + 0.9  # + title and axis labels
    fig = _figure(max(6.5, panel_w * ncols), panel_h * nrows + 0.6)
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False).ravel())
    road = _road_patches(net)
    for ax, (label, colour, ids) in zip(axes, groups):
        for shape in road:
            ax.fill(shape[:, 0], shape[:, 1], color="#e4e4e4", lw=0.4, ec="#b8b8b8", zorder=0)
        alpha = max(0.15, min(0.8, 3.0 / len(ids)))
        paths, colours = [], []
        for rid in ids:
            others = other_paths(by_run[rid])
            paths += [(by_run[rid].ego_x, by_run[rid].ego_y), *others]
            colours += [EGO_COLOUR] + [OTHER_COLOUR] * len(others)
        _lines(ax, paths, colours, 0.8, alpha)
        for rid in ids:
            tr = by_run[rid]
            hit = tr[tr.collision.fillna(0).astype(float) > 0]
            if len(hit):
                ax.plot(hit.ego_x.iloc[-1], hit.ego_y.iloc[-1], "kx", ms=7, mew=1.5, zorder=5)
        first = by_run[ids[0]]
        ax.plot(first.ego_x.iloc[0], first.ego_y.iloc[0], "o", color=EGO_COLOUR, ms=5)
        starts = [(x[0], y[0]) for x, y in other_paths(first)]  # where each was first watched
        if starts:
            ax.plot(*np.array(starts).T, "o", ls="", color=OTHER_COLOUR, ms=5)
        title = label
        pred = _load_predictions(out / "runs" / ids[0])
        if pred is not None:
            _draw_predictions(ax, pred, first)
            title += f", predictions of seed {first.seed.iloc[0]}"
        ax.set_title(title, fontsize=9)
        _plan_axes(ax, xlim, ylim)
    for ax in axes[len(groups):]:
        ax.set_visible(False)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=EGO_COLOUR, label="ego"),
               Line2D([], [], color=OTHER_COLOUR, label="other vehicles, where watched"),
               Line2D([], [], color="k", marker="x", ls="", label="collision")]
    if any((out / "runs" / ids[0] / "predictions.npz").is_file() for _, _, ids in groups):
        handles += [Line2D([], [], color=EGO_COLOUR, ls="--", label="planned ego path"),
                    Line2D([], [], color=OTHER_COLOUR, ls=":", label="particle predictions")]
    fig.legend(handles=handles, loc="outside lower center", ncols=min(3, len(handles)), fontsize=8,
               frameon=False)
    fig.suptitle(f"{scenario}: trajectories", fontsize=10)
    return _save(fig, path)


def _draw_predictions(ax, pred, trace) -> None:
    times = pred["time"]
    for n, t in enumerate(key_moments(trace)):
        k = int(np.argmin(np.abs(times - t)))
        plan = pred["ego_plan"][k]
        ax.plot(plan[:, 0], plan[:, 1], "--", color=EGO_COLOUR, lw=1.2, zorder=4)
        ax.plot(plan[0, 0], plan[0, 1], "^", color=EGO_COLOUR, ms=5, zorder=4)
        ax.annotate(f"t={times[k]:.1f} s", (plan[0, 0], plan[0, 1]), fontsize=7,
                    xytext=(2, 5 + 9 * n), textcoords="offset points", color=EGO_COLOUR)
        other, w = pred["other_pred"][k], pred["other_weights"][k]
        if not np.isfinite(other).any():
            continue
        w = np.nan_to_num(w, nan=0.0)
        wmax = w.max() if w.max() > 0 else 1.0
        order = np.argsort(w)[-25:]  # the heaviest particles; all 75 only blur the picture
        for i in order:
            ax.plot(other[i, :, 0], other[i, :, 1], ":", color=OTHER_COLOUR, lw=0.7,
                    alpha=0.15 + 0.6 * float(w[i] / wmax), zorder=3)


def _time_series_figure(scenario: str, traces, runs, panels, title: str, path: Path) -> Path | None:
    """One row per ``(column, label, transform)`` panel that has data."""
    panels = [p for p in panels if _has(traces, p[0])]
    groups = _groups(runs)
    if not panels or not groups:
        return None
    fig = _figure(8.5, 2.1 * len(panels) + 0.6)
    axes = np.atleast_1d(fig.subplots(len(panels), 1, sharex=True, squeeze=False).ravel())
    for ax, (column, ylabel, scale) in zip(axes, panels):
        for label, colour, ids in groups:
            sub = traces[traces.run_id.isin(ids)]
            if not sub[column].notna().any():
                continue
            alpha = max(0.08, min(0.5, 2.0 / len(ids)))
            _lines(ax, [(tr.time, tr[column]) for _, tr in sub.groupby("run_id", sort=False)],
                   colour, 0.6, alpha)
            t, m = _mean_series(sub, column)
            ax.plot(t, m, color=colour, lw=2.2, label=label)
        if scale == "symlog":
            ax.set_yscale("symlog", linthresh=1.0)
        ax.axhline(0.0, color="0.6", lw=0.6, zorder=0)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3, lw=0.5)
    axes[-1].set_xlabel("time (s)", fontsize=8)
    handles, labels = axes[0].get_legend_handles_labels()
    if not handles:
        for ax in axes[1:]:
            handles, labels = ax.get_legend_handles_labels()
            if handles:
                break
    fig.legend(handles, labels, loc="outside lower center", ncols=min(3, len(labels)), fontsize=8,
               frameon=False)
    fig.suptitle(f"{scenario}: {title}", fontsize=10)
    return _save(fig, path)


def plot_kinematics(scenario, traces, runs, path, net=None):
    lateral, label = ego_lateral(traces, net)
    traces = traces.assign(lateral=lateral)
    panels = [("ego_speed", "ego speed (m/s)", None), ("lateral", label, None)]
    return _time_series_figure(scenario, traces, runs, panels, "ego speed and lateral position", path)


def plot_emotion(scenario, traces, runs, path):
    scale = None
    if _has(traces, "valence"):
        v = traces.valence.abs().dropna()
        scale = "symlog" if len(v) and v.max() > 50 * max(v.median(), 1e-9) else None
    panels = [("valence", "valence V", scale), ("arousal_norm", "arousal (normalised)", None),
              ("g_prag_collision", "g_prag collision part", "symlog")]
    return _time_series_figure(scenario, traces, runs, panels,
                               "valence, arousal and the collision part of g_prag", path)


def plot_circumplex(scenario, traces, runs, path) -> Path | None:
    if not (_has(traces, "emotion_x") and _has(traces, "emotion_y")):
        return None
    groups = _groups(runs)
    ncols = min(3, len(groups))
    nrows = math.ceil(len(groups) / ncols)
    fig = _figure(3.6 * ncols, 3.7 * nrows + 0.3)
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False).ravel())
    ring = np.linspace(0, 2 * math.pi, 200)
    for ax, (label, colour, ids) in zip(axes, groups):
        ax.plot(np.cos(ring), np.sin(ring), color="0.7", lw=0.7)
        for name, deg in LABEL_ANGLES.items():
            a = math.radians(deg)
            b = math.radians(deg + 22.5)  # octant boundaries
            ax.plot([0, 1.25 * math.cos(b)], [0, 1.25 * math.sin(b)], color="0.88", lw=0.6, zorder=0)
            ax.text(1.17 * math.cos(a), 1.17 * math.sin(a), name, ha="center", va="center",
                    fontsize=7.5, color="0.35")
        sub = traces[traces.run_id.isin(ids)]
        alpha = max(0.1, min(0.6, 2.5 / len(ids)))
        paths = []
        for _, tr in sub.groupby("run_id", sort=False):
            tr = tr[tr.emotion_x.notna() & tr.emotion_y.notna()]
            if len(tr):
                paths.append((tr.emotion_x.to_numpy(float), tr.emotion_y.to_numpy(float)))
        _lines(ax, paths, colour, 0.7, alpha)
        if paths:  # each run's start, over the lines
            ax.plot([x[0] for x, _ in paths], [y[0] for _, y in paths], "o", ls="", color=colour,
                    ms=3, alpha=alpha)
        tx, mx = _mean_series(sub, "emotion_x")
        _, my = _mean_series(sub, "emotion_y")
        ok = np.isfinite(mx) & np.isfinite(my)
        if ok.any():
            ax.plot(mx[ok], my[ok], color=colour, lw=2.2)
            ax.plot(mx[ok][0], my[ok][0], "o", color="k", ms=5, label="start")
            ax.plot(mx[ok][-1], my[ok][-1], "s", color="k", ms=5, label="end")
        ax.set_xlim(-1.4, 1.4)
        ax.set_ylim(-1.4, 1.4)
        ax.set_aspect("equal")
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("valence  tanh(V / V_scale)", fontsize=7.5)
        ax.set_ylabel("arousal  2 A_norm − 1", fontsize=7.5)
        ax.tick_params(labelsize=7)
    for ax in axes[len(groups):]:
        ax.set_visible(False)
    fig.suptitle(f"{scenario}: circumplex (bold: mean; ● start, ■ end of the mean)", fontsize=10)
    return _save(fig, path)


# ------------------------------------------------------------------------------------------ API

def load_batch(out: Path):
    """``(traces, summary)`` DataFrames of a batch directory; UserError if it has none, or if either
    file is damaged or the two disagree (:func:`_read_checked`, :func:`_check_agreement`)."""
    out = Path(out)
    missing = [n for n in ("traces.csv", "summary.csv") if not (out / n).is_file()]
    if missing:
        raise UserError(f"{out}: no {' or '.join(missing)}; run `aif-sumo batch ... --out {out}` first")
    traces = _read_checked(out / "traces.csv", TRACE_NEEDS, TRACE_NUMBERS + TRACE_PLOTTED,
                           TRACE_FINITE, TRACE_NOT_INF)
    summary = _read_checked(out / "summary.csv", SUMMARY_NEEDS, SUMMARY_NUMBERS)
    _check_summary(out / "summary.csv", summary)
    _check_agreement(out, traces, summary)
    return traces, summary


#: what the figures and the report read; a file without them is refused, not half-drawn
SUMMARY_NEEDS = ("run_id", "scenario", "variant", "seed", "outcome")
#: numeric summary columns, checked where the file has them
SUMMARY_NUMBERS = ("seed", "n_steps")
#: a batch summary's outcomes: a finished run's, or a failed run's
SUMMARY_OUTCOMES = OUTCOMES + (FAILED,)
TRACE_NUMBERS = ("time", "ego_x", "ego_y", "ego_heading", "ego_speed", "ego_accel")
TRACE_NEEDS = ("run_id",) + TRACE_NUMBERS
#: further numeric trace columns the figures draw, checked where the file has them
TRACE_PLOTTED = ("step", "other_x", "other_y", "other_heading", "other_speed", "collision",
                 "replanned", "valence", "arousal_norm", "g_prag_collision", "emotion_x",
                 "emotion_y")
#: trace columns the runner fills on every row, the collision instant's too: never empty, never
#: infinite (``step`` where the file has it)
TRACE_FINITE = ("step", "time", "ego_x", "ego_y", "ego_heading", "ego_speed")
#: trace columns that are empty or finite: the other vehicle's true state and the bounded emotion
#: coordinates (checked where the file has them)
TRACE_NOT_INF = ("ego_accel", "other_x", "other_y", "other_heading", "other_speed", "arousal_norm",
                 "emotion_x", "emotion_y")
# the fix of damaged aggregates: the batch command checks the runs and rewrites both files
_REBUILD = ("re-run the `aif-sumo batch` (or `sweep`) command that wrote {} "
            "(it rewrites traces.csv and summary.csv from the checked runs)")
DAMAGED = "the file is damaged: " + _REBUILD.format("it")
DISAGREE = "the files are damaged or out of date: " + _REBUILD.format("them")


def _read_checked(path: Path, needs, numbers, finite=(), not_inf=()):
    """A CSV as a DataFrame, or a UserError naming the file and the damage.

    The file must be whole, as the project writes it (:func:`_check_lines`); it must have every
    column of ``needs``, with no empty field in those that are text; the ``numbers`` columns it
    has must hold numbers or be empty, the ``finite`` ones finite numbers on every row, the
    ``not_inf`` ones finite numbers or nothing.
    """
    import pandas as pd

    hint = "re-run `aif-sumo batch` (it rewrites the aggregates) or fix the file"
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise UserError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if data.strip():
        _check_lines(path, data)
    try:
        df = pd.read_csv(io.BytesIO(data), low_memory=False)
    except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError, ValueError) as exc:
        raise UserError(f"{path}: not a readable CSV file ({type(exc).__name__}); {hint}") from None
    missing = [c for c in needs if c not in df.columns]
    if missing:
        raise UserError(f"{path}: missing columns {', '.join(missing)}; {hint}")
    for c in dict.fromkeys(numbers + tuple(finite) + tuple(not_inf)):
        if c not in df.columns:
            continue
        values = pd.to_numeric(df[c], errors="coerce")
        if (values.isna() & df[c].notna()).any():
            raise UserError(f"{path}: column {c} holds values that are not numbers; {hint}")
        df[c] = values
    for c in finite:
        if c in df.columns:
            bad = ~np.isfinite(df[c].to_numpy(dtype=float))
            if bad.any():
                _damaged(path, df, bad, f"{c} is {_what(df[c][bad].iloc[0])}")
    for c in not_inf:
        if c in df.columns:
            bad = np.isinf(df[c].to_numpy(dtype=float))
            if bad.any():
                _damaged(path, df, bad, f"{c} is {_what(df[c][bad].iloc[0])}")
    for c in needs:
        if c not in numbers and df[c].isna().any():
            _damaged(path, df, df[c].isna().to_numpy(), f"{c} is empty")
    return df


def _what(value) -> str:
    return "empty" if math.isnan(value) else f"{value}"


def _damaged(path: Path, df, bad, problem: str):
    """Raise the UserError of the first row of ``df`` where ``bad`` holds: ``problem`` there."""
    row = int(np.flatnonzero(bad)[0])
    raise UserError(f"{path}: line {row + 2}: {problem}; {DAMAGED}")


def _check_lines(path: Path, data: bytes) -> None:
    """UserError unless ``data`` is whole as the project writes a CSV file: no NUL byte, every
    quote closed, a newline at the end, and on every line as many fields as in the header."""
    nul = data.find(b"\0")
    if nul >= 0:
        raise UserError(f"{path}: holds a NUL byte (at byte {nul}); {DAMAGED}")
    raw = np.frombuffer(data, dtype=np.uint8)
    quotes = np.flatnonzero(raw == ord('"'))
    if len(quotes) % 2:
        raise UserError(f"{path}: a quoted field is not closed; {DAMAGED}")
    if not data.endswith(b"\n"):
        raise UserError(f"{path}: the last line is cut short (no newline at the end); {DAMAGED}")

    def outside(positions):  # the positions outside quoted fields (an even number of quotes before)
        if not len(quotes):
            return positions
        return positions[np.searchsorted(quotes, positions) % 2 == 0]

    ends = outside(np.flatnonzero(raw == ord("\n")))
    commas = outside(np.flatnonzero(raw == ord(",")))
    fields = np.diff(np.searchsorted(commas, ends), prepend=0) + 1
    bad = np.flatnonzero(fields != fields[0])
    if len(bad):
        k = int(bad[0])
        first = 0 if k == 0 else int(ends[k - 1]) + 1
        problem = ("is empty" if int(ends[k]) - first <= 1 and raw[first] in (10, 13)
                   else f"has {fields[k]} fields, the header {fields[0]}")
        raise UserError(f"{path}: line {k + 1} {problem}; {DAMAGED}")


def _check_summary(path: Path, summary) -> None:
    """UserError if ``summary`` lists a run twice or an outcome the runner does not write, or
    names a run that is not ``<scenario>/<variant>/seed<seed>`` of plain directory names: the
    figures are files named by the scenario and the runs are read at ``runs/<run_id>``, so a
    ``..`` or a ``/`` there would lead outside the batch directory."""

    def plain(name) -> bool:
        name = str(name)
        return name not in ("", ".", "..", "nan") and not set(name) & {"/", "\0"}

    def run_path(run_id) -> bool:
        parts = str(run_id).split("/")
        return len(parts) == 3 and all(map(plain, parts)) and bool(re.fullmatch(r"seed\d+", parts[2]))

    bad = np.array([not (plain(r.scenario) and plain(r.variant) and run_path(r.run_id))
                    for r in summary.itertuples()], dtype=bool)
    if bad.any():
        _damaged(path, summary, bad, f"run {summary.run_id[bad].iloc[0]!r} of scenario "
                                     f"{summary.scenario[bad].iloc[0]!r} is not "
                                     f"<scenario>/<variant>/seed<N> of directory names")
    bad = ~summary.outcome.isin(SUMMARY_OUTCOMES).to_numpy()
    if bad.any():
        _damaged(path, summary, bad, f"outcome {summary.outcome[bad].iloc[0]!r} is none of "
                                     f"{', '.join(SUMMARY_OUTCOMES)}")
    twice = summary.run_id.duplicated().to_numpy()
    if twice.any():
        _damaged(path, summary, twice, f"run {summary.run_id[twice].iloc[0]} is listed twice")


def _check_agreement(out: Path, traces, summary) -> None:
    """UserError unless ``traces.csv`` holds the rows of exactly the finished runs of
    ``summary.csv``: each run's steps once, as many as its ``n_steps`` where the summary has it."""
    tpath, spath = out / "traces.csv", out / "summary.csv"
    if "step" in traces.columns:
        twice = traces.duplicated(["run_id", "step"]).to_numpy()
        if twice.any():
            _damaged(tpath, traces, twice, f"step {traces.step[twice].iloc[0]:g} of run "
                                           f"{traces.run_id[twice].iloc[0]} is there twice")
    counts = traces.run_id.value_counts()
    finished = summary[summary.outcome != FAILED]
    if len(finished) and not len(traces):
        raise UserError(f"{tpath}: no rows, while {spath} lists {len(finished)} finished runs; "
                        f"{DISAGREE}")
    lacking = [r for r in finished.run_id if r not in counts.index]
    if lacking:
        more = f" (and {len(lacking) - 1} more)" if len(lacking) > 1 else ""
        raise UserError(f"{tpath}: no rows of run {lacking[0]}{more}, listed as finished in "
                        f"{spath}; {DISAGREE}")
    extra = counts.index.difference(finished.run_id)
    if len(extra):
        raise UserError(f"{tpath}: rows of run {extra[0]}, which {spath} does not list as "
                        f"finished; {DISAGREE}")
    if "n_steps" in finished.columns:
        expected = finished.set_index("run_id").n_steps.dropna()
        have = counts.reindex(expected.index)
        wrong = expected.index[(have != expected).to_numpy()]
        if len(wrong):
            rid = wrong[0]
            raise UserError(f"{tpath}: {have[rid]} rows of run {rid}, whose n_steps in {spath} is "
                            f"{expected[rid]:g}; {DISAGREE}")


def plot_batch(out, jobs: int = 1) -> list[Path]:
    """Draw every figure of the batch in ``out`` into ``out/figures/``; returns the files written.

    ``jobs`` > 1: the scenarios are drawn in up to ``jobs`` processes at once (:func:`start_plots`).
    """
    return start_plots(out, jobs).wait()


def start_plots(out, jobs: int = 1, batch=None) -> "Drawing":
    """Start drawing the figures of the batch in ``out`` (:func:`plot_batch`); ``.wait()`` on the
    result returns the files written.

    With ``jobs`` > 1 and more than one scenario, each scenario's figures are drawn in a ``spawn``
    process of their own, at most ``jobs`` at a time, while the caller goes on (the report's
    measures, say); else they are drawn in this process when ``wait`` is called. The same files
    either way: each figure is a function of its scenario's traces and runs alone. ``batch``:
    :func:`load_batch` of ``out``, if the caller has read it already.
    """
    out = Path(out)
    traces, summary = load_batch(out) if batch is None else batch
    fig_dir = make_directory(out / FIGURES_DIR, "plot")
    return Drawing(_scenarios(out, traces, summary, fig_dir), jobs)


def _scenarios(out: Path, traces, summary, fig_dir: Path) -> list[tuple]:
    """The arguments of :func:`plot_scenario` for each scenario with finished runs, in order."""
    finished = summary[summary.outcome != FAILED]
    work = []
    for scenario in dict.fromkeys(finished.scenario):
        runs = finished[finished.scenario == scenario]
        tr = traces[traces.run_id.isin(runs.run_id)]
        if len(tr):
            work.append((out, scenario, tr, runs, fig_dir))
    return work


class Drawing:
    """The figures of :func:`start_plots` being drawn: one task per scenario."""

    def __init__(self, work: list[tuple], jobs: int):
        self.work = work
        self.parallel = jobs > 1 and len(work) > 1
        self.jobs = jobs
        self.results: dict[int, list[Path]] = {}
        self.running: dict = {}  # pipe -> (process, task index)
        self.queue = list(range(len(work)))
        if self.parallel:
            self._fill()

    def _fill(self) -> None:
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        while self.queue and len(self.running) < self.jobs:
            k = self.queue.pop(0)
            here, there = ctx.Pipe(duplex=False)
            out, scenario, _, _, fig_dir = self.work[k]
            # the process reads the batch itself: the traces sent to it would hold this process
            # until the other had started and imported pandas to read them
            proc = ctx.Process(target=_draw_task, args=(there, out, scenario, fig_dir),
                               daemon=True, name="aif-plot")
            proc.start()
            there.close()
            self.running[here] = (proc, k)

    def wait(self) -> list[Path]:
        """The files written, in the order of the scenarios (all drawn when it returns)."""
        if not self.parallel:
            return [p for task in self.work for p in plot_scenario(*task)]
        from multiprocessing.connection import wait

        try:
            while self.running:
                for conn in wait(list(self.running)):
                    proc, k = self.running.pop(conn)
                    try:
                        kind, value = conn.recv()
                    except (EOFError, OSError):
                        kind, value = "died", None
                    conn.close()
                    proc.join()
                    if kind == "ok":
                        self.results[k] = [Path(p) for p in value]
                    elif kind == "user":
                        raise UserError(value)
                    elif kind == "died":
                        raise RuntimeError(f"the process drawing the {self.work[k][1]} figures "
                                           f"died (exit code {proc.exitcode})")
                    else:
                        raise RuntimeError(f"drawing the {self.work[k][1]} figures failed:\n{value}")
                    self._fill()
        except BaseException:
            self.cancel()
            raise
        return [p for k in range(len(self.work)) for p in self.results[k]]

    def cancel(self) -> None:
        """End the drawing processes still running (their figures stay as they were)."""
        self.queue.clear()
        for conn, (proc, _) in list(self.running.items()):
            if proc.is_alive():
                proc.terminate()
            proc.join(10)
            conn.close()
        self.running.clear()


def _draw_task(conn, out: Path, scenario: str, fig_dir: Path) -> None:
    """Entry point of a drawing process: draw the figures of one scenario of the batch in ``out``
    and send back the files written, or the error."""
    try:
        work = [w for w in _scenarios(out, *load_batch(out), fig_dir) if w[1] == scenario]
        result = ("ok", [str(p) for w in work for p in plot_scenario(*w)])
    except UserError as exc:
        result = ("user", str(exc))
    except Exception:
        import traceback

        result = ("error", traceback.format_exc())
    conn.send(result)
    conn.close()


def plot_scenario(out, scenario: str, traces, runs, fig_dir: Path) -> list[Path]:
    """Draw one scenario's trajectories, kinematics, emotion and circumplex figures of ``runs``
    (summary rows) and their ``traces`` into ``fig_dir``; returns the files written."""
    written = []
    net = scenario_net(out, scenario)
    for kind, draw in (("trajectories", lambda p: plot_trajectories(out, scenario, traces, runs, p, net)),
                       ("kinematics", lambda p: plot_kinematics(scenario, traces, runs, p, net)),
                       ("emotion", lambda p: plot_emotion(scenario, traces, runs, p)),
                       ("circumplex", lambda p: plot_circumplex(scenario, traces, runs, p))):
        path = draw(fig_dir / f"{figure_stem(scenario)}_{kind}.png")
        if path is not None:
            written.append(path)
    return written


def add_plot_parser(sub) -> None:
    p = sub.add_parser("plot", help="draw the figures of a batch into DIR/figures/",
                       description="Draw PNG figures of a batch directory (traces.csv, summary.csv) "
                                   "into DIR/figures/.")
    p.add_argument("out", metavar="DIR", nargs="?", help="a batch output directory")
    p.set_defaults(func=_cmd_plot)


def _cmd_plot(args) -> int:
    written = plot_batch(args.out)
    for path in written:
        print(path)
    if not written:
        print(f"{args.out}: no finished runs to plot")
    return 0
