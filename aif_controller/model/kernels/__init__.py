"""Compiled kernels of the driver model, one module per concept (docs/model.md, "Implementation
and speed").

Each kernel computes, operation for operation, what the numpy form of its model term would, so
that the results are the same to the last bit on every CPU (:mod:`.libm`):

- :mod:`.frame`: the lane frame of a point, shared by every kernel;
- :mod:`.libm`: the C library's trigonometry for numpy code, and the slip angle;
- :mod:`.rng`: numpy's PCG64 generator and its normal draws;
- :mod:`.norms`: the norm compliance of a state and of every control candidate;
- :mod:`.prediction`: the transition model, the predictions and the observation likelihood;
- :mod:`.kinematics`: the bicycle model over a rollout, and the motor filter;
- :mod:`.collision`, :mod:`.safety`, :mod:`.preferences`, :mod:`.ttc`: the terms of the
  expected free energy;
- :mod:`.route`: route following and the anchors of a replan;
- :mod:`.search`: the policy search's sums and its cross-entropy refit;
- :mod:`.looming`: the looming observation's gain;
- :mod:`.warmup`: every kernel compiled on a tiny input.

Every kernel is compiled with ``cache=True``, its cache stamped with the sources of every module
of this package (:mod:`.cache`): a kernel compiles another module's into itself, so that a change
to any of them recompiles them all.
"""
from .cache import install as _install_cache

_install_cache()  # before any kernel is declared
from .libm import libm_arcsin, libm_arctan, libm_arctan2, libm_slip, libm_tan
from .frame import nearest_aligned, on_lanes, points_box
from .rng import draw_pcg64, pcg64_state, set_pcg64_state
from .norms import state_compliance
from .prediction import (candidate_step, candidates, controls, log_likelihood, predict,
                         transition_step)
from .collision import collision_step
from .ttc import inverse_ttc_step
from .kinematics import executed_rollout, grip_steer, motor_filter, rollout
from .safety import (GRP_RAD, GRP_REACH, GRP_X, GRP_Y, SAFETY_GROUP, cos_tol, cos_tol_holds,
                     ego_box, ego_path, gap_deficits, near_box, near_steps, particle_groups,
                     safety_finish, safety_path, safety_rows, safety_sums)
from .preferences import (LANE_ARC, LANE_AX, LANE_AY, LANE_DX, LANE_DY, LANE_HALF, LANE_HEADING,
                          LANE_INTERNAL, LANE_KAPPA, LANE_LEAVE, LANE_LEN, LANE_S0, LANE_STOP,
                          ego_terms, lane_terms, safety_add, safety_end, standstill)
from .search import cem_refit, evaluation_sums, knot_policies
from .route import ROUTE_BLOCK, route_blocks, route_following, route_lookup
from .looming import looming_gain
from .warmup import warm_up

