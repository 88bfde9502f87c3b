"""Kinematic bicycle model about the footprint centre.

One vectorised step function serves the ego's motion, the belief update of the other vehicles and
every prediction over the planning horizon.

State arrays have a last axis ``(x, y, theta, v, delta)``: centre position (m), mathematical heading
(rad, counter-clockwise from east), speed (m/s) and steering angle (rad). Any leading axes broadcast.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels

X, Y, THETA, V, DELTA = range(5)


@dataclass(frozen=True)
class Limits:
    """Actuation limits of a passenger car driven by a human, and the grip of its tyres."""

    accel: float = 8.0  # |a| (m/s^2)
    steer_rate: float = 1.22  # |omega| (rad/s)
    steer: float = 0.6  # |delta| (rad)
    #: |v^2 kappa| (m/s^2), the lateral acceleration the tyres hold (:func:`grip_steer`); inf:
    #: no limit
    lateral_accel: float = np.inf


#: the limits of the driver's model of the other vehicles (their predictions)
LIMITS = Limits()
#: the ego's: the same, and the grip of a car's tyres on dry asphalt, about 0.8 g
#: (docs/model.md, Kinematics)
EGO_LIMITS = Limits(lateral_accel=8.0)


def clip_controls(accel, steer_rate, limits: Limits = LIMITS):
    """Clip ``(accel, steer_rate)`` to the actuation limits (arrays broadcast)."""
    return (np.clip(accel, -limits.accel, limits.accel),
            np.clip(steer_rate, -limits.steer_rate, limits.steer_rate))


def grip_steer(delta, v, l_r, lateral_accel: float):
    """Steering angles ``delta`` limited to the curve the tyres hold at speeds ``v``: where
    ``v^2 sin(beta) / l_r`` (``beta = atan(tan(delta) / 2)``) would exceed ``lateral_accel``,
    the angle of that lateral acceleration, ``atan(2 g / sqrt(1 - g^2))`` with ``g = l_r
    lateral_accel / v^2`` (its sign kept); unchanged where ``g >= 1`` (slow enough for any
    angle) or ``lateral_accel`` is inf. :func:`.kernels.grip_steer` operation for operation."""
    if not np.isfinite(lateral_accel):
        return delta
    v = np.asarray(v, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        g = l_r * lateral_accel / (v * v)
        t_max = 2.0 * g / np.sqrt(1.0 - g * g)
        bind = (v > 0.0) & (g < 1.0) & (np.abs(kernels.libm_tan(delta)) > t_max)
    return np.where(bind, np.copysign(kernels.libm_arctan(t_max), delta), delta)


def bicycle_step(state, accel, steer_rate, dt: float, wheelbase, limits: Limits = LIMITS):
    """Advance ``state`` by one semi-implicit Euler step of length ``dt`` (s).

    ``state``: (..., 5); ``accel`` (m/s^2) and ``steer_rate`` (rad/s): broadcastable to (...);
    ``wheelbase``: the axles' distance (m), ``l_f = l_r = wheelbase / 2`` (the ego's is
    ``wheelbase_ratio`` times its length; the driver's model of other vehicles takes their length,
    ``docs/model.md``, Kinematics). Controls are clipped to ``limits``,
    the steering angle to ``±limits.steer`` and to the tyres' grip at the new speed
    (:func:`grip_steer`, ``limits.lateral_accel``) and the speed to ``v >= 0`` (no reversing).

        beta = atan(l_r / (l_f + l_r) tan delta)
        x' = v cos(theta + beta),  y' = v sin(theta + beta),  theta' = v / l_r sin beta

    Semi-implicit Euler: speed and steering angle are updated first and position and heading
    move with the new values, so a control shows in the very next position and heading (which
    lets an observed heading constrain the steering rate in the belief), and a step with constant
    speed and steering angle is exact straight-line motion. Returns a new (..., 5) array.
    """
    state = np.asarray(state, dtype=float)
    accel, steer_rate = clip_controls(accel, steer_rate, limits)
    x, y, theta, v, delta = np.moveaxis(state, -1, 0)
    l_r = 0.5 * np.asarray(wheelbase, dtype=float)
    v1 = np.maximum(v + dt * accel, 0.0)
    delta1 = grip_steer(np.clip(delta + dt * steer_rate, -limits.steer, limits.steer), v1, l_r,
                        limits.lateral_accel)
    beta = kernels.libm_slip(delta1)
    out = np.empty(np.broadcast_shapes(state.shape, np.shape(accel) + (5,), np.shape(steer_rate) + (5,)))
    out[..., X] = x + dt * v1 * np.cos(theta + beta)
    out[..., Y] = y + dt * v1 * np.sin(theta + beta)
    out[..., THETA] = theta + dt * v1 / l_r * np.sin(beta)
    out[..., V] = v1
    out[..., DELTA] = delta1
    return out


def rollout(state, accel, steer_rate, dt: float, wheelbase, limits: Limits = LIMITS):
    """Roll ``state`` (..., 5) forward under control sequences of shape (..., H).

    Returns the (..., H, 5) states after each of the H steps (the start state excluded). The
    same arithmetic as H calls of :func:`bicycle_step`, in one compiled call of
    :func:`.kernels.rollout` (``wheelbase`` a scalar), else by those calls.
    """
    accel = np.asarray(accel, dtype=float)
    steer_rate = np.asarray(steer_rate, dtype=float)
    horizon = accel.shape[-1]
    lead = np.broadcast_shapes(np.shape(state)[:-1], accel.shape[:-1], steer_rate.shape[:-1])
    if np.ndim(wheelbase) == 0:
        s0 = np.ascontiguousarray(np.broadcast_to(state, lead + (5,)), dtype=float).reshape(-1, 5)
        l_r = float(0.5 * np.asarray(wheelbase, dtype=float))
        out = kernels.rollout(
            s0, np.ascontiguousarray(np.broadcast_to(accel, lead + (horizon,))).reshape(-1, horizon),
            np.ascontiguousarray(np.broadcast_to(steer_rate, lead + (horizon,))).reshape(-1, horizon),
            float(dt), float(limits.accel), float(limits.steer_rate), float(limits.steer), l_r,
            float(limits.lateral_accel))
        return out.reshape(lead + (horizon, 5))
    out = np.empty(lead + (horizon, 5))
    s = np.broadcast_to(state, lead + (5,))
    for k in range(horizon):
        s = bicycle_step(s, accel[..., k], steer_rate[..., k], dt, wheelbase, limits)
        out[..., k, :] = s
    return out


def wrap_angle(a):
    """Wrap angles (rad) to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi
