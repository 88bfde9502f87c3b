"""The collision-avoidance model's own runs, condition by condition: the authors' simulation
deposit (OSF project gs4bu, 32 seeds per lead-braking condition), as re-analysed by a public
replication (``docs/reproduction-collision-avoidance.md``, Against the published model's own
runs). These are that model's outputs, not human data.

A value is ``(lo, hi)``: one number where the deposit gives one (``lo == hi``), the range over
the gaps where it gives a range for several gaps at once (``20 m/s, 2.0–3.5 s``).
"""
from __future__ import annotations

#: the columns of :data:`LEAD_BRAKING`, shares of a condition's runs; the strategies are those of
#: ``collision_avoidance.strategy`` and each run has exactly one
SHARES = ("collision", "left the road", "lane change", "brake only", "brake + steer")

_ZERO = (0.0, 0.0)


def _one(*values):
    return tuple((v, v) if isinstance(v, float) else v for v in values)


#: (v0 m/s, gaps s) -> the shares of :data:`SHARES`
_ROWS = {
    (10, (0.5,)): _one(1.0, 0.0, 0.0, 0.0, 0.0),
    (10, (1.0, 1.5, 2.0, 2.5, 3.0, 3.5)): _one(0.0, 0.0, 0.0, 1.0, 0.0),
    (15, (0.5,)): _one(0.875, 0.0, 0.125, 0.0, 0.0),
    (15, (1.0,)): _one(0.0, 0.0, 0.906, 0.031, 0.062),
    (15, (1.5,)): _one(0.0, 0.0, 0.781, 0.062, 0.156),
    (15, (2.0,)): _one(0.0, 0.0, 0.562, 0.344, 0.094),
    (15, (2.5,)): _one(0.0, 0.0, 0.156, 0.562, 0.281),
    (15, (3.0,)): _one(0.0, 0.0, 0.188, 0.688, 0.125),
    (15, (3.5,)): _one(0.0, 0.0, 0.250, 0.656, 0.094),
    (20, (0.5,)): _one(0.062, 0.094, 0.656, 0.0, 0.188),
    (20, (1.0,)): _one(0.0, 0.0, 0.656, 0.0, 0.344),
    (20, (1.5,)): _one(0.0, 0.031, 0.500, 0.0, 0.469),
    (20, (2.0, 2.5, 3.0, 3.5)): _one(0.0, (0.0, 0.031), (0.56, 0.59), (0.0, 0.031), (0.375, 0.438)),
    (25, (0.5,)): _one(0.094, 0.719, 0.125, 0.0, 0.062),
    (25, (1.0, 1.5, 2.0, 2.5, 3.0, 3.5)): _one(0.0, (0.44, 0.69), (0.19, 0.44), 0.0, (0.09, 0.19)),
}

#: (v0 m/s, gap s) -> {share: (lo, hi)}, the 28 lead-braking conditions
LEAD_BRAKING = {(float(v), gap): dict(zip(SHARES, shares))
                for (v, gaps), shares in _ROWS.items() for gap in gaps}

#: (v0 m/s, gap s) -> median brake response time (s): the first a < -1 m/s^2 after the lead's
#: brake onset; the deposit gives it at these four gaps only
BRAKE_RESPONSE = {(float(v), gap): rt for v, rts in (
    (10, (0.8, 0.8, 1.2, 1.8)), (15, (0.6, 0.8, 1.2, 1.8)),
    (20, (0.6, 0.8, 1.2, 2.0)), (25, (0.9, 1.4, 1.8, 2.4)))
    for gap, rt in zip((0.5, 1.5, 2.5, 3.5), rts)}

#: over all 896 lead-braking runs: the brake response time's median and quartiles (s), and the
#: share of runs that collided
ALL_LEAD_BRAKING = {"brake_rt": (1.20, 0.80, 1.80), "collision": 0.073}

#: lateral incursion, per variant: the collision rate with the paper's 100 CEM samples and with
#: 1,000 (the latter for information), and the side of the swerves (None: not given)
INCURSION = {"shallow": {"collision": 0.063, "collision_1000": 0.031, "swerve": "right"},
             "medium": {"collision": 0.823, "collision_1000": 0.516, "swerve": None},
             "steep": {"collision": None, "collision_1000": None, "swerve": "left"}}

#: right-turn conflict, per variant: the ego's speed (m/s) and distance (m) at the start, the
#: ego's time to arrival (s) at the other car's release and the other car's speed then (m/s)
INTERSECTION = {"stopped": {"start_speed": (14.7, 16.3), "start_distance": (36.0, 40.0),
                            "release_tta": (4.0, 4.0), "release_other_speed": (0.0, 0.0)},
                "rolling": {"start_speed": (14.7, 16.3), "start_distance": (36.0, 40.0),
                            "release_tta": (1.5, 1.5), "release_other_speed": (6.8, 6.8)}}
