"""Particle-filter belief about one other vehicle, and its norm-conditioned transition model.

A particle is ``(x, y, theta, v, delta, a, omega)``: the bicycle state of
:mod:`~aif_controller.model.kinematics` plus the controls that drive it. Observations are
``o = (x, y, theta, v)`` with independent Gaussian noise, or with ``observation_model =
"looming"`` the angles of :mod:`.looming` (its :class:`~.looming.LoomingObservation` gives the
likelihood and the initial particles).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from . import kernels
from .kinematics import wrap_angle
from .norms import NormContext
from .params import DriverParams
from .road import Road

#: below this log-likelihood of the best particle every weight underflows in double precision
LOG_UNDERFLOW = -700.0


@dataclass
class Belief:
    """``particles`` (P, 7), ``weights`` (P,) summing to 1, and the vehicle's size (m)."""

    particles: np.ndarray
    weights: np.ndarray
    length: float
    width: float

    def mean_state(self) -> np.ndarray:
        """Weighted mean (7,), the heading averaged on the circle."""
        w = self.weights
        m = w @ self.particles
        m[2] = np.arctan2(w @ np.sin(self.particles[:, 2]), w @ np.cos(self.particles[:, 2]))
        return m

    def observation_cov(self) -> np.ndarray:
        """Weighted covariance (4, 4) of the particles' observable part (x, y, theta, v)."""
        return weighted_cov(self.particles[:, :4], self.weights)


def obs_sigma(params: DriverParams) -> np.ndarray:
    """(4,) observation noise standard deviations of (x, y, theta, v)."""
    return np.array([params.obs_sigma_pos, params.obs_sigma_pos, params.obs_sigma_heading,
                     params.obs_sigma_speed])


def observe(true_state, params: DriverParams, rng: np.random.Generator) -> np.ndarray:
    """Sample an observation (4,) of a true state (>= 4,) from the observation model."""
    o = np.asarray(true_state[:4], float) + obs_sigma(params) * rng.standard_normal(4)
    o[2] = wrap_angle(o[2])
    o[3] = max(o[3], 0.0)
    return o


def init_belief(obs, params: DriverParams, rng: np.random.Generator, length: float,
                width: float, looming=None) -> Belief:
    """Particles spread around an observation (4,) by the observation noise; controls near zero.
    ``looming``: a :class:`~.looming.LoomingObservation` that draws the particles' observable
    part instead."""
    n = params.particles
    p = np.zeros((n, 7))
    if looming is not None:
        p[:, :4] = looming.draw(rng, n)
    else:
        p[:, :4] = obs[None] + obs_sigma(params) * rng.standard_normal((n, 4))
    p[:, 3] = np.maximum(p[:, 3], 0.0)
    p[:, 5] = params.jitter_accel * rng.standard_normal(n)
    p[:, 6] = params.jitter_steer_rate * rng.standard_normal(n)
    return Belief(p, np.full(n, 1.0 / n), length, width)


@dataclass(frozen=True)
class Transition:
    """The norm-conditioned transition model of one vehicle over one planning step (pymdp's ``B``).

    ``road``, ``ctx``: where the norms are scored; ``cap``: the trust cap on every candidate's
    score; ``sigma_accel`` (m/s^2), ``sigma_steer_rate`` (rad/s): the per-step spread of the
    controls' random walk (:func:`step_sigmas`); ``steer_walk``: the steering rate walks on
    (True) or is drawn around zero (False); ``accel_decay``: factor on the acceleration the walk
    starts from; ``steer_decay``: without ``steer_walk``, factor on the steering angle the walk
    starts from (1: held).
    """

    road: Road
    ctx: NormContext
    cap: float
    sigma_accel: float
    sigma_steer_rate: float
    params: DriverParams
    steer_walk: bool = True
    accel_decay: float = 1.0
    steer_decay: float = 1.0

    @functools.cached_property
    def vehicle(self) -> kernels.prediction.Vehicle:
        """The vehicle's side of the kernels' transition model, fixed over the planning step:
        its size, its norm context as flat arrays (its lane segments, its stop-line lane) and
        the trust cap."""
        seg, row_arr, row_s0 = self.ctx.arrays(self.road)
        return kernels.prediction.Vehicle(float(self.ctx.length), float(self.ctx.width), seg,
                                          row_arr, row_s0, float(self.ctx.stop_s),
                                          float(self.cap))


def candidates(model: Transition, particles, rng: np.random.Generator):
    """The ``M_n`` norm-scored control candidates of each particle (P, 7).

    Controls are drawn from the kinematic random walk ``a' ~ N(a, sigma_accel^2)``,
    ``omega' ~ N(omega, sigma_steer_rate^2)`` (the steering rate around zero with
    ``steer_walk=False``: a steering angle that is held rather than drifting; the acceleration's
    walk starts from ``accel_decay * a``, which with ``accel_decay < 1`` pulls it back towards
    constant speed unless the norms keep it) and stepped with
    the bicycle model. A candidate's score is ``min(p_n, cap)``, its compliance being that of the
    state it reaches and of the states it leads to within ``norm_lookahead`` seconds with its
    acceleration and steering angle held: judged one step ahead only, a vehicle drifting out of
    its lane cannot be told from one turning back into it.

    Returns ``(states (P, M, 7), score (P, M))``, in one call of :func:`.kernels.candidates`
    (the draws too: ``rng`` must be a PCG64 generator, :func:`.kernels.pcg64_state`).
    """
    st = kernels.pcg64_state(rng)
    out = kernels.candidates(np.ascontiguousarray(particles, dtype=float), st,
                             _control_args(model), model.params.kernel.norms, model.vehicle)
    kernels.set_pcg64_state(rng, st)
    return out


def _control_args(model: Transition) -> tuple:
    """The spread and the start of the controls' walk, as :func:`.kernels.candidates` and
    :func:`.kernels.predict` take them."""
    return (float(model.sigma_accel), float(model.sigma_steer_rate), bool(model.steer_walk),
            float(model.accel_decay), float(model.steer_decay))


def _pick(weights, rng: np.random.Generator) -> np.ndarray:
    """One column index per row of non-negative ``weights`` (P, M), in proportion to them."""
    cum = np.cumsum(weights, axis=1)
    u = rng.random(len(weights)) * cum[:, -1]
    return np.minimum((cum < u[:, None]).sum(axis=1), weights.shape[1] - 1)


def update(belief: Belief, obs, road: Road, ctx: NormContext, cap: float, params: DriverParams,
           rng: np.random.Generator, looming=None) -> tuple[Belief, bool]:
    """Bayesian update of ``belief`` with observation ``obs`` (4,). Returns ``(belief, reset)``.
    ``looming``: the :class:`~.looming.LoomingObservation` whose likelihood replaces the
    Gaussian one (``obs`` is then the state it suggests, :meth:`~.looming.LoomingObservation.state`).

    Each particle's ``M_n`` candidates are a Monte Carlo sample of the norm-conditioned
    transition; the observation is applied to all of them (the candidates serve as the proposal):
    a particle keeps one candidate with probability ``∝ min(p_n, cap) p(o | s')`` and its weight
    is multiplied by the candidates' mean ``min(p_n, cap) p(o | s') / mean min(p_n, cap)``, the
    estimate of ``p(o | particle)``. Weighting only the one candidate drawn by the norms would be
    the same posterior in the limit, but with 75 particles it collapses onto a few ancestors and
    loses track of the steering angle. Then resample systematically when the effective sample
    size falls below ``P / 2``, and jitter. When every weight underflows (the observation is
    impossible under the belief) the belief is reinitialised around ``obs`` and ``reset`` is True.
    """
    sa, sw = step_sigmas(params, 1.0)
    n = len(belief.particles)
    states, score = candidates(Transition(road, ctx, cap, sa, sw, params), belief.particles, rng)
    flat = states.reshape(-1, 7)
    loglik = (log_likelihood(obs, flat, params) if looming is None
              else looming.log_likelihood(flat)).reshape(score.shape)
    top = loglik.max()
    if not np.isfinite(top) or top < LOG_UNDERFLOW:
        return init_belief(obs, params, rng, belief.length, belief.width, looming), True
    joint = score * np.exp(loglik - top)  # (P, M)
    evidence = joint.sum(axis=1) / score.sum(axis=1)
    w = belief.weights * evidence
    if not w.sum() > 0:
        return init_belief(obs, params, rng, belief.length, belief.width, looming), True
    w /= w.sum()
    rows = np.arange(n)
    pick = _pick(np.where(joint.sum(axis=1, keepdims=True) > 0, joint, score), rng)
    pred = states[rows, pick]
    if 1.0 / np.sum(w * w) < 0.5 * len(w):
        pred = pred[systematic_resample(w, rng)]
        w = np.full(len(w), 1.0 / len(w))
        pred = regularise(pred, params, rng)
    return Belief(pred, w, belief.length, belief.width), False


def step_sigmas(params: DriverParams, scale: float) -> tuple[float, float]:
    """Per-step standard deviations of the controls' random walk.

    ``belief_sigma_accel`` and ``belief_sigma_steer_rate`` are the spread the controls reach
    after ``accel_walk_time`` and ``steer_walk_time`` seconds (1 s and 25 s by default) of a
    Wiener process, so one step of ``dt`` adds ``sigma * sqrt(dt / walk_time)``: the belief and
    the predictions do not change with the planning step.
    """
    return (params.belief_sigma_accel * scale * np.sqrt(params.dt / params.accel_walk_time),
            params.belief_sigma_steer_rate * scale * np.sqrt(params.dt / params.steer_walk_time))


def log_likelihood(obs, particles, params: DriverParams) -> np.ndarray:
    """(P,) log p(o | s) up to a constant, the heading difference wrapped (computed by
    :func:`.kernels.log_likelihood`)."""
    return kernels.log_likelihood(np.ascontiguousarray(obs, dtype=float),
                                  np.ascontiguousarray(particles, dtype=float),
                                  obs_sigma(params))



def systematic_resample(weights, rng: np.random.Generator) -> np.ndarray:
    """Indices (P,) of a systematic resample of normalised ``weights`` (P,)."""
    n = len(weights)
    positions = (rng.random() + np.arange(n)) / n
    cum = np.cumsum(weights)
    cum[-1] = 1.0
    return np.searchsorted(cum, positions, side="left")


def regularise(particles, params: DriverParams, rng: np.random.Generator) -> np.ndarray:
    """Add small Gaussian jitter so that resampled particles can leave the old support."""
    sd = np.array([params.jitter_pos, params.jitter_pos, params.jitter_heading, params.jitter_speed,
                   params.jitter_steer, params.jitter_accel, params.jitter_steer_rate])
    out = particles + sd * rng.standard_normal(particles.shape)
    out[:, 3] = np.maximum(out[:, 3], 0.0)
    return out


def predict(belief: Belief, road: Road, ctx: NormContext, cap: float, horizon: int,
            params: DriverParams, rng: np.random.Generator) -> np.ndarray:
    """Norm-conditioned predictions (P, H, 7) of every particle over the horizon.

    The random walk is scaled by ``prediction_noise_scale``. With ``prediction_steering =
    "hold"`` (the default) the steering rate is drawn around zero rather than walking on: the
    prediction expects a vehicle to hold its steering angle, as a human driver does; the
    acceleration keeps walking, so that the norms can make a prediction brake for a stop line,
    but decays towards zero with the time constant ``prediction_accel_decay_time`` where nothing
    holds it: a walk left alone would have a followed car stop or speed off within the horizon.
    Of a vehicle the ego no longer trusts (``cap <= norm_p_gross``: no norm holds its
    predictions) the held steering angle decays towards zero with the time constant
    ``prediction_steer_decay_time`` (:func:`steer_decay`).
    Predictions do not depend on the ego's policy, so one set serves every candidate policy of a
    planning step. The whole horizon is one call of :func:`.kernels.predict`, which draws from
    the state of the PCG64 generator ``rng`` (:func:`.kernels.pcg64_state`).
    """
    sa, sw = step_sigmas(params, params.prediction_noise_scale)
    steer_walk = params.prediction_steering == "walk"
    tau = params.prediction_accel_decay_time
    decay = float(np.exp(-params.dt / tau)) if tau > 0 else 1.0
    model = Transition(road, ctx, cap, sa, sw, params, steer_walk=steer_walk, accel_decay=decay,
                       steer_decay=steer_decay(cap, params))
    st = kernels.pcg64_state(rng)
    out = kernels.predict(np.ascontiguousarray(belief.particles, dtype=float), st, horizon,
                          _control_args(model), params.kernel.norms, model.vehicle)
    kernels.set_pcg64_state(rng, st)
    return out


def steer_decay(cap: float, params: DriverParams) -> float:
    """The factor (per step) on the steering angle of the predictions of a vehicle with trust
    cap ``cap`` (``docs/model.md``, Transition model): ``exp(-dt / prediction_steer_decay_time)``
    once trust is lost (``cap <= norm_p_gross``), else 1 (the angle is held, and the norms keep
    a trusted vehicle on its lane's curve); 1 also with ``prediction_steer_decay_time = 0``."""
    tau = params.prediction_steer_decay_time
    if tau <= 0 or cap > params.norm_p_gross:
        return 1.0
    return float(np.exp(-params.dt / tau))


def weighted_cov(x, w) -> np.ndarray:
    """Weighted covariance (d, d) of samples ``x`` (P, d) with weights ``w`` (P,) summing to 1."""
    mu = w @ x
    d = x - mu
    return (d * w[:, None]).T @ d
