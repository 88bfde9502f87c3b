"""The active inference driver as a controller of the co-simulation (the default controller)."""
from __future__ import annotations

import io
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ..errors import SimulationError
from ..model.driver import BeliefError, Driver
from ..model.kernels import warmup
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

    def __init__(self) -> None:
        # before SUMO starts, which holds this process's stderr while it runs
        prepare_kernels()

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


#: the package's parent directory, so that the compiling helper process imports this package
_PACKAGE_ROOT = str(Path(__file__).resolve().parents[2])


def prepare_kernels() -> None:
    """Load the driver model's compiled kernels, compiling them first if numba's cache does not
    hold them (the first run after an install, docs/model.md "Implementation and speed").

    The compilation is split in two halves of about equal time, one compiled by a helper
    process while this one compiles the other, so that it takes about half as long on two cores;
    on a terminal, stderr says what is happening and how long it took."""
    if warmup.cached():
        warmup.warm_up()  # loads them, about a second
        return
    tell = sys.stderr.isatty()
    if tell:
        print("aif-sumo: compiling the driver model's kernels, once after an install (about half "
              "a minute on two cores; later runs load them from the cache) ...",
              file=sys.stderr, flush=True)
    t0 = time.monotonic()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (_PACKAGE_ROOT, os.environ.get("PYTHONPATH")) if p))
    helper = subprocess.Popen(
        [sys.executable, "-c", "from aif_controller.model.kernels.warmup import warm_terms; "
                               "warm_terms()"],
        env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        warmup.warm_prediction()
        helper.wait()
    finally:
        if helper.poll() is None:  # interrupted: the helper goes too
            helper.kill()
            helper.wait()
    warmup.warm_up()  # loads the helper's half, or compiles what it could not
    if tell:
        print(f"aif-sumo: compiled in {time.monotonic() - t0:.0f} s", file=sys.stderr, flush=True)
