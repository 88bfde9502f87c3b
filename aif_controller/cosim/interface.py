"""The controller interface: what the runner hands a controller and what it gets back.

Once per planning step (``params.driver.dt``) the runner hands the controller an
:class:`Observation` and gets a :class:`Decision` back: the acceleration and steering rate it holds
until the next planning step, plus any trace columns the controller fills (the planner and emotion
columns of ``docs/architecture.md``, "The CSV files" in the README; ``other_id`` chooses which
vehicle the trace's ``other_*`` columns describe). The runner integrates the ego with the kinematic
bicycle model under that action and places it in SUMO. The controllers themselves and their
registry are in :mod:`.controllers`.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ..model.params import Params

if TYPE_CHECKING:  # a name for the annotation only: the Road's module loads the numba kernels
    from ..model.road import Road


@dataclass(frozen=True)
class VehicleView:
    """One vehicle at one instant, in the model conventions (SI, rad).

    ``state``: (5,) footprint centre x, y (m), mathematical heading theta (rad), speed v (m/s),
    steering angle delta (rad; 0 for vehicles SUMO drives). The runner replaces a view, never
    changes one, so a controller may keep it.
    """

    id: str
    state: np.ndarray
    accel: float  # m/s^2
    length: float  # m
    width: float  # m
    lane_id: str  # SUMO lane id, "" if unknown (e.g. off every lane)
    type_id: str = ""  # SUMO vType id

    @property
    def box(self) -> np.ndarray:
        """Footprint box (5,): x, y, theta, length, width."""
        return np.array([self.state[0], self.state[1], self.state[2], self.length, self.width])


@dataclass(frozen=True)
class Observation:
    """What the runner hands the controller at one planning step.

    The ego knows its own state exactly; ``others`` are the TRUE states of all other vehicles in
    the simulation (the driver model adds its own observation noise and range limit).
    ``signals``: the traffic lights' live link states, ``(incoming lane id, outgoing lane id) ->``
    SUMO signal character (see :meth:`~.sumo.SumoAdapter.signal_states`); empty without lights.
    """

    step: int
    time: float  # s
    ego: VehicleView
    others: tuple[VehicleView, ...]
    signals: Mapping[tuple[str, str], str] = field(default_factory=dict)


@dataclass(frozen=True)
class RunContext:
    """What a controller is started with, once the ego has departed.

    ``road``: the driver model's reading of ``net_file``, loaded once by the runner for a
    controller that drives the ego (None under one that leaves it to SUMO, ``drives_ego`` False).
    """

    net_file: Path
    road: Road | None
    params: Params
    rng: np.random.Generator  # the run's seeded generator: the only source of randomness
    dt: float  # planning step (s)
    ego_length: float  # m
    ego_width: float  # m
    ego_departure_speed: float  # m/s
    out_dir: Path
    ego_route: tuple[str, ...] = ()  # the ego's route edges (SUMO edge ids)
    ego_arrival_pos: float | None = None  # where on the last edge its trip ends (m); None: the end


@dataclass(frozen=True)
class DriverView:
    """What a controller with a model of the world shows of it in the live view (``--gui``).

    ``planned_path``: (H, 2) the ego's predicted footprint centres (m) under the chosen policy;
    ``predictions``: the model's belief about each perceived vehicle
    (:class:`~aif_controller.model.driver.OtherPrediction`: particle positions (P, H, 2), weights,
    compliance ``c_t``, trust lost); ``valence`` (1/s), ``arousal_norm`` in [0, 1] and the
    circumplex ``label`` of this step (``docs/emotion.md``).
    """

    planned_path: np.ndarray
    predictions: tuple = ()
    valence: float = math.nan
    arousal_norm: float = math.nan
    label: str = ""


@dataclass
class Decision:
    """The action held until the next planning step, and the trace columns the controller fills.

    ``accel`` (m/s^2) and ``steer_rate`` (rad/s) are clipped to the limits by the bicycle model.
    ``columns``: trace column name -> value; unknown names become extra trace columns.
    ``view``: what the live view draws of the controller's model, None for a controller without one.
    """

    accel: float
    steer_rate: float
    columns: dict[str, object] = field(default_factory=dict)
    view: DriverView | None = None


class Controller(Protocol):
    name: str
    drives_ego: bool  # False: SUMO's own driver model drives the ego (the 'sumo' controller)

    def start(self, context: RunContext) -> None: ...

    def act(self, obs: Observation) -> Decision: ...

    def finish(self, out_dir: Path) -> None: ...
