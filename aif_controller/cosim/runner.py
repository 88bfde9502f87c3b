"""The co-simulation of driven vehicles: SUMO drives the world, a controller drives each one.

There is one loop body, :class:`ActiveInferenceDriver`, a SUMO step listener (``docs/api.md``):
``aif-sumo run`` (:func:`run_scenario`) starts SUMO, steps it and calls the listener after each
step, as a user's own loop does with ``traci.addStepListener``. Each driven vehicle is one
:class:`_Run`, here called the ego. One planning step of ``dt = params.driver.dt`` s spans
``k = dt / step_length`` SUMO steps, and every SUMO step the listener, for each ego:

1. reads every vehicle; the ego's state is the runner's own integrated state (SUMO would snap it
   to a lane), except under the ``sumo`` controller, where SUMO drives it and is read; takes back
   the vehicles SUMO inserted into the ego and asks again for those whose place it has left
   (``docs/architecture.md``, Insertions beside the ego); triggers manoeuvres (or holds and
   releases the vehicles of a ``failure_to_yield``); measures the ground truth (:mod:`.metrics`:
   gaps, conflicts, collisions, once per SUMO step); counts a junction entry on red or against
   the right of way (``docs/outputs.md``);
2. at the end of a planning step (and in the step the ego departs): hands the controller an
   :class:`~.interface.Observation`, gets a :class:`~.interface.Decision` and writes the trace
   row (:func:`~.outputs.trace_row`);
3. integrates the ego with :func:`bicycle_step` under the held action and places it with
   ``moveToXY(keepRoute=2)`` for the next SUMO step, and places every vehicle in a scripted
   manoeuvre.

The listener runs after ``simulationStep``, so it ends with the placing that a loop written the
other way round would do before the next step: SUMO sees the same calls in the same order, and
``trace.csv`` is the same byte for byte whoever owns the loop.

Ground truth of a collision: the true footprints (oriented rectangles) of the ego and another
vehicle overlap, checked after every SUMO step; the first one ends the run. SUMO's own collision
records are kept beside it (``sumo_collisions``); an ego off every lane is invisible to SUMO's
check, so they are information, not the outcome; the summary counts those of the ego the
footprints did not see (``sumo_ego_collisions_unseen``, ``docs/outputs.md``).

Outcome (summary ``outcome``):

- ``collision``: a ground-truth collision happened;
- ``avoided``: no collision, but a *conflict* happened: at some SUMO step, extrapolating the true
  states of the ego and of another vehicle at constant velocity (speed and heading held), their
  footprints would overlap within ``metrics.CONFLICT_HORIZON`` = 3.0 s (sampled every 0.1 s);
- ``no_conflict``: neither.

The run ends at the first collision, at the sumocfg's ``end`` time (one hour of simulated time if
it has none), or when the ego leaves the net (its centre more than ``LEAVE_MARGIN`` m outside the
net's bounding box) or arrives (``ego_arrived``: its front bumper reaches the end of its route,
:class:`~aif_controller.model.road.RouteEnd`, where the runner ends a trip it drives, SUMO one
its own driver drives) or SUMO removes it otherwise (``ego_removed``, e.g. with a sumocfg that
sets ``collision.action remove``).

Outputs in ``out_dir``: ``trace.csv`` (one row per planning step; a run that ends in a collision
between two planning steps gets one last row at the collision instant, with ``collision = 1`` and
no controller columns), ``summary.csv`` (one row) and ``sumo.log`` (SUMO's warnings and errors).
Everything but ``wall_seconds`` in the summary is a function of the inputs and the seed: the same
seed gives byte-identical ``trace.csv`` and the same summary up to that column. If SUMO fails
mid-run, the rows so far are written to ``trace.incomplete.csv``, no ``summary.csv`` is written
and :class:`SimulationError` is raised. A run deletes these files of an earlier run in the same
directory once SUMO has loaded the scenario and the ego has departed and been handed to its
controller, just before the first trace row: a run refused before then (bad input, an
interruption) leaves the earlier run's results as they were, and a run that gets further leaves
only its own. ``sumo.log`` is always the last run's. With ``fmt="parquet"`` the trace and
summary are ``.parquet`` files of the same rows. SUMO's own outputs a run asks for
(``sumo_outputs``) are written by SUMO under temporary names and renamed to theirs
(``sumo-fcd.xml``, ...) once SUMO has closed them, before the trace is written; a run that fails
or is interrupted removes them (``docs/outputs.md``, SUMO's own outputs).
"""
from __future__ import annotations

import contextlib
import math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from traci.step import StepListener  # libsumo's step listeners are of traci's class too

from ..errors import SimulationError, UserError
from ..model.kinematics import EGO_LIMITS, bicycle_step, clip_controls
from ..model.params import resolve_params
from ..model.road import SIGNAL_RED, RouteEnd
from ..model.rules import GIVE_WAY_STATES, STOP_STATES, Rules, Seen, strictest
from .confine import confine_writes, run_directories
from .controllers import check_ego_marker, make_controller
from .gui import LiveView, check_display, gui_options
from .interface import Controller, Decision, Observation, RunContext, VehicleView
from .maneuvers import ScriptedManeuver
from .metrics import Tally, Truth, inserted_into, leader_near, measure
from .outputs import (SUMMARY_COLUMNS, SUMMARY_EXTRA_COLUMNS, SUMO_OUTPUTS, TABLE_FORMATS,
                      TRACE_COLUMNS, TRACE_EXTRA_COLUMNS, OutputError, check_encodable, check_format,
                      check_kind, claim_directory, column_order, open_for_writing,
                      parse_sumo_outputs, publish, run_id, summary_row, table_name,
                      temporary_path, trace_row, write_table_atomic)
from .scenario import DEFAULT_END, GUI_OPTIONS, MAX_SIM_TIME, Scenario, load_road, load_scenario
from .sumo import COLLISION_OPTIONS, SumoAdapter, output_options

LEAVE_MARGIN = 10.0  # m
#: how far ahead (m, bumper to bumper) the trace's ``leader_id``, ``leader_gap`` look
#: (docs/outputs.md): beyond 7 s at a motorway's 27.8 m/s, far past any following
LEADER_LOOKAHEAD = 200.0
MAX_SEED = 2 ** 31 - 1  # SUMO's --seed is a 32-bit signed integer
_EPS = 1e-9
#: the ego's footprint (m) the driver model is built for, from a motorcycle to a bus with a
#: trailer: its wheelbase, motor limits and preferences are a road vehicle's (docs/authoring.md)
EGO_LENGTH_RANGE = (1.0, 25.0)
EGO_WIDTH_RANGE = (0.5, 3.0)
# a run's result files in every format, and SUMO's outputs it may have asked for
_OUTPUT_FILES = tuple(table_name(stem, fmt) for stem in ("trace", "trace.incomplete", "summary")
                      for fmt in TABLE_FORMATS) + tuple(SUMO_OUTPUTS.values())


@dataclass
class RunResult:
    summary: dict
    trace_path: Path
    summary_path: Path
    scenario: Scenario | None = None


def _planning_ratio(scenario: Scenario, dt: float, step_length: float) -> int:
    ratio = dt / step_length
    k = round(ratio)
    if k < 1 or abs(ratio - k) > 1e-6:
        raise UserError(f"{scenario.sumocfg}: step-length {step_length:g} s does not divide the "
                        f"planning step dt = {dt:g} s; set <step-length value=\"{dt:g}\"/> or an "
                        f"integer fraction of it, or change dt with --set dt=...")
    return k


class _IntegratedEgo:
    """The controller drives the ego: the runner integrates it and places it in SUMO, with the
    wheelbase of the driver's model of it (``wheelbase_ratio`` times its length).

    A planning step is one step of the driver's own model (:func:`bicycle_step` over ``dt``),
    so that the ego goes where its plan said it would (``docs/model.md``, Kinematics); SUMO's
    shorter steps in between place it along that step, the position, heading, speed and
    steering angle a linear blend of the step's two ends (the Euler step's straight line)."""

    delta_known = True

    def __init__(self, sumo: SumoAdapter, ego_id: str, dt: float, k: int, wheelbase_ratio: float):
        """``dt``: the planning step (s), ``k`` SUMO steps long."""
        self.sumo, self.ego_id, self.dt, self.k = sumo, ego_id, dt, k
        self.wheelbase_ratio = wheelbase_ratio
        self.end: RouteEnd | None = None
        self._from = self._to = None
        self._sub = 0

    def start(self, ego: VehicleView) -> VehicleView:
        self.sumo.take_control(self.ego_id)
        return replace(ego, accel=0.0)

    def action(self, ego: VehicleView, decision: Decision) -> tuple[VehicleView, float, float]:
        accel, steer_rate = (float(c) for c in clip_controls(decision.accel, decision.steer_rate))
        self._from = np.asarray(ego.state, dtype=float)
        self._to = bicycle_step(self._from, accel, steer_rate, self.dt,
                                self.wheelbase_ratio * ego.length, EGO_LIMITS)
        self._sub = 0
        return replace(ego, accel=accel), accel, steer_rate

    def advance(self, ego: VehicleView) -> VehicleView:
        self._sub += 1
        state = (self._to if self._sub >= self.k
                 else self._from + (self._sub / self.k) * (self._to - self._from))
        self.sumo.place(self.ego_id, *state[:4], ego.length)
        return replace(ego, state=state)

    def arrive_at(self, end: RouteEnd | None) -> None:
        self.end = end

    def arrived(self, ego: VehicleView) -> bool:
        """Has the ego's front reached the end of its route? SUMO never lets a vehicle it does not
        move arrive (``moveToXY`` replaces its route), so the runner ends the trip there."""
        return self.end is not None and bool(self.end.reached(ego.state[None], ego.length)[0])

    def after_step(self, ego: VehicleView) -> VehicleView:
        # SUMO would snap the ego to a lane: only the lane it maps the ego to is read back
        return replace(ego, lane_id=self.sumo.lane(self.ego_id))


class _SumoEgo:
    """SUMO's own driver model drives the ego (the ``sumo`` controller): the runner reads it."""

    delta_known = False

    def __init__(self, sumo: SumoAdapter, ego_id: str, dt: float, k: int, wheelbase_ratio: float):
        self.sumo, self.ego_id = sumo, ego_id

    def start(self, ego: VehicleView) -> VehicleView:
        return ego

    def action(self, ego: VehicleView, decision: Decision) -> tuple[VehicleView, float, float]:
        return ego, ego.accel, float(decision.steer_rate)

    def advance(self, ego: VehicleView) -> VehicleView:
        return ego

    def arrive_at(self, end: RouteEnd | None) -> None:
        pass

    def arrived(self, ego: VehicleView) -> bool:
        return False  # SUMO lets the vehicles it drives arrive

    def after_step(self, ego: VehicleView) -> VehicleView:
        return self.sumo.read(self.ego_id)


class _Run:
    """The drive of one vehicle, the ego: its checks, its state between SUMO steps, its rows and
    tally."""

    def __init__(self, scenario: Scenario, out_dir: Path, seed: int, controller_name: str, overrides):
        self.scenario = scenario
        self.out_dir = out_dir
        self.seed = int(seed)
        self.fmt = "csv"  # of trace and summary: csv or parquet (docs/outputs.md)
        self.params = resolve_params(list(scenario.ego_overrides) + list(overrides))
        self.controller: Controller = make_controller(controller_name)
        self.dt = float(self.params.driver.dt)
        options = {k: v for k, v in COLLISION_OPTIONS.items() if k not in scenario.config_options}
        self.step_length = scenario.step_length
        if self.step_length is None:  # SUMO's default of 1 s rarely divides dt: use dt itself
            self.step_length = self.dt
            options["step-length"] = repr(self.dt)
        self.k = _planning_ratio(scenario, self.dt, self.step_length)
        self.end = scenario.end if scenario.end is not None else scenario.begin + DEFAULT_END
        if self.end - scenario.begin < self.dt:
            raise UserError(f"{scenario.sumocfg}: the simulation lasts {self.end - scenario.begin:g} s "
                            f"(begin to end), less than one planning step dt = {self.dt:g} s; "
                            f"lengthen it or lower dt")
        self.sumo_options = options
        self.identity = {"run_id": run_id(scenario.name, scenario.variant, self.seed),
                         "scenario": scenario.name, "variant": scenario.variant, "seed": self.seed}
        self.run_id = self.identity["run_id"]
        self.rows: list[dict] = []
        self.tally = Tally()
        self.maneuvers: dict[str, ScriptedManeuver | None] = {}
        self.held: set[str] = set()  # vehicles whose speed a failure_to_yield holds
        self.checked: set[str] = set()  # vehicles whose size and departure state were checked
        self.ego_id = scenario.ego_id
        #: insertions into the ego taken back: id -> (its view then, what SUMO needs to insert
        #: it again); the ego's and each vehicle's (minGap, decel)
        self.deferred: dict[str, tuple[VehicleView, dict]] = {}
        self.clearances: dict[str, tuple[float, float]] = {}
        self.route: tuple[str, ...] = ()
        self.approach = ""  # the normal lane the ego was last on
        self.entered_from = ""  # the approach lane of the last junction entry counted
        self.rules: Rules | None = None  # the driver's rules on the true states, for the referee
        xmin, ymin, xmax, ymax = scenario.net_boundary
        self.bounds = (xmin - LEAVE_MARGIN, ymin - LEAVE_MARGIN, xmax + LEAVE_MARGIN, ymax + LEAVE_MARGIN)
        self.view = None  # the live view (cosim.gui.LiveView) of a --gui run
        #: does this drive trigger and place the scenario's scripted manoeuvres? (one drive of
        #: a simulation does: the first vehicle an ActiveInferenceDriver is given)
        self.lead = True
        self.driven: set[str] | frozenset[str] = frozenset()  # the listener's: no manoeuvres
        self.phase = "waiting"  # then "driving" (begin), then "ended" (_stop)
        # the drive between SUMO steps: the state time (s), the ego, the others and their
        # ground truth as last read, the planning step's index and its SUMO steps placed so far
        self.t = math.nan
        self.ego: VehicleView | None = None
        self.others: list[VehicleView] = []
        self.truth: Truth | None = None
        self.mode: _IntegratedEgo | _SumoEgo | None = None
        self.step = self.sub = 0

    def use_step_length(self, actual: float) -> None:
        """Run at the step length SUMO actually uses (it keeps whole milliseconds): it must divide
        ``dt`` exactly, or the trace's times would drift (0, 0.201, ...)."""
        ratio = self.dt / actual
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise UserError(f"{self.scenario.sumocfg}: SUMO runs with step-length {actual:g} s (it "
                            f"rounds to whole milliseconds), which does not divide the planning "
                            f"step dt = {self.dt:g} s; set a step-length of whole milliseconds "
                            f"that divides dt (e.g. {self.dt / 2:g} or {self.dt:g})")
        self.step_length, self.k = actual, int(round(ratio))

    # -- reading -------------------------------------------------------------------------------
    def read_others(self, sumo: SumoAdapter, ids) -> list[VehicleView]:
        others = [sumo.read(vid) for vid in ids if vid != self.ego_id]
        for o in others:
            if o.id not in self.checked:  # once, as it appears
                self.check_other(o)
                self.checked.add(o.id)
        return others

    def check_ego_size(self, ego: VehicleView) -> None:
        """:class:`UserError` where the ego's length or width, as SUMO has it (its vType's, or
        the vClass's default), is outside ``EGO_LENGTH_RANGE`` or ``EGO_WIDTH_RANGE``."""
        sc = self.scenario
        for name, value, (lo, hi) in (("length", ego.length, EGO_LENGTH_RANGE),
                                      ("width", ego.width, EGO_WIDTH_RANGE)):
            if not lo <= value <= hi:
                raise UserError(f"{sc.file_of(self.ego_id)}: the ego '{self.ego_id}' has {name} "
                                f"{value:g} m (vType '{ego.type_id or 'DEFAULT_VEHTYPE'}'); "
                                f"the driver model takes a {name} in [{lo:g}, {hi:g}] m: set "
                                f"the vType's {name}")

    def check_ego_departure(self, sumo: SumoAdapter, ego: VehicleView) -> None:
        """:class:`UserError` where SUMO inserted the ego in a state the driver cannot start from:
        a speed, position or heading that is not a finite number, its front bumper beyond either
        end of its departure lane or its centre beside that lane. The message names the
        ``depart*`` attribute responsible."""
        x, y, theta, v = (float(c) for c in ego.state[:4])
        pos, lat, lane_length, lane_width = sumo.lane_position(self.ego_id)
        lane = ego.lane_id
        if not math.isfinite(v):
            self._bad_departure("departSpeed", f"a speed of {v:g} m/s",
                                "a speed in m/s, or 'max', 'desired', 'speedLimit' or 'random'")
        if not (math.isfinite(pos) and -_EPS <= pos <= lane_length + _EPS):
            self._bad_departure("departPos", f"its front bumper at {pos:g} m along its lane "
                                f"'{lane}' of {lane_length:g} m",
                                "a position on its first edge in m (negative: from its end), or "
                                "'base', 'free' or 'random'")
        if not (all(math.isfinite(c) for c in (x, y, theta, lat)) and abs(lat) <= lane_width / 2 + _EPS):
            lateral = "departPosLat" in self.scenario.ego_departure
            self._bad_departure("departPosLat" if lateral else "departPos",
                                f"its centre at ({x:.2f}, {y:.2f}) m, heading {theta:.2f} rad, "
                                f"{lat:.2f} m beside the centre line of its lane '{lane}' of "
                                f"width {lane_width:g} m",
                                "a lateral offset within the lane in m, or 'center', 'left', "
                                "'right' or 'random'" if lateral else "a position on its first edge in m")

    def _bad_departure(self, attr: str, what: str, fix: str) -> None:
        sc = self.scenario
        text = sc.ego_departure.get(attr)
        written = f"{attr} '{text}'" if text is not None else f"{attr} not set"
        raise UserError(f"{sc.file_of(self.ego_id)}: SUMO inserted the ego '{self.ego_id}' with "
                        f"{what} ({written}); the driver needs a finite state on its lane: set "
                        f"{attr} to {fix}")

    def check_other(self, other: VehicleView) -> None:
        """:class:`UserError` where SUMO has another vehicle of a length or width that is not a
        finite positive number, or in a state that is not finite (its departure's speed or
        position): the footprints and the driver's predictions need both."""
        size = [f"{name} {value:g} m" for name, value in (("length", other.length),
                                                           ("width", other.width))
                if not (math.isfinite(value) and value > 0)]
        state = [f"{name} {float(value):g}" for name, value in
                 zip(("x", "y", "heading", "speed"), other.state[:4]) if not math.isfinite(value)]
        if size or state:
            fix = ("give its vType a finite positive length and width" if size else
                   "set finite departSpeed, departPos and departPosLat on it")
            raise UserError(f"{self.scenario.file_of(other.id)}: vehicle '{other.id}' (vType "
                            f"'{other.type_id or 'DEFAULT_VEHTYPE'}') has {', '.join(size + state)} "
                            f"in SUMO; {fix}")

    # -- manoeuvres ----------------------------------------------------------------------------
    def update_maneuvers(self, sumo: SumoAdapter, t: float, ego: VehicleView,
                         others: list[VehicleView]):
        for o in others:
            if o.id in self.driven:
                continue
            if o.id not in self.maneuvers:
                spec = self.scenario.maneuver_for(o.id, o.type_id)
                self.maneuvers[o.id] = ScriptedManeuver(o.id, spec) if spec else None
            m = self.maneuvers[o.id]
            if m is None or m.active:
                continue
            if m.check_trigger(t, o.state, o.length, ego.state, ego.length):
                if m.scripted:
                    sumo.take_control(o.id)
                else:
                    sumo.release(o.id)
            elif not m.scripted and o.id not in self.held:
                sumo.hold_speed(o.id, m.spec.hold_speed)  # SUMO keeps it until released
                self.held.add(o.id)

    def place_maneuvers(self, sumo: SumoAdapter, t_next: float, others: list[VehicleView]):
        for o in others:
            m = self.maneuvers.get(o.id)
            if m is not None and m.active and m.scripted:
                x, y, theta, v = m.state_at(t_next)
                sumo.place(o.id, x, y, theta, v, o.length)

    # -- checks --------------------------------------------------------------------------------
    def observe(self, sumo: SumoAdapter, t: float, ego: VehicleView, ids) -> tuple[list, Truth, bool]:
        """Take back the insertions into the ego and insert again those whose place it has left,
        read the others, trigger manoeuvres, measure the ground truth once, count a junction
        entry; True on a collision."""
        taken = self.take_back_insertions(sumo, ego, ids)
        others = self.read_others(sumo, [vid for vid in ids if vid not in taken])
        if self.lead:
            self.update_maneuvers(sumo, t, ego, others)
        self.tally.sumo_step(self.ego_id, sumo.collisions(), taken)
        truth = measure(ego, others)
        collided = self.tally.add(t, ego, others, truth)
        self.junction_entry(sumo, ego, others)
        return others, truth, collided

    def clearance(self, sumo: SumoAdapter, vid: str) -> tuple[float, float]:
        if vid not in self.clearances:
            self.clearances[vid] = sumo.clearance(vid)
        return self.clearances[vid]

    def take_back_insertions(self, sumo: SumoAdapter, ego: VehicleView, ids) -> set[str]:
        """Remove the vehicles SUMO inserted into the ego in the last step
        (:func:`~.metrics.inserted_into`: SUMO does not count an ego it does not drive, or one
        beside its lane) and ask again for those whose place the ego has left
        (``docs/architecture.md``, Insertions beside the ego). Returns the ids taken back now."""
        mine = self.clearance(sumo, self.ego_id)
        taken = set()
        for vid in sumo.departed_ids():
            if vid == self.ego_id or vid not in ids:  # (gone again in the same step)
                continue
            view = sumo.read(vid)
            if inserted_into(ego, view, (mine, self.clearance(sumo, vid))):
                self.deferred[vid] = (view, sumo.take_back(vid))
                self.tally.insertions_deferred += 1
                self.maneuvers.pop(vid, None)  # its manoeuvre starts again when it is back
                self.held.discard(vid)
                taken.add(vid)
        for vid, (view, record) in list(self.deferred.items()):
            if vid not in taken and not inserted_into(ego, view, (mine, self.clearance(sumo, vid))):
                sumo.reinsert(vid, record)
                del self.deferred[vid]
        return taken

    def junction_entry(self, sumo: SumoAdapter, ego: VehicleView, others: list[VehicleView]) -> None:
        """Count the ego's entry into a junction (SUMO maps it from a normal lane to an internal
        one; once per approach lane) on red or red-yellow, and on a yielding or stop link while
        a vehicle with the right of way was coming (``docs/outputs.md``)."""
        lane = ego.lane_id or ""
        if not lane:
            return
        if not lane.startswith(":"):
            if lane != self.approach:
                self.approach = lane
                if lane != self.entered_from:
                    self.entered_from = ""
            return
        if not self.approach or self.entered_from == self.approach:
            return
        self.entered_from = prev = self.approach
        links = sumo.lane_links(prev)
        edge = prev.rsplit("_", 1)[0]
        after = (self.route[self.route.index(edge) + 1]
                 if edge in self.route[:-1] else None)
        taken = ([lk for lk in links if lk[1] == lane]
                 or [lk for lk in links if lk[0].rsplit("_", 1)[0] == after] or links)
        state = strictest(lk[2] for lk in taken)
        if state in SIGNAL_RED:
            self.tally.red_lights_entered += 1
        elif state in GIVE_WAY_STATES or state in STOP_STATES:
            if self.rules is None:
                self.rules = Rules(load_road(self.scenario.net_file), self.route, ego.length)
            road = self.rules.road
            index = road.lane_index(prev)
            to = {lk[0] for lk in taken}
            own = [c for c in road.lane_conns[index] if c.to_lane in to] if index >= 0 else []
            seen = [Seen(o.state, o.length) for o in others]
            # the driver's own yield test (docs/model.md, Yielding), on the true states: one
            # definition of "a vehicle with the right of way is coming", not a second one here
            if own and self.rules.foe_coming(own, sumo.signal_states(), seen,
                                             self.params.driver, ego.state):
                self.tally.right_of_way_violations += 1

    def ego_left(self, ego: VehicleView) -> bool:
        x, y = ego.state[0], ego.state[1]
        xmin, ymin, xmax, ymax = self.bounds
        return not (xmin <= x <= xmax and ymin <= y <= ymax)

    def clear_earlier_outputs(self) -> None:
        """Delete the result files an earlier run left in ``out_dir``: this run is about to
        produce its own, and until now they are kept (see the module docstring)."""
        for name in _OUTPUT_FILES:
            (self.out_dir / name).unlink(missing_ok=True)

    # -- the loop, one SUMO step at a time -------------------------------------------------------
    # Each method below runs after a SUMO step and ends by placing the ego (and the scripted
    # vehicles) for the next one, so that a step listener, called after simulationStep, makes
    # the same SUMO calls in the same order as a loop that places before it steps.
    def begin(self, sumo: SumoAdapter, first: VehicleView) -> None:
        """The ego has just departed (``first``: its state as SUMO inserted it): check it, hand
        it to its controller, measure, decide the first planning step and place the ego."""
        ctrl = self.controller
        self.mode = (_IntegratedEgo if ctrl.drives_ego else _SumoEgo)(
            sumo, self.ego_id, self.dt, self.k, self.params.driver.wheelbase_ratio)
        self.check_ego_size(first)
        self.check_ego_departure(sumo, first)
        self.t = t = sumo.state_time()
        self.ego = self.mode.start(first)
        route = self.route = sumo.route(self.ego_id)
        self.tally.depart_time = t
        road = load_road(self.scenario.net_file) if ctrl.drives_ego else None
        ctrl.start(RunContext(net_file=self.scenario.net_file, road=road, params=self.params,
                              rng=np.random.default_rng(self.seed), dt=self.dt,
                              ego_length=self.ego.length, ego_width=self.ego.width,
                              ego_departure_speed=float(first.state[3]), out_dir=self.out_dir,
                              ego_route=route, ego_arrival_pos=self.scenario.ego_arrival_pos))
        if road is not None:
            self.mode.arrive_at(road.route_end(route, self.scenario.ego_arrival_pos))
        self.clear_earlier_outputs()
        self.phase = "driving"
        self.step = 0
        self.others, self.truth, collided = self.observe(sumo, t, self.ego, sumo.vehicle_ids())
        if self.view is not None:
            self.view.start()
        if collided:
            self._collision(sumo)
        else:
            self._plan(sumo)

    def after_step(self, sumo: SumoAdapter) -> None:
        """SUMO has stepped: read the ego and the others and measure; then decide, at the end of
        a planning step, and place the ego for the next SUMO step, or end the drive."""
        self.t = t = sumo.state_time()
        ids = sumo.vehicle_ids()
        if self.ego_id not in ids:
            return self._stop("ego_arrived" if self.ego_id in sumo.arrived_ids() else "ego_removed")
        self.ego = self.mode.after_step(self.ego)
        if self.mode.arrived(self.ego):
            return self._stop("ego_arrived")
        self.others, self.truth, collided = self.observe(sumo, t, self.ego, ids)
        if collided:
            return self._collision(sumo)
        if self.ego_left(self.ego):
            return self._stop("ego_left_net")
        if self.sub == self.k:
            self._plan(sumo)
        else:
            self._place(sumo)

    def _plan(self, sumo: SumoAdapter) -> None:
        """One planning step: the controller decides, the trace gets its row."""
        t = self.t
        decision = self.controller.act(Observation(step=self.step, time=t, ego=self.ego,
                                                   others=tuple(self.others),
                                                   signals=sumo.signal_states()))
        if self.view is not None:
            self.view.update(self.step, self.ego.state, decision)
        self.ego, accel, steer_rate = self.mode.action(self.ego, decision)
        self.rows.append(trace_row(self.identity, self.step, t, self.ego, self.others, self.truth,
                                   steer_rate, decision.columns, False, self.mode.delta_known,
                                   sumo.leader(self.ego_id, LEADER_LOOKAHEAD)))
        self.tally.stand(t, self.ego, decision.columns.get("rule") if "rule" in decision.columns
                         else None, leader_near(self.ego, self.others, self.truth.gaps))
        if t >= self.end - _EPS:
            return self._stop("end_time")
        self.step += 1
        self.sub = 0
        self._place(sumo)

    def _place(self, sumo: SumoAdapter) -> None:
        """Place the ego and the scripted vehicles for the next SUMO step."""
        self.ego = self.mode.advance(self.ego)
        if self.lead:
            self.place_maneuvers(sumo, self.t + self.step_length, self.others)
        self.sub += 1

    def _collision(self, sumo: SumoAdapter) -> None:
        self.rows.append(trace_row(self.identity, self.step, self.t, self.ego, self.others,
                                   self.truth, math.nan, {}, True, self.mode.delta_known,
                                   sumo.leader(self.ego_id, LEADER_LOOKAHEAD)))
        self._stop("collision")

    def _stop(self, reason: str) -> None:
        """The drive ends: record why and when in the tally."""
        self.tally.end_reason, self.tally.end_time = reason, self.t
        self.phase = "ended"

    def check_waiting(self, sumo: SumoAdapter) -> None:
        """:class:`UserError` where the ego, not on the road after this step, never will be: SUMO
        dropped it, or the simulation's end came first."""
        sc = self.scenario
        t = sumo.state_time()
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

    # -- results -------------------------------------------------------------------------------
    def summary(self, wall_seconds: float) -> dict:
        return summary_row(self.identity, self.rows, self.tally, self.controller.name, self.ego_id,
                           wall_seconds)

    def keep_incomplete(self) -> None:
        """Write the rows so far to ``trace.incomplete.csv`` (``.parquet`` with ``fmt``
        parquet): a failure cut the drive short."""
        if self.rows:
            with contextlib.suppress(OutputError):  # the failure itself is what to report
                write_table_atomic(self.out_dir / "trace.incomplete", self.rows,
                                   column_order(self.rows, TRACE_COLUMNS + TRACE_EXTRA_COLUMNS),
                                   self.fmt)

    def write_results(self, wall_seconds: float) -> RunResult:
        """The controller's own files, ``trace.csv`` and ``summary.csv`` of an ended drive;
        :class:`SimulationError` if they cannot be written."""
        try:
            self.controller.finish(self.out_dir)
            trace_path = write_table_atomic(
                self.out_dir / "trace", self.rows,
                column_order(self.rows, TRACE_COLUMNS + TRACE_EXTRA_COLUMNS), self.fmt)
            summary = self.summary(wall_seconds)
            summary_path = write_table_atomic(self.out_dir / "summary", [summary],
                                              SUMMARY_COLUMNS + SUMMARY_EXTRA_COLUMNS, self.fmt)
        except OutputError as exc:  # the simulation ran: its results could not be kept (exit 3)
            raise SimulationError(f"{exc} (the run finished, but no "
                                  f"{table_name('summary', self.fmt)} was written)") from None
        return RunResult(summary=summary, trace_path=trace_path, summary_path=summary_path,
                         scenario=self.scenario)


class ActiveInferenceDriver(StepListener):
    """A SUMO step listener that drives vehicles of a simulation someone else runs with the
    active inference driver, and writes each one's ``trace.csv`` and ``summary.csv``
    (``docs/api.md``; ``docs/outputs.md``, One directory per vehicle)::

        traci.start(["sumo", "-c", "x.sumocfg", "--seed", "0"])   # or libsumo.start
        traci.addStepListener(ActiveInferenceDriver("ego", "out"))
        while traci.simulation.getMinExpectedNumber() > 0:
            traci.simulationStep()

    ``vehicles``: one vehicle id or several, or ``vtype``: a vType id, whose every vehicle is
    driven. Each is driven from the SUMO step in which it departs until it arrives (its front
    bumper at the end of its route), collides (ground truth), leaves the net or is removed; a
    driven vehicle still in the simulation when its drive ends is removed from it (as arrived at
    the end of its route). Each has its own controller, belief and random generator (``seed``),
    perceives the others as SUMO's vehicles, and writes into ``out_dir/<vehicle id>/``. The
    scenario's scripted manoeuvres are triggered by the first vehicle driven (the first of
    ``vehicles``; with ``vtype``, the first to depart) and never act on a driven vehicle.

    What it learns from the simulation, at its first step: the sumocfg (SUMO's
    ``configuration-file`` option, unless ``sumocfg`` is given), and from it the net, the
    manoeuvres and each vehicle's ``aif.*`` params; the step length (it must divide the driver's
    ``dt``); the seed (SUMO's ``seed`` option, unless ``seed`` is given). ``overrides``:
    parameter name -> value, as ``--set`` gives them, applied after the ``aif.*`` params.
    ``api``: the ``libsumo`` or ``traci`` module the simulation runs behind (None: libsumo's if
    one is loaded, else traci's).

    :meth:`step` runs after every SUMO step: it reads the vehicles and measures, decides at the
    end of a planning step and places the driven vehicles for the next SUMO step. With
    ``vehicles`` it returns False (SUMO then removes the listener) once every drive has ended.
    :meth:`finish` ends the drives still running (end reason ``end_time``) and writes their
    results; traci calls it (``cleanUp``) when it closes, libsumo does not. Bad input raises
    :class:`UserError`, a SUMO failure :class:`SimulationError` with the rows so far kept in
    ``trace.incomplete.csv``.
    """

    def __init__(self, vehicles: str | Sequence[str] = (), out_dir=None, *, vtype: str | None = None,
                 seed: int | None = None, overrides: dict | None = None, sumocfg=None,
                 controller: str = "active_inference", api=None):
        ids = (vehicles,) if isinstance(vehicles, str) else tuple(vehicles)
        if bool(ids) == (vtype is not None) or len(set(ids)) != len(ids):
            raise UserError(f"ActiveInferenceDriver(vehicles={vehicles!r}, vtype={vtype!r}): name "
                            f"one vehicle id or several different ones, or a vType id")
        for vid in ids:
            _check_vehicle_id(vid)
        if out_dir is None:
            raise UserError("ActiveInferenceDriver(out_dir=None): name the directory the traces "
                            "go into")
        if seed is not None:
            _check_seed(seed, "ActiveInferenceDriver(seed=...)")
        check_encodable(out_dir, "ActiveInferenceDriver(out_dir=...)")
        self._ids, self._vtype, self._out_dir, self._seed = ids, vtype, Path(out_dir), seed
        self._overrides = [(str(name), value, f"ActiveInferenceDriver(overrides={{{name!r}: ...}})")
                           for name, value in (overrides or {}).items()]
        resolve_params(self._overrides)  # bad input now, before the simulation
        self._sumocfg, self._controller, self._api = sumocfg, controller, api
        make_controller(controller)
        self._sumo: SumoAdapter | None = None
        self._runs: list[_Run] = []
        self._driven: set[str] = set(ids)  # shared by the drives: no manoeuvre acts on these
        self._write = True  # aif-sumo run writes its results itself, after SUMO's log is checked
        self._claims = contextlib.ExitStack()
        self._wall0 = _time.perf_counter()
        self._failed = False
        #: vehicle id -> its :class:`RunResult`, as each drive ends
        self.results: dict[str, RunResult] = {}

    @classmethod
    def _of(cls, sumo: SumoAdapter, runs: list[_Run]) -> "ActiveInferenceDriver":
        """The listener of ``aif-sumo run``: its own simulation and drives, results written by
        the runner."""
        self = cls.__new__(cls)
        self._sumo, self._runs, self._write, self._failed = sumo, runs, False, False
        self._vtype, self._claims, self.results = None, contextlib.ExitStack(), {}
        return self

    def _attach(self) -> None:
        sumo = SumoAdapter.attach(self._api)
        self._cfg = self._sumocfg or sumo.option("configuration-file")
        if not self._cfg:
            raise UserError("ActiveInferenceDriver: the simulation was started without a "
                            "sumocfg (-c); pass sumocfg=... naming the configuration whose net, "
                            "routes and aif.* params it runs")
        self._seed = self._seed if self._seed is not None else sumo.seed
        _check_seed(self._seed, "SUMO's --seed")
        self._sumo = sumo
        for vid in self._ids:
            self._add(vid)

    def _add(self, vid: str) -> None:
        """Drive ``vid`` from its departure on."""
        try:
            scenario = load_scenario(Path(self._cfg), vid)
        except UserError as exc:  # load_scenario names the command line's way to choose
            how = (f"vehicle '{vid}' of vType '{self._vtype}' is no <vehicle> or <trip> of the "
                   f"route files (a flow's?): only those are driven yet" if self._vtype else
                   f"ActiveInferenceDriver(vehicles=...): '{vid}':")
            raise UserError(str(exc).replace(f"--ego {vid}:", how, 1)) from None
        out_dir = self._claims.enter_context(claim_directory(self._out_dir / vid,
                                                             "ActiveInferenceDriver(out_dir=...)"))
        for name in _OUTPUT_FILES + ("predictions.npz",):
            check_kind(out_dir / name, True, "the driver", "remove it, or choose another out_dir")
        run = _Run(scenario, out_dir, self._seed, self._controller, self._overrides)
        run.use_step_length(self._sumo.step_length)
        run.lead, run.driven = not self._runs, self._driven
        if not self._runs:
            self._sumo.scenario = scenario  # for the file names in SUMO's messages
        self._driven.add(vid)
        self._runs.append(run)

    def step(self, t=0) -> bool:
        """After a SUMO step: advance every drive (see the class docstring). False once no
        drive is left to come."""
        if self._failed:
            return False
        try:
            if self._sumo is None:
                self._attach()
            sumo = self._sumo
            if self._vtype is not None:
                for vid in sumo.departed_ids():
                    if vid not in self._driven and sumo.read(vid).type_id == self._vtype:
                        _check_vehicle_id(vid)
                        self._add(vid)
            for run in self._runs:
                if run.phase == "waiting":
                    if run.ego_id in sumo.vehicle_ids():
                        run.begin(sumo, sumo.read(run.ego_id))
                elif run.phase == "driving":
                    run.after_step(sumo)
                if run.phase == "ended" and self._write and run.ego_id not in self.results:
                    self._release(run)
        except BaseException as exc:
            if self._write:
                self._failed = True
                if not isinstance(exc, UserError):
                    for run in self._runs:
                        run.keep_incomplete()
                self._claims.close()
                kept = [str(run.out_dir / "trace.incomplete.csv") for run in self._runs if run.rows]
                if isinstance(exc, SimulationError) and kept:
                    raise SimulationError(f"{exc} (rows so far kept in {', '.join(kept)})") from None
            raise
        if self._vtype is None and all(run.phase == "ended" for run in self._runs):
            self._claims.close()
            return False
        return True

    def _release(self, run: _Run) -> None:
        """Give an ended drive's vehicle back (remove it, if the runner placed it) and write its
        results."""
        if run.controller.drives_ego and run.ego_id in self._sumo.vehicle_ids():
            self._sumo.remove(run.ego_id, arrived=run.tally.end_reason == "ego_arrived")
        self.results[run.ego_id] = run.write_results(_time.perf_counter() - self._wall0)

    def finish(self) -> dict[str, RunResult]:
        """End the drives still running (at the last SUMO step, end reason ``end_time``) and
        write their results; return :attr:`results`. Call it when your loop stops before the
        driven vehicles have arrived."""
        if self._write and not self._failed:
            try:
                for run in self._runs:
                    if run.phase == "driving":
                        run._stop("end_time")
                        self._release(run)
            finally:
                self._claims.close()
        return self.results

    def cleanUp(self) -> None:
        """traci calls it as it removes the listener (also on ``traci.close()``)."""
        self.finish()


def _check_vehicle_id(vid) -> None:
    if not isinstance(vid, str) or vid in ("", ".", "..") or "/" in vid or "\0" in vid:
        raise UserError(f"ActiveInferenceDriver: vehicle id {vid!r} cannot name its output "
                        f"directory out_dir/<id>; drive vehicles whose ids are file names")


def _check_seed(seed, what: str) -> None:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= MAX_SEED:
        raise UserError(f"{what} {seed}: must be an integer in [0, {MAX_SEED}] (SUMO's seed range)")


def run_scenario(sumocfg, out_dir, seed: int = 0, ego: str | None = None,
                 controller: str = "active_inference",
                 overrides: Sequence[tuple[str, str, str]] = (), gui: bool = False,
                 screenshots: Path | None = None, max_sim_time: float | None = None,
                 confine: bool = False, fmt: str = "csv",
                 sumo_outputs: Sequence[str] = ()) -> RunResult:
    """Run one scenario with one seed and write ``out_dir/trace.csv`` and ``out_dir/summary.csv``.

    ``overrides``: ``(name, value, source)`` parameter overrides (``--set``), applied after the
    ego's ``aif.*`` params. ``gui``: run in sumo-gui with the live view of :mod:`.gui` (same
    trace), saving a PNG per planning step into ``screenshots`` if given. ``max_sim_time``: the
    simulated time (s) the run may last (``scenario.check_sim_time``). ``confine``: restrict this
    process's writes to the run directory and the caches (``cosim.confine``; irrevocable: for a
    process that exists for this run only). ``fmt``: ``csv`` or ``parquet``, the format of the
    trace and summary (:data:`~.outputs.TABLE_FORMATS`). ``sumo_outputs``: SUMO's own outputs to
    write into ``out_dir`` (names of :data:`~.outputs.SUMO_OUTPUTS`; ``docs/outputs.md``). Raises
    :class:`UserError` for bad input (before SUMO starts wherever it can) and
    :class:`SimulationError` if SUMO fails mid-run. See the module docstring.
    """
    wall0 = _time.perf_counter()
    _check_seed(seed, "--seed")
    # sumo-gui's own options are fine in a GUI run; ports and outputs never are
    check_format(fmt)
    sumo_outputs = parse_sumo_outputs(sumo_outputs)
    check_encodable(out_dir, "--out")
    check_encodable(Path(sumocfg).absolute(), "SCENARIO")
    scenario = load_scenario(Path(sumocfg), ego, allow_options=GUI_OPTIONS if gui else frozenset(),
                             max_sim_time=MAX_SIM_TIME if max_sim_time is None else max_sim_time)
    check_ego_marker(scenario)
    run = _Run(scenario, Path(out_dir), seed, controller, overrides)
    with claim_directory(out_dir) as out_dir:
        if confine:
            confine_writes(run_directories(out_dir))
        partial = {name: temporary_path(out_dir / SUMO_OUTPUTS[name]) for name in sumo_outputs}
        try:
            return _run_claimed(run, scenario, out_dir, seed, wall0, gui, screenshots, fmt, partial)
        finally:  # SUMO's outputs of a run that did not end are never left looking whole
            for tmp in partial.values():
                with contextlib.suppress(OSError):
                    tmp.unlink(missing_ok=True)


def _run_claimed(run: _Run, scenario: Scenario, out_dir: Path, seed: int, wall0: float,
                 gui: bool, screenshots: Path | None, fmt: str,
                 partial: dict[str, Path]) -> RunResult:
    for name in _OUTPUT_FILES + ("sumo.log", "predictions.npz"):
        check_kind(out_dir / name, True, "the run", "remove it, or choose another --out")
    run.out_dir = out_dir
    run.fmt = fmt
    # SUMO opens its error log by path: the run creates it first, never through a link, in the
    # directory it holds, so that SUMO finds a regular file of the run's own there
    with open_for_writing(out_dir / "sumo.log"):
        pass
    # SUMO's own outputs likewise, under temporary names until SUMO has closed them whole
    for tmp in partial.values():
        with open_for_writing(tmp):
            pass
    sumo_options = {**run.sumo_options, **output_options(partial)}
    if gui:
        check_display()
        options, follow = gui_options(scenario, out_dir)
        sumo = SumoAdapter(scenario.sumocfg, seed, out_dir / "sumo.log", sumo_options,
                           backend="traci", gui_options=options, scenario=scenario)
        run.view = LiveView(sumo, run.ego_id, follow, scenario.net_boundary, screenshots)
    else:
        sumo = SumoAdapter(scenario.sumocfg, seed, out_dir / "sumo.log", sumo_options,
                           scenario=scenario)
    driver = ActiveInferenceDriver._of(sumo, [run])
    started = False
    try:
        sumo.start()
        started = True  # a load error SUMO reported is the cause, before any warning
        run.use_step_length(sumo.step_length)
        while run.phase != "ended":
            try:
                sumo.step()
            except SimulationError as exc:
                if run.phase != "waiting":
                    raise
                # SUMO reads routes as it inserts vehicles: before the ego is on the road, a
                # failure is a route or departure that cannot be, i.e. bad input
                files = ", ".join(str(p) for p in scenario.route_files) or str(scenario.sumocfg)
                raise UserError(f"{files}: SUMO refused a route or departure before the ego "
                                f"'{run.ego_id}' departed: {getattr(exc, 'reason', exc)}") from None
            driver.step()
            if run.phase == "waiting":
                run.check_waiting(sumo)
        if run.view is not None:
            run.view.finish(flush=True)
    except BaseException as exc:
        if not isinstance(exc, UserError):
            run.keep_incomplete()
        if started and isinstance(exc, (UserError, SimulationError)):
            sumo.close()  # SUMO writes its log as it closes: an input it dropped is the cause
            sumo.check_dropped_input()
        if isinstance(exc, SimulationError):
            raise SimulationError(f"{exc} (rows so far kept in "
                                  f"{out_dir / table_name('trace.incomplete', fmt)})"
                                  if run.rows else str(exc)) from None
        raise
    finally:
        sumo.close()
    sumo.check_dropped_input()
    try:
        for name, tmp in partial.items():  # SUMO closed them whole
            publish(tmp, out_dir / SUMO_OUTPUTS[name])
    except OutputError as exc:  # the simulation ran: its results could not be kept (exit 3)
        raise SimulationError(f"{exc} (the run finished, but no {table_name('summary', fmt)} "
                              f"was written)") from None
    return run.write_results(_time.perf_counter() - wall0)
