"""The safety term of ``g_prag`` (docs/model.md, "Safety preference"): the gap the ego would keep to
each predicted particle if both braked, its deficit against ``safety_min_gap``, and the
standstill a predicted contact ends the trip in.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels
from .collision import _finite_weights, _none_collided
from .ego import EgoModel, Other
from .params import DriverParams


def _path_circle(ego_traj, wheelbase: float, kappa=None):
    """The path ahead of each state of ``ego_traj`` (..., 5) against which the safety test
    measures a particle: its start ``x0``, ``y0``, heading ``th`` with its cosine and sine, and
    curvature, each (...).

    The path is the circle the ego drives with its current steering angle (curvature
    ``kappa = sin(beta) / l_r``, ``l_r = wheelbase / 2``, ``beta = atan(tan(delta) / 2)``, a
    straight line at ``delta = 0``), or where ``kappa`` (broadcasting like ``ego_traj[..., 0]``)
    is finite, the circle of that curvature: the route lane's, so that the path follows the lane
    rather than a steering angle that overshoots it. A point's arc length ``s`` along it and
    signed lateral offset ``d`` (+ left) are computed by :func:`.kernels.safety_path`; it is
    False beyond the half circle.
    """
    x0, y0, th, delta = (ego_traj[..., i] for i in (0, 1, 2, 4))
    if kappa is not None and np.shape(kappa) == delta.shape:
        # the steering angle's curvature only where the state is off the route (elementwise,
        # so the same values as over every state)
        kap = np.asarray(kappa).astype(np.result_type(delta, 0.5 * wheelbase))
        off = ~np.isfinite(kap)
        if off.any():
            kap[off] = np.sin(np.arctan(0.5 * np.tan(delta[off]))) / (0.5 * wheelbase)
        return x0, y0, th, np.cos(th), np.sin(th), kap
    k_steer = np.sin(np.arctan(0.5 * np.tan(delta))) / (0.5 * wheelbase)
    kappa = k_steer if kappa is None else np.where(np.isfinite(kappa), kappa, k_steer).astype(k_steer.dtype)
    return x0, y0, th, np.cos(th), np.sin(th), kappa


@dataclass(frozen=True)
class EgoPath:
    """The ego's side of the safety test, shared by every vehicle: the path of each of its
    states (M, H) as :func:`_path_circle` gives it, in single precision and contiguous, as
    :func:`.kernels.safety_path` reads it (``x0``, ``y0``, ``th``, ``c``, ``sn``, ``kappa``,
    ``straight`` where ``|kappa| < 1e-9``, the speeds ``ve``), and the box of its positions
    at each step ``lo``, ``hi`` (H, 2) and its top speed ``v_max``, in double precision."""

    x0: np.ndarray
    y0: np.ndarray
    th: np.ndarray
    c: np.ndarray
    sn: np.ndarray
    kappa: np.ndarray
    straight: np.ndarray
    ve: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    v_max: float


def _ego_path(ego_traj, ego_len: float, p: DriverParams, kappa=None, wheelbase=None,
              box=None) -> EgoPath:
    """The :class:`EgoPath` of ego states (M, H, 5); ``kappa`` (M, H) and ``wheelbase`` (m,
    None: ``wheelbase_ratio`` times ``ego_len``) as in :func:`safety_terms`; ``box``: their
    :func:`.kernels.ego_box` where the caller has it."""
    if wheelbase is None:
        wheelbase = p.wheelbase_ratio * ego_len
    lo, hi, v_max = (kernels.ego_box(np.ascontiguousarray(ego_traj, dtype=float)) if box is None
                     else box)
    if (kappa is not None and type(wheelbase) is float and np.ndim(ego_traj) == 3
            and np.shape(kappa) == np.shape(ego_traj)[:2]):
        # the casts in one compiled pass (:func:`.kernels.ego_path`); a Python float wheelbase
        # keeps the steering angle's curvature in single precision, as below
        out, straight, off = kernels.ego_path(np.ascontiguousarray(ego_traj, dtype=float),
                                              np.ascontiguousarray(kappa, dtype=float))
        x0, y0, th, ve, kap = out[0], out[1], out[2], out[3], out[4]
        if len(off):
            delta = out[5].reshape(-1)[:len(off)].copy()  # (a fresh array, as delta[off] was)
            # the steering angle's curvature where the state is off the route, as below
            k_off = np.sin(np.arctan(0.5 * np.tan(delta))) / (0.5 * wheelbase)
            kap.reshape(-1)[off] = k_off
            straight.reshape(-1)[off] = np.abs(k_off) < 1e-9
        # numpy's single-precision cosine and sine (vectorised, not the C library's)
        return EgoPath(x0, y0, th, np.cos(th), np.sin(th), kap, straight, ve, lo, hi, v_max)
    # single precision: half the memory traffic; positions of a net a few km across keep mm
    e32 = np.asarray(ego_traj, dtype=np.float32)
    k = None if kappa is None else np.asarray(kappa, dtype=np.float32)[:, :, None]
    # the path of every ego state, as _path_circle computes it over (M, H, P)
    x0, y0, th, c, sn, kap = (np.ascontiguousarray(a[..., 0]) for a in
                              _path_circle(e32[:, :, None, :], wheelbase, k))
    return EgoPath(x0, y0, th, c, sn, kap, np.abs(kap) < 1e-9, np.ascontiguousarray(e32[:, :, 3]),
                   lo, hi, v_max)


def _particles(traj, m: int, p: DriverParams) -> tuple:
    """The particles ``traj`` (P, H, >= 4) as :func:`.kernels.safety_path` reads them: their
    positions (H, P, 2), headings and speeds (H, P) in single precision and their
    :func:`.kernels.particle_groups` (groups of ``SAFETY_GROUP`` for M >= 8 ego policies, else
    one); then the cosines and sines (H, P) of the headings in double precision
    (:func:`.kernels.safety_rows`)."""
    t32 = np.asarray(traj, dtype=np.float32)
    pts = np.ascontiguousarray(t32[:, :, :2].transpose(1, 0, 2))
    o_speed = np.ascontiguousarray(t32[:, :, 3].T)
    heading = np.ascontiguousarray(t32[:, :, 2].T)
    size = kernels.SAFETY_GROUP if m >= 8 else max(len(t32), 1)
    h64 = heading.astype(float)
    groups = kernels.particle_groups(pts, o_speed, p.kernel.safety.a_min, size)
    h_cos, h_sin = np.cos(h64), np.sin(h64)
    return pts, heading, o_speed, groups, h_cos, h_sin


def _vehicle_particles(o: Other, step_slice: slice, m: int, p: DriverParams) -> tuple:
    """:func:`_particles` of ``o``'s predictions at the steps ``step_slice``, kept with ``o``:
    a policy search looks at the same particles in every iteration."""
    key = (step_slice.start, step_slice.stop, step_slice.step, m >= 8, p.kernel.safety.a_min)
    out = o.cache.get(key)
    if out is None:
        # each step's arrays and groups are the step's alone: those of the whole horizon,
        # sliced, are the slice's (computed whole for one group a step, which costs little more)
        whole = (None, None, None) + key[3:]
        full = o.cache.get(whole)
        if full is None and m < 8:
            full = o.cache[whole] = _particles(o.traj, m, p)
        out = o.cache[key] = (_particles(o.traj[:, step_slice], m, p) if full is None
                              else _sliced(full, step_slice))
    return out


def _sliced(parts: tuple, steps: slice) -> tuple:
    """:func:`_particles`'s arrays at the horizon steps ``steps`` (the first axis of each)."""
    cut = (lambda a: np.ascontiguousarray(a[steps]))
    pts, heading, speed, groups, h_cos, h_sin = parts
    return (cut(pts), cut(heading), cut(speed), (groups[0], *map(cut, groups[1:])), cut(h_cos),
            cut(h_sin))


def _near(path: EgoPath, ego_len, ego_wid, o_len, o_wid, groups, p: DriverParams,
          steps: bool = False):
    """False where no particle comes within reach of the box of the ego's states at any step
    (the circle of each step's particles against that box, ``kernels.particle_groups``): the
    distance less the half sizes, the lateral margin, ``safety_min_gap`` and both stopping
    distances (with a relative margin of 1e-4); then no pair has a deficit or a contact.
    ``steps``: the test at each step instead, (H,) bool (:func:`.kernels.near_steps`)."""
    step = groups[3]
    sx, sy, srad, sreach = (step[:, c] for c in (kernels.GRP_X, kernels.GRP_Y,
                                                kernels.GRP_RAD, kernels.GRP_REACH))
    reach = (0.5 * (ego_len + o_len + ego_wid + o_wid) + p.safety_lateral_margin + p.safety_min_gap
             + _stop_distance(path.v_max, p.safety_brake, p.safety_response_time))
    test = kernels.near_steps if steps else kernels.near_box
    return test(path.lo, path.hi, sx, sy, srad, sreach, reach)


def _stop_distance(v: float, decel: float, response: float) -> float:
    return v * response + v * v / (2.0 * decel)


def _safety_values(path: EgoPath, ego_len, ego_wid, o: Other, step_slice: slice,
                   p: DriverParams, contact_only: bool = False):
    """The pairs of :func:`_safety_pairs` of the ego's states and ``o``'s particles at the
    steps ``step_slice`` that may have a deficit or a contact (every other pair has neither):
    ego-state indices ``mi``, ``hi`` into (M, H), particle indices ``j`` and their deficits
    (float32) and contacts (N,), in row-major order; none where the vehicle is out of reach
    (:func:`_near`). ``contact_only``: the pairs in contact alone, and no deficits (None)."""
    parts = _vehicle_particles(o, step_slice, path.x0.shape[0], p)
    if not _near(path, ego_len, ego_wid, o.length, o.width, parts[3], p):
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty, np.zeros(0, dtype=np.float32), np.zeros(0, dtype=bool)
    return _safety_pairs(path, ego_len, ego_wid, parts, o.length, o.width, p, contact_only)


def _safety_sums(path: EgoPath, ego_len, ego_wid, o: Other, step_slice: slice,
                 p: DriverParams, before):
    """The sums of :func:`.kernels.safety_sums` (``u_sum``, ``seen_sum``, each (M, H)) of the
    pairs of :func:`_safety_values`, with ``before`` (M or 1, P) the particles in contact
    before the first step; None where there is nothing to add (no pair, none in contact).
    Where numpy's single-precision cosine is as accurate as :func:`.kernels.safety_rows`
    assumes (:func:`.kernels.cos_tol`), the sums come straight from the pairs, with numpy's
    cosine only for the pairs it does not decide without it (:func:`.kernels.safety_finish`)."""
    weights, sizes = _safety_args(o, ego_len, ego_wid, p)
    rec = p.kernel.safety
    m, h = path.x0.shape
    parts = _vehicle_particles(o, step_slice, m, p)
    near = (_near(path, ego_len, ego_wid, o.length, o.width, parts[3], p, steps=True)
            if kernels.cos_tol() else None)
    if near is not None and near.any():
        pts, o_heading, o_speed, groups, h_cos, h_sin = parts
        u_sum, seen_sum, ri, rk, start, ej, need, s, rel = kernels.safety_rows(
            path.x0, path.y0, path.th, path.c, path.sn, path.kappa, path.straight, pts,
            o_heading, o_speed, groups, path.ve, *sizes, rec, weights, before, h_cos, h_sin,
            near)
        if len(ri):
            # numpy's single-precision cosine (a vectorised one, not the C library's)
            kernels.safety_finish(u_sum, ri, rk, start, ej, need, s, np.cos(rel), o_speed,
                                  path.ve, weights, sizes[0], rec)
        return u_sum, seen_sum
    mi, hi, pj, dv, cv = _safety_values(path, ego_len, ego_wid, o, step_slice, p)
    if len(mi) == 0 and not before.any():
        return None
    return kernels.safety_sums(mi, hi, pj, dv, cv, weights, before, rec.scale, m, h)


def _safety_args(o: Other, ego_len, ego_wid, p: DriverParams) -> tuple:
    """What :func:`.kernels.safety_rows` and :func:`.kernels.safety_finish` read of ``o`` and
    the ego's size, kept with ``o`` (a policy search asks for the same in every iteration): its
    weights and the pair's ``(half_len, half_wid, lateral)`` (float32, :func:`_pair_sizes`)."""
    key = ("safety", ego_len, ego_wid, p.safety_lateral_margin)
    out = o.cache.get(key)
    if out is None:
        out = o.cache[key] = (np.ascontiguousarray(o.weights, dtype=float),
                              _pair_sizes(ego_len, ego_wid, o.length, o.width, p))
    return out


def _pair_sizes(ego_len, ego_wid, o_len, o_wid, p: DriverParams) -> tuple:
    """The half length and half width (float32, m) of the ego and another vehicle together,
    and the half width plus ``safety_lateral_margin``: who is in the ego's path."""
    half_wid = 0.5 * (ego_wid + o_wid)
    return (np.float32(0.5 * (ego_len + o_len)), np.float32(half_wid),
            np.float32(half_wid + p.safety_lateral_margin))


def _touched(ego_traj, ego: EgoModel, others: list[Other], params: DriverParams) -> list:
    """Per vehicle the (1, P) mask of the particles that the ego's states (1, h, 5) touch at
    some step of the safety test (:func:`_safety_pairs`) (``ego_traj`` at the first h predicted steps),
    from the pairs in contact alone."""
    h = ego_traj.shape[1]
    path = _ego_path(ego_traj, ego.length, params, wheelbase=ego.wheelbase) if others else None
    out = []
    for o in others:
        j = _safety_values(path, ego.length, ego.width, o, slice(0, h), params,
                           contact_only=True)[2]
        mask = np.zeros((1, o.traj.shape[0]), dtype=bool)
        mask[0, j] = True
        out.append(mask)
    return out


def _safety_pairs(path: EgoPath, ego_len, ego_wid, parts, o_len, o_wid, p: DriverParams,
                  contact_only: bool = False):
    """The safety preference's test at every predicted step: the deficits (m) and contacts of
    the pairs that may have either (:func:`.kernels.safety_path`): ego-state indices ``mi``,
    ``hi``, particle indices ``j`` and their deficits (float32) and contacts (N,), in row-major
    order; every other pair has neither. ``parts``: the particles' :func:`_particles`.
    ``contact_only``: the pairs in contact alone, and no deficits (None).

    ``path``: the ego's predicted states (M, H); ``parts``: one vehicle's predicted particles
    (P, H). For a particle in the ego's path (:func:`_path_circle`; lateral offset
    within the half widths plus ``safety_lateral_margin``, not behind the ego), the ego holds its
    speed ``v_e`` for ``safety_response_time`` ``t_r`` and then brakes at ``safety_brake`` ``b``,
    while the particle, with speed ``v_o`` along the path (negative when it comes towards the
    ego), brakes at ``a = |a_OV,min|``: ``safety_decel_lead`` when it heads the ego's way
    (within 60°), ``safety_decel_oncoming`` when it heads against it, ``safety_decel_crossing``
    otherwise. ``deficit = max(0, safety_min_gap - min_t gap(t))``: 0 where the ego could still
    stop with the minimum gap left, or out of the path.

    The gap is piecewise quadratic in t and its minimum is exact: at t = 0, at the end (both
    stopped: ``gap0 + sign(v_o) v_o^2 / (2a) - v_e t_r - v_e^2 / (2b)``), or, when ``v_o > 0``
    and ``b > a``, where the speeds become equal with both braking,
    ``t2 = (v_e + b t_r - v_o) / (b - a)``. ``contact`` (M, H, P): in the path without the
    margin and with a gap ≤ 0 (touching). Computed in single precision (docs/model.md,
    "Safety preference").
    """
    pts, o_heading, o_speed, groups = parts[:4]
    sizes = _pair_sizes(ego_len, ego_wid, o_len, o_wid, p)
    mi, hi, j, s, rel, cv = kernels.safety_path(
        path.x0, path.y0, path.th, path.c, path.sn, path.kappa, path.straight, pts, o_heading,
        o_speed, groups, path.ve, *sizes, p.kernel.safety, contact_only)
    if contact_only:
        return mi, hi, j, None, cv
    # numpy's single-precision cosine (a vectorised one, not the C library's)
    dv = kernels.gap_deficits(hi, j, mi, s, np.cos(rel), o_speed, path.ve, sizes[0],
                              p.kernel.safety)
    return mi, hi, j, dv, cv


def safety_terms(ego_traj, ego_len: float, ego_wid: float, v_des: float, others: list[Other],
                 params: DriverParams, step_slice=slice(None), collided=None, kappa=None,
                 wheelbase=None, actions=None, box=None) -> np.ndarray:
    """Safety part of ``g_prag`` (M, H).

    ``g_safety * sum_i w_i u_i`` over every vehicle's particles, with
    ``u = min(1, deficit / safety_deficit_scale)`` (:func:`_safety_pairs`) and ``u = 1`` from a
    particle's first contact on: a collision does not end the violation. A collision also ends
    the trip: with ``q`` the probability that the ego has been in contact with some particle by
    step tau, the step's speed residual counts as a standstill's with probability ``q``, i.e.
    ``q * (speed_term(0) - speed_term(v))`` is added; a predicted crash does not drive on
    through the other vehicle at ``v_des``. With ``actions`` (M, h, 2), the actions leading to
    the states, their comfort residuals (:func:`.preferences.ego_terms`) count only in the futures
    without a contact: with ``q_H`` the probability of a contact by the horizon's last step,
    ``q_H * (g_accel + g_steer)`` is subtracted at every step, so that when a crash is
    predicted, braking that lowers the impact speed is not charged for.

    ``ego_traj`` (M, h, 5) holds the horizon steps ``step_slice`` of the predictions;
    ``collided``: per vehicle (M, P) or (1, P) masks of particles already in contact before its
    first step; ``kappa`` (M, h): the route lane's curvature at each state, NaN off the route
    (:func:`_path_circle`); ``wheelbase`` (m; None: ``wheelbase_ratio`` times ``ego_len``) gives
    the path's curvature where ``kappa`` is not finite; ``box``: the
    :func:`.kernels.ego_box` of ``ego_traj`` where the caller has it.
    """
    m, h = ego_traj.shape[:2]
    g = np.zeros((m, h))
    free = np.empty((m, h))  # probability of no contact so far
    free.fill(1.0)
    free0 = np.empty((m, 1))  # probability of no contact before the first step
    free0.fill(1.0)
    path = _ego_path(ego_traj, ego_len, params, kappa, wheelbase, box) if others else None
    for j, o in enumerate(others):
        before = (_none_collided(o) if collided is None
                  else np.ascontiguousarray(collided[j], dtype=bool))
        sums = _safety_sums(path, ego_len, ego_wid, o, step_slice, params, before)
        if sums is None:
            continue  # no deficit, no contact: nothing to add
        u_sum, seen_sum = sums
        kernels.safety_add(g, free, u_sum, seen_sum, float(params.g_safety))
        if collided is not None or not _finite_weights(o):
            # (with none collided and finite weights, a product of ones)
            free0 = free0 * (1.0 - np.minimum(before @ o.weights, 1.0))[:, None]
    # the standstill, and the actions' comfort residuals once the trip has ended
    kernels.safety_end(g, free, np.ascontiguousarray(free0, dtype=float),
                       np.ascontiguousarray(ego_traj, dtype=float),
                       np.zeros((0, h, 2)) if actions is None
                       else np.ascontiguousarray(actions, dtype=float),
                       float(v_des), params.kernel.comfort)
    return g
