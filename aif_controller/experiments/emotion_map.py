"""Where on the road drivers are tense: ``aif-sumo plot --map DIR`` draws the ego's arousal and
valence over the net, along the paths of every ``trace.csv`` under ``DIR``.

``DIR`` is a run directory, a batch directory or any tree holding ``trace.csv`` files (one per
run, or one per driven vehicle of a run); they are found recursively, never through a symbolic
link. Two panels, over the net's lanes and junction shapes in light grey:

- ``arousal_norm`` (1, in [0, 1], ``docs/emotion.md``), a sequential colormap over [0, 1];
- ``valence`` (1/s, negative unpleasant), a diverging colormap centred at 0, from minus to plus
  the ``VALENCE_PERCENTILE`` of ``|valence|`` drawn; the colours saturate beyond it.

One trace is drawn as its points at (``ego_x``, ``ego_y``) (m), coloured by value. Several (a
batch, a population) or ``--cell`` are drawn as the mean of each square cell of ``cell`` m of a
grid anchored at the net's origin (cell ``(i, j)`` holds ``i*cell <= x < (i+1)*cell``), left
blank where fewer than ``min_count`` rows fall: a cell that only a few steps crossed says little.
Rows without the value (a controller with no emotion) are left out. The view is the traces'
extent plus ``MARGIN``, not the whole net.

The net: ``--net``; else the sumocfg that ``batch.json`` of ``DIR`` or of a directory above a
trace names for its ``scenario/variant``; else ``<scenario>/<variant>.sumocfg`` or
``scenarios/<scenario>/<variant>.sumocfg`` beside ``DIR``, above it or in the working directory
(the trace's ``scenario`` and ``variant`` columns name the sumocfg's directory and stem).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..cosim.scenario import load_scenario
from ..errors import UserError
from .batch import STATE_FILE, load_state
from .plot import _figure, _plan_axes, _read_checked, _road_patches, _save, _span

TRACE = "trace.csv"
FIGURE = "emotion_map.png"
#: the two panels: (trace column, title, colormap, colorbar label); valence's is centred at 0
PANELS = (("arousal_norm", "arousal (arousal_norm)", "viridis", "arousal_norm (1)"),
          ("valence", "valence", "RdBu", "valence (1/s)"))
MARGIN = 10.0  # m around the traces' extent
LEAST_SPAN = 30.0  # m: the view of a short or straight path is at least this wide and high
DEFAULT_CELL = 2.5  # m: about a lane's width, two planning steps at urban speed
DEFAULT_MIN_COUNT = 3
VALENCE_PERCENTILE = 95.0  # of |valence| drawn: the ends of its colour scale, ± (_norm)
POINTS_LIMIT = 20_000  # rows of one trace above which its points are binned as well
ROAD_FACE, ROAD_EDGE = "#e6e6e6", "#c4c4c4"


@dataclass(frozen=True)
class MapData:
    """The rows of every trace under a directory that the map draws.

    ``x``, ``y`` (N,) ego centre (m); ``values`` maps each panel's column to (N,) values, NaN
    where the trace has none; ``sources`` the trace files, ``net`` the net file drawn."""
    x: np.ndarray
    y: np.ndarray
    values: dict
    sources: tuple
    net: Path


# ---------------------------------------------------------------------------------- reading

def find_traces(root: Path) -> list[Path]:
    """Every ``trace.csv`` under ``root`` (``root`` itself included), sorted, links not followed."""
    found = []
    for here, dirs, files in os.walk(root, followlinks=False):
        dirs.sort()
        if TRACE in files and not (Path(here) / TRACE).is_symlink():
            found.append(Path(here) / TRACE)
    return sorted(found)


def read_traces(root, net=None) -> MapData:
    """The map's rows of every trace under ``root`` and the net to draw them on; UserError (exit
    2) where there is no trace, a trace is damaged, no row has an emotion, or the net is not found."""
    root = Path(root)
    if not root.is_dir():
        raise UserError(f"{root}: not a directory; give a run or batch directory (--map DIR)")
    paths = find_traces(root)
    if not paths:
        raise UserError(f"{root}: no {TRACE} in it or below it; give the --out directory of "
                        f"`aif-sumo run` or of `aif-sumo batch`")
    columns = tuple(p[0] for p in PANELS)
    frames = [_read_checked(p, ("ego_x", "ego_y", "scenario", "variant"), columns,
                            finite=("ego_x", "ego_y"), not_inf=columns) for p in paths]
    for p, df in zip(paths, frames):
        for c in columns:
            if c not in df.columns:
                df[c] = np.nan
    if not any(df[c].notna().any() for df in frames for c in columns):
        raise UserError(f"{root}: no trace under it has valence or arousal_norm (a controller "
                        f"without emotion, such as constant); run the driver (--controller aif)")
    net_file = _net(root, paths, frames) if net is None else Path(net)
    if not net_file.is_file():
        raise UserError(f"{net_file}: no such net file; give the scenario's .net.xml with --net")
    return MapData(x=np.concatenate([df.ego_x.to_numpy(float) for df in frames]),
                   y=np.concatenate([df.ego_y.to_numpy(float) for df in frames]),
                   values={c: np.concatenate([df[c].to_numpy(float) for df in frames])
                           for c in columns},
                   sources=tuple(paths), net=net_file)


def _net(root: Path, paths, frames) -> Path:
    """The one net of the scenarios of the traces (module docstring); UserError if none or several."""
    nets = {}
    for path, df in zip(paths, frames):
        for scenario, variant in dict.fromkeys(zip(df.scenario.astype(str), df.variant.astype(str))):
            cfg = _sumocfg(root, path, scenario, variant)
            if cfg is None:
                raise UserError(f"{path}: cannot find the sumocfg of scenario {scenario}/{variant} "
                                f"(no batch.json names it, no {scenario}/{variant}.sumocfg nearby); "
                                f"give its net with --net NET.net.xml")
            nets.setdefault(Path(load_scenario(cfg).net_file).resolve(), f"{scenario}/{variant}")
    if len(nets) > 1:
        raise UserError(f"{root}: its traces run on {len(nets)} nets ({', '.join(nets.values())}); "
                        f"map one scenario's directory, or choose the net with --net")
    return next(iter(nets))


def _sumocfg(root: Path, trace: Path, scenario: str, variant: str) -> Path | None:
    key = f"{scenario}/{variant}"
    here = trace.resolve().parent
    for d in (here, *here.parents):
        if (d / STATE_FILE).is_file():
            cfg = load_state(d).get("scenarios", {}).get(key)
            if cfg and Path(cfg).is_file():
                return Path(cfg)
        if d == root.resolve().parent:  # a batch.json above the tree belongs to something else
            break
    for d in (root.resolve(), *root.resolve().parents, Path.cwd()):
        for cfg in (d / scenario / f"{variant}.sumocfg", d / "scenarios" / scenario / f"{variant}.sumocfg"):
            if cfg.is_file():
                return cfg
    return None


# ---------------------------------------------------------------------------------- binning

def bin_means(x, y, v, cell: float, min_count: int):
    """Mean of ``v`` per square cell of side ``cell`` (m) of the grid anchored at the origin.

    ``x``, ``y``, ``v`` (N,), NaN values left out. Returns ``(x_edges (nx+1,), y_edges (ny+1,),
    mean (ny, nx))``, the grid spanning the cells the rows fall in, ``mean`` NaN in the cells with
    fewer than ``min_count`` values.
    """
    keep = np.isfinite(v)
    x, y, v = np.asarray(x, float)[keep], np.asarray(y, float)[keep], np.asarray(v, float)[keep]
    i, j = np.floor(x / cell).astype(np.int64), np.floor(y / cell).astype(np.int64)
    if not len(v):
        return np.array([0.0, cell]), np.array([0.0, cell]), np.full((1, 1), np.nan)
    i0, j0 = i.min(), j.min()
    nx, ny = int(i.max() - i0 + 1), int(j.max() - j0 + 1)
    flat = (j - j0) * nx + (i - i0)
    count = np.bincount(flat, minlength=nx * ny)
    total = np.bincount(flat, weights=v, minlength=nx * ny)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count >= min_count, total / count, np.nan)
    return ((i0 + np.arange(nx + 1)) * cell, (j0 + np.arange(ny + 1)) * cell,
            mean.reshape(ny, nx))


# ---------------------------------------------------------------------------------- drawing

def _road(net_file: Path):
    """Lane polygons and junction shapes ``[(K, 2)]`` (m) of a net."""
    import sumolib

    try:
        net = sumolib.net.readNet(str(net_file), withInternal=True)
    except Exception as exc:  # sumolib raises what its XML parser raises
        raise UserError(f"{net_file}: not a SUMO net ({type(exc).__name__}); give the "
                        f"scenario's .net.xml with --net") from None
    return _road_patches(net, internal=True)


def _norm(column: str, shown: np.ndarray):
    """The colour scale of a panel: [0, 1] for ``arousal_norm``; for valence symmetric about 0
    out to the ``VALENCE_PERCENTILE`` of ``|shown|``: valence is heavy-tailed (a near miss is
    thousands of 1/s, a calm step near 0), and its largest value would wash every other out."""
    from matplotlib.colors import Normalize, TwoSlopeNorm

    if column != "valence":
        return Normalize(0.0, 1.0)
    reach = float(np.percentile(np.abs(shown), VALENCE_PERCENTILE)) if len(shown) else 0.0
    if not reach > 0:
        reach = float(np.abs(shown).max()) if len(shown) and np.abs(shown).max() > 0 else 1.0
    return TwoSlopeNorm(0.0, -reach, reach)


def draw_map(data: MapData, cell: float | None = None, min_count: int = DEFAULT_MIN_COUNT):
    """The map's matplotlib Figure: points for one short trace, else (or with ``cell``) the
    cells' means (:func:`bin_means`, ``cell`` default ``DEFAULT_CELL``)."""
    binned = cell is not None or len(data.sources) > 1 or len(data.x) > POINTS_LIMIT
    cell = DEFAULT_CELL if cell is None else cell
    xlim = _span(data.x.min(), data.x.max(), MARGIN, LEAST_SPAN)
    ylim = _span(data.y.min(), data.y.max(), MARGIN, LEAST_SPAN)
    aspect = (ylim[1] - ylim[0]) / (xlim[1] - xlim[0])
    wide = aspect < 0.6  # a long road: the panels one above the other
    panel_w = 9.0 if wide else 5.0
    fig = (_figure(panel_w + 1.2, 2 * (panel_w * aspect + 1.0)) if wide
           else _figure(2 * (panel_w + 1.2), panel_w * min(aspect, 1.6) + 1.0))
    axes = fig.subplots(2, 1) if wide else fig.subplots(1, 2)
    road = _road(data.net)
    for ax, (column, title, cmap, unit) in zip(axes, PANELS):
        v = data.values[column]
        for shape in road:
            ax.fill(shape[:, 0], shape[:, 1], color=ROAD_FACE, ec=ROAD_EDGE, lw=0.4, zorder=0)
        if binned:
            xe, ye, mean = bin_means(data.x, data.y, v, cell, min_count)
            shown = mean[np.isfinite(mean)]
            norm = _norm(column, shown)
            art = ax.pcolormesh(xe, ye, np.ma.masked_invalid(mean), cmap=cmap, norm=norm, zorder=2)
            how = f"mean per {cell:g} m cell, at least {min_count} steps"
        else:
            keep = np.isfinite(v)
            shown = v[keep]
            norm = _norm(column, shown)
            art = ax.scatter(data.x[keep], data.y[keep], c=shown, cmap=cmap, norm=norm, s=9,
                             linewidths=0, zorder=2)
            how = "one point per planning step"
        beyond = bool(len(shown)) and float(np.abs(shown).max()) > norm.vmax
        fig.colorbar(art, ax=ax, shrink=0.85, label=unit, extend="both" if beyond else "neither")
        ax.set_title(f"{title}: {how}", fontsize=9)
        _plan_axes(ax, xlim, ylim)
    runs = len(data.sources)
    fig.suptitle(f"emotion map: {runs} trace{'s' if runs > 1 else ''} on {data.net.name}",
                 fontsize=10)
    return fig


def write_map(root, net=None, out=None, cell: float | None = None,
              min_count: int = DEFAULT_MIN_COUNT) -> Path:
    """Draw the map of the traces under ``root`` into ``out`` (default ``root/emotion_map.png``),
    atomically; returns the file written."""
    if cell is not None and not (math.isfinite(cell) and cell > 0):
        raise UserError(f"--cell {cell:g}: the cell's side must be a positive number of metres")
    if min_count < 1:
        raise UserError(f"--min-count {min_count}: must be at least 1")
    data = read_traces(root, net)
    path = Path(root) / FIGURE if out is None else Path(out)
    if path.suffix.lower() != ".png":
        raise UserError(f"--out {path}: the map is a PNG file; give a name ending in .png")
    return _save(draw_map(data, cell, min_count), path)


# ---------------------------------------------------------------------------------- command line

def add_map_options(p) -> None:
    """Add ``--map`` and its options to the ``plot`` parser ``p``: with ``--map`` (or no DIR) the
    command draws the map (:func:`cmd_map`), else the batch's figures as before."""
    plot_batch_command = p.get_default("func")

    def command(args) -> int:
        if args.map is None and args.out is not None:
            return plot_batch_command(args)
        return cmd_map(args)

    p.set_defaults(func=command)
    p.add_argument("--map", metavar="DIR", default=None,
                   help="draw arousal and valence over the net along the ego paths of every "
                        "trace.csv under DIR (a run, a batch, a tree of runs) into "
                        f"DIR/{FIGURE}")
    p.add_argument("--net", metavar="NET.net.xml", default=None,
                   help="with --map: the net to draw (default: the scenario's, from batch.json "
                        "or the sumocfg named by the trace's scenario and variant)")
    p.add_argument("--out", dest="map_out", metavar="FIG.png", default=None,
                   help=f"with --map: the figure's file (default DIR/{FIGURE})")
    p.add_argument("--cell", metavar="M", type=float, default=None,
                   help=f"with --map: mean per square cell of M metres (default for several "
                        f"traces: {DEFAULT_CELL:g}; one trace is drawn as points)")
    p.add_argument("--min-count", metavar="N", type=int, default=DEFAULT_MIN_COUNT,
                   help=f"with --map: cells with fewer steps are left blank (default "
                        f"{DEFAULT_MIN_COUNT})")


def cmd_map(args) -> int:
    """``aif-sumo plot --map DIR``; also ``plot`` with neither DIR nor --map, an error naming both."""
    if args.map is None:
        raise UserError("plot: give a batch directory DIR, or --map DIR for the emotion map; see "
                        "`aif-sumo plot --help`")
    if args.out is not None:
        raise UserError(f"plot: {args.out} and --map {args.map}: give one of them (--out FIG.png "
                        f"names the map's file)")
    print(write_map(args.map, args.net, args.map_out, args.cell, args.min_count))
    return 0
