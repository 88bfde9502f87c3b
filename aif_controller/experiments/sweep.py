"""Parameter sweeps: the full grid of varied values, N seeds per grid point, on the batch executor.

``aif-sumo sweep SCENARIO.sumocfg --vary NAME=V1,V2,... [--vary ...] --runs N --out DIR``

A varied NAME is one of (``docs/authoring.md``, "5. Sweep the incursion"):

- a model parameter (``aif-sumo params``), e.g. ``surprise_threshold``: passed to every run of the
  grid point as an override, as ``--set`` would;
- ``aif.KEY``: an ``aif.*`` param in the route files. ``aif.maneuver.*`` keys go to every
  ``<vehicle>``, ``<trip>``, ``<flow>`` or ``<vType>`` that declares ``aif.maneuver``; any other
  ``aif.*`` key goes to the ego's ``<vehicle>``;
- ``vType:ID:ATTR``: the attribute ``ATTR`` of the ``<vType id="ID">`` (e.g. ``jmIgnoreFoeProb``);
- ``vehicle:ID:param:KEY``: the ``<param key="KEY">`` of the vehicle (or trip, flow) ``ID``,
  added if it has none; ``vehicle:ID:ATTR``: one of its attributes (e.g. ``departSpeed``).

A key is written where it takes effect: a vehicle's own value wins over its vType's, so a
vehicle of a varied vType that sets the attribute itself gets the value too, and an
``aif.maneuver.*`` key goes to every vehicle whose manoeuvre its vType declares as well.

Safe copies. The user's files are never edited. Each grid point gets a directory
``DIR/runs/<point>/`` holding a copy of the sumocfg and modified copies of the route (or
additional) files that hold a varied element, written plain (a ``.gz`` file is read as SUMO reads
it), named as the original unless that clashes with the sumocfg's copy, the runs' directory or
another copy; every other file the sumocfg names, and every relative ``<include href>`` of a
copied file, is referred to by its absolute path. ``<point>`` is :func:`point_name`:
``name=value+name=value`` (not a comma: SUMO splits file lists at commas) with each name
shortened to its last ``.``- or ``:``-separated part (the full name when two would clash) where
that is a short plain name, else a hash; ``DIR/points.csv`` maps each to its values. It is also
the runs' ``scenario`` column, and seed ``k`` of the point runs in
``DIR/runs/<point>/<variant>/seed<k>/``, the layout of a batch. Every copy is loaded and checked
(as ``aif-sumo run`` would) in a scratch directory before anything runs, so a bad value is one
error line, not a grid of failed runs. At most ``MAX_GRID_POINTS`` grid points.

Runs and resume. The runs go to :func:`~aif_controller.experiments.batch.execute_specs`, the batch
executor, with its options and its resume rule (a run with a ``summary.csv`` is finished and
skipped); ``DIR/batch.json`` also records the grid, so resuming with another grid is refused.
Seeds ``0 .. N-1`` are the same at every grid point (common random numbers: the difference
between two points is the varied value, not the luck of the draw).

Outputs, besides the batch's ``DIR/summary.csv`` and ``DIR/traces.csv``:

- ``DIR/sweep.csv``: one row per run: ``point``, one column per varied NAME (as written on the
  command line), then the run's summary row;
- ``DIR/sweep_summary.csv``: one row per grid point: ``point``, the NAME columns, ``runs``
  (finished runs), ``errors``, ``collision_rate``, ``mean_max_arousal``, ``mean_min_valence``,
  ``replan_rate`` (share of runs that replanned at all), ``mean_first_replan_time`` (s, over the
  runs that replanned), ``arrival_rate``, ``mean_travel_time``, ``mean_standing_unexplained_s``
  and the sums ``red_lights_entered``, ``right_of_way_violations``, ``sumo_ego_collisions_unseen``
  and ``insertions_deferred`` (``docs/outputs.md``, What a traffic engineer counts), and
  ``visited_<label>`` for each circumplex label: the share of runs whose trace shows that label
  at least once;
- ``DIR/sweep.png``: collision rate, mean peak arousal and mean minimum valence per grid point,
  as lines over the values for one varied name, as heat maps for two; no figure for more. A grid
  point whose runs all failed is marked "failed".
"""
from __future__ import annotations

import contextlib
import itertools
import math
import os
import sys
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from ..cosim.controllers import check_ego_marker
from ..cosim.inputs import held_directory, release_directory, remove_stale_directories
from ..cosim.outputs import check_tree, write_atomic
from ..cosim.sumo_xml import DEMAND_TAGS, local_tag
from ..errors import UserError
from .batch import (RUNS_DIR, RunSpec, check_planned, check_run_settings, check_runs,
                    check_scheduler, csv_bytes, execute_specs, is_finished, prepare_directory,
                    read_rows, summary_row)

SWEEP_CSV = "sweep.csv"
SWEEP_SUMMARY_CSV = "sweep_summary.csv"
SWEEP_FIGURE = "sweep.png"
POINTS_CSV = "points.csv"
#: grid points of one sweep: each is a directory of scenario copies, checked before any run
#: (about 10 ms each), so that a typo such as a 1000 x 1000 grid is refused at once (README, Bounds)
MAX_GRID_POINTS = 1000
#: characters of a grid point's readable directory name; a longer one, or one with a character
#: outside ``[A-Za-z0-9._-]`` in a value, is hashed (:func:`point_name`)
MAX_POINT_NAME = 80
_NAME_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._-")
SCRATCH_PREFIX = "aif-sweep-"
#: the kinds of varied key whose values SUMO alone interprets (the plugin checks the others)
SUMO_KINDS = ("vtype", "vehicle_attr", "vehicle_param")
MANEUVER_PREFIX = "aif.maneuver"
# sumocfg options naming input files, resolved against the original sumocfg's directory
FILE_OPTIONS = ("net-file", "route-files", "additional-files", "weight-files", "gui-settings-file",
                "load-state")
NAME_FORMS = ("a model parameter (aif-sumo params), aif.KEY, vType:ID:ATTR, "
              "vehicle:ID:param:KEY or vehicle:ID:ATTR")


@dataclass(frozen=True)
class Varied:
    """One ``--vary NAME=V1,V2,...``: what it addresses and its values (as text)."""

    name: str  # as written
    kind: str  # "model", "aif", "vtype", "vehicle_param", "vehicle_attr"
    values: tuple[str, ...]
    target: str = ""  # vType / vehicle id
    key: str = ""  # attribute or param key (for "model": the parameter name)

    @property
    def short(self) -> str:
        return self.name.replace(":", ".").rsplit(".", 1)[-1]


def parse_vary(text: str, model_names) -> Varied:
    """``NAME=V1,V2,...`` -> :class:`Varied`; UserError naming the option and the fix."""
    name, sep, values_text = text.partition("=")
    name = name.strip()
    values = tuple(v.strip() for v in values_text.split(","))
    if not sep or not name or not values_text.strip() or any(v == "" for v in values):
        raise UserError(f"--vary {text!r}: expected NAME=V1,V2,... e.g. --vary "
                        f"aif.maneuver.trigger_ttc=4,5,6")
    if len(set(values)) != len(values):
        raise UserError(f"--vary {text!r}: a value is listed twice")
    parts = name.split(":")
    if len(parts) == 1:
        if name in model_names:
            return Varied(name, "model", values, key=name)
        if name.startswith("aif.") and len(name) > len("aif."):
            if name[len("aif."):] in model_names and not name.startswith(MANEUVER_PREFIX):
                return Varied(name, "aif", values, key=name)
            if name.startswith(MANEUVER_PREFIX + "."):
                return Varied(name, "aif", values, key=name)
            raise UserError(f"--vary {name}: '{name[len('aif.'):]}' is not a model parameter "
                            f"(aif-sumo params lists them) nor an aif.maneuver.* key")
    elif parts[0] == "vType" and len(parts) == 3 and parts[1] and parts[2]:
        return Varied(name, "vtype", values, target=parts[1], key=parts[2])
    elif parts[0] == "vehicle" and len(parts) == 4 and parts[2] == "param" and parts[1] and parts[3]:
        return Varied(name, "vehicle_param", values, target=parts[1], key=parts[3])
    elif parts[0] == "vehicle" and len(parts) == 3 and parts[1] and parts[2]:
        return Varied(name, "vehicle_attr", values, target=parts[1], key=parts[2])
    raise UserError(f"--vary {name}: unknown name; use {NAME_FORMS}")


def point_names(varied: list[Varied]) -> list[str]:
    """The names used in point directory names: short where unambiguous."""
    shorts = [v.short for v in varied]
    return [v.short if shorts.count(v.short) == 1 else v.name.replace("/", "_") for v in varied]


def point_name(short: list[str], combo: tuple[str, ...]) -> str:
    """The directory name of a grid point (and its runs' ``scenario`` column), one per point.

    ``name=value+name=value`` (not a comma: SUMO splits file lists at commas) where every value
    is made of ``[A-Za-z0-9._-]`` and the whole is at most ``MAX_POINT_NAME`` characters: then
    distinct values give distinct names, since ``+`` and ``=`` cannot occur in a value. Else
    ``p-<sha256 of the values, 16 hex digits>``, and ``points.csv`` maps it to its values. A
    name never starts with a dot or a dash."""
    import hashlib
    import json

    readable = "+".join(f"{s}={value}" for s, value in zip(short, combo))
    names_ok = all(set(s) <= _NAME_CHARS | {"="} for s in short)
    if (names_ok and all(value and set(value) <= _NAME_CHARS for value in combo)
            and len(readable) <= MAX_POINT_NAME and readable[0] not in ".-"):
        return readable
    digest = hashlib.sha256(json.dumps([list(short), list(combo)]).encode()).hexdigest()[:16]
    return f"p-{digest}"


# ------------------------------------------------------------------------------- scenario copies

def _parse_keeping_comments(path: Path) -> ET.ElementTree:
    """The file as SUMO reads it (gunzipped if it ends in ``.gz``), comments kept, with every
    relative ``<include href>`` made absolute: its copy lies in another directory."""
    import gzip

    from ..cosim.scenario import parse_xml

    parse_xml(path, "route file")  # the one place that turns a bad file into a UserError
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    with (gzip.open(path, "rb") if path.suffix == ".gz" else open(path, "rb")) as fh:
        tree = ET.parse(fh, parser)
    for elem in tree.getroot().iter():
        if local_tag(elem.tag) == "include" and elem.get("href"):
            elem.set("href", str((path.parent / elem.get("href")).resolve()))
    return tree


def _params_of(elem: ET.Element) -> dict[str, ET.Element]:
    return {p.get("key", ""): p for p in elem if local_tag(p.tag) == "param"}


def _set_param(elem: ET.Element, key: str, value: str) -> None:
    param = _params_of(elem).get(key)
    if param is None:
        param = ET.SubElement(elem, "param")
        param.set("key", key)
    param.set("value", value)


class ScenarioFiles:
    """The sumocfg and the route/additional files of the scenario a sweep varies (read once)."""

    def __init__(self, sumocfg: Path, ego_id: str):
        from ..cosim.scenario import parse_xml

        self.sumocfg = Path(sumocfg).resolve()
        self.ego_id = ego_id
        self.cfg_root = parse_xml(self.sumocfg, "SUMO configuration")
        self.inputs: list[Path] = []
        for elem in self.cfg_root.iter():
            if local_tag(elem.tag) in ("route-files", "additional-files") and elem.get("value"):
                self.inputs += [(self.sumocfg.parent / p.strip()).resolve()
                                for p in elem.get("value").split(",") if p.strip()]

    def targets(self, v: Varied, trees: dict[Path, ET.ElementTree]) -> list[ET.Element]:
        """The elements ``v`` modifies, in any of the input files (parsed into ``trees``).

        A key is written where it takes effect: a vehicle's own attribute or param wins over its
        vType's (SUMO's rule, and the scenario reader's for ``aif.*`` params), so a vehicle of
        the varied vType that sets the key itself is modified too, and an ``aif.maneuver.*`` key
        goes to every vehicle whose manoeuvre it shapes, declared on the vehicle or its vType."""
        elems = []
        for path in self.inputs:
            tree = trees.setdefault(path, _parse_keeping_comments(path))
            elems += [(e, local_tag(e.tag)) for e in tree.getroot().iter()]
        vtypes = {e.get("id"): e for e, tag in elems if tag == "vType"}
        maneuver_types = {tid for tid, e in vtypes.items() if MANEUVER_PREFIX in _params_of(e)}
        found = []
        for elem, tag in elems:
            vehicle = tag in DEMAND_TAGS
            if v.kind == "vtype" and tag == "vType" and elem.get("id") == v.target:
                found.append(elem)
            elif v.kind == "vtype" and vehicle and elem.get("type") == v.target \
                    and elem.get(v.key) is not None:
                found.append(elem)  # it sets the attribute itself: its value would win
            elif v.kind in ("vehicle_param", "vehicle_attr") and vehicle \
                    and elem.get("id") == v.target:
                found.append(elem)
            elif v.kind == "aif" and v.key.startswith(MANEUVER_PREFIX + ".") \
                    and (vehicle or tag == "vType") \
                    and (MANEUVER_PREFIX in _params_of(elem)
                         or (vehicle and elem.get("type") in maneuver_types)):
                found.append(elem)
            elif v.kind == "aif" and not v.key.startswith(MANEUVER_PREFIX) \
                    and vehicle and elem.get("id") == self.ego_id:
                found.append(elem)
        if not found:
            where = ", ".join(str(p) for p in self.inputs)
            what = {"vtype": f"no <vType id=\"{v.target}\">",
                    "vehicle_param": f"no <vehicle>, <trip> or <flow> with id \"{v.target}\"",
                    "vehicle_attr": f"no <vehicle>, <trip> or <flow> with id \"{v.target}\"",
                    "aif": f"no vehicle or vType declares {MANEUVER_PREFIX}"}[v.kind]
            raise UserError(f"--vary {v.name}: {what} in {where}")
        return found

    def copy_names(self, changed) -> dict[Path, str]:
        """The file names of the modified copies in a grid point's directory: each file's own
        name, without ``.gz`` (a copy is written plain), unless it would clash with another
        copy, with the sumocfg's copy, or with the runs' directory (the sumocfg's stem): then
        ``<k>_<name>``."""
        taken = {self.sumocfg.name, self.sumocfg.stem, POINTS_CSV}
        plain = {p: p.name[:-len(".gz")] if p.name.endswith(".gz") else p.name for p in changed}
        names: dict[Path, str] = {}
        for i, path in enumerate(p for p in self.inputs if p in changed):
            name = plain[path]
            if name in taken or list(plain.values()).count(name) > 1:
                name = f"{i}_{name}"
            taken.add(name)
            names[path] = name
        return names

    def write_copy(self, point_dir: Path, assignment: list[tuple[Varied, str]], header: str,
                   write=write_atomic) -> Path:
        """Write the sumocfg and the modified input files of one grid point; the sumocfg's path.

        ``write(path, data)``: how a file is written (a scratch copy needs no atomic write)."""
        header = header.replace("--", "- -")  # not allowed inside an XML comment
        trees: dict[Path, ET.ElementTree] = {}
        changed: set[Path] = set()
        for v, value in assignment:
            if v.kind == "model":
                continue
            for path in self.inputs:
                trees.setdefault(path, _parse_keeping_comments(path))
            for elem in self.targets(v, trees):
                if v.kind in ("vtype", "vehicle_attr"):
                    elem.set(v.key, value)
                else:
                    _set_param(elem, v.key, value)
                changed |= {p for p, t in trees.items() if elem in t.getroot().iter()}
        point_dir.mkdir(parents=True, exist_ok=True)
        names = self.copy_names(changed)
        for path, name in names.items():
            root = trees[path].getroot()
            root.insert(0, ET.Comment(f" {header}; copy of {path} "))
            ET.indent(root, space="    ")
            write(point_dir / name, _xml_bytes(root))
        cfg_copy = ET.fromstring(ET.tostring(self.cfg_root))
        for elem in cfg_copy.iter():
            if local_tag(elem.tag) in FILE_OPTIONS and elem.get("value"):
                parts = []
                for part in elem.get("value").split(","):
                    if not part.strip():
                        continue
                    original = (self.sumocfg.parent / part.strip()).resolve()
                    parts.append(names.get(original, str(original)))
                elem.set("value", ",".join(parts))
        cfg_copy.insert(0, ET.Comment(f" {header}; copy of {self.sumocfg} "))
        ET.indent(cfg_copy, space="    ")
        cfg_path = point_dir / self.sumocfg.name
        write(cfg_path, _xml_bytes(cfg_copy))
        return cfg_path


def _write_scratch(path: Path, data: bytes) -> None:
    path.write_bytes(data)


def _xml_bytes(root: ET.Element) -> bytes:
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


# ------------------------------------------------------------------------------------- the grid

@dataclass(frozen=True)
class GridPoint:
    name: str  # directory name and the runs' scenario column
    values: tuple[tuple[str, str], ...]  # (varied NAME, value)
    sumocfg: Path  # the copy
    assignment: tuple[tuple[Varied, str], ...]
    header: str  # the comment at the top of the copies


def plan_sweep(sumocfg, varied: list[Varied], runs: int, out: Path, controller: str,
               ego: str | None, overrides, max_sim_time: float | None = None
               ) -> tuple[ScenarioFiles, list[GridPoint], list[RunSpec]]:
    """Every grid point and its runs (point, then seed), each point's copy checked as
    ``aif-sumo run`` would check it, in a scratch directory (:func:`scratch_directory`): nothing
    is written to ``out``. The bounds (``MAX_GRID_POINTS``, ``batch.MAX_RUNS``,
    ``batch.MAX_PLANNED_RUNS``) are checked first, the scenario's simulated time against
    ``max_sim_time`` (``scenario.check_sim_time``, the runs' ``--max-sim-time``) next."""
    from ..cosim.scenario import check_sim_time, load_scenario
    from ..model.params import resolve_params

    check_runs(runs, "grid point")
    if not varied:
        raise UserError("sweep: give at least one --vary NAME=V1,V2,...")
    n_points = math.prod(len(v.values) for v in varied)
    if n_points > MAX_GRID_POINTS:
        sizes = " x ".join(str(len(v.values)) for v in varied)
        raise UserError(f"--vary: a grid of {sizes} = {n_points} points, more than the "
                        f"{MAX_GRID_POINTS} grid points of one sweep; vary fewer values at once")
    check_planned(n_points * runs, f"{n_points} grid points x --runs {runs}")
    names = [v.name for v in varied]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UserError(f"--vary {dup[0]}: given twice; list all its values in one --vary")
    clash = sorted({v.key for v in varied if v.kind == "model"} & {n for n, _, _ in overrides})
    if clash:
        raise UserError(f"--set {clash[0]}: also varied with --vary; drop one")
    base = load_scenario(Path(sumocfg), ego)
    check_ego_marker(base)
    check_sim_time(base, max_sim_time)  # a varied key is a vType's or vehicle's: never the end
    files = ScenarioFiles(Path(sumocfg), base.ego_id)
    for v in varied:
        if v.kind != "model":
            files.targets(v, {})
    short = point_names(varied)
    points, specs = [], []
    out = Path(out).resolve()
    seen: dict[str, str] = {}
    values: dict[tuple[str, str], tuple[Varied, str]] = {}  # SUMO's values -> the first point
    with scratch_directory() as scratch:
        for k, combo in enumerate(itertools.product(*(v.values for v in varied))):
            assignment = tuple(zip(varied, combo))
            name = point_name(short, combo)
            point = ", ".join(f"{v.name}={x}" for v, x in assignment)
            header = "aif-sumo sweep grid point " + point
            copy = Path(scratch) / "point"  # one directory, rewritten for every point
            model = tuple((v.key, value, f"--vary {v.name}") for v, value in assignment
                          if v.kind == "model")
            try:
                check = load_scenario(files.write_copy(copy, assignment, header, _write_scratch),
                                      ego)
                check_ego_marker(check)
                resolve_params(list(check.ego_overrides) + list(overrides) + list(model))
            except UserError as exc:  # named by the grid point, not by its scratch copy
                if str(copy) not in str(exc):
                    raise
                text = str(exc).replace(f"{copy}{os.sep}", "")
                raise UserError(f"--vary grid point {point}: {text}") from None
            if name in seen:  # a hash collision: never one simulation credited to two points
                raise UserError(f"--vary grid points {seen[name]} and {point}: the same directory "
                                f"name {name}; change one of their values")
            seen[name] = point
            for v, value in assignment:
                if v.kind in SUMO_KINDS:
                    values.setdefault((v.name, value), (v, point))
            point_dir = out / RUNS_DIR / name
            cfg = point_dir / files.sumocfg.name
            points.append(GridPoint(name, tuple((v.name, x) for v, x in assignment), cfg,
                                    assignment, header))
            for seed in range(runs):
                specs.append(RunSpec(str(cfg), name, cfg.stem, seed,
                                     str(point_dir / cfg.stem / f"seed{seed}"), controller, ego,
                                     tuple(tuple(o) for o in overrides) + model, max_sim_time))
        check_sumo_values(files, values, base.begin, Path(scratch))
    return files, points, specs


def check_sumo_values(files: ScenarioFiles, values: dict, begin: float, scratch: Path) -> None:
    """UserError naming the grid point and SUMO's reason (exit 2) if SUMO refuses to load a
    value it alone interprets (:data:`SUMO_KINDS`: ``departSpeed=abc``, a vType's ``accel=-1``),
    before any run starts. Each distinct value is loaded once, in a copy that varies it alone
    (``sumo.load_errors``, about 0.05 to 0.1 s each: a load per grid point would take a minute
    or more for a large grid): a value is refused for what it is; what it does combined with
    another point's values (a ``departSpeed`` above that point's ``maxSpeed``) a run still finds."""
    from ..cosim.sumo import load_errors

    copy = scratch / "value"
    for (name, value), (v, point) in values.items():
        cfg = files.write_copy(copy, [(v, value)], f"aif-sumo sweep check of {name}={value}",
                               _write_scratch)
        errors = load_errors(cfg, begin, scratch / "value.log")
        if errors:
            reason = errors[0].replace(f"{copy}{os.sep}", "")  # the first is the cause
            raise UserError(f"--vary grid point {point}: SUMO refuses {name}={value}: {reason}")


@contextlib.contextmanager
def scratch_directory():
    """A private directory under the system's temporary directory, removed when the block ends
    (also on Ctrl-C and SIGTERM); one a killed sweep (SIGKILL) left behind is removed by the
    next (``inputs.held_directory``)."""
    held = None
    try:  # (entered before the directory exists: a signal as it is made still removes it)
        held = held_directory(SCRATCH_PREFIX)
        yield held[0]
    finally:
        if held is not None:
            release_directory(*held)


def remove_stale_scratch() -> list[Path]:
    """Remove the scratch directories of killed sweeps; returns them."""
    return remove_stale_directories(SCRATCH_PREFIX)


def run_sweep(sumocfg, vary: list[str], runs: int, jobs: int, out, controller: str = "active_inference",
              overrides=(), executor: str = "local", scheduler: str | None = None, client=None,
              ego: str | None = None, progress: bool = True, max_sim_time: float | None = None,
              fmt: str = "csv", sumo_outputs=()):
    """Run the sweep (see the module docstring); return the per-point summary (DataFrame).
    ``fmt``, ``sumo_outputs``: the files each run writes (``run --format``, ``--sumo-output``)."""
    from dataclasses import replace

    from ..cosim.outputs import check_format, parse_sumo_outputs
    from ..model.params import describe_parameters

    check_format(fmt)
    sumo_outputs = parse_sumo_outputs(sumo_outputs)
    check_run_settings(controller, jobs, executor, [sumocfg])
    model_names = {name for name, _, _ in describe_parameters()}
    varied = [parse_vary(text, model_names) for text in vary]
    out = Path(out)
    overrides = tuple(tuple(o) for o in overrides)
    files, points, specs = plan_sweep(sumocfg, varied, runs, out, controller, ego, overrides,
                                      max_sim_time)
    specs = [replace(s, fmt=fmt, sumo_outputs=sumo_outputs) for s in specs]
    grid = {"sweep": {"scenario": str(Path(sumocfg).resolve()), "runs": runs,
                      "vary": [[v.name, list(v.values)] for v in varied]}}
    check_tree(out, [Path(p.sumocfg) for p in points])
    # the overrides were resolved with every grid point's own params while planning
    prepare_directory(out, specs, (), controller, ego, overrides, "sweep", extra=grid)
    names = [v.name for v in varied]
    write_atomic(out / POINTS_CSV, csv_bytes(["point"] + names, (
        {"point": p.name, **dict(p.values)} for p in points)))
    for point in points:
        files.write_copy(point.sumocfg.parent, list(point.assignment), point.header)
    try:
        execute_specs(specs, out, jobs, executor=executor, scheduler=scheduler, client=client,
                      progress=progress)
    finally:
        write_sweep_tables(out, points, specs, [v.name for v in varied])
    summary = _read_frame(out / SWEEP_SUMMARY_CSV, [v.name for v in varied])
    plot_sweep(summary, [v.name for v in varied], out / SWEEP_FIGURE)
    return summary


def _read_frame(path: Path, names=()):
    """``sweep_summary.csv`` as a DataFrame; the ``names`` columns hold the values as written on
    the command line (``nan`` or ``NA`` is a value there, not a missing one), the others are
    missing where empty."""
    import pandas as pd

    return pd.read_csv(path, keep_default_na=False, na_values=[""],
                       dtype={name: str for name in names})


# ------------------------------------------------------------------------------------- outputs

def _labels_visited(trace: Path) -> set[str] | None:
    """The circumplex labels in a run's trace; None if its controller reports no emotion."""
    if not trace.is_file():
        return None
    _, rows = read_rows(trace)
    return ({r.get("emotion", "") for r in rows} - {""}) or None


def _mean(values) -> float:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return sum(values) / len(values) if values else math.nan


def _float(text) -> float | None:
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


#: the summary columns a grid point sums over its finished runs (docs/outputs.md)
SUMMED = ("red_lights_entered", "right_of_way_violations", "sumo_ego_collisions_unseen",
          "insertions_deferred")


def _traffic_counts(rows: list[dict]) -> dict[str, float]:
    """A grid point's share of ``rows`` (finished runs' summary rows) that arrived, their mean
    travel time and unexplained standing, and the sums of :data:`SUMMED` (NaN where no run has
    the column: summaries written before it existed)."""
    arrived = [_float(r.get("arrived")) for r in rows]
    known = [a for a in arrived if a is not None]
    out = {"arrival_rate": sum(known) / len(known) if known else math.nan,
           "mean_travel_time": _mean(_float(r.get("travel_time")) for r in rows),
           "mean_standing_unexplained_s": _mean(_float(r.get("standing_unexplained_s"))
                                                for r in rows)}
    for column in SUMMED:
        values = [v for v in (_float(r.get(column)) for r in rows) if v is not None]
        out[column] = float(sum(values)) if values else math.nan
    return out


def write_sweep_tables(out: Path, points: list[GridPoint], specs: list[RunSpec],
                       names: list[str]) -> None:
    """``sweep.csv`` and ``sweep_summary.csv`` from the runs' files (see the module docstring)."""
    from ..cosim.outputs import SUMMARY_COLUMNS, SUMMARY_EXTRA_COLUMNS, column_order
    from ..model.emotion import LABELS

    by_point: dict[str, list[RunSpec]] = {}
    for spec in specs:
        by_point.setdefault(spec.scenario, []).append(spec)
    rows, point_rows = [], []
    labels = list(LABELS)
    for point in points:
        values = dict(point.values)
        finished = []
        errors = 0
        for spec in by_point[point.name]:
            row = summary_row(spec)
            if row is None:
                continue
            rows.append({"point": point.name, **values, **row})
            if is_finished(spec):
                visited = _labels_visited(Path(spec.run_dir) / spec.trace_file)
                labels += sorted((visited or set()) - set(labels))
                finished.append((row, visited))
            else:
                errors += 1
        n = len(finished)
        # a controller without a planner leaves n_replans empty: no rate rather than 0
        planned = [r for r, _ in finished if r.get("n_replans", "") != ""]
        replans = [_float(r.get("first_replan_time")) for r in planned]
        summary = {
            "point": point.name, **values, "runs": n, "errors": errors,
            "collision_rate": (sum(r.get("outcome") == "collision" for r, _ in finished) / n
                               if n else math.nan),
            "mean_max_arousal": _mean(_float(r.get("max_arousal")) for r, _ in finished),
            "mean_min_valence": _mean(_float(r.get("min_valence")) for r, _ in finished),
            "replan_rate": (sum(t is not None for t in replans) / len(planned)
                            if planned else math.nan),
            "mean_first_replan_time": _mean(replans),
            **_traffic_counts([r for r, _ in finished]),
        }
        summary["_visited"] = [v for _, v in finished if v is not None]
        point_rows.append(summary)
    for summary in point_rows:
        visited = summary.pop("_visited")
        for label in labels:
            summary[f"visited_{label}"] = (sum(label in v for v in visited) / len(visited)
                                           if visited else math.nan)
    columns = ["point"] + names + [c for c in column_order(rows, SUMMARY_COLUMNS + SUMMARY_EXTRA_COLUMNS)
                                   if c not in names and c not in ("point", "error")] + ["error"]
    write_atomic(out / SWEEP_CSV, csv_bytes(columns, rows))
    point_columns = list(point_rows[0]) if point_rows else ["point"] + names
    write_atomic(out / SWEEP_SUMMARY_CSV, csv_bytes(point_columns, [
        {k: _fmt(v) for k, v in r.items()} for r in point_rows]))


def _fmt(value) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(round(value, 6))
    return str(value)


# -------------------------------------------------------------------------------------- figure

PANELS = (("collision_rate", "collision rate", "Reds", (0.0, 1.0)),
          # the summary's max_arousal is A = H(p) / 2, in [0, ln(2) / 2] (docs/emotion.md)
          ("mean_max_arousal", "mean peak arousal (nats)", "Oranges", (0.0, 0.5 * math.log(2.0))),
          ("mean_min_valence", "mean minimum valence (1/s)", "Blues_r", None))


def _tick(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _axis_values(values):
    """Finite numbers when every value parses as one, else the text; in the order given."""
    nums = [_float(v) for v in values]
    if all(n is not None and math.isfinite(n) for n in nums):
        return nums
    return [str(v) for v in values]


def _failed(summary) -> list[bool]:
    """Per row of ``summary``: the grid point has no finished run (every run failed)."""
    if "runs" not in summary:
        return [False] * len(summary)
    return [not (r > 0) for r in summary["runs"].fillna(0)]


def plot_sweep(summary, names: list[str], path: Path) -> Path | None:
    """Lines for one varied name, heat maps for two (see the module docstring); None for more.

    A grid point whose runs all failed has no measures: it is marked "failed" (below the line,
    in its cell of the heat map) instead."""
    import numpy as np
    import pandas as pd

    from .plot import _figure, _save

    if len(names) not in (1, 2) or summary.empty:
        return None
    failed = _failed(summary)
    fig = _figure(4.0 * len(PANELS), 3.4)
    axes = fig.subplots(1, len(PANELS))
    if len(names) == 1:
        xv = _axis_values(list(summary[names[0]]))  # one row per value (values are unique)
        at = xv if isinstance(xv[0], float) else list(range(len(xv)))
        for ax, (column, title, _, lim) in zip(axes, PANELS):
            ys = pd.to_numeric(summary[column], errors="coerce").to_numpy(dtype=float)
            ax.plot(at, ys, marker="o")
            if not isinstance(xv[0], float):
                ax.set_xticks(range(len(xv)), xv)
            for x, bad in zip(at, failed):
                if bad:
                    ax.annotate("failed", (x, 0.0), xycoords=("data", "axes fraction"),
                                xytext=(0, 4), textcoords="offset points", ha="center",
                                fontsize=8, color="0.4")
            ax.set_xlabel(names[0])
            ax.set_title(title)
            if lim:
                ax.set_ylim(lim[0] - 0.03, lim[1] + 0.03)
            ax.grid(alpha=0.3)
    else:
        a, b = names
        # positions by value, NaN a value of its own (equality would lose it)
        xi, xs = pd.factorize(summary[a], use_na_sentinel=False)
        yi, ys = pd.factorize(summary[b], use_na_sentinel=False)
        xs, ys = list(xs), list(ys)
        for ax, (column, title, cmap, lim) in zip(axes, PANELS):
            grid = np.full((len(ys), len(xs)), np.nan)
            values = pd.to_numeric(summary[column], errors="coerce").to_numpy(dtype=float)
            grid[yi, xi] = values
            for i, j, bad in zip(yi, xi, failed):
                if bad:
                    ax.text(j, i, "failed", ha="center", va="center", fontsize=8, color="0.4")
            finite = grid[np.isfinite(grid)]
            vmin, vmax = lim if lim else ((finite.min(), finite.max()) if finite.size else (0, 1))
            im = ax.imshow(grid, origin="lower", cmap=cmap, vmin=vmin, vmax=vmax, aspect="auto")
            for (i, j), value in np.ndenumerate(grid):
                if np.isfinite(value):
                    shade = (value - vmin) / ((vmax - vmin) or 1.0)
                    dark = shade > 0.55 if not cmap.endswith("_r") else shade < 0.45
                    ax.text(j, i, f"{value:.2f}" if abs(value) < 100 else f"{value:.0f}",
                            ha="center", va="center", fontsize=8,
                            color="white" if dark else "black")
            ax.set_xticks(range(len(xs)), [_tick(x) for x in xs])
            ax.set_yticks(range(len(ys)), [_tick(y) for y in ys])
            ax.set_xlabel(a)
            ax.set_ylabel(b)
            ax.set_title(title)
            fig.colorbar(im, ax=ax, shrink=0.8)
    n = int(summary["runs"].max()) if "runs" in summary else 0
    fig.suptitle(f"sweep: {n} runs per grid point", fontsize=10)
    return _save(fig, path)


# --------------------------------------------------------------------------------- command line

def add_sweep_parser(sub) -> None:
    from .batch import add_executor_options, add_run_options

    p = sub.add_parser(
        "sweep", help="run a scenario over a grid of parameter values, N seeds each; resumable",
        description="Run the full grid of the --vary values, seeds 0..N-1 at each grid point, on "
                    "the batch executor; write DIR/sweep.csv, DIR/sweep_summary.csv and "
                    "DIR/sweep.png. Re-running the same command skips finished runs.")
    p.add_argument("scenario", metavar="SCENARIO.sumocfg", help="SUMO configuration file")
    p.add_argument("--vary", action="append", required=True, metavar="NAME=V1,V2,...",
                   help=f"a varied name and its values (repeatable): {NAME_FORMS}")
    p.add_argument("--runs", type=int, required=True, metavar="N", help="seeds 0..N-1 per grid point")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    add_run_options(p)
    add_executor_options(p)
    p.set_defaults(func=_cmd_sweep)


def _cmd_sweep(args) -> int:
    from ..options import overrides_from_args

    t0 = time.perf_counter()
    if args.executor == "dask":
        check_scheduler(args.scheduler)
    summary = run_sweep(args.scenario, args.vary, args.runs, args.jobs, args.out,
                        controller=args.controller, overrides=overrides_from_args(args),
                        executor=args.executor, scheduler=args.scheduler, ego=args.ego,
                        progress=not args.no_progress, max_sim_time=args.max_sim_time,
                        fmt=args.table_format, sumo_outputs=args.sumo_output)
    out = Path(args.out)
    cols = ["point", "runs", "errors", "collision_rate", "mean_max_arousal", "mean_min_valence"]
    print(summary[cols].to_string(index=False))
    print(f"sweep:   {out / SWEEP_CSV}")
    print(f"summary: {out / SWEEP_SUMMARY_CSV}")
    if (out / SWEEP_FIGURE).is_file():
        print(f"figure:  {out / SWEEP_FIGURE}")
    print(f"wall time: {time.perf_counter() - t0:.1f} s")
    errors = int(summary["errors"].sum())
    if errors:
        print(f"{errors} runs failed; see error.txt in their run directories", file=sys.stderr)
    return 1 if errors else 0
