"""The policy search's pieces (docs/model.md, Policy search and surprise; Epistemic value,
EFE): a policy's expected free energy ``G = -sum_tau (g_prag + alpha g_epist)``, candidates as
a reference plus offsets interpolated linearly between evenly spaced knots, clipped to the
actuation limits, and the cross-entropy loop."""
from __future__ import annotations

import numpy as np

from . import collision, kinematics, motor, preferences, safety, ttc
from .kinematics import ACCEL, STEER_RATE


def evaluate(state, policies, ego, others, g_epist, params, tied=None):
    """``g_prag`` (M, H) and ``G`` (M,) of policies (M, H, 2) from the ego's state (5,): the
    accelerations executed through the motor limits from ``ego.pedals``, the ego's steps with
    its grip, and the ego, collision, safety and inverse-TTC terms (the safety path on the
    route lane's curvature) of the states; ``g_epist`` (H,) the epistemic value of each step; ``tied``
    (M, H), if given, as :func:`.preferences.lane_term`'s. (A route end within reach is not
    modelled here.)"""
    if ego.route_end is not None:
        raise NotImplementedError("the reference evaluates egos without a route end in reach")
    pedals = ego.pedals
    accel, _, _ = motor.motor_filter(policies[..., 0], pedals.accel, pedals.side, pedals.held,
                                     params.pedal_hold_accel, params.pedal_hold_time,
                                     params.jerk_max, params.dt)
    done = np.stack([accel, policies[..., 1]], axis=-1)
    traj = np.array([kinematics.rollout(state, a[:, 0], a[:, 1], params.dt, ego.wheelbase,
                                        kinematics.EGO_GRIP) for a in done])
    g_ego, kappa = preferences.ego_terms(ego, traj, done, params, tied=tied)
    g_coll, _ = collision.collision_terms(traj, ego.length, ego.width, others, params)
    g_safe = safety.safety_terms(traj, ego.length, ego.width, ego.v_des, others, params,
                                 kappa=kappa, actions=done)
    g_ttc = ttc.inverse_ttc_terms(traj, ego.length, ego.width, others, params)
    g_prag = g_ego + g_coll + g_safe + g_ttc
    efe = -(g_prag + params.epistemic_weight * np.asarray(g_epist)[None]).sum(axis=1)
    return g_prag, efe


def knot_weights(horizon: int, knots: int) -> np.ndarray:
    """(H, K): step ``t``'s weights of the knots at ``q (H - 1) / (K - 1)``, the two around it
    linear in the distance (one knot: all 1)."""
    w = np.zeros((horizon, knots))
    if knots == 1:
        w[:] = 1.0
        return w
    gap = (horizon - 1) / (knots - 1)
    for t in range(horizon):
        for q in range(knots):
            w[t, q] = max(0.0, 1.0 - abs(t - q * gap) / gap)
    return w


def knot_policies(reference, knots: int, z) -> np.ndarray:
    """Candidates (S, H, 2): ``reference`` (H, 2) plus the knot offsets ``z`` (S, K, 2)."""
    h = len(reference)
    w = knot_weights(h, knots)
    out = np.empty((len(z), h, 2))
    for i, zi in enumerate(z):
        for t in range(h):
            da = sum(w[t, q] * zi[q, 0] for q in range(knots))
            dw = sum(w[t, q] * zi[q, 1] for q in range(knots))
            out[i, t, 0] = min(max(reference[t, 0] + da, -ACCEL), ACCEL)
            out[i, t, 1] = min(max(reference[t, 1] + dw, -STEER_RATE), STEER_RATE)
    return out


def cem_search(score, mu, sd, floor, iterations: int, samples: int, elites: int, rng,
               first=None):
    """Each iteration draws ``samples`` offsets ``z ~ N(mu, sd^2)`` (in the first, sample 0 is
    ``first``), scores them (``score(z)`` -> candidates, G), keeps the best candidate seen
    (the earlier on a tie) and refits ``mu`` and ``sd`` (never below ``floor``) to the
    ``elites`` samples of lowest G. Returns the best candidate and its G."""
    best, best_g = None, np.inf
    mu, sd = np.array(mu, float), np.array(sd, float)
    for it in range(iterations):
        z = mu + sd * rng.standard_normal((samples,) + mu.shape)
        if it == 0 and first is not None:
            z[0] = first
        cand, g = score(z)
        ranked = sorted(range(samples), key=lambda i: (g[i], i))
        if g[ranked[0]] < best_g:
            best, best_g = cand[ranked[0]], float(g[ranked[0]])
        el = z[ranked[:elites]]
        mu = el.sum(axis=0) / elites
        sd = np.maximum(np.sqrt(((el - mu) ** 2).sum(axis=0) / elites), floor)
    return best, best_g
