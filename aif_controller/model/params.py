"""Model parameters: one frozen dataclass per concern, and the one validation path for overrides.

Every override, whether an ``aif.<name>`` param on the ego vehicle or its vType in a SUMO route
file or ``--set name=value`` on the command line, goes through :func:`resolve_params`, so an
unknown name or a value of the wrong type is reported the same way wherever it came from.
"""
from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from ..errors import UserError
from .emotion import EmotionParams


class ParamRangeError(ValueError):
    """A parameter outside its valid range; ``name`` is the parameter to blame."""

    def __init__(self, name: str, message: str):
        super().__init__(message)
        self.name = name


@dataclass(frozen=True)
class Range:
    """The valid values of a numeric parameter: ``lo`` to ``hi``, each end open or closed."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False
    nan_ok: bool = False  # NaN has a meaning (v_des: the ego's departure speed)

    def __contains__(self, value) -> bool:
        v = float(value)
        if math.isnan(v):
            return self.nan_ok
        above = v > self.lo if self.lo_open else v >= self.lo
        below = v < self.hi if self.hi_open else v <= self.hi
        return above and below

    def __str__(self) -> str:
        text = f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"
        return text + " or nan" if self.nan_ok else text


def _r(lo, hi, lo_open=False, **kw) -> Range:
    return Range(lo, hi, lo_open, **kw)


#: one planning step scores cem_samples policies over horizon steps against particles predictions;
#: one belief update scores norm_candidates per particle. These bounds (20 times the defaults)
#: keep a step below about 100 MB and a few seconds (measured: 84 MB peak, 2.3 s at the bound).
MAX_POLICY_WORK = 4.5e6
MAX_BELIEF_WORK = 48000

#: the valid range of every numeric parameter (``aif-sumo params`` shows them). Memory and time
#: bounds: horizon, particles, samples and candidates, see also MAX_POLICY_WORK, MAX_BELIEF_WORK.
RANGES: dict[str, Range] = {
    "dt": _r(0, 1, True), "horizon": _r(1, 150), "cem_samples": _r(1, 1000),
    "cem_elites": _r(1, 1000), "cem_iterations": _r(1, 100), "cem_iterations_replan": _r(1, 200),
    "cem_std_accel": _r(0, 16, True), "cem_std_steer_rate": _r(0, 2.44, True),
    "cem_knots": _r(1, 150), "surprise_rate": _r(0, 1e6, True),
    "surprise_threshold": _r(0, 1e12, True), "replan_collision_p": _r(0, 1e12, True),
    "replan_collision_time": _r(0, 10),
    "epistemic_weight": _r(0, 1e3),
    "particles": _r(1, 1000), "perception_range": _r(0, 1e4, True),
    "obs_sigma_pos": _r(0, 100, True), "obs_sigma_heading": _r(0, 3.15, True),
    "obs_sigma_speed": _r(0, 50, True), "belief_sigma_accel": _r(0, 50),
    "belief_sigma_steer_rate": _r(0, 10), "accel_walk_time": _r(0, 1e4, True),
    "steer_walk_time": _r(0, 1e4, True), "prediction_noise_scale": _r(0, 10),
    "prediction_accel_decay_time": _r(0, 1e4), "prediction_steer_decay_time": _r(0, 1e4),
    "jitter_pos": _r(0, 100),
    "jitter_heading": _r(0, 3.15), "jitter_speed": _r(0, 50), "jitter_steer": _r(0, 0.6),
    "jitter_accel": _r(0, 16), "jitter_steer_rate": _r(0, 2.44), "norm_candidates": _r(1, 256),
    "norm_lookahead": _r(0, 10), "norm_p_marginal": _r(0, 1, True), "norm_p_gross": _r(0, 1, True),
    "row_comfort_decel": _r(0, 50, True), "row_max_decel": _r(0, 50, True),
    "v_des": _r(0, 70, nan_ok=True), "pref_sigma_speed": _r(0, 100, True),
    "pref_sigma_accel": _r(0, 100, True), "pref_sigma_steer_rate": _r(0, 10, True),
    "g_lane_change": _r(-1e9, 0), "g_off_road": _r(-1e9, 0), "g_collision": _r(-1e9, 0),
    "severity_speed": _r(0, 1e3, True), "severity_min": _r(0, 1e3),
    "g_stop_line": _r(-1e9, 0), "yield_gap": _r(0, 60, True),
    "g_junction_standing": _r(-1e9, 0), "junction_standing_speed": _r(0, 10),
    "line_standing_distance": _r(0, 100),
    "g_lane_choice": _r(-1e9, 0), "lane_choice_distance": _r(1, 10000),
    "pref_speed_quadratic_max": _r(0, 100, True), "pref_accel_quadratic_max": _r(0, 16, True),
    "pref_steer_rate_quadratic_max": _r(0, 2.44, True), "comfort_lateral_accel": _r(0, 20, True),
    "junction_lane_width_factor": _r(1, 10), "g_safety": _r(-1e9, 0),
    "wheelbase_ratio": _r(0.3, 1.0),
    "safety_response_time": _r(0, 5), "safety_brake": _r(0, 16, True),
    "safety_decel_lead": _r(0, 16, True), "safety_decel_crossing": _r(0, 16, True),
    "safety_decel_oncoming": _r(0, 16, True), "safety_min_gap": _r(0, 50),
    "safety_lateral_margin": _r(0, 10), "safety_deficit_scale": _r(0, 1e3, True),
    "looming_threshold": _r(0, 1), "obs_sigma_bearing": _r(0, 3.15, True),
    "obs_sigma_visual_angle": _r(0, 1, True), "obs_sigma_looming": _r(0, 1, True),
    "pedal_hold_time": _r(0, 5), "pedal_hold_accel": _r(-2, 0), "jerk_max": _r(0, 1e3, True),
    "emotion_window": _r(1, 149), "valence_scale": _r(0, 1e12, True),
}


def check_ranges(params) -> None:
    """ParamRangeError for the first numeric field of a params dataclass outside its Range."""
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        rng = RANGES.get(f.name)
        if rng is None:
            raise ParamRangeError(f.name, f"{f.name} has no documented valid range (RANGES)")
        if isinstance(value, float) and f.type in (int, "int"):
            raise ParamRangeError(f.name, f"{f.name} must be an integer, got {value!r}")
        if value not in rng:
            raise ParamRangeError(f.name, f"{f.name} must be in {rng}, got {value!r}")


def parameter_range(name: str) -> str:
    """The valid range of a parameter as text (``aif-sumo params``); '' for a non-number."""
    return str(RANGES[name]) if name in RANGES else ""


@dataclass(frozen=True)
class DriverParams:
    """The active inference driver. Defaults follow Schumann et al. 2025 (``docs/model.md``).

    Units are SI; angles in rad. ``docs/model.md`` gives the source of every default.
    """

    # the ego's body
    wheelbase_ratio: float = 0.6  # the ego's wheelbase over its length (docs/model.md, Kinematics)
    # planning
    dt: float = 0.2  # planning step (s); SUMO's step length must divide it
    horizon: int = 30  # H, actions per policy (6 s at dt = 0.2 s)
    cem_samples: int = 100  # policies sampled per CEM iteration
    cem_elites: int = 10  # elites refitting the CEM Gaussian
    cem_iterations: int = 10  # CEM iterations of the per-step search of the appended action
    cem_iterations_replan: int = 20  # CEM iterations of a full replan
    cem_std_accel: float = 2.0  # initial CEM std of the acceleration (m/s^2)
    cem_std_steer_rate: float = 0.09  # initial CEM std of the steering rate (rad/s; docs/model.md, Policy search)
    cem_knots: int = 6  # CEM samples a policy as this many piecewise-linear knots over H
    reference_extension: str = "relax"  # the reference's new last action: "relax" the speed error, zero ("hold") or CEM "search"
    surprise_rate: float = 10 ** -4.72  # lambda, E_t = E_{t-1} + lambda * eps_t (calibrated: docs/model.md)
    surprise_threshold: float = 1.0  # replan fully when E_t reaches it
    replan_collision_p: float = 0.5  # ... or when the plan's predicted collision probability does (above 1: never)
    replan_collision_time: float = 0.5  # ... on this many seconds of steps in a row after the first (0: at once)
    epistemic_weight: float = 1.0  # alpha in G = -sum(g_prag + alpha * g_epist)
    # belief
    particles: int = 75  # N_p per other vehicle
    perception_range: float = 250.0  # other vehicles farther than this (m) are not perceived
    obs_sigma_pos: float = 0.1  # observation noise of x and y (m)
    obs_sigma_heading: float = 0.005  # observation noise of the heading (rad)
    obs_sigma_speed: float = 0.1  # observation noise of the speed (m/s)
    # looming perception (docs/model.md, "Looming perception"): what the driver observes of others
    observation_model: str = "gaussian"  # "gaussian": (x, y, theta, v); "looming": bearing, visual angle, its rate, heading
    looming_threshold: float = 0.00215  # below this |visual angle rate| no approach is seen (rad/s)
    obs_sigma_bearing: float = 0.003  # looming: noise of the bearing (rad)
    obs_sigma_visual_angle: float = 0.001  # looming: noise of the visual angle (rad)
    obs_sigma_looming: float = 0.001  # looming: noise of the visual angle's rate (rad/s)
    belief_sigma_accel: float = 3.0  # random walk of the acceleration per step, belief update (m/s^2)
    belief_sigma_steer_rate: float = 0.4575  # random walk of the steering rate, belief update (rad/s)
    accel_walk_time: float = 1.0  # the acceleration's walk reaches belief_sigma_accel after this time (s)
    steer_walk_time: float = 25.0  # the steering rate's walk reaches belief_sigma_steer_rate after this time (s)
    prediction_noise_scale: float = 0.2  # the random walk's scale over the horizon
    prediction_accel_decay_time: float = 2.0  # predicted accelerations decay with this time constant (s); 0: pure walk
    prediction_steer_decay_time: float = 1.0  # of a vehicle no longer trusted, the predicted steering angle decays with this time constant (s); 0: held
    prediction_steering: str = "hold"  # predictions hold the steering angle ("hold") or walk its rate ("walk")
    jitter_pos: float = 0.1  # regularisation jitter of x, y after resampling (m)
    jitter_heading: float = 0.003  # (rad)
    jitter_speed: float = 0.05  # (m/s)
    jitter_steer: float = 0.003  # steering angle (rad)
    jitter_accel: float = 0.3  # (m/s^2)
    jitter_steer_rate: float = 0.03  # (rad/s)
    # norms
    norm_candidates: int = 32  # M_n control candidates per particle and step
    norm_lookahead: float = 2.0  # a candidate's compliance is also judged this far ahead (s); 0: off
    norm_p_marginal: float = 1e-3  # compliance of a marginal violation
    norm_p_gross: float = 1e-5  # compliance of a gross violation
    row_comfort_decel: float = 3.0  # stopping before the stop line at most this hard is compliant (m/s^2)
    row_max_decel: float = 8.0  # beyond this, giving way is a gross violation (m/s^2)
    # traffic rules of the ego (docs/model.md, Traffic rules); the same two decelerations decide
    # whether it stops at yellow (row_comfort_decel) and at red (row_max_decel)
    g_stop_line: float = -5000.0  # per predicted step with the front past a line the ego must stop at
    yield_gap: float = 6.0  # yield to a foe with priority this many seconds or less from its stop line (s)
    # preferences (log preference prior, residual form: maximum 0)
    v_des: float = math.nan  # desired speed (m/s); NaN: the speed limit of the ego's lane
    pref_sigma_speed: float = 0.5  # (m/s)
    pref_speed_quadratic_max: float = 10.0  # the speed term is quadratic up to this error, linear beyond (m/s)
    pref_sigma_accel: float = 0.1  # (m/s^2)
    comfort_lateral_accel: float = 2.5  # the route-following policy slows for curves to keep below this (m/s^2)
    pref_accel_quadratic_max: float = 1.0  # the acceleration term is quadratic up to this, linear beyond (m/s^2)
    pref_sigma_steer_rate: float = 0.02  # (rad/s)
    pref_steer_rate_quadratic_max: float = 0.05  # the steering-rate term is quadratic up to this, linear beyond (rad/s)
    g_lane_change: float = -1000.0  # g_LC, at the lane boundary and in an opposite lane
    g_junction_standing: float = -1000.0  # per predicted step standing inside a junction (<= 0)
    junction_standing_speed: float = 1.0  # slower than this inside a junction is standing (m/s)
    line_standing_distance: float = 30.0  # with no rule to wait and no vehicle ahead, the front this close to a junction's stop line stands in the junction (m)
    g_off_road: float = -15000.0  # g_LL
    g_lane_choice: float = -500.0  # per predicted step on a lane that does not lead to the route's next edge, within lane_choice_distance of its end (<= 0)
    lane_choice_distance: float = 100.0  # farther from the lane's end the lane-choice term falls as this over the distance (m)
    junction_lane_width_factor: float = 3.0  # inside a junction the lane term's half width is this many times the lane's (>= 1)
    g_collision: float = -10000.0  # g_C, times the severity
    severity_speed: float = 10.0  # severity = max(dv / severity_speed, severity_min)
    severity_min: float = 0.2
    # safety preference (docs/model.md, "Safety preference")
    g_safety: float = -1000.0  # per step at a full deficit, times the particle's weight (<= 0)
    safety_response_time: float = 1.0  # the ego's response time before it brakes (s)
    safety_brake: float = 8.0  # the ego's maximum braking (m/s^2)
    safety_decel_lead: float = 8.0  # |a_OV,min| of a vehicle ahead going the ego's way (m/s^2)
    safety_decel_crossing: float = 6.0  # |a_OV,min| of a vehicle crossing the ego's path (m/s^2)
    safety_decel_oncoming: float = 4.0  # |a_OV,min| of an oncoming vehicle in the ego's path (m/s^2)
    safety_min_gap: float = 2.0  # the gap left when both have stopped (m)
    safety_lateral_margin: float = 0.5  # in the ego's path: lateral overlap plus this margin (m)
    safety_deficit_scale: float = 5.0  # a deficit of this many metres is a full violation (m)
    # human motor limits of the pedals (docs/model.md, "Motor limits"): executed and predicted alike
    pedal_hold_time: float = 0.0  # between accelerator and brake the foot holds pedal_hold_accel this long (s); 0: off (the model's 0.2 s: docs/model.md)
    pedal_hold_accel: float = -0.1  # the acceleration with the foot off both pedals (m/s^2)
    jerk_max: float = 12.0  # |da/dt| of the executed acceleration (m/s^3); 1000: no limit
    # outputs
    save_predictions: bool = False  # write the predicted trajectories to predictions.npz

    def __post_init__(self):
        check_ranges(self)
        if self.cem_elites > self.cem_samples:
            raise ParamRangeError("cem_elites", "cem_elites must not exceed cem_samples")
        if self.cem_knots > self.horizon:
            raise ParamRangeError("cem_knots", "cem_knots must not exceed horizon")
        if not 0 < self.norm_p_gross <= self.norm_p_marginal <= 1:
            raise ParamRangeError("norm_p_gross", "norm compliances must satisfy 0 < norm_p_gross "
                                                  "<= norm_p_marginal <= 1")
        if abs(self.dt * 1000.0 - round(self.dt * 1000.0)) > 1e-6:
            raise ParamRangeError("dt", f"dt must be a whole number of milliseconds (SUMO's clock), "
                                        f"got {self.dt!r}")
        work = self.cem_samples * self.horizon * self.particles
        if work > MAX_POLICY_WORK:
            raise ParamRangeError("particles", f"cem_samples × horizon × particles must be at most "
                                  f"{MAX_POLICY_WORK:g} (memory and time of one planning step), "
                                  f"got {work:g}")
        work = self.particles * self.norm_candidates
        if work > MAX_BELIEF_WORK:
            raise ParamRangeError("norm_candidates", f"particles × norm_candidates must be at most "
                                  f"{MAX_BELIEF_WORK:g} (memory and time of one belief update), "
                                  f"got {work:g}")
        if self.reference_extension not in ("relax", "hold", "search"):
            raise ParamRangeError("reference_extension",
                                  "reference_extension must be 'relax', 'hold' or 'search'")
        if self.observation_model not in ("gaussian", "looming"):
            raise ParamRangeError("observation_model", "observation_model must be 'gaussian' or 'looming'")
        if self.prediction_steering not in ("hold", "walk"):
            raise ParamRangeError("prediction_steering", "prediction_steering must be 'hold' or 'walk'")


@dataclass(frozen=True)
class Params:
    """Everything a run of the driver is configured with."""

    driver: DriverParams = field(default_factory=DriverParams)
    emotion: EmotionParams = field(default_factory=EmotionParams)

    def __post_init__(self):
        check_ranges(self.emotion)
        if self.emotion.emotion_window >= self.driver.horizon:
            raise ParamRangeError("emotion_window", f"emotion_window must be less than horizon "
                                  f"({self.driver.horizon}), got {self.emotion.emotion_window}")


def parameter_names() -> list[str]:
    """Every name ``--set`` and ``aif.*`` params accept."""
    return sorted(_fields())


def _fields() -> dict[str, tuple[str, dataclasses.Field]]:
    out = {}
    for group, cls in (("driver", DriverParams), ("emotion", EmotionParams)):
        for f in dataclasses.fields(cls):
            out[f.name] = (group, f)
    return out


def _convert(raw: Any, default: Any, name: str, source: str):
    if not isinstance(raw, str):
        return raw
    text = raw.strip()
    try:
        if isinstance(default, bool):
            lowered = text.lower()
            if lowered in ("1", "true", "yes", "on"):
                return True
            if lowered in ("0", "false", "no", "off"):
                return False
            raise ValueError
        if isinstance(default, (int, float)) and "_" in text:
            raise ValueError  # Python reads 1_0 as 10; SUMO and a user do not
        if isinstance(default, int):
            return int(text)
        if isinstance(default, float):
            return float(text)
        if isinstance(default, tuple):
            return tuple(part.strip() for part in text.split(","))
    except ValueError:
        kind = {"bool": "boolean (true/false)", "int": "an integer", "float": "a number",
                "tuple": "comma-separated list"}.get(type(default).__name__, type(default).__name__)
        kind = kind if kind.startswith("a") else f"a {kind}"
        raise UserError(f"{source}: parameter '{name}' expects {kind}, got '{raw}'") from None
    return text


def _typed_changes(overrides: Iterable[tuple[str, Any, str]], base: Params):
    """``(changes, sources)``: each override's typed value by group and name, and where the
    value of each name came from; UserError for an unknown name or an unparsable value."""
    known = _fields()
    changes: dict[str, dict[str, Any]] = {"driver": {}, "emotion": {}}
    sources: dict[str, str] = {}
    for name, raw, source in overrides:
        if name not in known:
            close = difflib.get_close_matches(name, known, n=1)
            hint = f"did you mean '{close[0]}'?" if close else "see `aif-sumo params` for the list"
            raise UserError(f"{source}: unknown parameter '{name}'; {hint}")
        group, f = known[name]
        default = getattr(getattr(base, group), name)
        changes[group][name] = _convert(raw, default, name, source)
        sources[name] = source
    return changes, sources


def check_names_and_types(overrides: Iterable[tuple[str, Any, str]]) -> None:
    """UserError for an override of :func:`resolve_params` with an unknown name or a value it
    cannot parse; the ranges are checked by :func:`resolve_params` itself."""
    _typed_changes(overrides, Params())


def resolve_params(overrides: Iterable[tuple[str, Any, str]] = (), base: Params | None = None) -> Params:
    """Apply ``(name, value, source)`` overrides in order to ``base`` (default: the defaults).

    ``value`` may be a string (from a SUMO param or the command line) or already typed; ``source``
    names where it came from (a file, ``--set``) for the error message. Later overrides win.
    Raises :class:`UserError` for an unknown name, an unparsable value or a value out of range.
    """
    base = base or Params()
    changes, sources = _typed_changes(overrides, base)
    try:
        driver = dataclasses.replace(base.driver, **changes["driver"])
        emotion = dataclasses.replace(base.emotion, **changes["emotion"])
        params = Params(driver=driver, emotion=emotion)
    except (ValueError, TypeError) as exc:
        culprit = getattr(exc, "name", None) if getattr(exc, "name", None) in sources else None
        culprit = culprit or next((n for n in sources if n in str(exc)), None)
        where = sources.get(culprit, "parameters") if culprit else ", ".join(sorted(set(sources.values())))
        raise UserError(f"{where}: {exc}; see `aif-sumo params` for the valid ranges") from None
    return params


def describe_parameters(params: Params | None = None) -> list[tuple[str, str, Any]]:
    """``(name, group, value)`` rows for every parameter, for listing on the command line."""
    params = params or Params()
    return [(name, group, getattr(getattr(params, group), name)) for name, (group, _) in sorted(_fields().items())]
