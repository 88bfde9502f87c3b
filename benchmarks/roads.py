"""Roads benchmark: the active inference ego on nets nobody tuned it for (``docs/roads.md``).

Builds its nets with SUMO's own tools, fills them with SUMO traffic from ``randomTrips.py``,
puts the ego on a random route and runs it N seeds per net through ``aif-sumo run`` (one process
per run: libsumo runs one simulation per process). Nets:

- ``grid``: netgenerate 4 x 4 grid, 150 m blocks, two lanes per direction, 80 m arms at the
  border, traffic lights guessed (``--tls.guess``) at the crossings;
- ``spider``: netgenerate spider web, 6 arms, 3 rings 100 m apart, one lane: priority
  junctions on the rings, a traffic light at the centre;
- ``random``: netgenerate random net (60 iterations, 100-250 m edges, one or two lanes at
  random), priority junctions, traffic lights and dead ends;
- ``highway``: netconvert from plain XML: a two-lane motorway (27.78 m/s) on a 500 m-radius curve,
  a one-lane on-ramp (16.67 m/s) merging through a 250 m acceleration lane that ends in a
  zipper merge;
- ``kinked``: netconvert from plain XML drawn as OpenStreetMap draws roads: every edge a
  polyline of 50-150 m segments turning by 10-25 degrees at each shape point, one or two lanes,
  two priority junctions and a signalised one;
- ``berlin``, ``a10``, ``ingolstadt``: OpenStreetMap imports from SUMO's wheel
  (``tools/game/``), rewritten by netconvert at run time (``OSM_NETS``): a district of
  Berlin cut to a 1.2 km x 1.0 km box, the A10 motorway at Koenigs Wusterhausen with its ramps
  and town roads, a crossing in Ingolstadt.

Per run it reports: collisions, split into ego at fault (the other vehicle's centre ahead of the
ego's front bumper, or the ego entered the junction against its rule) and hit by others; red
lights run and junctions entered against a stop, give-way or blocked-exit rule; ego stuck (below
1 m/s for more than 10 s with the trace's other vehicle not within 20 m ahead and no red or
yellow light); off-road time; mean speed against mean v_des; the ego's largest lateral
acceleration, from its heading's rate in the trace, and the runs beyond a tyre's grip
(``TYRE_GRIP``); standstills of over 15 s with no rule to wait for, and in junctions; time
outside its route's lanes; whether the ego reached its route's end, among all runs and among
those whose route fits; real-time factor. Against human drivers (``docs/roads.md``, Human
anchors): the free-flow speed over the speed limit on straight and curved stretches, the time
gap in steady following, the longitudinal acceleration's percentiles, and the post-encroachment
time of the ego's junction crossings with the trace's other vehicle. The emotion's label
stability (``docs/emotion.md``, Label stability): the median over runs of the label's changes
per simulated minute, and the commonest label of the steps the ego stands at a red light.

The ego's route is one a driver can finish within ``--duration``: the first of 20 random trips
whose expected driving time, twice its free-flow time (every edge at its speed limit) plus 30 s
per traffic light on it, is at most the duration; if none is, the quickest of them
(``docs/roads.md``, Traffic and the ego).

    python benchmarks/roads.py [--nets grid,...,ingolstadt] [--seeds 10] [--duration 60]
                               [--warmup 20] [--period S] [--jobs 2] [--out DIR] [--resume]
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from aif_controller.experiments.findings import label_changes  # noqa: E402
from aif_controller.model.kinematics import EGO_LIMITS  # noqa: E402
from aif_controller.model.road import Road  # noqa: E402

#: nets taken from SUMO's wheel (``tools/game/``), OpenStreetMap imports: net -> (the file under
#: tools/game, the netconvert options that cut it), docs/roads.md, Nets. Ingolstadt's is kept
#: whole: without its footways and cycle paths its signal programs no longer fit its junctions
PASSENGER_ONLY = ["--keep-edges.by-vclass", "passenger", "--remove-edges.isolated"]
OSM_NETS = {
    "berlin": ("DRT/osm.net.xml", [*PASSENGER_ONLY, "--keep-edges.in-boundary", "1000,400,2200,1400"]),
    "a10": ("A10KW/osm.net.xml", PASSENGER_ONLY),
    "ingolstadt": ("fkk_in/ingolstadt.net.xml.gz", []),
}
NETS = ("grid", "spider", "random", "highway", "kinked", *OSM_NETS)
EGO_LENGTH, EGO_WIDTH = 4.2, 1.72
STEP_LENGTH = 0.1
#: stuck: slower than this (m/s) for longer than STUCK_TIME (s) with no vehicle within AHEAD (m)
STUCK_SPEED, STUCK_TIME, AHEAD = 1.0, 10.0, 20.0
#: the ego's route is at least this long in a straight line between its ends (m)
EGO_MIN_DISTANCE = {"grid": 300.0, "spider": 300.0, "random": 300.0, "highway": 600.0,
                    "kinked": 400.0, "berlin": 400.0, "a10": 600.0, "ingolstadt": 200.0}
#: SUMO traffic: one vehicle every PERIOD s (``--period``), or by default every DEFAULT_PERIOD s,
#: on an OpenStreetMap net at least INSERTION_DENSITY vehicles per hour per km of passenger lane
#: (docs/roads.md, Traffic and the ego)
DEFAULT_PERIOD, INSERTION_DENSITY = 4.0, 50.0
#: lateral acceleration (m/s^2) beyond a tyre's grip on dry asphalt (about 0.8 g, the model's
#: ``EGO_LIMITS.lateral_accel``): a run whose ego turns harder than this did what no car can
TYRE_GRIP = EGO_LIMITS.lateral_accel
#: a run counts as beyond the grip above TYRE_GRIP * (1 + GRIP_TOLERANCE): a turn at the grip's
#: limit through a whole planning step measures 8 m/s^2 give or take the last bits of a float
GRIP_TOLERANCE = 1e-6
#: a standstill: slower than STAND_SPEED (m/s); counted when it lasts longer than STAND_TIME (s)
#: with no rule telling the ego to wait and no vehicle within AHEAD m ahead (docs/roads.md)
STAND_SPEED, STAND_TIME = 0.1, 15.0
#: free flow: no leader within FREE_GAP m nor FREE_HEADWAY s ahead, no rule, and the ego at
#: least JUNCTION_CLEAR m from either end of its lane; curved where its lane turns by at least
#: CURVE_TURN degrees within CURVE_WINDOW m either side of the ego (docs/roads.md, Human anchors)
FREE_GAP, FREE_HEADWAY, JUNCTION_CLEAR = 50.0, 4.0, 50.0
CURVE_TURN, CURVE_WINDOW = 5.0, 25.0
#: the trace's other vehicle leads when its centre is ahead, within LANE_BAND m of the ego's
#: heading line and heading within LEADER_HEADING degrees of the ego's
LANE_BAND, LEADER_HEADING = 1.6, 45.0
#: steady following of SUMO's leader (the trace's leader_id, leader_gap): within FREE_HEADWAY s,
#: the same leader as at the row before, the ego faster than FOLLOW_SPEED m/s, its acceleration
#: within FOLLOW_ACCEL m/s^2 and its speed within FOLLOW_DV m/s of the leader's
FOLLOW_SPEED, FOLLOW_ACCEL, FOLLOW_DV = 5.0, 0.5, 1.0
#: post-encroachment time: the other vehicle's path within PET_WINDOW s of the ego's passage
#: through a junction, crossing the ego's at CROSSING_ANGLE degrees or more; SUMO's default
#: passenger car is OTHER_LENGTH m long
PET_WINDOW, CROSSING_ANGLE, OTHER_LENGTH = 10.0, 20.0, 5.0
#: the ego's route is drawn from this many random trips: the first that fits the duration
EGO_CANDIDATES = 20
#: a route fits the duration when ROUTE_SLOWDOWN times its free-flow time (each edge at its
#: speed limit) plus TLS_WAIT per traffic light on it is at most the duration (docs/roads.md)
ROUTE_SLOWDOWN, TLS_WAIT = 2.0, 30.0

NETGENERATE = {
    "grid": ["--grid", "--grid.number", "4", "--grid.length", "150", "--grid.attach-length", "80",
             "--default.lanenumber", "2"],
    "spider": ["--spider", "--spider.arm-number", "6", "--spider.circle-number", "3",
               "--spider.space-radius", "100", "--default.lanenumber", "1"],
    "random": ["--rand", "--rand.iterations", "60", "--rand.bidi-probability", "1",
               "--rand.random-lanenumber", "true", "--default.lanenumber", "2",
               "--rand.max-distance", "250", "--rand.min-distance", "100",
               "--rand.min-angle", "45"],
}
COMMON = ["--default.speed", "13.89", "--tls.guess", "true", "--no-turnarounds", "true",
          "--seed", "1"]


def _arc(radius: float, degrees: float, n: int = 15) -> list[tuple[float, float]]:
    """Points of the motorway curve, ending at (0, 0) heading east, centre at (0, radius)."""
    phis = np.linspace(math.radians(degrees), 0.0, n)
    return [(-radius * math.sin(p), radius * (1 - math.cos(p))) for p in phis]


def highway_xml() -> tuple[str, str, str]:
    arc = _arc(500.0, 70.0)
    shape = " ".join(f"{x:.2f},{y:.2f}" for x, y in arc)
    sx, sy = arc[0]
    nodes = f"""<nodes>
  <node id="start" x="{sx:.2f}" y="{sy:.2f}"/>
  <node id="ramp_start" x="-300" y="-60"/>
  <node id="merge" x="0" y="0" type="priority"/>
  <node id="drop" x="250" y="0" type="zipper"/>
  <node id="end" x="1200" y="0"/>
</nodes>"""
    edges = f"""<edges>
  <edge id="main" from="start" to="merge" numLanes="2" speed="27.78" priority="3" shape="{shape}"/>
  <edge id="ramp" from="ramp_start" to="merge" numLanes="1" speed="16.67" priority="1"/>
  <edge id="accel" from="merge" to="drop" numLanes="3" speed="27.78" priority="3"/>
  <edge id="out" from="drop" to="end" numLanes="2" speed="27.78" priority="3"/>
</edges>"""
    connections = """<connections>
  <connection from="main" to="accel" fromLane="0" toLane="1"/>
  <connection from="main" to="accel" fromLane="1" toLane="2"/>
  <connection from="ramp" to="accel" fromLane="0" toLane="0"/>
  <connection from="accel" to="out" fromLane="0" toLane="0"/>
  <connection from="accel" to="out" fromLane="1" toLane="0"/>
  <connection from="accel" to="out" fromLane="2" toLane="1"/>
</connections>"""
    return nodes, edges, connections


#: the kinked net: segments KINK_SEGMENT m long between vertices turning by KINK_TURN degrees,
#: alternately left and right (docs/roads.md, Nets)
KINK_SEGMENT, KINK_TURN = (50.0, 150.0), (10.0, 25.0)


def _kinked(start: tuple[float, float], heading: float, n: int, rng) -> tuple[list, float]:
    """A polyline of ``n`` segments from ``start`` (m) leaving at ``heading`` (degrees, from east
    counter-clockwise), turning at each inner vertex by KINK_TURN degrees, alternately to the
    left and to the right; the points and the heading (degrees) it ends with."""
    pts = [start]
    sign = 1.0 if rng.random() < 0.5 else -1.0
    for k in range(n):
        if k:
            heading += sign * rng.uniform(*KINK_TURN)
            sign = -sign
        length = rng.uniform(*KINK_SEGMENT)
        x, y = pts[-1]
        pts.append((x + length * math.cos(math.radians(heading)),
                    y + length * math.sin(math.radians(heading))))
    return pts, heading


def kinked_xml() -> tuple[str, str]:
    """Nodes and edges of the kinked net: a main road west to east through two priority
    junctions (``j1``, ``j3``, the main road having priority) and a signalised one (``j2``), one
    lane per direction and two between j1 and j3, side arms of one lane; every edge a polyline
    of kinks (KINK_SEGMENT, KINK_TURN), both directions along the same centre line."""
    rng = np.random.default_rng(7)
    nodes = {"w": (0.0, 0.0)}
    paths = []  # (from, to, points, lanes, priority)
    heading, here = 0.0, "w"
    junction_heading = {}
    for name, n, lanes in (("j1", 3, 1), ("j2", 3, 2), ("j3", 3, 2), ("e", 3, 1)):
        pts, heading = _kinked(nodes[here], heading, n, rng)
        nodes[name] = pts[-1]
        paths.append((here, name, pts, lanes, 3))
        junction_heading[name] = heading
        here = name
    for j, sides in (("j1", (90, -90)), ("j2", (90, -90)), ("j3", (90,))):
        for side in sides:
            arm = f"{j}{'n' if side > 0 else 's'}"
            pts, _ = _kinked(nodes[j], junction_heading[j] + side, 2, rng)
            nodes[arm] = pts[-1]
            paths.append((j, arm, pts, 1, 1))
    kinds = {"j1": "priority", "j2": "traffic_light", "j3": "priority"}
    node_xml = "\n".join(
        f'  <node id="{k}" x="{x:.2f}" y="{y:.2f}"' + (f' type="{kinds[k]}"' if k in kinds else "")
        + "/>" for k, (x, y) in nodes.items())
    edge_xml = []
    for a, b, pts, lanes, prio in paths:
        for u, v, shape in ((a, b, pts), (b, a, pts[::-1])):
            coords = " ".join(f"{x:.2f},{y:.2f}" for x, y in shape)
            edge_xml.append(f'  <edge id="{u}_{v}" from="{u}" to="{v}" numLanes="{lanes}" '
                            f'speed="13.89" priority="{prio}" shape="{coords}"/>')
    return f"<nodes>\n{node_xml}\n</nodes>", "<edges>\n" + "\n".join(edge_xml) + "\n</edges>"


def sumo_home() -> Path:
    import sumo

    return Path(sumo.SUMO_HOME)


def tool_env() -> dict:
    env = dict(os.environ)
    env.setdefault("SUMO_HOME", str(sumo_home()))
    return env


def build_net(name: str, out: Path) -> Path:
    """The net ``name`` under ``out/nets/name/`` (built once)."""
    d = out / "nets" / name
    net = d / f"{name}.net.xml"
    if net.exists():
        return net
    d.mkdir(parents=True, exist_ok=True)
    bin_dir = sumo_home() / "bin"
    if name in OSM_NETS:
        source, cut = OSM_NETS[name]
        cmd = [str(bin_dir / "netconvert"), "-s", str(sumo_home() / "tools" / "game" / source), *cut,
               "-o", net.name]
    elif name == "kinked":
        nodes, edges = kinked_xml()
        (d / "k.nod.xml").write_text(nodes)
        (d / "k.edg.xml").write_text(edges)
        cmd = [str(bin_dir / "netconvert"), "-n", "k.nod.xml", "-e", "k.edg.xml", "--no-turnarounds",
               "--offset.disable-normalization", "-o", net.name]
    elif name == "highway":
        nodes, edges, cons = highway_xml()
        (d / "h.nod.xml").write_text(nodes)
        (d / "h.edg.xml").write_text(edges)
        (d / "h.con.xml").write_text(cons)
        cmd = [str(bin_dir / "netconvert"), "-n", "h.nod.xml", "-e", "h.edg.xml", "-x", "h.con.xml",
               "--no-turnarounds", "--offset.disable-normalization", "-o", net.name]
    else:
        cmd = [str(bin_dir / "netgenerate"), *NETGENERATE[name], *COMMON, "-o", net.name]
    subprocess.run(cmd, cwd=d, check=True, capture_output=True, env=tool_env())
    return net


#: nets whose traffic enters and leaves at the fringe alone: a motorway has no kerb to pull out
#: from, and a car SUMO inserts standing on its inner edge appears in the middle of the traffic
FRINGE_ONLY = ("highway",)


def random_trips(net: Path, out_routes: Path, seed: int, begin: float, end: float, period: float,
                 prefix: str, min_distance: float, fringe_only: bool = False) -> None:
    tool = sumo_home() / "tools" / "randomTrips.py"
    cmd = [sys.executable, str(tool), "-n", str(net), "-o", str(out_routes.with_suffix(".trips.xml")),
           "-r", str(out_routes), "-b", str(begin), "-e", str(end), "-p", str(period),
           "--seed", str(seed), "--validate", "--fringe-factor", "max" if fringe_only else "5",
           "--prefix", prefix,
           "--vehicle-class", "passenger", "--min-distance", str(min_distance),
           "--trip-attributes", 'departLane="best"', "--fringe-start-attributes", 'departSpeed="max"']
    subprocess.run(cmd, check=True, capture_output=True, env=tool_env())


_NETS: dict = {}


def route_net(net: Path):
    """The sumolib net of ``net`` (read once per process)."""
    import sumolib

    if net not in _NETS:
        _NETS[net] = sumolib.net.readNet(str(net))
    return _NETS[net]


def turns_back(sumo_net, edges: list[str]) -> bool:
    """Whether the route ``edges`` takes a turnaround: an edge followed by its reverse, or a
    connection SUMO's net marks as one (direction ``t``: a turn of about 180 degrees, also
    between edges that are not each other's reverse)."""
    for a, b in zip(edges[:-1], edges[1:]):
        ea, eb = sumo_net.getEdge(a), sumo_net.getEdge(b)
        if eb.getFromNode() == ea.getToNode() and eb.getToNode() == ea.getFromNode():
            return True
        if any(c.getDirection() == "t" for c in ea.getConnections(eb)):
            return True
    return False


def expected_time(sumo_net, edges: list[str]) -> float:
    """The time (s) the ego is expected to need for the route ``edges``: ``ROUTE_SLOWDOWN``
    times its free-flow time plus ``TLS_WAIT`` for every traffic light it passes."""
    free = sum(sumo_net.getEdge(e).getLength() / sumo_net.getEdge(e).getSpeed() for e in edges)
    lights = sum(sumo_net.getEdge(e).getToNode().getType() == "traffic_light" for e in edges[:-1])
    return ROUTE_SLOWDOWN * free + TLS_WAIT * lights


def traffic_period(net_name: str, net: Path, period: float | None) -> float:
    """SUMO's insertion period (s) on the net ``net_name`` (file ``net``): ``period`` if given, else DEFAULT_PERIOD, on an
    OpenStreetMap net shorter where it has more than 3600 / (DEFAULT_PERIOD * INSERTION_DENSITY)
    km of passenger lane (the generated nets keep the period of their earlier results)."""
    if period is not None:
        return period
    if net_name not in OSM_NETS:
        return DEFAULT_PERIOD
    km = sum(lane.getLength() for e in route_net(net).getEdges() for lane in e.getLanes()
             if lane.allows("passenger")) / 1000.0
    return min(DEFAULT_PERIOD, 3600.0 / (INSERTION_DENSITY * km))


def prepare_run(net_name: str, net: Path, seed: int, args, run_dir: Path) -> Path:
    """Traffic, the ego and the sumocfg of one run; the sumocfg's path."""
    run_dir.mkdir(parents=True, exist_ok=True)
    end = args.warmup + args.duration
    traffic = run_dir / "traffic.rou.xml"
    random_trips(net, traffic, seed, 0.0, end, traffic_period(net_name, net, args.period), "t", 50.0,
                 net_name in FRINGE_ONLY)
    ego_routes = run_dir / "ego_route.rou.xml"
    # EGO_CANDIDATES random trips between two ends at least EGO_MIN_DISTANCE apart, in one call;
    # the ego takes the first whose expected driving time fits the duration, else the quickest
    random_trips(net, ego_routes, 1000 * seed, 0.0, float(EGO_CANDIDATES), 1.0, "ego",
                 EGO_MIN_DISTANCE[net_name])
    routes = [r.get("edges", "").split() for r in ET.parse(ego_routes).getroot().iter("route")]
    routes = [r for r in routes if len(r) >= 2]
    if not routes:
        raise SystemExit(f"roads.py: no route for the ego on {net_name} (seed {seed})")
    sumo_net = route_net(net)
    # the OSM imports keep their turnarounds: the ego's route is not to turn back
    routes = [r for r in routes if not turns_back(sumo_net, r)] or routes
    times = [expected_time(sumo_net, r) for r in routes]
    fits = [k for k, t in enumerate(times) if t <= args.duration]
    pick = fits[0] if fits else int(np.argmin(times))
    edges = " ".join(routes[pick])
    (run_dir / "ego_route.txt").write_text(
        f"{edges}\nlength_m={sum(sumo_net.getEdge(e).getLength() for e in routes[pick]):.1f} "
        f"expected_s={times[pick]:.1f} fits={bool(fits)} candidate={pick}\n")
    (run_dir / "ego.rou.xml").write_text(f"""<routes>
  <vType id="ego_car" vClass="passenger" length="{EGO_LENGTH}" width="{EGO_WIDTH}"/>
  <vehicle id="ego" type="ego_car" depart="{args.warmup}" departLane="best" departSpeed="max">
    <route edges="{edges}"/>
    <param key="aif.controller" value="active_inference"/>
  </vehicle>
</routes>
""")
    return write_sumocfg(run_dir / "run.sumocfg", net, ("traffic.rou.xml", "ego.rou.xml"), end)


def write_sumocfg(cfg: Path, net: Path, route_files, end: float, report: str = "") -> Path:
    """The sumocfg of a run at ``cfg``: ``net``, the ``route_files`` beside it, from 0 to
    ``end`` s, no teleports, collisions warned of (junctions included, no gap), insertions at
    speed 0 unless a route file says otherwise; ``report``: more ``<report>`` options."""
    cfg.write_text(f"""<configuration>
  <input><net-file value="{net}"/><route-files value="{",".join(route_files)}"/></input>
  <time><begin value="0"/><end value="{end}"/><step-length value="{STEP_LENGTH}"/></time>
  <processing>
    <time-to-teleport value="-1"/><collision.action value="warn"/>
    <collision.mingap-factor value="0"/><collision.check-junctions value="true"/>
    <default.departspeed value="0"/>
  </processing>
  <report><no-step-log value="true"/>{report}</report>
</configuration>
""")
    return cfg


@dataclass
class Result:
    net: str
    seed: int
    ok: bool
    error: str = ""
    collision: bool = False
    at_fault: bool = False
    red_runs: int = 0
    against_rule: int = 0
    stuck: bool = False
    off_road_s: float = 0.0
    outside_lanes_s: float = 0.0  # time outside its route's lanes, off junctions (s)
    mean_speed: float = math.nan
    mean_v_des: float = math.nan
    arrived: bool = False
    end_reason: str = ""
    sim_s: float = 0.0
    wall_s: float = math.nan
    route_m: float = math.nan  # the ego's route length (m)
    route_expected_s: float = math.nan  # its expected driving time (expected_time, s)
    route_fits: bool = False  # some candidate route fitted the duration (else the quickest)
    max_lat_accel: float = 0.0  # the ego's largest lateral acceleration (lateral_accel, m/s^2)
    standstill: bool = False  # stood > STAND_TIME s with no rule and no vehicle ahead
    junction_stops: int = 0  # standstills on an internal (junction) lane
    free_straight_s: float = 0.0  # free-flow time on straight stretches (s)
    free_straight: float = math.nan  # mean speed over the speed limit there
    free_curved_s: float = 0.0
    free_curved: float = math.nan
    follow_s: float = 0.0  # steady-following time (s)
    time_gap: float = math.nan  # its mean time gap (s)
    accel_p5: float = math.nan  # the ego's longitudinal acceleration's percentiles (m/s^2)
    accel_p50: float = math.nan
    accel_p95: float = math.nan
    pet_n: int = 0  # junction crossings with a post-encroachment time
    pet_min: float = math.nan  # the smallest (s)
    label_changes: float = math.nan  # changes of the circumplex label (docs/emotion.md)
    label_changes_per_min: float = math.nan  # the same per simulated minute
    accels: tuple = ()  # (not in runs.csv) the accelerations, pooled by the table
    pets: tuple = ()  # (not in runs.csv) the post-encroachment times (s)
    red_labels: tuple = ()  # (not in runs.csv) the label at each step standing at a red light


#: Result fields kept out of runs.csv (arrays, pooled over a net's runs by the table)
POOLED = ("accels", "pets", "red_labels")


def spells(flag: np.ndarray) -> list[tuple[int, int]]:
    """The maximal runs of consecutive True in ``flag`` (N,) as (first, last) row indices."""
    out, start = [], None
    for k, f in enumerate(flag):
        if f and start is None:
            start = k
        elif not f and start is not None:
            out.append((start, k - 1))
            start = None
    if start is not None:
        out.append((start, len(flag) - 1))
    return out


def focus_leader_gap(x, y, h, ox, oy, oh, gap) -> np.ndarray:
    """The gap (m) to the trace's other vehicle where it leads the ego (LANE_BAND,
    LEADER_HEADING), else NaN; all arguments (N,), the other's NaN where the trace has none."""
    rx, ry = ox - x, oy - y
    fwd = rx * np.cos(h) + ry * np.sin(h)
    lat = -rx * np.sin(h) + ry * np.cos(h)
    dh = np.abs(np.mod(oh - h + np.pi, 2.0 * np.pi) - np.pi)
    with np.errstate(invalid="ignore"):
        leads = (fwd > 0) & (np.abs(lat) < LANE_BAND) & (dh < math.radians(LEADER_HEADING))
    return np.where(leads, gap, np.nan)


def accelerations(t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The ego's longitudinal acceleration (m/s^2) into each trace row from the row before, from
    its speed, as a sensor would see it; (N,), NaN at the first row and at a row at the same time
    as the one before (a collision instant)."""
    acc = np.full(len(t), np.nan)
    if len(t) > 1:
        dt = np.diff(t)
        with np.errstate(divide="ignore", invalid="ignore"):
            acc[1:] = np.where(dt > 1e-9, np.diff(v) / dt, np.nan)
    return acc


def free_flow(v, gap, ruled, clear) -> np.ndarray:
    """Rows (N,) bool in free flow: no leader within FREE_GAP m or FREE_HEADWAY s (``gap`` NaN
    where none leads), no rule (``ruled``), and the ego clear of junctions (``clear``)."""
    with np.errstate(invalid="ignore"):
        near = gap < np.maximum(FREE_GAP, FREE_HEADWAY * v)
    return ~near & ~ruled & clear


def closing_speed(t, gap, ids) -> np.ndarray:
    """The leader's speed less the ego's (m/s) into each row from the row before, the gap's
    change over the time, as a radar would measure it; ``gap`` (N,) m, NaN where no leader,
    ``ids`` (N,) the leader's id. NaN at the first row, where either row has no leader or
    another one, and at a row at the same time as the one before."""
    out = np.full(len(t), np.nan)
    if len(t) > 1:
        dt = np.diff(t)
        same = (ids[1:] == ids[:-1]) & (ids[1:] != "")
        with np.errstate(divide="ignore", invalid="ignore"):
            out[1:] = np.where(same & (dt > 1e-9), np.diff(gap) / dt, np.nan)
    return out


def steady_following(v, a, gap, dv) -> np.ndarray:
    """Rows (N,) bool in steady following (FOLLOW_SPEED, FOLLOW_ACCEL, FOLLOW_DV) of SUMO's
    leader within FREE_HEADWAY s: ``v`` the ego's speed (m/s), ``a`` its acceleration into the row
    (m/s^2, :func:`accelerations`), ``gap`` the leader's (m, NaN where none), ``dv`` the leader's
    speed less the ego's (:func:`closing_speed`)."""
    with np.errstate(invalid="ignore"):
        return ((gap < FREE_HEADWAY * v) & (v > FOLLOW_SPEED) & (np.abs(a) < FOLLOW_ACCEL)
                & (np.abs(dv) < FOLLOW_DV))


def _crossing(p0, p1, q0, q1):
    """Where segments p0-p1 and q0-q1 cross at CROSSING_ANGLE or more (either way round: a
    vehicle's path that weaves across another's at a small angle follows it, it does not cross
    it): their parameters (u, w) in [0, 1], else None."""
    d, e = p1 - p0, q1 - q0
    den = d[0] * e[1] - d[1] * e[0]
    # (den is the sine of the angle between them times their lengths)
    if abs(den) < max(1e-12, math.sin(math.radians(CROSSING_ANGLE)) * np.hypot(*d) * np.hypot(*e)):
        return None
    r = q0 - p0
    u = (r[0] * e[1] - r[1] * e[0]) / den
    w = (r[0] * d[1] - r[1] * d[0]) / den
    return (u, w) if 0.0 <= u <= 1.0 and 0.0 <= w <= 1.0 else None


def post_encroachment(t, x, y, v, in_junction, oid, ox, oy, ov) -> list[float]:
    """Post-encroachment times (s) of the ego's junction passages with the trace's other
    vehicles: where the ego's centre path through a junction (``in_junction`` rows, with the row
    before and after) crosses the centre path of an other vehicle within PET_WINDOW s of the
    passage (at CROSSING_ANGLE or more), the time from the first vehicle's rear leaving the crossing point to the second's
    front reaching it (lengths EGO_LENGTH and OTHER_LENGTH, at their speeds there); one, the
    smallest, per passage and other vehicle. Arguments (N,); ``oid`` "" where there is none."""
    out = []
    for first, last in spells(in_junction):
        a, b = max(first - 1, 0), min(last + 1, len(t) - 1)
        window = (t >= t[a] - PET_WINDOW) & (t <= t[b] + PET_WINDOW)
        for other in sorted({o for o in oid[window] if o}):
            rows = np.flatnonzero(window & (oid == other))
            best = math.inf
            for i in range(a, b):
                p0, p1 = np.array([x[i], y[i]]), np.array([x[i + 1], y[i + 1]])
                for j, k in zip(rows[:-1], rows[1:]):
                    if k != j + 1:
                        continue  # the other vehicle left the trace in between
                    hit = _crossing(p0, p1, np.array([ox[j], oy[j]]), np.array([ox[k], oy[k]]))
                    if hit is None:
                        continue
                    u, w = hit
                    te, to = t[i] + u * (t[i + 1] - t[i]), t[j] + w * (t[k] - t[j])
                    ve = max(v[i] + u * (v[i + 1] - v[i]), 0.1)
                    vo = max(ov[j] + w * (ov[k] - ov[j]), 0.1)
                    if te <= to:
                        pet = (to - 0.5 * OTHER_LENGTH / vo) - (te + 0.5 * EGO_LENGTH / ve)
                    else:
                        pet = (te - 0.5 * EGO_LENGTH / ve) - (to + 0.5 * OTHER_LENGTH / vo)
                    best = min(best, pet)
            if best < math.inf:
                out.append(best)
    return out


def _shape_turn(shape: np.ndarray, s0: float, s1: float) -> float:
    """The summed absolute turn (degrees) of the polyline ``shape`` (M, 2) at its vertices
    between the offsets ``s0`` and ``s1`` (m) along it."""
    seg = np.diff(shape, axis=0)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    ang = np.arctan2(seg[:, 1], seg[:, 0])
    turns = np.abs(np.mod(np.diff(ang) + np.pi, 2.0 * np.pi) - np.pi)
    at = cum[1:-1]
    return float(np.degrees(turns[(at >= s0) & (at <= s1)].sum()))


def outside_route_lanes(sumo_net, route: list[str], lanes: list[str], x, y) -> np.ndarray:
    """Rows (N,) bool where the ego, off junctions (``lanes``: SUMO's lane of the ego, internal
    lanes starting with ':'), has its centre more than half a lane's width from the centre line
    of every lane of its route's edges: in the oncoming lane, say, or on a road it is not on."""
    own = [lane for e in route for lane in sumo_net.getEdge(e).getLanes() if lane.allows("passenger")]
    out = np.zeros(len(lanes), bool)
    for k, lane_id in enumerate(lanes):
        if lane_id and not lane_id.startswith(":"):
            out[k] = all(lane.getClosestLanePosAndDist((x[k], y[k]))[1] > 0.5 * lane.getWidth()
                         for lane in own)
    return out


def lane_geometry(sumo_net, lanes: list[str], x, y):
    """Per row (N,): the speed limit of the ego's lane (m/s, NaN on a junction), whether the ego
    is at least JUNCTION_CLEAR m from both ends of its lane, and whether the lane turns by at
    least CURVE_TURN degrees within CURVE_WINDOW m of the ego."""
    n = len(lanes)
    limit, clear, curved = np.full(n, np.nan), np.zeros(n, bool), np.zeros(n, bool)
    shapes = {}
    for k, lane_id in enumerate(lanes):
        if not lane_id or lane_id.startswith(":"):
            continue
        if lane_id not in shapes:
            lane = sumo_net.getLane(lane_id)
            shapes[lane_id] = (lane.getSpeed(), np.array(lane.getShape(), dtype=float))
        speed, shape = shapes[lane_id]
        seg = np.diff(shape, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        cum = np.concatenate([[0.0], np.cumsum(seg_len)])
        p = np.array([x[k], y[k]])
        u = np.clip(np.einsum("ij,ij->i", p - shape[:-1], seg) / np.maximum(seg_len ** 2, 1e-12),
                    0.0, 1.0)
        d = np.hypot(*(shape[:-1] + u[:, None] * seg - p).T)
        m = int(np.argmin(d))
        s = cum[m] + u[m] * seg_len[m]
        limit[k] = speed
        clear[k] = JUNCTION_CLEAR <= s <= cum[-1] - JUNCTION_CLEAR
        curved[k] = _shape_turn(shape, s - CURVE_WINDOW, s + CURVE_WINDOW) >= CURVE_TURN
    return limit, clear, curved


def lateral_accel(t: np.ndarray, heading: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The ego's lateral acceleration (m/s^2) between consecutive trace rows: its speed at the
    later row times its heading's rate of change (wrapped to [-pi, pi)), measured from the
    trace as a sensor would see it, whatever the model; (N - 1,)."""
    dh = np.mod(np.diff(heading) + np.pi, 2.0 * np.pi) - np.pi
    dt = np.diff(t)
    return np.abs(v[1:] * dh) / np.where(dt > 0, dt, np.inf)


def evaluate(net_name: str, net: Path, seed: int, run_dir: Path, depart: float) -> Result:
    summary = list(csv.DictReader((run_dir / "summary.csv").open()))[0]
    rows = list(csv.DictReader((run_dir / "trace.csv").open()))
    res = Result(net_name, seed, True)
    info = dict(kv.split("=") for kv in (run_dir / "ego_route.txt").read_text().split("\n")[1].split())
    res.route_m, res.route_expected_s = float(info["length_m"]), float(info["expected_s"])
    res.route_fits = info["fits"] == "True"
    res.end_reason = summary["end_reason"]
    res.arrived = res.end_reason == "ego_arrived"
    res.wall_s = float(summary["wall_seconds"])
    t = np.array([float(r["time"]) for r in rows])
    x = np.array([float(r["ego_x"]) for r in rows])
    y = np.array([float(r["ego_y"]) for r in rows])
    h = np.array([float(r["ego_heading"]) for r in rows])
    v = np.array([float(r["ego_speed"]) for r in rows])
    res.sim_s = float(t[-1] - t[0]) if len(t) else 0.0
    res.max_lat_accel = float(lateral_accel(t, h, v).max(initial=0.0))
    planned = [r for r in rows if r.get("v_des", "") != ""]
    res.mean_speed = float(v.mean()) if len(v) else math.nan
    res.mean_v_des = float(np.mean([float(r["v_des"]) for r in planned])) if planned else math.nan
    # junction entries: from a normal lane onto an internal one
    lanes = [r["ego_lane"] for r in rows]
    entered_against = False
    for k in range(1, len(rows)):
        if lanes[k].startswith(":") and lanes[k - 1] and not lanes[k - 1].startswith(":"):
            prev = rows[k - 1]
            if prev.get("link_state", "") in ("r", "u"):
                res.red_runs += 1
                entered_against = True
            elif prev.get("rule", "") in ("stop", "yield", "blocked", "red"):
                res.against_rule += 1
                entered_against = True
    # off road: the centre on no lane and no junction
    road = Road.from_net_file(net)
    dt = np.diff(t, append=t[-1]) if len(t) else t
    if len(t):
        on = road.on_road(np.stack([x, y], -1), np.arange(len(road.seg_a)))
        res.off_road_s = float(dt[~on].sum())
    # stuck: slow for > STUCK_TIME with nothing ahead and no red or yellow light
    # the trace's other vehicle is the driver's focus: its likeliest collision partner, else the
    # nearest vehicle (a run may not write SUMO outputs of its own, so this is what there is)
    free = np.ones(len(t), dtype=bool)
    free_ahead = np.ones(len(t), dtype=bool)  # no vehicle within AHEAD m ahead
    for k, r in enumerate(rows):
        if r.get("other_x", "") != "":
            rel = np.array([float(r["other_x"]) - x[k], float(r["other_y"]) - y[k]])
            fwd = rel @ [math.cos(h[k]), math.sin(h[k])]
            lat = rel @ [-math.sin(h[k]), math.cos(h[k])]
            free_ahead[k] = not (0 < fwd < AHEAD + EGO_LENGTH and abs(lat) < 2.5)
        free[k] = free_ahead[k] and r.get("link_state", "") not in ("r", "u", "y")
    slow = (v < STUCK_SPEED) & free
    run_start = None
    for k in range(len(t)):
        if slow[k] and run_start is None:
            run_start = t[k]
        elif not slow[k]:
            run_start = None
        if run_start is not None and t[k] - run_start > STUCK_TIME:
            res.stuck = True
            break
    # the human-anchor measures (docs/roads.md, Human anchors)
    def col(name):
        return np.array([float(r[name]) if r.get(name, "") != "" else np.nan for r in rows])
    ox, oy, oh, ov, ogap = (col(c) for c in ("other_x", "other_y", "other_heading",
                                              "other_speed", "other_gap"))
    oid = np.array([r.get("other_id", "") for r in rows])
    ruled = np.array([r.get("rule", "") != "" or r.get("link_state", "") in ("r", "u", "y")
                      for r in rows])
    # SUMO's leader on the ego's lanes, and the focus where it leads from beside them
    sumo_gap, sumo_id = col("leader_gap"), np.array([r.get("leader_id", "") for r in rows])
    lead = np.fmin(focus_leader_gap(x, y, h, ox, oy, oh, ogap), sumo_gap)
    a_row = accelerations(t, v)
    res.accels = tuple(a_row[~np.isnan(a_row)])
    if res.accels:
        res.accel_p5, res.accel_p50, res.accel_p95 = map(float, np.percentile(res.accels, [5, 50, 95]))
    route = (run_dir / "ego_route.txt").read_text().split("\n")[0].split()
    res.outside_lanes_s = float(dt[outside_route_lanes(route_net(net), route, lanes, x, y)].sum())
    limit, clear, curved = lane_geometry(route_net(net), lanes, x, y)
    free = free_flow(v, lead, ruled, clear) & (limit > 0)
    for bend, name in ((False, "straight"), (True, "curved")):
        sel = free & (curved == bend)
        setattr(res, f"free_{name}_s", float(dt[sel].sum()))
        if sel.any():
            setattr(res, f"free_{name}", float(np.average(v[sel] / limit[sel], weights=dt[sel]
                                                          if dt[sel].sum() > 0 else None)))
    follow = steady_following(v, a_row, sumo_gap, closing_speed(t, sumo_gap, sumo_id))
    res.follow_s = float(dt[follow].sum())
    if follow.any():
        res.time_gap = float(np.mean(sumo_gap[follow] / v[follow]))
    standing = v < STAND_SPEED
    in_junction = np.array([lane.startswith(":") for lane in lanes])
    for first, last in spells(standing & ~ruled & free_ahead):
        if t[last] - t[first] > STAND_TIME:
            res.standstill = True
    res.junction_stops = len(spells(standing & in_junction))
    # the label's stability: its changes over the run, and what it is while the ego waits at a red
    if planned:
        res.label_changes, res.label_changes_per_min = label_changes(
            [r.get("emotion", "") for r in planned], [float(r["time"]) for r in planned])
    res.red_labels = tuple(r["emotion"] for k, r in enumerate(rows)
                           if standing[k] and r.get("rule", "") == "red" and r.get("emotion", ""))
    res.pets = tuple(float(p) for p in post_encroachment(t, x, y, v, in_junction, oid, ox, oy, ov))
    res.pet_n = len(res.pets)
    res.pet_min = float(min(res.pets)) if res.pets else math.nan
    if summary["outcome"] == "collision":
        res.collision = True
        last = rows[-1]
        if last.get("other_x", "") != "":
            rel = np.array([float(last["other_x"]) - x[-1], float(last["other_y"]) - y[-1]])
            fwd = float(rel @ [math.cos(h[-1]), math.sin(h[-1])])
            res.at_fault = fwd >= 0.5 * EGO_LENGTH or entered_against
        else:
            res.at_fault = entered_against
    return res


def one_run(net_name: str, net: Path, seed: int, args) -> Result:
    run_dir = args.out / "runs" / net_name / f"seed{seed}"
    try:
        cfg = prepare_run(net_name, net, seed, args, run_dir)
    except subprocess.CalledProcessError as exc:
        return Result(net_name, seed, False, f"preparing: {exc.stderr.decode(errors='replace')[-200:]}")
    if args.resume and (run_dir / "summary.csv").is_file():
        # a finished run of an earlier, interrupted benchmark: its prepared inputs are the same
        # (prepare_run is a function of the net and the seed), so its results are too
        return evaluate(net_name, net, seed, run_dir, args.warmup)
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.run([sys.executable, "-m", "aif_controller", "run", str(cfg), "--out",
                           str(run_dir), "--seed", str(seed)], capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        return Result(net_name, seed, False, proc.stderr.strip().splitlines()[-1] if proc.stderr else
                      f"exit {proc.returncode}")
    return evaluate(net_name, net, seed, run_dir, args.warmup)


COLUMNS = ("net", "runs", "failed", "collisions", "ego at fault", "hit by others", "red lights run",
           "against a rule", "stuck", f"stood > {STAND_TIME:g} s", "junction stops", "arrived",
           "arrived / fits", "off-road (s)", "outside its lanes (s)", "mean v / v_des",
           f"over {TYRE_GRIP:g} m/s² lateral", "max lateral (m/s²)", "free v / limit, straight", "free v / limit, curved",
           "time gap (s)", "accel p5 / p50 / p95 (m/s²)", "PET n", "PET min / median (s)",
           "label changes / min", "label at a red light", "real-time factor")


def _weighted(pairs) -> str:
    """'ratio (seconds s)' of (value, seconds) pairs, time-weighted; '' without any time."""
    pairs = [(val, w) for val, w in pairs if w > 0 and not math.isnan(val)]
    total = sum(w for _, w in pairs)
    return f"{sum(val * w for val, w in pairs) / total:.2f} ({total:.0f} s)" if total else ""


def _median_of(values) -> str:
    values = [v for v in values if not math.isnan(v)]
    return f"{np.median(values):.1f}" if values else ""


def _commonest(labels) -> str:
    """'label share (steps)': the most common of ``labels``; '' without any."""
    if not labels:
        return ""
    names, counts = np.unique(np.asarray(labels), return_counts=True)
    return f"{names[counts.argmax()]} {counts.max() / len(labels):.0%} ({len(labels)} steps)"


def table(results: list[Result]) -> list[dict]:
    out = []
    for name in dict.fromkeys(r.net for r in results):
        rs = [r for r in results if r.net == name]
        ok = [r for r in rs if r.ok]
        coll = [r for r in ok if r.collision]
        ratio = [r.mean_speed / r.mean_v_des for r in ok if r.mean_v_des > 0]
        rtf = sum(r.sim_s for r in ok) / sum(r.wall_s for r in ok) if ok else math.nan
        accels = np.concatenate([np.asarray(r.accels, float) for r in ok]) if ok else np.zeros(0)
        pets = np.concatenate([np.asarray(r.pets, float) for r in ok]) if ok else np.zeros(0)
        out.append({
            "net": name, "runs": len(rs), "failed": len(rs) - len(ok), "collisions": len(coll),
            "ego at fault": sum(r.at_fault for r in coll),
            "hit by others": sum(not r.at_fault for r in coll),
            "red lights run": sum(r.red_runs for r in ok),
            "against a rule": sum(r.against_rule for r in ok),
            "stuck": sum(r.stuck for r in ok), f"stood > {STAND_TIME:g} s": sum(r.standstill for r in ok),
            "junction stops": sum(r.junction_stops for r in ok),
            "arrived": sum(r.arrived for r in ok),
            "arrived / fits": f"{sum(r.arrived for r in ok if r.route_fits)}/"
                              f"{sum(r.route_fits for r in ok)}",
            "off-road (s)": f"{sum(r.off_road_s for r in ok):.1f}",
            "outside its lanes (s)": f"{sum(r.outside_lanes_s for r in ok):.1f}",
            "mean v / v_des": f"{np.mean(ratio):.2f}" if ratio else "",
            f"over {TYRE_GRIP:g} m/s² lateral": sum(r.max_lat_accel > TYRE_GRIP * (1 + GRIP_TOLERANCE)
                                                     for r in ok),
            "max lateral (m/s²)": f"{max(r.max_lat_accel for r in ok):.1f}" if ok else "",
            "free v / limit, straight": _weighted((r.free_straight, r.free_straight_s) for r in ok),
            "free v / limit, curved": _weighted((r.free_curved, r.free_curved_s) for r in ok),
            "time gap (s)": _weighted((r.time_gap, r.follow_s) for r in ok),
            "accel p5 / p50 / p95 (m/s²)": " / ".join(f"{q:.2f}" for q in np.percentile(accels, [5, 50, 95]))
                                           if len(accels) else "",
            "PET n": len(pets),
            "PET min / median (s)": f"{pets.min():.1f} / {np.median(pets):.1f}" if len(pets) else "",
            "label changes / min": _median_of(r.label_changes_per_min for r in ok),
            "label at a red light": _commonest([lab for r in ok for lab in r.red_labels]),
            "real-time factor": f"{rtf:.2f}" if ok else "",
        })
    return out


def markdown(rows: list[dict]) -> str:
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(str(r[c]) for c in COLUMNS) + " |" for r in rows]
    return "\n".join(lines)


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nets", default=",".join(NETS), help=f"comma list of {', '.join(NETS)}")
    ap.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 per net (1-100)")
    ap.add_argument("--duration", type=float, default=60.0,
                    help="at most this many simulated seconds for the ego: a run ends when it arrives "
                         "(10-600); the ego's route is the first of 20 random trips expected to "
                         f"take at most this long ({ROUTE_SLOWDOWN:g} x its free-flow time + "
                         f"{TLS_WAIT:g} s per traffic light), else the quickest of them")
    ap.add_argument("--warmup", type=float, default=20.0,
                    help="seconds of SUMO traffic before the ego departs (0-600)")
    ap.add_argument("--period", type=float, default=None,
                    help="randomTrips insertion period: one SUMO vehicle every PERIOD s (0.2-60); "
                         f"default {DEFAULT_PERIOD:g} s, shorter on a large net: at least "
                         f"{INSERTION_DENSITY:g} vehicles per hour per km of passenger lane")
    ap.add_argument("--jobs", type=int, default=2, help="runs at a time (1-2 on a shared machine; 1-64)")
    ap.add_argument("--out", type=Path, default=Path("roads_out"), help="output directory")
    ap.add_argument("--resume", action="store_true",
                    help="evaluate the runs an earlier benchmark into --out finished, rerun the rest")
    args = ap.parse_args(argv)
    nets = [n.strip() for n in args.nets.split(",") if n.strip()]
    bad = [n for n in nets if n not in NETS]
    checks = [
        (not bad and nets, f"--nets {args.nets}: unknown net(s) {', '.join(bad) or '(none)'}; choose from {', '.join(NETS)}"),
        (1 <= args.seeds <= 100, f"--seeds {args.seeds}: give 1 to 100"),
        (10 <= args.duration <= 600, f"--duration {args.duration:g}: give 10 to 600 s"),
        (0 <= args.warmup <= 600, f"--warmup {args.warmup:g}: give 0 to 600 s"),
        (args.period is None or 0.2 <= args.period <= 60, f"--period {args.period}: give 0.2 to 60 s"),
        (1 <= args.jobs <= 64, f"--jobs {args.jobs}: give 1 to 64"),
    ]
    for ok, message in checks:
        if not ok:
            print(f"roads.py: error: {message}", file=sys.stderr)
            raise SystemExit(2)
    args.nets = nets
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    nets = {name: build_net(name, args.out) for name in args.nets}
    jobs = [(name, nets[name], seed) for name in args.nets for seed in range(args.seeds)]
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        results = list(pool.map(lambda j: one_run(*j, args), jobs))
    with (args.out / "runs.csv").open("w", newline="") as fh:
        fields = [f for f in Result.__dataclass_fields__ if f not in POOLED]
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in results:
            w.writerow({f: getattr(r, f) for f in fields})
    rows = table(results)
    text = markdown(rows)
    setting = (f"{len(args.nets)} nets x {args.seeds} seeds, {args.duration:g} s after a "
               f"{args.warmup:g} s warm-up, one SUMO vehicle every "
               + (f"{args.period:g} s" if args.period is not None else
                  ", ".join(f"{traffic_period(n, nets[n], None):.2f} s ({n})" for n in args.nets)))
    (args.out / "roads.md").write_text(f"{setting}\n\n{text}\n")
    print(setting)
    print(text)
    for r in results:
        if not r.ok:
            print(f"{r.net} seed {r.seed}: failed: {r.error}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
