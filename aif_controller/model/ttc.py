"""The inverse-TTC preference of ``g_prag`` (docs/model.md, "Inverse time to collision"): the
driver prefers to close on a vehicle ahead no faster than ``pref_inverse_ttc``, one-sided.
"""
from __future__ import annotations

import numpy as np

from . import kernels
from .ego import Other
from .params import DriverParams


def inverse_ttc_terms(ego_traj, ego_len: float, ego_wid: float, others: list[Other],
                      params: DriverParams, step_slice=slice(None)) -> np.ndarray:
    """The inverse-TTC part of ``g_prag`` (M, h), ≤ 0; zeros when ``g_inverse_ttc`` is 0.

    ``ego_traj`` (M, h, 5) are the ego's states at the horizon steps ``step_slice`` of the
    predictions. For each particle ahead of the ego in its lane (:func:`.kernels.inverse_ttc_step`)
    ``x = τ⁻¹`` = closing speed / bumper gap (1/s), the small-angle limit of the looming ratio
    ``φ̇/φ``; the step's term is ``g_inverse_ttc · Σ_i w_i max(0, x − pref_inverse_ttc)² /
    (2 pref_sigma_inverse_ttc²)``: closing faster than a TTC of 1/``pref_inverse_ttc`` costs,
    slower or opening does not.
    """
    m, h = ego_traj.shape[:2]
    g = np.zeros((m, h))
    if params.g_inverse_ttc == 0.0:
        return g
    ego = np.ascontiguousarray(ego_traj, dtype=float)
    for o in others:
        traj = np.ascontiguousarray(o.traj[:, step_slice], dtype=float)
        kernels.inverse_ttc_step(ego, float(ego_len), float(ego_wid), traj, float(o.length),
                                 float(o.width), np.ascontiguousarray(o.weights, dtype=float),
                                 float(params.safety_lateral_margin),
                                 float(params.pref_inverse_ttc),
                                 float(params.pref_sigma_inverse_ttc),
                                 float(params.g_inverse_ttc), g)
    return g
