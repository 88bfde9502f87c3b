"""The one module that talks to SUMO: through libsumo, in this process, or through traci to a
``sumo-gui`` process for the live view.

Backends. ``libsumo`` (the default, and the only one batches use) runs the simulation in this
process. ``traci`` starts the ``sumo-gui`` binary the ``eclipse-sumo`` wheel ships
(``sumo.SUMO_HOME/bin/sumo-gui``) and talks to it over a socket; traci has libsumo's API and sends
doubles as doubles, so the same seed gives the same simulation, and the same ``trace.csv``, with
either backend. Only the traci backend draws (:meth:`SumoAdapter.draw_polygon`,
:meth:`SumoAdapter.draw_poi`, :meth:`SumoAdapter.set_color`, :meth:`SumoAdapter.track`,
:meth:`SumoAdapter.screenshot`); what it draws is chosen in :mod:`.gui`.

libsumo runs one simulation per process, and a simulation that failed or was not closed leaves the
process unusable for another: :class:`SumoAdapter` is a context manager that always closes it.

Attached. :meth:`SumoAdapter.attach` wraps a simulation someone else started (``traci.start`` or
``libsumo.start`` in a user's own loop, ``docs/api.md``): the adapter reads, places and draws as
it does for its own, but never starts, steps or closes that simulation; its owner does.

Conventions. SUMO reports a vehicle's *front bumper centre* and its *navigational angle* (deg,
clockwise from north); the model uses the *footprint centre* and the *mathematical heading* (rad,
counter-clockwise from east). :func:`front_to_centre` and :func:`centre_to_front` are the only
conversions between the two:

    theta = radians(90 - angle),  centre = front - (L / 2) (cos theta, sin theta)

Time. After ``simulationStep()`` SUMO's clock (``simulation.getTime()``) is one step length ahead
of the instant the vehicle states describe (the step that was just executed started there), so
:meth:`SumoAdapter.state_time` is ``getTime() - step_length``: the departure instant of a vehicle
inserted at ``depart="0"`` is 0.

Testing hook: with the environment variable ``AIF_SUMO_FAULT_AT_STEP=N`` the N-th simulation step
fails as if SUMO had raised an error, so the handling of a SUMO failure mid-run can be exercised.
"""
from __future__ import annotations

import contextlib
import io
import math
import os
import re
import sys
import tempfile
from pathlib import Path

import libsumo
import numpy as np

from ..errors import SimulationError, UserError
from ..model.kinematics import wrap_angle
from .inputs import held_directory, release_directory, stage
from .interface import VehicleView
from .sumo_home import sumo_binary

# docs/architecture.md, "SUMO options": a collision is recorded (not a teleport), only touching
# counts, on junctions too, and a vehicle standing still is never teleported away. Added when the sumocfg does not set them.
COLLISION_OPTIONS: dict[str, str] = {
    "collision.action": "warn",
    "collision.mingap-factor": "0",
    "collision.check-junctions": "true",
    "time-to-teleport": "-1",
}
#: ``--sumo-output``: SUMO's own outputs a run may ask for (docs/outputs.md, SUMO's own outputs)
#: -> the options that make SUMO write one into the path given. SSM: a device on every vehicle,
#: the ego included, logging the conflicts by time to collision, deceleration rate to avoid a
#: crash and post-encroachment time at SUMO's default thresholds (3 s, 3 m/s², 2 s)
SUMO_OUTPUT_OPTIONS: dict[str, tuple[tuple[str, str | None], ...]] = {
    "fcd": (("fcd-output", None),),
    "ssm": (("device.ssm.probability", "1"), ("device.ssm.measures", "TTC DRAC PET"),
            ("device.ssm.file", None)),
    "tripinfo": (("tripinfo-output", None),),
}
FAULT_ENV = "AIF_SUMO_FAULT_AT_STEP"
STAGING_PREFIX = "aif-sumo-input-"  # the checked copy SUMO loads (inputs.held_directory)
SUMO_ERRORS = (libsumo.TraCIException, libsumo.FatalTraCIError)
BACKENDS = ("libsumo", "traci")
VIEW = "View #0"  # sumo-gui's main view
#: what libsumo raises with when SUMO fails to load: the reason is in SUMO's own error lines
UNINFORMATIVE = ("", "Process Error", "unknown SUMO error")
#: how SUMO's console messages start (an indented line after one continues it)
SUMO_MESSAGES = ("Warning:", "Error:", "Message:", "Quitting (on error)")
MAX_ERRORS = 3  # SUMO errors named in one message; the first is the cause, the rest follow from it
#: docs/architecture.md, "SUMO's warnings that drop input": the starts of the warnings with which
#: SUMO loads or inserts a vehicle, route, stop or position other than the scenario wrote it
#: (SUMO's own words; ``.*`` stands for an id or a value)
DROPPING_WARNINGS = tuple(re.compile(p) for p in (
    r"Invalid depart\w* .* given for .*instead",  # "... Inserting at lane end instead."
    r"Invalid \w+ .* given for .*\. Using edge end instead",
    r"Vehicle '.*' will not be able to arrive",
    r"Vehicle '.*' has no valid route",
    r"Vehicle '.*' ignores arrivalPos",
    r"Removing vehicle '.*' which has no valid route",
    r"No route for vehicle '",
    r"No connection between edge '",
    r"Ignoring (unordered )?stop at '",
    r"Ignoring child element '",
    r"Ignoring departEdge ",
    r"Ignoring arrivalPos for ",
    r"Skipping .* with triggered departure",
))


def _summary(errors: list[str]) -> str:
    """SUMO's errors as one line: the first (the cause) and up to ``MAX_ERRORS - 1`` after it."""
    shown = " ".join(e if e.endswith((".", "!", ")")) else e + "." for e in errors[:MAX_ERRORS])
    more = len(errors) - MAX_ERRORS
    return shown + (f" (and {more} more SUMO error{'s' if more > 1 else ''})" if more > 0 else "")


def _errors_in(text: str) -> list[str]:
    """The errors SUMO wrote to stderr, one string each: an ``Error:`` line with the indented
    lines after it (``In file '...'``, ``At line/column ...``) and an ``Error: (At line/column
    ...)`` line that only locates the one before."""
    errors: list[str] = []
    follows = False  # the line before belongs to an error
    for ln in text.splitlines():
        if ln.startswith("Error:"):
            message = " ".join(ln.split(":", 1)[1].split())
            if errors and message.startswith("(At "):
                errors[-1] += " " + message
            elif message:
                errors.append(message)
            follows = True
        elif follows and errors and ln[:1].isspace() and ln.strip():
            errors[-1] += " " + " ".join(ln.split())
        else:
            follows = False
    return errors


def load_errors(sumocfg: Path, begin: float, log_file: Path) -> list[str]:
    """SUMO's errors on loading ``sumocfg`` and all its routes (``--route-steps -1``) in a run of
    no length, one string each (:func:`_errors_in`; empty: it loads). In a ``sumo`` process of
    its own: a libsumo simulation that failed to load leaves this process unusable. For a
    scenario :func:`~.scenario.load_scenario` has checked (it writes nothing but ``log_file``)."""
    import subprocess

    binary = sumo_binary("sumo")
    if binary is None:
        raise UserError("no sumo binary found (it comes with the eclipse-sumo package: "
                        "pip install eclipse-sumo)")
    # no schema validation: a run's libsumo loads the staged copy without it
    cmd = [binary, "-c", str(sumocfg), "--end", repr(float(begin)), "--route-steps", "-1",
           "--xml-validation", "never", "--xml-validation.net", "never",
           "--xml-validation.routes", "never",
           "--no-warnings", "true", "--no-step-log", "true", "--duration-log.disable", "true",
           "--error-log", str(log_file)]
    proc = subprocess.run(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True, errors="replace")
    try:
        logged = log_file.read_text(errors="replace")
    except OSError:
        logged = ""
    errors = _errors_in(logged) or _errors_in(proc.stderr)
    if proc.returncode != 0 and not errors:
        errors = [f"sumo exited with status {proc.returncode}"]
    return errors


def gui_binary() -> str:
    """The ``sumo-gui`` of :func:`sumo_binary`; UserError if there is none."""
    found = sumo_binary("sumo-gui")
    if not found:
        raise UserError("--gui: no sumo-gui binary found (it comes with the eclipse-sumo package: "
                        "pip install eclipse-sumo)")
    return found


def _traci():
    """The ``traci`` module, imported only for the live view or a user's traci loop."""
    import traci

    return traci


def front_to_centre(x, y, angle_deg, length):
    """SUMO front bumper (m) and navigational angle (deg) -> footprint centre (m), heading (rad)."""
    theta = float(wrap_angle(math.radians(90.0 - angle_deg)))
    return x - 0.5 * length * math.cos(theta), y - 0.5 * length * math.sin(theta), theta


def output_options(paths: dict[str, Path]) -> dict[str, str]:
    """The SUMO options that make SUMO write each of its outputs ``name -> path``
    (:data:`SUMO_OUTPUT_OPTIONS`)."""
    options: dict[str, str] = {}
    for name, path in paths.items():
        for option, value in SUMO_OUTPUT_OPTIONS[name]:
            options[option] = str(path) if value is None else value
    return options


def centre_to_front(x, y, theta, length):
    """Footprint centre (m) and heading (rad) -> SUMO front bumper (m), navigational angle (deg)."""
    angle = (90.0 - math.degrees(theta)) % 360.0
    return x + 0.5 * length * math.cos(theta), y + 0.5 * length * math.sin(theta), angle


class SumoAdapter:
    """Start, step, read, place and close one libsumo simulation.

    ``options``: extra SUMO command-line options (name without dashes -> value), appended after
    ``-c sumocfg``, so they win over the file. SUMO's warnings and errors go to ``log_file``, not
    to the console. ``backend``: ``libsumo`` or ``traci`` (``sumo-gui``; see the module docstring);
    ``gui_options`` are appended for ``sumo-gui`` only (window size, settings file).
    ``scenario``: the checked :class:`~.scenario.Scenario`; SUMO then loads its checked copy
    (:func:`~.inputs.stage`, in a private temporary directory removed on :meth:`close`), not the
    files on disk, and SUMO's messages name the user's files.
    """

    def __init__(self, sumocfg: Path, seed: int, log_file: Path, options: dict[str, str] | None = None,
                 backend: str = "libsumo", gui_options: dict[str, str] | None = None,
                 scenario=None):
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.sumocfg = Path(sumocfg)
        self.seed = int(seed)
        self.log_file = Path(log_file)
        self.options = dict(options or {})
        self.backend = backend
        self.gui_options = dict(gui_options or {})
        self.step_length = math.nan
        self._running = False
        self._steps = 0
        self._fault_at = int(os.environ.get(FAULT_ENV, "0") or 0)
        self._static: dict[str, tuple[float, float, str]] = {}
        self._reinserted = 0  # routes added for vehicles inserted again (their ids' suffix)
        self._drawn_polygons: dict[str, tuple[int, ...]] = {}  # id -> colour
        self._drawn_pois: set[str] = set()
        self._devnull = None
        self._api = libsumo
        self._errors: tuple[type[BaseException], ...] = SUMO_ERRORS
        if backend == "traci":
            traci = _traci()
            self._api = traci
            self._errors = SUMO_ERRORS + (traci.TraCIException, traci.FatalTraCIError)
        self._tls_links: dict[str, list[list[tuple[str, str]]]] | None = None
        self.scenario = scenario
        self._load_cfg = self.sumocfg  # what SUMO loads: the staged copy once start() made it
        self._staging: str | None = None
        self._staging_lock = -1  # the flock the staging directory holds while SUMO reads it
        self._captured = None  # (temporary file, saved stderr) while SUMO's stderr is captured
        self._names: dict[str, str] = {}  # staged path -> the user's file
        self._attached = False  # a simulation someone else started (attach)

    # lifecycle -------------------------------------------------------------------------------
    @classmethod
    def attach(cls, api=None, scenario=None) -> "SumoAdapter":
        """An adapter of the simulation already running behind ``api`` (the ``libsumo`` or
        ``traci`` module; None: libsumo's if it has one loaded, else traci's current connection).
        Its :meth:`start`, :meth:`step` and the simulation's end belong to whoever started it;
        :meth:`close` only lets go of it. ``scenario``: the :class:`~.scenario.Scenario` the
        simulation runs, for the file names in messages."""
        if api is None:
            api = libsumo if libsumo.simulation.isLoaded() else _traci()
        self = cls(scenario.sumocfg if scenario is not None else Path("."), 0, Path(os.devnull),
                   backend="libsumo" if api is libsumo else "traci", scenario=scenario)
        self._api = api
        self._attached = True
        self._running = True
        try:
            self.step_length = float(api.simulation.getDeltaT())
        except self._errors as exc:
            raise self.fail(exc, "reading the step length") from None
        self.seed = int(self.option("seed"))
        return self

    def command(self) -> list[str]:
        binary = "sumo" if self.backend == "libsumo" else gui_binary()
        cmd = [binary, "-c", str(self._load_cfg), "--seed", str(self.seed),
               "--no-warnings", "false", "--aggregate-warnings", "-1",
               "--error-log", str(self.log_file),
               "--no-step-log", "true", "--duration-log.disable", "true"]
        for name, value in self.options.items():
            cmd += [f"--{name}", str(value)]
        if self.backend == "traci":
            cmd += ["--start", "true", "--quit-on-end", "true"]
            for name, value in self.gui_options.items():
                cmd += [f"--{name}", str(value)]
        return cmd

    def start(self) -> None:
        if self._attached:
            raise RuntimeError("an attached simulation is started by its owner")
        if self.scenario is not None and self._staging is None:
            staging, self._staging_lock = held_directory(STAGING_PREFIX)
            self._staging = str(staging)
            try:
                self._load_cfg, self._names = stage(self.scenario, staging)
            except BaseException:
                self._remove_staging()
                raise
        # SUMO prints what it finds wrong with its options to the process's stderr before its
        # error log exists, and its warnings as it closes: capture it, so that an error names
        # SUMO's reason in one line and the warnings stay in sumo.log
        self._captured = (tempfile.TemporaryFile(), os.dup(2))
        os.dup2(self._captured[0].fileno(), 2)
        failure = None
        try:
            if self.backend == "traci":
                # traci prints its connection retries; sumo-gui's own console output is not ours
                self._devnull = open(os.devnull, "w")
                with contextlib.redirect_stdout(io.StringIO()):
                    self._api.start(self.command(), stdout=self._devnull)
            else:
                self._api.start(self.command())
        except self._errors as exc:
            failure = exc
        finally:
            if failure is not None or self.backend == "traci":
                early = _errors_in(self._restore_stderr())
            else:  # libsumo's own stderr stays captured until close()
                sys.stderr.flush()
                self._captured[0].seek(0)
                early = _errors_in(self._captured[0].read().decode(errors="replace"))
        if failure is not None:
            self._running = True  # a half-started simulation must still be closed
            self.close()
            reason = self._message(failure)
            logged = self._log_errors()
            if logged:  # the log's first error is the cause; libsumo raises with the last
                extra = [] if reason in UNINFORMATIVE or reason in logged else [reason]
                reason = self._message(failure, logged + extra)
            if early and reason in UNINFORMATIVE:
                reason = _summary(early)
            elif early and reason.startswith("Could not load"):
                reason = f"{_summary(early)} ({reason})"
            raise UserError(f"{self.sumocfg}: SUMO could not load the scenario: "
                            f"{self._blame(reason)}") from None
        self._running = True
        # SUMO reports some errors and loads on without what they name (an option's bad value,
        # an unreadable file): the run would not be the scenario's, so it is bad input
        dropped = early + self._log_errors()
        if dropped:
            self.close()
            raise UserError(f"{self.sumocfg}: SUMO reported an error while loading the scenario "
                            f"and would run without what it names: "
                            f"{self._blame(self._message(Exception(), dropped))}")
        self.step_length = float(self._api.simulation.getDeltaT())

    def _restore_stderr(self) -> str:
        """Give the process its stderr back; return what SUMO wrote to it meanwhile."""
        if getattr(self, "_captured", None) is None:
            return ""
        captured, saved = self._captured
        self._captured = None
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)
        captured.seek(0)
        text = captured.read().decode(errors="replace")
        captured.close()
        return text

    def close(self) -> None:
        if self._attached:
            self._running = False
            return
        if self._running:
            self._running = False
            try:
                self._api.close()
            except self._errors:
                pass
        # SUMO's messages are in sumo.log; anything else on stderr was not SUMO's to swallow
        rest, sumos = [], False
        for ln in self._restore_stderr().splitlines(keepends=True):
            sumos = ln.startswith(SUMO_MESSAGES) or (sumos and ln[:1].isspace())
            if not sumos:
                rest.append(ln)
        if rest:
            sys.stderr.write("".join(rest))
        if getattr(self, "_devnull", None) is not None:
            self._devnull.close()
            self._devnull = None
        self._remove_staging()

    def _remove_staging(self) -> None:
        if getattr(self, "_staging", None) is not None:
            release_directory(Path(self._staging), self._staging_lock)
            self._staging = None

    def __enter__(self) -> "SumoAdapter":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def dropped_input(self) -> list[str]:
        """SUMO's warnings, in its log, that it loaded or inserted part of the scenario other than
        written (:data:`DROPPING_WARNINGS`), without the prefix, in the user's file names. SUMO
        writes its log when it closes: complete only after :meth:`close`."""
        try:
            lines = [ln.strip() for ln in self.log_file.read_text(errors="replace").splitlines()]
        except OSError:
            return []
        warnings = [" ".join(ln[len("Warning:"):].split()) for ln in lines if ln.startswith("Warning:")]
        return [self._message(Exception(w)) for w in warnings
                if any(p.match(w) for p in DROPPING_WARNINGS)]

    def check_dropped_input(self) -> None:
        """:class:`UserError` naming SUMO's first warning that dropped input (see
        :meth:`dropped_input`) and the file of the vehicle it names, if there is one."""
        dropped = self.dropped_input()
        if dropped:
            raise UserError(f"{self.sumocfg}: SUMO did not run the scenario as written: "
                            f"{self._blame(_summary(dropped))}")

    def _log_errors(self) -> list[str]:
        """The ``Error:`` lines of SUMO's log, one string each, without the prefix."""
        try:
            lines = [ln.strip() for ln in self.log_file.read_text(errors="replace").splitlines()]
        except OSError:
            return []
        return [" ".join(ln[len("Error:"):].split()) for ln in lines if ln.startswith("Error:")]

    def _message(self, exc: BaseException, logged: list[str] | None = None) -> str:
        """SUMO's own message: the exception's, else (or given ``logged``) the errors in the log
        (the first is the cause: "Invalid vehicle id ..." comes before "vehicle cannot be
        created"), with the user's file names for the staged copies'."""
        text = str(exc).strip()
        if logged or text in ("", "Process Error") or text.startswith("<libsumo"):
            errors = logged if logged is not None else self._log_errors()
            if errors:
                text = _summary(errors)
            elif not text or text.startswith("<libsumo"):
                text = "unknown SUMO error"
        text = " ".join(text.split())
        for staged, original in self._names.items():
            text = text.replace(staged, original)
        return text

    def _blame(self, reason: str) -> str:
        """``reason`` with the file that defines the first vehicle id it quotes, if any."""
        if self.scenario is None:
            return reason
        quoted = [(reason.find(f"'{vid}'"), vid) for vid in self.scenario.vehicle_files
                  if f"'{vid}'" in reason]  # an id may itself hold a quote
        if quoted:
            vid = min(quoted)[1]
            return f"{reason} (vehicle '{vid}' is in {self.scenario.vehicle_files[vid]})"
        return reason

    def fail(self, exc: BaseException, what: str) -> SimulationError:
        """A SimulationError for a libsumo exception raised while doing ``what``."""
        error = SimulationError(f"SUMO failed at t={self.state_time():.3f} s while {what}: "
                                f"{self._message(exc)}")
        error.reason = self._message(exc)  # SUMO's own words, for a caller that blames an input
        return error

    # stepping --------------------------------------------------------------------------------
    def step(self) -> None:
        """One SUMO step of ``step_length`` s."""
        if self._attached:
            raise RuntimeError("an attached simulation is stepped by its owner")
        self._steps += 1
        try:
            if self._fault_at and self._steps == self._fault_at:
                raise self._api.TraCIException(f"fault injected at step {self._steps} by {FAULT_ENV}")
            self._api.simulationStep()
        except self._errors as exc:
            raise self.fail(exc, "stepping") from None

    def state_time(self) -> float:
        """Time (s) of the vehicle states SUMO reports now (see the module docstring)."""
        if not self._running:
            return math.nan
        return float(self._api.simulation.getTime()) - self.step_length

    def option(self, name: str) -> str:
        """The value of SUMO's option ``name`` in this simulation (as SUMO prints it)."""
        try:
            return str(self._api.simulation.getOption(name))
        except self._errors as exc:
            raise self.fail(exc, f"reading the option '{name}'") from None

    def vehicle_ids(self) -> tuple[str, ...]:
        return tuple(self._api.vehicle.getIDList())

    def pending_ids(self) -> tuple[str, ...]:
        """Vehicles whose depart time has passed but that SUMO has not inserted yet."""
        return tuple(self._api.simulation.getPendingVehicles())

    def arrived_ids(self) -> tuple[str, ...]:
        return tuple(self._api.simulation.getArrivedIDList())

    def departed_ids(self) -> tuple[str, ...]:
        """Vehicles SUMO inserted in the last step."""
        return tuple(self._api.simulation.getDepartedIDList())

    # insertions the runner takes back (docs/architecture.md, Insertions beside the ego) --------
    def clearance(self, vid: str) -> tuple[float, float]:
        """``vid``'s ``minGap`` (m) and ``decel`` (m/s², > 0), as SUMO has them."""
        try:
            return float(self._api.vehicle.getMinGap(vid)), float(self._api.vehicle.getDecel(vid))
        except self._errors as exc:
            raise self.fail(exc, f"reading the vType of vehicle '{vid}'") from None

    def take_back(self, vid: str) -> dict:
        """Remove ``vid``, just inserted, from the net; return what :meth:`reinsert` needs to
        insert it again as it was: its type, the rest of its route, its departure lane index,
        position of its front bumper along that lane (m) and speed (m/s), and its stops."""
        api = self._api.vehicle
        try:
            route = api.getRoute(vid)[api.getRouteIndex(vid):]
            record = {"type": api.getTypeID(vid), "edges": tuple(route),
                      "lane": int(api.getLaneIndex(vid)), "pos": float(api.getLanePosition(vid)),
                      "speed": float(api.getSpeed(vid)),
                      # parking and triggers kept; a stop at a stopping place by its lane position
                      "stops": [(s.lane, float(s.endPos), float(s.duration), float(s.until),
                                 float(s.startPos), int(s.stopFlags) & 0b111)
                                for s in api.getStops(vid)]}
            api.remove(vid, self._api.constants.REMOVE_VAPORIZED)
        except self._errors as exc:
            raise self.fail(exc, f"taking back the insertion of vehicle '{vid}'") from None
        self._static.pop(vid, None)
        return record

    def reinsert(self, vid: str, record: dict) -> None:
        """Ask SUMO to insert ``vid`` again now, as :meth:`take_back` recorded it; SUMO inserts it
        at the recorded place when its own insertion rules allow, at this step or a later one."""
        self._reinserted += 1
        route_id = f"{vid}#reinserted{self._reinserted}"
        try:
            self._api.route.add(route_id, list(record["edges"]))
            self._api.vehicle.add(vid, route_id, typeID=record["type"], depart="now",
                                  departLane=str(record["lane"]), departPos=repr(record["pos"]),
                                  departSpeed=repr(max(record["speed"], 0.0)))
            for lane, end, duration, until, start, flags in record["stops"]:
                edge, index = lane.rsplit("_", 1)
                self._api.vehicle.setStop(vid, edge, end, int(index), duration, flags, start, until)
        except self._errors as exc:
            raise self.fail(exc, f"inserting vehicle '{vid}' again") from None

    # traffic lights --------------------------------------------------------------------------
    def signal_states(self) -> dict[tuple[str, str], str]:
        """The live state of every link a traffic light controls.

        ``(incoming lane id, outgoing lane id) -> state``, one SUMO signal character (``r`` red,
        ``y`` yellow, ``u`` red-yellow, ``G`` green, ``g`` green that yields, ``s`` stop, ``o``
        / ``O`` off); empty on a net without traffic lights. The links each light controls are
        read once; the states at every call (one ``getRedYellowGreenState`` per light).
        """
        try:
            if self._tls_links is None:
                tl = self._api.trafficlight
                self._tls_links = {
                    tls: [[(str(link[0]), str(link[1])) for link in group]
                          for group in tl.getControlledLinks(tls)]
                    for tls in tl.getIDList()}
            out: dict[tuple[str, str], str] = {}
            for tls, groups in self._tls_links.items():
                state = self._api.trafficlight.getRedYellowGreenState(tls)
                for group, char in zip(groups, state):
                    for key in group:
                        out[key] = char
            return out
        except self._errors as exc:
            raise self.fail(exc, "reading the traffic lights") from None

    # vehicles --------------------------------------------------------------------------------
    def read(self, vid: str) -> VehicleView:
        """``vid``'s true state now (steering angle 0: SUMO has none)."""
        try:
            static = self._static.get(vid)
            if static is None:
                static = (float(self._api.vehicle.getLength(vid)), float(self._api.vehicle.getWidth(vid)),
                          self._api.vehicle.getTypeID(vid))
                self._static[vid] = static
            length, width, type_id = static
            fx, fy = self._api.vehicle.getPosition(vid)
            x, y, theta = front_to_centre(fx, fy, self._api.vehicle.getAngle(vid), length)
            state = np.array([x, y, theta, float(self._api.vehicle.getSpeed(vid)), 0.0])
            return VehicleView(vid, state, float(self._api.vehicle.getAcceleration(vid)), length,
                               width, self._api.vehicle.getLaneID(vid), type_id)
        except self._errors as exc:
            raise self.fail(exc, f"reading vehicle '{vid}'") from None

    def lane(self, vid: str) -> str:
        """The id of the lane SUMO maps ``vid`` to now (the ``lane_id`` of :meth:`read`)."""
        try:
            return self._api.vehicle.getLaneID(vid)
        except self._errors as exc:
            raise self.fail(exc, f"reading vehicle '{vid}'") from None

    def lane_position(self, vid: str) -> tuple[float, float, float, float]:
        """Where ``vid`` is on its lane: the distance of its front bumper from the lane's start
        and its centre's lateral offset from the lane's centre line (m), and the lane's length
        and width (m)."""
        try:
            lane = self._api.vehicle.getLaneID(vid)
            return (float(self._api.vehicle.getLanePosition(vid)),
                    float(self._api.vehicle.getLateralLanePosition(vid)),
                    float(self._api.lane.getLength(lane)), float(self._api.lane.getWidth(lane)))
        except self._errors as exc:
            raise self.fail(exc, f"reading the lane position of vehicle '{vid}'") from None

    def leader(self, vid: str, lookahead: float) -> tuple[str, float] | None:
        """SUMO's leader of ``vid`` and the gap (m) from ``vid``'s front bumper to the leader's
        rear bumper, or None where SUMO sees none within ``lookahead`` m of that gap.

        ``getLeader`` searches the lane SUMO maps ``vid`` to and the lanes it expects ``vid`` to
        drive next (its best lanes along the route SUMO holds), through junctions' internal lanes,
        and returns the gap less ``vid``'s own ``minGap``; the ``minGap`` is added back here, so
        the gap is the bumpers' distance along the lanes (negative where they overlap). SUMO also
        returns a leader beyond ``lookahead`` (it searches at least the rest of ``vid``'s lane):
        that one is dropped, so that the look-ahead is the same everywhere.
        """
        try:
            found = self._api.vehicle.getLeader(vid, float(lookahead))
            if not found or not found[0]:  # None, or ("", -1) from older SUMO
                return None
            gap = float(found[1]) + float(self._api.vehicle.getMinGap(vid))
        except self._errors as exc:
            raise self.fail(exc, f"reading the leader of vehicle '{vid}'") from None
        return (found[0], gap) if gap <= lookahead else None

    def route(self, vid: str) -> tuple[str, ...]:
        """The edge ids of ``vid``'s route."""
        try:
            return tuple(self._api.vehicle.getRoute(vid))
        except self._errors as exc:
            raise self.fail(exc, f"reading the route of vehicle '{vid}'") from None

    def take_control(self, vid: str) -> None:
        """Switch off SUMO's own speed and lane-change control of ``vid``."""
        try:
            self._api.vehicle.setSpeedMode(vid, 0)
            self._api.vehicle.setLaneChangeMode(vid, 0)
        except self._errors as exc:
            raise self.fail(exc, f"taking control of vehicle '{vid}'") from None

    def hold_speed(self, vid: str, speed: float) -> None:
        """Keep ``vid`` at ``speed`` (m/s) while SUMO's driver still steers, follows and obeys its
        junction model (``setSpeed``); :meth:`release` ends the hold."""
        try:
            self._api.vehicle.setSpeed(vid, max(float(speed), 0.0))
        except self._errors as exc:
            raise self.fail(exc, f"holding the speed of vehicle '{vid}'") from None

    def release(self, vid: str) -> None:
        """Give ``vid``'s speed back to SUMO's driver (ends :meth:`hold_speed`)."""
        try:
            self._api.vehicle.setSpeed(vid, -1.0)
        except self._errors as exc:
            raise self.fail(exc, f"releasing vehicle '{vid}'") from None

    def place(self, vid: str, x: float, y: float, theta: float, v: float, length: float) -> None:
        """Put ``vid``'s footprint centre at (x, y) with heading theta for the next step.

        ``moveToXY(keepRoute=2)``: SUMO maps the vehicle to the nearest lane of any edge (so SUMO
        vehicles see it on their lanes and junctions) but keeps the exact position and angle, also
        off every lane.
        """
        fx, fy, angle = centre_to_front(x, y, theta, length)
        try:
            self._api.vehicle.moveToXY(vid, "", -1, fx, fy, angle, keepRoute=2)
            self._api.vehicle.setSpeed(vid, max(float(v), 0.0))
        except self._errors as exc:
            raise self.fail(exc, f"placing vehicle '{vid}'") from None

    def remove(self, vid: str, arrived: bool) -> None:
        """Take ``vid`` out of the simulation: as arrived (SUMO counts it among the arrivals),
        or vaporized."""
        constants = self._api.constants
        try:
            self._api.vehicle.remove(vid, constants.REMOVE_ARRIVED if arrived
                                     else constants.REMOVE_VAPORIZED)
        except self._errors as exc:
            raise self.fail(exc, f"removing vehicle '{vid}'") from None
        self._static.pop(vid, None)

    def lane_links(self, lane_id: str) -> list[tuple[str, str, str]]:
        """The links out of ``lane_id`` now: (the lane each leads to, its internal lane through
        the junction, its live state: the SUMO signal or link character)."""
        try:
            return [(str(link[0]), str(link[4]), str(link[5]))
                    for link in self._api.lane.getLinks(lane_id)]
        except self._errors as exc:
            raise self.fail(exc, f"reading the links of lane '{lane_id}'") from None

    def collisions(self) -> list[dict[str, object]]:
        """SUMO's own collision records of the last step."""
        try:
            records = self._api.simulation.getCollisions()
        except self._errors as exc:
            raise self.fail(exc, "reading collisions") from None
        return [{"time": self.state_time(), "collider": c.collider, "victim": c.victim,
                 "type": c.type, "lane": c.lane, "collider_speed": float(c.colliderSpeed),
                 "victim_speed": float(c.victimSpeed)} for c in records]

    # drawing (traci backend only; see aif_controller.cosim.gui) --------------------------------
    def _draw(self, what: str, call, *args, **kwargs):
        try:
            return call(*args, **kwargs)
        except self._errors as exc:
            raise self.fail(exc, what) from None

    def set_color(self, vid: str, rgba: tuple[int, int, int, int]) -> None:
        self._draw(f"colouring vehicle '{vid}'", self._api.vehicle.setColor, vid, rgba)

    def draw_polygon(self, pid: str, shape, rgba, fill: bool, layer: int, line_width: float = 0.1) -> None:
        """Add the polygon ``pid`` (world coordinates, m), or move it if it exists."""
        shape = [(float(x), float(y)) for x, y in shape]
        poly = self._api.polygon
        rgba = tuple(int(c) for c in rgba)
        if pid in self._drawn_polygons:
            self._draw(f"moving polygon '{pid}'", poly.setShape, pid, shape)
            if self._drawn_polygons[pid] != rgba:  # one round trip less per polygon and step
                self._draw(f"colouring polygon '{pid}'", poly.setColor, pid, rgba)
        else:
            self._draw(f"adding polygon '{pid}'", poly.add, pid, shape, rgba, fill=fill, layer=layer,
                       lineWidth=line_width)
        self._drawn_polygons[pid] = rgba

    def remove_polygon(self, pid: str) -> None:
        if pid in self._drawn_polygons:
            del self._drawn_polygons[pid]
            self._draw(f"removing polygon '{pid}'", self._api.polygon.remove, pid)

    def draw_poi(self, pid: str, x: float, y: float, rgba, text: str, layer: int) -> None:
        """Add the POI ``pid`` at (x, y) (m), or move it; ``text`` goes to its ``PARAM_TEXT``
        parameter, which sumo-gui draws beside it when the scheme shows POI text."""
        poi = self._api.poi
        if pid in self._drawn_pois:
            self._draw(f"moving POI '{pid}'", poi.setPosition, pid, float(x), float(y))
        else:
            self._draw(f"adding POI '{pid}'", poi.add, pid, float(x), float(y), rgba, layer=layer)
            self._drawn_pois.add(pid)
        self._draw(f"labelling POI '{pid}'", poi.setParameter, pid, "PARAM_TEXT", text)

    def remove_poi(self, pid: str) -> None:
        if pid in self._drawn_pois:
            self._drawn_pois.discard(pid)
            self._draw(f"removing POI '{pid}'", self._api.poi.remove, pid)

    def drawn(self) -> tuple[set[str], set[str]]:
        """Ids of the polygons and POIs this adapter added and has not removed."""
        return set(self._drawn_polygons), set(self._drawn_pois)

    def track(self, vid: str, zoom: float | None = None) -> None:
        """Make sumo-gui's view follow ``vid`` (and set its zoom, percent)."""
        gui = self._api.gui
        if zoom is not None:
            self._draw("zooming the view", gui.setZoom, VIEW, float(zoom))
        self._draw(f"tracking vehicle '{vid}'", gui.trackVehicle, VIEW, vid)

    def set_schema(self, name: str) -> None:
        self._draw(f"choosing the view scheme '{name}'", self._api.gui.setSchema, VIEW, name)

    def screenshot(self, path: Path) -> None:
        """Ask for a PNG of the view; sumo-gui writes it at the end of the NEXT simulation step."""
        self._draw(f"asking for the screenshot {path}", self._api.gui.screenshot, VIEW, str(path))

    def view_boundary(self) -> tuple[float, float, float, float]:
        """The world rectangle (xmin, ymin, xmax, ymax) (m) the view shows."""
        (x0, y0), (x1, y1) = self._draw("reading the view", self._api.gui.getBoundary, VIEW)
        return float(x0), float(y0), float(x1), float(y1)
