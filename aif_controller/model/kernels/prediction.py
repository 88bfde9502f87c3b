"""The norm-conditioned transition model in compiled code (``belief.candidates``,
``belief.predict``) and the belief's observation likelihood.

One call of :func:`transition_step` does, for every particle, what the draw of one candidate
does: step its ``M`` control candidates with the bicycle model, judge each candidate and its
look-ahead states against the lane-keeping and right-of-way norms (:mod:`.norms`), and draw
one candidate in proportion to its score. :func:`candidate_step` returns every candidate and its
score instead (the belief update needs them all). One call of :func:`predict` computes a whole
prediction and :func:`candidates` a belief update's candidates, drawing numpy's numbers
themselves from the state of its PCG64 generator (:mod:`.rng`).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from .libm import _slip, _slip1
from .frame import _wrap
from .rng import _draw
from .norms import _scores, _stop_gap



class Norms(NamedTuple):
    """The transition model's parameters (``params.DriverParams.kernel``; docs/model.md,
    "Transition model"): ``m`` candidates per particle, the steering rate's and angle's limits
    ``w_lim`` (rad/s), ``steer_lim`` (rad), the step ``dt`` (s), the look-ahead's step ``la_dt``
    (s) and its ``n_la`` states, ``cos_aligned`` of the alignment with a lane, the right of
    way's ``comfort`` and ``max_decel`` (m/s^2), the compliances ``p_marg``, ``p_gross`` and
    the acceleration limit ``a_max`` (m/s^2)."""

    m: int
    w_lim: float
    steer_lim: float
    dt: float
    la_dt: float
    n_la: int
    cos_aligned: float
    comfort: float
    max_decel: float
    p_marg: float
    p_gross: float
    a_max: float


class Vehicle(NamedTuple):
    """One vehicle's side of the transition model (``belief.Transition``): its ``length`` and
    ``width`` (m), its norm context's arrays ``seg``, ``row``, ``row_s0`` and ``stop_s`` (m)
    (:mod:`.norms`) and the trust ``cap`` on every score."""

    length: float
    width: float
    seg: np.ndarray
    row: np.ndarray
    row_s0: np.ndarray
    stop_s: float
    cap: float


@njit(cache=True)
def controls(p, z, sigma_accel, sigma_steer_rate, steer_walk, accel_decay, steer_decay, dt, a_lim,
             w_lim, steer_lim):
    """The controls of the candidates of particles ``p`` (P, 7) from standard normals ``z``
    (2, P, M): ``a``, ``w`` (P, M) clipped to ``a_lim``, ``w_lim`` and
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
    draws that pick one candidate per particle (``numpy.cumsum`` order,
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


@njit(cache=True, inline="always")
def _norm_action(p, a, row, row_s0, stop_s, length, a_max):
    """The norm's own action (docs/model.md, "Transition model"): where the front of particle ``i`` of ``p`` (P, 7) is before
    the stop line (``row`` not empty), its first candidate's acceleration ``a[i, 0]`` is the
    constant deceleration that stops it there, at most ``a_max``."""
    for i in range(p.shape[0]):
        gap = _stop_gap(p[i, 0], p[i, 1], row, row_s0, stop_s, length)
        if gap > 0:
            v = max(p[i, 3], 0.0)
            a[i, 0] = max(-(v * v) / (2.0 * gap), -a_max)


@njit(cache=True)
def predict(p, st, horizon, walk, norms, vehicle):
    """The predictions (P, H) of ``horizon`` norm-conditioned steps of particles ``p`` (P, 7)
    with ``m`` candidates each, in one call: per step the controls (:func:`controls`), the
    norm's own action (:func:`_norm_action`) and :func:`transition_step` (arguments as theirs),
    drawing each step's numbers from the PCG64 state ``st`` (:func:`.rng.pcg64_state`) when the
    step needs them, in numpy's order: per step the normals of the accelerations (P, M), then
    those of the steering rates (P, M), each in row-major order, then the P uniforms that pick
    one candidate per particle. ``walk``: ``(sigma_accel, sigma_steer_rate, steer_walk,
    accel_decay, steer_decay)`` of :func:`controls`; ``norms``: the :class:`Norms` record;
    ``vehicle``: the :class:`Vehicle` record."""
    sigma_accel, sigma_steer_rate, steer_walk, accel_decay, steer_decay = walk
    m, w_lim, steer_lim, dt, la_dt, n_la = (norms.m, norms.w_lim, norms.steer_lim, norms.dt,
                                             norms.la_dt, norms.n_la)
    cos_aligned, comfort, max_decel = norms.cos_aligned, norms.comfort, norms.max_decel
    p_marg, p_gross, a_max = norms.p_marg, norms.p_gross, norms.a_max
    length, width, seg, row, row_s0, stop_s, cap = vehicle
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
def candidates(p, st, walk, norms, vehicle):
    """``belief.candidates`` in one call (its draws, controls, the norm's action, the slip
    angles of the C library as in :func:`predict`, and :func:`candidate_step`): ``states``
    (P, M, 7) and ``score`` (P, M); the arguments as :func:`predict`'s."""
    sigma_accel, sigma_steer_rate, steer_walk, accel_decay, steer_decay = walk
    m, w_lim, steer_lim, dt, la_dt, n_la = (norms.m, norms.w_lim, norms.steer_lim, norms.dt,
                                             norms.la_dt, norms.n_la)
    cos_aligned, comfort, max_decel = norms.cos_aligned, norms.comfort, norms.max_decel
    p_marg, p_gross, a_max = norms.p_marg, norms.p_gross, norms.a_max
    length, width, seg, row, row_s0, stop_s, cap = vehicle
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
