"""Compiled kernels of the norm-conditioned prediction step (docs/model.md, "Implementation and
speed").

One call of :func:`transition_step` does, for every particle, what
:func:`~aif_controller.model.belief.candidates` and the draw of one candidate do in numpy: step
its ``M`` control candidates with the bicycle model, judge each candidate and its look-ahead
states against the lane-keeping and right-of-way norms, and draw one candidate in proportion to
its score. :func:`candidate_step` returns every candidate and its score instead (the belief
update needs them all).

The arithmetic is that of :func:`~aif_controller.model.kinematics.bicycle_step`,
:meth:`~aif_controller.model.road.Road.frame` and :func:`~aif_controller.model.norms.compliance`
operation for operation, so the results are the same to the last bit (``sin`` and ``cos`` are the
C library's in both). ``tan`` and ``arctan`` are not: numpy uses its own vectorised versions, so
the slip angle ``beta`` of every candidate is computed by the caller in numpy and passed in.

Work that cannot change a result is skipped:

- a candidate whose every judged state is provably inside a lane (the bounds in :func:`_score`)
  scores 1 for lane keeping without its states being computed; only the drawn candidate's state
  is computed;
- the look-ahead states of a candidate whose first state is a gross violation (the lowest score)
  are not judged;
- the heading of a judged state is needed only where its centre is within a segment's half width.

Norm context arrays (``ctx_arrays`` in :mod:`~aif_controller.model.belief`): the lane segments
``seg`` (K, 6) as rows ``(ax, ay, dx, dy, length, half_width)`` and the stop-line lane ``row``
(R, 7) as rows ``(ax, ay, dx, dy, length, bx, by)`` plus ``row_s0`` (R,) arc lengths; R = 0 when no
right of way is owed. A new norm clause that reuses the stop-line mechanism (a lane and the arc
length of its stop line) needs no change here.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

#: safety margins (m, and on cosines) of the proofs that a candidate stays in its lane: far
#: above the rounding error of coordinates of a few km
MARGIN = 1e-6
COS_MARGIN = 1e-9


@njit(cache=True)
def _lane_p(px, py, theta, seg, length, width, cos_aligned, p_marg, p_gross):
    """Lane-keeping compliance of one state, as :func:`norms.compliance` computes it."""
    any_centre = False
    have_heading = False
    c = 0.0
    s = 0.0
    for k in range(seg.shape[0]):
        ax, ay, dx, dy, ln, half = seg[k, 0], seg[k, 1], seg[k, 2], seg[k, 3], seg[k, 4], seg[k, 5]
        rx = px - ax
        ry = py - ay
        proj = rx * dx + ry * dy
        t = min(max(proj, 0.0), ln)
        dist = math.sqrt(max(rx * rx + ry * ry - t * (2.0 * proj - t), 0.0))
        if not dist <= half:
            continue
        if not have_heading:
            c = math.cos(theta)
            s = math.sin(theta)
            have_heading = True
        cos_rel = c * dx + s * dy
        if not cos_rel >= cos_aligned:
            continue
        any_centre = True
        sin_rel = s * dx - c * dy
        across = 0.5 * length * abs(sin_rel) + 0.5 * width * abs(cos_rel)
        if dist + across <= half:
            return 1.0
    return p_marg if any_centre else p_gross


@njit(cache=True)
def _row_p(px, py, v, row, row_s0, stop_s, length, comfort, max_decel, p_marg, p_gross):
    """Right-of-way compliance of one state, as :func:`norms.right_of_way` computes it."""
    best = np.inf
    s_best = 0.0
    for k in range(row.shape[0]):
        ax, ay, dx, dy, ln = row[k, 0], row[k, 1], row[k, 2], row[k, 3], row[k, 4]
        rx = px - ax
        ry = py - ay
        proj = rx * dx + ry * dy
        t = min(max(proj, 0.0), ln)
        dist = math.sqrt(max(rx * rx + ry * ry - t * (2.0 * proj - t), 0.0))
        if dist < best:
            best = dist
            s_best = row_s0[k] + t
    last = row.shape[0] - 1
    ex, ey = row[last, 5], row[last, 6]
    s = s_best
    if s >= row_s0[last] + row[last, 4] - 1e-9:
        s = s + max((px - ex) * row[last, 2] + (py - ey) * row[last, 3], 0.0)
    gap = stop_s - (s + 0.5 * length)
    v = max(v, 0.0)
    if v < 0.5 and gap > -0.5:
        return 1.0
    req = v * v / (2.0 * max(gap, 1e-9)) if gap > 0 else np.inf
    if req <= comfort:
        return 1.0
    return p_marg if req <= max_decel else p_gross


@njit(cache=True)
def _score(pi, j, p, a, d1, beta, dt, la_dt, n_la, length, width, seg, row, row_s0, stop_s,
           cos_aligned, comfort, max_decel, p_marg, p_gross, floor, cap, geo, nxt, have):
    """Score ``min(p_n, cap)`` of candidate ``j`` of particle ``pi``; fills ``nxt`` (7,) and sets
    ``have[0]`` when it had to compute the candidate's next state."""
    x, y, th, v = p[pi, 0], p[pi, 1], p[pi, 2], p[pi, 3]
    l_r = 0.5 * length
    aj = a[pi, j]
    b = beta[pi, j]
    v1 = max(v + dt * aj, 0.0)
    if geo.shape[0] > 0 and row.shape[0] == 0:
        # bounds of the judged states' path: length, lateral drift and heading change
        sb = abs(b)  # |sin b| <= |b|
        path = dt * v1
        turn = path / l_r * sb
        lateral = path * sb  # plus path * |sin0|, added per segment below
        vv = v1
        for _ in range(n_la):
            vv = max(vv + la_dt * aj, 0.0)
            step = la_dt * vv
            lateral += step * (sb + turn)
            path += step
            turn += step / l_r * sb
        for k in range(geo.shape[0]):
            c0, t0, cos0, sin0, half, ln = (geo[k, 0], geo[k, 1], geo[k, 2], geo[k, 3],
                                            geo[k, 4], geo[k, 5])
            if t0 - path < MARGIN or t0 + path > ln - MARGIN:
                continue
            if cos0 - turn < cos_aligned + COS_MARGIN:
                continue
            across = (0.5 * length * (abs(sin0) + turn)
                      + 0.5 * width * min(abs(cos0) + turn, 1.0))
            if abs(c0) + lateral + path * abs(sin0) + across <= half:
                have[0] = False
                return min(1.0, cap)
    # the states themselves
    sinb = math.sin(b)
    x1 = x + dt * v1 * math.cos(th + b)
    y1 = y + dt * v1 * math.sin(th + b)
    th1 = th + dt * v1 / l_r * sinb
    nxt[0], nxt[1], nxt[2], nxt[3], nxt[4] = x1, y1, th1, v1, d1[pi, j]
    have[0] = True
    score = _lane_p(x1, y1, th1, seg, length, width, cos_aligned, p_marg, p_gross)
    if row.shape[0] > 0:
        score = min(score, _row_p(x1, y1, v1, row, row_s0, stop_s, length, comfort, max_decel,
                                  p_marg, p_gross))
    xs, ys, ths, vs = x1, y1, th1, v1
    for _ in range(n_la):
        if score <= floor:
            break
        vs = max(vs + la_dt * aj, 0.0)
        xn = xs + la_dt * vs * math.cos(ths + b)
        yn = ys + la_dt * vs * math.sin(ths + b)
        ths = ths + la_dt * vs / l_r * sinb
        xs, ys = xn, yn
        score = min(score, _lane_p(xs, ys, ths, seg, length, width, cos_aligned, p_marg, p_gross))
        if row.shape[0] > 0:
            score = min(score, _row_p(xs, ys, vs, row, row_s0, stop_s, length, comfort,
                                      max_decel, p_marg, p_gross))
    return min(score, cap)


@njit(cache=True)
def _geometry(p, pi, seg, margin):
    """Per segment: the particle's offset across, position along, cos and sin of the relative
    heading, half width minus ``margin`` and length (K, 6)."""
    k_n = seg.shape[0]
    geo = np.empty((k_n, 6))
    c = math.cos(p[pi, 2])
    s = math.sin(p[pi, 2])
    for k in range(k_n):
        ax, ay, dx, dy = seg[k, 0], seg[k, 1], seg[k, 2], seg[k, 3]
        rx = p[pi, 0] - ax
        ry = p[pi, 1] - ay
        geo[k, 0] = dx * ry - dy * rx
        geo[k, 1] = rx * dx + ry * dy
        geo[k, 2] = c * dx + s * dy
        geo[k, 3] = s * dx - c * dy
        geo[k, 4] = seg[k, 5] - margin
        geo[k, 5] = seg[k, 4]
    return geo


@njit(cache=True)
def transition_step(p, a, w, d1, beta, u, dt, la_dt, n_la, length, width, seg, row, row_s0,
                    stop_s, cos_aligned, comfort, max_decel, p_marg, p_gross, cap):
    """One norm-conditioned step of particles ``p`` (P, 7) → (P, 7).

    ``a``, ``w`` (P, M): the candidates' controls, clipped to the actuation limits; ``d1``, ``beta`` (P, M): their new
    steering angle and its slip angle; ``u`` (P,): uniform draws in [0, 1) that pick one
    candidate per particle (``numpy.cumsum`` order, as in ``belief._pick``); ``la_dt``, ``n_la``:
    step and number of look-ahead states; ``cap`` ≤ ``p_gross``: every score is ``cap`` and no
    norm is judged.
    """
    n, m = a.shape
    out = np.empty((n, 7))
    floor = min(p_gross, p_marg, 1.0)
    judge = cap > p_gross
    score = np.empty(m)
    nxt = np.empty(7)
    have = np.zeros(1, dtype=np.bool_)
    l_r = 0.5 * length
    for i in range(n):
        geo = _geometry(p, i, seg, MARGIN) if judge and row.shape[0] == 0 else np.empty((0, 6))
        for j in range(m):
            if judge:
                score[j] = _score(i, j, p, a, d1, beta, dt, la_dt, n_la, length, width, seg, row,
                                  row_s0, stop_s, cos_aligned, comfort, max_decel, p_marg,
                                  p_gross, floor, cap, geo, nxt, have)
            else:
                score[j] = cap
        # belief._pick: the first column whose cumulative score reaches u * total
        total = 0.0
        cum = np.empty(m)
        for j in range(m):
            total += score[j]
            cum[j] = total
        thr = u[i] * cum[m - 1]
        k = 0
        for j in range(m):
            if cum[j] < thr:
                k += 1
        k = min(k, m - 1)
        aj = a[i, k]
        b = beta[i, k]
        v1 = max(p[i, 3] + dt * aj, 0.0)
        out[i, 0] = p[i, 0] + dt * v1 * math.cos(p[i, 2] + b)
        out[i, 1] = p[i, 1] + dt * v1 * math.sin(p[i, 2] + b)
        out[i, 2] = p[i, 2] + dt * v1 / l_r * math.sin(b)
        out[i, 3] = v1
        out[i, 4] = d1[i, k]
        out[i, 5] = a[i, k]
        out[i, 6] = w[i, k]
    return out


@njit(cache=True)
def candidate_step(p, a, w, d1, beta, dt, la_dt, n_la, length, width, seg, row, row_s0, stop_s,
                   cos_aligned, comfort, max_decel, p_marg, p_gross, cap):
    """Every candidate: ``states`` (P, M, 7) and ``score`` (P, M); arguments as
    :func:`transition_step`."""
    n, m = a.shape
    states = np.empty((n, m, 7))
    score = np.empty((n, m))
    floor = min(p_gross, p_marg, 1.0)
    judge = cap > p_gross
    nxt = np.empty(7)
    have = np.zeros(1, dtype=np.bool_)
    l_r = 0.5 * length
    for i in range(n):
        geo = _geometry(p, i, seg, MARGIN) if judge and row.shape[0] == 0 else np.empty((0, 6))
        for j in range(m):
            aj = a[i, j]
            b = beta[i, j]
            v1 = max(p[i, 3] + dt * aj, 0.0)
            states[i, j, 0] = p[i, 0] + dt * v1 * math.cos(p[i, 2] + b)
            states[i, j, 1] = p[i, 1] + dt * v1 * math.sin(p[i, 2] + b)
            states[i, j, 2] = p[i, 2] + dt * v1 / l_r * math.sin(b)
            states[i, j, 3] = v1
            states[i, j, 4] = d1[i, j]
            states[i, j, 5] = a[i, j]
            states[i, j, 6] = w[i, j]
            if judge:
                score[i, j] = _score(i, j, p, a, d1, beta, dt, la_dt, n_la, length, width, seg,
                                     row, row_s0, stop_s, cos_aligned, comfort, max_decel,
                                     p_marg, p_gross, floor, cap, geo, nxt, have)
            else:
                score[i, j] = cap
    return states, score


def warm_up() -> None:
    """Compile (or load from the cache) every kernel on a tiny input."""
    p = np.zeros((2, 7))
    p[:, 3] = 10.0
    z = np.zeros((2, 3))
    seg = np.array([[-100.0, 0.0, 1.0, 0.0, 200.0, 1.8]])
    row = np.array([[-100.0, 0.0, 1.0, 0.0, 200.0, 100.0, 0.0]])
    u = np.full(2, 0.5)
    for r in (row, row[:0]):
        transition_step(p, z, z, z, z, u, 0.2, 1.0, 2, 4.2, 1.7, seg, r, np.zeros(len(r)), 100.0,
                        0.5, 3.0, 8.0, 1e-3, 1e-5, 1.0)
        candidate_step(p, z, z, z, z, 0.2, 1.0, 2, 4.2, 1.7, seg, r, np.zeros(len(r)), 100.0,
                       0.5, 3.0, 8.0, 1e-3, 1e-5, 1.0)
