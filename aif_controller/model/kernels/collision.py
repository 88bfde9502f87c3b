"""The collision term of the expected free energy in one pass over policies, horizon and
particles (``collision.collision_terms``; docs/model.md, "Preferences").
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def collision_step(ego, e_len, e_wid, traj, length, width, weights, before, g_c, sev_speed,
                   sev_min, running, g, trig):
    """The collision part of ``g_prag`` of one other vehicle, added to ``g`` (M, h); returns
    the hit mask (M, P). As :func:`~aif_controller.model.collision.collision_terms` computes it,
    with the separating-axis test of :func:`~aif_controller.model.geometry.obb_overlap`.

    ``running`` False: a particle counts once, at its first overlap; True: at every step from
    its first overlap on, with the most severe of its overlaps so far (``collision_cost =
    "running_min"``), kept per particle in ``worst`` and summed over the particles in ``total``.

    ``ego`` (M, h, 5): the ego's states; ``traj`` (P, h, >= 4): the particles' predictions at the
    same steps; ``before`` (M or 1, P): particles that collided at earlier steps. Pairs whose
    centres are farther apart than the sum of the boxes' circumradii cannot overlap, nor can
    pairs whose centres are farther apart across the ego's heading than its half width and the
    other's circumradius (the separating-axis test's second axis, decided before the other
    vehicle's heading is looked at), and an ego state outside the box of every particle's
    centre grown by the first sum is no particle's pair: it is skipped without looking at the
    particles. ``trig`` (P, h, 2): the cosine and sine of
    each particle's heading, NaN until a pair needs them (then computed here and kept: a
    policy search tests the same particles in every iteration).

    Over 80 lines as one pass over policies, steps and particles: the first-overlap
    bookkeeping and the headings' cosines computed on demand share the loop's state.
    """
    m, h = ego.shape[0], ego.shape[1]
    n = traj.shape[0]
    ra = 0.5 * math.hypot(e_len, e_wid)
    rb = 0.5 * math.hypot(length, width)
    reach = ra + rb
    reach2 = reach * reach
    grow = reach * (1.0 + 1e-9) + 1e-9
    lo_x = np.empty(h)
    hi_x = np.empty(h)
    lo_y = np.empty(h)
    hi_y = np.empty(h)
    for k in range(h):
        lx, hx, ly, hy = np.inf, -np.inf, np.inf, -np.inf
        for i in range(n):
            lx, hx = min(lx, traj[i, k, 0]), max(hx, traj[i, k, 0])
            ly, hy = min(ly, traj[i, k, 1]), max(hy, traj[i, k, 1])
        lo_x[k], hi_x[k], lo_y[k], hi_y[k] = lx - grow, hx + grow, ly - grow, hy + grow
    hla, hwa = 0.5 * e_len, 0.5 * e_wid
    hlb, hwb = 0.5 * length, 0.5 * width
    hits = np.zeros((m, n), dtype=np.bool_)
    seen = np.zeros(n, dtype=np.bool_)
    worst = np.zeros(n)
    one = before.shape[0] == 1
    # beyond this across the ego's heading, the second axis separates the boxes: across its
    # axis the other's half extent is at most its circumradius (with the rounding's margin)
    side = hwa + rb * (1.0 + 1e-9) + 1e-9
    for mi in range(m):
        bi = 0 if one else mi
        for i in range(n):
            seen[i] = False
            worst[i] = 0.0
        total = 0.0
        for k in range(h):
            if running:  # the running minimum of the steps before holds, near or not
                g[mi, k] += total
            ex, ey = ego[mi, k, 0], ego[mi, k, 1]
            if ex < lo_x[k] or ex > hi_x[k] or ey < lo_y[k] or ey > hi_y[k]:
                continue
            have_trig = False
            ca = sa = 0.0
            for i in range(n):
                dx = traj[i, k, 0] - ex
                dy = traj[i, k, 1] - ey
                if not dx * dx + dy * dy <= reach2:
                    continue
                if not have_trig:
                    ca = math.cos(ego[mi, k, 2])
                    sa = math.sin(ego[mi, k, 2])
                    have_trig = True
                if abs(-dx * sa + dy * ca) > side:
                    continue  # beside the ego: no overlap
                cb = trig[i, k, 0]
                if cb != cb:
                    trig[i, k, 0] = cb = math.cos(traj[i, k, 2])
                    trig[i, k, 1] = math.sin(traj[i, k, 2])
                sb = trig[i, k, 1]
                c = abs(ca * cb + sa * sb)
                s = abs(sa * cb - ca * sb)
                if (abs(dx * ca + dy * sa) > hla + hlb * c + hwb * s
                        or abs(-dx * sa + dy * ca) > hwa + hlb * s + hwb * c
                        or abs(dx * cb + dy * sb) > hlb + hla * c + hwa * s
                        or abs(-dx * sb + dy * cb) > hwb + hla * s + hwa * c):
                    continue
                if (running or not seen[i]) and not before[bi, i]:
                    ve = ego[mi, k, 3]
                    vp = traj[i, k, 3]
                    dv = math.hypot(ve * ca - vp * cb, ve * sa - vp * sb)
                    sev = max(dv / sev_speed, sev_min)
                    if not running:
                        g[mi, k] += g_c * sev * weights[i]
                    elif g_c * sev * weights[i] < worst[i]:
                        more = g_c * sev * weights[i] - worst[i]
                        worst[i] += more
                        total += more
                        g[mi, k] += more
                seen[i] = True
        for i in range(n):
            hits[mi, i] = seen[i] or before[bi, i]
    return hits
