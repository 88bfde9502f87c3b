"""The kinematic bicycle step (docs/model.md, Kinematics) one state at a time.

    v' = max(v + a dt, 0),  delta' = clip(delta + omega dt, +-steer),  beta = atan(tan(delta') / 2)
    x' = x + dt v' cos(theta + beta),  y' = y + dt v' sin(theta + beta),
    theta' = theta + dt (v' / l_r) sin beta,  l_r = wheelbase / 2

with the controls clipped to ``|a| <= accel``, ``|omega| <= steer_rate``, and with a grip
``a_grip`` (the ego's) the steering angle limited to ``v'^2 sin(beta) / l_r <= a_grip``.
"""
from __future__ import annotations

import math

import numpy as np

#: the actuation limits of docs/model.md, Kinematics: |a| (m/s^2), |omega| (rad/s), |delta| (rad)
ACCEL, STEER_RATE, STEER = 8.0, 1.22, 0.6
#: the ego's tyres' grip (m/s^2), about 0.8 g
EGO_GRIP = 8.0


def slip(delta: float) -> float:
    """The slip angle at the centre for a steering angle (rad), ``l_f = l_r``."""
    return math.atan(0.5 * math.tan(delta))


def grip_limit(delta: float, v: float, l_r: float, a_grip: float) -> float:
    """``delta`` limited to the largest angle whose lateral acceleration ``v^2 sin(beta) / l_r``
    stays within ``a_grip``: ``sin(beta) <= g = l_r a_grip / v^2``, i.e.
    ``|tan delta| <= 2 tan(asin g)``; no limit where ``g >= 1``."""
    if not math.isfinite(a_grip) or v <= 0.0:
        return delta
    g = l_r * a_grip / (v * v)
    if g >= 1.0:
        return delta
    t_max = 2.0 * math.tan(math.asin(g))
    if abs(math.tan(delta)) > t_max:
        return math.copysign(math.atan(t_max), delta)
    return delta


def step(s, a: float, w: float, dt: float, wheelbase: float, grip: float = math.inf):
    """One step of a state ``(x, y, theta, v, delta)`` (5,) -> (5,)."""
    x, y, th, v, d = (float(q) for q in s[:5])
    a = min(max(float(a), -ACCEL), ACCEL)
    w = min(max(float(w), -STEER_RATE), STEER_RATE)
    l_r = 0.5 * wheelbase
    v1 = max(v + dt * a, 0.0)
    d1 = grip_limit(min(max(d + dt * w, -STEER), STEER), v1, l_r, grip)
    b = slip(d1)
    return np.array([x + dt * v1 * math.cos(th + b), y + dt * v1 * math.sin(th + b),
                     th + dt * v1 / l_r * math.sin(b), v1, d1])


def rollout(s0, accel, steer_rate, dt: float, wheelbase: float, grip: float = math.inf):
    """The states (H, 5) after each of the H steps of the controls (H,) from ``s0`` (5,)."""
    out, s = [], np.asarray(s0, float)
    for a, w in zip(accel, steer_rate):
        s = step(s, a, w, dt, wheelbase, grip)
        out.append(s)
    return np.array(out).reshape(-1, 5)
