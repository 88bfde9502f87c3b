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
  zipper merge.

Per run it reports: collisions, split into ego at fault (the other vehicle's centre ahead of the
ego's front bumper, or the ego entered the junction against its rule) and hit by others; red
lights run and junctions entered against a stop, give-way or blocked-exit rule; ego stuck (below
1 m/s for more than 10 s with the trace's other vehicle not within 20 m ahead and no red or
yellow light); off-road time; mean speed against mean v_des; the ego's largest lateral
acceleration, from its heading's rate in the trace, and the runs beyond a tyre's grip
(``TYRE_GRIP``); whether the ego reached its route's end; real-time factor.

The ego's route is one a driver can finish within ``--duration``: the first of 20 random trips
whose expected driving time, twice its free-flow time (every edge at its speed limit) plus 30 s
per traffic light on it, is at most the duration; if none is, the quickest of them
(``docs/roads.md``, Traffic and the ego).

    python benchmarks/roads.py [--nets grid,spider,random,highway] [--seeds 10] [--duration 60]
                               [--warmup 20] [--period 4] [--jobs 2] [--out DIR]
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

from aif_controller.model.kinematics import EGO_LIMITS  # noqa: E402
from aif_controller.model.road import Road  # noqa: E402

NETS = ("grid", "spider", "random", "highway")
EGO_LENGTH, EGO_WIDTH = 4.2, 1.72
STEP_LENGTH = 0.1
#: stuck: slower than this (m/s) for longer than STUCK_TIME (s) with no vehicle within AHEAD (m)
STUCK_SPEED, STUCK_TIME, AHEAD = 1.0, 10.0, 20.0
#: the ego's route is at least this long in a straight line between its ends (m)
EGO_MIN_DISTANCE = {"grid": 300.0, "spider": 300.0, "random": 300.0, "highway": 600.0}
#: lateral acceleration (m/s^2) beyond a tyre's grip on dry asphalt (about 0.8 g, the model's
#: ``EGO_LIMITS.lateral_accel``): a run whose ego turns harder than this did what no car can
TYRE_GRIP = EGO_LIMITS.lateral_accel
#: a run counts as beyond the grip above TYRE_GRIP * (1 + GRIP_TOLERANCE): a turn at the grip's
#: limit through a whole planning step measures 8 m/s^2 give or take the last bits of a float
GRIP_TOLERANCE = 1e-6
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
    if name == "highway":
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


def expected_time(sumo_net, edges: list[str]) -> float:
    """The time (s) the ego is expected to need for the route ``edges``: ``ROUTE_SLOWDOWN``
    times its free-flow time plus ``TLS_WAIT`` for every traffic light it passes."""
    free = sum(sumo_net.getEdge(e).getLength() / sumo_net.getEdge(e).getSpeed() for e in edges)
    lights = sum(sumo_net.getEdge(e).getToNode().getType() == "traffic_light" for e in edges[:-1])
    return ROUTE_SLOWDOWN * free + TLS_WAIT * lights


def prepare_run(net_name: str, net: Path, seed: int, args, run_dir: Path) -> Path:
    """Traffic, the ego and the sumocfg of one run; the sumocfg's path."""
    run_dir.mkdir(parents=True, exist_ok=True)
    end = args.warmup + args.duration
    traffic = run_dir / "traffic.rou.xml"
    random_trips(net, traffic, seed, 0.0, end, args.period, "t", 50.0, net_name in FRINGE_ONLY)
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
    cfg = run_dir / "run.sumocfg"
    cfg.write_text(f"""<configuration>
  <input><net-file value="{net}"/><route-files value="traffic.rou.xml,ego.rou.xml"/></input>
  <time><begin value="0"/><end value="{end}"/><step-length value="{STEP_LENGTH}"/></time>
  <processing>
    <time-to-teleport value="-1"/><collision.action value="warn"/>
    <collision.mingap-factor value="0"/><collision.check-junctions value="true"/>
    <default.departspeed value="0"/>
  </processing>
  <report><no-step-log value="true"/></report>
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
    for k, r in enumerate(rows):
        if r.get("link_state", "") in ("r", "u", "y"):
            free[k] = False
        elif r.get("other_x", "") != "":
            rel = np.array([float(r["other_x"]) - x[k], float(r["other_y"]) - y[k]])
            fwd = rel @ [math.cos(h[k]), math.sin(h[k])]
            lat = rel @ [-math.sin(h[k]), math.cos(h[k])]
            free[k] = not (0 < fwd < AHEAD + EGO_LENGTH and abs(lat) < 2.5)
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
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.run([sys.executable, "-m", "aif_controller", "run", str(cfg), "--out",
                           str(run_dir), "--seed", str(seed)], capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        return Result(net_name, seed, False, proc.stderr.strip().splitlines()[-1] if proc.stderr else
                      f"exit {proc.returncode}")
    return evaluate(net_name, net, seed, run_dir, args.warmup)


COLUMNS = ("net", "runs", "failed", "collisions", "ego at fault", "hit by others", "red lights run",
           "against a rule", "stuck", "arrived", "off-road (s)", "mean v / v_des",
           f"over {TYRE_GRIP:g} m/s² lateral", "max lateral (m/s²)", "real-time factor")


def table(results: list[Result]) -> list[dict]:
    out = []
    for name in dict.fromkeys(r.net for r in results):
        rs = [r for r in results if r.net == name]
        ok = [r for r in rs if r.ok]
        coll = [r for r in ok if r.collision]
        ratio = [r.mean_speed / r.mean_v_des for r in ok if r.mean_v_des > 0]
        rtf = sum(r.sim_s for r in ok) / sum(r.wall_s for r in ok) if ok else math.nan
        out.append({
            "net": name, "runs": len(rs), "failed": len(rs) - len(ok), "collisions": len(coll),
            "ego at fault": sum(r.at_fault for r in coll),
            "hit by others": sum(not r.at_fault for r in coll),
            "red lights run": sum(r.red_runs for r in ok),
            "against a rule": sum(r.against_rule for r in ok),
            "stuck": sum(r.stuck for r in ok), "arrived": sum(r.arrived for r in ok),
            "off-road (s)": f"{sum(r.off_road_s for r in ok):.1f}",
            "mean v / v_des": f"{np.mean(ratio):.2f}" if ratio else "",
            f"over {TYRE_GRIP:g} m/s² lateral": sum(r.max_lat_accel > TYRE_GRIP * (1 + GRIP_TOLERANCE)
                                                     for r in ok),
            "max lateral (m/s²)": f"{max(r.max_lat_accel for r in ok):.1f}" if ok else "",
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
    ap.add_argument("--period", type=float, default=4.0,
                    help="randomTrips insertion period: one SUMO vehicle every PERIOD s (0.2-60)")
    ap.add_argument("--jobs", type=int, default=2, help="runs at a time (1-2 on a shared machine; 1-64)")
    ap.add_argument("--out", type=Path, default=Path("roads_out"), help="output directory")
    args = ap.parse_args(argv)
    nets = [n.strip() for n in args.nets.split(",") if n.strip()]
    bad = [n for n in nets if n not in NETS]
    checks = [
        (not bad and nets, f"--nets {args.nets}: unknown net(s) {', '.join(bad) or '(none)'}; choose from {', '.join(NETS)}"),
        (1 <= args.seeds <= 100, f"--seeds {args.seeds}: give 1 to 100"),
        (10 <= args.duration <= 600, f"--duration {args.duration:g}: give 10 to 600 s"),
        (0 <= args.warmup <= 600, f"--warmup {args.warmup:g}: give 0 to 600 s"),
        (0.2 <= args.period <= 60, f"--period {args.period:g}: give 0.2 to 60 s"),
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
        fields = list(Result.__dataclass_fields__)
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in results:
            w.writerow({f: getattr(r, f) for f in fields})
    rows = table(results)
    text = markdown(rows)
    setting = (f"{len(args.nets)} nets x {args.seeds} seeds, {args.duration:g} s after a "
               f"{args.warmup:g} s warm-up, one SUMO vehicle every {args.period:g} s")
    (args.out / "roads.md").write_text(f"{setting}\n\n{text}\n")
    print(setting)
    print(text)
    for r in results:
        if not r.ok:
            print(f"{r.net} seed {r.seed}: failed: {r.error}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
