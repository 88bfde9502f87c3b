"""The active inference driver as a controller of the co-simulation (the default controller)."""
from __future__ import annotations

import io
import math
import os
import subprocess
import sys
import threading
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

#: the seconds a compile takes on two cores or more (its two halves at once) and on one, said
#: before it starts (measured, docs/architecture.md "The first run")
COMPILE_SECONDS = {2: 30, 1: 60}


def prepare_kernels() -> None:
    """Load the driver model's compiled kernels, compiling them first if numba's cache does not
    hold them (the first run after an install, docs/model.md "Implementation and speed").

    The compilation is split in two halves of about equal time, one compiled by a helper
    process while this one compiles the other, so that it takes about half as long on two cores;
    on a terminal, stderr says what is happening, how far it is, and how long it took."""
    if warmup.cached():
        warmup.warm_up()  # loads them, about a second
        return
    progress = _Progress() if sys.stderr.isatty() else None
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (_PACKAGE_ROOT, os.environ.get("PYTHONPATH")) if p))
    compiled = False
    try:
        helper = subprocess.Popen(
            [sys.executable, "-c", "from aif_controller.model.kernels.warmup import warm_terms; "
                                   "warm_terms()"],
            env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL)
        try:
            warmup.warm_prediction()
            helper.wait()
        finally:
            if helper.poll() is None:  # interrupted: the helper goes too
                helper.kill()
                helper.wait()
        warmup.warm_up()  # loads the helper's half, or compiles what it could not
        compiled = True
    finally:
        if progress is not None:
            progress.stop(compiled)


class _Progress:
    """The first run's line on stderr (a terminal): what it compiles and about how long that
    takes, rewritten in place once a second with how many kernels numba's cache holds of how
    many (either process's) and the seconds so far; then how long it took. Stopped after the
    compile, interrupted or not, so that the line is ended before anything else is said."""

    def __init__(self) -> None:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
            os.cpu_count() or 1)
        self.t0 = time.monotonic()
        self.head = (f"aif-sumo: compiling the driver's kernels (first run only, about "
                     f"{COMPILE_SECONDS[min(cores, 2)]} s)...")
        self.done = threading.Event()
        self._say(self._line())
        self.thread = threading.Thread(target=self._tick, daemon=True)
        self.thread.start()

    def _line(self) -> str:
        n, total = warmup.cached_count()
        of = f" {n}/{total} kernels," if total else ""
        return f"{self.head}{of} {time.monotonic() - self.t0:.0f} s"

    def _tick(self) -> None:
        while not self.done.wait(1.0):
            self._say(f"\r{self._line()}")

    def stop(self, compiled: bool) -> None:
        """End the line and say how long it took; ``compiled`` False (interrupted): erase it, so
        that the command line's one line is all that is left."""
        self.done.set()
        self.thread.join()
        if compiled:
            self._say(f"\r{self._line()}\n"
                      f"aif-sumo: compiled in {time.monotonic() - self.t0:.0f} s\n")
        else:
            self._say("\r\x1b[K")

    @staticmethod
    def _say(text: str) -> None:
        sys.stderr.write(text)
        sys.stderr.flush()
