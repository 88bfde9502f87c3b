"""Human motor limits of the pedals: the pedal-transition hold and the jerk limit.

``docs/model.md``, "Motor limits". One causal state machine maps the accelerations a policy
commands to the accelerations the driver's foot produces; the same function filters every
predicted policy (:func:`~aif_controller.model.planner.evaluate`) and the action the driver
executes (:meth:`~aif_controller.model.driver.Driver.step`), so that what is predicted is
what is done.

Per step of length ``dt``, from the executed acceleration ``a_prev`` of the step before:

1. jerk limit: ``a_j = clip(a_cmd, a_prev - j dt, a_prev + j dt)`` (``j = jerk_max``);
2. pedal side: above ``a_0 = pedal_hold_accel`` the foot is on the accelerator (side +1),
   below it on the brake (side -1), at ``a_0`` exactly off both pedals;
3. a move to the other side than the last pedal used has first to hold ``a_0`` for
   ``n_hold = ceil(pedal_hold_time / dt)`` steps: until then the executed acceleration is
   ``a_0`` (reachable within the jerk limit, since ``a_0`` lies between ``a_prev`` and ``a_j``).

Example (defaults, dt = 0.2 s, j dt = 2.4 m/s^2): from +2 m/s^2, a command of -6 gives
-0.1 (the hold), -2.5, -4.9, -6.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import kernels
from .params import DriverParams

@dataclass(frozen=True)
class MotorState:
    """The pedal state after an executed step: ``accel`` (m/s^2) executed, ``side`` the last
    pedal used (+1 accelerator, -1 brake, 0 none yet: no hold is owed), ``held`` the steps
    spent at ``a_0`` since it was left (counted up to ``n_hold``)."""

    accel: float = 0.0
    side: int = 0
    held: int = 0


def hold_steps(params: DriverParams) -> int:
    """``n_hold``: the planning steps of the pedal-transition hold (0: no hold)."""
    return int(math.ceil(params.pedal_hold_time / params.dt - 1e-9))


def apply(state: MotorState, accel, params: DriverParams) -> np.ndarray:
    """Executed accelerations (..., H) for commanded ``accel`` (..., H) (m/s^2), every row
    starting from ``state``."""
    a = np.asarray(accel, dtype=float)
    flat = np.ascontiguousarray(a.reshape(-1, a.shape[-1]))
    out, _, _ = _filter(state, flat, params)
    return out.reshape(a.shape)


def after(state: MotorState, accel, params: DriverParams) -> MotorState:
    """The state after executing the accelerations ``accel`` (H,) from ``state``, the sequence
    filtered as :func:`apply` filters it."""
    out, side, held = _filter(state, np.atleast_1d(np.asarray(accel, dtype=float))[None].copy(), params)
    return MotorState(float(out[0, -1]), int(side[0]), int(held[0]))


def stopping_distance(state: MotorState, v: float, decel: float, params: DriverParams) -> float:
    """The distance (m) covered from speed ``v`` (m/s) when the driver brakes at ``decel``
    (m/s^2, > 0) from now on: the command filtered from ``state`` as every policy is, the speed
    integrated as :func:`~aif_controller.model.kinematics.bicycle_step` integrates it
    (semi-implicit Euler, ``v >= 0``)."""
    if v <= 0.0:
        return 0.0
    dt = params.dt
    jerk_steps = math.ceil((max(state.accel, 0.0) + decel) / max(params.jerk_max * dt, 1e-9))
    n = hold_steps(params) + jerk_steps + math.ceil(v / (decel * dt)) + 2
    speeds = v + dt * np.cumsum(apply(state, np.full(n, -float(decel)), params))
    stopped = np.flatnonzero(speeds <= 0.0)
    if len(stopped):
        speeds[stopped[0]:] = 0.0
    return float(dt * speeds.sum())


def _filter(state: MotorState, flat, params: DriverParams):
    return kernels.motor_filter(flat, float(state.accel), int(state.side), int(state.held),
                                float(params.pedal_hold_accel), hold_steps(params),
                                float(params.jerk_max * params.dt))
