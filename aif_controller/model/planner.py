"""Expected free energy and the cross-entropy policy search.

Sign conventions: ``g_prag`` is the log preference prior in residual form (its maximum is 0, so
every term is ≤ 0); ``g_epist`` ≥ 0 is the expected information gain; ``efe`` is
``G(pi) = -sum_tau [g_prag + alpha g_epist]`` and the policy with the LOWEST ``G`` wins.

Array axes: ``M`` candidate policies, ``H`` horizon steps, ``P`` particles. A policy is (H, 2) of
``(accel, steer_rate)``; ``policies`` (M, H, 2). The terms live in :mod:`.preferences`,
:mod:`.collision` and :mod:`.safety`, the search's anchors in :mod:`.anchors`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import kernels, looming, motor
from .anchors import (BRAKE_ANCHORS, SPEED_GAIN, _leading_on, holds, preferred_speed_gain,
                      route_following_many, swerves)
from .collision import collision_terms
from .ego import EgoModel, Other
from .kinematics import EGO_LIMITS, LIMITS, bicycle_step, rollout, wrap_angle
from .params import DriverParams
from .preferences import _ego_terms, _kernel_args, curve_speed, ego_terms, lane_term
from .safety import _touched, safety_terms
from .ttc import inverse_ttc_terms


#: the standard deviations of a CEM search never fall below this fraction of their start: a full
#: replan keeps searching (5 %), the one-action extension of the reference may settle (1 %)
REPLAN_STD_FLOOR = 0.05
EXTEND_STD_FLOOR = 0.01


@dataclass
class Evaluation:
    """Per-step values of M policies: ``g_prag``, ``g_collision``, ``g_safety`` (M, H, the
    inverse-TTC preference included); ``efe`` (M,).

    ``hit`` (per other vehicle, (M, P) bool): the particle's predicted footprint overlaps the
    ego's at some step; ``ego_traj`` (M, H, 5); ``policies`` (M, H, 2): the controls as
    executed, the accelerations through the motor limits (:func:`~.motor.apply`);
    ``g_epist`` (M, H) the epistemic value of each policy's steps.
    """

    g_prag: np.ndarray
    g_collision: np.ndarray
    efe: np.ndarray
    ego_traj: np.ndarray
    hit: list = field(default_factory=list)
    g_safety: np.ndarray | None = None
    policies: np.ndarray | None = None
    g_epist: np.ndarray | None = None  # (M, H)


def epistemic_value(others: list[Other], params: DriverParams, obs_var: np.ndarray) -> np.ndarray:
    """``g_epist`` (H,) summed over the other vehicles, with the Gaussian observation model.

    Closed form from a moment-matched Gaussian of the predicted observations:
    ``1/2 ln det(Sigma_q + Sigma_obs) - 1/2 ln det(Sigma_obs)`` with ``Sigma_obs = diag(obs_var)``.
    It does not depend on the ego's policy (the looming model's does:
    :func:`policy_epistemic_value`).
    """
    if not others:
        return np.zeros(params.horizon)
    out = np.zeros(others[0].traj.shape[1])
    ld_obs = np.sum(np.log(obs_var))
    for o in others:
        x = o.traj[..., :4].transpose(1, 0, 2)  # (H, P, 4)
        w = o.weights
        mu = np.einsum("p,hpd->hd", w, x)
        d = x - mu[:, None]
        d[..., 2] = wrap_angle(d[..., 2])
        cov = np.einsum("p,hpd,hpe->hde", w, d, d) + np.diag(obs_var)[None]
        out += 0.5 * (np.linalg.slogdet(cov)[1] - ld_obs)
    return out


def evaluate(ego_state, policies, ego: EgoModel, others: list[Other], g_epist, params: DriverParams
             ) -> Evaluation:
    """Roll the ego out under ``policies`` (M, H, 2), their accelerations executed through the
    motor limits from ``ego.pedals``, and score them."""
    # (M, H, 2), (M, H, 5) and the box of the states
    policies, traj, box = _executed_rollout(ego_state, policies, ego, params)
    g_ego, kappa = _ego_terms(ego, traj, policies, params)
    g_coll, hits = collision_terms(traj, ego.length, ego.width, others, params)
    kappa = kappa if others else None
    g_safe = safety_terms(traj, ego.length, ego.width, ego.v_des, others, params, kappa=kappa,
                          wheelbase=ego.wheelbase, actions=policies, box=box)
    if params.g_inverse_ttc:  # the inverse-TTC preference counts with the safety term
        g_safe = g_safe + inverse_ttc_terms(traj, ego.length, ego.width, others, params)
    g_epist = policy_epistemic_value(traj, others, g_epist, params)
    # g_prag = g_ego + g_coll + g_safe, each 0 once arrived(), and the efe, compiled
    reached = (_NO_STEPS if ego.route_end is None
               else np.ascontiguousarray(ego.route_end.reached(traj, ego.length)))
    g_prag, efe = kernels.evaluation_sums(g_ego, g_coll, g_safe, reached, g_epist,
                                          float(params.epistemic_weight))
    return Evaluation(g_prag, g_coll, efe, traj, hits, g_safe, policies, g_epist)


#: no step reaches the route's end (:func:`.kernels.evaluation_sums`)
_NO_STEPS = np.zeros((0, 0), dtype=bool)


def arrived(ego: EgoModel, traj) -> np.ndarray | None:
    """(M, H) True from the step on which the ego's predicted states ``traj`` (M, H, 5) reach the
    end of its route (:meth:`.RouteEnd.reached`), where SUMO lets it arrive and its trip ends:
    no preference counts there any more (``docs/model.md``, The end of the route). None when
    the route's end is out of reach."""
    if ego.route_end is None:
        return None
    return np.logical_or.accumulate(ego.route_end.reached(traj, ego.length), axis=1)


def policy_epistemic_value(ego_traj, others: list[Other], g_epist, params: DriverParams) -> np.ndarray:
    """``g_epist`` (M, h) of the ego's predicted states ``ego_traj`` (M, h, 5): with the Gaussian
    observation model the policy-independent ``g_epist`` (h,) of :func:`epistemic_value` for
    every policy; with ``observation_model = "looming"`` the information gain of the looming
    observations expected from each policy's states (:func:`.looming.epistemic_value`)."""
    m, h = ego_traj.shape[:2]
    if params.observation_model == "looming" and others and params.epistemic_weight > 0:
        return looming.epistemic_value(ego_traj, others, params)
    if type(g_epist) is not np.ndarray or g_epist.dtype != float:
        return np.broadcast_to(np.asarray(g_epist, float)[:h], (m, h))
    # a policy search asks for the same view (of g_epist's memory) in every iteration
    kept = _EPIST_VIEW[0]
    if kept is None or kept[0] is not g_epist or kept[1] != (m, h):
        kept = _EPIST_VIEW[0] = (g_epist, (m, h), np.broadcast_to(g_epist[:h], (m, h)))
    return kept[2]


#: the last view of :func:`policy_epistemic_value`: the ``g_epist`` it views, (M, h), the view
_EPIST_VIEW: list = [None]


def _executed_rollout(ego_state, policies, ego: EgoModel, params: DriverParams):
    """:func:`executed` ``policies`` (M, H, 2), the states (M, H, 5) they reach from
    ``ego_state`` (5,) (:func:`.kinematics.rollout`) and their :func:`.kernels.ego_box`; in
    one compiled call (:func:`.kernels.executed_rollout`) for one start state and a wheelbase."""
    state = np.asarray(ego_state, dtype=float)
    pol = np.asarray(policies, dtype=float)
    args = _kernel_args(ego, params).rollout  # None: a wheelbase per state
    if state.shape == (5,) and pol.ndim == 3 and args is not None:
        done, traj, lo, hi, v_max = kernels.executed_rollout(state, np.ascontiguousarray(pol),
                                                             *args)
        return done, traj, (lo, hi, v_max)
    done = executed(pol, ego, params)
    traj = rollout(state, done[..., 0], done[..., 1], params.dt, ego.wheelbase, EGO_LIMITS)
    return done, traj, kernels.ego_box(np.ascontiguousarray(traj, dtype=float))


def executed(policies, ego: EgoModel, params: DriverParams) -> np.ndarray:
    """``policies`` (..., H, 2) with their accelerations as the driver's foot executes them from
    the pedal state ``ego.pedals`` (:func:`.motor.apply`); the steering rates unchanged."""
    out = np.array(policies, dtype=float, copy=True)
    out[..., 0] = motor.apply(ego.pedals, out[..., 0], params)
    return out


def interpolation_matrix(horizon: int, knots: int) -> np.ndarray:
    """(H, K) linear interpolation from K evenly spaced knots to H steps."""
    if knots == 1:
        return np.ones((horizon, 1))
    t = np.arange(horizon)
    kt = np.linspace(0, horizon - 1, knots)
    return np.clip(1.0 - np.abs(t[:, None] - kt[None]) / (kt[1] - kt[0]), 0.0, None)


def clip_policy(p):
    out = np.array(p, dtype=float, copy=True)
    out[..., 0] = np.clip(out[..., 0], -LIMITS.accel, LIMITS.accel)
    out[..., 1] = np.clip(out[..., 1], -LIMITS.steer_rate, LIMITS.steer_rate)
    return out


def cem_replan(ego_state, reference, ego: EgoModel, others: list[Other], g_epist,
               params: DriverParams, rng: np.random.Generator, iterations: int):
    """Cross-entropy search over whole policies around ``reference`` (H, 2).

    Candidates are ``base + W z`` with ``z`` (K, 2) knot offsets drawn from a Gaussian whose
    mean starts at 0; ``base`` is the best of the anchors, all candidates themselves: the
    reference, :func:`route_following` at its own speed gain and at the
    :func:`preferred_speed_gain` and along the lanes that lead on (:func:`_leading_on`), the
    two :func:`swerves` and, with other vehicles
    perceived, braking along the route at each of ``BRAKE_ANCHORS``. The standard
    deviations start at ``cem_std_accel``, ``cem_std_steer_rate``; each iteration refits it to the
    ``cem_elites`` lowest-G samples. Returns the best policy seen (H, 2) and its G.
    """
    h, k = params.horizon, params.cem_knots
    W = interpolation_matrix(h, k)
    # anchor the search at the best of the reference, policies that follow the route (one
    # approaching v_des as the preferences would, one along the lanes that lead on where a
    # lane near the ego does not), two swerves and braking along the route
    # (gently, comfortably, hard): offsets of a few knots around a straight reference rarely
    # find a 90° turn, an evasive swerve, a gentle change of speed or a stop behind a car, and
    # when every candidate collides, hard braking gives the lowest impact speed
    specs = ([(SPEED_GAIN, 0.0, None), (preferred_speed_gain(params), 0.0, None)]
             + ([(SPEED_GAIN, 0.0, b) for b in BRAKE_ANCHORS] if others else [])
             + [(SPEED_GAIN, o, None) for o in swerves(ego, params) + holds(ego_state, ego, params)])
    anchors = [reference[None], route_following_many(ego_state, ego, params, specs)]
    leading = _leading_on(ego)
    if leading is not None:  # a lane change onto the lanes that lead on along the route
        anchors.append(route_following_many(ego_state, leading, params, specs[:1]))
    anchors = np.concatenate(anchors)
    ev0 = evaluate(ego_state, anchors, ego, others, g_epist, params)
    base = int(np.argmin(ev0.efe))
    best, best_g = anchors[base], float(ev0.efe[base])
    reference = anchors[base]
    sd = np.tile([params.cem_std_accel, params.cem_std_steer_rate], (k, 1))

    def score(z):
        # clip_policy(reference[None] + np.einsum("hk,mkc->mhc", W, z)), compiled
        pol = kernels.knot_policies(np.ascontiguousarray(reference, dtype=float), W,
                                    np.ascontiguousarray(z, dtype=float), float(LIMITS.accel),
                                    float(LIMITS.steer_rate))
        return pol, evaluate(ego_state, pol, ego, others, g_epist, params).efe

    return cem_search(score, np.zeros((k, 2)), sd, REPLAN_STD_FLOOR * sd, iterations, params, rng,
                      first=np.zeros((k, 2)), best=best, best_g=best_g)


def cem_search(score, mu, sd, floor, iterations: int, params: DriverParams,
               rng: np.random.Generator, clip=None, first=None, best=None, best_g=np.inf):
    """The cross-entropy loop shared by :func:`cem_replan` and :func:`extend_reference`.

    Each of ``iterations`` draws ``cem_samples`` samples ``z ~ N(mu, sd^2)`` (``mu``, ``sd`` of
    one sample's shape), passed through ``clip`` if given; in the first iteration sample 0 is
    ``first`` (always a candidate). ``score(z)`` returns ``(candidates, G)`` with ``G`` (S,), lower
    is better; the ``cem_elites`` lowest-G samples refit ``mu`` and ``sd``, ``sd`` never below
    ``floor``. Returns the best candidate seen and its G, starting from ``best``, ``best_g`` (a
    tie keeps the earlier one).
    """
    shape = np.shape(mu)
    if shape:  # the refit's floor as :func:`.kernels.cem_refit` reads it
        floor_flat = np.ascontiguousarray(np.broadcast_to(floor, shape), dtype=float).reshape(-1)
    for it in range(iterations):
        z = mu + sd * rng.standard_normal((params.cem_samples,) + shape)
        if clip is not None:
            z = clip(z)
        if it == 0 and first is not None:
            z[0] = first
        cand, g = score(z)
        if not shape:
            order = np.argsort(g, kind="stable")
            if g[order[0]] < best_g:
                best_g, best = float(g[order[0]]), cand[order[0]]
            el = z[order[: params.cem_elites]]
            mu = el.mean(axis=0)
            sd = np.maximum(el.std(axis=0), floor)
            continue
        # the same in one compiled call (numpy's sums along a slow axis, in sample order)
        top, mu, sd = kernels.cem_refit(
            np.ascontiguousarray(z, dtype=float).reshape(len(z), -1),
            np.ascontiguousarray(g, dtype=float), int(params.cem_elites), floor_flat)
        if g[top] < best_g:
            best_g, best = float(g[top]), cand[top]
        mu, sd = mu.reshape(shape), sd.reshape(shape)
    return best, best_g


def _last_step(o: Other, h: int) -> Other:
    return Other(o.id, o.traj[:, h - 1:h], o.weights, o.length, o.width)


def _tail(ego_state, previous, ego: EgoModel, others: list[Other], params: DriverParams,
          speed_weight: float = 1.0):
    """What scores a new last action of ``previous`` (H, 2) shifted by one step: the prefix
    (H-1, 2), the state it reaches (5,) and ``score(cand)`` for candidate last actions (M, 2),
    returning ``(cand, G)`` with the final step's ego terms (the speed term times
    ``speed_weight``), the collisions of particles that did not collide earlier, the safety
    term and, with looming perception, the epistemic value, which ranks whole policies that
    differ in their last action alone. The prefix and the candidates are executed through the
    motor limits (:func:`executed`; the candidates from the pedal state the prefix leaves)."""
    h = params.horizon
    prefix = previous[1:]
    done = executed(prefix, ego, params)
    pedals = motor.after(ego.pedals, prefix[:, 0], params)
    pre_traj = rollout(ego_state, done[:, 0], done[:, 1], params.dt, ego.wheelbase,
                       EGO_LIMITS)  # (H-1, 5)
    _, hits = collision_terms(pre_traj[None], ego.length, ego.width, others, params,
                              step_slice=slice(0, h - 1))
    touched = _touched(pre_traj[None], ego, others, params)
    last = pre_traj[-1]
    ended = arrived(ego, pre_traj[None])
    over = ended is not None and bool(ended[0, -1])  # the trip ends within the prefix

    def score(cand):
        act = cand.copy()
        act[:, 0] = motor.apply(pedals, cand[:, :1], params)[:, 0]
        s = bicycle_step(last[None], act[:, 0], act[:, 1], params.dt, ego.wheelbase,
                         EGO_LIMITS)  # (M, 5)
        g = ego_terms(ego, s, act, params, speed_weight=speed_weight)
        gc, _ = collision_terms(s[:, None], ego.length, ego.width, others, params,
                                step_slice=slice(h - 1, h), already=hits)
        gs = safety_terms(s[:, None], ego.length, ego.width, ego.v_des, others, params,
                          step_slice=slice(h - 1, h), collided=touched, wheelbase=ego.wheelbase,
                          actions=act[:, None])
        if params.g_inverse_ttc:
            gs = gs + inverse_ttc_terms(s[:, None], ego.length, ego.width, others, params,
                                        step_slice=slice(h - 1, h))
        ge = policy_epistemic_value(s[:, None], [_last_step(o, h) for o in others], np.zeros(1), params)
        g_prag = g + gc[:, 0] + gs[:, 0]
        if ego.route_end is not None:
            g_prag = np.where(over | ego.route_end.reached(s, ego.length), 0.0, g_prag)
        return cand, -(g_prag + params.epistemic_weight * ge[:, 0])

    score.pedals = pedals  # the pedal state the prefix leaves (motor.py)
    return prefix, last, score


def relax_reference(ego_state, previous, ego: EgoModel, others: list[Other], params: DriverParams
                    ) -> np.ndarray:
    """The reference policy of this step: ``previous`` (H, 2) without its executed first action,
    plus the better of two last actions, both holding the steering angle: zero, or one that
    closes the speed error at the end of the horizon as :func:`route_following` does (at
    ``SPEED_GAIN``, |a| <= 1 m/s^2), towards ``v_des`` or the comfortable speed of the route's
    curve there (:func:`curve_speed`). They are ranked on the final step (:func:`_tail`) with the
    speed error's cost-to-go: closed at ``SPEED_GAIN`` ``k`` after the horizon, an error ``e``
    costs ``(1/(2 sigma_v^2) + k^2/(2 sigma_a^2)) e^2 / (2 k dt)`` more, which the speed term
    counts by a weight of ``1 + (1 + k^2 sigma_v^2 / sigma_a^2) / (2 k dt)``. So on a free road
    the speed error closes, and before an obstacle the safety term keeps the zero action. A zero
    last action alone left a speed error to the next replan, which a quiet road never brings."""
    k, sv, sa = SPEED_GAIN, params.pref_sigma_speed, params.pref_sigma_accel
    weight = 1.0 + (1.0 + (k * sv / sa) ** 2) / (2.0 * k * params.dt)
    prefix, last, score = _tail(ego_state, previous, ego, others, params, speed_weight=weight)
    kappa = lane_term(ego, last[None], params)[1]
    target = min(ego.v_des, float(curve_speed(np.nan_to_num(kappa), params)[0]))
    accel = float(np.clip(k * (target - last[3]), -1.0, 1.0))
    # on the brake, with the speed error asking for more braking, the zero action would mean
    # the accelerator and the pedal-transition hold (motor.py): braking and the hold then
    # alternated from step to step, and the speed error closed at half the rate
    braking = score.pedals.side < 0 and accel < params.pedal_hold_accel
    cand, g = score(np.array([[accel, 0.0]] if braking else [[accel, 0.0], [0.0, 0.0]]))
    return np.vstack([prefix, cand[int(np.argmin(g))][None]])


def extend_reference(ego_state, previous, ego: EgoModel, others: list[Other], params: DriverParams,
                     rng: np.random.Generator):
    """The reference policy of this step: ``previous`` (H, 2) without its executed first action,
    plus one new last action chosen by a cross-entropy search.

    Only the last step depends on the new action, so the first H-1 steps are rolled out once and
    the candidates are scored on the final step alone (:func:`_tail`: its ego terms and the
    collisions of particles that did not collide earlier), which gives the same ranking as
    scoring whole policies. The search starts at the previous last action; the repeated last
    action is always a candidate.
    """
    prefix, _, score = _tail(ego_state, previous, ego, others, params)
    sd = np.array([params.cem_std_accel, params.cem_std_steer_rate])
    best, _ = cem_search(score, previous[-1].copy(), sd, EXTEND_STD_FLOOR * sd,
                         params.cem_iterations, params, rng, clip=clip_policy, first=previous[-1],
                         best=previous[-1].copy())
    return np.vstack([prefix, best[None]])
