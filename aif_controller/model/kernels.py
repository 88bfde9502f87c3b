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
C library's in both). ``tan``, ``arctan``, ``arcsin`` and ``arctan2`` are numpy's own versions
on some CPUs (those with AVX-512), which differ from the C library's in the last bit: the
model's numpy code takes the C library's from the ufuncs :func:`libm_tan`, :func:`libm_arctan`,
:func:`libm_arcsin`, :func:`libm_arctan2` and :func:`libm_slip` instead, so that it computes
the same numbers on every CPU. One call of :func:`predict` computes a whole prediction, :func:`candidates` a belief
update's candidates, :func:`rollout` the ego's rollout and :func:`route_following` a replan's
anchors (:func:`one_call`); :func:`predict` and :func:`candidates` draw numpy's numbers
themselves, from the state of its PCG64 generator (:func:`pcg64_state`, the ziggurat of
:func:`_normal`), the same numbers in the same order as numpy.

Work that cannot change a result is skipped:

- a candidate's states are not computed at all where bounds on them in the frame of the lane
  segment nearest its particle decide its lane-keeping score (:func:`_lane_bounds`: inside the
  lane, or, with no other segment within reach, its centre outside or its footprint across the
  edge), which they do for nearly every candidate of a vehicle on a straight lane;
- a candidate whose every judged state is provably inside a lane (the bounds in :func:`_score`)
  scores 1 for lane keeping without its states being computed; only the drawn candidate's state
  is computed;
- in :func:`predict`, the slip angles of the candidates whose scores the bounds decide are
  bounded from their steering angles (:func:`_slip_bound`) rather than computed: only the
  undecided and the drawn candidates need the C library's;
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
from llvmlite import ir
from numba import njit, vectorize
from numba.core import types
from numba.extending import intrinsic
try:  # numpy's ziggurat tables, as numba's own Generator support copies them (not public API)
    from numba.np.random import _constants as _zig
except ImportError:  # pragma: no cover - another numba: the numpy draws (pcg64_state is None)
    _zig = None

#: how far (m) a state computed by :func:`_score_fast` may be from the exact one, and its
#: heading's cosine and sine: far above their difference (below 1e-10 m and 1e-12 with
#: coordinates of tens of km), so that a comparison decided by more than this is decided the
#: same way by the exact state
POS_TOL = 1e-6
TRIG_TOL = 1e-9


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


@njit(cache=True, inline="always")
def _stop_gap(px, py, row, row_s0, stop_s, length):
    """The distance of the front of a state at ``(px, py)`` to the stop line, as
    :func:`norms.stop_gap` computes it (``row`` not empty)."""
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
    rx = px - row[k, 0]
    ry = py - row[k, 1]
    r2 = rx * rx + ry * ry
    proj = rx * row[k, 2] + ry * row[k, 3]
    t = min(max(proj, 0.0), row[k, 4])
    return r2, t, max(r2 - t * (2.0 * proj - t), 0.0)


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
    """``norms.compliance`` of one state: :func:`_lane_p`, and with a stop line to respect
    (``row`` not empty) its product with :func:`_row_p`."""
    p = _lane_p(px, py, theta, seg, length, width, cos_aligned, p_marg, p_gross)
    if row.shape[0] > 0:
        p *= _row_p(px, py, v, row, row_s0, stop_s, length, comfort, max_decel, p_marg, p_gross)
    return p


@njit(cache=True)
def _row_p(px, py, v, row, row_s0, stop_s, length, comfort, max_decel, p_marg, p_gross):
    """Right-of-way compliance of one state, as :func:`norms.right_of_way` computes it."""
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
        ax, ay, ln, half = seg[k, 0], seg[k, 1], seg[k, 4], seg[k, 5]
        rx = px - ax
        ry = py - ay
        proj = rx * dx + ry * dy
        t = min(max(proj, 0.0), ln)
        r2 = rx * rx + ry * ry
        dist2 = max(r2 - t * (2.0 * proj - t), 0.0)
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
    bounded by :func:`_slip_bound`)."""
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
        if bounds:
            # every judged state lies within the path a candidate can drive (as in
            # _near_segments) of the particle: segments farther away cannot change a score
            reach = t_la * (max(v, 0.0) + t_la * a_max) + 1.0
            single = True
            for k in range(1, own.shape[0]):
                single = single and _seg_dist(x, y, own, k) > reach + own[k, 5]
            rx, ry = x - own[0, 0], y - own[0, 1]
            dx, dy = own[0, 2], own[0, 3]
            s0, e0 = rx * dx + ry * dy, ry * dx - rx * dy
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
                q = _score_fast_row(x, y, c, s, v1, b, aj, dt, la_dt, n_la, length, width, own,
                                    row, row_s0, stop_s, cos_aligned, comfort, max_decel, p_marg,
                                    p_gross, floor)
            else:
                q = _score_fast(x, y, c, s, v1, b, aj, dt, la_dt, n_la, length, width, own,
                                cos_aligned, p_marg, p_gross, floor)
            if q < 0:
                q = _score_exact(x, y, th, v1, b, aj, dt, la_dt, n_la, length, width, seg, row,
                                 row_s0, stop_s, cos_aligned, comfort, max_decel, p_marg,
                                 p_gross, floor)
            score[i, j] = min(q, cap)
    return score


@njit(cache=True)
def draw_normals(rng, n, m, steps, uniforms):
    """The random numbers of ``steps`` norm-conditioned steps of ``n`` particles with ``m``
    candidates each, drawn from ``rng`` (a ``numpy.random.Generator``, whose stream numba's
    draws continue exactly as numpy's would) in the order in which the steps, one after the
    other, consume them: per step the normals of the accelerations (n, m), then those of the
    steering rates (n, m), each in row-major order, then, with ``uniforms``, the ``n`` uniforms
    that pick one candidate per particle. Drawn in one call for a whole prediction, they are
    the numbers that drawing them step by step gives. Returns ``z`` (steps, 2, n, m) and ``u``
    (steps, n), (steps, 0) without ``uniforms``."""
    z = np.empty((steps, 2, n, m))
    u = np.empty((steps, n if uniforms else 0))
    for k in range(steps):
        for c in range(2):
            for i in range(n):
                for j in range(m):
                    z[k, c, i, j] = rng.standard_normal()
        if uniforms:
            for i in range(n):
                u[k, i] = rng.random()
    return z, u


@njit(cache=True)
def controls(p, z, sigma_accel, sigma_steer_rate, steer_walk, accel_decay, steer_decay, dt, a_lim,
             w_lim, steer_lim):
    """The controls of the candidates of particles ``p`` (P, 7) from standard normals ``z``
    (2, P, M) (:func:`draw_normals`): ``a``, ``w`` (P, M) clipped to ``a_lim``, ``w_lim`` and
    the new steering angle ``d1`` (P, M) clipped to ``steer_lim``, as ``belief.candidates``
    computed them in numpy. Without ``steer_walk`` the steering rate is drawn around
    ``-(1 - steer_decay) delta / dt``, which takes the steering angle ``delta`` to
    ``steer_decay * delta`` (1: held)."""
    n, m = z.shape[1], z.shape[2]
    a = np.empty((n, m))
    w = np.empty((n, m))
    d1 = np.empty((n, m))
    for i in range(n):
        a0 = accel_decay * p[i, 5]
        for j in range(m):
            a[i, j] = min(max(a0 + sigma_accel * z[0, i, j], -a_lim), a_lim)
    for i in range(n):
        w0 = p[i, 6] if steer_walk else -(1.0 - steer_decay) * p[i, 4] / dt
        for j in range(m):
            wj = min(max(w0 + sigma_steer_rate * z[1, i, j], -w_lim), w_lim)
            w[i, j] = wj
            d1[i, j] = min(max(p[i, 4] + dt * wj, -steer_lim), steer_lim)
    return a, w, d1


@njit(cache=True)
def _next_state(p, i, a, w, d1, beta, k, dt, l_r, out):
    """The next state (7,) of candidate ``k`` of particle ``i``, as ``bicycle_step`` steps it."""
    b = beta[i, k]
    v1 = max(p[i, 3] + dt * a[i, k], 0.0)
    out[0] = p[i, 0] + dt * v1 * math.cos(p[i, 2] + b)
    out[1] = p[i, 1] + dt * v1 * math.sin(p[i, 2] + b)
    out[2] = p[i, 2] + dt * v1 / l_r * math.sin(b)
    out[3] = v1
    out[4] = d1[i, k]
    out[5] = a[i, k]
    out[6] = w[i, k]


@njit(cache=True)
def transition_step(p, a, w, d1, beta, u, dt, la_dt, n_la, length, width, seg, row, row_s0,
                    stop_s, cos_aligned, comfort, max_decel, p_marg, p_gross, cap, a_max,
                    lazy=False):
    """One norm-conditioned step of particles ``p`` (P, 7) → (P, 7).

    ``a``, ``w`` (P, M): the candidates' controls, clipped to the actuation limits; ``d1``,
    ``beta`` (P, M): their new steering angle and its slip angle; ``u`` (P,): the uniform
    draws (:func:`draw_normals`) that pick one candidate per particle (``numpy.cumsum`` order,
    as in ``belief._pick``); ``la_dt``, ``n_la``: step and number of look-ahead states; ``cap`` ≤
    ``p_gross``: every score is ``cap`` and no norm is judged; ``a_max``: the acceleration
    limit (m/s^2). With ``lazy``, ``beta`` (P, M) is filled here instead, with the C library's
    slip angles of the candidates whose states are computed (:func:`_scores`) and of the drawn
    ones, NaN for the others.
    """
    n, m = a.shape
    if lazy:
        score = _scores(p, a, beta, dt, la_dt, n_la, length, width, seg, row, row_s0, stop_s,
                        cos_aligned, comfort, max_decel, p_marg, p_gross, cap, a_max, d1)
    else:
        score = _scores(p, a, beta, dt, la_dt, n_la, length, width, seg, row, row_s0, stop_s,
                        cos_aligned, comfort, max_decel, p_marg, p_gross, cap, a_max)
    out = np.empty((n, 7))
    cum = np.empty(m)
    for i in range(n):
        # belief._pick: the first column whose cumulative score reaches u * total
        total = 0.0
        for j in range(m):
            total += score[i, j]
            cum[j] = total
        thr = u[i] * cum[m - 1]
        k = 0
        for j in range(m):
            if cum[j] < thr:
                k += 1
        k = min(k, m - 1)
        if lazy and math.isnan(beta[i, k]):
            beta[i, k] = _slip1(d1[i, k])
        _next_state(p, i, a, w, d1, beta, k, dt, 0.5 * length, out[i])
    return out


@njit(cache=True)
def predict_step(p, a, w, d1, beta, u, z, sigma_accel, sigma_steer_rate, steer_walk,
                 accel_decay, steer_decay, w_lim, steer_lim, dt, la_dt, n_la, length, width, seg, row, row_s0,
                 stop_s, cos_aligned, comfort, max_decel, p_marg, p_gross, cap, a_max):
    """One step of the predictions: :func:`transition_step`, then the controls ``a``, ``w``,
    ``d1`` (P', M) of the next step from its normals ``z`` (2, P', M) (:func:`controls`, with
    the acceleration limit ``a_max``; P' = 0 after the last step). One call per horizon step
    instead of two; arguments as theirs."""
    q = transition_step(p, a, w, d1, beta, u, dt, la_dt, n_la, length, width, seg, row, row_s0,
                        stop_s, cos_aligned, comfort, max_decel, p_marg, p_gross, cap, a_max)
    a2, w2, d2 = controls(q[: z.shape[1]], z, sigma_accel, sigma_steer_rate, steer_walk,
                          accel_decay, steer_decay, dt, a_max, w_lim, steer_lim)
    return q, a2, w2, d2


@njit(cache=True)
def candidate_step(p, a, w, d1, beta, dt, la_dt, n_la, length, width, seg, row, row_s0, stop_s,
                   cos_aligned, comfort, max_decel, p_marg, p_gross, cap, a_max):
    """Every candidate: ``states`` (P, M, 7) and ``score`` (P, M); arguments as
    :func:`transition_step`."""
    n, m = a.shape
    score = _scores(p, a, beta, dt, la_dt, n_la, length, width, seg, row, row_s0, stop_s,
                    cos_aligned, comfort, max_decel, p_marg, p_gross, cap, a_max)
    states = np.empty((n, m, 7))
    for i in range(n):
        for j in range(m):
            _next_state(p, i, a, w, d1, beta, j, dt, 0.5 * length, states[i, j])
    return states, score


# numpy's PCG64 (its 128-bit LCG and XSL-RR output) and the ziggurat of its standard_normal
# (numpy/random/src/distributions/distributions.c, with the tables of ziggurat_constants.h that
# numba's own Generator support copies), inline: numba's Generator calls numpy's bit generator
# through a function pointer for every number
if _zig is not None:
    _KI = _zig.ki_double.astype(np.uint64)
    _WI = _zig.wi_double.astype(np.float64)
    _FI = _zig.fi_double.astype(np.float64)
    _ZIG_R = float(_zig.ziggurat_nor_r)
    _ZIG_INV_R = float(_zig.ziggurat_nor_inv_r)
else:
    _KI = np.zeros(256, np.uint64)
    _WI = _FI = np.zeros(256)
    _ZIG_R = _ZIG_INV_R = 0.0
_U1 = np.uint64(1)
_U8 = np.uint64(8)
_U11 = np.uint64(11)
_U58 = np.uint64(58)
_U63 = np.uint64(63)
_U64 = np.uint64(64)
_U255 = np.uint64(0xFF)
_U52 = np.uint64(0x000FFFFFFFFFFFFF)
_TO_DOUBLE = 1.0 / 9007199254740992.0


_PCG_MUL = (0x2360ED051FC65DA4 << 64) | 0x4385DF649FCCF645


@intrinsic
def _lcg128(typingctx, hi, lo, inc_hi, inc_lo):
    """One step ``state * _PCG_MUL + inc`` (mod 2^128) of PCG64's LCG, on the state and the
    increment as their high and low uint64: the new state's ``(hi, lo)``, in 128-bit integer
    arithmetic (which numba has no type for)."""
    u64 = types.uint64
    sig = types.UniTuple(u64, 2)(u64, u64, u64, u64)

    def codegen(context, builder, signature, args):
        i64, i128 = ir.IntType(64), ir.IntType(128)
        shift = ir.Constant(i128, 64)

        def join(h, l):
            return builder.or_(builder.shl(builder.zext(h, i128), shift), builder.zext(l, i128))
        s = builder.add(builder.mul(join(args[0], args[1]), ir.Constant(i128, _PCG_MUL)),
                        join(args[2], args[3]))
        return context.make_tuple(builder, signature.return_type,
                                  [builder.trunc(builder.lshr(s, shift), i64),
                                   builder.trunc(s, i64)])
    return sig, codegen


@njit(cache=True, inline="always")
def _next_uint64(hi, lo, inc_hi, inc_lo):
    """numpy's ``pcg64_next64``: the next uint64 of the PCG64 state ``(hi, lo)`` with the
    increment ``(inc_hi, inc_lo)``, and the advanced state (kept in locals by the callers: in
    an array, every store of a draw would make the compiler reload it)."""
    hi, lo = _lcg128(hi, lo, inc_hi, inc_lo)
    x = hi ^ lo
    rot = hi >> _U58
    return (x >> rot) | (x << ((_U64 - rot) & _U63)), hi, lo


@njit(cache=True, inline="always")
def _next_double(hi, lo, inc_hi, inc_lo):
    """numpy's ``next_double`` of PCG64, a uniform in [0, 1) from the top 53 bits, and the
    advanced state."""
    r, hi, lo = _next_uint64(hi, lo, inc_hi, inc_lo)
    # below 2^53: converted exactly, and through int64, which the CPU converts in one step
    return np.float64(np.int64(r >> _U11)) * _TO_DOUBLE, hi, lo


@njit(cache=True, inline="always")
def _zig_fast(r):
    """The ziggurat's first try from the uint64 ``r``: ``(x, accepted, idx, rabs)``."""
    idx = np.intp(r & _U255)
    r = r >> _U8
    rabs = (r >> _U1) & _U52
    # rabs < 2^52: exact; the sign's factor instead of a branch (x * -1.0 is -x)
    x = np.float64(np.int64(rabs)) * _WI[idx] * (1.0 - 2.0 * np.float64(np.int64(r & _U1)))
    return x, rabs < _KI[idx], idx, rabs


@njit(cache=True)
def _normal_slow(hi, lo, inc_hi, inc_lo, idx, rabs, x):
    """The rare branches of numpy's ``random_standard_normal`` (the tail and the wedges) after
    a first try ``idx``, ``rabs``, ``x`` that was not accepted, and its further tries: the
    normal and the advanced state."""
    while True:
        if idx == 0:
            while True:
                u1, hi, lo = _next_double(hi, lo, inc_hi, inc_lo)
                u2, hi, lo = _next_double(hi, lo, inc_hi, inc_lo)
                xx = -_ZIG_INV_R * np.log1p(-u1)
                yy = -np.log1p(-u2)
                if yy + yy > xx * xx:
                    if (rabs >> _U8) & _U1:
                        return -(_ZIG_R + xx), hi, lo
                    return _ZIG_R + xx, hi, lo
        u1, hi, lo = _next_double(hi, lo, inc_hi, inc_lo)
        if (_FI[idx - 1] - _FI[idx]) * u1 + _FI[idx] < np.exp(-0.5 * x * x):
            return x, hi, lo
        r, hi, lo = _next_uint64(hi, lo, inc_hi, inc_lo)
        x, ok, idx, rabs = _zig_fast(r)
        if ok:
            return x, hi, lo


@njit(cache=True, inline="always")
def _normal(hi, lo, inc_hi, inc_lo):
    """numpy's ``random_standard_normal`` from the PCG64 state: the normal and the advanced
    state."""
    r, hi, lo = _next_uint64(hi, lo, inc_hi, inc_lo)
    x, ok, idx, rabs = _zig_fast(r)
    if ok:
        return x, hi, lo
    return _normal_slow(hi, lo, inc_hi, inc_lo, idx, rabs, x)


@njit(cache=True)
def draw_pcg64(st, n, m, steps, uniforms):
    """:func:`draw_normals` from the PCG64 state ``st`` (uint64 (4,), :func:`pcg64_state`),
    which it advances as numpy's generator would advance."""
    z = np.empty((steps, 2, n, m))
    u = np.empty((steps, n if uniforms else 0))
    for k in range(steps):
        _draw(st, z[k], u[k])
    return z, u


def pcg64_state(rng: np.random.Generator):
    """The state of ``rng``'s bit generator as the uint64 (4,) of the compiled draws, or None
    where it is not a PCG64 (or numba lacks numpy's ziggurat tables)."""
    bg = rng.bit_generator
    if type(bg) is not np.random.PCG64 or _zig is None:
        return None
    s = bg.state["state"]
    m = (1 << 64) - 1
    return np.array([s["state"] >> 64, s["state"] & m, s["inc"] >> 64, s["inc"] & m],
                    dtype=np.uint64)


def set_pcg64_state(rng: np.random.Generator, st) -> None:
    """Move ``rng`` on to the state ``st`` that compiled draws advanced (:func:`pcg64_state`)."""
    state = rng.bit_generator.state
    state["state"]["state"] = (int(st[0]) << 64) | int(st[1])
    rng.bit_generator.state = state


@njit(cache=True, inline="always")
def _slip1(d):
    """The slip angle ``atan(tan(d) / 2)`` of a steering angle ``d`` with the C library's
    ``tan`` and ``atan`` (:func:`libm_slip` for numpy code)."""
    return math.atan(math.tan(d) * 0.5)


@njit(cache=True, inline="always")
def _slip(d1, beta):
    """The slip angles ``beta = atan(tan(d1) / 2)`` (P, M) of steering angles ``d1`` into
    ``beta``, with the C library's ``tan`` and ``atan``: ``belief._slip``."""
    n, m = d1.shape
    for i in range(n):
        for j in range(m):
            beta[i, j] = _slip1(d1[i, j])


@njit(cache=True, inline="always")
def _norm_action(p, a, row, row_s0, stop_s, length, a_max):
    """``belief.norm_action``: where the front of particle ``i`` of ``p`` (P, 7) is before
    the stop line (``row`` not empty), its first candidate's acceleration ``a[i, 0]`` is the
    constant deceleration that stops it there, at most ``a_max``."""
    for i in range(p.shape[0]):
        gap = _stop_gap(p[i, 0], p[i, 1], row, row_s0, stop_s, length)
        if gap > 0:
            v = max(p[i, 3], 0.0)
            a[i, 0] = max(-(v * v) / (2.0 * gap), -a_max)


@njit(cache=True, inline="always")
def _draw(st, z, u):
    """Standard normals into ``z`` (2, P, M) and, where ``u`` is not empty, uniforms into ``u``
    (P,) from the PCG64 state ``st`` (:func:`pcg64_state`), in the order of one step of
    :func:`draw_normals`."""
    hi, lo, inc_hi, inc_lo = st[0], st[1], st[2], st[3]
    for c in range(2):
        for i in range(z.shape[1]):
            for j in range(z.shape[2]):
                z[c, i, j], hi, lo = _normal(hi, lo, inc_hi, inc_lo)
    for i in range(u.shape[0]):
        u[i], hi, lo = _next_double(hi, lo, inc_hi, inc_lo)
    st[0] = hi
    st[1] = lo


@njit(cache=True)
def predict(p, st, horizon, m, sigma_accel, sigma_steer_rate, steer_walk, accel_decay,
            steer_decay, w_lim, steer_lim, dt, la_dt, n_la, length, width, seg, row, row_s0,
            stop_s, cos_aligned, comfort, max_decel, p_marg, p_gross, cap, a_max):
    """The predictions (P, H) of ``horizon`` norm-conditioned steps of particles ``p`` (P, 7)
    with ``m`` candidates each, in one call: what ``belief.predict`` computes with
    :func:`draw_normals`, :func:`controls`, ``belief.norm_action``, ``belief._slip`` and
    :func:`predict_step` (arguments as theirs), drawing each step's numbers from the PCG64 state ``st`` (:func:`pcg64_state`) when
    the step needs them (the same numbers in the same order)."""
    n = p.shape[0]
    out = np.empty((n, horizon, 7))
    if horizon == 0:
        return out
    z = np.empty((2, n, m))
    u = np.empty(n)
    beta = np.empty((n, m))
    act = row.shape[0] > 0 and cap > p_gross
    _draw(st, z, u)
    a, w, d1 = controls(p, z, sigma_accel, sigma_steer_rate, steer_walk, accel_decay,
                        steer_decay, dt, a_max, w_lim, steer_lim)
    if act:
        _norm_action(p, a, row, row_s0, stop_s, length, a_max)
    for k in range(horizon):
        # the slip angles of the candidates whose states are computed alone
        q = transition_step(p, a, w, d1, beta, u, dt, la_dt, n_la, length, width, seg, row,
                            row_s0, stop_s, cos_aligned, comfort, max_decel, p_marg, p_gross,
                            cap, a_max, True)
        out[:, k] = q
        p = q
        if k + 1 < horizon:
            _draw(st, z, u)
            a, w, d1 = controls(p, z, sigma_accel, sigma_steer_rate, steer_walk, accel_decay,
                                steer_decay, dt, a_max, w_lim, steer_lim)
            if act:
                _norm_action(p, a, row, row_s0, stop_s, length, a_max)
    return out


@njit(cache=True)
def candidates(p, st, m, sigma_accel, sigma_steer_rate, steer_walk, accel_decay, steer_decay,
               w_lim, steer_lim, dt, la_dt, n_la, length, width, seg, row, row_s0, stop_s,
               cos_aligned, comfort, max_decel, p_marg, p_gross, cap, a_max):
    """``belief.candidates`` in one call (its draws, controls, the norm's action, the slip
    angles of the C library as in :func:`predict`, and :func:`candidate_step`): ``states``
    (P, M, 7) and ``score`` (P, M)."""
    n = p.shape[0]
    z = np.empty((2, n, m))
    _draw(st, z, z[0, 0, :0])
    a, w, d1 = controls(p, z, sigma_accel, sigma_steer_rate, steer_walk, accel_decay,
                        steer_decay, dt, a_max, w_lim, steer_lim)
    if row.shape[0] > 0 and cap > p_gross:
        _norm_action(p, a, row, row_s0, stop_s, length, a_max)
    beta = np.empty((n, m))
    _slip(d1, beta)
    return candidate_step(p, a, w, d1, beta, dt, la_dt, n_la, length, width, seg, row, row_s0,
                          stop_s, cos_aligned, comfort, max_decel, p_marg, p_gross, cap, a_max)


#: whether a whole prediction, belief update, ego rollout and a replan's anchors are each one
#: compiled call (:func:`predict`, :func:`candidates`, :func:`rollout`, :func:`route_following`)
#: rather than compiled steps around numpy code (the tests set it False to compare the two)
ONE_CALL = True


def one_call() -> bool:
    """:data:`ONE_CALL`: the two ways compute the same numbers to the last bit, as the numpy
    code between the steps takes ``tan``, ``arctan``, ``arcsin`` and ``arctan2`` from
    :func:`libm_tan`, :func:`libm_arctan`, :func:`libm_arcsin`, :func:`libm_arctan2` and
    :func:`libm_slip`."""
    return ONE_CALL


@vectorize(["float64(float64)"], cache=True)
def libm_tan(x):
    """``tan`` of the C library, as the kernels call it, for numpy code: numpy's own ``tan``
    is a vectorised one of its own on CPUs with AVX-512, which differs in the last bit."""
    return math.tan(x)


@vectorize(["float64(float64)"], cache=True)
def libm_arctan(x):
    """``atan`` of the C library (:func:`libm_tan`)."""
    return math.atan(x)


@vectorize(["float64(float64)"], cache=True)
def libm_arcsin(x):
    """``asin`` of the C library (:func:`libm_tan`)."""
    return math.asin(x)


@vectorize(["float32(float32, float32)", "float64(float64, float64)"], cache=True)
def libm_arctan2(y, x):
    """``atan2`` of the C library in single and double precision (:func:`libm_tan`); numpy's
    own differs from it in the last bit on some CPUs."""
    return math.atan2(y, x)


@vectorize(["float64(float64)"], cache=True)
def libm_slip(d):
    """The slip angle ``atan(tan(d) / 2)`` of a steering angle ``d``, as :func:`_slip1`
    computes it (:func:`libm_tan`)."""
    return _slip1(d)


@njit(cache=True)
def collision_step(ego, e_len, e_wid, traj, length, width, weights, before, g_c, sev_speed,
                   sev_min, g, trig):
    """The collision part of ``g_prag`` of one other vehicle, added to ``g`` (M, h); returns
    the hit mask (M, P). As :func:`~aif_controller.model.planner.collision_terms` computes it,
    with the separating-axis test of :func:`~aif_controller.model.geometry.obb_overlap`.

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
    one = before.shape[0] == 1
    # beyond this across the ego's heading, the second axis separates the boxes: across its
    # axis the other's half extent is at most its circumradius (with the rounding's margin)
    side = hwa + rb * (1.0 + 1e-9) + 1e-9
    for mi in range(m):
        bi = 0 if one else mi
        for i in range(n):
            seen[i] = False
        for k in range(h):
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
                if not seen[i] and not before[bi, i]:
                    ve = ego[mi, k, 3]
                    vp = traj[i, k, 3]
                    dv = math.hypot(ve * ca - vp * cb, ve * sa - vp * sb)
                    sev = max(dv / sev_speed, sev_min)
                    g[mi, k] += g_c * sev * weights[i]
                seen[i] = True
        for i in range(n):
            hits[mi, i] = seen[i] or before[bi, i]
    return hits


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
def rollout_speed_steer(s0, a, w, dt, steer, l_r, a_grip):
    """Speeds and steering angles (N, H) of :func:`~aif_controller.model.kinematics.rollout`
    from start states ``s0`` (N, 5) under clipped controls ``a``, ``w`` (N, H), the angles
    within the grip ``a_grip`` (:func:`grip_steer`): they do not depend on the position, so the
    slip angles of every step can be computed in one numpy call between this kernel and
    :func:`rollout_positions`."""
    n, h = a.shape
    v = np.empty((n, h))
    d = np.empty((n, h))
    for i in range(n):
        vi, di = s0[i, 3], s0[i, 4]
        for k in range(h):
            vi = max(vi + dt * a[i, k], 0.0)
            di = grip_steer(min(max(di + dt * w[i, k], -steer), steer), vi, l_r, a_grip)[0]
            v[i, k] = vi
            d[i, k] = di
    return v, d


@njit(cache=True)
def rollout_positions(s0, v, d, beta, dt, l_r):
    """States (N, H, 5) of the rollout from ``s0`` (N, 5), its speeds, steering angles and slip
    angles (N, H), stepped as :func:`~aif_controller.model.kinematics.bicycle_step` steps."""
    n, h = v.shape
    out = np.empty((n, h, 5))
    for i in range(n):
        x, y, th = s0[i, 0], s0[i, 1], s0[i, 2]
        for k in range(h):
            b = beta[i, k]
            x1 = x + dt * v[i, k] * math.cos(th + b)
            y1 = y + dt * v[i, k] * math.sin(th + b)
            th = th + dt * v[i, k] / l_r * math.sin(b)
            x, y = x1, y1
            out[i, k, 0] = x
            out[i, k, 1] = y
            out[i, k, 2] = th
            out[i, k, 3] = v[i, k]
            out[i, k, 4] = d[i, k]
    return out


@njit(cache=True)
def rollout(s0, accel, steer_rate, dt, a_lim, w_lim, steer, l_r, a_grip):
    """States (N, H, 5) of :func:`~aif_controller.model.kinematics.rollout` from ``s0``
    (N, 5) under the controls ``accel``, ``steer_rate`` (N, H) (clipped here to ``a_lim``,
    ``w_lim``, the steering angle to the grip ``a_grip``) in one call: :func:`rollout_speed_steer`
    and :func:`rollout_positions` with the C library's slip angles in between
    (:func:`libm_slip`)."""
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
def _seg_dist(px, py, seg, k):
    """Distance of (px, py) to segment row ``k`` of ``seg``, as ``Road.frame`` computes it."""
    rx = px - seg[k, 0]
    ry = py - seg[k, 1]
    proj = rx * seg[k, 2] + ry * seg[k, 3]
    t = min(max(proj, 0.0), seg[k, 4])
    return math.sqrt(max(rx * rx + ry * ry - t * (2.0 * proj - t), 0.0))


@njit(cache=True)
def on_lanes(points, seg):
    """(N,) True where a point of ``points`` (N, >= 2) is within the half width of a segment of
    ``seg`` (K, 6). The segment that held the point before is tried first (the points of a
    trajectory follow each other; which segment holds a point does not change the answer)."""
    n = points.shape[0]
    k_n = seg.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    last = 0
    for i in range(n):
        if k_n > 0 and _seg_dist(points[i, 0], points[i, 1], seg, last) <= seg[last, 5]:
            out[i] = True
            continue
        for k in range(k_n):
            if k != last and _seg_dist(points[i, 0], points[i, 1], seg, k) <= seg[k, 5]:
                out[i] = True
                last = k
                break
    return out


@njit(cache=True)
def points_box(points):
    """The box ``lo``, ``hi`` (2,) of ``points`` (N >= 1, >= 2): their least and largest
    coordinates (a NaN point leaves its NaN in the box or not)."""
    lo = np.empty(2)
    hi = np.empty(2)
    for c in range(2):
        a = b = points[0, c]
        for i in range(1, points.shape[0]):
            x = points[i, c]
            a = min(a, x)
            b = max(b, x)
        lo[c], hi[c] = a, b
    return lo, hi


@njit(cache=True, inline="always")
def _nearest_in(pts, dirs, lo, hi, x, y, c, s, cos_aligned, best, jb):
    """The search of :func:`nearest_aligned` (and of :func:`nearest_blocks`, block by block)
    over the samples ``lo`` to ``hi``, from the best so far ``(best, jb)`` and its squared
    distance (``jb`` -1: none yet): the least squared distance wins, and of equal ones the
    lowest index (which, searching in index order from none, is the first)."""
    for j in range(lo, hi):
        if dirs[j, 0] * c + dirs[j, 1] * s >= cos_aligned:
            rx = x - pts[j, 0]
            ry = y - pts[j, 1]
            d2 = rx * rx + ry * ry
            if d2 < best or jb < 0 or (d2 == best and j < jb):
                best, jb = d2, j
    return best, jb


@njit(cache=True)
def nearest_aligned(pts, dirs, x, y, c, s, cos_aligned):
    """Index of the point of ``pts`` (N, 2) nearest (x, y) among those whose direction
    ``dirs`` (N, 2) is within the alignment of the heading (c, s) = (cos, sin), or -1: the
    reference point of ``planner.route_following`` (ties: the first)."""
    return _nearest_in(pts, dirs, 0, pts.shape[0], x, y, c, s, cos_aligned, np.inf, -1)[1]


#: the rounding of the safety term's single-precision arithmetic is bounded by this factor
#: (about 800 times float32's unit roundoff) times the magnitudes it works with: the margin of
#: :func:`safety_path`'s tests that skip a pair
SAFETY_TOL = 1e-4


#: particles per group of :func:`safety_path`'s culling
SAFETY_GROUP = 8


@njit(cache=True)
def _axes(pts):
    """Per step of ``pts`` (H, P, 2) the unit vector ``(ux, uy)`` (H,) of the principal axis of
    its particles' positions (their covariance's, ``(1, 0)`` for a round or empty cloud): the
    frame of :func:`_groups`' boxes, along which a vehicle's particles spread."""
    h, n = pts.shape[0], pts.shape[1]
    ux = np.ones(h)
    uy = np.zeros(h)
    for k in range(h):
        mx = my = 0.0
        for j in range(n):
            mx += np.float64(pts[k, j, 0])
            my += np.float64(pts[k, j, 1])
        if n > 0:
            mx /= n
            my /= n
        sxx = syy = sxy = 0.0
        for j in range(n):
            dx = np.float64(pts[k, j, 0]) - mx
            dy = np.float64(pts[k, j, 1]) - my
            sxx += dx * dx
            syy += dy * dy
            sxy += dx * dy
        phi = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
        if phi == phi:  # NaN positions: any axis bounds nothing
            ux[k], uy[k] = math.cos(phi), math.sin(phi)
    return ux, uy


#: columns of a group's row of :func:`particle_groups` (the whole step's too): the centre and
#: radius of its circle, the longest stopping distance of a member, its box's centre and half
#: extents along and across the step's axis; the step's rows end with that axis
GRP_X, GRP_Y, GRP_RAD, GRP_REACH, GRP_BX, GRP_BY, GRP_E1, GRP_E2, STEP_UX, STEP_UY = range(10)


@njit(cache=True)
def _groups(pts, o_speed, a_min, size, ux, uy):
    """The particles of each step (``pts`` (H, P, 2)) in groups of ``size`` neighbours along
    the step's axis ``(ux, uy)`` (H,) (:func:`_axes`; one group in index order where
    ``size >= P``): ``members`` (H, P), the particle indices group by group, and per step and
    group its row ``grp`` (H, G, 8) (columns ``GRP_*``): the centre and radius of a circle
    holding every member (in double precision from the single-precision positions), the
    longest stopping distance of a member, ``v^2 / (2 a_min)``, and the centre and half
    extents of a box in the step's frame holding every member (infinite where a member's
    position is not finite). What :func:`safety_path` culls with; they depend on the particles
    alone, so a policy search computes them once per vehicle."""
    h, n = pts.shape[0], pts.shape[1]
    ng = (n + size - 1) // size
    members = np.empty((h, n), dtype=np.int64)
    grp = np.zeros((h, ng, 8))
    key = np.empty(n)
    for k in range(h):
        cx, cy = ux[k], uy[k]
        if ng > 1:
            for j in range(n):
                key[j] = cx * np.float64(pts[k, j, 0]) + cy * np.float64(pts[k, j, 1])
            members[k] = np.argsort(key, kind="mergesort")
        else:
            members[k] = np.arange(n)
        for g in range(ng):
            lx, hx, ly, hy = np.inf, -np.inf, np.inf, -np.inf
            l1, h1, l2, h2 = np.inf, -np.inf, np.inf, -np.inf
            top = 0.0
            bad = False
            for q in range(g * size, min((g + 1) * size, n)):
                j = members[k, q]
                px, py = np.float64(pts[k, j, 0]), np.float64(pts[k, j, 1])
                lx, hx, ly, hy = min(lx, px), max(hx, px), min(ly, py), max(hy, py)
                t1 = cx * px + cy * py
                t2 = -cy * px + cx * py
                l1, h1, l2, h2 = min(l1, t1), max(h1, t1), min(l2, t2), max(h2, t2)
                bad = bad or not (abs(px) < np.inf and abs(py) < np.inf)
                v = np.float64(o_speed[k, j])
                top = max(top, v * v / (2.0 * a_min))
            row = grp[k, g]
            row[GRP_X], row[GRP_Y] = 0.5 * (lx + hx), 0.5 * (ly + hy)
            row[GRP_RAD] = 0.5 * math.hypot(hx - lx, hy - ly) * (1.0 + 1e-12) + 1e-9
            row[GRP_REACH] = top
            c1, c2 = 0.5 * (l1 + h1), 0.5 * (l2 + h2)
            row[GRP_BX], row[GRP_BY] = cx * c1 - cy * c2, cy * c1 + cx * c2
            # the projections and the centre's rotation back are rounded (1e-16 of the
            # coordinates): covered many times over by the relative and absolute growth
            row[GRP_E1] = np.inf if bad else 0.5 * (h1 - l1) * (1.0 + 1e-12) + 1e-9 * (
                1.0 + abs(c1))
            row[GRP_E2] = np.inf if bad else 0.5 * (h2 - l2) * (1.0 + 1e-12) + 1e-9 * (
                1.0 + abs(c2))
    return members, grp


@njit(cache=True)
def particle_groups(pts, o_speed, a_min, size):
    """``size``, the ``members`` (H, P) and rows ``grp`` (H, G, 8) of :func:`_groups` of
    ``size``, and the row of the whole step as one group with the step's axis (:func:`_axes`),
    ``step`` (H, 10) (columns ``GRP_*``, ``STEP_UX``, ``STEP_UY``)."""
    ux, uy = _axes(pts)
    members, grp = _groups(pts, o_speed, a_min, size, ux, uy)
    whole = _groups(pts, o_speed, a_min, max(pts.shape[1], 1), ux, uy)[1]
    step = np.empty((pts.shape[0], 10))
    step[:, :8] = whole[:, 0]
    step[:, STEP_UX] = ux
    step[:, STEP_UY] = uy
    return size, members, grp, step


@njit(cache=True, inline="always")
def _box_near(bx, by, e1, e2, greach, ux, uy, ax, ay, c, sn, lateral, hl, ego_stop, min_gap,
              contact_only, tol):
    """False where no particle in the box of centre ``(bx, by)`` and half extents ``e1``
    along ``(ux, uy)``, ``e2`` across it can make a pair of :func:`safety_path` with the ego
    state at ``(ax, ay)`` on a straight path (curvature 0) of heading ``(c, sn)``: there a
    pair's ``d`` and ``s`` are its single-precision lateral and longitudinal offsets, linear in
    the particle's position, so their ranges over the box are exact. Every member is beside
    the path (``|d| > lateral``), behind the ego (``s < -half_len``), or far enough ahead that
    :func:`_beyond_gap` skips it (with ``greach`` the longest stopping distance of a member;
    with ``contact_only``, ``s > half_len``), each with the margin of ``SAFETY_TOL`` (``tol``)
    times the distances, far above single precision's rounding."""
    dx = bx - ax
    dy = by - ay
    xc = c * dx + sn * dy
    yc = -sn * dx + c * dy
    ex = e1 * abs(c * ux + sn * uy) + e2 * abs(sn * ux - c * uy)
    ey = e1 * abs(c * uy - sn * ux) + e2 * abs(c * ux + sn * uy)
    marg = 2.0 * tol * (1.0 + abs(dx) + abs(dy) + 2.0 * (e1 + e2))
    if abs(yc) - ey > lateral + marg:
        return False
    if xc + ex < -hl - marg:
        return False
    lo = xc - ex
    if contact_only:
        return not lo > hl + marg
    # s >= lo > 0 and v_o^2 / (2 a_min) <= greach for every member: _beyond_gap's bound at
    # least lo (1 - tol) - half_len - ego_stop - greach, its threshold at most
    # min_gap + tol (1 + ego_stop + greach + half_len) plus tol s
    return not (lo * (1.0 - tol) - hl - ego_stop - greach - min_gap
                - tol * (1.0 + ego_stop + greach + hl) > marg)


@njit(cache=True, inline="always")
def _group_near(gx, gy, grad, greach, ax, ay, c, sn, kappa, lateral, far, ego_stop, tol):
    """False where no particle within ``grad`` of ``(gx, gy)`` can make a pair of
    :func:`safety_path` with the ego state at ``(ax, ay)`` on the path of heading ``(c, sn)`` and
    curvature ``kappa``: its centre is farther from the path's circle than ``lateral + grad``,
    or farther from the ego than ``far + grad + greach`` (``far``: ``min_gap``, the ego's
    stopping distance, ``lateral`` and three half lengths), each with the margin of
    ``SAFETY_TOL``."""
    dx = gx - ax
    dy = gy - ay
    r = abs(dx) + abs(dy) + 2.0 * grad  # >= the distance of every member
    ak = abs(kappa)
    marg = 2.0 * tol * (1.0 + r + ak * r * r)
    reach = far + grad + greach + marg + tol * (ego_stop + greach)
    if dx * dx + dy * dy > reach * reach:
        return False
    x = c * dx + sn * dy
    y = -sn * dx + c * dy
    if kappa == 0.0:
        d = y
    else:
        u = 1.0 - kappa * y
        d = (2.0 * y - kappa * (x * x + y * y)) / (1.0 + math.sqrt(u * u + kappa * kappa * x * x))
    return abs(d) <= lateral + grad + marg


@njit(cache=True)
def _grow(a, size):
    """``a`` (N,) copied into a new array of ``size`` >= N elements."""
    out = np.empty(size, dtype=a.dtype)
    out[: a.shape[0]] = a
    return out


@njit(cache=True, inline="always")
def _row_candidates(gsize, members, grp, step, k, ax, ay, cc, ss, kk, ego_stop, half_len,
                    half_wid, lateral, min_gap, contact_only, cand, flag):
    """The particles of step ``k`` that :func:`_group_near` (:func:`_box_near` on a straight
    path) does not cull for the ego state at ``(ax, ay)`` on the path of heading ``(cc, ss)``
    and curvature ``kk`` (float32) with the stopping distance ``ego_stop`` (each group of
    :func:`particle_groups`; the whole step is the caller's, :func:`_step_culled`), written to
    ``cand`` in index order (``flag``: False for every particle, as it is left); their number.
    :func:`safety_path`'s culling."""
    n = members.shape[1]
    ng = grp.shape[1]
    tol = SAFETY_TOL
    hl = np.float64(half_len)
    lat64 = np.float64(lateral)
    axd, ayd = np.float64(ax), np.float64(ay)
    cd, sd, kd = np.float64(cc), np.float64(ss), np.float64(kk)
    if contact_only:
        far, stop, grow = hl + np.float64(half_wid), 0.0, 0.0
    else:
        far, stop, grow = min_gap + ego_stop + lat64 + 3.0 * hl, ego_stop, 1.0
    line = kk == np.float32(0.0)  # a straight path: the boxes bound d and s exactly
    ux, uy = step[k, STEP_UX], step[k, STEP_UY]
    # (the rows' values indexed one by one: a row's view of the array would cost its
    # reference count on every ego state)
    nc = 0
    if ng > 1:
        if line:
            for g in range(ng):
                if _box_near(grp[k, g, GRP_BX], grp[k, g, GRP_BY], grp[k, g, GRP_E1],
                             grp[k, g, GRP_E2], grp[k, g, GRP_REACH], ux, uy, axd, ayd, cd, sd,
                             lat64, hl, ego_stop, min_gap, contact_only, tol):
                    for q in range(g * gsize, min((g + 1) * gsize, n)):
                        flag[members[k, q]] = True
        else:
            for g in range(ng):
                if _group_near(grp[k, g, GRP_X], grp[k, g, GRP_Y], grp[k, g, GRP_RAD],
                               grow * grp[k, g, GRP_REACH], axd, ayd, cd, sd, kd, lat64, far,
                               stop, tol):
                    for q in range(g * gsize, min((g + 1) * gsize, n)):
                        flag[members[k, q]] = True
        for j in range(n):  # in index order
            if flag[j]:
                flag[j] = False
                cand[nc] = j
                nc += 1
    else:
        for j in range(n):
            cand[j] = j
        nc = n
    return nc


@njit(cache=True, inline="always")
def _step_culled(step, k, ax, ay, cc, ss, kk, ego_stop, half_len, half_wid, lateral, min_gap,
                 contact_only):
    """True where step ``k``'s particles as one group (``step`` of :func:`particle_groups`)
    are out of reach of the ego state at ``(ax, ay)`` on the path of heading ``(cc, ss)`` and
    curvature ``kk`` (float32) with the stopping distance ``ego_stop``: their box on a
    straight path (:func:`_box_near`), their circle otherwise (:func:`_group_near`); then
    :func:`_row_candidates` would find none. Tested before a row's culling, apart, as most
    ego states end here: inside it, among the groups' tests, it cost three times as much."""
    hl = np.float64(half_len)
    lat64 = np.float64(lateral)
    if contact_only:
        far, stop, grow = hl + np.float64(half_wid), 0.0, 0.0
    else:
        far, stop, grow = min_gap + ego_stop + lat64 + 3.0 * hl, ego_stop, 1.0
    if kk == np.float32(0.0):
        return not _box_near(step[k, GRP_BX], step[k, GRP_BY], step[k, GRP_E1], step[k, GRP_E2],
                             step[k, GRP_REACH], step[k, STEP_UX], step[k, STEP_UY],
                             np.float64(ax), np.float64(ay), np.float64(cc), np.float64(ss),
                             lat64, hl, ego_stop, min_gap, contact_only, SAFETY_TOL)
    return not _group_near(step[k, GRP_X], step[k, GRP_Y], step[k, GRP_RAD],
                           grow * step[k, GRP_REACH], np.float64(ax), np.float64(ay),
                           np.float64(cc), np.float64(ss), np.float64(kk), lat64, far, stop,
                           SAFETY_TOL)


@njit(cache=True, inline="always")
def _pair_path(pts, k, j, ax, ay, cc, ss, kk, st, lateral, neg_half_len):
    """Whether particle ``j`` of step ``k`` is in the path of the ego state at ``(ax, ay)``
    (``valid``, ``|d| <= lateral``, ``s >= -half_len``), and its ``s``, ``d`` and the path's
    turn ``ang`` there: :func:`~aif_controller.model.planner.path_frame` in single precision,
    operation for operation (float32 throughout), but on a straight line (``st`` and ``kk``
    0), where its ``u`` is 1 and its ``d`` is ``yf``."""
    one = np.float32(1.0)
    two = np.float32(2.0)
    zero = np.float32(0.0)
    dxf = pts[k, j, 0] - ax
    dyf = pts[k, j, 1] - ay
    xf = cc * dxf + ss * dyf
    yf = -ss * dxf + cc * dyf
    if st and kk == zero:
        # a straight line: where xf^2 + yf^2 is finite, u is 1 and d is (2 yf - 0) / 2 = yf
        # exactly (its sign of zero aside), so the hypot and the division are skipped; elsewhere
        # kk (xf^2 + yf^2) is NaN, and so is d below
        if not (abs(yf) <= lateral and xf >= neg_half_len and xf * xf + yf * yf < np.inf):
            return False, zero, zero, zero
        return True, xf, yf, zero
    uf = one - kk * yf
    if not uf > zero:
        return False, zero, zero, zero  # beyond the half circle: not valid
    # hypot(1, 0) is 1: the C library's hypot is not called on a straight line
    qf = one if kk == zero else math.hypot(uf, kk * xf)
    df = (two * yf - kk * (xf * xf + yf * yf)) / (one + qf)
    if not abs(df) <= lateral:
        return False, zero, zero, zero  # beside the path
    if st:
        sf = xf
        ang = zero
    else:
        ang = math.atan2(kk * xf, uf)
        sf = ang / kk
    if not sf >= neg_half_len:
        return False, zero, zero, zero  # behind the ego
    return True, sf, df, ang


@njit(cache=True, inline="always")
def _beyond_gap(sf, speed, hl, ego_stop, min_gap, a_min):
    """True where the lower bound on a pair's gap, ``s - half_len - ego_stop - v_o^2 / (2
    a_min)``, exceeds ``min_gap`` by more than ``SAFETY_TOL`` times the magnitudes: no
    deficit, and no contact."""
    s64 = np.float64(sf)
    vp = np.float64(speed)
    reach = vp * vp / (2.0 * a_min)
    lb = s64 - hl - ego_stop - reach
    return lb > min_gap + SAFETY_TOL * (1.0 + abs(s64) + ego_stop + reach + hl)


@njit(cache=True)
def ego_box(traj):
    """The box of the ego's positions at each step of ``traj`` (M, H, >= 4), ``lo`` and ``hi``
    (H, 2), and its top speed, at least 0: ``traj[..., :2].min(axis=0)``, ``.max(axis=0)``
    and ``max(traj[..., 3], initial=0)`` as numpy computes them (a NaN wins)."""
    m, h = traj.shape[0], traj.shape[1]
    lo = np.empty((h, 2))
    hi = np.empty((h, 2))
    v_max = 0.0
    for i in range(m):
        v_max = _box_add(traj[i], i == 0, lo, hi, v_max)
    return lo, hi, v_max


@njit(cache=True, inline="always")
def _box_add(row, first, lo, hi, v_max):
    """One policy's states ``row`` (H, >= 4) added to :func:`ego_box`'s ``lo``, ``hi`` (H, 2)
    (set by the ``first``) and its top speed ``v_max``, returned: the policies in turn, as
    ``minimum``, ``maximum`` and ``max`` reduce them (a NaN wins)."""
    for k in range(row.shape[0]):
        for c in range(2):
            x = row[k, c]
            if first:
                lo[k, c] = hi[k, c] = x
                continue
            a, b = lo[k, c], hi[k, c]
            if x < a or x != x:
                lo[k, c] = x if a == a else a
            if x > b or x != x:
                hi[k, c] = x if b == b else b
        x = row[k, 3]
        if x > v_max or x != x:
            v_max = x if v_max == v_max else v_max
    return v_max


@njit(cache=True, inline="always")
def _near_at(lo, hi, sx, sy, srad, sreach, reach, k):
    """:func:`near_box`'s test at step ``k``."""
    ox = _nanmax(_nanmax(lo[k, 0] - sx[k], sx[k] - hi[k, 0]), 0.0)
    oy = _nanmax(_nanmax(lo[k, 1] - sy[k], sy[k] - hi[k, 1]), 0.0)
    return math.hypot(ox, oy) - srad[k] <= (reach + sreach[k]) * (1.0 + 1e-4) + 1e-4


@njit(cache=True)
def near_box(lo, hi, sx, sy, srad, sreach, reach):
    """``planner._near``'s test: whether at some step the circle of the particles (centre
    ``sx``, ``sy``, radius ``srad``, (H,)) comes within ``reach + sreach`` (with a relative
    margin of 1e-4) of the box ``lo``, ``hi`` (H, 2) of the ego's states, as numpy computed it
    (``maximum`` and a NaN: never near)."""
    for k in range(lo.shape[0]):
        if _near_at(lo, hi, sx, sy, srad, sreach, reach, k):
            return True
    return False


@njit(cache=True)
def near_steps(lo, hi, sx, sy, srad, sreach, reach):
    """:func:`near_box`'s test at each step (H,) bool: where the particles' circle comes within
    reach of the box of the ego's states at that step. At a step where it does not, no pair
    has a deficit or a contact, as for a vehicle :func:`near_box` skips whole."""
    h = lo.shape[0]
    out = np.zeros(h, dtype=np.bool_)
    for k in range(h):
        out[k] = _near_at(lo, hi, sx, sy, srad, sreach, reach, k)
    return out


@njit(cache=True, inline="always")
def _nanmax(a, b):
    """``numpy.maximum`` of two floats: a NaN wins."""
    if a != a or b != b:
        return a + b
    return a if a >= b else b


@njit(cache=True)
def safety_path(x0, y0, th, c, sn, kappa, straight, pts, o_heading, o_speed, groups, ve,
                half_len, half_wid, lateral, min_gap, a_min, brake, response, contact_only=False):
    """The pairs (ego state, particle) that the safety term needs, with their path coordinates
    in single precision, computed as :func:`~aif_controller.model.planner.path_frame` computes
    them operation for operation (``hypot`` and ``atan2`` are the C library's in numpy and
    numba alike).

    ``x0``, ``y0``, ``th``, ``c``, ``sn`` (the heading's cosine and sine), ``kappa`` (M, H):
    the path of each ego state, ``straight`` (M, H) where ``|kappa| < 1e-9`` there; ``pts``
    (H, P, 2), ``o_heading``, ``o_speed`` (H, P): the particles, ``groups`` their
    :func:`particle_groups`; ``ve`` (M, H): the ego's speeds, all float32; ``half_len``,
    ``half_wid`` and ``lateral`` (the half width plus the lateral margin) float32;
    ``min_gap``, ``a_min`` (the lowest braking a particle is granted), ``brake``,
    ``response`` float64.

    A pair is kept where it is in the path (``valid``, ``s >= -half_len``, ``|d| <= lateral``)
    unless it provably has no deficit and no contact: the gap the safety test finds is at least
    ``s - half_len - v_e t_r - v_e^2 / (2 b) - v_o^2 / (2 a_min)`` (the ego stops within its
    stopping distance, the particle comes at most its own towards it), so a pair whose bound
    exceeds ``min_gap`` by more than ``SAFETY_TOL`` times the magnitudes (far above the rounding
    of single precision) has none.

    Groups of particles are culled first (:func:`particle_groups`): where a group's members lie
    within ``r`` of its centre, and the centre is farther from the path's circle than
    ``lateral + r`` (``d`` is the signed distance to the circle, so it moves by at most the
    distance moved), or so far from the ego that ``s`` (at least the distance less
    ``lateral`` and ``2 half_len``) leaves that bound above ``min_gap``, with the margin, no
    member is kept, and none is looked at. On a straight path (curvature 0) the group's box in
    the frame of the step's axis bounds ``d`` and ``s`` instead (:func:`_box_near`), tighter
    for a vehicle's particles spread along its lane.

    Returns index arrays ``m``, ``h``, ``p`` (N,) in row-major order, ``s`` (N,), ``rel`` (N,),
    the particle's heading less the path's there (float32; its cosine is numpy's, computed by
    the caller), and ``contact`` (N,): within the half widths and ``s <= half_len``. With
    ``contact_only`` the pairs in contact alone, and a group is skipped where its centre is
    farther from the ego than ``half_len + half_wid`` plus its radius (``s`` is at least the
    distance less ``|d|``)."""
    gsize, members, grp, step = groups
    m, h = x0.shape
    n = pts.shape[1]
    # the outputs grow as needed: a buffer for every pair would be fresh memory each call
    size = min(m * h * n, 4096)
    om = np.empty(size, dtype=np.int64)
    oh = np.empty(size, dtype=np.int64)
    op = np.empty(size, dtype=np.int64)
    os_ = np.empty(size, dtype=np.float32)
    orel = np.empty(size, dtype=np.float32)
    oc = np.empty(size, dtype=np.bool_)
    cnt = 0
    neg_half_len = -half_len
    hl = np.float64(half_len)
    cand = np.empty(n, dtype=np.int64)
    flag = np.zeros(n, dtype=np.bool_)
    for i in range(m):
        for k in range(h):
            ax, ay, cc, ss, kk, st, ego_stop = _ego_row(x0, y0, c, sn, kappa, straight, ve, i, k,
                                                         response, brake)
            if _step_culled(step, k, ax, ay, cc, ss, kk, ego_stop, half_len, half_wid, lateral,
                            min_gap, contact_only):
                continue
            nc = _row_candidates(gsize, members, grp, step, k, ax, ay, cc, ss, kk, ego_stop,
                                 half_len, half_wid,
                                 lateral, min_gap, contact_only, cand, flag)
            for q in range(nc):
                j = cand[q]
                inside, sf, df, ang = _pair_path(pts, k, j, ax, ay, cc, ss, kk, st, lateral,
                                                 neg_half_len)
                if not inside:
                    continue
                if _beyond_gap(sf, o_speed[k, j], hl, ego_stop, min_gap, a_min):
                    continue
                touch = abs(df) <= half_wid and sf <= half_len
                if contact_only and not touch:
                    continue
                if cnt == size:
                    size *= 2
                    om, oh, op = _grow(om, size), _grow(oh, size), _grow(op, size)
                    os_, orel, oc = _grow(os_, size), _grow(orel, size), _grow(oc, size)
                om[cnt] = i
                oh[cnt] = k
                op[cnt] = j
                os_[cnt] = sf
                orel[cnt] = o_heading[k, j] - (th[i, k] + ang)
                oc[cnt] = touch
                cnt += 1
    return om[:cnt], oh[:cnt], op[:cnt], os_[:cnt], orel[:cnt], oc[:cnt]


@njit(cache=True, inline="always")
def _gap_min(s, cos_rel, vo, ve, half_len, lead, oncoming, crossing, b, tr):
    """The least gap (float64) of one pair in the path over the braking manoeuvre, as
    ``planner._gap_deficit`` computes it (single precision where its operands are, double where
    numpy promotes them): ``s``, ``cos_rel``, ``vo`` (the particle's speed along the path),
    ``ve``, ``half_len`` float32, the rest float64."""
    gap0 = s - half_len
    a = (lead if cos_rel > np.float32(0.5) else
         (oncoming if cos_rel < np.float32(-0.5) else crossing))
    ego_stop = ve * np.float32(tr) + ve * ve / np.float32(2.0 * b)
    end = np.float64(gap0) + np.float64(vo * abs(vo)) / (2.0 * a) - np.float64(ego_stop)
    g0 = np.float64(gap0)
    gap_min = g0 if g0 < end else end  # numpy.minimum (no NaN here)
    if vo > np.float32(0.0) and a < b:
        t2 = np.float64(ve + np.float32(b * tr) - vo) / (b - a)
        lim = np.float64(np.float32(tr) + ve / np.float32(b))
        voa = np.float64(vo) / a
        hi = lim if lim < voa else voa
        top = hi if hi > tr else tr
        t2 = min(max(t2, tr), top)
        tb = t2 - tr
        g2 = (np.float64(gap0) + np.float64(vo) * t2 - 0.5 * a * t2 * t2 - np.float64(ve) * t2
              + (0.5 * b) * tb * tb)
        if hi >= tr and g2 < gap_min:
            gap_min = g2
    return gap_min


@njit(cache=True, inline="always")
def _gap_deficit(s, cos_rel, vo, ve, half_len, min_gap, lead, oncoming, crossing, b, tr):
    """The deficit (float64) of one pair in the path, ``min_gap`` less :func:`_gap_min`, at
    least 0."""
    dv = min_gap - _gap_min(s, cos_rel, vo, ve, half_len, lead, oncoming, crossing, b, tr)
    return dv if dv > 0.0 else 0.0


@njit(cache=True)
def gap_deficits(oh, op, om, s, cos_rel, o_speed, ve, half_len, min_gap, lead, oncoming,
                 crossing, b, tr):
    """Deficits (N,) float32 of the pairs of :func:`safety_path` from the cosines ``cos_rel``
    (N,) of their ``rel``, the particles' speeds ``o_speed`` (H, P) and the ego's ``ve`` (M, H),
    float32: :func:`_gap_deficit` of each."""
    n = s.shape[0]
    out = np.empty(n, dtype=np.float32)
    for q in range(n):
        vo = o_speed[oh[q], op[q]] * cos_rel[q]
        out[q] = np.float32(_gap_deficit(s[q], cos_rel[q], vo, ve[om[q], oh[q]], half_len,
                                         min_gap, lead, oncoming, crossing, b, tr))
    return out


@njit(cache=True)
def _ego_row(x0, y0, c, sn, kappa, straight, ve, i, k, response, brake):
    """The ego's path circle at step ``k`` of policy ``i`` (its point, heading cosine and sine,
    curvature, whether it is straight) and its stopping distance ``v response + v^2 / (2
    brake)`` there."""
    v = np.float64(ve[i, k])
    return (x0[i, k], y0[i, k], c[i, k], sn[i, k], kappa[i, k], straight[i, k],
            v * response + v * v / (2.0 * brake))


@njit(cache=True)
def _first_seen(collided_row, seen, order):
    """Mark the particles in contact before the first step (``collided_row`` (P,)) as seen and
    list them, ascending, in ``order``; returns their count."""
    cnt = 0
    for j in range(collided_row.shape[0]):
        seen[j] = collided_row[j]
        if seen[j]:
            order[cnt] = j
            cnt += 1
    return cnt


@njit(cache=True)
def safety_sums(om, oh, op, deficit, contact, weights, collided, scale, m, h):
    """The safety term's sums over one vehicle's particles: ``u_sum`` (M, H) of ``w_i u_i``
    with ``u = min(deficit / scale, 1)`` (float32, as numpy computes it) and ``u = 1`` from a
    particle's first contact on, and ``seen_sum`` (M, H) of ``w_i`` over the particles in
    contact by then. ``om``, ``oh``, ``op``, ``deficit``, ``contact`` (N,): the pairs of
    :func:`safety_path` in row-major order (particle indices into ``weights``); every other
    pair has neither deficit nor contact. ``collided`` (M or 1, P): particles in contact before
    the first step. Each sum runs over the particles in index order, as a plain loop over every
    particle would."""
    n = weights.shape[0]
    u_sum = np.zeros((m, h))
    seen_sum = np.zeros((m, h))
    one = collided.shape[0] == 1
    seen = np.zeros(n, dtype=np.bool_)
    order = np.empty(n, dtype=np.int64)  # the particles seen so far, ascending
    scale32 = np.float32(scale)
    q = 0
    total = om.shape[0]
    for i in range(m):
        bi = 0 if one else i
        cnt = _first_seen(collided[bi], seen, order)
        for k in range(h):
            r0 = q
            while q < total and om[q] == i and oh[q] == k:
                q += 1
            for t in range(r0, q):
                j = op[t]
                if contact[t] and not seen[j]:
                    seen[j] = True
                    pos = cnt
                    while pos > 0 and order[pos - 1] > j:
                        order[pos] = order[pos - 1]
                        pos -= 1
                    order[pos] = j
                    cnt += 1
            if cnt == 0 and r0 == q:
                continue
            acc = 0.0
            acc_seen = 0.0
            a = 0
            t = r0
            while a < cnt or t < q:
                ja = order[a] if a < cnt else n
                jt = op[t] if t < q else n
                if ja <= jt:
                    acc += weights[ja]
                    acc_seen += weights[ja]
                    a += 1
                    if ja == jt:
                        t += 1
                else:
                    u = min(deficit[t] / scale32, np.float32(1.0))
                    acc += np.float64(u) * weights[jt]
                    t += 1
            u_sum[i, k] = acc
            seen_sum[i, k] = acc_seen
    return u_sum, seen_sum


#: how far numpy's single-precision cosine of a pair's relative heading (``rel`` of
#: :func:`safety_path`) may be from the estimate :func:`safety_rows` decides with: its error is a
#: few units in the last place (6e-8 each) and the estimate's below 2e-6 (:func:`cos_tol_holds`)
COS_TOL = 1e-5


@njit(cache=True, inline="always")
def _deficit_decided(sf, cr, speed, ve, half_len, min_gap, lead, oncoming, crossing, b, tr,
                     scale, a_min):
    """What the deficit of a pair in the path, whose cosine ``cos_rel`` is within ``COS_TOL``
    of ``cr`` (float64), gives the safety term, where it is the same for every such cosine:
    0 (no deficit: :func:`_gap_min` at least ``min_gap``), 1 (a full violation: a deficit of at
    least ``scale``, ``u = 1``), else 2 (undecided: the exact cosine decides). The least gap is
    continuous and non-decreasing in the particle's speed along the path ``vo`` (it moves
    every point of the particle's braking curve away from the ego), so it lies between its
    values at the ends of the range of ``vo``, each with the margin of ``SAFETY_TOL`` times the
    magnitudes (far above single precision's rounding); the class of ``a`` (lead, oncoming,
    crossing) and the sign of ``vo`` must not change within the range."""
    e = COS_TOL
    if abs(cr - 0.5) <= 2.0 * e or abs(cr + 0.5) <= 2.0 * e:
        return 2
    o = np.float64(speed)
    v1 = o * (cr - 2.0 * e)
    v2 = o * (cr + 2.0 * e)
    lo, hi = min(v1, v2), max(v1, v2)
    if lo <= 0.0 and hi > 0.0:
        return 2
    c32 = np.float32(cr)
    v = np.float64(ve)
    top = max(abs(lo), abs(hi))
    mag = (1.0 + abs(np.float64(sf)) + np.float64(half_len) + v * tr + v * v / (2.0 * b)
           + top * top / (2.0 * a_min) + (top + v) * (tr + v / b))
    tol = SAFETY_TOL * mag
    # the largest gap at the top of the range, the least at its bottom
    if (_gap_min(sf, c32, np.float32(hi), ve, half_len, lead, oncoming, crossing, b, tr)
            <= min_gap - scale * (1.0 + 1e-6) - tol):
        return 1
    if (_gap_min(sf, c32, np.float32(lo), ve, half_len, lead, oncoming, crossing, b, tr)
            >= min_gap + tol):
        return 0
    return 2


@njit(cache=True)
def safety_rows(x0, y0, th, c, sn, kappa, straight, pts, o_heading, o_speed, groups, ve,
                half_len, half_wid, lateral, min_gap, a_min, brake, response, lead, oncoming,
                crossing, weights, collided, scale, h_cos, h_sin, near):
    """The sums of :func:`safety_sums` of one vehicle's particles straight from the pairs of
    :func:`safety_path` (the same pairs, found the same way), without the pairs: ``u_sum``
    (M, H) and ``seen_sum`` (M, H), each summed over the particles in index order as
    :func:`safety_sums` sums them, so to the last bit.

    A pair's ``u`` needs the cosine of its relative heading ``rel`` only where
    :func:`_deficit_decided` cannot tell it from an estimate: ``cos(heading) cos(th) +
    sin(heading) sin(th)`` from the particle's ``h_cos``, ``h_sin`` (H, P) (float64 of its
    float32 heading) and the path's ``c``, ``sn`` on a straight path (with ``|rel| <= 16``,
    where its single-precision rounding is below 1e-6), the C library's cosine of ``rel``
    otherwise. A particle in contact so far counts in full and needs none. The rows (ego
    states) with an undecided pair are left to :func:`safety_finish` (``u_sum`` 0 there):
    their ``i``, ``k`` (R,) and ``start`` (R + 1,) into the particles ``ej`` (E,) that count in
    each, in index order, ``need`` (E,) where the exact cosine decides, and per such pair in
    turn its ``s`` and ``rel`` (float32), whose cosine numpy computes. Arguments as in
    :func:`safety_path` and :func:`safety_sums`; ``lead``, ``oncoming``, ``crossing`` as in
    :func:`gap_deficits`; ``near`` (H,): :func:`near_steps`, False at the steps where no pair
    can count (their rows hold the particles in contact alone)."""
    gsize, members, grp, step = groups
    m, h = x0.shape
    n = pts.shape[1]
    u_sum = np.zeros((m, h))
    seen_sum = np.zeros((m, h))
    size = 256
    ri = np.empty(size, dtype=np.int64)
    rk = np.empty(size, dtype=np.int64)
    rstart = np.zeros(size + 1, dtype=np.int64)
    nrow = 0
    esize = 1024
    ej = np.empty(esize, dtype=np.int64)
    eneed = np.empty(esize, dtype=np.bool_)
    ne = 0
    nsize = 256
    ns_ = np.empty(nsize, dtype=np.float32)
    nrel = np.empty(nsize, dtype=np.float32)
    nn = 0
    neg_half_len = -half_len
    hl = np.float64(half_len)
    cand = np.empty(n, dtype=np.int64)
    flag = np.zeros(n, dtype=np.bool_)
    seen = np.zeros(n, dtype=np.bool_)
    order = np.empty(n, dtype=np.int64)  # the particles seen so far, ascending
    rj = np.empty(n, dtype=np.int64)  # the row's particles that count, not seen, ascending
    rneed = np.empty(n, dtype=np.bool_)
    rs = np.empty(n, dtype=np.float32)
    rrel = np.empty(n, dtype=np.float32)
    one = collided.shape[0] == 1
    for i in range(m):
        bi = 0 if one else i
        cnt = _first_seen(collided[bi], seen, order)
        for k in range(h):
            if cnt == 0 and not near[k]:
                continue  # nothing to add
            ax, ay, cc, ss, kk, st, ego_stop = _ego_row(x0, y0, c, sn, kappa, straight, ve, i, k,
                                                         response, brake)
            nc = 0  # (the particles in contact so far still count)
            if near[k] and not _step_culled(step, k, ax, ay, cc, ss, kk, ego_stop, half_len,
                                            half_wid, lateral, min_gap, False):
                nc = _row_candidates(gsize, members, grp, step, k, ax, ay, cc, ss, kk,
                                     ego_stop, half_len, half_wid, lateral, min_gap, False, cand,
                                     flag)
            nr = 0
            pending = False
            for q in range(nc):
                j = cand[q]
                if seen[j]:
                    continue  # counts in full, whatever its pair
                inside, sf, df, ang = _pair_path(pts, k, j, ax, ay, cc, ss, kk, st, lateral,
                                                 neg_half_len)
                if not inside:
                    continue
                if _beyond_gap(sf, o_speed[k, j], hl, ego_stop, min_gap, a_min):
                    continue
                if abs(df) <= half_wid and sf <= half_len:  # its first contact
                    seen[j] = True
                    pos = cnt
                    while pos > 0 and order[pos - 1] > j:
                        order[pos] = order[pos - 1]
                        pos -= 1
                    order[pos] = j
                    cnt += 1
                    continue
                rel = o_heading[k, j] - (th[i, k] + ang)
                if st and abs(rel) <= np.float32(16.0):
                    cr = h_cos[k, j] * np.float64(cc) + h_sin[k, j] * np.float64(ss)
                else:
                    cr = math.cos(np.float64(rel))
                dec = _deficit_decided(sf, cr, o_speed[k, j], ve[i, k], half_len, min_gap, lead,
                                       oncoming, crossing, brake, response, scale, a_min)
                if dec == 0:
                    continue
                rj[nr] = j
                rneed[nr] = dec == 2
                rs[nr] = sf
                rrel[nr] = rel
                nr += 1
                pending = pending or dec == 2
            if cnt == 0 and nr == 0:
                continue
            # the row's particles in index order: the seen ones and the others that count
            acc = 0.0
            acc_seen = 0.0
            a = 0
            t = 0
            if pending:
                if nrow == size:
                    size *= 2
                    ri, rk, rstart = _grow(ri, size), _grow(rk, size), _grow(rstart, size + 1)
                if ne + cnt + nr > esize:
                    esize = 2 * (ne + cnt + nr)
                    ej, eneed = _grow(ej, esize), _grow(eneed, esize)
                if nn + nr > nsize:
                    nsize = 2 * (nn + nr)
                    ns_, nrel = _grow(ns_, nsize), _grow(nrel, nsize)
                ri[nrow] = i
                rk[nrow] = k
                rstart[nrow] = ne
            while a < cnt or t < nr:
                ja = order[a] if a < cnt else n
                jt = rj[t] if t < nr else n
                if ja < jt:
                    acc += weights[ja]
                    acc_seen += weights[ja]
                    a += 1
                    if pending:
                        ej[ne] = ja
                        eneed[ne] = False
                        ne += 1
                else:
                    if pending:
                        ej[ne] = jt
                        eneed[ne] = rneed[t]
                        ne += 1
                        if rneed[t]:
                            ns_[nn] = rs[t]
                            nrel[nn] = rrel[t]
                            nn += 1
                    acc += weights[jt]  # u = 1 where decided
                    t += 1
            seen_sum[i, k] = acc_seen
            if pending:
                nrow += 1
                rstart[nrow] = ne
            else:
                u_sum[i, k] = acc
    return (u_sum, seen_sum, ri[:nrow], rk[:nrow], rstart[:nrow + 1], ej[:ne], eneed[:ne],
            ns_[:nn], nrel[:nn])


@njit(cache=True)
def safety_finish(u_sum, ri, rk, rstart, ej, eneed, ns_, cos_rel, o_speed, ve, weights,
                  half_len, min_gap, lead, oncoming, crossing, b, tr, scale):
    """``u_sum`` (M, H) of the rows :func:`safety_rows` leaves, from the cosines ``cos_rel``
    (numpy's, float32) of its undecided pairs: each particle that counts in turn, in index
    order, ``u = min(deficit / scale, 1)`` (:func:`_gap_deficit`, float32) of an undecided pair
    and 1 of the others, as :func:`safety_sums` sums them."""
    scale32 = np.float32(scale)
    q = 0
    for r in range(ri.shape[0]):
        i, k = ri[r], rk[r]
        acc = 0.0
        for t in range(rstart[r], rstart[r + 1]):
            j = ej[t]
            if eneed[t]:
                cr = cos_rel[q]
                vo = o_speed[k, j] * cr
                dv = np.float32(_gap_deficit(ns_[q], cr, vo, ve[i, k], half_len, min_gap, lead,
                                             oncoming, crossing, b, tr))
                u = min(dv / scale32, np.float32(1.0))
                acc += np.float64(u) * weights[j]
                q += 1
            else:
                acc += weights[j]
        u_sum[i, k] = acc


def cos_tol_holds() -> bool:
    """Whether numpy's single-precision cosine and sine are within a tenth of ``COS_TOL`` of
    the double-precision ones over headings of -20..20 rad (on a grid of 400 001 and at the
    multiples of pi/3, where the class of a pair's deceleration changes): what
    :func:`safety_rows` relies on. Checked once (:func:`cos_tol`)."""
    x = np.concatenate([np.linspace(-20.0, 20.0, 400001),
                        np.arange(-19, 20) * (np.pi / 3.0)]).astype(np.float32)
    x64 = x.astype(np.float64)
    err = max(np.max(np.abs(np.cos(x).astype(np.float64) - np.cos(x64))),
              np.max(np.abs(np.sin(x).astype(np.float64) - np.sin(x64))))
    return bool(err <= 0.1 * COS_TOL)


_COS_TOL = None


def cos_tol() -> bool:
    """:func:`cos_tol_holds`, computed once."""
    global _COS_TOL
    if _COS_TOL is None:
        _COS_TOL = cos_tol_holds()
    return _COS_TOL


#: columns of the route-segment rows of :func:`ego_terms` (``planner._lane_rows``)
(LANE_AX, LANE_AY, LANE_DX, LANE_DY, LANE_LEN, LANE_S0, LANE_ARC, LANE_HEADING, LANE_HALF,
 LANE_KAPPA, LANE_INTERNAL, LANE_STOP, LANE_LEAVE) = range(13)


@njit(cache=True, inline="always")
def _comfort(x, sigma2, q):
    """``planner.comfort_term`` of one value; ``sigma2`` = ``2 sigma^2``."""
    x = abs(x)
    return -(x * x if x <= q else 2.0 * q * x - q * q) / sigma2


@njit(cache=True, inline="always")
def _speed(v, v_des, v_curve, sigma2, q):
    """``planner.speed_term`` of one speed ``v`` where the route's curve allows ``v_curve``."""
    vt = v_des if v_des <= v_curve else v_curve
    short = v_des - (v if v <= vt else vt)
    excess = max(v - vt, 0.0)
    return _comfort(short, sigma2, q) + _comfort(excess, sigma2, q)


@njit(cache=True)
def standstill(g, free, v, v_des, sigma2, q):
    """Add to the safety term ``g`` (M, H) the collision's end of the trip: ``(1 - free)
    (speed_term(0) - speed_term(v))`` with ``free`` (M, H) the probability of no contact so far
    and ``v`` (M, H) the ego's speeds, as ``planner.safety_terms`` computed it in numpy."""
    st0 = _speed(0.0, v_des, np.inf, sigma2, q)
    m, h = g.shape
    for i in range(m):
        for k in range(h):
            # with no contact so far and a finite speed the term is a zero, which leaves g as
            # it is (unless g is -0, which a +0 would turn into +0)
            if (free[i, k] == 1.0 and abs(v[i, k]) < np.inf
                    and (g[i, k] != 0.0 or math.copysign(1.0, g[i, k]) > 0.0)):
                continue
            g[i, k] += (1.0 - free[i, k]) * (st0 - _speed(v[i, k], v_des, np.inf, sigma2, q))


@njit(cache=True)
def safety_add(g, free, u_sum, seen_sum, g_safety):
    """One vehicle's part of ``planner.safety_terms``, as its numpy code computed it: ``g +=
    g_safety * u_sum`` and ``free *= 1 - minimum(seen_sum, 1)``, all (M, H)."""
    m, h = g.shape
    for i in range(m):
        for k in range(h):
            g[i, k] += g_safety * u_sum[i, k]
            s = seen_sum[i, k]
            free[i, k] *= 1.0 - (1.0 if s >= 1.0 else s)  # numpy.minimum: a NaN stays


@njit(cache=True)
def safety_end(g, free, free0, traj, actions, v_des, sigma2_v, q_v, sigma2_a, q_a, sigma2_w,
               q_w):
    """The end of ``planner.safety_terms``, as its numpy code computed it: the collision's end
    of the trip (:func:`standstill`, the speeds of ``traj`` (M, H, >= 4)), and where some
    contact is possible (``free`` (M, H) or ``free0`` (M, 1), the probabilities of none so far
    and before the first step, below 1) and ``actions`` (M, H, 2) are given (M > 0), their
    comfort residuals counted only in the futures without a contact: ``g -= (1 - free_end)
    (g_accel + g_steer)`` with ``free_end = free[:, H - 1]``; ``sigma2_*`` = ``2 sigma^2``,
    ``q_*`` the Huber knees."""
    standstill(g, free, traj[:, :, 3], v_des, sigma2_v, q_v)
    m, h = g.shape
    if actions.shape[0] == 0:
        return
    ended = False
    for i in range(m):
        ended = ended or free0[i, 0] < 1.0
        for k in range(h):
            ended = ended or free[i, k] < 1.0
    if not ended:
        return
    for i in range(m):
        hit = 1.0 - free[i, h - 1]
        for k in range(h):
            g[i, k] -= hit * (_comfort(actions[i, k, 0], sigma2_a, q_a)
                              + _comfort(actions[i, k, 1], sigma2_w, q_w))


@njit(cache=True, inline="always")
def _wrap(a):
    """``kinematics.wrap_angle`` of one angle (numpy's and Python's float remainder agree)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True, inline="always")
def _within(d, limit):
    """``abs(_wrap(d)) <= limit`` for ``0 <= limit <= 3``, without the remainder where
    ``|d| <= 3`` and more than 1e-12 from ``limit``: there ``d + pi`` lies in ``[0, 2 pi)``, so
    :func:`_wrap` only adds and subtracts pi, which moves ``d`` by less than 1e-15."""
    a = abs(d)
    if a <= 3.0:
        if a <= limit - 1e-12:
            return True
        if a >= limit + 1e-12:
            return False
    return abs(_wrap(d)) <= limit


@njit(cache=True)
def log_likelihood(obs, s, sigma):
    """``belief.log_likelihood``: (N,) ``-1/2 sum ((o - s) / sigma)^2`` of states ``s``
    (N, >= 4) for the observation ``obs`` (4,) with noise ``sigma`` (4,), the heading's
    difference wrapped, operation for operation as numpy (its sum over the four terms from
    the left)."""
    n = s.shape[0]
    out = np.empty(n)
    for i in range(n):
        acc = 0.0
        for q in range(4):
            d = obs[q] - s[i, q]
            if q == 2:
                d = _wrap(d)
            d = d / sigma[q]
            acc = d * d if q == 0 else acc + d * d
        out[i] = -0.5 * acc
    return out


@njit(cache=True)
def lane_terms(s, accel, rows, on, half_length, stop_none, aligned, g_lane_change, g_standing,
               standing_speed, start_accel, g_off_road, g_choice, choice_distance, line_distance):
    """``planner.lane_term`` of states ``s`` (N, >= 4): the lane, junction-standing and
    off-road terms (N,) and the curvature (N,) of the nearest aligned route lane (NaN where
    none is), operation for operation as the numpy code, and the lane-choice term. ``rows``
    (K, 13): the route's
    segments (columns ``LANE_*``: start, direction, length, arc length of the start, the arc's
    curvature (:meth:`~aif_controller.model.road.Road.frame`), heading, half width (widened in
    junctions), the lane's curvature, 1 on a junction's lane, the arc length of its stop line,
    the arc length by which a lane off the route must be left (inf on the others));
    ``on`` (N,): on a lane or junction (``Road.on_road``); ``half_length`` half the ego's
    length; ``stop_none``: no rule makes the ego stop; a state slower than ``standing_speed``
    stands unless reached accelerating at ``start_accel`` or more (``accel`` (N,)), in the
    junction too with its front within ``line_distance`` (m) of the stop line; ``g_choice`` times
    ``min(1, choice_distance / d)`` on a lane off the route, ``d`` (m) before its end."""
    n = s.shape[0]
    k_n = rows.shape[0]
    out = np.empty(n)
    kap = np.empty(n)
    for i in range(n):
        px, py, th, v = s[i, 0], s[i, 1], s[i, 2], s[i, 3]
        g = 0.0
        if k_n > 0:
            best = 1.0
            jb = -1
            tb = 0.0
            any_aligned = False
            for k in range(k_n):
                dx, dy, ln = rows[k, LANE_DX], rows[k, LANE_DY], rows[k, LANE_LEN]
                rx = px - rows[k, LANE_AX]
                ry = py - rows[k, LANE_AY]
                proj = rx * dx + ry * dy
                t = min(max(proj, 0.0), ln)
                if _within(th - rows[k, LANE_HEADING], aligned):
                    any_aligned = True
                    left = ry * dx - rx * dy
                    lat = left + 0.5 * rows[k, LANE_ARC] * t * (ln - t)
                    e = proj - t
                    frac = min(math.sqrt(e * e + lat * lat) / rows[k, LANE_HALF], 1.0)
                else:
                    frac = 1.0
                if jb < 0 or frac < best:  # numpy's argmin: the first smallest
                    best, jb, tb = frac, k, t
            g = g + g_lane_change * best
            kap[i] = rows[jb, LANE_KAPPA] if any_aligned else np.nan
            front_in = (rows[jb, LANE_S0] + tb + half_length > rows[jb, LANE_STOP] - line_distance
                        and stop_none)
            inside = (rows[jb, LANE_INTERNAL] != 0.0 or front_in) and best < 1.0
            standing = v < standing_speed and accel[i] < start_accel
            g = g + (g_standing if inside and standing else 0.0)
            leave = rows[jb, LANE_LEAVE]
            if leave < np.inf and best < 1.0:
                d = leave - (rows[jb, LANE_S0] + tb)
                g = g + (g_choice if d <= choice_distance else g_choice * (choice_distance / d))
        else:
            g = g + g_lane_change
            kap[i] = np.nan
        out[i] = g + (0.0 if on[i] else g_off_road)
    return out, kap


@njit(cache=True)
def ego_terms(s, u, g_lane, kappa, v_des, speed_weight, a_lat, sigma2_v, q_v, sigma2_a, q_a,
              sigma2_w, q_w):
    """``planner.ego_terms`` but the stop-line term (N,), operation for operation as the numpy
    code: the speed term (``speed_term`` with ``curve_speed`` of ``kappa``, NaN as 0) times
    ``speed_weight``, the comfort terms of the actions ``u`` (N, 2) and ``g_lane`` (N,) of
    :func:`lane_terms`; ``sigma2_*`` = ``2 sigma^2`` and ``q_*`` the Huber knees of the speed,
    acceleration and steering-rate terms."""
    n = s.shape[0]
    out = np.empty(n)
    for i in range(n):
        k = kappa[i]
        k = 0.0 if np.isnan(k) else abs(k)
        v_curve = math.sqrt(a_lat / k) if k > 0.0 else np.inf
        g = speed_weight * _speed(s[i, 3], v_des, v_curve, sigma2_v, q_v)
        g += _comfort(u[i, 0], sigma2_a, q_a)
        g += _comfort(u[i, 1], sigma2_w, q_w)
        out[i] = g + g_lane[i]
    return out


@njit(cache=True)
def knot_policies(reference, w, z, a_lim, w_lim):
    """Candidate policies (S, H, 2) of a replan: ``reference`` (H, 2) plus the knot offsets
    ``z`` (S, K, 2) interpolated by ``w`` (H, K), clipped to the actuation limits
    (``planner.clip_policy``). Each step's offset is the plain sum over the knots, which is
    ``numpy.einsum``'s: an interpolation row has at most two nonzero weights, so the order of
    the sum cannot matter."""
    h, k = w.shape
    n = z.shape[0]
    out = np.empty((n, h, 2))
    acc = np.empty((h, 2))
    for i in range(n):
        # each step's sum in knot order, as before, with the steps in the inner loop
        for t in range(h):
            acc[t, 0] = 0.0
            acc[t, 1] = 0.0
        for q in range(k):
            z0 = z[i, q, 0]
            z1 = z[i, q, 1]
            for t in range(h):
                acc[t, 0] += w[t, q] * z0
                acc[t, 1] += w[t, q] * z1
        for t in range(h):
            out[i, t, 0] = min(max(reference[t, 0] + acc[t, 0], -a_lim), a_lim)
            out[i, t, 1] = min(max(reference[t, 1] + acc[t, 1], -w_lim), w_lim)
    return out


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
    ``planner.route_following`` looks up at each step. ``blocks`` of ``size``: the samples'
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
    """``planner.route_following_many`` with route lanes (``pts``, ``dirs``, ``heading``,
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


@njit(cache=True)
def looming_gain(ego, mu, cov, width, threshold, r):
    """``1/2 ln det(J Σ Jᵀ + R) - 1/2 ln det R`` (M, H) for ego states ``ego`` (M, H, 5), a
    vehicle's predicted mean states ``mu`` (H, 4) and covariances ``cov`` (H, 4, 4) of ``(x, y,
    θ, v)``, with ``J`` the Jacobian of the looming observation ``(ψ, φ, φ̇*, θ)`` at the mean
    (:func:`~aif_controller.model.looming.epistemic_value`; its formulas are those of the plain
    numpy ``jacobian`` of ``tests/slow_reference.py``) and ``R = diag(r)``."""
    m, h = ego.shape[0], ego.shape[1]
    out = np.empty((m, h))
    jac = np.zeros((4, 4))
    js = np.zeros((4, 4))
    c = np.zeros((4, 4))
    ld_r = 0.0
    for i in range(4):
        ld_r += math.log(r[i])
    for t in range(h):
        ox, oy, oth, ov = mu[t, 0], mu[t, 1], mu[t, 2], mu[t, 3]
        co, so = math.cos(oth), math.sin(oth)
        for a in range(m):
            rx = ox - ego[a, t, 0]
            ry = oy - ego[a, t, 1]
            rng = max(math.sqrt(rx * rx + ry * ry), 0.1)
            ex = rx / rng
            ey = ry / rng
            ux = ov * co - ego[a, t, 3] * math.cos(ego[a, t, 2])
            uy = ov * so - ego[a, t, 3] * math.sin(ego[a, t, 2])
            rate = ex * ux + ey * uy
            q = rng * rng + 0.25 * width * width
            k = -width / q
            dk = 2.0 * width * rng / (q * q)
            jac[0, 0] = -ry / (rng * rng)
            jac[0, 1] = rx / (rng * rng)
            jac[1, 0] = k * ex
            jac[1, 1] = k * ey
            if abs(k * rate) >= threshold:
                jac[2, 0] = rate * dk * ex + k * (ux - rate * ex) / rng
                jac[2, 1] = rate * dk * ey + k * (uy - rate * ey) / rng
                jac[2, 2] = k * ov * (-ex * so + ey * co)
                jac[2, 3] = k * (ex * co + ey * so)
            else:
                jac[2, 0] = 0.0
                jac[2, 1] = 0.0
                jac[2, 2] = 0.0
                jac[2, 3] = 0.0
            jac[3, 2] = 1.0
            for i in range(4):
                for j in range(4):
                    acc = 0.0
                    for l in range(4):
                        acc += jac[i, l] * cov[t, l, j]
                    js[i, j] = acc
            for i in range(4):
                for j in range(i + 1):
                    acc = 0.0
                    for l in range(4):
                        acc += js[i, l] * jac[j, l]
                    c[i, j] = acc + (r[i] if i == j else 0.0)
            # ln det by Cholesky (C is symmetric positive definite: R > 0)
            ld = 0.0
            for j in range(4):
                d = c[j, j]
                for l in range(j):
                    d -= c[j, l] * c[j, l]
                d = math.sqrt(d)
                ld += 2.0 * math.log(d)
                c[j, j] = d
                for i in range(j + 1, 4):
                    e = c[i, j]
                    for l in range(j):
                        e -= c[i, l] * c[j, l]
                    c[i, j] = e / d
            out[a, t] = 0.5 * (ld - ld_r)
    return out


# A policy evaluation's glue between the kernels above (``planner.evaluate`` and the policy
# search around it): each kernel below does what a few numpy calls did, operation for operation.


@njit(cache=True)
def ego_path(traj, kappa):
    """The single-precision path arrays of ``planner._ego_path`` from the ego's states ``traj``
    (M, H, >= 5) and the route's curvature ``kappa`` (M, H) in one pass: ``out`` (6, M, H)
    holds the positions ``x0``, ``y0``, headings ``th`` and speeds ``ve``, ``traj`` cast to
    float32, then ``kap``, ``kappa`` cast to float32, and in its last row's first N values the
    steering angles (float32) of the states whose ``kap`` is not finite; ``straight`` (M, H)
    where ``|kap| < 1e-9`` (the bound in float32, as numpy compares a float32 array with a
    Python float); ``off`` (N,) those states' flat indices, in row-major order (numpy's boolean
    indexing). The caller sets their curvature from the steering angle with numpy's
    single-precision ``tan``, ``arctan`` and ``sin`` (vectorised, not the C library's) and their
    ``straight`` from it. (Three arrays: each returned array costs its boxing.)"""
    m, h = traj.shape[0], traj.shape[1]
    out = np.empty((6, m, h), dtype=np.float32)
    straight = np.empty((m, h), dtype=np.bool_)
    off = np.empty(m * h, dtype=np.int64)
    delta = out[5].reshape(m * h)
    tol = np.float32(1e-9)
    n = 0
    for i in range(m):
        for k in range(h):
            out[0, i, k] = np.float32(traj[i, k, 0])
            out[1, i, k] = np.float32(traj[i, k, 1])
            out[2, i, k] = np.float32(traj[i, k, 2])
            out[3, i, k] = np.float32(traj[i, k, 3])
            kf = np.float32(kappa[i, k])
            out[4, i, k] = kf
            straight[i, k] = abs(kf) < tol
            if not math.isfinite(kf):
                off[n] = i * h + k
                delta[n] = np.float32(traj[i, k, 4])
                n += 1
    return out, straight, off[:n]


@njit(cache=True, inline="always")
def _pairwise_block(a, lo, n):
    """:func:`pairwise_sum` of at most 128 values, numpy's unrolled case."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - n % 8:
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def pairwise_sum(a, lo, n):
    """``numpy.sum``'s pairwise summation of ``a[lo:lo + n]`` (its ``pairwise_sum`` of a
    contiguous run): fewer than 8 values added in order; up to 128 in eight interleaved partial
    sums, ``((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))``, then the rest in order; more
    split in two at half (rounded down to a multiple of 8), each half summed so and the two
    added (the recursion walked with a stack: numba caches no recursive function)."""
    if n <= 128:
        return _pairwise_block(a, lo, n)
    depth = 64
    s_lo = np.empty(depth, dtype=np.int64)
    s_n = np.empty(depth, dtype=np.int64)
    s_state = np.empty(depth, dtype=np.int64)
    vals = np.empty(depth)
    top = 0
    nv = 0
    s_lo[0], s_n[0], s_state[0] = lo, n, 0
    while top >= 0:
        cl, cn = s_lo[top], s_n[top]
        if cn <= 128:
            vals[nv] = _pairwise_block(a, cl, cn)
            nv += 1
            top -= 1
            continue
        n2 = cn // 2
        n2 -= n2 % 8
        st = s_state[top]
        if st == 2:  # both halves summed
            vals[nv - 2] = vals[nv - 2] + vals[nv - 1]
            nv -= 1
            top -= 1
            continue
        s_state[top] = st + 1
        top += 1
        if st == 0:
            s_lo[top], s_n[top] = cl, n2
        else:
            s_lo[top], s_n[top] = cl + n2, cn - n2
        s_state[top] = 0
    return vals[0]


@njit(cache=True)
def evaluation_sums(g_ego, g_coll, g_safe, reached, g_epist, epistemic_weight):
    """The end of ``planner.evaluate``, as its numpy code computed it: ``g_prag = g_ego + g_coll
    + g_safe`` (M, H); where ``reached`` (M, H) is given (M > 0), from the first step that
    reaches the route's end on (``planner.arrived``, accumulated here) ``g_prag``, ``g_coll`` and
    ``g_safe`` are 0 (the latter two set in place); and ``efe`` (M,), ``-sum_k (g_prag +
    epistemic_weight * g_epist)`` over each row, with ``numpy.sum``'s order
    (:func:`pairwise_sum`, added to numpy's initial 0). ``g_epist`` (M, H), a broadcast view
    too. Returns ``g_prag`` and ``efe``."""
    m, h = g_ego.shape
    g_prag = np.empty((m, h))
    efe = np.empty(m)
    row = np.empty(h)
    done = reached.shape[0] > 0
    for i in range(m):
        ended = False
        for k in range(h):
            gp = g_ego[i, k] + g_coll[i, k] + g_safe[i, k]
            if done:
                ended = ended or reached[i, k]
                if ended:
                    gp = 0.0
                    g_coll[i, k] = 0.0
                    g_safe[i, k] = 0.0
            g_prag[i, k] = gp
            row[k] = gp + epistemic_weight * g_epist[i, k]
        efe[i] = -(0.0 + pairwise_sum(row, 0, h))
    return g_prag, efe


@njit(cache=True, inline="always")
def _sorts_before(a, b):
    """Whether ``a`` sorts before ``b`` in numpy's sort of floats: NaN last."""
    return a < b or (b != b and a == a)


@njit(cache=True)
def cem_refit(z, g, n_elites, floor):
    """A cross-entropy iteration's refit, as ``planner.cem_search`` computed it in numpy, of the
    samples ``z`` (S, D) with the values ``g`` (S,): the index of the first of
    ``numpy.argsort(g, kind="stable")`` (-1 where S = 0), and the mean ``mu`` (D,) and standard
    deviation ``sd`` (D,) of its first ``n_elites`` samples, ``sd`` at least ``floor`` (D,)
    (``numpy.maximum``: a NaN stays). The elites are the stable sort's: lowest first, NaN last,
    a tie in sample order. ``mean`` and ``std`` of numpy over the samples' axis: the sums in
    sample order from 0 (numpy sums along a slow axis row by row), over the count; the
    deviations squared."""
    s, d = z.shape
    n = min(n_elites, s)
    idx = np.empty(n, dtype=np.int64)
    cnt = 0
    first = -1
    for i in range(s):
        v = g[i]
        if first < 0 or _sorts_before(v, g[first]):
            first = i
        if cnt == n:
            if n == 0 or not _sorts_before(v, g[idx[n - 1]]):
                continue
            cnt -= 1  # the last elite drops out
        p = cnt
        while p > 0 and _sorts_before(v, g[idx[p - 1]]):
            idx[p] = idx[p - 1]
            p -= 1
        idx[p] = i
        cnt += 1
    mu = np.zeros(d)
    for e in range(n):
        for j in range(d):
            mu[j] += z[idx[e], j]
    for j in range(d):
        mu[j] = mu[j] / n
    var = np.zeros(d)
    for e in range(n):
        for j in range(d):
            x = z[idx[e], j] - mu[j]
            var[j] += x * x
    sd = np.empty(d)
    for j in range(d):
        sj = np.sqrt(var[j] / n)
        f = floor[j]
        sd[j] = sj if (sj >= f or sj != sj) else f
    return first, mu, sd


def warm_up() -> None:
    """Compile (or load from the cache) every kernel on a tiny input."""
    p = np.zeros((2, 7))
    p[:, 3] = 10.0
    z = np.zeros((2, 3))
    seg = np.array([[-100.0, 0.0, 1.0, 0.0, 200.0, 1.8]])
    row = np.array([[-100.0, 0.0, 1.0, 0.0, 200.0, 100.0, 0.0]])
    u = np.full(2, 0.5)
    g = np.zeros((2, 3))
    collision_step(np.zeros((2, 3, 5)), 4.2, 1.7, np.zeros((2, 3, 7)), 4.2, 1.7, np.full(2, 0.5),
                   np.zeros((1, 2), dtype=np.bool_), -1.0, 10.0, 0.2, g,
                   np.full((2, 3, 2), np.nan))
    motor_filter(z, 0.0, 0, 0, -0.1, 1, 2.4)
    looming_gain(np.zeros((2, 3, 5)), np.ones((3, 4)), np.tile(np.eye(4), (3, 1, 1)), 1.8, 0.002,
                 np.ones(4))
    v, d = rollout_speed_steer(np.zeros((2, 5)), z, z, 0.2, 0.6, 1.3, 8.0)
    rollout(np.zeros((2, 5)), z, z, 0.2, 8.0, 1.22, 0.6, 1.3, 8.0)
    executed_rollout(np.zeros(5), np.zeros((2, 3, 2)), 0.0, 0, 0, -0.1, 1, 2.4, 0.2, 8.0, 1.22,
                     0.6, 1.3, 8.0)
    rollout_positions(np.zeros((2, 5)), v, d, z, 0.2, 2.1)
    nearest_aligned(np.zeros((2, 2)), np.ones((2, 2)), 0.0, 0.0, 1.0, 0.0, 0.5)
    blocks = route_blocks(np.zeros((2, 2)), np.zeros(2), 1)
    nearest_blocks(np.zeros((2, 2)), np.ones((2, 2)), blocks, 1, 0.0, 0.0, 1.0, 0.0, 0.5)
    route_lookup(np.zeros((2, 2)), np.ones((2, 2)), np.zeros(2), blocks, 1, np.zeros((2, 5)),
                 np.ones(2), np.zeros(2), np.zeros(2), np.zeros(2), 0.5, 2.0)
    on_lanes(np.zeros((2, 2)), seg)
    points_box(np.zeros((2, 2)))
    knot_policies(np.zeros((3, 2)), np.ones((3, 2)), np.zeros((2, 2, 2)), 8.0, 1.22)
    standstill(np.zeros((2, 3)), np.ones((2, 3)), np.zeros((2, 3)), 10.0, 0.5, 1.0)
    safety_add(np.zeros((2, 3)), np.ones((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), -1.0)
    for m in (2, 0):
        safety_end(np.zeros((2, 3)), np.ones((2, 3)), np.ones((2, 1)), np.zeros((2, 3, 5)),
                   np.zeros((m, 3, 2)), 10.0, 0.5, 1.0, 0.02, 4.0, 0.02, 1.0)
    lo, hi, _ = ego_box(np.zeros((2, 3, 5)))
    ego_path(np.zeros((2, 3, 5)), np.zeros((2, 3)))
    for reached in (np.zeros((0, 3), dtype=np.bool_), np.zeros((2, 3), dtype=np.bool_)):
        for ge in (np.zeros((2, 3)), np.broadcast_to(np.zeros(3), (2, 3))):
            evaluation_sums(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), reached, ge,
                            1.0)
    cem_refit(np.zeros((3, 4)), np.zeros(3), 2, np.zeros(4))
    near_box(lo, hi, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), 1.0)
    f = np.zeros((2, 3), dtype=np.float32)
    f32 = np.float32(1.0)
    pts, z32 = np.zeros((3, 2, 2), dtype=np.float32), np.zeros((3, 2), dtype=np.float32)
    for size in (1, 2):
        groups = particle_groups(pts, z32, 4.0, size)
        for only in (False, True):
            mi, hi, j, sp, rel, cv = safety_path(f, f, f, f + 1, f, f, f == 0, pts, z32, z32,
                                                 groups, f, f32, f32, f32, 2.0, 4.0, 8.0, 1.0,
                                                 only)
    dv = gap_deficits(hi, j, mi, sp, np.cos(rel), np.zeros((3, 2), dtype=np.float32), f, f32,
                      2.0, 8.0, 4.0, 6.0, 8.0, 1.0)
    safety_sums(mi, hi, j, dv, cv, np.full(2, 0.5), np.zeros((1, 2), dtype=np.bool_), 5.0, 2, 3)
    u_sum, _, ri, rk, start, ej, need, s, rel = safety_rows(
        f, f, f, f + 1, f, f, f == 0, pts, z32, z32, groups, f, f32, f32, f32, 2.0, 4.0, 8.0, 1.0,
        8.0, 4.0, 6.0, np.full(2, 0.5), np.zeros((1, 2), dtype=np.bool_), 5.0, np.ones((3, 2)),
        np.zeros((3, 2)), near_steps(np.zeros((3, 2)), np.ones((3, 2)), *np.zeros((4, 3)), 1.0))
    safety_finish(u_sum, ri, rk, start, ej, need, s, np.cos(rel), z32, f, np.full(2, 0.5), f32,
                  2.0, 8.0, 4.0, 6.0, 8.0, 1.0, 5.0)
    cos_tol()
    zn, un = draw_normals(np.random.default_rng(0), 2, 3, 1, True)
    draw_normals(np.random.default_rng(0), 2, 3, 1, False)
    st0 = pcg64_state(np.random.default_rng(0))  # None without the ziggurat tables
    if st0 is not None:
        draw_pcg64(st0, 2, 3, 1, True)
    controls(p, zn[0], 1.0, 0.1, True, 1.0, 1.0, 0.2, 8.0, 1.2, 0.6)
    libm_slip(np.zeros(2))
    libm_tan(np.zeros(2))
    libm_arctan(np.zeros(2))
    libm_arcsin(np.zeros(2))
    libm_arctan2(np.zeros(2), np.ones(2))
    log_likelihood(np.zeros(4), p, np.ones(4))
    for r in (row, row[:0]):
        state_compliance(0.0, 0.0, 0.0, 10.0, seg, r, np.zeros(len(r)), 100.0, 4.2, 1.7, 0.5,
                         3.0, 8.0, 1e-3, 1e-5)
    route_following(np.zeros(5), np.zeros((2, 2)), np.ones((2, 2)), np.zeros(2), np.zeros(2),
                    blocks, 1, np.ones(2), np.zeros((2, 3)), np.full(2, np.nan), 3, 0.2, 1.3, 10.0, 2.0,
                    0.4, 1.0, 0.5, 2.0, 8.0, 1.22, 0.6, 8.0)
    for r in (row, row[:0]):
        predict_step(p, z, z, z, z, un[0], zn[0], 1.0, 0.1, False, 1.0, 1.0, 1.2, 0.6, 0.2, 1.0, 2, 4.2,
                     1.7, seg, r, np.zeros(len(r)), 100.0, 0.5, 3.0, 8.0, 1e-3, 1e-5, 1.0, 8.0)
        transition_step(p, z, z, z, z, un[0], 0.2, 1.0, 2, 4.2, 1.7, seg, r, np.zeros(len(r)), 100.0,
                        0.5, 3.0, 8.0, 1e-3, 1e-5, 1.0, 8.0)
        candidate_step(p, z, z, z, z, 0.2, 1.0, 2, 4.2, 1.7, seg, r, np.zeros(len(r)), 100.0,
                       0.5, 3.0, 8.0, 1e-3, 1e-5, 1.0, 8.0)
        if st0 is None:
            continue
        predict(p, st0.copy(), 2, 3, 1.0, 0.1, False, 1.0, 1.0, 1.2, 0.6, 0.2, 1.0,
                2, 4.2, 1.7, seg, r, np.zeros(len(r)), 100.0, 0.5, 3.0, 8.0, 1e-3, 1e-5, 1.0, 8.0)
        candidates(p, st0.copy(), 3, 1.0, 0.1, False, 1.0, 1.0, 1.2, 0.6, 0.2, 1.0,
                   2, 4.2, 1.7, seg, r, np.zeros(len(r)), 100.0, 0.5, 3.0, 8.0, 1e-3, 1e-5, 1.0,
                   8.0)
