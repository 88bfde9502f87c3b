"""The traffic rules the net encodes, on the ego's side: signals, stop and give-way links, keeping
junctions clear, and the lanes' speed limits (``docs/model.md``, Traffic rules).

A rule that tells the ego to wait becomes a :class:`StopLine`: the end of its approach lane. The
preference term :func:`stop_line_term` penalises every predicted state whose front bumper is past
that line, or that is too fast to stop before it comfortably, ``g_stop_line`` per step, so a
policy that crosses it early pays for every remaining step of the horizon, and one that stops
before it pays nothing. Which line is active is decided
once per planning step, from the ego's present state, by :class:`Rules` (the one part with
memory: a yellow it decided to drive through, a stop sign it has already stopped at).

Signal characters are SUMO's (``r`` red, ``u`` red-yellow, ``y`` yellow, ``G`` / ``g`` green with
/ without priority, ``s`` stop, ``o`` / ``O`` off); link states of unsignalised junctions likewise
(``M`` major, ``m`` minor, ``s`` stop, ``w`` all-way stop, ``=`` right before left).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from . import motor
from .params import DriverParams
from .road import SIGNAL_RED, Link, Road

SIGNAL_YELLOW = frozenset("y")
STOP_STATES = frozenset("s")
#: links that yield to their prohibitors (minor, all-way stop, green without priority, signal
#: off and blinking, right before left)
GIVE_WAY_STATES = frozenset("mwgo=")
#: the ego counts as having entered the junction once its front is this far past the line (m)
ENTERED = 2.0
#: the ego stops with its front this far before a line it must stop at (m), so that the metre
#: by metre approach of a stop does not end with the nose over the line
STOP_MARGIN = 0.5
#: a front less than this (m) past a line is at it: the line placed at the ego's front (below)
#: is computed back from the front with a rounding error of about 1e-14 m, and a standing ego
#: whose front came out that far past it paid the stop-line term as if it rolled over the line
LINE_TOLERANCE = 1e-6
#: a stop at a stop link counts when the ego is this slow (m/s) within this distance of the line (m)
STOPPED_SPEED = 0.3
STOPPED_GAP = 3.0
#: exit room the ego needs beyond the junction: its length plus this margin (m)
EXIT_MARGIN = 2.0
#: a vehicle on the exit slower than this (m/s) leaves no room there
EXIT_SLOW = 3.0
#: a foe on the junction area whose heading differs from the ego's by more than this (rad) is
#: crossing it
CROSSING_ANGLE = np.radians(45.0)
#: a vehicle slower than this (m/s) on the junction's internal lanes the ego's link drives
#: through, or within OCCUPIED_MARGIN (m) of their half width, stands in the ego's way there
OCCUPIED_SLOW = 1.0
OCCUPIED_MARGIN = 1.0
#: the ego's gap to a foe must cover the time it needs to clear the junction, pulling away at
#: this acceleration (m/s^2), plus CLEAR_MARGIN (s)
CLEAR_ACCEL = 1.5
CLEAR_MARGIN = 1.0
#: a vehicle faster than this (m/s) on the internal lane of a foe link is crossing the ego's path
CROSSING_SPEED = 0.5

# most restrictive first: the state the ego obeys when several links lead to its next edge
_ORDER = "rusywmgo=GMO"


@dataclass(frozen=True)
class StopLine:
    """A line the ego must not cross: ``point`` (2,) on it, ``direction`` (2,) the unit vector
    of travel across it, and why (``red``, ``yellow``, ``stop``, ``yield``, ``crossing``,
    ``blocked``)."""

    point: np.ndarray
    direction: np.ndarray
    reason: str


def stop_line_term(stop: StopLine | None, states, length: float, params: DriverParams) -> np.ndarray:
    """``g_stop_line`` (≤ 0) for states (N, >=4) that violate ``stop``, else 0 (N,).

    A state violates the line when its front bumper is past it (by more than ``LINE_TOLERANCE``),
    or when it is too fast to stop
    before it at ``row_comfort_decel`` (``v^2 / (2 gap)`` larger). The second clause makes the ego
    approach a stop line at its speed and brake as a driver does; with the first alone it would
    only keep the line beyond its horizon and creep towards it (``docs/model.md``).
    """
    states = np.asarray(states, float)
    if stop is None:
        return np.zeros(len(states))
    front = states[:, :2] + 0.5 * length * np.stack([np.cos(states[:, 2]), np.sin(states[:, 2])], -1)
    gap = (stop.point - front) @ stop.direction
    v = np.maximum(states[:, 3], 0.0)
    too_fast = v * v > 2.0 * params.row_comfort_decel * np.maximum(gap, 0.0)
    bad = (gap < -LINE_TOLERANCE) | (too_fast & (v > STOPPED_SPEED))
    return np.where(bad, params.g_stop_line, 0.0)


def link_state(link: Link, signals) -> str:
    """The live state of ``link``: the signal's if a traffic light reports one, else the net's."""
    return signals.get(link.key, link.state) if signals else link.state


def strictest(states) -> str:
    """The most restrictive of SUMO link/signal states (``r`` before ``y`` before ``G``...)."""
    states = [c for c in states if c]
    if not states:
        return ""
    return min(states, key=lambda c: _ORDER.index(c) if c in _ORDER else len(_ORDER))


@dataclass(frozen=True)
class Seen:
    """Another vehicle as the rules see it: state (>= 4,) x, y, theta, v and its length (m)."""

    state: np.ndarray
    length: float


class Rules:
    """The ego's rule state over one run on ``route`` (edge ids).

    :meth:`update` returns the active stop line (or None) and the speed limit of the ego's lane.
    """

    def __init__(self, road: Road, route: tuple[str, ...], length: float):
        self.road = road
        self.route = tuple(route)
        self.length = float(length)
        self.k = 0  # index in the route of the edge the ego was last seen on
        self.v_limit = float("nan")  # speed limit of the last normal lane the ego was on (m/s)
        self.committed: set[tuple[str, str]] = set()  # links it drives through on yellow
        self.stopped: set[tuple[str, str]] = set()  # stop links it has stopped at
        self.crossing: set[tuple[str, str]] = set()  # give-way links it can no longer stop before
        self.reason = ""  # why the ego waits at this step ("" when it does not)
        self.link_state = ""  # live state of the ego's link into the next junction ("" if none)
        #: the room (m) before the ego's line that no perceived vehicle ahead of it on its lane
        #: takes: from the line back to the rear of the nearest such vehicle (inf: none)
        self.room = float("inf")

    def _route_lane(self, ego_state) -> int:
        lane = self.road.lane_at(ego_state[:2], float(ego_state[2]))
        if lane < 0:
            return -1
        if not self.route:
            return lane
        edge = self.road.lane_edge[lane]
        if self.road.lane_internal[lane]:
            return lane
        for k in range(self.k, len(self.route)):
            if self.route[k] == edge:
                self.k = k
                return lane
        return -1

    def update(self, ego_state, signals, others: list[Seen], params: DriverParams,
               pedals: motor.MotorState = motor.MotorState()) -> tuple[StopLine | None, float]:
        """``pedals``: the driver's pedal state (its stopping distance, ``docs/model.md``,
        Traffic rules of the ego)."""
        road = self.road
        ego_state = np.asarray(ego_state, float)
        self.reason = ""
        self.link_state = ""
        self.room = float("inf")
        lane = self._route_lane(ego_state)
        if lane < 0 or road.lane_internal[lane]:
            return None, self.v_limit  # off the route, or on the junction: drive on
        self.v_limit = float(road.lane_speed[lane])
        links = self._links(lane)
        if not links:
            return None, self.v_limit
        segs = road.lane_segments(lane)
        point, direction = road.seg_b[segs[-1]], road.seg_dir[segs[-1]]
        front = _bumper(ego_state, self.length, 1.0)
        gap = float((point - front) @ direction)
        if gap < -ENTERED:
            return None, self.v_limit
        self.room = self._room(lane, point, direction, gap, others)
        v = max(float(ego_state[3]), 0.0)
        # how far the front travels before it stands, braking at row_max_decel from now on
        reach = motor.stopping_distance(pedals, v, params.row_max_decel, params)
        need = v * v / (2.0 * max(gap, 1e-3)) if v > 0.5 else 0.0  # deceleration to stop at the line
        # at red the ego drives on only if even row_max_decel would not stop it before it counts
        # as having entered: a car whose front rolled a little over the line stops there
        need_red = v * v / (2.0 * max(gap + ENTERED, 1e-3))
        own = [c for c in links if c.from_lane == road.lane_ids[lane]] or links
        state = strictest(link_state(c, signals) for c in own)
        self.link_state = state
        key = own[0].key
        reason = ""
        if state in SIGNAL_RED:
            if key not in self.committed and need_red <= params.row_max_decel:
                reason = "red"
        elif state in SIGNAL_YELLOW:
            if key not in self.committed:
                if need <= params.row_comfort_decel:
                    reason = "yellow"
                else:
                    self.committed.add(key)
        else:
            self.committed.discard(key)
            if state in STOP_STATES and key not in self.stopped:
                if v < STOPPED_SPEED and gap < STOPPED_GAP:
                    self.stopped.add(key)
                else:
                    reason = "stop"
            if not reason and (state in GIVE_WAY_STATES or state in STOP_STATES):
                # a driver who can no longer stop before the line has taken the gap: a foe
                # that comes within yield_gap after that does not stop it (a stop ends that)
                if v < STOPPED_SPEED:
                    self.crossing.discard(key)
                elif reach > max(gap, 0.0) + LINE_TOLERANCE:
                    self.crossing.add(key)
                if key not in self.crossing and self.foe_coming(own, signals, others, params,
                                                                ego_state, gap):
                    reason = "yield"
        # a careful driver whatever the link: it does not enter while a foe crosses its path
        # there, nor while its way through the junction is taken (docs/model.md, Junctions)
        # (where the ego can still stop comfortably: a foe that appears later is the collision
        # and safety preferences' to brake for)
        if not reason and key not in self.crossing and need <= params.row_comfort_decel \
                and gap > 0.0 and self._foe_crossing(own, others):
            reason = "crossing"
        if not reason and self._path_blocked(own, others, signals):
            reason = "blocked"
        if not reason:
            return None, self.v_limit
        self.reason = reason
        # STOP_MARGIN before the line, or nearer it where the ego cannot stop that soon (at red
        # up to ENTERED past it); a front already past that cannot back up: the line is where
        # the front is, so that standing costs nothing and rolling on costs as crossing does
        farthest = gap + ENTERED if reason == "red" else gap  # the line at most this far ahead
        ahead = max(gap - STOP_MARGIN, min(reach, farthest), 0.0)  # the line ahead of the front (m)
        shift = gap - ahead
        return StopLine(point - shift * direction, direction.copy(), reason), self.v_limit

    def _room(self, lane: int, point, direction, gap: float, others: list[Seen]) -> float:
        """From the line (``point``, ``direction``) back to the rear of the nearest vehicle on
        the ego's ``lane`` between the ego's front (``gap`` before the line) and the line (m,
        at least 0; inf: none)."""
        room = float("inf")
        for o in others:
            s = np.asarray(o.state, float)
            rear = _bumper(s, o.length, -1.0)
            r = float((point - rear) @ direction)
            # the lane last: it costs what the rest of the test costs many times over
            if r < gap and self.road.lane_at(s[:2], float(s[2])) == lane:
                room = min(room, max(r, 0.0))
        return room

    def _links(self, lane: int) -> list[Link]:
        """The links from the ego's edge to the next edge of its route (every link without a route)."""
        road = self.road
        if not self.route:
            return list(road.lane_conns[lane])
        if self.k + 1 >= len(self.route):
            return []
        nxt = self.route[self.k + 1]
        out = []
        for li in road.lane_siblings[lane]:
            for c in road.lane_conns[li]:
                to = road.lane_index(c.to_lane)
                if to >= 0 and road.lane_edge[to] == nxt:
                    out.append(c)
        return out

    def clear_time(self, links: list[Link], gap: float, v: float, v_limit: float) -> float:
        """The time (s) the ego needs from its present speed ``v`` (m/s), ``gap`` (m) before the
        line, to have its rear past the end of the junction's internal lanes of ``links``:
        pulling away at ``CLEAR_ACCEL`` up to ``v_limit``."""
        road = self.road
        via = max((sum(road.lane_length[road.lane_index(l)] for l in c.via
                       if road.lane_index(l) >= 0) for c in links), default=0.0)
        d = max(gap, 0.0) + float(via) + self.length
        v = max(v, 0.0)
        top = max(v_limit if np.isfinite(v_limit) else v, v, 1.0)
        t_top = (top - v) / CLEAR_ACCEL
        d_top = v * t_top + 0.5 * CLEAR_ACCEL * t_top * t_top
        if d <= d_top:
            return float((-v + np.sqrt(v * v + 2.0 * CLEAR_ACCEL * d)) / CLEAR_ACCEL)
        return float(t_top + (d - d_top) / top)

    def foe_coming(self, links: list[Link], signals, others: list[Seen], params: DriverParams,
                    ego_state, gap: float = 0.0) -> bool:
        """Is a vehicle with the right of way over the ego's link coming (within ``yield_gap``
        s of its stop line, or within the time the ego needs to clear the junction
        (:meth:`clear_time`) plus ``CLEAR_MARGIN``, and not facing red) or crossing the
        junction?"""
        road = self.road
        need = max(params.yield_gap,
                   self.clear_time(links, gap, float(ego_state[3]), self.v_limit) + CLEAR_MARGIN)
        prohibitors = {}
        for link in links:
            for key in link.prohibitors:
                prohibitors.setdefault(key[0], []).append(key)
        if not prohibitors:
            return False
        junction = road.lane_to_junction[road.lane_index(links[0].from_lane)]
        area = road.junctions[junction].area if junction >= 0 else None
        for o in others:
            s = np.asarray(o.state, float)
            if s[3] < 0.5:
                continue
            lane = road.lane_at(s[:2], float(s[2]))
            if lane < 0:
                continue
            lid = road.lane_ids[lane]
            if road.lane_internal[lane]:
                if area is not None and shapely.contains_xy(area, s[0], s[1]) and \
                        abs(_wrap(s[2] - ego_state[2])) > CROSSING_ANGLE:
                    return True
                continue
            keys = prohibitors.get(lid)
            if not keys:
                continue
            conns = {c.key: c for c in road.lane_conns[lane]}
            live = [link_state(conns[k], signals) for k in keys if k in conns]
            if live and all(c in SIGNAL_RED for c in live):
                continue
            segs = road.lane_segments(lane)
            end, d = road.seg_b[segs[-1]], road.seg_dir[segs[-1]]
            front = _bumper(s, o.length, 1.0)
            gap = float((end - front) @ d)
            if gap < -ENTERED:
                continue
            if gap / s[3] <= need:
                return True
        return False

    def _foe_crossing(self, links: list[Link], others: list[Seen]) -> bool:
        """Is a vehicle moving on the internal lanes of a link whose path crosses or merges with
        the ego's (``Link.foes``)?"""
        road = self.road
        own = {c.key for c in links}
        foe_keys = {k for c in links for k in c.foes} - own
        if not foe_keys:
            return False
        foe_via = set()
        for key in foe_keys:
            li = road.lane_index(key[0])
            if li < 0:
                continue
            for c in road.lane_conns[li]:
                if c.key == key:
                    foe_via.update(c.via)
        if not foe_via:
            return False
        for o in others:
            s = np.asarray(o.state, float)
            if s[3] < CROSSING_SPEED:
                continue
            lane = road.lane_at(s[:2], float(s[2]))
            if lane >= 0 and road.lane_ids[lane] in foe_via:
                return True
        return False

    def _path_blocked(self, links: list[Link], others: list[Seen], signals=None) -> bool:
        """Is the ego's way through the junction taken: a standing vehicle on (or reaching into)
        the internal lanes of its link, a slow vehicle near the start of the lane the link
        leads to, or an exit lane too short for the ego that ends at a red light on its route,
        leaving the ego no room beyond the junction?"""
        road = self.road
        exits = {road.lane_index(c.to_lane) for c in links} - {-1}
        vias = {road.lane_index(l) for c in links for l in c.via} - {-1}
        room = self.length + EXIT_MARGIN
        after = self.route[self.k + 2] if self.k + 2 < len(self.route) else None
        for li in exits:
            if road.lane_end(li) - road.lane_offset[li] >= room or after is None:
                continue
            onward = [c for c in road.lane_conns[li]
                      if road.lane_index(c.to_lane) >= 0
                      and road.lane_edge[road.lane_index(c.to_lane)] == after]
            if onward and strictest(link_state(c, signals) for c in onward) in SIGNAL_RED:
                return True
        for o in others:
            s = np.asarray(o.state, float)
            if s[3] >= EXIT_SLOW:
                continue
            for li in exits:
                segs = road.lane_segments(li)
                dist, along = road.frame(s[None, :2], segs)
                k = int(np.argmin(dist[0]))
                if dist[0, k] <= road.seg_half_width[segs[k]] and along[0, k] - 0.5 * o.length < room:
                    return True
            if s[3] >= OCCUPIED_SLOW:
                continue
            for li in vias:
                segs = road.lane_segments(li)
                dist, _ = road.frame(s[None, :2], segs)
                if float(dist.min()) <= float(road.seg_half_width[segs].max()) + OCCUPIED_MARGIN:
                    return True
        return False


def _bumper(state, length: float, side: float) -> np.ndarray:
    """The middle of the front (``side`` 1) or rear (-1) bumper of a vehicle ``state`` (>= 3,)
    x, y, theta of its centre, ``length`` (m) long."""
    return state[:2] + side * 0.5 * length * np.array([np.cos(state[2]), np.sin(state[2])])


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi
