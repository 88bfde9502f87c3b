"""Route following: the nearest aligned route point of a state, its curvature and the anchors of
a replan (``anchors.route_following``; docs/model.md, "Curves and turns").
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .frame import _nearest_in, _wrap, nearest_aligned
from .kinematics import grip_steer


#: consecutive route samples per block of :func:`route_blocks` (8 m at the samples' half metre)
ROUTE_BLOCK = 16


@njit(cache=True)
def route_blocks(pts, kappa, size):
    """The route samples ``pts`` (N, 2) in blocks of ``size`` consecutive ones: per block the
    box of its points ``min x``, ``max x``, ``min y``, ``max y`` and the largest ``|kappa|``
    (N,) of its samples, (B, 5); (0, 5) where a sample is not finite (then
    :func:`route_lookup` searches every sample in turn). What :func:`route_lookup` skips
    blocks by."""
    n = pts.shape[0]
    nb = (n + size - 1) // size
    out = np.empty((nb, 5))
    for b in range(nb):
        lx, hx, ly, hy, top = np.inf, -np.inf, np.inf, -np.inf, 0.0
        for q in range(b * size, min((b + 1) * size, n)):
            x, y, k = pts[q, 0], pts[q, 1], kappa[q]
            if not (abs(x) < np.inf and abs(y) < np.inf and abs(k) < np.inf):
                return np.empty((0, 5))
            lx, hx, ly, hy = min(lx, x), max(hx, x), min(ly, y), max(hy, y)
            top = max(top, abs(k))
        out[b, 0], out[b, 1], out[b, 2], out[b, 3], out[b, 4] = lx, hx, ly, hy, top
    return out


@njit(cache=True, inline="always")
def _block_d2(blocks, b, x, y):
    """A lower bound on the squared distance, as :func:`nearest_aligned` rounds it, of
    ``(x, y)`` to every sample of block ``b``: its distance to the block's box. Rounding is
    monotone, so ``|x - p|`` rounded is at least ``x - max x`` (or ``min x - x``) rounded for
    every sample's ``p`` in the box, and so are the squares and their sum."""
    dx = max(blocks[b, 0] - x, 0.0, x - blocks[b, 1])
    dy = max(blocks[b, 2] - y, 0.0, y - blocks[b, 3])
    return dx * dx + dy * dy


@njit(cache=True)
def nearest_blocks(pts, dirs, blocks, size, x, y, c, s, cos_aligned):
    """:func:`nearest_aligned` (the same index) through the :func:`route_blocks` ``blocks`` of
    ``size``: the block whose box is nearest first, then the others in turn, skipping those
    whose box is farther than the best so far (none of their samples can be nearer, nor as
    near with a lower index: it is strictly farther)."""
    nb = blocks.shape[0]
    if nb == 0:
        return nearest_aligned(pts, dirs, x, y, c, s, cos_aligned)
    n = pts.shape[0]
    b0, lb0 = 0, np.inf
    for b in range(nb):
        lb = _block_d2(blocks, b, x, y)
        if lb < lb0:
            b0, lb0 = b, lb
    best, jb = _nearest_in(pts, dirs, b0 * size, min((b0 + 1) * size, n), x, y, c, s,
                           cos_aligned, np.inf, -1)
    for b in range(nb):
        if b != b0 and not _block_d2(blocks, b, x, y) > best:
            best, jb = _nearest_in(pts, dirs, b * size, min((b + 1) * size, n), x, y, c, s,
                                   cos_aligned, best, jb)
    return jb


@njit(cache=True)
def route_lookup(pts, dirs, kappa, blocks, size, s, c, sn, fx, fy, cos_aligned, curve_decel):
    """For each of A states ``s`` (A, 5) with heading cosines and sines ``c``, ``sn`` (A,):
    the index of the route sample of ``pts`` (N, 2) nearest the state among those aligned
    with it (:func:`nearest_aligned`, -1 where none is), the same nearest the point ``(fx,
    fy)`` (A,) ahead, and the largest ``|kappa|`` (N,) of the samples ahead of the state within
    the distance ``v^2 / (2 curve_decel) + v + 5`` (0 where none is): what
    ``anchors.route_following`` looks up at each step. ``blocks`` of ``size``: the samples'
    :func:`route_blocks`, by which the searches skip the samples that cannot count (a block
    farther than the reach, or whose largest ``|kappa|`` is no larger than the largest so far),
    with the results of searching every sample."""
    a = s.shape[0]
    j = np.empty(a, dtype=np.int64)
    j2 = np.empty(a, dtype=np.int64)
    k_ahead = np.zeros(a)
    nb = blocks.shape[0]
    n = pts.shape[0]
    for i in range(a):
        x, y, v = s[i, 0], s[i, 1], s[i, 3]
        j[i] = nearest_blocks(pts, dirs, blocks, size, x, y, c[i], sn[i], cos_aligned)
        j2[i] = nearest_blocks(pts, dirs, blocks, size, fx[i], fy[i], c[i], sn[i], cos_aligned)
        reach = v * v / (2.0 * curve_decel) + v + 5.0
        r2 = reach * reach
        best = 0.0
        for b in range(max(nb, 1)):
            if nb == 0:
                lo, hi = 0, n
            elif blocks[b, 4] <= best or _block_d2(blocks, b, x, y) > r2:
                continue
            else:
                lo, hi = b * size, min((b + 1) * size, n)
            for q in range(lo, hi):
                rx = pts[q, 0] - x
                ry = pts[q, 1] - y
                if rx * c[i] + ry * sn[i] > 0 and rx * rx + ry * ry <= r2:
                    best = max(best, abs(kappa[q]))
        k_ahead[i] = best
    return j, j2, k_ahead


@njit(cache=True)
def route_following(s0, pts, dirs, heading, kappa, blocks, size, gain, offset, brake, h, dt,
                    l_r, v_des, a_lat, steer_time, track_freq, cos_aligned, curve_decel, a_lim,
                    w_lim, steer_lim, a_grip):
    """``anchors.route_following_many`` with route lanes (``pts``, ``dirs``, ``heading``,
    ``kappa`` its ``_route_samples``, ``blocks`` of ``size`` their :func:`route_blocks`): the
    policies (A, H, 2) of the A specs ``gain``, ``offset`` (A, H) and ``brake`` (A,) (NaN:
    none) from the ego state ``s0`` (5,), each step as the numpy code computes it operation
    for operation, :func:`route_lookup`'s look-ups and ``bicycle_step``'s step of every policy
    (its steering angle within the grip ``a_grip``, :func:`grip_steer`); ``arctan``, ``tan``,
    ``arcsin`` those of the C library, as the numpy code takes them (:func:`libm_tan`)."""
    n = gain.shape[0]
    out = np.zeros((n, h, 2))
    s = np.empty((n, 5))
    for i in range(n):
        s[i] = s0
    beta_max = math.atan(0.5 * math.tan(steer_lim))
    sb_max = math.sin(beta_max)
    c = np.empty(n)
    sn = np.empty(n)
    fx = np.empty(n)
    fy = np.empty(n)
    for k in range(h):
        for i in range(n):
            c[i] = math.cos(s[i, 2])
            sn[i] = math.sin(s[i, 2])
            fx[i] = s[i, 0] + s[i, 3] * steer_time * c[i]
            fy[i] = s[i, 1] + s[i, 3] * steer_time * sn[i]
        j, j2, k_ahead = route_lookup(pts, dirs, kappa, blocks, size, s, c, sn, fx, fy,
                                      cos_aligned, curve_decel)
        for i in range(n):
            jj = max(j[i], 0)
            r0 = s[i, 0] - pts[jj, 0]
            r1 = s[i, 1] - pts[jj, 1]
            e = -dirs[jj, 1] * r0 + dirs[jj, 0] * r1 - offset[i, k]
            slip = math.atan(0.5 * math.tan(s[i, 4]))
            psi = _wrap(s[i, 2] + slip - heading[jj] - 0.5 * dt * s[i, 3] * math.sin(slip) / l_r)
            v = max(s[i, 3], 1.0)
            rate = (s[i, 3] * kappa[max(j2[i], 0)] - 2.0 * track_freq * psi
                    - track_freq ** 2 * e / v)
            beta = math.asin(min(max(rate * l_r / v, -sb_max), sb_max))
            delta = math.atan(2.0 * math.tan(beta))
            if j[i] >= 0:
                out[i, k, 1] = min(max((delta - s[i, 4]) / steer_time, -w_lim), w_lim)
            if k_ahead[i] > 0:
                target = min(v_des, math.sqrt(a_lat / k_ahead[i]))
            else:
                target = v_des
            if brake[i] == brake[i]:
                out[i, k, 0] = -min(brake[i], s[i, 3] / dt)
            else:
                out[i, k, 0] = min(max(gain[i] * (target - s[i, 3]), -curve_decel), 1.0)
            # bicycle_step
            acc = min(max(out[i, k, 0], -a_lim), a_lim)
            w = min(max(out[i, k, 1], -w_lim), w_lim)
            v1 = max(s[i, 3] + dt * acc, 0.0)
            d1, t1 = grip_steer(min(max(s[i, 4] + dt * w, -steer_lim), steer_lim), v1, l_r,
                                a_grip)
            b = math.atan(0.5 * t1)
            x1 = s[i, 0] + dt * v1 * math.cos(s[i, 2] + b)
            y1 = s[i, 1] + dt * v1 * math.sin(s[i, 2] + b)
            th1 = s[i, 2] + dt * v1 / l_r * math.sin(b)
            s[i, 0], s[i, 1], s[i, 2], s[i, 3], s[i, 4] = x1, y1, th1, v1, d1
    return out
