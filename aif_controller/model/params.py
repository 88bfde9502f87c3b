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


@dataclass(frozen=True)
class DriverParams:
    """The active inference driver. Defaults follow Schumann et al. 2025 (``docs/model.md``).

    Units are SI; angles in rad. ``docs/model.md`` gives the source of every default.
    """

    # planning
    dt: float = 0.2  # planning step (s); SUMO's step length must divide it
    horizon: int = 30  # H, actions per policy (6 s at dt = 0.2 s)
    cem_samples: int = 100  # policies sampled per CEM iteration
    cem_elites: int = 10  # elites refitting the CEM Gaussian
    cem_iterations: int = 10  # CEM iterations of the per-step search of the appended action
    cem_iterations_replan: int = 20  # CEM iterations of a full replan
    cem_std_accel: float = 2.0  # initial CEM std of the acceleration (m/s^2)
    cem_std_steer_rate: float = 0.15  # initial CEM std of the steering rate (rad/s)
    cem_knots: int = 6  # CEM samples a policy as this many piecewise-linear knots over H
    reference_extension: str = "hold"  # the reference's new last action: CEM "search" or zero ("hold")
    surprise_rate: float = 10 ** -4.65  # lambda, E_t = E_{t-1} + lambda * eps_t (calibrated: docs/model.md)
    surprise_threshold: float = 1.0  # replan fully when E_t reaches it
    epistemic_weight: float = 1.0  # alpha in G = -sum(g_prag + alpha * g_epist)
    # belief
    particles: int = 75  # N_p per other vehicle
    perception_range: float = 250.0  # other vehicles farther than this (m) are not perceived
    obs_sigma_pos: float = 0.1  # observation noise of x and y (m)
    obs_sigma_heading: float = 0.005  # observation noise of the heading (rad)
    obs_sigma_speed: float = 0.1  # observation noise of the speed (m/s)
    belief_sigma_accel: float = 3.0  # random walk of the acceleration per step, belief update (m/s^2)
    belief_sigma_steer_rate: float = 0.4575  # random walk of the steering rate, belief update (rad/s)
    accel_walk_time: float = 1.0  # the acceleration's walk reaches belief_sigma_accel after this time (s)
    steer_walk_time: float = 25.0  # the steering rate's walk reaches belief_sigma_steer_rate after this time (s)
    prediction_noise_scale: float = 0.2  # the random walk's scale over the horizon
    prediction_accel_decay_time: float = 2.0  # predicted accelerations decay with this time constant (s); 0: pure walk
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
    pref_sigma_accel: float = 0.1  # (m/s^2)
    pref_sigma_steer_rate: float = 0.02  # (rad/s)
    g_lane_change: float = -1000.0  # g_LC, at the lane boundary and in an opposite lane
    g_off_road: float = -15000.0  # g_LL
    g_collision: float = -10000.0  # g_C, times the severity
    severity_speed: float = 10.0  # severity = max(dv / severity_speed, severity_min)
    severity_min: float = 0.2
    # outputs
    save_predictions: bool = False  # write the predicted trajectories to predictions.npz

    def __post_init__(self):
        positive_int = ("horizon", "cem_samples", "cem_elites", "cem_iterations",
                        "cem_iterations_replan", "particles", "norm_candidates", "cem_knots")
        for name in positive_int:
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1")
        if self.cem_elites > self.cem_samples:
            raise ValueError("cem_elites must not exceed cem_samples")
        if self.cem_knots > self.horizon:
            raise ValueError("cem_knots must not exceed horizon")
        positive = ("dt", "accel_walk_time", "steer_walk_time", "surprise_rate", "surprise_threshold", "perception_range", "obs_sigma_pos",
                    "obs_sigma_heading", "obs_sigma_speed", "pref_sigma_speed", "pref_sigma_accel",
                    "pref_sigma_steer_rate", "severity_speed", "row_comfort_decel", "row_max_decel",
                    "yield_gap")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive")
        if not 0 < self.norm_p_gross <= self.norm_p_marginal <= 1:
            raise ValueError("norm compliances must satisfy 0 < norm_p_gross <= norm_p_marginal <= 1")
        if not self.g_stop_line <= 0:
            raise ValueError("g_stop_line must be at most 0 (a log preference in residual form)")
        if self.reference_extension not in ("search", "hold"):
            raise ValueError("reference_extension must be 'search' or 'hold'")
        if self.prediction_steering not in ("hold", "walk"):
            raise ValueError("prediction_steering must be 'hold' or 'walk'")


@dataclass(frozen=True)
class Params:
    """Everything a run of the driver is configured with."""

    driver: DriverParams = field(default_factory=DriverParams)
    emotion: EmotionParams = field(default_factory=EmotionParams)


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
        if isinstance(default, int):
            return int(text)
        if isinstance(default, float):
            return float(text)
        if isinstance(default, tuple):
            return tuple(part.strip() for part in text.split(","))
    except ValueError:
        kind = type(default).__name__
        raise UserError(f"{source}: parameter '{name}' expects a {kind}, got '{raw}'") from None
    return text


def resolve_params(overrides: Iterable[tuple[str, Any, str]] = (), base: Params | None = None) -> Params:
    """Apply ``(name, value, source)`` overrides in order to ``base`` (default: the defaults).

    ``value`` may be a string (from a SUMO param or the command line) or already typed; ``source``
    names where it came from (a file, ``--set``) for the error message. Later overrides win.
    Raises :class:`UserError` for an unknown name, an unparsable value or a value out of range.
    """
    base = base or Params()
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
    try:
        driver = dataclasses.replace(base.driver, **changes["driver"])
        emotion = dataclasses.replace(base.emotion, **changes["emotion"])
    except (ValueError, TypeError) as exc:
        culprit = next((n for n in sources if n in str(exc)), None)
        where = sources.get(culprit, "parameters") if culprit else ", ".join(sorted(set(sources.values())))
        raise UserError(f"{where}: {exc}") from None
    return Params(driver=driver, emotion=emotion)


def describe_parameters(params: Params | None = None) -> list[tuple[str, str, Any]]:
    """``(name, group, value)`` rows for every parameter, for listing on the command line."""
    params = params or Params()
    return [(name, group, getattr(getattr(params, group), name)) for name, (group, _) in sorted(_fields().items())]
