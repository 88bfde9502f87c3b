"""Compile (or load from numba's cache) every kernel on a tiny input, so that the first planning
step does not pay for it.
"""
from __future__ import annotations

import os

import numpy as np
from numba.core.registry import CPUDispatcher

from . import (collision, frame, kinematics, libm, looming, norms, prediction, preferences, rng,
               route, safety, search)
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
from .preferences import Comfort, ego_terms, lane_terms, safety_add, safety_end, standstill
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
        return all(os.path.exists(_index(k)) for k in (predict, safety_rows))
    except AttributeError:  # another numba's cache layout: say nothing is known
        return True


def cached_count() -> tuple[int, int]:
    """How many of the kernels :func:`warm_up` compiles numba's cache holds, of how many: the
    progress of a compile, whichever process compiles them. (0, 0) with another numba's cache
    layout. The inlined kernels are compiled into their callers and are not counted."""
    try:
        paths = [_index(k) for k in _kernels()]
    except AttributeError:
        return 0, 0
    return sum(map(os.path.exists, paths)), len(paths)


def _index(kernel) -> str:
    """The path of the index of ``kernel`` in numba's cache, there once it is cached."""
    return kernel._cache._cache_file._index_path


def _kernels() -> list:
    """The kernels of this package compiled on their own (the ufuncs of :mod:`.libm`, compiled
    on import, aside)."""
    return [k for m in (collision, frame, kinematics, libm, looming, norms, prediction,
                        preferences, rng, route, safety, search)
            for k in vars(m).values()
            if isinstance(k, CPUDispatcher) and k.py_func.__module__ == m.__name__
            and k.targetoptions.get("inline") != "always"]


def _read_only(shape) -> np.ndarray:
    a = np.zeros(shape)
    a.setflags(write=False)
    return a


def warm_terms() -> None:
    """The kernels of the expected free energy's terms but the lane's, the ego's rollout and the
    search: about half of the compile time (the other half: :func:`warm_prediction`)."""
    # the records with the types of those the model builds (records.kernel_records)
    sf = Safety(2.0, 4.0, 8.0, 1.0, 8.0, 4.0, 6.0, 0.5, 5.0)
    z = np.zeros((2, 3))
    g = np.zeros((2, 3))
    collision_step(np.zeros((2, 3, 5)), 4.2, 1.7, np.zeros((2, 3, 7)), 4.2, 1.7, np.full(2, 0.5),
                   np.zeros((1, 2), dtype=np.bool_), -1.0, 10.0, 0.2, False, g,
                   np.full((2, 3, 2), np.nan))
    inverse_ttc_step(np.zeros((2, 3, 5)), 4.2, 1.7, np.zeros((2, 3, 7)), 4.2, 1.7, np.full(2, 0.5),
                     0.5, 0.2, 0.125, -1.0, g)
    motor_filter(z, 0.0, 0, 0, -0.1, 1, 2.4)
    looming_gain(np.zeros((2, 3, 5)), np.ones((3, 4)), np.tile(np.eye(4), (3, 1, 1)), 1.8, 0.002,
                 np.ones(4))
    # a read-only or strided array is a specialisation of its own: those the planner passes too
    for x in (np.zeros((2, 5)), _read_only((2, 5))):
        rollout(x, z, z, 0.2, 8.0, 1.22, 0.6, 1.3, 8.0)
    executed_rollout(np.zeros(5), np.zeros((2, 3, 2)), 0.0, 0, 0, -0.1, 1, 2.4, 0.2, 8.0, 1.22,
                     0.6, 1.3, 8.0)
    knot_policies(np.zeros((3, 2)), np.ones((3, 2)), np.zeros((2, 2, 2)), 8.0, 1.22)
    standstill(np.zeros((2, 3)), np.ones((2, 3)), np.zeros((2, 3)), 10.0, 0.5, 1.0)
    safety_add(np.zeros((2, 3)), np.ones((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), -1.0)
    for m in (2, 0):
        safety_end(np.zeros((2, 3)), np.ones((2, 3)), np.ones((2, 1)), np.zeros((2, 3, 5)),
                   np.zeros((m, 3, 2)), 10.0, Comfort(0.5, 1.0, 0.02, 4.0, 0.02, 1.0))
    lo, hi, _ = ego_box(np.zeros((2, 3, 5)))
    ego_path(np.zeros((2, 3, 5)), np.zeros((2, 3)))
    for reached in (np.zeros((0, 3), dtype=np.bool_), np.zeros((2, 3), dtype=np.bool_)):
        for ge in (np.zeros((2, 3)), np.broadcast_to(np.zeros(3), (2, 3)), _read_only((2, 3))):
            evaluation_sums(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), reached, ge,
                            1.0)
    for sd in (np.zeros(4), _read_only(4)):
        cem_refit(np.zeros((3, 4)), np.zeros(3), 2, sd)
    for c in (np.zeros(3), np.zeros((3, 2))[:, 0]):
        near_box(lo, hi, c, c, c, c, 1.0)
        near_steps(np.zeros((3, 2)), np.ones((3, 2)), c, c, c, c, 1.0)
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
    """The kernels of the predictions, the belief update, the norms, the lane frame, the route
    and the lane's terms of the expected free energy."""
    p = np.zeros((2, 7))
    p[:, 3] = 10.0
    seg = np.array([[-100.0, 0.0, 1.0, 0.0, 200.0, 1.8]])
    row = np.array([[-100.0, 0.0, 1.0, 0.0, 200.0, 100.0, 0.0]])
    norms = Norms(3, 1.2, 0.6, 0.2, 1.0, 2, 0.5, 3.0, 8.0, 1e-3, 1e-5, 8.0)
    walk = (1.0, 0.1, False, 1.0, 1.0)
    blocks = route_blocks(np.zeros((2, 2)), np.zeros(2), 1)
    nearest_blocks(np.zeros((2, 2)), np.ones((2, 2)), blocks, 1, 0.0, 0.0, 1.0, 0.0, 0.5)
    route_lookup(np.zeros((2, 2)), np.ones((2, 2)), np.zeros(2), blocks, 1, np.zeros((2, 5)),
                 np.ones(2), np.zeros(2), np.zeros(2), np.zeros(2), 0.5, 2.0)
    on_lanes(np.zeros((2, 2)), seg)
    points_box(np.zeros((2, 2)))
    nearest_aligned(np.zeros((2, 2)), np.ones((2, 2)), 0.0, 0.0, 1.0, 0.0, 0.5)
    # a straight lane of 200 m (columns preferences.LANE_*), no stop line, nothing to leave
    lane = np.array([[-100.0, 0.0, 1.0, 0.0, 200.0, 0.0, 0.0, 0.0, 1.8, 0.0, 0.0, np.inf,
                      np.inf]])
    g_lane, kappa = lane_terms(np.zeros((2, 5)), np.zeros(2), lane, np.ones(2, dtype=np.bool_),
                               2.1, True, 0.5, 1.0, 1.0, 0.5, 0.5, 1.0, 1.0, 50.0, 1.0)
    ego_terms(np.zeros((2, 5)), np.zeros((2, 2)), g_lane, kappa, 10.0, 1.0, 2.0,
              Comfort(0.5, 1.0, 0.02, 4.0, 0.02, 1.0))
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
