"""Compile (or load from numba's cache) every kernel on a tiny input, so that the first planning
step does not pay for it.
"""
from __future__ import annotations

import os

import numpy as np

from .libm import libm_arcsin, libm_arctan, libm_arctan2, libm_slip, libm_tan
from .frame import nearest_aligned, on_lanes, points_box
from .rng import draw_pcg64, pcg64_state
from .norms import state_compliance
from .prediction import Norms, Vehicle, candidates, log_likelihood, predict
from .collision import collision_step
from .ttc import inverse_ttc_step
from .kinematics import executed_rollout, motor_filter, rollout
from .safety import (Safety, cos_tol, ego_box, ego_path, gap_deficits, near_box, near_steps,
                     particle_groups, safety_finish, safety_path, safety_rows, safety_sums)
from .preferences import Comfort, safety_add, safety_end, standstill
from .search import cem_refit, evaluation_sums, knot_policies
from .route import nearest_blocks, route_blocks, route_following, route_lookup
from .looming import looming_gain


def warm_up() -> None:
    """Compile (or load from the cache) every kernel on a tiny input."""
    warm_terms()
    warm_prediction()


def cached() -> bool:
    """Whether numba's cache holds the kernels (their index files exist), so that
    :func:`warm_up` loads rather than compiles them. A kernel of each half is looked at."""
    try:
        return all(os.path.exists(k._cache._cache_file._index_path) for k in (predict, safety_rows))
    except AttributeError:  # another numba's cache layout: say nothing is known
        return True


def warm_terms() -> None:
    """The kernels of the expected free energy's terms, the ego's rollout and the search: about
    three fifths of the compile time (the other part: :func:`warm_prediction`)."""
    # the records with the types of those the model builds (records.kernel_records)
    sf = Safety(2.0, 4.0, 8.0, 1.0, 8.0, 4.0, 6.0, 0.5, 5.0)
    p = np.zeros((2, 7))
    p[:, 3] = 10.0
    z = np.zeros((2, 3))
    seg = np.array([[-100.0, 0.0, 1.0, 0.0, 200.0, 1.8]])
    g = np.zeros((2, 3))
    collision_step(np.zeros((2, 3, 5)), 4.2, 1.7, np.zeros((2, 3, 7)), 4.2, 1.7, np.full(2, 0.5),
                   np.zeros((1, 2), dtype=np.bool_), -1.0, 10.0, 0.2, False, g,
                   np.full((2, 3, 2), np.nan))
    inverse_ttc_step(np.zeros((2, 3, 5)), 4.2, 1.7, np.zeros((2, 3, 7)), 4.2, 1.7, np.full(2, 0.5),
                     0.5, 0.2, 0.125, -1.0, g)
    motor_filter(z, 0.0, 0, 0, -0.1, 1, 2.4)
    looming_gain(np.zeros((2, 3, 5)), np.ones((3, 4)), np.tile(np.eye(4), (3, 1, 1)), 1.8, 0.002,
                 np.ones(4))
    rollout(np.zeros((2, 5)), z, z, 0.2, 8.0, 1.22, 0.6, 1.3, 8.0)
    executed_rollout(np.zeros(5), np.zeros((2, 3, 2)), 0.0, 0, 0, -0.1, 1, 2.4, 0.2, 8.0, 1.22,
                     0.6, 1.3, 8.0)
    nearest_aligned(np.zeros((2, 2)), np.ones((2, 2)), 0.0, 0.0, 1.0, 0.0, 0.5)
    blocks = route_blocks(np.zeros((2, 2)), np.zeros(2), 1)
    nearest_blocks(np.zeros((2, 2)), np.ones((2, 2)), blocks, 1, 0.0, 0.0, 1.0, 0.0, 0.5)
    route_lookup(np.zeros((2, 2)), np.ones((2, 2)), np.zeros(2), blocks, 1, np.zeros((2, 5)),
                 np.ones(2), np.zeros(2), np.zeros(2), np.zeros(2), 0.5, 2.0)
    on_lanes(np.zeros((2, 2)), seg)
    points_box(np.zeros((2, 2)))
    knot_policies(np.zeros((3, 2)), np.ones((3, 2)), np.zeros((2, 2, 2)), 8.0, 1.22)
    standstill(np.zeros((2, 3)), np.ones((2, 3)), np.zeros((2, 3)), 10.0, 0.5, 1.0)
    safety_add(np.zeros((2, 3)), np.ones((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), -1.0)
    for m in (2, 0):
        safety_end(np.zeros((2, 3)), np.ones((2, 3)), np.ones((2, 1)), np.zeros((2, 3, 5)),
                   np.zeros((m, 3, 2)), 10.0, Comfort(0.5, 1.0, 0.02, 4.0, 0.02, 1.0))
    lo, hi, _ = ego_box(np.zeros((2, 3, 5)))
    ego_path(np.zeros((2, 3, 5)), np.zeros((2, 3)))
    for reached in (np.zeros((0, 3), dtype=np.bool_), np.zeros((2, 3), dtype=np.bool_)):
        for ge in (np.zeros((2, 3)), np.broadcast_to(np.zeros(3), (2, 3))):
            evaluation_sums(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), reached, ge,
                            1.0)
    cem_refit(np.zeros((3, 4)), np.zeros(3), 2, np.zeros(4))
    near_box(lo, hi, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), 1.0)
    f = np.zeros((2, 3), dtype=np.float32)
    f32 = np.float32(1.0)
    pts, z32 = np.zeros((3, 2, 2), dtype=np.float32), np.zeros((3, 2), dtype=np.float32)
    for size in (1, 2):
        groups = particle_groups(pts, z32, 4.0, size)
        for only in (False, True):
            mi, hi, j, sp, rel, cv = safety_path(f, f, f, f + 1, f, f, f == 0, pts, z32, z32,
                                                 groups, f, f32, f32, f32, sf, only)
    dv = gap_deficits(hi, j, mi, sp, np.cos(rel), np.zeros((3, 2), dtype=np.float32), f, f32, sf)
    safety_sums(mi, hi, j, dv, cv, np.full(2, 0.5), np.zeros((1, 2), dtype=np.bool_), 5.0, 2, 3)
    u_sum, _, ri, rk, start, ej, need, s, rel = safety_rows(
        f, f, f, f + 1, f, f, f == 0, pts, z32, z32, groups, f, f32, f32, f32, sf,
        np.full(2, 0.5), np.zeros((1, 2), dtype=np.bool_), np.ones((3, 2)), np.zeros((3, 2)),
        near_steps(np.zeros((3, 2)), np.ones((3, 2)), *np.zeros((4, 3)), 1.0))
    safety_finish(u_sum, ri, rk, start, ej, need, s, np.cos(rel), z32, f, np.full(2, 0.5), f32,
                  sf)
    cos_tol()


def warm_prediction() -> None:
    """The kernels of the predictions, the belief update, the norms and the route following."""
    p = np.zeros((2, 7))
    p[:, 3] = 10.0
    seg = np.array([[-100.0, 0.0, 1.0, 0.0, 200.0, 1.8]])
    row = np.array([[-100.0, 0.0, 1.0, 0.0, 200.0, 100.0, 0.0]])
    norms = Norms(3, 1.2, 0.6, 0.2, 1.0, 2, 0.5, 3.0, 8.0, 1e-3, 1e-5, 8.0)
    walk = (1.0, 0.1, False, 1.0, 1.0)
    blocks = route_blocks(np.zeros((2, 2)), np.zeros(2), 1)
    st0 = pcg64_state(np.random.default_rng(0))
    draw_pcg64(st0.copy(), 2, 3, 1, True)
    libm_slip(np.zeros(2))
    libm_tan(np.zeros(2))
    libm_arctan(np.zeros(2))
    libm_arcsin(np.zeros(2))
    libm_arctan2(np.zeros(2), np.ones(2))
    log_likelihood(np.zeros(4), p, np.ones(4))
    for r in (row, row[:0]):
        state_compliance(0.0, 0.0, 0.0, 10.0, seg, r, np.zeros(len(r)), 100.0, 4.2, 1.7, 0.5,
                         3.0, 8.0, 1e-3, 1e-5)
    route_following(np.zeros(5), np.zeros((2, 2)), np.ones((2, 2)), np.zeros(2), np.zeros(2),
                    blocks, 1, np.ones(2), np.zeros((2, 3)), np.full(2, np.nan), 3, 0.2, 1.3, 10.0, 2.0,
                    0.4, 1.0, 0.5, 2.0, 8.0, 1.22, 0.6, 8.0)
    for r in (row, row[:0]):
        vehicle = Vehicle(4.2, 1.7, seg, r, np.zeros(len(r)), 100.0, 1.0)
        predict(p, st0.copy(), 2, walk, norms, vehicle)
        candidates(p, st0.copy(), walk, norms, vehicle)
