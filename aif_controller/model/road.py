"""Road geometry and regulation, read from a SUMO network through sumolib.

The driver model sees the world through this module only: lane centrelines, widths and directions,
the drivable area, and the right of way at junctions (SUMO link states). Points are projected onto
lane segments with numpy; shapely is used for the junction areas.

Array conventions: ``points`` (N, 2) in metres, headings in rad (mathematical convention).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from . import centreline, kernels
from .kernels.frame import lane_foot_arrays
from .kinematics import wrap_angle

#: lanes whose ends have no connection are extended by this much (m), so that the road does not
#: seem to end at the border of the network
DEAD_END_EXTENSION = 500.0
#: a lane is "aligned" with a vehicle whose heading differs from the lane's by at most this (rad)
ALIGNED = math.radians(60.0)
COS_ALIGNED = math.cos(ALIGNED)
#: link states that must yield (SUMO: minor, stop, all-way stop); "=" yields to the right
YIELD_STATES = frozenset("msw")
MAJOR_STATES = frozenset("MO")
#: traffic-light states that forbid entering the junction (red, red-yellow)
SIGNAL_RED = frozenset("ru")


@dataclass(frozen=True)
class Link:
    """One connection of a lane through a junction (SUMO's ``<connection>``).

    ``to_lane``: the lane it leads to; ``state``: the net's static link state (``M``, ``m``,
    ``s``, ``w``, ``=``, ``O``, ``o``...; a traffic light's live state replaces it, see
    ``docs/model.md``, Traffic rules); ``tls``: the id of the traffic light that controls it ("" if
    none); ``prohibitors``: the (incoming lane, outgoing lane) keys of the links of the same
    junction that have the right of way over this one (SUMO's ``<request>`` ``response``).
    """

    from_lane: str
    to_lane: str
    state: str
    tls: str
    prohibitors: tuple[tuple[str, str], ...]
    #: the (incoming lane, outgoing lane) keys of every link of the junction whose path crosses or
    #: merges with this one's (``<request>`` ``foes``), the prohibitors among them
    foes: tuple[tuple[str, str], ...] = ()
    #: the junction's internal lanes this link drives through, in order
    via: tuple[str, ...] = ()

    @property
    def key(self) -> tuple[str, str]:
        return (self.from_lane, self.to_lane)


@dataclass(frozen=True)
class RouteEnd:
    """Where the ego's trip ends: the line across its route's last edge at SUMO's arrival
    position (``docs/model.md``, The end of the route).

    ``point`` (2,) on the centreline of the edge's first lane, ``direction`` (2,) the unit vector
    of travel there, ``half_width`` (m) how far from ``point`` across the edge the line reaches.
    """

    point: np.ndarray
    direction: np.ndarray
    half_width: float

    #: a front bumper at most this far (m) past the line has just crossed it (a planning step
    #: covers less than this at any speed the model allows)
    DEPTH = 15.0

    def reached(self, states, length: float) -> np.ndarray:
        """(...,) True where states (..., >=3) have the front bumper past the line, within the
        edge's width and at most ``DEPTH`` beyond it."""
        states = np.asarray(states, float)
        th = states[..., 2]
        fx = states[..., 0] + 0.5 * length * np.cos(th) - self.point[0]
        fy = states[..., 1] + 0.5 * length * np.sin(th) - self.point[1]
        along = fx * self.direction[0] + fy * self.direction[1]
        across = fy * self.direction[0] - fx * self.direction[1]
        return (along >= 0.0) & (along <= self.DEPTH) & (np.abs(across) <= self.half_width)


@dataclass(frozen=True)
class Junction:
    id: str
    centre: np.ndarray  # (2,)
    radius: float  # radius of the junction area's bounding circle (m)
    area: shapely.Polygon


class Road:
    """Lanes of a SUMO network as flat segment arrays.

    Attributes: ``lane_ids`` (NL,), ``lane_width`` (NL,), ``lane_internal`` (NL,) bool,
    ``lane_to_junction`` (NL,) index into ``junctions`` (-1 for internal lanes), ``lane_links``
    (NL,) link-state strings of each lane's connections; segments ``seg_a``, ``seg_b`` (K, 2),
    ``seg_lane`` (K,), ``seg_s0`` (K,) arc length of the segment start along its lane,
    ``seg_dir`` (K, 2) unit vectors, ``seg_len`` (K,), ``seg_heading`` (K,); ``lane_edge`` (NL,)
    edge ids, ``lane_speed`` (NL,) speed limits (m/s), ``lane_conns`` (NL,) lists of
    :class:`Link`.
    """

    def __init__(self, net, source: str = "<net>"):
        # Over 80 lines: one pass over the net's lanes fills a dozen lists that must stay
        # aligned lane by lane and segment by segment (the junctions are read apart)
        self.source = source
        self.lane_ids: list[str] = []
        widths, internal, to_junction, links, offsets = [], [], [], [], []
        seg_a, seg_b, seg_lane, seg_s0, seg_kappa = [], [], [], [], []
        self.junctions = _junctions(net)
        junction_index = {j.id: k for k, j in enumerate(self.junctions)}
        # the junctions' circles as arrays, for the tests of every junction at once
        self._junction_centre = np.array([j.centre for j in self.junctions]).reshape(-1, 2)
        self._junction_radius = np.array([j.radius for j in self.junctions], dtype=float)
        self._lane_index: dict[str, int] = {}
        successors: list[list[str]] = []
        edge_of: list[str] = []
        speeds: list[float] = []
        self.lane_conns: list[list[Link]] = []
        prohibitors, foes = _requests(net)
        for edge in net.getEdges(withInternal=True):
            is_internal = edge.getFunction() == "internal"
            for lane in edge.getLanes():
                if not lane.allows("passenger"):
                    continue
                shape, kappa = centreline.smooth([p[:2] for p in lane.getShape()],
                                                 centreline.lane_offset(lane.getWidth()))
                if len(shape) < 2:
                    continue
                outgoing = lane.getOutgoing()
                offset = 0.0
                if not is_internal:
                    if not outgoing:
                        d = shape[-1] - shape[-2]
                        shape = np.vstack([shape, shape[-1] + DEAD_END_EXTENSION * d / np.linalg.norm(d)])
                        kappa = np.append(kappa, 0.0)
                    if not lane.getIncoming():
                        d = shape[1] - shape[0]
                        shape = np.vstack([shape[0] - DEAD_END_EXTENSION * d / np.linalg.norm(d), shape])
                        kappa = np.insert(kappa, 0, 0.0)
                        offset = DEAD_END_EXTENSION
                offsets.append(offset)
                li = len(self.lane_ids)
                self._lane_index[lane.getID()] = li
                self.lane_ids.append(lane.getID())
                widths.append(lane.getWidth())
                internal.append(is_internal)
                to_junction.append(-1 if is_internal else junction_index.get(edge.getToNode().getID(), -1))
                links.append("".join(c.getState() or "" for c in outgoing))
                successors.append([c.getViaLaneID() or c.getToLane().getID() for c in outgoing])
                edge_of.append(edge.getID())
                speeds.append(float(lane.getSpeed()))
                self.lane_conns.append([] if is_internal else [
                    Link(lane.getID(), c.getToLane().getID(), c.getState() or "", c.getTLSID() or "",
                         prohibitors.get((lane.getID(), c.getToLane().getID()), ()),
                         foes.get((lane.getID(), c.getToLane().getID()), ()), _via(net, c))
                    for c in outgoing])
                s = 0.0
                for a, b, k in zip(shape[:-1], shape[1:], kappa):
                    length = float(np.linalg.norm(b - a))
                    if length < 1e-6:
                        continue
                    seg_a.append(a)
                    seg_b.append(b)
                    seg_lane.append(li)
                    seg_s0.append(s)
                    seg_kappa.append(k)
                    s += length
        if not seg_a:
            raise ValueError(f"{source}: the network has no lane a passenger car may use")
        self.lane_width = np.asarray(widths, dtype=float)
        #: arc length (m) at which each lane's own shape starts (a lane without incoming lanes
        #: is extended backwards by DEAD_END_EXTENSION)
        self.lane_offset = np.asarray(offsets, dtype=float)
        self.lane_internal = np.asarray(internal, dtype=bool)
        self.lane_to_junction = np.asarray(to_junction, dtype=int)
        self.lane_links = links
        self.seg_a = np.asarray(seg_a, dtype=float)
        self.seg_b = np.asarray(seg_b, dtype=float)
        self.seg_lane = np.asarray(seg_lane, dtype=int)
        self.seg_s0 = np.asarray(seg_s0, dtype=float)
        #: the curvature (1/m, + to the left) of the lane's path along each segment
        #: (:func:`.centreline.smooth`: 0 on a straight, 1/R on the chords of a rounded corner)
        self.seg_kappa = np.asarray(seg_kappa, dtype=float)
        d = self.seg_b - self.seg_a
        self.seg_len = np.hypot(d[:, 0], d[:, 1])
        self.seg_dir = d / self.seg_len[:, None]
        self.seg_heading = np.arctan2(d[:, 1], d[:, 0])
        self.seg_half_width = 0.5 * self.lane_width[self.seg_lane]
        self.lane_length = np.zeros(len(self.lane_ids))
        np.maximum.at(self.lane_length, self.seg_lane, self.seg_s0 + self.seg_len)
        #: lanes a vehicle may enter from each lane (junction lanes included), and the lanes of
        #: the same edge (where a lane change leads)
        self.lane_next = [[self._lane_index[t] for t in succ if t in self._lane_index] for succ in successors]
        by_edge: dict[str, list[int]] = {}
        for li, eid in enumerate(edge_of):
            by_edge.setdefault(eid, []).append(li)
        self.lane_siblings = [by_edge[eid] for eid in edge_of]
        self._edge_lanes = by_edge  # edge id -> its lanes (passenger lanes only)
        self.lane_edge = edge_of
        self.lane_speed = np.asarray(speeds, dtype=float)
        self._lane_segs = [np.nonzero(self.seg_lane == li)[0] for li in range(len(self.lane_ids))]
        self._net = net

    @classmethod
    def from_net_file(cls, path: str | Path) -> "Road":
        return _load(str(Path(path).resolve()))

    # -- queries ---------------------------------------------------------------------------------
    def lane_index(self, lane_id: str) -> int:
        return self._lane_index.get(lane_id, -1)

    def segments_near(self, centre, radius: float) -> np.ndarray:
        """Indices of the segments that come within ``radius`` (m) of ``centre`` (2,)."""
        d = _point_segment_distance(np.asarray(centre, float)[None], self.seg_a, self.seg_b,
                                    self.seg_dir, self.seg_len)[0]
        return np.nonzero(d <= radius)[0]

    def seg_rows(self, segs: np.ndarray) -> np.ndarray:
        """Segments ``segs`` as the rows ``(ax, ay, dx, dy, length, half_width)`` (K, 6) that
        the kernels of :mod:`.kernels` read."""
        return np.ascontiguousarray(np.column_stack(
            [self.seg_a[segs], self.seg_dir[segs], self.seg_len[segs],
             self.seg_half_width[segs]]).reshape(-1, 6))

    def segments_in_box(self, segs: np.ndarray, lo, hi) -> np.ndarray:
        """The segments of ``segs`` that come within their lane's half width of the box
        ``lo``-``hi`` (2,): the only ones that can contain a point inside it."""
        lo = np.asarray(lo) - self.seg_half_width[segs, None]
        hi = np.asarray(hi) + self.seg_half_width[segs, None]
        a, b = self.seg_a[segs], self.seg_b[segs]
        keep = ((np.maximum(a, b) >= lo) & (np.minimum(a, b) <= hi)).all(axis=1)
        return segs[keep]

    def frame(self, points, segs: np.ndarray, kappa=None):
        """Distance and arc length of ``points`` (N, 2) relative to segments ``segs`` (K,).

        Returns ``dist`` (N, K), the distance to each segment (m), and ``s`` (N, K), the arc length
        along the segment's lane of the point's projection, clamped to the segment. With
        ``kappa`` (K,), the curvature of the lane at each segment (1/m, + to the left), the
        distance is to the circular arc through the segment's ends instead of its chord: a
        polyline's chords cut the inside of a bend by up to ``kappa L^2 / 8`` (0.15 m for 8.5 m
        chords of a 60 m radius), which a car driving the bend would otherwise pay for.
        """
        pts = np.asarray(points, float)
        a, d, length = self.seg_a[segs], self.seg_dir[segs], self.seg_len[segs]
        proj, t, left, _, dist2 = lane_foot_arrays(  # (N, K) each
            pts[:, 0, None], pts[:, 1, None], a[None, :, 0], a[None, :, 1], d[None, :, 0],
            d[None, :, 1], length[None])
        if kappa is not None:
            lat = left + 0.5 * np.asarray(kappa, float)[None] * t * (length[None] - t)
            dist2 = (proj - t) ** 2 + lat * lat
        return np.sqrt(dist2), self.seg_s0[segs][None] + t

    def on_road(self, points, segs: np.ndarray, dist=None, rows=None) -> np.ndarray:
        """(N,) True where a point of ``points`` (N, >= 2: x and y first, e.g. states)
        lies on a lane or a junction area. ``rows``: the :meth:`seg_rows` of ``segs``, where
        the caller keeps them."""
        points = np.asarray(points, float)
        if dist is None:
            # (the kernel reads x and y of contiguous rows: numpy's copy of the first two
            # columns of states took longer than the test)
            inside = kernels.on_lanes(np.ascontiguousarray(points),
                                      self.seg_rows(segs) if rows is None else rows)
        else:
            inside = (dist <= self.seg_half_width[segs][None]).any(axis=1)
        if not self.junctions:
            return inside
        if len(points) and not self._junction_in_box(points):
            return inside  # (the test below would find none either)
        points = points[:, :2]
        centre = points.mean(axis=0) if len(points) else np.zeros(2)
        # the box's diagonal bounds the spread: where no junction is near even with it, none is
        if len(points) and not self.junctions_near(centre, 0.0, spread=_spread_bound(points)):
            return inside
        for j in self.junctions_near(centre, 0.0, spread=_spread(points)):
            inside |= shapely.contains_xy(self.junctions[j].area, points[:, 0], points[:, 1])
        return inside

    def _junction_in_box(self, points) -> bool:
        """Whether a junction's circle comes within the diagonal of the box of ``points``
        (N, >= 2), N > 0, of that box (with a margin of 1e-6 m and 1e-12 of the coordinates); it
        does wherever one is within that diagonal of their mean (:meth:`on_road`'s first
        test, which the mean and the exact spread cost more than this), as the mean lies in
        the box. (With a NaN point the answer cannot matter: that test finds none.)"""
        lo, hi = kernels.points_box(points)
        diag = float(np.hypot(hi[0] - lo[0], hi[1] - lo[1]))
        c = self._junction_centre
        gap = np.maximum(np.maximum(lo - c, c - hi), 0.0)
        tol = 1e-6 + 1e-12 * (np.abs(c).sum(axis=1) + np.abs(lo).sum() + np.abs(hi).sum())
        return bool(np.any(np.hypot(gap[:, 0], gap[:, 1])
                           <= self._junction_radius + diag * (1.0 + 1e-9) + 1e-9 + tol))

    def junctions_near(self, centre, radius: float, spread: float = 0.0) -> list[int]:
        d = self._junction_centre - np.asarray(centre, float)
        return np.flatnonzero(np.hypot(d[:, 0], d[:, 1])
                              <= self._junction_radius + radius + spread).tolist()

    def lane_at(self, point, heading: float) -> int:
        """Index of the lane aligned with ``heading`` whose centreline is nearest ``point``, or -1."""
        segs = self.segments_near(point, 10.0)
        if len(segs) == 0:
            return -1
        dist, _ = self.frame(np.asarray(point, float)[None], segs)
        aligned = np.abs(wrap_angle(heading - self.seg_heading[segs])) <= ALIGNED
        dist = np.where(aligned, dist[0], np.inf)
        k = int(np.argmin(dist))
        if not np.isfinite(dist[k]) or dist[k] > self.seg_half_width[segs[k]] + 1.0:
            return -1
        return int(self.seg_lane[segs[k]])

    def lane_segments(self, lane: int) -> np.ndarray:
        return self._lane_segs[lane]

    def lanes_ahead(self, lane: int, distance: float) -> list[int]:
        """The lane, its neighbours on the same edge, and every lane reachable from them within
        ``distance`` (m) along the lane graph: where a vehicle on ``lane`` may drive."""
        best = {lane: -self.lane_length[lane]}
        frontier = [lane]
        while frontier:
            nxt = []
            for li in frontier:
                start = best[li]
                for sib in self.lane_siblings[li]:
                    if sib not in best or best[sib] > start:
                        best[sib] = start
                        nxt.append(sib)
                end = start + self.lane_length[li]
                if end > distance:
                    continue
                for succ in self.lane_next[li]:
                    if succ not in best or best[succ] > end:
                        best[succ] = end
                        nxt.append(succ)
            frontier = nxt
        return sorted(best)

    def segments_ahead(self, point, heading: float, distance: float, lane=None) -> np.ndarray:
        """Segments of :meth:`lanes_ahead` from the lane at ``point``; where no lane is aligned
        with ``heading`` there, the aligned segments within ``distance``. ``lane``: that lane's
        :meth:`lane_at`, if the caller has it."""
        if lane is None:
            lane = self.lane_at(point, heading)
        if lane < 0:
            segs = self.segments_near(point, distance)
            return segs[np.abs(wrap_angle(heading - self.seg_heading[segs])) <= ALIGNED]
        return np.concatenate([self._lane_segs[li] for li in self.lanes_ahead(lane, distance)])

    def lane_end(self, lane: int) -> float:
        """Arc length of the lane's stop line (its end before the junction) (m)."""
        segs = self.lane_segments(lane)
        last = segs[-1]
        ext = DEAD_END_EXTENSION if not self.lane_links[lane] and not self.lane_internal[lane] else 0.0
        return float(self.seg_s0[last] + self.seg_len[last] - ext)

    def route_lanes(self, edges: tuple[str, ...]) -> np.ndarray:
        """Lane indices of the route's edges and of the junction lanes connecting them."""
        lanes: list[int] = []
        net = self._net
        for k, eid in enumerate(edges):
            if not net.hasEdge(eid):
                continue
            edge = net.getEdge(eid)
            lanes += [self.lane_index(l.getID()) for l in edge.getLanes()]
            if k + 1 < len(edges) and net.hasEdge(edges[k + 1]):
                for conn in edge.getConnections(net.getEdge(edges[k + 1])):
                    lanes += [self.lane_index(via) for via in _via(net, conn)]
        return np.asarray(sorted({l for l in lanes if l >= 0}), dtype=int)

    def lanes_off_route(self, edges: tuple[str, ...]) -> np.ndarray:
        """(n_lanes,) True for the lanes of a route's edges (ids) from which the route's next
        edge cannot be reached: a driver in one must change lanes before the junction. A lane of
        an edge the route takes twice counts only if it is wrong both times; the last edge's
        lanes and a next edge that no lane of the edge reaches (a route SUMO would reject) count
        as leading on."""
        out = np.zeros(len(self.lane_ids), dtype=bool)
        ok = np.zeros(len(self.lane_ids), dtype=bool)
        for k in range(len(edges) - 1):
            lanes = [li for li in self._edge_lanes.get(edges[k], ()) if not self.lane_internal[li]]
            leads = {li for li in lanes
                     if any(self.lane_edge[self.lane_index(c.to_lane)] == edges[k + 1]
                            for c in self.lane_conns[li] if self.lane_index(c.to_lane) >= 0)}
            for li in lanes:
                if not leads or li in leads:
                    ok[li] = True
                else:
                    out[li] = True
        return out & ~ok

    def route_end(self, edges: tuple[str, ...], arrival_pos: float | None = None) -> RouteEnd | None:
        """The :class:`RouteEnd` of a route (edge ids): at ``arrival_pos`` (m along the last edge,
        SUMO's ``arrivalPos``; negative counts from the end; None: the end, SUMO's default),
        clamped to the edge. None if the last edge is not in the net or has no passenger lane.
        A dead end's last edge ends where the net's does, not at its :data:`DEAD_END_EXTENSION`."""
        if not edges:
            return None
        lanes = self._edge_lanes.get(edges[-1], [])
        if not lanes:
            return None
        first = min(lanes, key=lambda li: self.lane_ids[li])
        end = self.lane_end(first)
        start = float(self.lane_offset[first])
        s = end if arrival_pos is None else start + float(arrival_pos) + (end - start if arrival_pos < 0 else 0.0)
        s = min(max(s, start), end)
        segs = self.lane_segments(first)
        k = segs[min(int(np.searchsorted(self.seg_s0[segs], s, side="right")) - 1, len(segs) - 1)]
        point = self.seg_a[k] + (s - self.seg_s0[k]) * self.seg_dir[k]
        # the edge's lanes lie side by side: the line spans all of them, with a lane to spare
        centres = np.array([self.seg_a[self.lane_segments(li)[0]] for li in lanes])
        spread = float(np.max(np.hypot(*(centres - self.seg_a[segs[0]]).T))) if len(lanes) > 1 else 0.0
        half = spread + 1.5 * float(np.max(self.lane_width[lanes]))
        return RouteEnd(point, self.seg_dir[k].copy(), half)

    def route_link(self, edges: tuple[str, ...]) -> dict[int, str]:
        """Junction index -> the state of the link the route takes through it."""
        out = {}
        net = self._net
        for k in range(len(edges) - 1):
            if not (net.hasEdge(edges[k]) and net.hasEdge(edges[k + 1])):
                continue
            conns = net.getEdge(edges[k]).getConnections(net.getEdge(edges[k + 1]))
            if conns:
                j = next((i for i, jn in enumerate(self.junctions)
                          if jn.id == net.getEdge(edges[k]).getToNode().getID()), -1)
                if j >= 0:
                    out[j] = conns[0].getState() or ""
        return out


def load_net(path: str | Path):
    """The sumolib net of ``path`` with its internal lanes, read once per process."""
    return _read_net(str(Path(path).resolve()))


def _requests(net):
    """(incoming lane, outgoing lane) of each junction link -> the links that prohibit it, and
    -> the links that are its foes.

    From the junction's ``<request index="i" response="..." foes="...">`` rows as sumolib reads
    them: the character ``-(j + 1)`` of row ``i`` is 1 when link ``j`` has the right of way over
    link ``i`` (``response``), or when their paths cross or merge (``foes``).
    """
    prohibitors: dict[tuple[str, str], tuple[tuple[str, str], ...]] = {}
    foes: dict[tuple[str, str], tuple[tuple[str, str], ...]] = {}
    for node in net.getNodes():
        rows = getattr(node, "_prohibits", None) or {}
        foe_rows = getattr(node, "_foes", None) or {}
        if not rows and not foe_rows:
            continue
        by_index: dict[int, tuple[str, str]] = {}
        for edge in node.getIncoming():
            for lane in edge.getLanes():
                for c in lane.getOutgoing():
                    k = c.getJunctionIndex()
                    if k is not None and k >= 0:
                        by_index[int(k)] = (lane.getID(), c.getToLane().getID())
        for i, key in by_index.items():
            for table, out in ((rows, prohibitors), (foe_rows, foes)):
                row = table.get(i, "")
                out[key] = tuple(by_index[j] for j in sorted(by_index)
                                 if j < len(row) and row[-(j + 1)] == "1")
    return prohibitors, foes


def _via(net, connection) -> tuple[str, ...]:
    """The internal lanes of a connection, in driving order (a junction with internal junctions
    chains several)."""
    out = []
    via = connection.getViaLaneID()
    while via and len(out) < 8 and via not in out:
        out.append(via)
        nxt = net.getLane(via).getOutgoing()
        via = nxt[0].getViaLaneID() if nxt else ""
    return tuple(out)


@functools.lru_cache(maxsize=8)
def _read_net(path: str):
    import sumolib  # a file reader: the model never talks to a running SUMO

    return sumolib.net.readNet(path, withInternal=True)


@functools.lru_cache(maxsize=8)
def _load(path: str) -> Road:
    return Road(load_net(path), source=path)


def _spread(points) -> float:
    if len(points) == 0:
        return 0.0
    return float(np.max(np.hypot(*(points - points.mean(axis=0)).T)))


def _spread_bound(points) -> float:
    """An upper bound of :func:`_spread` (points not empty): the diagonal of their box."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    return float(np.hypot(hi[0] - lo[0], hi[1] - lo[1])) * (1.0 + 1e-9) + 1e-9


def _junctions(net) -> list[Junction]:
    """The junctions of ``net`` with an area: each node's shape (or a 1 m disc around a node
    without one), prepared for point tests, and the circle around its centre that holds it."""
    out = []
    for node in net.getNodes():
        shape = node.getShape()
        if len(shape) >= 3:
            area = shapely.Polygon([p[:2] for p in shape]).buffer(0)
        else:
            area = shapely.Point(node.getCoord()[:2]).buffer(1.0)
        if area.is_empty:
            continue
        shapely.prepare(area)
        c = np.array(node.getCoord()[:2], dtype=float)
        xy = np.asarray(area.exterior.coords) if area.geom_type == "Polygon" else c[None]
        radius = float(np.max(np.hypot(*(xy - c).T))) if len(xy) else 1.0
        out.append(Junction(node.getID(), c, radius, area))
    return out


def _point_segment_distance(points, a, b, d, length):
    rel = points[:, None, :] - a[None]
    t = lane_foot_arrays(points[:, 0, None], points[:, 1, None], a[None, :, 0], a[None, :, 1],
                         d[None, :, 0], d[None, :, 1], length)[1]
    diff = rel - t[..., None] * d[None]
    return np.hypot(diff[..., 0], diff[..., 1])
