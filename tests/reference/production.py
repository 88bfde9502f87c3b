"""The one door from the reference tests to the production code: one function per concept
that calls the package with the data a test feeds it. When the package's layout or its
kernels' signatures move, only this module changes."""
from __future__ import annotations

import numpy as np

from aif_controller.model import anchors as _anchors
from aif_controller.model import belief as _belief
from aif_controller.model import collision as _collision
from aif_controller.model import ego as _ego
from aif_controller.model import kernels as _kernels
from aif_controller.model import kinematics as _kinematics
from aif_controller.model import looming as _looming
from aif_controller.model import motor as _motor
from aif_controller.model import norms as _norms
from aif_controller.model import planner as _planner
from aif_controller.model import preferences as _preferences
from aif_controller.model import safety as _safety
from aif_controller.model import ttc as _ttc
from aif_controller.model.params import resolve_params
from aif_controller.model.road import Road
from aif_controller.model.rules import StopLine

#: the records the references read and the tests build
Other, EgoModel, NormContext, MotorState = (_ego.Other, _ego.EgoModel, _norms.NormContext,
                                            _motor.MotorState)


def default_params():
    """The driver's parameters at their defaults."""
    return resolve_params().driver


def road(path) -> Road:
    """A road read from a SUMO net file."""
    return Road.from_net_file(path)


def lane_frame(road, points, segs, kappa=None):
    """The distance (N, K) of points (N, 2) to segments ``segs`` (K,) (to the arcs through their
    ends with curvatures ``kappa`` (K,)) and the arc length (N, K) of their feet."""
    return road.frame(points, segs, kappa=kappa)


# -- kinematics and motor ---------------------------------------------------------------------
def bicycle_step(state, accel, steer_rate, dt, wheelbase, ego: bool):
    limits = _kinematics.EGO_LIMITS if ego else _kinematics.LIMITS
    return _kinematics.bicycle_step(state, accel, steer_rate, dt, wheelbase, limits)


def rollout(state, accel, steer_rate, dt, wheelbase, ego: bool):
    limits = _kinematics.EGO_LIMITS if ego else _kinematics.LIMITS
    return _kinematics.rollout(state, accel, steer_rate, dt, wheelbase, limits)


def motor_apply(accel, a_prev, side, held, params):
    """Executed accelerations (N, H) of commands (N, H) from one pedal state."""
    return _motor.apply(_motor.MotorState(a_prev, side, held), accel, params)


def executed_rollout(state, policies, ego, params):
    """A policy evaluation's executed policies (M, H, 2) and the ego's states (M, H, 5)."""
    done, traj, _ = _planner._executed_rollout(state, policies, ego, params)
    return done, traj


# -- norms and prediction ---------------------------------------------------------------------
def norm_context(segs, row_segs, stop_s, length, width):
    return _norms.NormContext(segs, row_segs, stop_s, length, width)


def state_compliance(road, ctx, state, params) -> float:
    return _norms.state_compliance(road, ctx, state, params)


def transition_model(road, ctx, cap, sigma_a, sigma_w, params, steer_walk, accel_decay,
                     steer_decay):
    return _belief.Transition(road, ctx, cap, sigma_a, sigma_w, params, steer_walk=steer_walk,
                              accel_decay=accel_decay, steer_decay=steer_decay)


def candidates(model, particles, rng):
    """States (P, M, 7) and scores (P, M)."""
    return _belief.candidates(model, particles, rng)


def transition(model, particles, rng):
    """One norm-conditioned step (P, 7): the package's one transition, a prediction of one
    step with the model's walk."""
    st = _kernels.pcg64_state(rng)
    out = _kernels.predict(np.ascontiguousarray(particles, dtype=float), st, 1,
                           _belief._control_args(model), model.params.kernel.norms,
                           model.vehicle)
    _kernels.set_pcg64_state(rng, st)
    return out[:, 0]


def predict(particles, road, ctx, cap, horizon, params, rng, length, width):
    b = _belief.Belief(particles, np.full(len(particles), 1.0 / len(particles)), length, width)
    return _belief.predict(b, road, ctx, cap, horizon, params, rng)


def log_likelihood(obs, particles, params):
    return _belief.log_likelihood(obs, particles, params)


def pcg64_draws(rng, n, m, steps, uniforms):
    """The compiled generator's normals (steps, 2, n, m) and uniforms, the state written back."""
    st = _kernels.pcg64_state(rng)
    z, u = _kernels.draw_pcg64(st, n, m, steps, uniforms)
    _kernels.set_pcg64_state(rng, st)
    return z, u


# -- preferences, collision, safety -----------------------------------------------------------
def ego_model(road, length, width, v_des, route_segs, road_segs, stop=None, off_route=None,
              pedals=None):
    kw = {} if pedals is None else {"pedals": pedals}
    return _ego.EgoModel(road, length, width, v_des, route_segs, road_segs, stop,
                         off_route=off_route, **kw)


def stop_line(point, direction, reason):
    """The ego's stop line at ``point`` across ``direction``, and why (``reason``)."""
    return StopLine(np.asarray(point, float), np.asarray(direction, float), reason)


def other(name, traj, weights, length, width):
    return _ego.Other(name, traj, weights, length, width)


def lane_term(ego, states, params, accel=None):
    """The lane, junction-standing and off-road terms (N,) and the route lane's curvature."""
    return _preferences.lane_term(ego, states, params, accel=accel)


def ego_terms(ego, states, actions, params, speed_weight=1.0):
    """The ego terms (...,) and the route lane's curvature (...,)."""
    return _preferences._ego_terms(ego, states, actions, params, speed_weight)


def collision_terms(ego_traj, ego_len, ego_wid, others, params, step_slice=slice(None),
                    already=None):
    return _collision.collision_terms(ego_traj, ego_len, ego_wid, others, params, step_slice,
                                      already)


def inverse_ttc_terms(ego_traj, ego_len, ego_wid, others, params, step_slice=slice(None)):
    return _ttc.inverse_ttc_terms(ego_traj, ego_len, ego_wid, others, params, step_slice)


def safety_deficit(ego_traj, ego_len, ego_wid, traj, o_len, o_wid, params, kappa=None):
    """Deficits (float32) and contacts (M, H, P) of every pair of ego states (M, H, 5) and
    particles ``traj`` (P, H, >= 4), scattered from the pairs the planner's test keeps."""
    mi, hi, j, dv, cv = _safety._safety_pairs(
        _safety._ego_path(ego_traj, ego_len, params, kappa), ego_len, ego_wid,
        _safety._particles(traj, len(ego_traj), params), o_len, o_wid, params)
    m, h, n = ego_traj.shape[0], ego_traj.shape[1], len(traj)
    deficit = np.zeros((m, h, n), dtype=np.float32)
    contact = np.zeros((m, h, n), dtype=bool)
    flat = (mi * h + hi) * n + j
    deficit.reshape(-1)[flat] = dv
    contact.reshape(-1)[flat] = cv
    return deficit, contact


def safety_terms(ego_traj, ego_len, ego_wid, v_des, others, params, step_slice=slice(None),
                 collided=None, kappa=None):
    return _safety.safety_terms(ego_traj, ego_len, ego_wid, v_des, others, params, step_slice,
                                collided, kappa)


def evaluate(state, policies, ego, others, g_epist, params):
    """A policy evaluation: ``g_prag`` (M, H) and ``efe`` (M,)."""
    ev = _planner.evaluate(state, policies, ego, others, g_epist, params)
    return ev.g_prag, ev.efe


# -- route following, search, looming ---------------------------------------------------------
def route_following(state, ego, params, specs):
    """Policies (A, H, 2) of specs ``(gain, offset, brake)``."""
    return _anchors.route_following_many(state, ego, params, specs)


ROUTE = dict(speed_gain=_anchors.SPEED_GAIN, brake_anchors=_anchors.BRAKE_ANCHORS)


def knot_policies(reference, knots, z, horizon):
    w = _planner.interpolation_matrix(horizon, knots)
    return _kernels.knot_policies(np.ascontiguousarray(reference, dtype=float), w,
                                  np.ascontiguousarray(z, dtype=float),
                                  float(_kinematics.LIMITS.accel),
                                  float(_kinematics.LIMITS.steer_rate))


def cem_search(score, mu, sd, floor, iterations, params, rng, first=None):
    """The cross-entropy loop: the best candidate seen and its G."""
    return _planner.cem_search(score, mu, sd, floor, iterations, params, rng, first=first)


def looming_epistemic_value(ego_traj, others, params):
    return _looming.epistemic_value(ego_traj, others, params)


def looming_observation(ego, other, width, params):
    """The noise-free looming observation (..., 4)."""
    return _looming.mean_observation(ego, other, width, params)
