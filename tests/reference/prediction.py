"""The norm-conditioned transition of another vehicle and its predictions (docs/model.md,
Belief and Transition model), drawn from numpy's own generator in the order the kernels draw.

Per step and particle ``(x, y, theta, v, delta, a, omega)``: ``M_n`` candidate controls
``a' = clip(decay_a a + sigma_a z_a)``, ``omega' = clip(omega + sigma_w z_w)`` (without the
steering walk ``omega'`` is drawn around ``-(1 - decay_d) delta / dt``); where a stop line is
owed (and trust is not lost) the first candidate brakes at ``v^2 / (2 gap)`` instead; each is
stepped with the bicycle model (wheelbase = the vehicle's length) and scored
``min(cap, p_n)`` over the state it reaches and, with ``norm_lookahead``, the two states
``norm_lookahead / 2`` apart that holding its acceleration and steering angle leads to; one is
kept in proportion to its score. The random numbers of a step: the normals (2, P, M), then the
uniforms (P,) of the pick.
"""
from __future__ import annotations

import math

import numpy as np

from . import kinematics as kin
from . import norms
from .geometry import wrap


def step_sigmas(params, scale: float):
    """The per-step spreads of the control walks: ``sigma sqrt(dt / T)``, times ``scale``."""
    return (params.belief_sigma_accel * scale * math.sqrt(params.dt / params.accel_walk_time),
            params.belief_sigma_steer_rate * scale * math.sqrt(params.dt / params.steer_walk_time))


def controls(particles, z, sigma_a, sigma_w, steer_walk, accel_decay, steer_decay, dt):
    """The candidates' controls ``a``, ``w`` (P, M) from normals ``z`` (2, P, M)."""
    p = np.asarray(particles, float)
    a0 = accel_decay * p[:, 5, None]
    w0 = p[:, 6, None] if steer_walk else -(1.0 - steer_decay) * p[:, 4, None] / dt
    a = np.clip(a0 + sigma_a * z[0], -kin.ACCEL, kin.ACCEL)
    w = np.clip(w0 + sigma_w * z[1], -kin.STEER_RATE, kin.STEER_RATE)
    return a, w


def norm_action(road, ctx, particles, a, cap, params) -> None:
    """The first candidate's acceleration where a stop line is owed: ``-v^2 / (2 gap)``."""
    if not len(ctx.row_segs) or not cap > params.norm_p_gross:
        return
    gap = norms.stop_gap(road, ctx.row_segs, ctx.stop_s, particles, ctx.length)
    for i, g in enumerate(gap):
        if g > 0:
            v = max(particles[i, 3], 0.0)
            a[i, 0] = max(-v * v / (2.0 * g), -kin.ACCEL)


def scored_candidates(road, ctx, cap, particles, a, w, params):
    """States (P, M, 7) and scores (P, M) of the candidate controls ``a``, ``w`` (P, M)."""
    n, m = a.shape
    length, dt = ctx.length, params.dt
    states = np.empty((n, m, 7))
    judged = []
    for i in range(n):
        for j in range(m):
            s = kin.step(particles[i], a[i, j], w[i, j], dt, length)
            states[i, j, :5], states[i, j, 5], states[i, j, 6] = s, a[i, j], w[i, j]
            seq = [s]
            if params.norm_lookahead > 0:
                for _ in range(2):  # acceleration and steering angle held
                    seq.append(kin.step(seq[-1], a[i, j], 0.0, 0.5 * params.norm_lookahead, length))
            judged.append(seq)
    if cap <= params.norm_p_gross:
        return states, np.full((n, m), float(cap))
    flat = np.array([s for seq in judged for s in seq])
    p = norms.compliance(road, ctx, flat, params).reshape(n, m, -1)
    return states, np.minimum(p.min(axis=2), cap)


def pick(scores, u) -> np.ndarray:
    """The index (P,) of one column per row of ``scores`` (P, M), in proportion to them, by
    the uniforms ``u`` (P,): the first column whose running sum reaches ``u`` times the row's."""
    out = np.empty(len(scores), dtype=int)
    for i, row in enumerate(scores):
        total = 0.0
        run = []
        for x in row:
            total += x
            run.append(total)
        target = u[i] * total
        k = 0
        while k < len(row) - 1 and run[k] < target:
            k += 1
        out[i] = k
    return out


def candidates(road, ctx, cap, particles, rng, sigma_a, sigma_w, params, steer_walk=True,
               accel_decay=1.0, steer_decay=1.0):
    """One step's candidates: states (P, M, 7) and scores (P, M)."""
    n, m = len(particles), params.norm_candidates
    z = rng.standard_normal((2, n, m))
    a, w = controls(particles, z, sigma_a, sigma_w, steer_walk, accel_decay, steer_decay, params.dt)
    norm_action(road, ctx, particles, a, cap, params)
    return scored_candidates(road, ctx, cap, particles, a, w, params)


def transition(road, ctx, cap, particles, rng, sigma_a, sigma_w, params, **walk):
    """One norm-conditioned step (P, 7) -> (P, 7)."""
    states, scores = candidates(road, ctx, cap, particles, rng, sigma_a, sigma_w, params, **walk)
    u = rng.random(len(particles))
    return states[np.arange(len(particles)), pick(scores, u)]


def predict(road, ctx, cap, particles, horizon, params, rng):
    """Predictions (P, H, 7) over ``horizon`` steps with the predictions' walk: spreads scaled
    by ``prediction_noise_scale``, the steering rate drawn around zero unless
    ``prediction_steering = "walk"``, the acceleration decaying with
    ``prediction_accel_decay_time`` and, once trust is lost (``cap <= norm_p_gross``), the
    steering angle with ``prediction_steer_decay_time``."""
    sa, sw = step_sigmas(params, params.prediction_noise_scale)
    tau_a, tau_d = params.prediction_accel_decay_time, params.prediction_steer_decay_time
    walk = dict(steer_walk=params.prediction_steering == "walk",
                accel_decay=math.exp(-params.dt / tau_a) if tau_a > 0 else 1.0,
                steer_decay=(math.exp(-params.dt / tau_d)
                             if tau_d > 0 and cap <= params.norm_p_gross else 1.0))
    p = np.asarray(particles, float)
    out = np.empty((len(p), horizon, 7))
    for k in range(horizon):
        p = transition(road, ctx, cap, p, rng, sa, sw, params, **walk)
        out[:, k] = p
    return out


def log_likelihood(obs, particles, params) -> np.ndarray:
    """(P,) ``log p(o | s)`` up to a constant of the Gaussian observation of (x, y, theta, v),
    the heading's residual wrapped."""
    sd = (params.obs_sigma_pos, params.obs_sigma_pos, params.obs_sigma_heading,
          params.obs_sigma_speed)

    out = np.empty(len(particles))
    for i, s in enumerate(particles):
        r = [obs[0] - s[0], obs[1] - s[1], wrap(obs[2] - s[2]), obs[3] - s[3]]
        out[i] = -0.5 * sum((r[q] / sd[q]) ** 2 for q in range(4))
    return out
