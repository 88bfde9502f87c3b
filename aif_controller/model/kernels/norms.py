"""Norm scoring of a state: the lane-keeping and right-of-way compliance ``p_n`` of
``norms.state_compliance`` and of every control candidate of the transition model (docs/model.md,
"Transition model"), to the last bit of the numpy arithmetic (``sin`` and ``cos`` are the C
library's in both).

Work that cannot change a result is skipped:

- a candidate's states are not computed at all where bounds on them in the frame of the lane
  segment nearest its particle decide its lane-keeping score (:func:`_lane_bounds`: inside the
  lane, or, with no other segment within reach, its centre outside or its footprint across the
  edge), which they do for nearly every candidate of a vehicle on a straight lane;
- a candidate whose every judged state is provably inside a lane (the bounds in :func:`_scores`)
  scores 1 for lane keeping without its states being computed; only the drawn candidate's state
  is computed;
- in :func:`.prediction.predict`, the slip angles of the candidates whose scores the bounds
  decide are bounded from their steering angles (:func:`_slip_bound`) rather than computed: only
  the undecided and the drawn candidates need the C library's;
- the look-ahead states of a candidate whose first state is a gross violation (the lowest score)
  are not judged;
- the heading of a judged state is needed only where its centre is within a segment's half width.

Norm context arrays (``ctx_arrays`` in :mod:`~aif_controller.model.belief`): the lane segments
``seg`` (K, 6) as rows ``(ax, ay, dx, dy, length, half_width)`` and the stop-line lane ``row``
(R, 7) as rows ``(ax, ay, dx, dy, length, bx, by)`` plus ``row_s0`` (R,) arc lengths; R = 0 when no
right of way is owed. A new norm clause that reuses the stop-line mechanism (a lane and the arc
length of its stop line) needs no change here.

Over 600 lines: the exact scores, their bounds and the fast path that uses the bounds are one
computation, whose parts must agree to the last bit.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .libm import _slip1
from .frame import _seg_dist, _wrap, lane_foot


#: how far (m) a state computed by :func:`_score_fast` may be from the exact one, and its
#: heading's cosine and sine: far above their difference (below 1e-10 m and 1e-12 with
#: coordinates of tens of km), so that a comparison decided by more than this is decided the
#: same way by the exact state
POS_TOL = 1e-6
TRIG_TOL = 1e-9


@njit(cache=True)
def _lane_p(px, py, theta, seg, length, width, cos_aligned, p_marg, p_gross):
    """Lane-keeping compliance of one state (docs/model.md, "Transition model")."""
    any_centre = False
    have_heading = False
    c = 0.0
    s = 0.0
    for k in range(seg.shape[0]):
        ax, ay, dx, dy, ln, half = seg[k, 0], seg[k, 1], seg[k, 2], seg[k, 3], seg[k, 4], seg[k, 5]
        dist = math.sqrt(lane_foot(px, py, ax, ay, dx, dy, ln)[4])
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


@njit(cache=True, inline="always")
def _stop_gap(px, py, row, row_s0, stop_s, length):
    """The distance of the front of a state at ``(px, py)`` to the stop line (m, negative
    past it; ``row`` not empty)."""
    best = np.inf
    s_best = 0.0
    for k in range(row.shape[0]):
        _, t, d2 = _row_foot(px, py, row, k)
        dist = math.sqrt(d2)
        if dist < best:
            best = dist
            s_best = row_s0[k] + t
    last = row.shape[0] - 1
    ex, ey = row[last, 5], row[last, 6]
    s = s_best
    if s >= row_s0[last] + row[last, 4] - 1e-9:
        s = s + max((px - ex) * row[last, 2] + (py - ey) * row[last, 3], 0.0)
    return stop_s - (s + 0.5 * length)


#: how far (m) :func:`_row_decide` takes a distance or an arc length of a state within
#: ``POS_TOL`` of the exact one to be from the exact state's: ten times ``POS_TOL``
GAP_TOL = 1e-5


@njit(cache=True, inline="always")
def _row_foot(px, py, row, k):
    """The squared distance ``r2`` of ``(px, py)`` from the start of segment ``k`` of ``row``,
    the arc length ``t`` of its foot on the segment (clamped to it) and its squared distance
    ``d2`` from the segment, as :func:`_stop_gap` computes them."""
    _, t, _, r2, d2 = lane_foot(px, py, row[k, 0], row[k, 1], row[k, 2], row[k, 3], row[k, 4])
    return r2, t, d2


@njit(cache=True)
def _row_decide(px, py, v, row, row_s0, stop_s, length, comfort, max_decel, p_marg, p_gross):
    """:func:`_row_p` of a state known only to within ``POS_TOL`` (m) in position (its speed
    ``v`` exact): its value where every position within that tolerance gives it, else -1
    (undecided). The gap of :func:`_stop_gap` is bounded by an interval: the arc lengths of
    every segment of ``row`` that may be the nearest (its distance, off by ``GAP_TOL`` and the
    rounding of its square, below ``1e-13 r^2`` with ``r`` the distance from the segment's
    start, not beyond the least upper bound of the distances), and the extension past the last
    segment's end where the end may be reached; the value where the interval lies on one side
    of every threshold."""
    hi2 = np.inf  # the least upper bound of the squared distances
    for k in range(row.shape[0]):
        r2, t, d2 = _row_foot(px, py, row, k)
        hi2 = min(hi2, d2 + 1e-13 * r2)
    ub = math.sqrt(hi2) + 2.0 * GAP_TOL
    ub2 = ub * ub
    s_lo, s_hi = np.inf, -np.inf
    for k in range(row.shape[0]):
        r2, t, d2 = _row_foot(px, py, row, k)
        if d2 - 1e-13 * r2 <= ub2:
            s_lo = min(s_lo, row_s0[k] + t)
            s_hi = max(s_hi, row_s0[k] + t)
    s_lo -= GAP_TOL
    s_hi += GAP_TOL
    last = row.shape[0] - 1
    end = row_s0[last] + row[last, 4] - 1e-9
    if s_hi >= end:
        # past the end the extension (>= 0) adds on: where the end may or may not be reached,
        # the interval spans both
        ext = max((px - row[last, 5]) * row[last, 2] + (py - row[last, 6]) * row[last, 3], 0.0)
        if s_lo >= end:
            s_lo += max(ext - GAP_TOL, 0.0)
        s_hi += ext + GAP_TOL
    rnd = 1e-9 * (1.0 + abs(stop_s) + abs(s_hi))
    g_lo = stop_s - (s_hi + 0.5 * length) - rnd
    g_hi = stop_s - (s_lo + 0.5 * length) + rnd
    v = max(v, 0.0)
    if v < 0.5:
        if g_lo > -0.5:
            return 1.0
        if g_hi > -0.5:
            return -1.0
    if g_hi <= 0.0:
        req_lo = req_hi = np.inf
    elif g_lo <= 0.0:
        return -1.0
    else:
        # v^2 / (2 max(gap, 1e-9)) falls with the gap; its rounding is below 1e-15 of it
        vv = v * v
        req_lo = vv / (2.0 * max(g_hi, 1e-9)) * (1.0 - 1e-12)
        req_hi = vv / (2.0 * max(g_lo, 1e-9)) * (1.0 + 1e-12)
    if req_hi <= comfort:
        return 1.0
    if req_lo <= comfort:
        return -1.0
    if req_hi <= max_decel:
        return p_marg
    if req_lo <= max_decel:
        return -1.0
    return p_gross


@njit(cache=True)
def state_compliance(px, py, theta, v, seg, row, row_s0, stop_s, length, width, cos_aligned,
                     comfort, max_decel, p_marg, p_gross):
    """The norm compliance ``p_n`` of one state: :func:`_lane_p`, and with a stop line to respect
    (``row`` not empty) its product with :func:`_row_p`."""
    p = _lane_p(px, py, theta, seg, length, width, cos_aligned, p_marg, p_gross)
    if row.shape[0] > 0:
        p *= _row_p(px, py, v, row, row_s0, stop_s, length, comfort, max_decel, p_marg, p_gross)
    return p


@njit(cache=True)
def _row_p(px, py, v, row, row_s0, stop_s, length, comfort, max_decel, p_marg, p_gross):
    """Right-of-way compliance of one state (docs/model.md, "Transition model")."""
    gap = _stop_gap(px, py, row, row_s0, stop_s, length)
    v = max(v, 0.0)
    if v < 0.5 and gap > -0.5:
        return 1.0
    req = v * v / (2.0 * max(gap, 1e-9)) if gap > 0 else np.inf
    if req <= comfort:
        return 1.0
    return p_marg if req <= max_decel else p_gross


# Taylor coefficients of sin (x^1, x^3, ... x^17) and cos (x^0, x^2, ... x^18)
_S = [(-1.0) ** k / math.factorial(2 * k + 1) for k in range(9)]
_C = [(-1.0) ** k / math.factorial(2 * k) for k in range(10)]
S0, S1, S2, S3, S4, S5, S6, S7, S8 = _S
C0, C1, C2, C3, C4, C5, C6, C7, C8, C9 = _C


@njit(cache=True)
def _sincos(x):
    """``(sin x, cos x)`` by their Taylor series, for |x| <= 1.5 (error below 1e-13)."""
    z = x * x
    if z < 0.01:  # |x| < 0.1: the terms beyond x^9 are below 1e-18
        return (x * (S0 + z * (S1 + z * (S2 + z * (S3 + z * S4)))),
                C0 + z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * C5)))))
    s = x * (S0 + z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * (S6 + z * (S7 + z * S8))))))))
    c = C0 + z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * (C6 + z * (C7 + z * (C8 + z * C9))))))))
    return s, c


@njit(cache=True)
def _lane_decide(px, py, c, s, seg, length, width, cos_aligned, p_marg, p_gross):
    """:func:`_lane_p` of a state known only to within ``POS_TOL`` (m) in position and
    ``TRIG_TOL`` in the cosine and sine ``c``, ``s`` of its heading: its value where every
    comparison is decided by more than these tolerances, else -1 (undecided).

    Distances are compared squared: ``dist <= d`` is decided where ``dist2`` is farther from
    ``d^2`` than ``2 d tol + tol^2`` plus the rounding error of ``dist2`` (``1e-14 r^2``, ``r``
    the distance from the segment's start)."""
    sure_centre = False
    maybe_centre = False
    maybe_foot = False
    trig = (0.5 * length + 0.5 * width) * TRIG_TOL
    for k in range(seg.shape[0]):
        dx, dy = seg[k, 2], seg[k, 3]
        cos_rel = c * dx + s * dy
        if cos_rel < cos_aligned - TRIG_TOL:
            continue
        half = seg[k, 5]
        _, _, _, r2, dist2 = lane_foot(px, py, seg[k, 0], seg[k, 1], dx, dy, seg[k, 4])
        e2 = 1e-14 * r2
        tol = POS_TOL
        hi = half + tol
        if dist2 > hi * hi + e2:
            continue
        lo = half - tol
        centre_sure = (lo > 0.0 and dist2 < lo * lo - e2) and cos_rel >= cos_aligned + TRIG_TOL
        sin_rel = s * dx - c * dy
        # footprint inside: dist <= room
        room = half - (0.5 * length * abs(sin_rel) + 0.5 * width * abs(cos_rel))
        slack = tol + trig
        lo = room - slack
        hi = room + slack
        if centre_sure:
            sure_centre = True
            if lo > 0.0 and dist2 < lo * lo - e2:
                return 1.0
            if hi >= 0.0 and dist2 <= hi * hi + e2:
                maybe_foot = True
        else:
            maybe_centre = True
            if hi >= 0.0 and dist2 <= hi * hi + e2:
                maybe_foot = True
    if maybe_foot:
        return -1.0
    if sure_centre:
        return p_marg
    return -1.0 if maybe_centre else p_gross


@njit(cache=True)
def _score_exact(x, y, th, v1, b, aj, dt, la_dt, n_la, length, width, seg, row, row_s0, stop_s,
                 cos_aligned, comfort, max_decel, p_marg, p_gross, floor):
    """``p_n`` of a candidate: its next state and look-ahead states, computed as
    :func:`~aif_controller.model.belief.candidates` computes them."""
    l_r = 0.5 * length
    sinb = math.sin(b)
    xs = x + dt * v1 * math.cos(th + b)
    ys = y + dt * v1 * math.sin(th + b)
    ths = th + dt * v1 / l_r * sinb
    vs = v1
    score = 1.0
    for step in range(n_la + 1):
        if step > 0:
            if score <= floor:
                break
            vs = max(vs + la_dt * aj, 0.0)
            xn = xs + la_dt * vs * math.cos(ths + b)
            yn = ys + la_dt * vs * math.sin(ths + b)
            ths = ths + la_dt * vs / l_r * sinb
            xs, ys = xn, yn
        p = _lane_p(xs, ys, ths, seg, length, width, cos_aligned, p_marg, p_gross)
        if row.shape[0] > 0:
            p *= _row_p(xs, ys, vs, row, row_s0, stop_s, length, comfort, max_decel, p_marg,
                        p_gross)
        score = min(score, p)
    return score


@njit(cache=True)
def _score_fast(x, y, c, s, v1, b, aj, dt, la_dt, n_la, length, width, seg, cos_aligned,
                p_marg, p_gross, floor):
    """Lane-keeping ``p_n`` of a candidate from approximate states: the heading's cosine and
    sine by rotation with :func:`_sincos` instead of the C library, within ``POS_TOL`` and
    ``TRIG_TOL`` of the exact ones (the speeds exact). Returns -1 where that does not decide
    the value."""
    return _score_approx(x, y, c, s, v1, b, aj, dt, la_dt, n_la, length, width, seg, seg[:0],
                         seg[:0, 0], 0.0, cos_aligned, 0.0, 0.0, p_marg, p_gross, floor, False)


@njit(cache=True)
def _score_fast_row(x, y, c, s, v1, b, aj, dt, la_dt, n_la, length, width, seg, row, row_s0,
                    stop_s, cos_aligned, comfort, max_decel, p_marg, p_gross, floor):
    """:func:`_score_fast` with a stop line to respect: a state's lane-keeping value times its
    :func:`_row_decide`, as :func:`_score_exact` multiplies them."""
    return _score_approx(x, y, c, s, v1, b, aj, dt, la_dt, n_la, length, width, seg, row,
                         row_s0, stop_s, cos_aligned, comfort, max_decel, p_marg, p_gross, floor,
                         True)


@njit(cache=True, inline="always")
def _score_approx(x, y, c, s, v1, b, aj, dt, la_dt, n_la, length, width, seg, row, row_s0,
                  stop_s, cos_aligned, comfort, max_decel, p_marg, p_gross, floor, with_row):
    """The body of :func:`_score_fast` (``with_row`` False, compiled without the stop line)
    and :func:`_score_fast_row` (True)."""
    inv_lr = 2.0 / length
    sb, cb = _sincos(b)
    # (cm, sm): direction of motion, heading + beta; (c, s): heading
    cm = c * cb - s * sb
    sm = s * cb + c * sb
    vs = v1
    step_len = dt * v1
    xs = x + step_len * cm
    ys = y + step_len * sm
    score = 1.0
    undecided = False
    for step in range(n_la + 1):
        turn = step_len * inv_lr * sb
        if abs(turn) > 1.5:
            return -1.0
        st, ct = _sincos(turn)
        c, s = c * ct - s * st, s * ct + c * st
        cm, sm = cm * ct - sm * st, sm * ct + cm * st
        p = _lane_decide(xs, ys, c, s, seg, length, width, cos_aligned, p_marg, p_gross)
        if p >= 0 and with_row:
            r = _row_decide(xs, ys, vs, row, row_s0, stop_s, length, comfort, max_decel, p_marg,
                            p_gross)
            p = p * r if r >= 0 else -1.0
        if p < 0:
            undecided = True
        else:
            score = min(score, p)
            if score <= floor:
                return score
        if step < n_la:
            vs = max(vs + la_dt * aj, 0.0)
            step_len = la_dt * vs
            xs = xs + step_len * cm
            ys = ys + step_len * sm
    return -1.0 if undecided else score


SIXTH = 1.0 / 6.0
INV120 = 1.0 / 120.0


@njit(cache=True, inline="always")
def _slip_bound(d):
    """The slip angle ``f(d) = atan(tan(d) / 2)`` of a steering angle ``d`` without a library
    call: ``(b, eps)`` with ``|f(d) - b| <= eps``. From ``f'(d) = 4 / (5 + 3 cos 2d) = 1 +
    2 sum_n (-1/3)^n cos 2nd``, ``f(d) = d/2 + d^3/8 + g(d)`` with ``|g^(5)| <= 32 sum_n n^4
    3^-n = 480``, so ``|g(d)| <= 4 |d|^5``; 1e-15 more covers the rounding of ``b`` and the
    C library's own error (below an ulp of |f| <= 0.35)."""
    d2 = d * d
    return 0.5 * d + 0.125 * d * d2, 4.0 * d2 * d2 * abs(d) + 1e-15


@njit(cache=True, inline="always")
def _bound_step(h, aj, bj, sb, eb, eps, vs, e, de, phi, dphi, s_lo, s_hi, q, bad, length,
                width, ln, half, single, p_marg, p_gross):
    """One step of :func:`_lane_bounds` for one candidate: the state after it and its
    judgement folded into ``q`` (the lowest value so far) and ``bad`` (undecided). ``eps``:
    how far the slip angle ``bj`` may be from the exact one (0: exact)."""
    tol = POS_TOL
    trig = TRIG_TOL
    inv_lr = 2.0 / length
    vs = max(vs + h * aj, 0.0)
    step_len = h * vs
    mj = phi + bj
    m2 = mj * mj
    am = abs(mj)
    e = e + step_len * (mj - mj * m2 * SIXTH)
    de = de + step_len * (m2 * m2 * am * INV120 + (dphi + eps))
    mm = am + (dphi + eps)
    s_lo = s_lo + step_len * (1.0 - 0.5 * mm * mm)
    s_hi = s_hi + step_len
    phi = phi + step_len * inv_lr * sb
    dphi = dphi + step_len * inv_lr * eb + trig
    # the judged state: its projection on the segment not clamped, and aligned
    ok = (s_lo >= tol) & (s_hi <= ln - tol)
    p_hi = abs(phi) + dphi
    ok = ok & (p_hi <= 0.5)
    p_lo = max(abs(phi) - dphi, 0.0)
    e_hi = abs(e) + de
    e_lo = max(abs(e) - de, 0.0)
    # the distance's rounding: sqrt(e^2 +- 1e-14 r^2) is within 1e-7 r of e
    err = 1e-7 * (max(abs(s_lo), abs(s_hi)) + e_hi)
    d_hi = e_hi + err + tol
    d_lo = e_lo - err - tol
    shrink = 0.5 * (length + width) * trig  # rounding of the footprint's extent
    across_hi = 0.5 * length * p_hi + 0.5 * width + shrink
    across_lo = (0.5 * length * (p_lo - p_lo * p_lo * p_lo * SIXTH)
                 + 0.5 * width * (1.0 - 0.5 * p_hi * p_hi) - shrink)
    inside = d_hi + across_hi + tol <= half
    gross = single & (d_lo > half + tol)
    marg = single & (d_hi <= half - tol) & (d_lo + across_lo > half + tol)
    val = 1.0 if inside else (p_gross if gross else (p_marg if marg else -1.0))
    bad = bad | (not ok) | (val < 0.0)
    q = min(q, val)
    return vs, e, de, phi, dphi, s_lo, s_hi, q, bad


@njit(cache=True)
def _lane_bounds(s0, e0, phi0, v, a, b, dt, la_dt, n_la, length, width, ln, half, single,
                 p_marg, p_gross, q, steer=False):
    """Lane-keeping ``p_n`` (M,) into ``q`` of the ``M`` candidates with accelerations ``a``
    and slip angles ``b`` (M,) of one particle at arc length ``s0``, lateral offset ``e0`` (m)
    and heading ``phi0`` (rad) relative to a segment of length ``ln`` and half width ``half``,
    at speed ``v``, where their states prove it, else -1: 1 where the footprint of the next
    state and of every look-ahead state is inside that segment and aligned with it (as
    :func:`_lane_p` judges it: 1 as soon as one segment holds the footprint); and where
    ``single`` (no other segment is within reach of any state), ``p_gross`` or ``p_marg``
    where some state's centre is outside the segment or inside it with its footprint not.

    The steps of :func:`_score_exact` in the segment's frame: a step of length ``L`` in the
    direction ``phi + b`` moves ``e`` by ``L sin(phi + b)`` and ``s`` by ``L cos(phi + b)``
    (between ``L (1 - (phi + b)^2 / 2)`` and ``L``) and turns ``phi`` by ``2 L sin(b) /
    length``. ``sin x`` is replaced by ``x - x^3/6`` and its error (at most ``|x|^5/120``)
    carried along in ``de``, ``dphi`` (``sin`` is 1-Lipschitz), so that no library function is
    called and the loop over the candidates has no branch (it is vectorised); ``POS_TOL`` and
    ``TRIG_TOL`` cover the rounding of the states and of these bounds, and the distance's own
    rounding is bounded as in :func:`_lane_decide`. ``|phi| <= 0.5`` at a judged state keeps
    it aligned (``cos 0.5 > COS_ALIGNED``, checked by the caller); the footprint's half extent
    across the segment, ``0.5 length |sin phi| + 0.5 width |cos phi|``, is bounded with ``|x|
    - |x|^3/6 <= |sin x| <= |x|`` and ``1 - x^2/2 <= |cos x| <= 1``. NaN inputs give -1.
    Written for ``n_la`` 0 and 2
    (what :class:`~aif_controller.model.belief.Transition` passes) as straight code, so that the
    loop over the candidates keeps its states in registers; other ``n_la`` give -1.

    With ``steer``, ``b`` holds the candidates' steering angles ``d`` instead, and the slip
    angle ``atan(tan(d) / 2)`` is bounded without a library call (:func:`_slip_bound`)."""
    m = a.shape[0]
    if n_la != 0 and n_la != 2:
        q[:] = -1.0
        return
    for j in range(m):
        aj = a[j]
        if steer:
            bj, eps = _slip_bound(b[j])
        else:
            bj, eps = b[j], 0.0
        b2 = bj * bj
        sb = bj - bj * b2 * SIXTH
        eb = b2 * b2 * abs(bj) * INV120 + eps
        vs, e, de, phi, dphi, s_lo, s_hi, qj, bad = _bound_step(
            dt, aj, bj, sb, eb, eps, v, e0, POS_TOL, phi0, TRIG_TOL, s0, s0, 1.0, False, length,
            width, ln, half, single, p_marg, p_gross)
        if n_la == 2:
            vs, e, de, phi, dphi, s_lo, s_hi, qj, bad = _bound_step(
                la_dt, aj, bj, sb, eb, eps, vs, e, de, phi, dphi, s_lo, s_hi, qj, bad, length,
                width, ln, half, single, p_marg, p_gross)
            vs, e, de, phi, dphi, s_lo, s_hi, qj, bad = _bound_step(
                la_dt, aj, bj, sb, eb, eps, vs, e, de, phi, dphi, s_lo, s_hi, qj, bad, length,
                width, ln, half, single, p_marg, p_gross)
        q[j] = -1.0 if bad else qj


@njit(cache=True)
def _near_segments(p, seg, dt, la_dt, n_la, a_max):
    """The rows of ``seg`` that a judged state of this step can be within the half width of:
    every centre lies within the particles' box grown by the longest path a candidate can
    drive (accelerating at most at ``a_max``); the others cannot change any score."""
    t = dt + n_la * la_dt
    v_top = 0.0
    for i in range(p.shape[0]):
        v_top = max(v_top, p[i, 3])
    reach = t * (v_top + t * a_max)
    lo_x, lo_y, hi_x, hi_y = np.inf, np.inf, -np.inf, -np.inf
    for i in range(p.shape[0]):
        lo_x, hi_x = min(lo_x, p[i, 0]), max(hi_x, p[i, 0])
        lo_y, hi_y = min(lo_y, p[i, 1]), max(hi_y, p[i, 1])
    keep = np.zeros(seg.shape[0], dtype=np.bool_)
    for k in range(seg.shape[0]):
        g = reach + seg[k, 5] + 1.0
        ax, ay = seg[k, 0], seg[k, 1]
        bx, by = ax + seg[k, 4] * seg[k, 2], ay + seg[k, 4] * seg[k, 3]
        keep[k] = (max(ax, bx) >= lo_x - g and min(ax, bx) <= hi_x + g
                   and max(ay, by) >= lo_y - g and min(ay, by) <= hi_y + g)
    return seg[keep]


@njit(cache=True)
def _nearest_first(x, y, seg, out):
    """Copy the rows of ``seg`` (K, 6) into ``out`` with the one nearest (x, y) first; returns
    its index in ``seg``."""
    best, kb = np.inf, 0
    for k in range(seg.shape[0]):
        rx = x - seg[k, 0]
        ry = y - seg[k, 1]
        proj = min(max(rx * seg[k, 2] + ry * seg[k, 3], 0.0), seg[k, 4])
        ex = rx - proj * seg[k, 2]
        ey = ry - proj * seg[k, 3]
        d2 = ex * ex + ey * ey
        if d2 < best:
            best, kb = d2, k
    out[:] = seg
    out[0, :] = seg[kb]
    out[kb, :] = seg[0]
    return kb


@njit(cache=True, inline="always")
def _row_free(x, y, v, a, dt, la_dt, n_la, row, row_s0, stop_s, length, comfort, proj, free):
    """Which candidates of a particle at ``(x, y)`` with speed ``v`` and accelerations ``a``
    (M,) the stop line ``row`` leaves at 1 (:func:`_row_p`) in every judged state, into
    ``free`` (M,); returns how many. A state lies within the length of its path from the
    particle (the sum of its steps, whose speeds are exact), so its arc length along ``row``
    is at most the particle's projection on a segment plus that length, clipped to the segment
    (past the last segment's end, plus the extension); the gap is at least the line's distance
    from that, and the state at most at the candidate's highest speed. ``proj`` (K + 1,):
    scratch."""
    nk = row.shape[0]
    last = nk - 1
    for k in range(nk):
        proj[k] = (x - row[k, 0]) * row[k, 2] + (y - row[k, 1]) * row[k, 3]
    proj[nk] = (x - row[last, 5]) * row[last, 2] + (y - row[last, 6]) * row[last, 3]
    end = row_s0[last] + row[last, 4] - 1e-9
    rnd = 1e-9 * (1.0 + abs(stop_s)) + GAP_TOL
    count = 0
    for j in range(a.shape[0]):
        aj = a[j]
        vs = max(v + dt * aj, 0.0)
        path = dt * vs
        v_top = vs
        for _ in range(n_la):
            vs = max(vs + la_dt * aj, 0.0)
            path += la_dt * vs
            v_top = max(v_top, vs)
        path = path * (1.0 + 1e-12) + GAP_TOL
        s_max = -np.inf
        for k in range(nk):
            s_max = max(s_max, row_s0[k] + min(max(proj[k] + path, 0.0), row[k, 4]))
        if s_max >= end:
            s_max += max(proj[nk] + path, 0.0)
        gap = stop_s - (s_max + 0.5 * length) - rnd - 1e-9 * abs(s_max)
        ok = v_top < 0.5 and gap > -0.5
        if not ok and gap > 0.0:
            ok = v_top * v_top / (2.0 * max(gap, 1e-9)) * (1.0 + 1e-12) <= comfort
        free[j] = ok
        count += ok
    return count


@njit(cache=True)
def _scores(p, a, beta, dt, la_dt, n_la, length, width, seg, row, row_s0, stop_s, cos_aligned,
            comfort, max_decel, p_marg, p_gross, cap, a_max, d1=None):
    """Scores ``min(p_n, cap)`` (P, M) of every candidate. With the steering angles ``d1``
    (P, M), ``beta`` is filled here: the C library's slip angles (:func:`_slip1`) of the
    candidates whose states are computed, NaN for those that bounds decide (their slip angles
    bounded by :func:`_slip_bound`).

    Over 80 lines as one loop per particle: the bounds, the fast states and the exact
    fallback share the particle's frame and decide each candidate in turn.
    """
    n, m = a.shape
    score = np.empty((n, m))
    if d1 is not None:
        beta[:] = np.nan
    if not cap > p_gross:
        score[:] = cap
        return score
    floor = min(p_gross, p_marg, 1.0)
    if row.shape[0] > 0:
        floor *= floor  # the lowest product of the two norms
    seg = _near_segments(p, seg, dt, la_dt, n_la, a_max)
    # the bounds of _lane_bounds judge lane keeping alone (with a stop line, of the candidates
    # it leaves at 1), and take |phi| <= 0.5 as aligned
    lane_bounds = seg.shape[0] > 0 and math.cos(0.5) >= cos_aligned + TRIG_TOL
    has_row = row.shape[0] > 0
    free = np.ones(m, dtype=np.bool_)
    proj = np.empty(row.shape[0] + 1)
    own = seg.copy()
    near = seg.copy()
    qb = np.empty(m)
    t_la = dt + n_la * la_dt
    heading = np.empty(seg.shape[0])
    for k in range(seg.shape[0]):
        heading[k] = math.atan2(seg[k, 3], seg[k, 2])
    for i in range(n):
        x, y, th, v = p[i, 0], p[i, 1], p[i, 2], p[i, 3]
        bounds = lane_bounds
        if has_row:
            n_free = _row_free(x, y, v, a[i], dt, la_dt, n_la, row, row_s0, stop_s, length,
                               comfort, proj, free)
            bounds = bounds and n_free > 0
        # the heading's cosine and sine where a candidate's states are computed
        trig = not bounds or not abs(th) <= 1e5
        c = math.cos(th) if trig else 0.0
        s = math.sin(th) if trig else 0.0
        kb = 0
        if seg.shape[0] > 1:
            # the segment nearest the particle first: the one that usually decides (the order
            # of the segments does not change a score)
            kb = _nearest_first(x, y, seg, own)
        # every judged state lies within the path a candidate can drive (as in _near_segments)
        # of the particle: segments farther away cannot change a score, and the fast scores
        # read only the others (where junctions' lanes overlap, a few of hundreds)
        reach = t_la * (max(v, 0.0) + t_la * a_max) + 1.0
        n_near = 0
        for k in range(own.shape[0]):
            if k == 0 or _seg_dist(x, y, own, k) <= reach + own[k, 5]:
                near[n_near] = own[k]
                n_near += 1
        mine = near[:n_near]
        if bounds:
            single = n_near <= 1
            dx, dy = own[0, 2], own[0, 3]
            s0, _, e0, _, _ = lane_foot(x, y, own[0, 0], own[0, 1], dx, dy, own[0, 4])
            if trig:
                phi0 = math.atan2(s * dx - c * dy, c * dx + s * dy)
            else:
                # the heading relative to the segment's, within an ulp of |th| (far below
                # TRIG_TOL, which the bounds allow phi0) of the angle of (c, s) against it
                phi0 = _wrap(th - heading[kb])
            if d1 is not None:
                _lane_bounds(s0, e0, phi0, v, a[i], d1[i], dt, la_dt, n_la, length, width,
                             own[0, 4], own[0, 5], single, p_marg, p_gross, qb, True)
            else:
                _lane_bounds(s0, e0, phi0, v, a[i], beta[i], dt, la_dt, n_la, length, width,
                             own[0, 4], own[0, 5], single, p_marg, p_gross, qb)
        todo = m
        if bounds:
            # the decided ones first, in a loop without branches
            todo = 0
            if has_row:
                for j in range(m):
                    score[i, j] = min(qb[j], cap)
                    todo += (qb[j] < 0.0) | (not free[j])
            else:
                for j in range(m):
                    score[i, j] = min(qb[j], cap)
                    todo += qb[j] < 0.0
        if todo == 0:
            continue
        if not trig:
            c = math.cos(th)
            s = math.sin(th)
        for j in range(m):
            aj = a[i, j]
            if bounds and qb[j] >= 0.0 and free[j]:
                continue
            if d1 is not None:
                beta[i, j] = _slip1(d1[i, j])
            b = beta[i, j]
            v1 = max(v + dt * aj, 0.0)
            if has_row and not free[j]:
                q = _score_fast_row(x, y, c, s, v1, b, aj, dt, la_dt, n_la, length, width, mine,
                                    row, row_s0, stop_s, cos_aligned, comfort, max_decel, p_marg,
                                    p_gross, floor)
            else:
                q = _score_fast(x, y, c, s, v1, b, aj, dt, la_dt, n_la, length, width, mine,
                                cos_aligned, p_marg, p_gross, floor)
            if q < 0:
                q = _score_exact(x, y, th, v1, b, aj, dt, la_dt, n_la, length, width, seg, row,
                                 row_s0, stop_s, cos_aligned, comfort, max_decel, p_marg,
                                 p_gross, floor)
            score[i, j] = min(q, cap)
    return score
