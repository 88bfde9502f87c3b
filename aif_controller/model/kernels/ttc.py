"""The inverse-TTC preference of the expected free energy in one pass over policies, horizon
and particles (``ttc.inverse_ttc_terms``; docs/model.md, "Inverse time to collision").
"""
from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def inverse_ttc_step(ego, e_len, e_wid, traj, length, width, weights, margin, tau_inv, sigma,
                     g_ttc, g):
    """The inverse-TTC part of ``g_prag`` of one other vehicle, added to ``g`` (M, h).

    ``ego`` (M, h, 5): the ego's states; ``traj`` (P, h, >= 4): the particles' predictions at the
    same steps. A particle is ahead when its centre is in front of the ego's along the ego's
    heading, its lateral offset at most the two half widths plus ``margin``, and its heading
    within 60° of the ego's; then ``x = closing speed / bumper gap`` (1/s, the closing speed
    along the ego's heading) and, where ``x > tau_inv``, ``g += g_ttc * w_i * (x - tau_inv)^2 /
    (2 sigma^2)``. A particle overlapping the ego (gap <= 0) is the collision term's.
    """
    m, h = ego.shape[0], ego.shape[1]
    n = traj.shape[0]
    half_len = 0.5 * (e_len + length)
    side = 0.5 * (e_wid + width) + margin
    scale = g_ttc / (2.0 * sigma * sigma)
    for mi in range(m):
        for k in range(h):
            ex, ey, th, ve = ego[mi, k, 0], ego[mi, k, 1], ego[mi, k, 2], ego[mi, k, 3]
            c, s = math.cos(th), math.sin(th)
            acc = 0.0
            for i in range(n):
                dx = traj[i, k, 0] - ex
                dy = traj[i, k, 1] - ey
                gap = dx * c + dy * s - half_len
                if gap <= 0.0 or abs(-dx * s + dy * c) > side:
                    continue
                along = math.cos(traj[i, k, 2] - th)
                if along < 0.5:
                    continue  # not going the ego's way
                x = (ve - traj[i, k, 3] * along) / gap
                if x > tau_inv:
                    acc += weights[i] * (x - tau_inv) * (x - tau_inv)
            g[mi, k] += scale * acc
