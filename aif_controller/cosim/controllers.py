"""The controller interface the runner drives the ego with, and the two baseline controllers.

Once per planning step (``params.driver.dt``) the runner hands the controller an
:class:`Observation` and gets a :class:`Decision` back: the acceleration and steering rate it holds
until the next planning step, plus any trace columns the controller fills (the planner and emotion
columns of SPEC section 6; ``other_id`` chooses which vehicle the trace's ``other_*`` columns
describe). The runner integrates the ego with the kinematic bicycle model under that action and
places it in SUMO.

Controllers, by ``--controller`` name:

- ``active_inference`` (the default): the active inference driver,
  ``aif_controller.cosim.active_inference.ActiveInferenceController``.
- ``constant``: zero acceleration and steering rate: keeps the departure speed and heading, so on a
  straight lane it keeps its lane. It shows whether a scenario is a collision course.
- ``sumo``: SUMO's own car-following, junction and lane-change models drive the ego
  (``drives_ego = False``); the runner only reads its state. What a user of SUMO gets without this
  plugin.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from ..errors import UserError
from ..model.params import Params


@dataclass(frozen=True)
class VehicleView:
    """One vehicle as the model sees it (model conventions, SI).

    ``state``: (5,) footprint centre x, y (m), mathematical heading theta (rad), speed v (m/s),
    steering angle delta (rad; 0 for vehicles SUMO drives).
    """

    id: str
    state: np.ndarray
    accel: float  # m/s^2
    length: float  # m
    width: float  # m
    lane_id: str  # SUMO lane id, "" if unknown (e.g. off every lane)


@dataclass(frozen=True)
class Observation:
    """What the runner hands the controller at one planning step.

    The ego knows its own state exactly; ``others`` are the TRUE states of all other vehicles in
    the simulation (the driver model adds its own observation noise and range limit).
    """

    step: int
    time: float  # s
    ego: VehicleView
    others: tuple[VehicleView, ...]


@dataclass(frozen=True)
class RunContext:
    """What a controller is started with, once the ego has departed."""

    net_file: Path
    params: Params
    rng: np.random.Generator  # the run's seeded generator: the only source of randomness
    dt: float  # planning step (s)
    ego_length: float  # m
    ego_width: float  # m
    ego_departure_speed: float  # m/s
    out_dir: Path
    ego_route: tuple[str, ...] = ()  # the ego's route edges (SUMO edge ids)


@dataclass
class Decision:
    """The action held until the next planning step, and the trace columns the controller fills.

    ``accel`` (m/s^2) and ``steer_rate`` (rad/s) are clipped to the limits by the bicycle model.
    ``columns``: trace column name -> value; unknown names become extra trace columns.
    """

    accel: float
    steer_rate: float
    columns: dict[str, object] = field(default_factory=dict)


class Controller(Protocol):
    name: str
    drives_ego: bool  # False: SUMO's own driver model drives the ego (the 'sumo' controller)

    def start(self, context: RunContext) -> None: ...

    def act(self, obs: Observation) -> Decision: ...

    def finish(self, out_dir: Path) -> None: ...


class ConstantController:
    """Zero acceleration and steering rate: keep speed and heading."""

    name = "constant"
    drives_ego = True

    def start(self, context: RunContext) -> None:
        pass

    def act(self, obs: Observation) -> Decision:
        return Decision(accel=0.0, steer_rate=0.0)

    def finish(self, out_dir: Path) -> None:
        pass


class SumoController:
    """SUMO's own driver model drives the ego; reports the acceleration SUMO applied."""

    name = "sumo"
    drives_ego = False

    def start(self, context: RunContext) -> None:
        pass

    def act(self, obs: Observation) -> Decision:
        # SUMO has no steering rate: left empty in the trace rather than made up
        return Decision(accel=obs.ego.accel, steer_rate=math.nan)

    def finish(self, out_dir: Path) -> None:
        pass


def _active_inference() -> Controller:
    try:
        from .active_inference import ActiveInferenceController
    except ModuleNotFoundError as exc:
        if exc.name not in ("aif_controller.cosim.active_inference",):
            raise
        raise UserError("--controller active_inference: the active inference driver is not part "
                        "of this installation (aif_controller/cosim/active_inference.py is "
                        "missing); use --controller constant or --controller sumo") from None
    return ActiveInferenceController()


CONTROLLERS: dict[str, Callable[[], Controller]] = {
    "active_inference": _active_inference,
    "constant": ConstantController,
    "sumo": SumoController,
}


def make_controller(name: str) -> Controller:
    """A new controller by ``--controller`` name; UserError for an unknown name."""
    if name not in CONTROLLERS:
        raise UserError(f"--controller {name}: unknown controller; "
                        f"choose one of {', '.join(CONTROLLERS)}")
    return CONTROLLERS[name]()
