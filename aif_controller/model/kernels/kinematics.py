"""The bicycle model over a whole rollout (``kinematics.bicycle_step`` step by step), the
ego's grip-limited steering, and the motor filter of ``motor.MotorFilter`` (docs/model.md,
"Kinematics", "Motor limits").
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .safety import _box_add


@njit(cache=True, inline="always")
def grip_steer(d, v, l_r, a_grip):
    """``kinematics.grip_steer`` of one steering angle ``d`` at speed ``v``, and its tangent:
    the C library's ``tan`` and ``atan`` (:func:`libm_tan`, :func:`libm_arctan` for numpy
    code), the tangent computed once where the grip does not bind."""
    t = math.tan(d)
    if v > 0.0 and a_grip < np.inf:
        g = l_r * a_grip / (v * v)
        if g < 1.0:
            t_max = 2.0 * g / math.sqrt(1.0 - g * g)
            if abs(t) > t_max:
                d = math.copysign(math.atan(t_max), d)
                t = math.tan(d)
    return d, t


@njit(cache=True)
def rollout(s0, accel, steer_rate, dt, a_lim, w_lim, steer, l_r, a_grip):
    """States (N, H, 5) of :func:`~aif_controller.model.kinematics.rollout` from ``s0``
    (N, 5) under the controls ``accel``, ``steer_rate`` (N, H) (clipped here to ``a_lim``,
    ``w_lim``, the steering angle to the grip ``a_grip``), stepped as
    :func:`~aif_controller.model.kinematics.bicycle_step` steps, with the C library's slip
    angles."""
    n, h = accel.shape
    out = np.empty((n, h, 5))
    for i in range(n):
        _rollout_row(s0[i], accel[i], steer_rate[i], dt, a_lim, w_lim, steer, l_r, a_grip,
                     out[i])
    return out


@njit(cache=True, inline="always")
def _rollout_row(s0, accel, steer_rate, dt, a_lim, w_lim, steer, l_r, a_grip, out):
    """One row of :func:`rollout`: the states (H, 5) into ``out`` from ``s0`` (5,) under
    ``accel``, ``steer_rate`` (H,)."""
    x, y, th, v, d = s0[0], s0[1], s0[2], s0[3], s0[4]
    for k in range(accel.shape[0]):
        a = min(max(accel[k], -a_lim), a_lim)
        w = min(max(steer_rate[k], -w_lim), w_lim)
        v = max(v + dt * a, 0.0)
        d, t = grip_steer(min(max(d + dt * w, -steer), steer), v, l_r, a_grip)
        b = math.atan(0.5 * t)
        x1 = x + dt * v * math.cos(th + b)
        y1 = y + dt * v * math.sin(th + b)
        th = th + dt * v / l_r * math.sin(b)
        x, y = x1, y1
        out[k, 0] = x
        out[k, 1] = y
        out[k, 2] = th
        out[k, 3] = v
        out[k, 4] = d


@njit(cache=True)
def executed_rollout(s0, policies, a_prev, side, held, a0, n_hold, da, dt, a_lim, w_lim, steer,
                     l_r, a_grip):
    """``planner.executed`` and :func:`rollout` of ``policies`` (M, H, 2) from the one state
    ``s0`` (5,) in one call: the policies with their accelerations executed through the motor
    limits from ``(a_prev, side, held)`` (:func:`motor_filter`), (M, H, 2), the states
    (M, H, 5) they reach, each row as the two kernels compute it, and their
    :func:`ego_box` ``lo``, ``hi``, ``v_max``."""
    m, h = policies.shape[0], policies.shape[1]
    done = np.empty((m, h, 2))
    out = np.empty((m, h, 5))
    lo = np.empty((h, 2))
    hi = np.empty((h, 2))
    v_max = 0.0
    for i in range(m):
        _motor_row(policies[i, :, 0], a_prev, side, held, a0, n_hold, da, done[i, :, 0])
        for k in range(h):
            done[i, k, 1] = policies[i, k, 1]
        _rollout_row(s0, done[i, :, 0], done[i, :, 1], dt, a_lim, w_lim, steer, l_r, a_grip,
                     out[i])
        v_max = _box_add(out[i], i == 0, lo, hi, v_max)
    return done, out, lo, hi, v_max


@njit(cache=True)
def motor_filter(a_cmd, a_prev, side, held, a0, n_hold, da):
    """Executed accelerations (N, H) of commanded ones ``a_cmd`` (N, H) under the pedal
    transition hold and the jerk limit (:mod:`~aif_controller.model.motor`), every row starting
    from the state ``(a_prev, side, held)``; ``da = jerk_max * dt`` the largest change per step,
    ``n_hold`` the steps at ``a0`` a change of pedal needs. Returns the executed accelerations
    and each row's ``side`` and ``held`` (N,) after its last step."""
    n, h = a_cmd.shape
    out = np.empty((n, h))
    side_end = np.empty(n, dtype=np.int64)
    held_end = np.empty(n, dtype=np.int64)
    for i in range(n):
        side_end[i], held_end[i] = _motor_row(a_cmd[i], a_prev, side, held, a0, n_hold, da,
                                              out[i])
    return out, side_end, held_end


@njit(cache=True, inline="always")
def _motor_row(a_cmd, a_prev, side, held, a0, n_hold, da, out):
    """One row of :func:`motor_filter`: the executed accelerations of ``a_cmd`` (H,) into
    ``out`` (H,); returns ``side`` and ``held`` after the last step."""
    a, sd, hd = a_prev, side, held
    for k in range(a_cmd.shape[0]):
        aj = min(max(a_cmd[k], a - da), a + da)
        want = 1 if aj > a0 else (-1 if aj < a0 else 0)
        if want != 0 and sd != 0 and want != sd and hd < n_hold:
            aj = a0  # the foot moves between the pedals: hold a0 first
            want = 0
        a = aj
        if want == 0:
            if hd < n_hold:
                hd += 1
        else:
            sd = want
            hd = 0
        out[k] = a
    return sd, hd
