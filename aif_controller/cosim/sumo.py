"""The one module that talks to SUMO (through libsumo, in this process).

libsumo runs one simulation per process, and a simulation that failed or was not closed leaves the
process unusable for another: :class:`SumoAdapter` is a context manager that always closes it.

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

import math
import os
from pathlib import Path

import libsumo
import numpy as np

from ..errors import SimulationError, UserError
from ..model.kinematics import wrap_angle
from .interface import VehicleView

# docs/architecture.md, "SUMO options": a collision is recorded (not a teleport), only touching
# counts, on junctions too, and a vehicle standing still is never teleported away. Added when the sumocfg does not set them.
COLLISION_OPTIONS: dict[str, str] = {
    "collision.action": "warn",
    "collision.mingap-factor": "0",
    "collision.check-junctions": "true",
    "time-to-teleport": "-1",
}
FAULT_ENV = "AIF_SUMO_FAULT_AT_STEP"
SUMO_ERRORS = (libsumo.TraCIException, libsumo.FatalTraCIError)


def front_to_centre(x, y, angle_deg, length):
    """SUMO front bumper (m) and navigational angle (deg) -> footprint centre (m), heading (rad)."""
    theta = float(wrap_angle(math.radians(90.0 - angle_deg)))
    return x - 0.5 * length * math.cos(theta), y - 0.5 * length * math.sin(theta), theta


def centre_to_front(x, y, theta, length):
    """Footprint centre (m) and heading (rad) -> SUMO front bumper (m), navigational angle (deg)."""
    angle = (90.0 - math.degrees(theta)) % 360.0
    return x + 0.5 * length * math.cos(theta), y + 0.5 * length * math.sin(theta), angle


class SumoAdapter:
    """Start, step, read, place and close one libsumo simulation.

    ``options``: extra SUMO command-line options (name without dashes -> value), appended after
    ``-c sumocfg``, so they win over the file. SUMO's warnings and errors go to ``log_file``, not
    to the console.
    """

    def __init__(self, sumocfg: Path, seed: int, log_file: Path, options: dict[str, str] | None = None):
        self.sumocfg = Path(sumocfg)
        self.seed = int(seed)
        self.log_file = Path(log_file)
        self.options = dict(options or {})
        self.step_length = math.nan
        self._running = False
        self._steps = 0
        self._fault_at = int(os.environ.get(FAULT_ENV, "0") or 0)
        self._static: dict[str, tuple[float, float, str]] = {}

    # lifecycle -------------------------------------------------------------------------------
    def command(self) -> list[str]:
        cmd = ["sumo", "-c", str(self.sumocfg), "--seed", str(self.seed),
               "--no-warnings", "true", "--error-log", str(self.log_file),
               "--no-step-log", "true", "--duration-log.disable", "true"]
        for name, value in self.options.items():
            cmd += [f"--{name}", str(value)]
        return cmd

    def start(self) -> None:
        try:
            libsumo.start(self.command())
        except SUMO_ERRORS as exc:
            self._running = True  # a half-started simulation must still be closed
            self.close()
            raise UserError(f"{self.sumocfg}: SUMO could not load the scenario: "
                            f"{self._message(exc)}") from None
        self._running = True
        self.step_length = float(libsumo.simulation.getDeltaT())

    def close(self) -> None:
        if self._running:
            self._running = False
            try:
                libsumo.close()
            except SUMO_ERRORS:
                pass

    def __enter__(self) -> "SumoAdapter":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _message(self, exc: BaseException) -> str:
        """SUMO's own message: the exception's, else the last error in the log."""
        text = str(exc).strip()
        if text in ("", "Process Error") or text.startswith("<libsumo"):
            try:
                lines = [ln.strip() for ln in self.log_file.read_text(errors="replace").splitlines()]
            except OSError:
                lines = []
            errors = [ln for ln in lines if ln.startswith("Error:")]
            if errors:
                text = errors[-1][len("Error:"):].strip()
            elif not text or text.startswith("<libsumo"):
                text = "unknown SUMO error"
        return " ".join(text.split())

    def fail(self, exc: BaseException, what: str) -> SimulationError:
        """A SimulationError for a libsumo exception raised while doing ``what``."""
        return SimulationError(f"SUMO failed at t={self.state_time():.3f} s while {what}: "
                               f"{self._message(exc)}")

    # stepping --------------------------------------------------------------------------------
    def step(self) -> None:
        """One SUMO step of ``step_length`` s."""
        self._steps += 1
        try:
            if self._fault_at and self._steps == self._fault_at:
                raise libsumo.TraCIException(f"fault injected at step {self._steps} by {FAULT_ENV}")
            libsumo.simulationStep()
        except SUMO_ERRORS as exc:
            raise self.fail(exc, "stepping") from None

    def state_time(self) -> float:
        """Time (s) of the vehicle states SUMO reports now (see the module docstring)."""
        if not self._running:
            return math.nan
        return float(libsumo.simulation.getTime()) - self.step_length

    def vehicle_ids(self) -> tuple[str, ...]:
        return tuple(libsumo.vehicle.getIDList())

    def pending_ids(self) -> tuple[str, ...]:
        """Vehicles whose depart time has passed but that SUMO has not inserted yet."""
        return tuple(libsumo.simulation.getPendingVehicles())

    def arrived_ids(self) -> tuple[str, ...]:
        return tuple(libsumo.simulation.getArrivedIDList())

    # vehicles --------------------------------------------------------------------------------
    def read(self, vid: str) -> VehicleView:
        """``vid``'s true state now (steering angle 0: SUMO has none)."""
        try:
            static = self._static.get(vid)
            if static is None:
                static = (float(libsumo.vehicle.getLength(vid)), float(libsumo.vehicle.getWidth(vid)),
                          libsumo.vehicle.getTypeID(vid))
                self._static[vid] = static
            length, width, type_id = static
            fx, fy = libsumo.vehicle.getPosition(vid)
            x, y, theta = front_to_centre(fx, fy, libsumo.vehicle.getAngle(vid), length)
            state = np.array([x, y, theta, float(libsumo.vehicle.getSpeed(vid)), 0.0])
            return VehicleView(vid, state, float(libsumo.vehicle.getAcceleration(vid)), length,
                               width, libsumo.vehicle.getLaneID(vid), type_id)
        except SUMO_ERRORS as exc:
            raise self.fail(exc, f"reading vehicle '{vid}'") from None

    def route(self, vid: str) -> tuple[str, ...]:
        """The edge ids of ``vid``'s route."""
        try:
            return tuple(libsumo.vehicle.getRoute(vid))
        except SUMO_ERRORS as exc:
            raise self.fail(exc, f"reading the route of vehicle '{vid}'") from None

    def take_control(self, vid: str) -> None:
        """Switch off SUMO's own speed and lane-change control of ``vid``."""
        try:
            libsumo.vehicle.setSpeedMode(vid, 0)
            libsumo.vehicle.setLaneChangeMode(vid, 0)
        except SUMO_ERRORS as exc:
            raise self.fail(exc, f"taking control of vehicle '{vid}'") from None

    def place(self, vid: str, x: float, y: float, theta: float, v: float, length: float) -> None:
        """Put ``vid``'s footprint centre at (x, y) with heading theta for the next step.

        ``moveToXY(keepRoute=2)``: SUMO maps the vehicle to the nearest lane of any edge (so SUMO
        vehicles see it on their lanes and junctions) but keeps the exact position and angle, also
        off every lane.
        """
        fx, fy, angle = centre_to_front(x, y, theta, length)
        try:
            libsumo.vehicle.moveToXY(vid, "", -1, fx, fy, angle, keepRoute=2)
            libsumo.vehicle.setSpeed(vid, max(float(v), 0.0))
        except SUMO_ERRORS as exc:
            raise self.fail(exc, f"placing vehicle '{vid}'") from None

    def collisions(self) -> list[dict[str, object]]:
        """SUMO's own collision records of the last step."""
        try:
            records = libsumo.simulation.getCollisions()
        except SUMO_ERRORS as exc:
            raise self.fail(exc, "reading collisions") from None
        return [{"time": self.state_time(), "collider": c.collider, "victim": c.victim,
                 "type": c.type, "lane": c.lane, "collider_speed": float(c.colliderSpeed),
                 "victim_speed": float(c.victimSpeed)} for c in records]
