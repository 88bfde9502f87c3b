"""The safety term: the pairwise gap deficit between the ego's path and every particle of
another vehicle's prediction, and its sums over particles (``safety.safety_terms``; docs/model.md,
"Safety preference").

Over 800 lines: the culling of particle groups (:func:`particle_groups`, :func:`near_steps`),
the pair geometry (:func:`safety_path`) and the deficit rows (:func:`safety_rows`,
:func:`safety_finish`) share their bounds and tolerances, which must agree with each other.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit



class Safety(NamedTuple):
    """The safety test's parameters (``params.DriverParams.kernel``; docs/model.md, "Safety
    preference"): ``min_gap`` (m), ``a_min`` the least of the three decelerations, ``brake``
    the ego's (m/s^2), ``response`` its response time (s), ``lead``, ``oncoming``,
    ``crossing`` the other vehicle's decelerations (m/s^2), ``lateral_margin`` (m), ``scale``
    the deficit of a full violation (m)."""

    min_gap: float
    a_min: float
    brake: float
    response: float
    lead: float
    oncoming: float
    crossing: float
    lateral_margin: float
    scale: float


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
    turn ``ang`` there, in single precision throughout (docs/model.md, "Safety preference").
    With ``(x, y)`` the particle in the frame of the ego state and ``kappa`` the path's
    curvature: ``u = 1 - kappa y``, ``d = (2 y - kappa (x^2 + y^2)) / (1 + hypot(u, kappa x))``,
    ``ang = atan2(kappa x, u)``, ``s = ang / kappa`` (``s = x`` on a straight line, ``st``,
    where ``u`` is 1 and ``d`` is ``y``); ``valid`` where ``u > 0`` (the near half circle)."""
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
    """``safety._near``'s test: whether at some step the circle of the particles (centre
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
                half_len, half_wid, lateral, rec, contact_only=False):
    """The pairs (ego state, particle) that the safety term needs, with their path coordinates
    in single precision (:func:`_pair_path`; ``hypot`` and ``atan2`` are the C library's).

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
    distance less ``|d|``).

    Over 80 lines as one loop: the culling of groups and of particles and the pair geometry
    share the loop's state (the ego state's path and the groups' bounds) on the hot path.
    """
    min_gap, a_min, brake, response = rec.min_gap, rec.a_min, rec.brake, rec.response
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
    """The least gap (float64) of one pair in the path over the braking manoeuvre
    (docs/model.md, "Safety preference"; single precision where its operands are, double
    where numpy would promote them): ``s``, ``cos_rel``, ``vo`` (the particle's speed
    along the path), ``ve``, ``half_len`` float32, the rest float64."""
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
def gap_deficits(oh, op, om, s, cos_rel, o_speed, ve, half_len, rec):
    """Deficits (N,) float32 of the pairs of :func:`safety_path` from the cosines ``cos_rel``
    (N,) of their ``rel``, the particles' speeds ``o_speed`` (H, P) and the ego's ``ve`` (M, H),
    float32: :func:`_gap_deficit` of each."""
    min_gap, b, tr = rec.min_gap, rec.brake, rec.response
    lead, oncoming, crossing = rec.lead, rec.oncoming, rec.crossing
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
                half_len, half_wid, lateral, rec, weights, collided, h_cos, h_sin, near):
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
    can count (their rows hold the particles in contact alone).

    Over 80 lines as one loop: the culling, the pair geometry and the row sums share about
    twenty values per ego state and particle group, which numba does not keep in registers
    across calls, and the pairs must be visited in the order of :func:`safety_path`.
    """
    min_gap, a_min, brake, response = rec.min_gap, rec.a_min, rec.brake, rec.response
    lead, oncoming, crossing, scale = rec.lead, rec.oncoming, rec.crossing, rec.scale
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
                  half_len, rec):
    """``u_sum`` (M, H) of the rows :func:`safety_rows` leaves, from the cosines ``cos_rel``
    (numpy's, float32) of its undecided pairs: each particle that counts in turn, in index
    order, ``u = min(deficit / scale, 1)`` (:func:`_gap_deficit`, float32) of an undecided pair
    and 1 of the others, as :func:`safety_sums` sums them."""
    min_gap, b, tr, scale = rec.min_gap, rec.brake, rec.response, rec.scale
    lead, oncoming, crossing = rec.lead, rec.oncoming, rec.crossing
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


@njit(cache=True)
def ego_path(traj, kappa):
    """The single-precision path arrays of ``safety._ego_path`` from the ego's states ``traj``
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
