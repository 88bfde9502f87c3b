"""The co-simulation loop of one run: SUMO drives the world, a controller drives the ego.

One planning step of ``dt = params.driver.dt`` s spans ``k = dt / step_length`` SUMO steps:

1. read every vehicle; the ego's state is the runner's own integrated state (SUMO would snap it
   to a lane), except under the ``sumo`` controller, where SUMO drives it and is read;
2. hand the controller an :class:`~.controllers.Observation`, get a :class:`~.controllers.Decision`
   and write the trace row;
3. for each of the ``k`` SUMO steps: integrate the ego with :func:`bicycle_step` under the held
   action and place it with ``moveToXY(keepRoute=2)``; place every vehicle in a scripted
   manoeuvre; step SUMO; read the vehicles; trigger manoeuvres; check collisions.

Ground truth of a collision: the true footprints (oriented rectangles) of the ego and another
vehicle overlap (separating axis theorem, :func:`obb_overlap`), checked after every SUMO step; the
first one ends the run. SUMO's own collision records are kept beside it (``sumo_collisions``); an
ego off every lane is invisible to SUMO's check, so they are information, not the outcome.

Outcome (summary ``outcome``):

- ``collision``: a ground-truth collision happened;
- ``avoided``: no collision, but a *conflict* happened: at some SUMO step, extrapolating the true
  states of the ego and of another vehicle at constant velocity (speed and heading held), their
  footprints would overlap within ``CONFLICT_HORIZON`` = 3.0 s (sampled every 0.1 s);
- ``no_conflict``: neither.

The run ends at the first collision, at the sumocfg's ``end`` time (one hour of simulated time if
it has none), or when the ego leaves the net (its centre more than ``LEAVE_MARGIN`` m outside the
net's bounding box) or SUMO lets it arrive (``ego_arrived``) or removes it otherwise
(``ego_removed``, e.g. with a sumocfg that sets ``collision.action remove``).

Outputs in ``out_dir``: ``trace.csv`` (one row per planning step; a run that ends in a collision
between two planning steps gets one last row at the collision instant, with ``collision = 1`` and
no controller columns), ``summary.csv`` (one row) and ``sumo.log`` (SUMO's warnings and errors).
Everything but ``wall_seconds`` in the summary is a function of the inputs and the seed: the same
seed gives byte-identical ``trace.csv`` and the same summary up to that column. If SUMO fails
mid-run, the rows so far are written to ``trace.incomplete.csv``, no ``summary.csv`` is written
and :class:`SimulationError` is raised. A run starts by deleting these files from an earlier run in
the same directory, so the directory always describes the last run.
"""
from __future__ import annotations

import math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely

from ..errors import SimulationError, UserError
from ..model.geometry import obb_corners, obb_overlap
from ..model.kinematics import bicycle_step, clip_controls
from ..model.params import resolve_params
from .controllers import Decision, Observation, RunContext, VehicleView, make_controller
from .maneuvers import ScriptedManeuver
from .outputs import (SUMMARY_COLUMNS, SUMMARY_EXTRA_COLUMNS, TRACE_COLUMNS, TRACE_EXTRA_COLUMNS,
                      column_order, write_csv_atomic)
from .scenario import Scenario, load_scenario
from .sumo import COLLISION_OPTIONS, SumoAdapter, SumoVehicle

CONFLICT_HORIZON = 3.0  # s
CONFLICT_SAMPLE = 0.1  # s
LEAVE_MARGIN = 10.0  # m
DEFAULT_END = 3600.0  # s of simulated time when the sumocfg sets no end
_EPS = 1e-9
_OUTPUT_FILES = ("trace.csv", "trace.incomplete.csv", "summary.csv")
# trace columns the runner owns; a controller's Decision.columns cannot overwrite them
_RUNNER_COLUMNS = frozenset(
    ("run_id", "scenario", "variant", "seed", "step", "time", "ego_x", "ego_y", "ego_heading",
     "ego_speed", "ego_accel", "ego_steer_rate", "other_x", "other_y", "other_heading",
     "other_speed", "collision") + TRACE_EXTRA_COLUMNS)


@dataclass
class RunResult:
    summary: dict
    trace_path: Path
    summary_path: Path
    scenario: Scenario | None = None


@dataclass
class _Vehicle:
    """A vehicle's true state at one instant (model conventions)."""

    id: str
    state: np.ndarray  # (5,) x, y, theta, v, delta
    accel: float
    length: float
    width: float
    lane_id: str
    type_id: str = ""

    @property
    def box(self) -> np.ndarray:
        return np.array([self.state[0], self.state[1], self.state[2], self.length, self.width])

    def view(self) -> VehicleView:
        return VehicleView(self.id, self.state.copy(), float(self.accel), self.length, self.width,
                           self.lane_id)


def _from_sumo(v: SumoVehicle) -> _Vehicle:
    return _Vehicle(v.id, np.array([v.x, v.y, v.theta, v.v, 0.0]), v.accel, v.length, v.width,
                    v.lane_id, v.type_id)


@dataclass
class _Tally:
    """What the summary needs, accumulated over the run."""

    collision: dict | None = None
    first_conflict_time: float | None = None
    min_distance: float = math.inf
    sumo_collisions: list = field(default_factory=list)
    end_reason: str = ""
    end_time: float = math.nan


def _planning_ratio(scenario: Scenario, dt: float, step_length: float) -> int:
    ratio = dt / step_length
    k = round(ratio)
    if k < 1 or abs(ratio - k) > 1e-6:
        raise UserError(f"{scenario.sumocfg}: step-length {step_length:g} s does not divide the "
                        f"planning step dt = {dt:g} s; set <step-length value=\"{dt:g}\"/> or an "
                        f"integer fraction of it, or change dt with --set dt=...")
    return k


def _gaps(ego: _Vehicle, others: Sequence[_Vehicle]) -> np.ndarray:
    """Footprint gaps (m) between the ego and each other vehicle; 0 where they overlap."""
    if not others:
        return np.zeros(0)
    boxes = np.array([o.box for o in others])
    polys = shapely.polygons(obb_corners(boxes))
    return np.asarray(shapely.distance(shapely.polygons(obb_corners(ego.box)), polys), dtype=float)


def _overlaps(ego: _Vehicle, others: Sequence[_Vehicle]) -> np.ndarray:
    if not others:
        return np.zeros(0, dtype=bool)
    return obb_overlap(ego.box[None, :], np.array([o.box for o in others]))


def _conflicts(ego: _Vehicle, others: Sequence[_Vehicle]) -> np.ndarray:
    """Per other vehicle: would the footprints overlap within CONFLICT_HORIZON at constant velocity?"""
    if not others:
        return np.zeros(0, dtype=bool)
    tau = np.arange(0.0, CONFLICT_HORIZON + _EPS, CONFLICT_SAMPLE)[:, None]  # (T, 1)

    def extrapolate(vehicles):
        s = np.array([v.state for v in vehicles])  # (n, 5)
        size = np.array([[v.length, v.width] for v in vehicles])
        x = s[:, 0] + tau * s[:, 3] * np.cos(s[:, 2])
        y = s[:, 1] + tau * s[:, 3] * np.sin(s[:, 2])
        theta = np.broadcast_to(s[:, 2], x.shape)
        return np.stack([x, y, theta, np.broadcast_to(size[:, 0], x.shape),
                         np.broadcast_to(size[:, 1], x.shape)], axis=-1)  # (T, n, 5)

    return obb_overlap(extrapolate([ego]), extrapolate(others)).any(axis=0)


def _relative_speed(a: _Vehicle, b: _Vehicle) -> float:
    va = a.state[3] * np.array([math.cos(a.state[2]), math.sin(a.state[2])])
    vb = b.state[3] * np.array([math.cos(b.state[2]), math.sin(b.state[2])])
    return float(np.hypot(*(va - vb)))


class _Run:
    """The state of one run between planning steps."""

    def __init__(self, scenario: Scenario, out_dir: Path, seed: int, controller_name: str, overrides):
        self.scenario = scenario
        self.out_dir = out_dir
        self.seed = int(seed)
        self.params = resolve_params(list(scenario.ego_overrides) + list(overrides))
        self.controller = make_controller(controller_name)
        self.dt = float(self.params.driver.dt)
        options = {k: v for k, v in COLLISION_OPTIONS.items() if k not in scenario.config_options}
        self.step_length = scenario.step_length
        if self.step_length is None:  # SUMO's default of 1 s rarely divides dt: use dt itself
            self.step_length = self.dt
            options["step-length"] = repr(self.dt)
        self.k = _planning_ratio(scenario, self.dt, self.step_length)
        self.end = scenario.end if scenario.end is not None else scenario.begin + DEFAULT_END
        self.sumo_options = options
        self.run_id = f"{scenario.name}/{scenario.variant}/seed{self.seed}"
        self.rows: list[dict] = []
        self.tally = _Tally()
        self.maneuvers: dict[str, ScriptedManeuver | None] = {}
        self.ego_id = scenario.ego_id
        xmin, ymin, xmax, ymax = scenario.net_boundary
        self.bounds = (xmin - LEAVE_MARGIN, ymin - LEAVE_MARGIN, xmax + LEAVE_MARGIN, ymax + LEAVE_MARGIN)

    # -- reading -------------------------------------------------------------------------------
    def read_others(self, sumo: SumoAdapter, ids) -> list[_Vehicle]:
        return [_from_sumo(sumo.read(vid)) for vid in ids if vid != self.ego_id]

    def wait_for_ego(self, sumo: SumoAdapter) -> SumoVehicle:
        sc = self.scenario
        while True:
            sumo.step()
            t = sumo.state_time()
            ids = sumo.vehicle_ids()
            if self.ego_id in ids:
                return sumo.read(self.ego_id)
            late = sc.ego_depart is not None and t > sc.ego_depart + self.step_length + _EPS
            if late and self.ego_id not in sumo.pending_ids():
                raise UserError(f"{sc.route_files[0] if sc.route_files else sc.sumocfg}: the ego "
                                f"'{self.ego_id}' never departed (depart {sc.ego_depart:g} s): SUMO "
                                f"dropped it; check its route, departLane and departPos in sumo.log")
            if t >= self.end - _EPS:
                when = f"{sc.ego_depart:g} s" if sc.ego_depart is not None else "not a fixed time"
                raise UserError(f"{sc.sumocfg}: the ego '{self.ego_id}' never departed before the "
                                f"end at {self.end:g} s (its depart: {when}); SUMO could not insert "
                                f"it: check departPos/departLane and whether another vehicle "
                                f"blocks its start")

    # -- manoeuvres ----------------------------------------------------------------------------
    def update_maneuvers(self, sumo: SumoAdapter, t: float, ego: _Vehicle, others: list[_Vehicle]):
        for o in others:
            if o.id not in self.maneuvers:
                spec = self.scenario.maneuver_for(o.id, o.type_id)
                self.maneuvers[o.id] = ScriptedManeuver(o.id, spec) if spec else None
            m = self.maneuvers[o.id]
            if m is not None and not m.active and m.check_trigger(t, o.state, o.length, ego.state,
                                                                  ego.length):
                sumo.take_control(o.id)

    def place_maneuvers(self, sumo: SumoAdapter, t_next: float, present: set[str], lengths: dict):
        for vid, m in self.maneuvers.items():
            if m is not None and m.active and vid in present:
                x, y, theta, v = m.state_at(t_next)
                sumo.place(vid, x, y, theta, v, lengths[vid])

    # -- checks --------------------------------------------------------------------------------
    def check(self, sumo: SumoAdapter, t: float, ego: _Vehicle, others: list[_Vehicle]) -> bool:
        """Distance, conflict and collision bookkeeping at one SUMO step; True on a collision."""
        self.tally.sumo_collisions.extend(sumo.collisions())
        if not others:
            return False
        gaps = _gaps(ego, others)
        self.tally.min_distance = min(self.tally.min_distance, float(gaps.min()))
        if self.tally.first_conflict_time is None and _conflicts(ego, others).any():
            self.tally.first_conflict_time = t
        hits = np.nonzero(_overlaps(ego, others))[0]
        if hits.size:
            o = others[int(hits[0])]
            self.tally.collision = {"time": t, "with": o.id, "speed": _relative_speed(ego, o),
                                    "x": float(ego.state[0]), "y": float(ego.state[1])}
            return True
        return False

    def ego_left(self, ego: _Vehicle) -> bool:
        x, y = ego.state[0], ego.state[1]
        xmin, ymin, xmax, ymax = self.bounds
        return not (xmin <= x <= xmax and ymin <= y <= ymax)

    # -- rows ----------------------------------------------------------------------------------
    def row(self, step: int, t: float, ego: _Vehicle, others: list[_Vehicle], decision: Decision | None,
            steer_rate: float, collision: bool) -> dict:
        row: dict = {
            "run_id": self.run_id, "scenario": self.scenario.name, "variant": self.scenario.variant,
            "seed": self.seed, "step": step, "time": t,
            "ego_x": ego.state[0], "ego_y": ego.state[1], "ego_heading": ego.state[2],
            "ego_speed": ego.state[3], "ego_accel": ego.accel, "ego_steer_rate": steer_rate,
        }
        columns = dict(decision.columns) if decision is not None else {}
        gaps = _gaps(ego, others)
        chosen = None
        wanted = columns.get("other_id")
        if wanted not in (None, ""):
            chosen = next((i for i, o in enumerate(others) if o.id == wanted), None)
        elif others:
            chosen = int(np.argmin(gaps))
        if chosen is not None:
            o = others[chosen]
            row.update({"other_id": o.id, "other_x": o.state[0], "other_y": o.state[1],
                        "other_heading": o.state[2], "other_speed": o.state[3]})
        elif wanted not in (None, ""):
            row["other_id"] = wanted
        for key, value in columns.items():
            if key not in _RUNNER_COLUMNS and key != "other_id":
                row[key] = value
        row["collision"] = collision
        row["ego_delta"] = ego.state[4] if self.controller.drives_ego else None
        row["ego_lane"] = ego.lane_id
        row["other_gap"] = float(gaps[chosen]) if chosen is not None else None
        row["conflict"] = bool(_conflicts(ego, others).any()) if others else False
        return row

    # -- the loop ------------------------------------------------------------------------------
    def run(self, sumo: SumoAdapter) -> None:
        ctrl = self.controller
        first = self.wait_for_ego(sumo)
        t = sumo.state_time()
        ego = _from_sumo(first)
        ego_len = ego.length
        if ctrl.drives_ego:
            sumo.take_control(self.ego_id)
            ego.accel = 0.0
        ctrl.start(RunContext(net_file=self.scenario.net_file, params=self.params,
                              rng=np.random.default_rng(self.seed), dt=self.dt,
                              ego_length=ego.length, ego_width=ego.width,
                              ego_departure_speed=float(first.v), out_dir=self.out_dir,
                              ego_route=sumo.route(self.ego_id)))
        others = self.read_others(sumo, sumo.vehicle_ids())
        self.update_maneuvers(sumo, t, ego, others)
        step = 0
        if self.check(sumo, t, ego, others):
            self.rows.append(self.row(step, t, ego, others, None, math.nan, True))
            self.tally.end_reason, self.tally.end_time = "collision", t
            return
        while True:
            obs = Observation(step=step, time=t, ego=ego.view(), others=tuple(o.view() for o in others))
            decision = ctrl.act(obs)
            if ctrl.drives_ego:
                accel, steer_rate = (float(c) for c in clip_controls(decision.accel, decision.steer_rate))
                ego.accel = accel
            else:
                accel, steer_rate = ego.accel, float(decision.steer_rate)
            self.rows.append(self.row(step, t, ego, others, decision, steer_rate, False))
            if t >= self.end - _EPS:
                self.tally.end_reason, self.tally.end_time = "end_time", t
                return
            for _ in range(self.k):
                if ctrl.drives_ego:
                    ego.state = bicycle_step(ego.state, accel, steer_rate, self.step_length, ego_len)
                    sumo.place(self.ego_id, *ego.state[:4], ego_len)
                present = {o.id for o in others}
                self.place_maneuvers(sumo, t + self.step_length, present,
                                     {o.id: o.length for o in others})
                sumo.step()
                t = sumo.state_time()
                ids = sumo.vehicle_ids()
                if self.ego_id not in ids:
                    arrived = self.ego_id in sumo.arrived_ids()
                    self.tally.end_reason = "ego_arrived" if arrived else "ego_removed"
                    self.tally.end_time = t
                    return
                if ctrl.drives_ego:
                    ego.lane_id = sumo.read(self.ego_id).lane_id
                else:
                    ego = _from_sumo(sumo.read(self.ego_id))
                others = self.read_others(sumo, ids)
                self.update_maneuvers(sumo, t, ego, others)
                if self.check(sumo, t, ego, others):
                    self.rows.append(self.row(step + 1, t, ego, others, None, math.nan, True))
                    self.tally.end_reason, self.tally.end_time = "collision", t
                    return
                if self.ego_left(ego):
                    self.tally.end_reason, self.tally.end_time = "ego_left_net", t
                    return
            step += 1

    # -- summary -------------------------------------------------------------------------------
    def summary(self, wall_seconds: float) -> dict:
        tally = self.tally
        coll = tally.collision
        if coll is not None:
            outcome = "collision"
        elif tally.first_conflict_time is not None:
            outcome = "avoided"
        else:
            outcome = "no_conflict"

        def values(column):
            out = []
            for r in self.rows:
                v = r.get(column)
                if v is None or (isinstance(v, float) and math.isnan(v)) or v == "":
                    continue
                out.append((r["time"], v))
            return out

        replans = values("replanned")
        fired = [t for t, v in replans if bool(v) and str(v).lower() not in ("0", "false")]
        valence = [float(v) for _, v in values("valence")]
        arousal = [float(v) for _, v in values("arousal")]
        sumo_coll = "; ".join(f"t={c['time']:.2f} {c['collider']}->{c['victim']} ({c['type']})"
                              for c in tally.sumo_collisions[:5])
        if len(tally.sumo_collisions) > 5:
            sumo_coll += f"; ... {len(tally.sumo_collisions)} records in all"
        return {
            "run_id": self.run_id, "scenario": self.scenario.name, "variant": self.scenario.variant,
            "seed": self.seed, "outcome": outcome,
            "collision_time": coll["time"] if coll else None,
            "first_replan_time": (fired[0] if fired else None) if replans else None,
            "n_replans": len(fired) if replans else None,
            "min_distance": tally.min_distance if math.isfinite(tally.min_distance) else None,
            "min_valence": min(valence) if valence else None,
            "max_arousal": max(arousal) if arousal else None,
            "wall_seconds": wall_seconds,
            "controller": self.controller.name, "ego_id": self.ego_id,
            "end_reason": tally.end_reason, "end_time": tally.end_time, "n_steps": len(self.rows),
            "collision_with": coll["with"] if coll else None,
            "collision_speed": coll["speed"] if coll else None,
            "collision_x": coll["x"] if coll else None, "collision_y": coll["y"] if coll else None,
            "first_conflict_time": tally.first_conflict_time,
            "sumo_collisions": sumo_coll,
        }


def run_scenario(sumocfg, out_dir, seed: int = 0, ego: str | None = None,
                 controller: str = "active_inference",
                 overrides: Sequence[tuple[str, str, str]] = ()) -> RunResult:
    """Run one scenario with one seed and write ``out_dir/trace.csv`` and ``out_dir/summary.csv``.

    ``overrides``: ``(name, value, source)`` parameter overrides (``--set``), applied after the
    ego's ``aif.*`` params. Raises :class:`UserError` for bad input (before SUMO starts wherever it
    can) and :class:`SimulationError` if SUMO fails mid-run. See the module docstring.
    """
    wall0 = _time.perf_counter()
    scenario = load_scenario(Path(sumocfg), ego)
    out_dir = Path(out_dir)
    run = _Run(scenario, out_dir, seed, controller, overrides)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in _OUTPUT_FILES:
        (out_dir / name).unlink(missing_ok=True)
    trace_columns = None
    sumo = SumoAdapter(scenario.sumocfg, seed, out_dir / "sumo.log", run.sumo_options)
    try:
        sumo.start()
        run.run(sumo)
    except BaseException as exc:
        if run.rows and not isinstance(exc, UserError):
            trace_columns = column_order(run.rows, TRACE_COLUMNS + TRACE_EXTRA_COLUMNS)
            write_csv_atomic(out_dir / "trace.incomplete.csv", run.rows, trace_columns)
        if isinstance(exc, SimulationError):
            raise SimulationError(f"{exc} (rows so far kept in {out_dir / 'trace.incomplete.csv'})"
                                  if run.rows else str(exc)) from None
        raise
    finally:
        sumo.close()
    run.controller.finish(out_dir)
    trace_columns = column_order(run.rows, TRACE_COLUMNS + TRACE_EXTRA_COLUMNS)
    trace_path = write_csv_atomic(out_dir / "trace.csv", run.rows, trace_columns)
    summary = run.summary(_time.perf_counter() - wall0)
    summary_path = write_csv_atomic(out_dir / "summary.csv", [summary],
                                    SUMMARY_COLUMNS + SUMMARY_EXTRA_COLUMNS)
    return RunResult(summary=summary, trace_path=trace_path, summary_path=summary_path,
                     scenario=scenario)
