"""The active inference driver as a controller of the co-simulation (the default controller)."""
from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from ..errors import SimulationError
from ..model.driver import BeliefError, Driver
from .interface import Decision, DriverView, Observation, RunContext
from .outputs import driver_columns, write_atomic


class ActiveInferenceController:
    """Drives the ego with :class:`~aif_controller.model.driver.Driver`.

    The run's seeded generator is split in two: one stream samples the observation noise (the
    simulated senses), the other is the model's own (particles, candidates, policy samples), so
    changing a planner setting does not change what the driver sees.
    """

    name = "active_inference"
    drives_ego = True

    def start(self, context: RunContext) -> None:
        road = context.road
        params = context.params
        v_des = params.driver.v_des
        if math.isnan(v_des):
            v_des = context.ego_departure_speed  # only until the ego is on a lane of its route
        model_rng, obs_rng = context.rng.spawn(2)
        self.driver = Driver(road, params, context.ego_length, context.ego_width, v_des,
                             model_rng, obs_rng, route=tuple(context.ego_route),
                             arrival_pos=context.ego_arrival_pos)
        self.save = params.driver.save_predictions
        self.records: list[tuple] = []

    def act(self, obs: Observation) -> Decision:
        try:  # a VehicleView is a Percept: id, state, length, width
            r = self.driver.step(obs.step, obs.ego.state, list(obs.others),
                                 signals=obs.signals)
        except BeliefError as exc:
            raise SimulationError(f"the driver model failed at t = {obs.time:.2f} s: {exc}") from None
        columns = driver_columns(r.values)
        if r.other_id is not None:
            columns["other_id"] = r.other_id
        if self.save:
            self.records.append((obs.time, r.ego_plan, r.other_prediction, r.other_weights))
        v = r.values
        view = DriverView(r.ego_plan[:, :2], r.predictions, v.valence, v.arousal_norm, v.emotion)
        return Decision(accel=r.accel, steer_rate=r.steer_rate, columns=columns, view=view)

    def finish(self, out_dir: Path) -> None:
        if not self.save or not self.records:
            return
        p = self.driver.p
        n = len(self.records)
        ego_plan = np.stack([rec[1] for rec in self.records]).astype(np.float32)
        other = np.full((n, p.particles, p.horizon, 2), np.nan, dtype=np.float32)
        weights = np.full((n, p.particles), np.nan, dtype=np.float32)
        for k, rec in enumerate(self.records):
            if rec[2] is not None:
                other[k], weights[k] = rec[2], rec[3]
        buffer = io.BytesIO()
        # stored, not deflated: float32 particles compress by a fifth at 15 times the cost of
        # writing them (70 ms of a run of 1.5 s)
        np.savez(buffer, time=np.array([rec[0] for rec in self.records]),
                 ego_plan=ego_plan, other_pred=other, other_weights=weights)
        write_atomic(Path(out_dir) / "predictions.npz", buffer.getvalue())
