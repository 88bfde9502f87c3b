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
from .scenario import EGO_KEY, Scenario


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
    # imported when chosen: the driver model compiles its numba kernels on import (seconds), which
    # `aif-sumo --help` and the baselines do not need, and an installation may leave it out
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
    """``name`` if it names a controller, else a UserError that starts with ``where``: an option
    (``--controller``: "--controller NAME: unknown controller; ...") or a file's param (ending in
    ``value``: "... value 'NAME' names no controller; ...")."""
    if name in CONTROLLERS:
        return name
    if where.startswith("-"):
        raise UserError(f"{where} {name}: unknown controller; "
                        f"choose one of {', '.join(CONTROLLERS)}")
    raise UserError(f"{where} '{name}' names no controller; use one of {', '.join(CONTROLLERS)}")


def check_ego_marker(scenario: Scenario) -> None:
    """UserError naming the file if the ego's ``aif.controller`` value names no controller."""
    if scenario.ego_controller is not None:
        check_controller(scenario.ego_controller, f"{scenario.file_of(scenario.ego_id)}: vehicle "
                                                  f"'{scenario.ego_id}' param '{EGO_KEY}' value")


def make_controller(name: str) -> Controller:
    """A new controller by ``--controller`` name; UserError for an unknown name."""
    return CONTROLLERS[check_controller(name)]()
