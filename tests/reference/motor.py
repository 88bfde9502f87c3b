"""The motor limits (docs/model.md, Motor limits) one command at a time: the jerk limit
``|a_k - a_{k-1}| <= jerk dt`` and, on a move from one pedal to the other, ``a_0`` held for
``ceil(hold_time / dt)`` steps first (above ``a_0`` the foot is on the accelerator, below it on
the brake; a move back to the pedal last used needs no hold)."""
from __future__ import annotations

import math

import numpy as np


def motor_filter(a_cmd, a_prev: float, side: int, held: int, a0: float, hold_time: float,
                 jerk: float, dt: float):
    """Executed accelerations (N, H) of commands (N, H) from the pedal state ``(a_prev, side,
    held)`` (side +1 accelerator, -1 brake, 0 none yet; held: steps at ``a0`` so far), and each
    row's last side and held count (N,)."""
    n_hold = int(math.ceil(hold_time / dt - 1e-9))
    out = np.zeros(np.shape(a_cmd))
    sides, helds = [], []
    for i, row in enumerate(np.asarray(a_cmd, float)):
        a, pedal, at_a0 = a_prev, side, held
        for k, cmd in enumerate(row):
            target = min(max(cmd, a - jerk * dt), a + jerk * dt)
            new_pedal = 0 if target == a0 else (1 if target > a0 else -1)
            if pedal != 0 and new_pedal not in (0, pedal) and at_a0 < n_hold:
                target, new_pedal = a0, 0  # the foot moves over: hold a0 first
            if new_pedal == 0:
                at_a0 = min(at_a0 + 1, max(n_hold, at_a0))
            else:
                pedal, at_a0 = new_pedal, 0
            a = target
            out[i, k] = a
        sides.append(pedal)
        helds.append(at_a0)
    return out, np.array(sides), np.array(helds)
