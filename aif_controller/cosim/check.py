"""``aif-sumo check SCENARIO``: what a scenario will do, and what in it a user should fix, without
simulating the driver (``docs/authoring.md``, "3. Check it").

It reads the scenario as :func:`~.scenario.load_scenario` does (every error there is an error
here), then reports:

- the ego and how it was found (its ``aif.controller`` param, or ``--ego``), its vType, size,
  departure and route;
- every resolved model parameter that differs from its default, with the source that set it last
  (vType param, vehicle param, ``--set``);
- each scripted manoeuvre with its trigger (:func:`describe_maneuver`);
- the other vehicles, with their junction-model parameters (the vType's ``jm*`` attributes, the
  vehicle's and vType's ``junctionModel.*`` params);
- warnings (:data:`WARNINGS` names them): a ``step-length`` that does not divide the planning step
  ``dt``; a net built without ``--offset.disable-normalization`` (a non-zero ``netOffset``: its
  coordinates are shifted from the ones written in the plain XML); an ego route whose consecutive
  edges are not connected (or name edges the net lacks, or a trip with no path); an ego that never
  meets another vehicle; a vType (of any vehicle) without ``width``; a scenario without ``end``,
  or one lasting more simulated time than ``run`` allows by default (``MAX_SIM_TIME``).

"Meets" is decided by a dry run: the scenario runs once with SUMO's own driver model in the ego's
seat (the ``sumo`` controller, into a scratch directory), with the manoeuvres as scripted; the ego
meets another vehicle if at some step they are on a conflict course (the runner's ``conflict``) or
their footprints come within :data:`MEET_GAP` m. The dry run is also the check that SUMO loads the
scenario and inserts the ego: if it fails, that is an error.

Exit codes: 0 clean, 1 warnings only, 2 errors (bad input: the scenario would not run).
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import SimulationError, UserError
from ..model.params import Params, describe_parameters, resolve_params
from ..model.road import load_net
from .confine import is_program
from .controllers import check_ego_marker
from .runner import run_scenario
from .scenario import (DEFAULT_END, EGO_KEY, MAX_SIM_TIME, MAX_TIME, Scenario, load_scenario,
                       sim_duration)
from .sumo_xml import DEMAND_TAGS, local_tag, params_of

MEET_GAP = 10.0  # m: footprint gap below which the ego counts as meeting another vehicle
WARNINGS = ("step_length", "net_offset", "route_not_connected", "never_meets", "no_width",
            "no_end", "long_sim_time")


@dataclass
class Report:
    lines: list[str] = field(default_factory=list)
    warnings: list[tuple[str, str]] = field(default_factory=list)  # (kind, message)
    errors: list[str] = field(default_factory=list)

    def warn(self, kind: str, message: str) -> None:
        assert kind in WARNINGS, kind
        self.warnings.append((kind, message))

    @property
    def exit_code(self) -> int:
        return 2 if self.errors else 1 if self.warnings else 0

    def text(self) -> str:
        out = list(self.lines)
        out.append("")
        if self.warnings or self.errors:
            out += [f"warning: {m}" for _, m in self.warnings]
            out += [f"error: {m}" for m in self.errors]
        else:
            out.append("no warnings")
        return "\n".join(out)


def _fmt(value) -> str:
    if isinstance(value, tuple):
        return ",".join(map(str, value))
    return f"{value:g}" if isinstance(value, float) else str(value)


class _Routes:
    """The vTypes, routes and vehicles of a scenario's route and additional files."""

    def __init__(self, scenario):
        self.vtypes: dict[str, tuple[Path, object]] = {}
        self.routes: dict[str, tuple[str, ...]] = {}
        self.vehicles: dict[str, tuple[Path, object]] = {}  # vehicles, trips and flows
        for inp in scenario.inputs:  # as SUMO reads them: includes expanded
            for elem, path in inp.iter():
                tag = local_tag(elem.tag)
                if tag == "vType" and elem.get("id"):
                    self.vtypes[elem.get("id")] = (path, elem)
                elif tag == "route" and elem.get("id"):
                    self.routes[elem.get("id")] = tuple(elem.get("edges", "").split())
                elif tag in DEMAND_TAGS and elem.get("id"):
                    self.vehicles[elem.get("id")] = (path, elem)

    def route_of(self, elem) -> tuple[str, ...] | None:
        """The edges of a vehicle's route (its ``route`` id or an inline ``<route>``); None for a
        trip or flow given by ``from``/``to``."""
        if elem.get("route") in self.routes:
            return self.routes[elem.get("route")]
        for child in elem:
            if local_tag(child.tag) == "route":
                return tuple(child.get("edges", "").split())
        if elem.get("route"):
            return tuple(elem.get("route").split())  # SUMO also accepts edges directly
        return None


def _describe_vehicle(vid: str, elem, routes: _Routes) -> str:
    tid = elem.get("type", "")
    route = routes.route_of(elem)
    where = (" ".join(route) if route is not None else
             f"{elem.get('from', '?')} -> {elem.get('to', '?')}")
    return (f"{vid}: <{local_tag(elem.tag)}> vType '{tid or 'DEFAULT_VEHTYPE'}', depart "
            f"{elem.get('depart', '?')}, route {where}")


def _junction_params(elem, vtype) -> list[str]:
    out = []
    if vtype is not None:
        out += [f"{k}={v} (vType)" for k, v in vtype.attrib.items() if k.startswith("jm")]
        out += [f"{k}={v} (vType param)" for k, v in params_of(vtype).items()
                if k.startswith("junctionModel.")]
    out += [f"{k}={v} (vehicle param)" for k, v in params_of(elem).items()
            if k.startswith("junctionModel.")]
    return out


def _check_route(report: Report, scenario, net, ego_elem, routes: _Routes) -> tuple[str, ...]:
    route = routes.route_of(ego_elem)
    rf = scenario.route_files[0] if scenario.route_files else scenario.sumocfg
    if route is None:
        a, b = ego_elem.get("from"), ego_elem.get("to")
        if a and b and net.hasEdge(a) and net.hasEdge(b):
            path, _ = net.getShortestPath(net.getEdge(a), net.getEdge(b))
            if path is None:
                report.warn("route_not_connected", f"{rf}: the ego's trip has no path from edge "
                            f"'{a}' to edge '{b}' in {scenario.net_file}; check the connections "
                            f"in netedit (or the .con.xml) or choose other edges")
            return tuple(e.getID() for e in path) if path else ()
        return ()
    missing = [e for e in route if not net.hasEdge(e)]
    if missing:
        report.warn("route_not_connected", f"{rf}: the ego's route names edge '{missing[0]}', which "
                    f"{scenario.net_file} does not have; fix the route's edges")
        return route
    for a, b in zip(route, route[1:]):
        if net.getEdge(b) not in net.getEdge(a).getOutgoing():
            report.warn("route_not_connected", f"{rf}: the ego's route is not connected: no "
                        f"connection from edge '{a}' to edge '{b}' in {scenario.net_file}; add the "
                        f"connection (netedit: connection mode) or route it over other edges")
            break
    return route


def describe_maneuver(m) -> str:
    """One line saying what a :class:`~.maneuvers.ManeuverSpec` does and when it starts."""
    if m.kind == "braking":
        return (f"braking, starts at t = {m.trigger_time:g} s: to a standstill at {m.decel:g} m/s², "
                f"built up at a jerk of {m.jerk:g} m/s³")
    if m.kind == "failure_to_yield":
        held = "standing" if m.hold_speed == 0 else f"held at {m.hold_speed:g} m/s"
        return (f"failure_to_yield, {held} until the ego's time to arrival at it falls to "
                f"{m.trigger_tta:g} s, then driven on by SUMO")
    return (f"{m.kind}, starts when its time-to-collision with the ego falls to "
            f"{m.trigger_ttc:g} s; lateral offset {m.lateral_offset:g} m over {m.duration:g} s, "
            f"{m.profile} profile" + (f" (steepness {m.steepness:g})" if m.profile == "sigmoid" else ""))


def check_scenario(sumocfg, ego: str | None = None, overrides=()) -> Report:
    """The report of ``aif-sumo check`` (see the module docstring). Bad input that stops the
    scenario from loading at all raises UserError."""
    scenario = load_scenario(Path(sumocfg), ego)
    check_ego_marker(scenario)
    params = resolve_params(list(scenario.ego_overrides) + list(overrides))
    routes = _Routes(scenario)
    net = load_net(scenario.net_file)
    report = Report()
    add = report.lines.append

    add(f"scenario: {scenario.sumocfg} ({scenario.name}/{scenario.variant})")
    add(f"net:      {scenario.net_file}")
    sl = scenario.step_length
    dt = params.driver.dt
    add(f"time:     begin {scenario.begin:g} s, end "
        f"{f'{scenario.end:g} s' if scenario.end is not None else 'not set (the ego leaving ends the run)'}, "
        f"step-length {f'{sl:g} s' if sl is not None else f'not set (the plugin uses dt = {dt:g} s)'}"
        f", planning step dt {dt:g} s")
    _describe_ego(report, scenario, ego is not None, net, routes)
    _describe_parameters(report, params, list(scenario.ego_overrides) + list(overrides))
    _describe_vehicles(report, scenario, routes)
    _warn(report, scenario, dt, net, routes)
    _dry_run(report, scenario, ego, overrides)
    return report


def _describe_ego(report: Report, scenario: Scenario, chosen: bool, net, routes: _Routes) -> None:
    """The ego, how it was found (``chosen`` with ``--ego``, else its marker), its vType, size,
    departure and route (warning where the route is not connected)."""
    add = report.lines.append
    ego_path, ego_elem = routes.vehicles[scenario.ego_id]
    how = ("chosen with --ego" if chosen else
           f"marked with <param key=\"{EGO_KEY}\" value=\"{params_of(ego_elem).get(EGO_KEY)}\"/>")
    add("")
    add(f"ego: '{scenario.ego_id}' in {ego_path}, {how}")
    tid = ego_elem.get("type", "")
    vtype = routes.vtypes.get(tid, (None, None))[1]
    length = vtype.get("length", "5 (SUMO default)") if vtype is not None else "5 (SUMO default)"
    width = vtype.get("width", "1.8 (SUMO default)") if vtype is not None else "1.8 (SUMO default)"
    add(f"  vType '{tid or 'DEFAULT_VEHTYPE'}', length {length} m, width {width} m, depart "
        f"{ego_elem.get('depart', '0')} s, departPos {ego_elem.get('departPos', 'base')}, "
        f"departSpeed {ego_elem.get('departSpeed', '0')}")
    route = _check_route(report, scenario, net, ego_elem, routes)
    add(f"  route: {' '.join(route) if route else '(none resolved)'}")


def _describe_parameters(report: Report, params: Params, overrides) -> None:
    """Every resolved model parameter that differs from its default, with the last of the
    ``(name, value, source)`` overrides that set it."""
    add = report.lines.append
    source: dict[str, str] = {}
    for name, _, src in overrides:
        source[name] = src
    defaults = {n: v for n, _, v in describe_parameters(Params())}
    changed = [(n, v) for n, _, v in describe_parameters(params) if not _same(v, defaults[n])]
    add("")
    add("model parameters differing from the default:" if changed else
        "model parameters: all defaults")
    for name, value in changed:
        add(f"  {name} = {_fmt(value)} (default {_fmt(defaults[name])}; from {source.get(name, '?')})")


def _describe_vehicles(report: Report, scenario: Scenario, routes: _Routes) -> None:
    """The scripted manoeuvres, and the other vehicles with their junction-model parameters."""
    add = report.lines.append
    add("")
    specs = [(vid, spec) for vid, spec in scenario.maneuvers.items()]
    specs += [(f"vType '{tid}'", spec) for tid, spec in scenario.type_maneuvers.items()]
    add("scripted manoeuvres:" if specs else "scripted manoeuvres: none")
    for who, m in specs:
        add(f"  {who}: {describe_maneuver(m)}")
    add("")
    others = [(vid, e) for vid, (_, e) in routes.vehicles.items() if vid != scenario.ego_id]
    add("other vehicles (driven by SUMO):" if others else "other vehicles: none")
    for vid, elem in others:
        vt = routes.vtypes.get(elem.get("type", ""), (None, None))[1]
        jm = _junction_params(elem, vt)
        add(f"  {_describe_vehicle(vid, elem, routes)}")
        add(f"    junction model: {', '.join(jm) if jm else 'SUMO defaults (respects the right of way)'}")


def _warn(report: Report, scenario: Scenario, dt: float, net, routes: _Routes) -> None:
    """The warnings read from the files: the step length, the net's offset, missing widths."""
    sl = scenario.step_length
    if sl is not None:
        ratio = dt / sl
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6:
            report.warn("step_length", f"{scenario.sumocfg}: step-length {sl:g} s does not divide "
                        f"the planning step dt = {dt:g} s; set <step-length value=\"{dt:g}\"/> or "
                        f"an integer fraction of it (0.1, 0.05)")
    if scenario.end is None:
        report.warn("no_end", f"{scenario.sumocfg}: no <end>: a run lasts until the ego leaves, up "
                    f"to {DEFAULT_END:g} s of simulated time, and run refuses more than "
                    f"{MAX_SIM_TIME:g} s unless given --max-sim-time; set <end value=\"...\"/> "
                    f"in <time>")
    elif sim_duration(scenario) > MAX_SIM_TIME:
        report.warn("long_sim_time", f"{scenario.sumocfg}: the scenario lasts "
                    f"{sim_duration(scenario):g} s of simulated time, more than the "
                    f"{MAX_SIM_TIME:g} s run allows unless given --max-sim-time")
    ox, oy = net.getLocationOffset()
    if abs(ox) > 1e-9 or abs(oy) > 1e-9:
        report.warn("net_offset", f"{scenario.net_file}: built without --offset.disable-"
                    f"normalization: its coordinates are shifted by netOffset ({ox:g}, {oy:g}) m "
                    f"from the ones in its plain XML; rebuild it with netconvert "
                    f"--offset.disable-normalization (netedit: Processing > Options)")
    seen_types = set()
    for vid, (path, elem) in routes.vehicles.items():
        tid = elem.get("type", "")
        if tid in seen_types:
            continue
        seen_types.add(tid)
        vt = routes.vtypes.get(tid, (None, None))[1]
        if vt is None:
            if not tid:
                report.warn("no_width", f"{path}: vehicle '{vid}' has no type, so SUMO's "
                            f"DEFAULT_VEHTYPE with its default width gives its footprint; define a "
                            f"<vType> with length and width and set type=")
            continue
        if vt.get("width") is None:
            report.warn("no_width", f"{routes.vtypes[tid][0]}: vType '{tid}' has no width, so SUMO "
                        f"uses its vClass default for the footprints the collision check and the "
                        f"driver use; set width=\"...\" (m) on it")


def _dry_run(report: Report, scenario: Scenario, ego: str | None, overrides) -> None:
    """The dry run: SUMO loads the scenario, the ego departs, and whether it meets anyone (an
    error if it does not run, a warning if it meets no one)."""
    add = report.lines.append
    with tempfile.TemporaryDirectory(prefix="aif-check-") as tmp:
        try:
            # the aif-sumo program only prints after its dry run: the kernel may confine it too
            result = run_scenario(scenario.sumocfg, tmp, seed=0, ego=ego, controller="sumo",
                                  overrides=overrides, max_sim_time=MAX_TIME, confine=is_program())
        except (UserError, SimulationError) as exc:
            report.errors.append(f"the scenario does not run (dry run with SUMO driving the ego): "
                                 f"{' '.join(str(exc).split())}")
            return
    s = result.summary
    gap = s.get("min_distance")
    add("")
    add(f"dry run with SUMO's driver in the ego's seat: {s['outcome']}, ended by {s['end_reason']} "
        f"at t = {s['end_time']:.1f} s, closest footprint gap "
        f"{f'{gap:.2f} m' if gap is not None else '-'}")
    meets = s.get("first_conflict_time") is not None or (gap is not None and gap < MEET_GAP)
    if not meets:
        report.warn("never_meets", f"the ego never meets another vehicle: with SUMO driving it, no "
                    f"other vehicle comes within {MEET_GAP:g} m or on a conflict course"
                    + (f" (closest {gap:.1f} m)" if gap is not None else " (none is in the simulation)")
                    + "; check the other vehicles' depart times, departPos and routes")


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b
