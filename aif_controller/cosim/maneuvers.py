"""Scripted manoeuvres of other vehicles, declared in the route file with ``aif.maneuver`` params.

Pure geometry, no SUMO: the runner asks :class:`ScriptedManeuver` where the vehicle should be and
places it there with ``moveToXY``. States follow the model conventions: footprint centre (m),
mathematical heading (rad), speed (m/s).

A route file declares a manoeuvre on a ``<vehicle>`` (or its ``<vType>``)::

    <param key="aif.maneuver" value="lateral_incursion"/>
    <param key="aif.maneuver.trigger_ttc" value="5.15"/>      <!-- s -->
    <param key="aif.maneuver.lateral_offset" value="4.15"/>   <!-- m, + = the vehicle's own left -->
    <param key="aif.maneuver.duration" value="2.5"/>          <!-- s -->
    <param key="aif.maneuver.profile" value="sigmoid"/>       <!-- or linear -->
    <param key="aif.maneuver.steepness" value="10"/>          <!-- sigmoid only -->

**Trigger.** The manoeuvre starts at the first SUMO step at which the time-to-collision with the
ego, measured along the manoeuvring vehicle's own heading, is at most ``trigger_ttc``: the gap
between the two footprints along that axis (centre distance projected on it, minus the two
half-lengths) divided by the closing speed along it. A vehicle that is not closing in on the ego
never triggers.

**Lateral incursion.** From the trigger on, the vehicle keeps its trigger speed ``v0`` along its
trigger heading ``u0`` and adds a lateral displacement ``lateral_offset * s(tau / duration)`` along
the left normal ``n0`` of ``u0``, ``tau`` the time since the trigger and ``s`` rising from 0 to 1::

    p(tau) = p0 + v0 tau u0 + lateral_offset s(tau / duration) n0

Its heading is the direction of its velocity and its speed the velocity's norm, so the footprint
turns into the incursion and straightens out again. After ``duration`` it drives on straight at
the new lateral position. Profiles: ``linear`` (``s(u) = u``, a constant lateral speed) and
``sigmoid``, a logistic curve of the given ``steepness`` rescaled to run exactly from 0 to 1 on
``u in [0, 1]``: smooth at both ends and steepest half-way, its peak lateral speed
``steepness / 4 / (1 - 2 sigma(-steepness / 2))`` times ``lateral_offset / duration``.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError

KIND_KEY = "aif.maneuver"
PREFIX = "aif.maneuver."
KINDS = ("lateral_incursion",)
PROFILES = ("sigmoid", "linear")


@dataclass(frozen=True)
class ManeuverSpec:
    """A scripted manoeuvre as declared in the route file (SI units)."""

    kind: str = "lateral_incursion"
    trigger_ttc: float = 5.15  # s: start when the time-to-collision with the ego falls to this
    lateral_offset: float = 3.65  # m: final lateral displacement, + = the vehicle's own left
    duration: float = 2.5  # s: time to complete the lateral displacement
    profile: str = "sigmoid"  # "sigmoid" or "linear"
    steepness: float = 10.0  # logistic steepness of the sigmoid profile (dimensionless)


#: the valid range of each number (docs/scenarios.md): beyond these a manoeuvre is a typo (a car
#: does not jump 1e9 m sideways) or overflows (a logistic steepness of 1e6)
RANGES = {"trigger_ttc": (0.0, 60.0), "lateral_offset": (-50.0, 50.0), "duration": (0.0, 60.0),
          "steepness": (0.0, 100.0)}
_POSITIVE = ("trigger_ttc", "duration", "steepness")
KNOWN_KEYS = (KIND_KEY,) + tuple(PREFIX + k for k in ("trigger_ttc", "lateral_offset", "duration",
                                                      "profile", "steepness"))


def is_maneuver_key(key: str) -> bool:
    return key == KIND_KEY or key.startswith(PREFIX)


def parse_maneuver(params: Mapping[str, str], source: str, partial: bool = False) -> ManeuverSpec | None:
    """The manoeuvre declared by ``params`` (``aif.maneuver*`` key -> text), or None if none is.

    ``source`` names where the params come from (route file and vehicle) for the error message.
    Raises :class:`UserError` for an unknown key, an unknown kind or profile, a number out of its
    range (``RANGES``), or ``aif.maneuver.*`` keys without ``aif.maneuver`` (unless ``partial``:
    a vType's keys that its vehicles complete).
    """
    values: dict[str, object] = {}
    for key, raw in params.items():
        if not is_maneuver_key(key):
            continue
        if key not in KNOWN_KEYS:
            raise UserError(f"{source}: unknown manoeuvre parameter '{key}'; "
                            f"known: {', '.join(KNOWN_KEYS)}")
        text = str(raw).strip()
        if key == KIND_KEY:
            if text not in KINDS:
                raise UserError(f"{source}: unknown manoeuvre '{text}' in param '{key}'; "
                                f"known: {', '.join(KINDS)}")
            values["kind"] = text
            continue
        name = key[len(PREFIX):]
        if name == "profile":
            if text not in PROFILES:
                raise UserError(f"{source}: param '{key}' must be one of {', '.join(PROFILES)}, "
                                f"got '{text}'")
            values[name] = text
            continue
        try:
            number = float(text)
        except ValueError:
            number = math.nan
        lo, hi = RANGES[name]
        low_ok = number > lo if name in _POSITIVE else number >= lo
        if not (math.isfinite(number) and low_ok and number <= hi):
            bounds = f"{'(' if name in _POSITIVE else '['}{lo:g}, {hi:g}]"
            raise UserError(f"{source}: param '{key}' must be a number in {bounds} (SI units), "
                            f"got '{text}'")
        values[name] = number
    if "kind" not in values:
        if values and not partial:
            raise UserError(f"{source}: manoeuvre params ({', '.join(PREFIX + k for k in values)}) "
                            f"without {KIND_KEY}; add <param key=\"{KIND_KEY}\" "
                            f"value=\"{KINDS[0]}\"/> or remove them")
        return None
    return ManeuverSpec(**values)


def profile(u, kind: str = "sigmoid", steepness: float = 10.0):
    """Lateral profile ``s(u)`` and its derivative ``ds/du`` at ``u`` (clipped to [0, 1])."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    if kind == "linear":
        inside = (u > 0.0) & (u < 1.0)
        return u, np.where(inside, 1.0, 0.0)
    k = float(steepness)
    lo = 1.0 / (1.0 + math.exp(0.5 * k))
    span = 1.0 - 2.0 * lo
    sig = 1.0 / (1.0 + np.exp(-k * (u - 0.5)))
    s = (sig - lo) / span
    ds = k * sig * (1.0 - sig) / span
    edge = (u <= 0.0) | (u >= 1.0)
    return np.where(u >= 1.0, 1.0, np.where(u <= 0.0, 0.0, s)), np.where(edge, 0.0, ds)


def longitudinal_ttc(state, length: float, ego_state, ego_length: float) -> float:
    """Time-to-collision (s) of a vehicle with the ego along the vehicle's own heading.

    ``state``, ``ego_state``: (x, y, theta, v, ...) centre states. The gap is the centre distance
    projected on the vehicle's heading minus both half-lengths (0 if they already overlap along
    it); the closing speed is the rate at which that distance shrinks. Returns ``inf`` when the
    two are not closing in.
    """
    x, y, theta, v = (float(c) for c in state[:4])
    ex, ey, etheta, ev = (float(c) for c in ego_state[:4])
    ux, uy = math.cos(theta), math.sin(theta)
    d = (ex - x) * ux + (ey - y) * uy  # > 0: the ego is ahead along the vehicle's heading
    d_rate = ev * (math.cos(etheta) * ux + math.sin(etheta) * uy) - v
    sign = 1.0 if d >= 0 else -1.0
    closing = -sign * d_rate
    if closing <= 0.0:
        return math.inf
    gap = max(abs(d) - 0.5 * (length + ego_length), 0.0)
    return gap / closing


def incursion_state(spec: ManeuverSpec, start, tau):
    """Centre state ``(x, y, theta, v)`` (each of tau's shape) ``tau`` s after the trigger.

    ``start``: (x, y, theta, v) at the trigger.
    """
    x0, y0, theta0, v0 = (float(c) for c in start[:4])
    tau = np.asarray(tau, dtype=float)
    ux, uy = math.cos(theta0), math.sin(theta0)
    nx, ny = -uy, ux
    s, ds = profile(tau / spec.duration, spec.profile, spec.steepness)
    lat = spec.lateral_offset * s
    lat_rate = spec.lateral_offset * ds / spec.duration
    along = v0 * tau
    x = x0 + along * ux + lat * nx
    y = y0 + along * uy + lat * ny
    vx = v0 * ux + lat_rate * nx
    vy = v0 * uy + lat_rate * ny
    speed = np.hypot(vx, vy)
    theta = np.where(speed > 0.0, theta0 + np.arctan2(lat_rate, v0), theta0)
    return x, y, theta, speed


@dataclass
class ScriptedManeuver:
    """The manoeuvre of one vehicle over a run: waiting for its trigger, then scripted."""

    vehicle_id: str
    spec: ManeuverSpec
    trigger_time: float | None = None
    start: tuple[float, float, float, float] | None = field(default=None)

    @property
    def active(self) -> bool:
        return self.trigger_time is not None

    def check_trigger(self, time: float, state, length: float, ego_state, ego_length: float) -> bool:
        """Trigger at ``time`` (s) if the time-to-collision is at most ``trigger_ttc``."""
        if self.active:
            return False
        if longitudinal_ttc(state, length, ego_state, ego_length) <= self.spec.trigger_ttc:
            self.trigger_time = float(time)
            self.start = tuple(float(c) for c in state[:4])
            return True
        return False

    def state_at(self, time: float) -> tuple[float, float, float, float]:
        """Centre state (x, y, theta, v) at ``time`` (s); only once triggered."""
        x, y, theta, v = incursion_state(self.spec, self.start, time - self.trigger_time)
        return float(x), float(y), float(theta), float(v)
