"""Traffic rules (docs/model.md, Traffic rules): the ego at traffic lights, stop and give-way
links, junctions kept clear, lane speed limits; other vehicles facing red owe their stop line."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aif_controller.model import belief as bf
from aif_controller.model import motor
from aif_controller.model.norms import STOP_TOLERANCE, norm_context
from aif_controller.model.params import DriverParams
from aif_controller.model.road import Road
from aif_controller.model.rules import (STOP_MARGIN, Rules, Seen, StopLine, stop_line_term,
                                        strictest)

from conftest import NETS, SCENARIOS, build_net, read_csv, run_cli

P = DriverParams()
SIGNAL_NET = NETS / "signal_crossing" / "signal_crossing.net.xml"
PRIORITY_NET = NETS / "priority_crossing" / "priority_crossing.net.xml"
STOP_X = -7.5  # the west_in stop line (x) of both crossings
L = 4.2
WEST_EAST = ("west_in", "east_out")


def ego_at(front_x: float, v: float) -> np.ndarray:
    """The ego eastbound on west_in with its front bumper at ``front_x``."""
    return np.array([front_x - L / 2, -1.75, 0.0, v, 0.0])


def signals(ego_char: str, other_char: str = "r") -> dict:
    """Live states: every west_in/east_in link ``ego_char``, every north/south link ``other_char``."""
    road = Road.from_net_file(SIGNAL_NET)
    out = {}
    for li, conns in enumerate(road.lane_conns):
        for c in conns:
            out[c.key] = ego_char if c.from_lane in ("west_in_0", "east_in_0") else other_char
    return out


# -- the preference term -------------------------------------------------------------------------
def test_stop_line_term_penalises_states_past_the_line_or_too_fast_to_stop_before_it():
    stop = StopLine(np.array([STOP_X, -1.75]), np.array([1.0, 0.0]), "red")
    states = np.array([
        ego_at(STOP_X - 0.1, 0.0),  # stopped at the line: fine
        ego_at(STOP_X + 0.1, 0.0),  # stopped past it
        ego_at(40.0, 5.0),  # beyond it
        ego_at(-60.0, 10.0),  # 52.5 m, 0.95 m/s^2 to stop: fine
        ego_at(STOP_X - 10.0, 10.0),  # 10 m at 10 m/s: 5 m/s^2 > row_comfort_decel
        ego_at(STOP_X - 20.0, 10.0),  # 2.5 m/s^2: fine
    ])
    g = stop_line_term(stop, states, L, P)
    assert g.tolist() == [0.0, P.g_stop_line, P.g_stop_line, 0.0, P.g_stop_line, 0.0]
    assert P.g_stop_line < 0
    assert np.all(stop_line_term(None, states, L, P) == 0.0)


def test_strictest_state_wins():
    assert strictest("GrG") == "r"
    assert strictest("Gy") == "y"
    assert strictest("MmG") == "m"
    assert strictest("") == ""


# -- the ego's decisions at a traffic light ---------------------------------------------------------
def decide(char: str, front_x: float, v: float, rules: Rules | None = None, others=()):
    road = Road.from_net_file(SIGNAL_NET)
    rules = rules or Rules(road, WEST_EAST, L)
    stop, v_limit = rules.update(ego_at(front_x, v), signals(char), list(others), P)
    return stop, v_limit, rules


def test_red_stops_the_ego_at_its_stop_line():
    stop, v_limit, _ = decide("r", -40.0, 10.0)
    assert stop is not None and stop.reason == "red"
    # the ego aims to stop STOP_MARGIN before the line
    assert stop.point[0] == pytest.approx(STOP_X - STOP_MARGIN)
    assert stop.direction @ [1, 0] == pytest.approx(1.0)
    assert v_limit == pytest.approx(13.89)  # the lane's speed limit
    # red-yellow is still red
    assert decide("u", -40.0, 10.0)[0].reason == "red"


def test_green_lets_the_ego_go():
    assert decide("G", -40.0, 10.0)[0] is None
    assert decide("G", -8.0, 10.0)[0] is None


def test_red_too_close_to_stop_even_at_full_braking_is_driven_through():
    # 10 m/s, 2 m before the line: 25 m/s^2 to stop > row_max_decel
    assert decide("r", STOP_X - 2.0, 10.0)[0] is None
    # ... but standing still at the line it waits
    assert decide("r", STOP_X - 0.3, 0.0)[0].reason == "red"


def test_a_front_rolled_over_the_line_at_red_stops_where_it_is():
    # roads benchmark, grid seed 8: the ego came to rest with its front a few centimetres past
    # the line; every policy then paid the stop-line term alike, the speed term made it roll on,
    # and above 0.5 m/s "cannot stop before the line" released the red: it entered on red
    for over, v in ((0.05, 0.2), (0.3, 0.7), (1.0, 2.0)):
        stop, _, _ = decide("r", STOP_X + over, v)
        assert stop is not None and stop.reason == "red", (over, v)
        # the line is where full braking stops the front: standing there costs nothing, rolling
        # on costs
        at = STOP_X + over + motor.stopping_distance(motor.MotorState(), v, P.row_max_decel, P)
        assert stop.point[0] == pytest.approx(at)
        standing, rolling = ego_at(at, 0.0), ego_at(at + 0.2, 0.0)
        assert stop_line_term(stop, np.stack([standing, rolling]), L, P).tolist() == [0.0, P.g_stop_line]
    # in the margin before the line, too, the line is the front
    assert decide("r", STOP_X - 0.2, 0.0)[0].point[0] == pytest.approx(STOP_X - 0.2)


def test_standing_with_the_front_at_the_line_placed_there_costs_nothing_at_any_heading():
    # roads benchmark, random seed 0: the ego stopped at red with its front 0.5 m before the
    # line, on a lane heading -1.16 rad at x = 1426 m; the line placed at its front came out
    # 1.7e-14 m behind the front, every policy, standing too, paid the stop-line term at every
    # step, and the ego, with a car closing in behind, drove through the red
    rng = np.random.default_rng(3)
    end = np.array([1426.37, 844.42])
    for _ in range(200):
        heading = rng.uniform(-np.pi, np.pi)
        d = np.array([np.cos(heading), np.sin(heading)])
        gap = rng.uniform(0.0, STOP_MARGIN)
        centre = end - (gap + 0.5 * L) * d
        state = np.array([*centre, heading, 0.0, 0.0])
        front = state[:2] + 0.5 * L * np.array([np.cos(state[2]), np.sin(state[2])])
        seen_gap = float((end - front) @ d)  # as Rules.update places the line
        stop = StopLine(end - (STOP_MARGIN + min(seen_gap - STOP_MARGIN, 0.0)) * d, d, "red")
        rolled = state.copy()
        rolled[:2] += 0.01 * d
        assert stop_line_term(stop, np.stack([state, rolled]), L, P).tolist() == [0.0, P.g_stop_line]


def test_yellow_stops_the_ego_only_when_it_can_stop_comfortably():
    # 10 m/s, 30 m: 1.7 m/s^2 <= row_comfort_decel
    assert decide("y", STOP_X - 30.0, 10.0)[0].reason == "yellow"
    # 10 m/s, 10 m: 5 m/s^2 > 3: drive on, and keep driving on when it turns red
    stop, _, rules = decide("y", STOP_X - 10.0, 10.0)
    assert stop is None
    assert decide("r", STOP_X - 5.0, 10.0, rules=rules)[0] is None
    # without that commitment, red at the same place would stop it
    assert decide("r", STOP_X - 8.0, 10.0)[0].reason == "red"


def test_ego_inside_the_junction_drives_on():
    assert decide("r", STOP_X + 3.0, 5.0)[0] is None


# -- give-way, stop and a blocked exit ------------------------------------------------------------
def test_give_way_link_yields_to_a_coming_foe_only():
    road = Road.from_net_file(PRIORITY_NET)
    route = ("south_in", "north_out")

    def minor_ego(front_y, v):
        return np.array([1.75, front_y - L / 2, np.pi / 2, v, 0.0])

    foe_near = Seen(np.array([-30.0, -1.75, 0.0, 10.0]), L)  # west_in, 2.5 s from its line
    foe_far = Seen(np.array([-140.0, -1.75, 0.0, 10.0]), L)  # 13 s away
    foe_stopped = Seen(np.array([-10.0, -1.75, 0.0, 0.0]), L)
    stop, _ = Rules(road, route, L).update(minor_ego(-30.0, 8.0), {}, [foe_near], P)
    assert stop is not None and stop.reason == "yield"
    assert stop.point[1] == pytest.approx(-7.5 - STOP_MARGIN)  # STOP_MARGIN before the line
    assert Rules(road, route, L).update(minor_ego(-30.0, 8.0), {}, [foe_far], P)[0] is None
    assert Rules(road, route, L).update(minor_ego(-30.0, 8.0), {}, [foe_stopped], P)[0] is None
    # the major road does not yield to the minor one
    major = Rules(road, WEST_EAST, L).update(ego_at(-30.0, 8.0), {},
                                             [Seen(np.array([1.75, -30.0, np.pi / 2, 10.0]), L)], P)
    assert major[0] is None


def test_a_give_way_taken_is_not_broken_off_where_the_ego_can_no_longer_stop_before_the_line():
    # roads benchmark, grid seed 6: the ego started up at a green without priority with no foe
    # within yield_gap; 0.4 s later, at 1 m/s with its front 0.26 m before the line and its foot
    # still on the accelerator, an oncoming foe came within yield_gap. The line the rule placed
    # could not be kept by any policy, and the ego rolled onto the junction under a yield rule
    road = Road.from_net_file(PRIORITY_NET)
    route = ("south_in", "north_out")
    line_y = -7.5

    def minor_ego(front_y, v):
        return np.array([1.75, front_y - L / 2, np.pi / 2, v, 0.0])

    foe = [Seen(np.array([-30.0, -1.75, 0.0, 10.0]), L)]  # west_in, 2.5 s from its line
    pulling = motor.MotorState(2.4, 1, 0)
    assert motor.stopping_distance(pulling, 1.0, P.row_max_decel, P) > 0.2
    rules = Rules(road, route, L)
    assert rules.update(minor_ego(line_y - 0.2, 1.0), {}, foe, P, pulling)[0] is None
    # taken: rolling on over the line, the foe coming does not stop it
    assert rules.update(minor_ego(line_y + 0.3, 1.5), {}, foe, P, pulling)[0] is None
    # a stop ends it: standing there, the ego waits with the line at its front
    stop, _ = rules.update(minor_ego(line_y + 0.3, 0.0), {}, foe, P, motor.MotorState(-2.0, -1, 0))
    assert stop is not None and stop.reason == "yield"
    assert stop.point[1] == pytest.approx(line_y + 0.3)
    # standing where it took the gap, it yields
    stop, _ = Rules(road, route, L).update(minor_ego(line_y - 0.2, 0.0), {}, foe, P)
    assert stop is not None and stop.reason == "yield" and stop.point[1] == pytest.approx(line_y - 0.2)
    # braking already, it can stop before the line: it yields, the line where it can stop
    braking = motor.MotorState(-4.8, -1, 0)
    reach = motor.stopping_distance(braking, 2.0, P.row_max_decel, P)
    assert 0.0 < reach < 0.4
    stop, _ = Rules(road, route, L).update(minor_ego(line_y - 0.4, 2.0), {}, foe, P, braking)
    assert stop is not None and stop.reason == "yield"
    assert stop.point[1] == pytest.approx(line_y - 0.4 + reach)


def test_the_room_before_the_line_ends_at_the_rear_of_a_vehicle_ahead_in_the_lane():
    # docs/model.md, Standing inside a junction: standing within line_standing_distance of the
    # line counts as in the junction only where no vehicle of the ego's lane is ahead of it
    road = Road.from_net_file(PRIORITY_NET)
    route = ("south_in", "north_out")

    def northbound(front_y, v=0.0, x=1.75):
        return np.array([x, front_y - L / 2, np.pi / 2, v, 0.0])

    rules = Rules(road, route, L)
    rules.update(northbound(-30.0), {}, [], P)
    assert rules.room == float("inf")
    ahead, behind = Seen(northbound(-10.0)[:4], L), Seen(northbound(-40.0)[:4], L)
    oncoming = Seen(np.array([-1.75, -20.0, -np.pi / 2, 0.0]), L)  # the other lane
    rules.update(northbound(-30.0), {}, [behind, oncoming, ahead], P)
    assert rules.room == pytest.approx(-7.5 - (-10.0 - L))  # from the line to its rear
    rules.update(northbound(-30.0), {}, [behind, oncoming], P)
    assert rules.room == float("inf")


def test_green_light_ego_stops_when_its_exit_is_blocked():
    queue = Seen(np.array([10.0, -1.75, 0.0, 0.0]), L)  # stopped just beyond the junction
    stop, _, _ = decide("G", -30.0, 10.0, others=[queue])
    assert stop is not None and stop.reason == "blocked"
    moving = Seen(np.array([10.0, -1.75, 0.0, 8.0]), L)
    assert decide("G", -30.0, 10.0, others=[moving])[0] is None
    far = Seen(np.array([40.0, -1.75, 0.0, 0.0]), L)
    assert decide("G", -30.0, 10.0, others=[far])[0] is None


# -- other vehicles: red is a norm ---------------------------------------------------------------
def test_a_vehicle_facing_red_owes_its_stop_line():
    road = Road.from_net_file(SIGNAL_NET)
    other = np.array([1.75, -40.0, np.pi / 2, 10.0])  # on south_in
    ego_far = np.array([-140.0, -1.75, 0.0, 10.0, 0.0])  # far from the junction
    red = norm_context(road, other, L, 1.72, ego_far, {}, 80.0, signals("G", "r"))
    green = norm_context(road, other, L, 1.72, ego_far, {}, 80.0, signals("r", "G"))
    unknown = norm_context(road, other, L, 1.72, ego_far, {}, 80.0, {})
    assert len(red.row_segs) and red.stop_s == pytest.approx(road.lane_end(road.lane_index("south_in_0")))
    assert len(green.row_segs) == 0 and len(unknown.row_segs) == 0


@pytest.mark.parametrize("net,ego_links", [(PRIORITY_NET, "priority"), (SIGNAL_NET, "red")])
def test_predictions_of_a_vehicle_that_owes_its_stop_line_stop_before_it(net, ego_links):
    """26 m before the line at 10 m/s (2.1 m/s^2 stops it): every particle of a compliant
    vehicle stops before the line within the 6 s horizon. Without the norm's own braking among
    the candidates, most of them ran the line: the walk's candidates could not brake enough."""
    road = Road.from_net_file(net)
    other = np.array([1.75, -33.5, np.pi / 2, 10.0])  # on south_in, the line at y = -7.5
    ego = np.array([-33.5, -1.75, 0.0, 10.0, 0.0])
    if ego_links == "priority":
        ctx = norm_context(road, other, 4.5, 1.8, ego, road.route_link(WEST_EAST), 80.0)
    else:
        ctx = norm_context(road, other, 4.5, 1.8, ego, {}, 80.0, signals("G", "r"))
    assert len(ctx.row_segs)
    front = []
    for seed in range(10):
        rng = np.random.default_rng(seed)
        b = bf.init_belief(other[:4], P, rng, 4.5, 1.8)
        traj = bf.predict(b, road, ctx, 1.0, P.horizon, P, rng)
        front.append(traj[:, :, 1].max() + 2.25)
    assert max(front) < -7.5 + STOP_TOLERANCE


def test_predictions_drifting_out_of_their_lane_still_stop_at_the_line():
    """A particle whose held steering angle carries it across its lane boundary scores a
    marginal lane violation whether it brakes for its line or runs it; the norms multiply, so
    braking still wins. With the stricter of the two norms (``min``) 14 % of these particles
    crossed the line within the horizon."""
    road = Road.from_net_file(PRIORITY_NET)
    other = np.array([1.75, -58.0, np.pi / 2, 10.0])  # on south_in, 50.5 m before the line
    ego = np.array([-54.75, -1.75, 0.0, 10.0, 0.0])
    ctx = norm_context(road, other, L, 1.72, ego, road.route_link(WEST_EAST), 80.0)
    crossed, drifted = 0, 0
    for seed in range(10):
        rng = np.random.default_rng(seed)
        b = bf.init_belief(other, P, rng, L, 1.72)
        b.particles[:, 4] += rng.normal(0.0, 0.03, len(b.particles))  # steering angles
        traj = bf.predict(b, road, ctx, 1.0, P.horizon, P, rng)
        crossed += int((traj[:, :, 1].max(axis=1) + L / 2 > -7.5 + STOP_TOLERANCE).sum())
        drifted += int((np.abs(traj[:, -1, 0] - 1.75) > 1.0).sum())
    assert drifted > 50, "the test needs particles that leave their lane"
    assert crossed == 0, f"{crossed} particles ran the line"


# -- runs through SUMO -----------------------------------------------------------------------------
RED_FIRST = """<additional>
  <!-- west_in and east_in red for the first 16 s, then green -->
  <tlLogic id="centre" type="static" programID="red_first" offset="0">
    <phase duration="16" state="GGgrrrGGgrrr"/>
    <phase duration="40" state="rrrGGgrrrGGg"/>
  </tlLogic>
</additional>
"""
EGO_ONLY = """<routes>
  <vType id="car" length="4.2" width="1.72" maxSpeed="15" sigma="0" speedFactor="1" speedDev="0"/>
  <vehicle id="ego" type="car" depart="0" departPos="87.1" departSpeed="10">
    <route edges="west_in east_out"/>
    <param key="aif.controller" value="active_inference"/>
  </vehicle>
</routes>
"""
GREEN_AT = 16.0


def config(tmp_path: Path, net: Path, routes: str, end: float, additional: str | None = None) -> Path:
    (tmp_path / "r.rou.xml").write_text(routes)
    extra = ""
    if additional:
        (tmp_path / "tl.add.xml").write_text(additional)
        extra = '<additional-files value="tl.add.xml"/>'
    cfg = tmp_path / "r.sumocfg"
    cfg.write_text(f"""<configuration>
  <input><net-file value="{net}"/><route-files value="r.rou.xml"/>{extra}</input>
  <time><begin value="0"/><end value="{end}"/><step-length value="0.1"/></time>
</configuration>""")
    return cfg


def batch(cfg: Path, out: Path, runs: int) -> dict[int, list[dict]]:
    proc = run_cli("batch", cfg, "--runs", runs, "--jobs", 2, "--out", out, "--no-progress",
                   timeout=900)
    assert proc.returncode == 0, proc.stderr
    traces = {}
    for seed in range(runs):
        (run_dir,) = list(out.glob(f"runs/*/*/seed{seed}"))
        traces[seed] = read_csv(run_dir / "trace.csv")
    return traces


def test_ego_stops_at_red_and_goes_at_green_seeds_0_to_9(tmp_path):
    cfg = config(tmp_path, SIGNAL_NET, EGO_ONLY, end=24.0, additional=RED_FIRST)
    for seed, rows in batch(cfg, tmp_path / "out", 10).items():
        t = np.array([float(r["time"]) for r in rows])
        x = np.array([float(r["ego_x"]) for r in rows])
        v = np.array([float(r["ego_speed"]) for r in rows])
        front = x + L / 2
        red = t < GREEN_AT
        assert front[red].max() <= STOP_X + 0.3, f"seed {seed} crossed the line at red"
        assert v[red].min() < 1.0, f"seed {seed} did not stop for the red light"
        assert front[red].max() > STOP_X - 12.0, f"seed {seed} stopped far short of the line"
        # at green it drives through the junction
        assert front[-1] > 15.0, f"seed {seed} did not go at green"


def test_red_light_runner_compliant_has_no_collision(tmp_path):
    cfg = SCENARIOS / "red_light_runner" / "compliant.sumocfg"
    proc = run_cli("batch", cfg, "--runs", 2, "--jobs", 2, "--out", tmp_path, "--no-progress",
                   timeout=900)
    assert proc.returncode == 0, proc.stderr
    rows = read_csv(tmp_path / "summary.csv")
    assert len(rows) == 2
    assert all(r["outcome"] != "collision" for r in rows), [r["outcome"] for r in rows]
    # the ego keeps its green: it crosses before the red-facing car moves
    assert all(float(r["min_distance"]) > 2.0 for r in rows)


STRAIGHT_NODES = """<nodes>
  <node id="a" x="0" y="0"/><node id="b" x="120" y="0" type="priority"/>
  <node id="c" x="400" y="0"/>
</nodes>"""
STRAIGHT_EDGES = """<edges>
  <edge id="fast" from="a" to="b" numLanes="1" speed="14"/>
  <edge id="slow" from="b" to="c" numLanes="1" speed="7"/>
</edges>"""


def test_desired_speed_follows_the_lane_speed_limit(tmp_path):
    build_net(tmp_path, STRAIGHT_NODES, STRAIGHT_EDGES, None, "--offset.disable-normalization",
              name="s")
    routes = EGO_ONLY.replace('departPos="87.1" departSpeed="10"', 'departPos="10" departSpeed="6"')
    routes = routes.replace("west_in east_out", "fast slow")
    cfg = config(tmp_path, tmp_path / "s.net.xml", routes, end=24.0)
    proc = run_cli("run", cfg, "--out", tmp_path / "out", timeout=300)
    assert proc.returncode == 0, proc.stderr
    rows = read_csv(tmp_path / "out" / "trace.csv")
    speed = {lane: [float(r["ego_speed"]) for r in rows if r["ego_lane"] == lane]
             for lane in ("fast_0", "slow_0")}
    # from its departure speed (6 m/s) up towards the first lane's 14 m/s ...
    assert max(speed["fast_0"]) > 10.0, speed["fast_0"]
    # ... and down to the next lane's 7 m/s
    settled = speed["slow_0"][-25:]
    assert len(speed["slow_0"]) > 50 and max(abs(v - 7.0) for v in settled) < 0.7, settled


STOP_NODES = """<nodes>
  <node id="c" x="0" y="0" type="priority_stop"/>
  <node id="w" x="-150" y="0"/><node id="e" x="150" y="0"/>
  <node id="s" x="0" y="-150"/><node id="n" x="0" y="150"/>
</nodes>"""
STOP_EDGES = """<edges>
  <edge id="w_in" from="w" to="c" priority="3" numLanes="1" speed="13.89"/>
  <edge id="e_out" from="c" to="e" priority="3" numLanes="1" speed="13.89"/>
  <edge id="s_in" from="s" to="c" priority="1" numLanes="1" speed="13.89"/>
  <edge id="n_out" from="c" to="n" priority="1" numLanes="1" speed="13.89"/>
</edges>"""


def test_ego_comes_to_a_full_stop_at_a_stop_link_then_goes(tmp_path):
    build_net(tmp_path, STOP_NODES, STOP_EDGES, None, "--offset.disable-normalization", name="c")
    road = Road.from_net_file(tmp_path / "c.net.xml")
    states = {c.state for c in road.lane_conns[road.lane_index("s_in_0")]}
    assert states == {"s"}, states
    line_y = road.seg_b[road.lane_segments(road.lane_index("s_in_0"))[-1]][1]
    routes = EGO_ONLY.replace('departPos="87.1" departSpeed="10"', 'departPos="100" departSpeed="8"')
    routes = routes.replace("west_in east_out", "s_in n_out")
    # 30 s: the approach is slow (docs/model.md, Traffic rules, known limit), the line reached
    # after about 17 s
    cfg = config(tmp_path, tmp_path / "c.net.xml", routes, end=30.0)
    proc = run_cli("run", cfg, "--out", tmp_path / "out", timeout=300)
    assert proc.returncode == 0, proc.stderr
    rows = read_csv(tmp_path / "out" / "trace.csv")
    y = np.array([float(r["ego_y"]) for r in rows]) + L / 2
    v = np.array([float(r["ego_speed"]) for r in rows])
    before = y <= line_y + 0.3
    assert before.any() and (~before).any(), "never reached or never crossed the stop line"
    first_past = int(np.argmax(~before))
    assert v[:first_past].min() < 0.3, "crossed the stop line without stopping"
    assert y[:first_past].max() > line_y - 4.0
    assert y[-1] > line_y + 10.0  # went on after stopping
