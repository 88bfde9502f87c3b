"""The collision term (docs/model.md, Preferences): for each particle, at its first predicted
overlap with the ego (oriented footprints), ``w_i g_C max(dv / severity_speed, severity_min)``,
``dv`` the norm of the relative velocity (both along their headings); a particle already hit
before the first step counts no more. With ``collision_cost = "running_min"`` a particle costs
at every step from its first overlap on the minimum over the steps so far of its overlap cost
(0 where it does not overlap)."""
from __future__ import annotations

import math

import numpy as np

from .geometry import boxes_overlap


def collision_terms(ego_traj, ego_len, ego_wid, others, params, step_slice=slice(None),
                    already=None):
    """``g`` (M, h) and per vehicle the hit masks (M, P): hit at some step or before."""
    m, h = ego_traj.shape[:2]
    g = np.zeros((m, h))
    hits = []
    for j, o in enumerate(others):
        traj = o.traj[:, step_slice]
        n = traj.shape[0]
        hit = np.zeros((m, n), dtype=bool)
        for i in range(m):
            for p in range(n):
                before = already is not None and already[j][i if len(already[j]) > 1 else 0, p]
                if before:
                    hit[i, p] = True
                    continue
                cost = np.zeros(h)  # the particle's overlap cost at each step
                for k in range(h):
                    e, q = ego_traj[i, k], traj[p, k]
                    if boxes_overlap((e[0], e[1], e[2], ego_len, ego_wid),
                                     (q[0], q[1], q[2], o.length, o.width)):
                        dv = math.hypot(e[3] * math.cos(e[2]) - q[3] * math.cos(q[2]),
                                        e[3] * math.sin(e[2]) - q[3] * math.sin(q[2]))
                        sev = max(dv / params.severity_speed, params.severity_min)
                        cost[k] = params.g_collision * sev * o.weights[p]
                        hit[i, p] = True
                if params.collision_cost == "running_min":
                    g[i] += np.minimum.accumulate(cost)
                elif hit[i, p]:
                    first = int(np.argmax(cost < 0))
                    g[i, first] += cost[first]
        hits.append(hit)
    return g, hits
