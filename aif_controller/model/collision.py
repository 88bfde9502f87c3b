"""The collision term of ``g_prag`` (docs/model.md, "Preferences"): each particle of another
vehicle's prediction that the ego's footprint overlaps, counted once at its first overlap, or
(``collision_cost = "running_min"``) at every step from it on.
"""
from __future__ import annotations

import numpy as np

from . import kernels
from .ego import Other
from .params import DriverParams


def collision_terms(ego_traj, ego_len: float, ego_wid: float, others: list[Other],
                    params: DriverParams, step_slice=slice(None), already=None):
    """Collision part of ``g_prag`` (M, h) and per-vehicle hit masks (M, P).

    ``ego_traj`` (M, h, 5) are the ego's states at the horizon steps ``step_slice`` of the
    predictions. A particle counts once per trajectory, at its first overlap (footprints as
    :func:`~.geometry.obb_overlap` tests them), with weight ``w_i * g_C * severity``,
    ``severity = max(dv / severity_speed, severity_min)`` and ``dv`` the relative speed at
    impact. With ``collision_cost = "running_min"`` a particle costs from its first overlap to
    the horizon's end, at each step the most severe of its overlaps so far (a crash ends the
    trip; docs/model.md, Preferences). ``already``: per vehicle (M, P) or (1, P) masks of
    particles that collided at earlier steps (they are not counted again: over the candidates
    of one prefix what they cost is the same). The pairs are tested by
    :func:`.kernels.collision_step`.
    """
    m, h = ego_traj.shape[:2]
    g = np.zeros((m, h))
    hits = []
    ego = np.ascontiguousarray(ego_traj, dtype=float)
    consts = (params.g_collision, params.severity_speed, params.severity_min,
              params.collision_cost == "running_min")
    for j, o in enumerate(others):
        traj, size, weights, none, trig = _collision_inputs(o, step_slice)
        before = none if already is None else np.ascontiguousarray(already[j], dtype=bool)
        hits.append(kernels.collision_step(ego, float(ego_len), float(ego_wid), traj, *size,
                                           weights, before, *consts, g, trig))
    return g, hits


def _collision_inputs(o: Other, step_slice: slice) -> tuple:
    """What :func:`.kernels.collision_step` reads of ``o`` at the steps ``step_slice``, kept
    with ``o`` (a policy search tests the same particles in every iteration): the particles
    (P, h, 7) contiguous, the size, the weights, :func:`_none_collided` and the
    :func:`_heading_trig`."""
    key = ("collision", step_slice.start, step_slice.stop, step_slice.step)
    out = o.cache.get(key)
    if out is None:
        traj = np.ascontiguousarray(o.traj[:, step_slice], dtype=float)  # (P, h, 7)
        out = o.cache[key] = (traj, (float(o.length), float(o.width)),
                              np.ascontiguousarray(o.weights, dtype=float), _none_collided(o),
                              _heading_trig(o, step_slice))
    return out


def _heading_trig(o: Other, step_slice: slice) -> np.ndarray:
    """The cosines and sines (P, h, 2) of ``o``'s predicted headings at the steps
    ``step_slice`` that :func:`.kernels.collision_step` has needed so far (NaN for the
    others), kept with ``o``: a policy search tests the same particles in every iteration."""
    key = ("trig", step_slice.start, step_slice.stop, step_slice.step)
    trig = o.cache.get(key)
    if trig is None:
        trig = o.cache[key] = np.full(o.traj[:, step_slice].shape[:2] + (2,), np.nan)
    return trig


def _none_collided(o: Other) -> np.ndarray:
    """The (1, P) mask of no particle of ``o`` in contact (read only), kept with ``o``."""
    out = o.cache.get("none collided")
    if out is None:
        out = o.cache["none collided"] = np.zeros((1, len(o.weights)), dtype=bool)
    return out


def _finite_weights(o: Other) -> bool:
    """Whether every weight of ``o`` is finite, kept with ``o``: then a mask of no particle
    times the weights is 0 (a NaN or infinite weight would make it NaN)."""
    out = o.cache.get("finite weights")
    if out is None:
        out = o.cache["finite weights"] = bool(np.isfinite(o.weights).all())
    return out
