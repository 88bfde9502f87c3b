"""The registry of controllers by ``--controller`` name, and the two baseline controllers.

The interface they implement (:class:`~.interface.Controller`, the observation and the decision)
is in :mod:`.interface`. Controllers, by name:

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
from pathlib import Path

from ..errors import UserError
from .interface import Controller, Decision, Observation, RunContext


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


def check_controller(name: str, where: str = "--controller") -> str:
    """``name`` if it names a controller, else a UserError (``where``: the option or param)."""
    if name not in CONTROLLERS:
        raise UserError(f"{where} {name}: unknown controller; "
                        f"choose one of {', '.join(CONTROLLERS)}")
    return name


def make_controller(name: str) -> Controller:
    """A new controller by ``--controller`` name; UserError for an unknown name."""
    return CONTROLLERS[check_controller(name)]()
