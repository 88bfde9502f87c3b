"""Model parameters: one frozen dataclass per concern, and the one validation path for overrides.

Every override, whether an ``aif.<name>`` param on the ego vehicle or its vType in a SUMO route
file or ``--set name=value`` on the command line, goes through :func:`resolve_params`, so an
unknown name or a value of the wrong type is reported the same way wherever it came from.
"""
from __future__ import annotations

import dataclasses
import difflib
import functools
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from ..errors import UserError
from .emotion import EmotionParams
from .ranges import ParamRangeError, Range, check_ranges, field_info, param, span


#: one planning step scores cem_samples policies over horizon steps against particles predictions;
#: one belief update scores norm_candidates per particle. These bounds (20 times the defaults)
#: keep a step below about 100 MB and a few seconds (measured: 84 MB peak, 2.3 s at the bound).
MAX_POLICY_WORK = 4.5e6
MAX_BELIEF_WORK = 48000


@dataclass(frozen=True)
class DriverParams:
    """The active inference driver. Defaults follow Schumann et al. 2025 (``docs/model.md``).

    Units are SI; angles in rad. ``docs/model.md`` gives the source of every default.
    """

    # the ego's body
    wheelbase_ratio: float = param(0.6, span(0.3, 1.0), "1",
                                   "the ego's wheelbase over its length (docs/model.md, "
                                   "Kinematics)")
    # planning
    dt: float = param(0.2, span(0, 1, True), "s", "planning step; SUMO's step length must divide it")
    horizon: int = param(30, span(1, 150), "steps", "H, actions per policy (6 s at dt = 0.2 s)")
    cem_samples: int = param(100, span(1, 1000), "count", "policies sampled per CEM iteration")
    cem_elites: int = param(10, span(1, 1000), "count", "elites refitting the CEM Gaussian")
    cem_iterations: int = param(10, span(1, 100), "count",
                                "CEM iterations of the per-step search of the appended action")
    cem_iterations_replan: int = param(20, span(1, 200), "count", "CEM iterations of a full replan")
    cem_std_accel: float = param(2.0, span(0, 16, True), "m/s^2",
                                 "initial CEM std of the acceleration")
    cem_std_steer_rate: float = param(0.09, span(0, 2.44, True), "rad/s",
                                      "initial CEM std of the steering rate (docs/model.md, "
                                      "Policy search)")
    cem_knots: int = param(6, span(1, 150), "count",
                           "CEM samples a policy as this many piecewise-linear knots over H")
    reference_extension: str = param("relax", None, "choice",
                                     "the reference's new last action: \"relax\" the speed error, "
                                     'zero ("hold") or CEM "search"')
    surprise_rate: float = param(10 ** -4.72, span(0, 1e6, True), "1/nat",
                                 "lambda, E_t = E_{t-1} + lambda * eps_t (calibrated: "
                                 "docs/model.md)")
    surprise_threshold: float = param(1.0, span(0, 1e12, True), "1",
                                      "replan fully when E_t reaches it")
    replan_collision_p: float = param(0.5, span(0, 1e12, True), "1",
                                      "replan fully also when the plan's predicted collision "
                                      "probability reaches this (above 1: never)")
    replan_collision_time: float = param(0.5, span(0, 10), "s",
                                         "... on steps in a row this long after the first (0: "
                                         "at once)")
    epistemic_weight: float = param(1.0, span(0, 1e3), "1",
                                    "alpha in G = -sum(g_prag + alpha * g_epist)")
    # belief
    particles: int = param(75, span(1, 1000), "count", "N_p, particles per other vehicle")
    perception_range: float = param(250.0, span(0, 1e4, True), "m",
                                    "other vehicles farther than this are not perceived")
    obs_sigma_pos: float = param(0.1, span(0, 100, True), "m", "observation noise of x and y")
    obs_sigma_heading: float = param(0.005, span(0, 3.15, True), "rad",
                                     "observation noise of the heading")
    obs_sigma_speed: float = param(0.1, span(0, 50, True), "m/s", "observation noise of the speed")
    # looming perception (docs/model.md, "Looming perception"): what the driver observes of others
    observation_model: str = param("gaussian", None, "choice",
                                   '"gaussian": (x, y, theta, v); "looming": bearing, visual '
                                   "angle, its rate, heading")
    looming_threshold: float = param(0.00215, span(0, 1), "rad/s",
                                     "below this |visual angle rate| no approach is seen")
    obs_sigma_bearing: float = param(0.003, span(0, 3.15, True), "rad",
                                     "looming: noise of the bearing")
    obs_sigma_visual_angle: float = param(0.001, span(0, 1, True), "rad",
                                          "looming: noise of the visual angle")
    obs_sigma_looming: float = param(0.001, span(0, 1, True), "rad/s",
                                     "looming: noise of the visual angle's rate")
    belief_sigma_accel: float = param(3.0, span(0, 50), "m/s^2",
                                      "random walk of the acceleration per step, belief update")
    belief_sigma_steer_rate: float = param(0.4575, span(0, 10), "rad/s",
                                           "random walk of the steering rate, belief update")
    accel_walk_time: float = param(1.0, span(0, 1e4, True), "s",
                                   "the acceleration's walk reaches belief_sigma_accel after this "
                                   "time")
    steer_walk_time: float = param(25.0, span(0, 1e4, True), "s",
                                   "the steering rate's walk reaches belief_sigma_steer_rate "
                                   "after this time")
    prediction_noise_scale: float = param(0.2, span(0, 10), "1",
                                          "the random walk's scale over the horizon")
    prediction_accel_decay_time: float = param(2.0, span(0, 1e4), "s",
                                               "predicted accelerations decay with this time "
                                               "constant; 0: pure walk")
    prediction_steer_decay_time: float = param(1.0, span(0, 1e4), "s",
                                               "of a vehicle no longer trusted, the predicted "
                                               "steering angle decays with this time constant; 0: "
                                               "held")
    prediction_steering: str = param("hold", None, "choice",
                                     'predictions hold the steering angle ("hold") or walk its '
                                     'rate ("walk")')
    jitter_pos: float = param(0.1, span(0, 100), "m",
                              "regularisation jitter of x, y after resampling")
    jitter_heading: float = param(0.003, span(0, 3.15), "rad", "regularisation jitter of the heading")
    jitter_speed: float = param(0.05, span(0, 50), "m/s", "jitter of the speed")
    jitter_steer: float = param(0.003, span(0, 0.6), "rad", "jitter of the steering angle")
    jitter_accel: float = param(0.3, span(0, 16), "m/s^2", "jitter of the acceleration")
    jitter_steer_rate: float = param(0.03, span(0, 2.44), "rad/s", "jitter of the steering rate")
    # norms
    norm_candidates: int = param(32, span(1, 256), "count",
                                 "M_n control candidates per particle and step")
    norm_lookahead: float = param(2.0, span(0, 10), "s",
                                  "a candidate's compliance is also judged this far ahead; 0: off")
    norm_p_marginal: float = param(1e-3, span(0, 1, True), "1",
                                   "compliance of a marginal violation")
    norm_p_gross: float = param(1e-5, span(0, 1, True), "1", "compliance of a gross violation")
    row_comfort_decel: float = param(3.0, span(0, 50, True), "m/s^2",
                                     "stopping before the stop line at most this hard is "
                                     "compliant")
    row_max_decel: float = param(8.0, span(0, 50, True), "m/s^2",
                                 "beyond this, giving way is a gross violation")
    # traffic rules of the ego (docs/model.md, Traffic rules); the same two decelerations decide
    # whether it stops at yellow (row_comfort_decel) and at red (row_max_decel)
    g_stop_line: float = param(-5000.0, span(-1e9, 0), "nats",
                               "per predicted step with the front past a line the ego must stop "
                               "at")
    yield_gap: float = param(6.0, span(0, 60, True), "s",
                             "yield to a foe with priority this many seconds or less from its "
                             "stop line")
    # preferences (log preference prior, residual form: maximum 0)
    v_des: float = param(math.nan, span(0, 70, nan_ok=True), "m/s",
                         "desired speed; NaN: the speed limit of the ego's lane")
    pref_sigma_speed: float = param(0.5, span(0, 100, True), "m/s", "sigma_v of the speed term")
    pref_speed_quadratic_max: float = param(10.0, span(0, 100, True), "m/s",
                                            "the speed term is quadratic up to this error, linear "
                                            "beyond")
    pref_sigma_accel: float = param(0.1, span(0, 100, True), "m/s^2", "sigma_a of the acceleration term")
    comfort_lateral_accel: float = param(2.5, span(0, 20, True), "m/s^2",
                                         "the route-following policy slows for curves to keep "
                                         "below this")
    pref_accel_quadratic_max: float = param(1.0, span(0, 16, True), "m/s^2",
                                            "the acceleration term is quadratic up to this, "
                                            "linear beyond")
    pref_sigma_steer_rate: float = param(0.02, span(0, 10, True), "rad/s",
                                         "sigma of the steering-rate term")
    pref_steer_rate_quadratic_max: float = param(0.05, span(0, 2.44, True), "rad/s",
                                                 "the steering-rate term is quadratic up to this, "
                                                 "linear beyond")
    g_lane_change: float = param(-1000.0, span(-1e9, 0), "nats",
                                 "g_LC, at the lane boundary and in an opposite lane")
    g_junction_standing: float = param(-1000.0, span(-1e9, 0), "nats",
                                       "per predicted step standing inside a junction (<= 0)")
    junction_standing_speed: float = param(1.0, span(0, 10), "m/s",
                                           "slower than this inside a junction is standing")
    line_standing_distance: float = param(30.0, span(0, 100), "m",
                                          "with no rule to wait and no vehicle ahead, the front "
                                          "this close to a junction's stop line stands in the "
                                          "junction")
    g_off_road: float = param(-15000.0, span(-1e9, 0), "nats", "g_LL")
    g_lane_choice: float = param(-500.0, span(-1e9, 0), "nats",
                                 "per predicted step on a lane that does not lead to the route's "
                                 "next edge, within lane_choice_distance of its end (<= 0)")
    lane_choice_distance: float = param(100.0, span(1, 10000), "m",
                                        "farther from the lane's end the lane-choice term falls "
                                        "as this over the distance")
    junction_lane_width_factor: float = param(3.0, span(1, 10), "1",
                                              "inside a junction the lane term's half width is "
                                              "this many times the lane's (>= 1)")
    g_collision: float = param(-10000.0, span(-1e9, 0), "nats", "g_C, times the severity")
    severity_speed: float = param(10.0, span(0, 1e3, True), "m/s",
                                  "severity = max(dv / severity_speed, severity_min)")
    severity_min: float = param(0.2, span(0, 1e3), "1", "the least severity of a collision")
    collision_cost: str = param("first", None, "choice",
                                'a particle\'s collision costs at its first overlap ("first") or '
                                'at every step from it on, its worst so far ("running_min")')
    # inverse-TTC preference (docs/model.md, "Inverse time to collision")
    g_inverse_ttc: float = param(0.0, span(-1e9, 0), "nats",
                                 "per step, times sum_i w_i max(0, 1/TTC - pref_inverse_ttc)^2 / "
                                 "(2 pref_sigma_inverse_ttc^2) of a vehicle ahead; 0: off (the "
                                 "model's log density: -1)")
    pref_inverse_ttc: float = param(0.2, span(0, 100), "1/s",
                                    "closing on a vehicle ahead faster than this costs")
    pref_sigma_inverse_ttc: float = param(0.125, span(0, 100, True), "1/s",
                                          "sigma of the inverse-TTC term")
    # safety preference (docs/model.md, "Safety preference")
    g_safety: float = param(-1000.0, span(-1e9, 0), "nats",
                            "per step at a full deficit, times the particle's weight (<= 0)")
    safety_response_time: float = param(1.0, span(0, 5), "s",
                                        "the ego's response time before it brakes")
    safety_brake: float = param(8.0, span(0, 16, True), "m/s^2", "the ego's maximum braking")
    safety_decel_lead: float = param(8.0, span(0, 16, True), "m/s^2",
                                     "|a_OV,min| of a vehicle ahead going the ego's way")
    safety_decel_crossing: float = param(6.0, span(0, 16, True), "m/s^2",
                                         "|a_OV,min| of a vehicle crossing the ego's path")
    safety_decel_oncoming: float = param(4.0, span(0, 16, True), "m/s^2",
                                         "|a_OV,min| of an oncoming vehicle in the ego's path")
    safety_min_gap: float = param(2.0, span(0, 50), "m", "the gap left when both have stopped")
    safety_lateral_margin: float = param(0.5, span(0, 10), "m",
                                         "in the ego's path: lateral overlap plus this margin")
    safety_deficit_scale: float = param(5.0, span(0, 1e3, True), "m",
                                        "a deficit of this many metres is a full violation")
    # human motor limits of the pedals (docs/model.md, "Motor limits"): executed and predicted alike
    pedal_hold_time: float = param(0.0, span(0, 5), "s",
                                   "between accelerator and brake the foot holds pedal_hold_accel "
                                   "this long; 0: off (the model's 0.2 s: docs/model.md)")
    pedal_hold_accel: float = param(-0.1, span(-2, 0), "m/s^2",
                                    "the acceleration with the foot off both pedals")
    jerk_max: float = param(12.0, span(0, 1e3, True), "m/s^3",
                            "|da/dt| of the executed acceleration; 1000: no limit")
    # outputs
    save_predictions: bool = param(False, None, "bool",
                                   "write the predicted trajectories to predictions.npz")

    @functools.cached_property
    def kernel(self):
        """The parameters as the kernels read them (:func:`.records.kernel_records`), built once."""
        # imported here: the records' types come with the compiled kernels, whose start-up
        # (7 s against 0.8 s for this module, measured with -X importtime) `aif-sumo params`
        # and the checks of a scenario do not need
        from .records import kernel_records
        return kernel_records(self)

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
        if self.collision_cost not in ("first", "running_min"):
            raise ParamRangeError("collision_cost", "collision_cost must be 'first' or 'running_min'")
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


#: the valid range of every numeric parameter, read from its field (:func:`~.ranges.param`)
RANGES: dict[str, Range] = {f.name: field_info(f)[0] for cls in (DriverParams, EmotionParams)
                            for f in dataclasses.fields(cls) if field_info(f)[0] is not None}


def parameter_info(name: str) -> tuple[str, str, str]:
    """The valid range of a parameter as text ('' for a non-number), its unit and its meaning,
    as its field declares them (``aif-sumo params``)."""
    valid, unit, meaning = field_info(_fields()[name][1])
    return ("" if valid is None else str(valid)), unit, meaning


def describe_parameters(params: Params | None = None) -> list[tuple[str, str, Any]]:
    """``(name, group, value)`` rows for every parameter, for listing on the command line."""
    params = params or Params()
    return [(name, group, getattr(getattr(params, group), name)) for name, (group, _) in sorted(_fields().items())]
