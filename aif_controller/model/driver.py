"""The active inference driver: holds the belief and the policy history, runs the planning step.

One call of :meth:`Driver.step` is one planning step (``docs/model.md``, ``docs/emotion.md``):

1. observe every other vehicle in perception range and update its particle belief;
2. predict every particle over the horizon (norm-conditioned, independent of the ego's policy);
3. extend the reference policy by one action and accumulate the surprise against it;
4. past the surprise threshold, or where the reference is predicted to collide
   (``replan_collision_p``), replan fully by the cross-entropy method;
5. compute valence, arousal and the circumplex label;
6. return the first action of the chosen policy and the model quantities (:class:`StepValues`).
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from . import belief as bf
from . import looming as lm
from . import motor
from .emotion import ValenceTracker, arousal, circumplex, kinematic_arousal
from .norms import norm_context, state_compliance
from .params import Params
from .collision import collision_terms
from .ego import EgoModel, Other, share_segment_arrays
from .planner import cem_replan, epistemic_value, evaluate, extend_reference, relax_reference
from .preferences import ego_terms
from .safety import safety_terms
from .ttc import inverse_ttc_terms
from .road import Road
from .rules import Rules, Seen


class BeliefError(RuntimeError):
    """The belief or a planner value became non-finite."""


@dataclass(frozen=True)
class Percept:
    """The true state of another vehicle, from which the driver samples its observation."""

    id: str
    state: np.ndarray  # (>= 4,) x, y, theta, v
    length: float
    width: float


@dataclass(frozen=True)
class StepValues:
    """The model quantities of one planning step (``docs/model.md``, ``docs/emotion.md``).

    Sign conventions as in :mod:`.planner`: ``g_prag`` ≤ 0 (summed over the chosen policy's
    horizon), ``g_epist`` ≥ 0, ``efe`` = G, lower is better. Valence in 1/s, arousal in [0, 1]
    once normalised; ``arousal_kinematic`` is NaN without a vehicle in focus.
    """

    g_prag: float
    g_prag_collision: float
    g_epist: float
    efe: float
    surprise: float  # E_t before a replan resets it
    surprise_increment: float  # lambda * eps_t
    replanned: bool
    belief_reset: bool  # some belief was reinitialised at this step
    p_collision: float
    valence: float
    valence_actual: float
    valence_expected: float
    valence_onestep: float
    arousal: float
    arousal_norm: float
    arousal_kinematic: float
    emotion_x: float
    emotion_y: float
    emotion_angle: float
    emotion: str  # the circumplex label
    n_perceived: int
    v_des: float  # the desired speed of this step (m/s)
    rule: str  # why a traffic rule makes the ego wait (red, yellow, stop, yield, blocked), or ""
    link_state: str  # live state of the ego's link into the next junction (SUMO character), or ""


@dataclass(frozen=True)
class OtherPrediction:
    """What the driver believes of one perceived vehicle at a planning step.

    ``positions``: (P, H, 2) predicted footprint centres (m) of its particles over the horizon;
    ``weights``: (P,) their weights; ``compliance``: ``c_t = p_n(o_t)``, the norm compliance of
    its observed state (``docs/model.md``), in {1, ``norm_p_marginal``, ``norm_p_gross``};
    ``trust_lost``: ``c_t <= norm_p_gross``, when every candidate transition scores the cap.
    """

    id: str
    positions: np.ndarray
    weights: np.ndarray
    compliance: float
    trust_lost: bool


@dataclass
class StepResult:
    """The chosen action and the model quantities of one planning step."""

    accel: float
    steer_rate: float
    values: StepValues
    ego_plan: np.ndarray  # (H, 5) predicted ego states under the chosen policy
    other_id: str | None
    other_prediction: np.ndarray | None  # (P, H, 2) predicted positions of that vehicle
    other_weights: np.ndarray | None
    predictions: tuple[OtherPrediction, ...] = ()  # every perceived vehicle, in percept order


class Driver:
    """The ego's generative model and its planning loop.

    ``road``: the network; ``route``: the ego's route edges (empty: every lane counts as the
    ego's); ``length``, ``width``: the ego's size (m); ``v_des``: desired speed (m/s);
    ``rng``: the model's own random generator (particles, candidates, CEM samples);
    ``obs_rng``: the generator of the observation noise (the simulated sensor);
    ``arrival_pos``: where on the route's last edge the trip ends (SUMO's ``arrivalPos``, m;
    None: its end; :meth:`.Road.route_end`).
    """

    def __init__(self, road: Road, params: Params, length: float, width: float, v_des: float,
                 rng: np.random.Generator, obs_rng: np.random.Generator, route: tuple[str, ...] = (),
                 arrival_pos: float | None = None):
        self.road = road
        self.params = params
        self.p = params.driver
        self.length, self.width, self.v_des = length, width, v_des
        self.wheelbase = self.p.wheelbase_ratio * length  # docs/model.md, Kinematics
        self.rng, self.obs_rng = rng, obs_rng
        self.route_lanes = road.route_lanes(route) if route else np.zeros(0, dtype=int)
        self.route_all = not route or len(self.route_lanes) == 0
        self.ego_links = road.route_link(route) if route else {}
        self.rules = Rules(road, route, length)
        self.route_end = road.route_end(route, arrival_pos) if route else None
        off = road.lanes_off_route(route) if route else None
        self.off_route = off if off is not None and off.any() else None
        # without aif.v_des the desired speed is the speed limit of the ego's lane
        self.follow_limit = bool(np.isnan(self.p.v_des))
        self._planned_v_des = v_des
        self.reference = np.zeros((self.p.horizon, 2))
        self._ego: EgoModel | None = None  # the last step's (share_segment_arrays)
        self.surprise = 0.0
        self._colliding = 0  # steps in a row whose reference was predicted to collide
        self.tracked: dict[str, bf.Belief] = {}
        self.valence = ValenceTracker(params.emotion, self.p.horizon, self.p.dt)
        self.last_action = np.zeros(2)
        self.pedals = motor.MotorState()  # after the last executed action (docs/model.md, Motor limits)
        self._route_mask = np.zeros(len(road.seg_lane), dtype=bool)
        if not self.route_all:
            self._route_mask[np.isin(road.seg_lane, self.route_lanes)] = True
        self.obs_var = bf.obs_sigma(self.p) ** 2

    # -- the planning step -----------------------------------------------------------------------
    def step(self, step: int, ego_state, percepts: list[Percept], signals=None) -> StepResult:
        """One planning step, its stages in their order: perception and the rules, the ego's
        model, the reference and its surprise, the replan, the emotion, and the chosen action.

        ``signals``: live traffic-light link states, (incoming lane, outgoing lane) -> SUMO
        signal character (see ``docs/model.md``, Traffic rules)."""
        p = self.p
        ego_state = np.asarray(ego_state, float)
        others, resets, caps = self._perceive(step, ego_state, percepts, signals or {})
        ego, v_des = self._ego_model(ego_state, others, signals or {})
        # (with looming observations each policy has its own, computed in evaluate)
        g_epist = (epistemic_value(others, p, self.obs_var) if p.observation_model == "gaussian"
                   else np.zeros(p.horizon))
        reference = self._reference(step, ego_state, ego, others)
        ref = evaluate(ego_state, reference[None], ego, others, g_epist, p)
        eps = -float(ref.g_prag[0].sum())  # H * max g_prag - sum g_prag, max g_prag = 0
        self.surprise += p.surprise_rate * eps
        surprise = self.surprise
        replanned = self._replans(ref, others, v_des)
        if replanned:
            chosen, _ = cem_replan(ego_state, reference, ego, others, g_epist, p, self.rng,
                                   p.cem_iterations_replan)
            self.surprise = 0.0
            ev = evaluate(ego_state, chosen[None], ego, others, g_epist, p)
        else:
            chosen, ev = reference, ref
        # the plan stays a plan of commands (a hold between the pedals is not planned, it is
        # what the foot does on the way); what is done is the first action as executed
        done = ev.policies[0]
        result, focus = self._values(step, ego_state, ego, others, ref, ev, v_des, surprise, eps,
                                     replanned, resets)
        self.reference = chosen
        self.last_action = done[0].copy()
        self.pedals = motor.after(self.pedals, done[:1, 0], p)
        other = others[focus] if focus is not None else None
        return StepResult(
            accel=float(done[0, 0]), steer_rate=float(done[0, 1]), values=result,
            ego_plan=ev.ego_traj[0], other_id=other.id if other else None,
            other_prediction=other.traj[..., :2] if other else None,
            other_weights=other.weights if other else None,
            predictions=tuple(OtherPrediction(o.id, o.traj[..., :2], o.weights, c,
                                              c <= p.norm_p_gross) for o, c in zip(others, caps)),
        )

    # -- stages of a step ------------------------------------------------------------------------
    def _ego_model(self, ego_state, others, signals) -> tuple[EgoModel, float]:
        """The rules' stop line and speed limit for this step, and the ego's model of itself
        against the lanes within reach of its horizon; its desired speed."""
        p = self.p
        seen = [Seen(self.tracked[o.id].mean_state(), o.length) for o in others]
        stop, v_limit = self.rules.update(ego_state, signals, seen, p, self.pedals)
        v_des = v_limit if self.follow_limit and np.isfinite(v_limit) else self.v_des
        reach = ego_state[3] * p.horizon * p.dt + 30.0
        near = self.road.segments_near(ego_state[:2], reach)
        route_segs = near if self.route_all else near[self._route_mask[near]]
        end = self.route_end
        if end is not None and np.hypot(*(end.point - ego_state[:2])) > reach + end.DEPTH:
            end = None  # beyond anything the horizon can reach
        # standing near the line counts as in the junction, not behind a vehicle ahead
        line_standing = min(p.line_standing_distance, self.rules.room)
        ego = EgoModel(self.road, self.length, self.width, v_des, route_segs, near, stop, self.pedals,
                       self.wheelbase, end, self.off_route, line_standing)
        self._ego = ego = share_segment_arrays(ego, self._ego)
        return ego, v_des

    def _reference(self, step: int, ego_state, ego: EgoModel, others):
        """The reference policy: the previous chosen policy, shifted, with one new last action
        (``reference_extension``)."""
        p = self.p
        if step == 0:
            return self.reference
        if p.reference_extension == "search":
            return extend_reference(ego_state, self.reference, ego, others, p, self.rng)
        if p.reference_extension == "relax":
            return relax_reference(ego_state, self.reference, ego, others, p)
        # "hold": keep speed and steering angle at the end of the horizon
        return np.vstack([self.reference[1:], np.zeros((1, 2))])

    def _replans(self, ref, others, v_des: float) -> bool:
        """Whether this step replans: the surprise reached its threshold, a new speed limit
        changed the preferences the plan was made for, or the plan has been predicted to collide
        for ``replan_collision_time`` (it is not kept, however little the surprise)."""
        p = self.p
        colliding = collision_probability(others, ref.hit)[0] >= p.replan_collision_p
        self._colliding = self._colliding + 1 if colliding else 0
        replanned = (self.surprise >= p.surprise_threshold or v_des != self._planned_v_des
                     or (colliding
                         and (self._colliding - 1) * p.dt >= p.replan_collision_time - 1e-9))
        self._planned_v_des = v_des
        return replanned

    def _values(self, step, ego_state, ego, others, ref, ev, v_des, surprise, eps, replanned,
                resets) -> tuple[StepValues, int | None]:
        """The step's model quantities (the emotion among them) and the vehicle in focus;
        BeliefError if one is not finite."""
        p = self.p
        # g_prag of the present: the ego as it is and the current belief
        g_now = float(ego_terms(ego, ego_state[None], self.last_action[None], p)[0])
        g_now += self._collision_now(ego_state, others)

        values = self.valence.update(step, g_now, ref.g_prag[0], ev.g_prag[0])
        p_coll, p_each = collision_probability(others, ev.hit)
        a_raw, a_norm = arousal(p_coll)
        ex, ey, angle, label = circumplex(values["valence"], a_norm, self.params.emotion.valence_scale)

        focus = self._focus(ego_state, others, p_each)
        a_kin = np.nan
        if focus is not None:
            cov = self.tracked[others[focus].id].observation_cov() + 1e-12 * np.eye(4)
            a_kin = float(kinematic_arousal(cov))
        result = StepValues(
            g_prag=float(ev.g_prag[0].sum()),
            g_prag_collision=float(ev.g_collision[0].sum()),
            g_epist=float(ev.g_epist[0].sum()),
            efe=float(ev.efe[0]),
            surprise=surprise,
            surprise_increment=p.surprise_rate * eps,
            replanned=bool(replanned),
            belief_reset=resets > 0,
            p_collision=p_coll,
            **values,
            arousal=float(a_raw),
            arousal_norm=float(a_norm),
            arousal_kinematic=a_kin,
            emotion_x=float(ex),
            emotion_y=float(ey),
            emotion_angle=float(angle),
            emotion=label,
            n_perceived=len(others),
            v_des=float(v_des),
            rule=self.rules.reason,
            link_state=self.rules.link_state,
        )
        bad = [f.name for f in fields(result) if isinstance(getattr(result, f.name), float)
               and f.name != "arousal_kinematic" and not np.isfinite(getattr(result, f.name))]
        if bad:
            raise BeliefError(f"non-finite planner values at step {step}: {', '.join(bad)}")
        return result, focus

    # -- parts -----------------------------------------------------------------------------------
    def _perceive(self, step: int, ego_state, percepts: list[Percept], signals):
        p = self.p
        others: list[Other] = []
        caps: list[float] = []
        resets = 0
        seen = set()
        for pc in percepts:
            if np.hypot(*(np.asarray(pc.state[:2]) - ego_state[:2])) > p.perception_range:
                continue
            seen.add(pc.id)
            if p.observation_model == "looming":
                look = lm.LoomingObservation(lm.observe(pc.state, ego_state, pc.width, p, self.obs_rng),
                                             ego_state, pc.width, p)
                obs = look.state()
            else:
                look, obs = None, bf.observe(pc.state, p, self.obs_rng)
            reach = max(obs[3], 1.0) * p.horizon * p.dt + 20.0
            ctx = norm_context(self.road, obs, pc.length, pc.width, ego_state, self.ego_links, reach,
                               signals)
            cap = state_compliance(self.road, ctx, obs, p)
            tr = self.tracked.get(pc.id)
            if tr is None:
                b = bf.init_belief(obs, p, self.rng, pc.length, pc.width, look)
            else:
                b, reset = bf.update(tr, obs, self.road, ctx, cap, p, self.rng, look)
                resets += reset
            if not np.all(np.isfinite(b.particles)) or not np.all(np.isfinite(b.weights)):
                b = bf.init_belief(obs, p, self.rng, pc.length, pc.width, look)
                resets += 1
            self.tracked[pc.id] = b
            traj = bf.predict(b, self.road, ctx, cap, p.horizon, p, self.rng)
            others.append(Other(pc.id, traj, b.weights, pc.length, pc.width))
            caps.append(cap)
        for gone in set(self.tracked) - seen:
            del self.tracked[gone]
        return others, resets, caps

    def _collision_now(self, ego_state, others: list[Other]) -> float:
        g = 0.0
        for o in others:
            b = self.tracked[o.id]
            now = Other(o.id, b.particles[:, None], b.weights, o.length, o.width)
            gc, _ = collision_terms(ego_state[None, None], self.length, self.width, [now], self.p)
            gs = safety_terms(ego_state[None, None], self.length, self.width, self.v_des, [now], self.p,
                              wheelbase=self.wheelbase)
            g += float(gc.sum() + gs.sum())
            if self.p.g_inverse_ttc:
                g += float(inverse_ttc_terms(ego_state[None, None], self.length, self.width, [now],
                                             self.p).sum())
        return g

    def _focus(self, ego_state, others: list[Other], p_each: list[float]) -> int | None:
        """The vehicle with the highest predicted collision probability, else the nearest."""
        if not others:
            return None
        if max(p_each) > 0:
            return int(np.argmax(p_each))
        d = [np.hypot(*(self.tracked[o.id].mean_state()[:2] - ego_state[:2])) for o in others]
        return int(np.argmin(d))


def collision_probability(others: list[Other], hits: list) -> tuple[float, list[float]]:
    """The probability ``p_collision = 1 - prod_j (1 - p_j)`` that the first policy of an
    evaluation's ``hits`` (per vehicle, (M, P) bool) collides with some vehicle within the
    horizon, and each vehicle's ``p_j``, its particles' weight in contact (``docs/model.md``,
    Several vehicles)."""
    p_each = [float(o.weights @ h[0]) for o, h in zip(others, hits)]
    p = 1.0 - float(np.prod([1.0 - q for q in p_each])) if p_each else 0.0
    return min(max(p, 0.0), 1.0), p_each
