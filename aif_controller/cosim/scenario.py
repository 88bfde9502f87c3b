"""Reading a scenario before SUMO starts: the .sumocfg, its net and route files, the ego, its
``aif.*`` params and the scripted manoeuvres of other vehicles.

The files are read as SUMO reads them, includes expanded, and checked against what a scenario
may not do (:mod:`.inputs`: the option allow-list, file-naming attributes, device params);
SUMO is later handed that checked copy.

Everything a user can get wrong in these files is found here and reported as one
:class:`~aif_controller.errors.UserError` line naming the file (and line) and the fix, so that
SUMO is only started on input that loads.

The ego is the ``<vehicle>`` (or ``<trip>``) carrying ``<param key="aif.controller" .../>``, or
the id given with ``--ego``. Its model parameters are the ``aif.<name>`` params of its ``<vType>``,
then of the vehicle itself (the vehicle wins); ``aif.controller`` and ``aif.maneuver*`` are not
model parameters.
"""
from __future__ import annotations

import hashlib
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import UserError, closest
from .inputs import (GUI_OPTIONS, XmlInput, check_gui_settings, check_no_files,  # noqa: F401
                     check_sumo_options, parse_bytes, read_bytes, read_input)
from .maneuvers import ManeuverSpec, is_maneuver_key, parse_maneuver
from .sumo_xml import DEMAND_TAGS, ONE_VEHICLE_TAGS, local_tag, params_of

EGO_KEY = "aif.controller"
MAX_STEP_LENGTH = 1.0  # s: the planning step is at most 1 s (DriverParams RANGES["dt"])
MAX_TIME = 1e7  # s of simulated time (115 days): begin and end beyond this are typos
DEFAULT_END = 3600.0  # s of simulated time after begin when the sumocfg sets no end
#: s of simulated time a run may last unless asked for more (``run --max-sim-time``): the longest
#: shipped scenario lasts 60 s; a scenario without end would run to DEFAULT_END
MAX_SIM_TIME = 600.0
SUMO_DEFAULT_STEP_LENGTH = 1.0
MARK_EGO_HINT = ('mark the ego with <param key="aif.controller" value="active_inference"/> '
                 'inside its <vehicle>, or pass --ego ID')


@dataclass(frozen=True)
class Scenario:
    """What the runner needs to know about a scenario before starting SUMO."""

    sumocfg: Path
    name: str  # the sumocfg's directory name, e.g. "lateral_incursion"
    variant: str  # the sumocfg's stem, e.g. "noncompliant"
    net_file: Path
    route_files: tuple[Path, ...]
    step_length: float | None  # None: not set in the sumocfg
    begin: float
    end: float | None  # None: not set in the sumocfg
    ego_id: str
    ego_depart: float | None  # None: not a fixed time ("triggered", ...)
    ego_overrides: tuple[tuple[str, str, str], ...]  # (name, value, source) for resolve_params
    maneuvers: dict[str, ManeuverSpec] = field(default_factory=dict)  # by vehicle or flow id
    ego_arrival_pos: float | None = None  # its arrivalPos (m); None: the end of its last edge
    type_maneuvers: dict[str, ManeuverSpec] = field(default_factory=dict)  # by vType id
    vehicle_types: dict[str, str] = field(default_factory=dict)  # vehicle / flow id -> vType id
    config_options: frozenset[str] = frozenset()  # option names set in the sumocfg
    net_boundary: tuple[float, float, float, float] = (-math.inf, -math.inf, math.inf, math.inf)
    vehicle_files: dict[str, Path] = field(default_factory=dict)  # vehicle / flow id -> its file
    ego_departure: dict[str, str] = field(default_factory=dict)  # the ego's depart* attributes
    ego_controller: str | None = None  # its aif.controller value, unchecked; None: none
    # what SUMO is handed (cosim/inputs.py): the sumocfg's options, the route and additional files
    # as read (includes expanded) and the hash of the net's bytes
    options: dict[str, str] = field(default_factory=dict)
    inputs: tuple[XmlInput, ...] = ()
    net_sha256: str = ""

    def file_of(self, vehicle_id: str) -> Path:
        """The file defining a vehicle in the simulation (or its flow); the first route file (or
        the sumocfg) for one it does not know."""
        for key in (vehicle_id, vehicle_id.rpartition(".")[0]):
            if key in self.vehicle_files:
                return self.vehicle_files[key]
        return self.route_files[0] if self.route_files else self.sumocfg

    def maneuver_for(self, vehicle_id: str, type_id: str = "") -> ManeuverSpec | None:
        """The manoeuvre of a vehicle in the simulation (flow vehicles are ``<flow id>.<n>``)."""
        if vehicle_id in self.maneuvers:
            return self.maneuvers[vehicle_id]
        flow_id = vehicle_id.rpartition(".")[0]
        if flow_id and flow_id in self.maneuvers:
            return self.maneuvers[flow_id]
        return self.type_maneuvers.get(type_id)


def parse_xml(path: Path, what: str) -> ET.Element:
    """The root element of an XML file (gzipped if it ends in ``.gz``), or a UserError naming the
    file and line."""
    return parse_bytes(read_bytes(path, what), path, what)


def _config_options(root: ET.Element) -> dict[str, str]:
    """Option name -> value of a sumocfg (sections do not matter to SUMO, so they don't here).

    Names as written: SUMO also reads its synonyms and one-letter forms from a sumocfg, and
    :func:`~.inputs.check_sumo_options` refuses them."""
    out = {}
    for elem in root.iter():
        if elem is root:
            continue
        value = elem.get("value")
        if value is not None:
            out[local_tag(elem.tag)] = value
    return out


def _time(text: str | None, what: str, cfg: Path) -> float | None:
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        raise UserError(f"{cfg}: option {what} expects seconds, got '{text}'") from None
    return value


def _file_list(text: str, cfg: Path) -> list[Path]:
    return [(cfg.parent / part.strip()) for part in text.split(",") if part.strip()]


def _read_net(path: Path):
    """Parse the net with sumolib; its boundary (xmin, ymin, xmax, ymax) and the sha256 of its
    bytes."""
    from xml.sax import SAXParseException

    from ..model.road import load_net  # the one reader of the net (cached for the model's Road)

    try:
        found = path.is_file()
    except OSError:
        found = True  # read_bytes names the reason
    if not found:
        raise UserError(f"{path}: net file not found (named by net-file in the sumocfg)")
    digest = hashlib.sha256(read_bytes(path, "net file")).hexdigest()
    try:
        net = load_net(path)
    except SAXParseException as exc:
        raise UserError(f"{path}:{exc.getLineNumber()}: malformed XML in the net file: "
                        f"{exc.getMessage()}") from None
    except Exception as exc:  # sumolib raises plain errors on nets it cannot make sense of
        raise UserError(f"{path}: not a readable SUMO net ({type(exc).__name__}: {exc}); "
                        f"rebuild it with netconvert") from None
    if not net.getEdges():
        raise UserError(f"{path}: the net has no edges; is this a .net.xml built by netconvert?")
    xmin, ymin, xmax, ymax = net.getBoundary()
    return (float(xmin), float(ymin), float(xmax), float(ymax)), digest


def load_road(net_file):
    """The driver model's :class:`~aif_controller.model.road.Road` of a scenario's net file
    (read by :func:`load_scenario` before); a net without a lane for passenger cars is bad input."""
    from ..model.road import Road

    try:
        return Road.from_net_file(net_file)
    except ValueError as exc:
        raise UserError(f"{exc}; the ego needs a network with lanes for passenger cars") from None


def sim_duration(scenario: Scenario) -> float:
    """The simulated time (s) a run of ``scenario`` may last: end - begin, or DEFAULT_END."""
    return (scenario.end if scenario.end is not None else scenario.begin + DEFAULT_END) - scenario.begin


def check_sim_time(scenario: Scenario, max_sim_time: float | None = None) -> None:
    """UserError if a run of ``scenario`` may last more simulated time than ``max_sim_time`` (s;
    None: :data:`MAX_SIM_TIME`)."""
    limit = MAX_SIM_TIME if max_sim_time is None else float(max_sim_time)
    if not (math.isfinite(limit) and 0 < limit <= MAX_TIME):
        raise UserError(f"--max-sim-time {max_sim_time:g}: must be in (0, {MAX_TIME:g}] s")
    duration = sim_duration(scenario)
    if duration > limit + 1e-9:
        why = (f"sets no <end>, so a run lasts up to {duration:g} s of simulated time unless the "
               f"ego leaves" if scenario.end is None else
               f"lasts {duration:g} s of simulated time (begin {scenario.begin:g} s, end "
               f"{scenario.end:g} s)")
        raise UserError(f"{scenario.sumocfg}: the scenario {why}, more than the {limit:g} s a run "
                        f"may simulate; set <end value=\"...\"/> in the configuration, or ask for "
                        f"more with --max-sim-time {duration:g}")


def load_scenario(sumocfg, ego: str | None = None,
                  allow_options: frozenset[str] = frozenset(),
                  max_sim_time: float | None = math.inf) -> Scenario:
    """Read and check a scenario; see the module docstring. Raises UserError.

    ``allow_options``: sumocfg options that :func:`check_sumo_options` lets pass (a GUI run's).
    The ego's ``aif.controller`` value comes back unchecked in ``Scenario.ego_controller``: the
    registry of controllers is the caller's (:func:`~.controllers.check_ego_marker`).
    ``max_sim_time``: see :func:`check_sim_time`; the default, ``math.inf``, checks no bound
    (``check`` warns instead, ``plot`` only reads the net): ``run_scenario`` passes its own.
    """
    cfg = Path(sumocfg)
    config = _read_config(cfg, allow_options)
    if "gui-settings-file" in config.options and "gui-settings-file" in allow_options:
        for settings in _file_list(config.options["gui-settings-file"], cfg):
            check_gui_settings(settings)
    boundary, net_sha256 = _read_net(config.net_file)
    demand = _read_demand(config.route_files, config.additional)
    ego_id = _find_ego(ego, demand, config.route_files + config.additional)
    ego_path, ego_elem = demand.vehicles[ego_id]
    depart_text = ego_elem.get("depart", "0")
    try:
        ego_depart = float(depart_text)
    except ValueError:
        ego_depart = None
    end = config.end
    if ego_depart is not None and end is not None and ego_depart > end:
        raise UserError(f"{ego_path}: the ego '{ego_id}' departs at {ego_depart:g} s, after the "
                        f"end of the simulation ({end:g} s in {cfg}); it would never depart")
    ego_arrival_pos = _arrival_pos(ego_elem.get("arrivalPos"), f"{ego_path}: the ego '{ego_id}'")
    maneuvers, type_maneuvers, vehicle_types = _maneuvers(demand, ego_id)
    scenario = Scenario(
        sumocfg=cfg, name=cfg.resolve().parent.name, variant=cfg.stem, net_file=config.net_file,
        route_files=tuple(config.route_files), step_length=config.step_length,
        begin=config.begin, end=end, ego_id=ego_id, ego_depart=ego_depart,
        ego_arrival_pos=ego_arrival_pos, ego_overrides=tuple(_ego_overrides(demand, ego_id)),
        maneuvers=maneuvers, type_maneuvers=type_maneuvers, vehicle_types=vehicle_types,
        config_options=frozenset(config.options), net_boundary=boundary, options=config.options,
        inputs=demand.inputs, net_sha256=net_sha256,
        vehicle_files={vid: path for vid, (path, _) in {**demand.flows, **demand.vehicles}.items()},
        ego_departure={k: v for k, v in ego_elem.attrib.items() if k.startswith("depart")},
        ego_controller=params_of(ego_elem).get(EGO_KEY),
    )
    if max_sim_time != math.inf:
        check_sim_time(scenario, max_sim_time)
    return scenario


@dataclass(frozen=True)
class _Config:
    """What :func:`load_scenario` takes from the sumocfg itself."""

    options: dict[str, str]
    net_file: Path
    route_files: list[Path]
    additional: list[Path]
    step_length: float | None
    begin: float
    end: float | None


def _read_config(cfg: Path, allow_options: frozenset[str]) -> _Config:
    """The sumocfg's options, input files and times, checked."""
    root = parse_xml(cfg, "SUMO configuration")
    if local_tag(root.tag) != "configuration":
        raise UserError(f"{cfg}: not a SUMO configuration (root element <{local_tag(root.tag)}>, "
                        f"expected <configuration>)")
    options = _config_options(root)
    check_sumo_options(options, cfg, allow_options)
    if "net-file" not in options:
        raise UserError(f"{cfg}: no <net-file value=...> in the configuration")
    net_files = _file_list(options["net-file"], cfg)
    if len(net_files) != 1:
        raise UserError(f"{cfg}: <net-file value=\"{options['net-file']}\"> must name one net file")
    route_files = _file_list(options.get("route-files", ""), cfg)
    additional = _file_list(options.get("additional-files", ""), cfg)
    if not route_files and not additional:
        raise UserError(f"{cfg}: no <route-files value=...> in the configuration")
    step_length = _time(options.get("step-length"), "step-length", cfg)
    if step_length is not None and not 0 < step_length <= MAX_STEP_LENGTH:
        raise UserError(f"{cfg}: step-length must be in (0, {MAX_STEP_LENGTH:g}] s, got "
                        f"{step_length:g}")
    begin = _time(options.get("begin"), "begin", cfg) or 0.0
    end = _time(options.get("end"), "end", cfg)
    if end is not None and end < 0:  # SUMO's -1: no end
        end = None
    if not 0 <= begin <= MAX_TIME or (end is not None and not begin < end <= MAX_TIME):
        raise UserError(f"{cfg}: begin {begin:g} s and end {end if end is not None else 'none'}: "
                        f"need 0 <= begin < end <= {MAX_TIME:g} s (simulated time)")
    return _Config(options, net_files[0], route_files, additional, step_length, begin, end)


@dataclass(frozen=True)
class _Demand:
    """The vTypes (id -> (file, params)), vehicles and trips, and flows (id -> (file, element))
    of a scenario's route and additional files."""

    vtypes: dict[str, tuple[Path, dict[str, str]]]
    vehicles: dict[str, tuple[Path, ET.Element]]
    flows: dict[str, tuple[Path, ET.Element]]
    inputs: tuple[XmlInput, ...]  # the files as SUMO reads them, includes expanded


def _read_demand(route_files: list[Path], additional: list[Path]) -> _Demand:
    """Every vType, vehicle, trip and flow, with their ids unique and their vTypes' sizes
    positive."""
    inputs = []
    for path in route_files + additional:
        inp = read_input(path, "route file" if path in route_files else "additional file")
        check_no_files(inp)
        inputs.append(inp)
    demand = _Demand({}, {}, {}, tuple(inputs))
    vtypes, vehicles, flows = demand.vtypes, demand.vehicles, demand.flows
    bad_sizes: list[tuple[Path, str, str, str]] = []  # (file, vType id, attribute, value)
    for inp in inputs:
        for elem, path in inp.iter():
            tag = local_tag(elem.tag)
            if tag == "vType" and elem.get("id"):
                vtypes[elem.get("id")] = (path, params_of(elem))
                bad_sizes += [(path, elem.get("id"), *bad) for bad in _bad_sizes(elem)]
            elif tag in DEMAND_TAGS and elem.get("id"):
                vid = elem.get("id")
                table = vehicles if tag in ONE_VEHICLE_TAGS else flows
                first = vehicles.get(vid) or flows.get(vid)
                if first is not None:
                    where = "" if first[0] == path else f" in {first[0]}"
                    raise UserError(f"{path}: duplicate id '{vid}': a <{tag}> here and a "
                                    f"<{local_tag(first[1].tag)}> before it{where}; give every "
                                    f"vehicle, trip and flow its own id")
                table[vid] = (path, elem)
    if bad_sizes:
        path, tid, attr, text = bad_sizes[0]
        users = [vid for vid, (_, elem) in {**vehicles, **flows}.items() if elem.get("type") == tid]
        used = f" (used by {', '.join(repr(u) for u in users[:3])})" if users else ""
        raise UserError(f"{path}: vType '{tid}'{used} has {attr} '{text}'; a vehicle's {attr} must "
                        f"be a finite positive number of metres: set {attr}=\"...\" on the vType")
    return demand


def _find_ego(ego: str | None, demand: _Demand, files: list[Path]) -> str:
    """The ego's id: ``--ego``'s, else the one vehicle or trip carrying ``aif.controller``."""
    vehicles, flows = demand.vehicles, demand.flows
    marked = [vid for vid, (_, elem) in vehicles.items() if EGO_KEY in params_of(elem)]
    if ego is not None:
        if ego not in vehicles:
            where = ", ".join(str(p) for p in files)
            raise UserError(f"--ego {ego}: no <vehicle> or <trip> with that id in {where}; "
                            f"{_ego_candidates(ego, list(vehicles), marked)}")
        return ego
    names = ", ".join(str(p) for p in files)
    if not marked:
        marked_flows = [fid for fid, (_, elem) in flows.items() if EGO_KEY in params_of(elem)]
        if marked_flows:
            raise UserError(f"{flows[marked_flows[0]][0]}: flow '{marked_flows[0]}' carries "
                            f"{EGO_KEY}; the ego must be a single <vehicle> or <trip>")
        raise UserError(f"{names}: no ego vehicle; {MARK_EGO_HINT}")
    if len(marked) > 1:
        raise UserError(f"{names}: {len(marked)} vehicles carry {EGO_KEY} "
                        f"({', '.join(marked)}); mark exactly one, or choose one with --ego ID")
    return marked[0]


#: how many vehicle ids an unknown ``--ego`` lists when none is marked
EGO_IDS_SHOWN = 8


def _ego_candidates(ego: str, vehicles: list[str], marked: list[str]) -> str:
    """What an unknown ``--ego`` could have meant: the vehicles marked with ``aif.controller``,
    else the first vehicle ids in file order with their count; and the closest id to the one
    given (``vehicles`` in file order)."""
    close = closest(ego, vehicles)
    hint = f"did you mean '{close}'? " if close else ""
    if marked:
        return hint + f"marked with {EGO_KEY}: {', '.join(map(repr, marked))}"
    if not vehicles:
        return hint + "the route files have no <vehicle> or <trip>"
    shown = ", ".join(map(repr, vehicles[:EGO_IDS_SHOWN]))
    more = f", ... ({len(vehicles)} in all)" if len(vehicles) > EGO_IDS_SHOWN else ""
    return hint + f"none is marked with {EGO_KEY}; vehicles in file order: {shown}{more}"


def _ego_overrides(demand: _Demand, ego_id: str) -> list[tuple[str, str, str]]:
    """The ego's model parameters as ``(name, value, source)``: its vType's ``aif.*`` params,
    then its own (the vehicle's come later, so they win in ``resolve_params``)."""
    ego_path, ego_elem = demand.vehicles[ego_id]
    overrides: list[tuple[str, str, str]] = []
    type_id = ego_elem.get("type", "")
    layers = []
    if type_id in demand.vtypes:
        layers.append((demand.vtypes[type_id][0], f"vType '{type_id}'", demand.vtypes[type_id][1]))
    layers.append((ego_path, f"vehicle '{ego_id}'", params_of(ego_elem)))
    for path, owner, params in layers:
        for key, value in params.items():
            if not key.startswith("aif.") or key == EGO_KEY or is_maneuver_key(key):
                continue
            overrides.append((key[len("aif."):], value, f"{path}: {owner} param '{key}'"))
    return overrides


def _maneuvers(demand: _Demand, ego_id: str):
    """The scripted manoeuvres: ``(by vehicle or flow id, by vType id, vehicle or flow id ->
    its vType id)``; a vehicle's ``aif.maneuver*`` params complete its vType's."""
    type_maneuvers: dict[str, ManeuverSpec] = {}
    type_maneuver_params: dict[str, dict[str, str]] = {}
    for tid, (path, params) in demand.vtypes.items():
        mparams = {k: v for k, v in params.items() if is_maneuver_key(k)}
        if mparams:
            type_maneuver_params[tid] = mparams
            # a vType may leave aif.maneuver to its vehicles: only the merged params must name it
            spec = parse_maneuver(mparams, f"{path}: vType '{tid}'", partial=True)
            if spec is not None:
                type_maneuvers[tid] = spec
    maneuvers: dict[str, ManeuverSpec] = {}
    vehicle_types: dict[str, str] = {}
    for kind, table in (("vehicle", demand.vehicles), ("flow", demand.flows)):
        for vid, (path, elem) in table.items():
            tid = elem.get("type", "")
            vehicle_types[vid] = tid
            own = {k: v for k, v in params_of(elem).items() if is_maneuver_key(k)}
            if not own:
                continue
            merged = {**type_maneuver_params.get(tid, {}), **own}
            spec = parse_maneuver(merged, f"{path}: {kind} '{vid}'")
            if spec is not None:
                if vid == ego_id:
                    raise UserError(f"{path}: the ego '{ego_id}' carries {own and next(iter(own))}; "
                                    f"a scripted manoeuvre is for other vehicles")
                maneuvers[vid] = spec
    for tid, mparams in type_maneuver_params.items():
        completed = any(vehicle_types.get(vid) == tid for vid in maneuvers)
        if tid not in type_maneuvers and not completed:
            parse_maneuver(mparams, f"{demand.vtypes[tid][0]}: vType '{tid}'")  # raises: keys, no kind
    return maneuvers, type_maneuvers, vehicle_types


def _bad_sizes(vtype: ET.Element) -> list[tuple[str, str]]:
    """The ``length`` and ``width`` attributes of a vType that are numbers but not finite and
    positive, as (attribute, value); SUMO itself names a value that is no number."""
    out = []
    for attr in ("length", "width"):
        text = vtype.get(attr)
        if text is None:
            continue
        try:
            value = float(text)
        except ValueError:
            continue
        if not (math.isfinite(value) and value > 0):
            out.append((attr, text))
    return out


def _arrival_pos(text: str | None, owner: str) -> float | None:
    """The ego's ``arrivalPos`` as the runner honours it (``docs/scenarios.md``): a position on
    its last edge (m, negative from its end), or None for the end of the edge: SUMO's default,
    ``max``, and the random choices (``random``, ``random_free``), which only SUMO's own
    insertion would draw."""
    if text is None or text.strip() in ("", "max", "random", "random_free"):
        return None
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise UserError(f"{owner} has arrivalPos '{text}'; use a position on its last edge in m "
                        f"(negative: from its end), 'max' or 'random'")
    return value
