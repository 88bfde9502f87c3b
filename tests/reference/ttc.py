"""The inverse-TTC preference (docs/model.md, Inverse time to collision): for each particle
ahead of the ego, going its way (within 60°) and within the two half widths plus
``safety_lateral_margin`` of its heading line, ``x`` = the closing speed along the ego's heading
over the bumper gap; ``g_inverse_ttc · w · (x − pref_inverse_ttc)² / (2 σ²)`` where ``x`` is
above ``pref_inverse_ttc``."""
from __future__ import annotations

import math

import numpy as np


def inverse_ttc_terms(ego_traj, ego_len, ego_wid, others, params, step_slice=slice(None)):
    """``g`` (M, h)."""
    m, h = ego_traj.shape[:2]
    g = np.zeros((m, h))
    if params.g_inverse_ttc == 0:
        return g
    for o in others:
        traj = o.traj[:, step_slice]
        for i in range(m):
            for k in range(h):
                x_e, y_e, th, v_e = ego_traj[i, k, :4]
                for p in range(traj.shape[0]):
                    x_o, y_o, th_o, v_o = traj[p, k, :4]
                    # the particle in the ego's frame: ahead along its heading, left across it
                    ahead = (x_o - x_e) * math.cos(th) + (y_o - y_e) * math.sin(th)
                    left = -(x_o - x_e) * math.sin(th) + (y_o - y_e) * math.cos(th)
                    gap = ahead - ego_len / 2 - o.length / 2
                    if gap <= 0 or abs(left) > (ego_wid + o.width) / 2 + params.safety_lateral_margin:
                        continue
                    if math.cos(th_o - th) < math.cos(math.radians(60)):
                        continue
                    tau_inv = (v_e - v_o * math.cos(th_o - th)) / gap
                    excess = max(0.0, tau_inv - params.pref_inverse_ttc)
                    g[i, k] += (params.g_inverse_ttc * o.weights[p] * excess ** 2
                                / (2 * params.pref_sigma_inverse_ttc ** 2))
    return g
