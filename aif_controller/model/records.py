"""The parameters as the kernels read them: one small record per concept, built once per
:class:`~.params.DriverParams` (its :attr:`~.params.DriverParams.kernel`), from the resolved
parameters and the model's constants.
"""
from __future__ import annotations

from typing import NamedTuple

from .kernels.prediction import Norms
from .kernels.preferences import Comfort
from .kernels.safety import Safety
from .kinematics import LIMITS
from .road import COS_ALIGNED


class KernelRecords(NamedTuple):
    """The records of one set of parameters: ``norms`` (the transition model), ``safety`` (the
    safety test) and ``comfort`` (the comfort terms)."""

    norms: Norms
    safety: Safety
    comfort: Comfort


def kernel_records(p) -> KernelRecords:
    """The :class:`KernelRecords` of :class:`~.params.DriverParams` ``p``."""
    norms = Norms(p.norm_candidates, LIMITS.steer_rate, LIMITS.steer, p.dt, 0.5 * p.norm_lookahead,
                  2 if p.norm_lookahead > 0 else 0, COS_ALIGNED, p.row_comfort_decel,
                  p.row_max_decel, p.norm_p_marginal, p.norm_p_gross, LIMITS.accel)
    safety = Safety(float(p.safety_min_gap),
                    float(min(p.safety_decel_lead, p.safety_decel_crossing,
                              p.safety_decel_oncoming)),
                    float(p.safety_brake), float(p.safety_response_time),
                    float(p.safety_decel_lead), float(p.safety_decel_oncoming),
                    float(p.safety_decel_crossing), float(p.safety_lateral_margin),
                    float(p.safety_deficit_scale))
    comfort = Comfort(2 * p.pref_sigma_speed ** 2, float(p.pref_speed_quadratic_max),
                      2 * p.pref_sigma_accel ** 2, float(p.pref_accel_quadratic_max),
                      2 * p.pref_sigma_steer_rate ** 2, float(p.pref_steer_rate_quadratic_max))
    return KernelRecords(norms, safety, comfort)
