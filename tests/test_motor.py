"""Human motor limits (docs/model.md, "Motor limits"): the pedal-transition hold and the jerk
limit, on the controls the driver executes and on every policy it predicts; the compiled filter
against the plain-Python one of ``reference.motor``."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aif_controller.errors import UserError
from aif_controller.model import kernels, motor
from aif_controller.model.driver import Driver
from aif_controller.model.params import resolve_params
from aif_controller.model.ego import EgoModel, Other
from aif_controller.model.planner import cem_replan, evaluate
from aif_controller.model.road import Road
from reference import motor as r_motor

NET = Path(__file__).resolve().parents[1] / "sumo_nets" / "two_lane_road" / "two_lane_road.net.xml"
#: the collision-avoidance model's hold (off by default, docs/model.md "Motor limits")
HOLD = [("pedal_hold_time", "0.2", "test")]
P = resolve_params(HOLD).driver
DA = P.jerk_max * P.dt  # the largest change of the acceleration per step (m/s^2)
A0 = P.pedal_hold_accel


@pytest.fixture(scope="module")
def road():
    return Road.from_net_file(NET)


def assert_human(accel, start=motor.MotorState(), n_hold=motor.hold_steps(P)):
    """``accel`` (H,) as executed from the pedal state ``start`` obeys the jerk limit, and every
    move between the accelerator (above a_0) and the brake (below it) holds a_0 for n_hold
    steps."""
    a = np.r_[start.accel, accel]
    assert np.all(np.abs(np.diff(a)) <= DA + 1e-9), np.diff(a)
    last, at_a0 = start.side, start.held
    for x in accel:
        if abs(x - A0) < 1e-9:  # (accelerations from speed differences carry rounding)
            at_a0 += 1
            continue
        pedal = 1 if x > A0 else -1
        if last != 0 and pedal != last:
            assert at_a0 >= n_hold, f"pedal change after {at_a0} steps at a_0: {accel}"
        last, at_a0 = pedal, 0


def test_kernel_matches_the_reference():
    rng = np.random.default_rng(3)
    for case in range(60):
        n, h = 7, int(rng.integers(1, 40))
        scale = rng.choice([0.05, 1.0, 6.0])
        a = np.clip(rng.normal(0, scale, (n, h)), -8, 8)
        a[:, rng.integers(0, h, 2)] = A0  # commands exactly at the hold point
        dt = float(rng.choice([0.1, 0.2]))
        hold = float(rng.choice([0.0, 0.2, 0.5]))
        jerk = float(rng.choice([5.0, 12.0, 1000.0]))
        a_prev = float(rng.choice([A0, rng.uniform(-8, 8)]))
        side, held = int(rng.choice([-1, 0, 1])), int(rng.integers(0, 4))
        n_hold = int(np.ceil(hold / dt - 1e-9))
        fast = kernels.motor_filter(a, a_prev, side, held, A0, n_hold, jerk * dt)
        slow = r_motor.motor_filter(a, a_prev, side, held, A0, hold, jerk, dt)
        for f, s in zip(fast, slow):
            assert np.array_equal(f, s), case


def test_switch_from_accelerator_to_hard_braking_on_the_executed_controls(road):
    """The driver's reference asks for +2 m/s^2, then for -6 m/s^2 at once: what it executes goes
    through the hold at a_0 for 0.2 s and then ramps at the jerk limit."""
    params = resolve_params(HOLD + [("surprise_threshold", "1e9", "test"), ("v_des", "15", "test")])
    d = Driver(road, params, 4.2, 1.72, 15.0, np.random.default_rng(0), np.random.default_rng(1),
               route=("east",))
    state = np.array([0.0, -1.825, 0.0, 15.0, 0.0])
    d.reference = np.tile([2.0, 0.0], (P.horizon, 1))
    executed = []
    for k in range(6):
        if k == 1:
            d.reference = np.tile([-6.0, 0.0], (P.horizon, 1))
        start = d.pedals
        r = d.step(k, state, [])
        executed.append(r.accel)
        # the plan it predicts starts with what it executes and obeys the same limits
        v = np.r_[state[3], r.ego_plan[:, 3]]
        moving = int(np.argmax(np.r_[v[1:] <= 0, True]))
        plan_a = (np.diff(v) / P.dt)[:moving]
        assert plan_a[0] == pytest.approx(r.accel)
        assert_human(plan_a, start)
        state = r.ego_plan[0].copy()
    assert executed[0] == pytest.approx(2.0)
    assert executed[1] == pytest.approx(A0)  # the 0.2 s hold between the pedals
    assert executed[2] == pytest.approx(A0 - DA)
    assert executed[3] == pytest.approx(A0 - 2 * DA)
    assert executed[4] == pytest.approx(-6.0)
    assert_human(np.array(executed))


def test_without_limits_the_switch_is_immediate(road):
    params = resolve_params([("surprise_threshold", "1e9", "test"), ("v_des", "15", "test"),
                             ("pedal_hold_time", "0", "test"), ("jerk_max", "1000", "test")])
    d = Driver(road, params, 4.2, 1.72, 15.0, np.random.default_rng(0), np.random.default_rng(1),
               route=("east",))
    state = np.array([0.0, -1.825, 0.0, 15.0, 0.0])
    d.reference = np.tile([2.0, 0.0], (P.horizon, 1))
    assert d.step(0, state, []).accel == pytest.approx(2.0)
    d.reference = np.tile([-6.0, 0.0], (P.horizon, 1))
    assert d.step(1, state, []).accel == pytest.approx(-6.0)


def test_predicted_rollouts_obey_the_limits(road):
    rng = np.random.default_rng(7)
    near = road.segments_near([0.0, -1.825], 200.0)
    route = near[[road.lane_ids[road.seg_lane[s]] == "east_0" for s in near]]
    ego_state = np.array([0.0, -1.825, 0.0, 17.88, 0.0])
    traj = np.zeros((20, P.horizon, 7))
    traj[..., 0] = 60.0 - 17.88 * P.dt * np.arange(1, P.horizon + 1)[None] + rng.normal(0, 1, (20, 1))
    traj[..., 1] = -1.0
    traj[..., 2] = np.pi
    traj[..., 3] = 17.88
    others = [Other("o", traj, np.full(20, 1 / 20), 4.2, 1.72)]
    for pedals in (motor.MotorState(1.5, 1, 0), motor.MotorState(-3.0, -1, 0), motor.MotorState()):
        ego = EgoModel(road, 4.2, 1.72, 17.88, route, near, pedals=pedals)
        policies = np.zeros((40, P.horizon, 2))
        policies[..., 0] = rng.choice([-8.0, -6.0, 2.0, 0.0], (40, 1)) * np.sign(rng.normal(size=(40, P.horizon)))
        ev = evaluate(ego_state, policies, ego, others, np.zeros(P.horizon), P)
        for m in range(len(policies)):
            assert_human(ev.policies[m, :, 0], pedals)
            v = np.r_[ego_state[3], ev.ego_traj[m, :, 3]]
            moving = v[1:] > 0
            assert np.allclose((np.diff(v) / P.dt)[moving], ev.policies[m, moving, 0])
        best, _ = cem_replan(ego_state, np.zeros((P.horizon, 2)), ego, others, np.zeros(P.horizon), P,
                             rng, 3)
        chosen = evaluate(ego_state, best[None], ego, others, np.zeros(P.horizon), P).policies[0]
        assert_human(chosen[:, 0], pedals)


def test_state_after_is_the_filter_run_step_by_step():
    rng = np.random.default_rng(11)
    a = rng.normal(0, 4, 25)
    whole = motor.apply(motor.MotorState(), a, P)
    s = motor.MotorState()
    for k in range(len(a)):
        step = motor.apply(s, a[k:k + 1], P)[0]
        assert step == whole[k]
        s = motor.after(s, a[k:k + 1], P)
        assert s.accel == whole[k]


def test_stopping_distance_is_the_ego_braking_step_by_step(road):
    # the obvious reference: the ego's own bicycle step under the filtered full braking, one
    # executed step at a time, until it stands
    from aif_controller.model.kinematics import bicycle_step
    rng = np.random.default_rng(5)
    for params in (P, resolve_params([]).driver):
        for _ in range(40):
            v = float(rng.uniform(0.0, 30.0))
            accel = float(rng.uniform(-6.0, 4.0))
            start = motor.MotorState(accel, int(np.sign(accel - A0)), 0)
            decel = float(rng.uniform(2.0, 8.0))
            s, pedals, dist = np.array([0.0, 0.0, 0.0, v, 0.0]), start, 0.0
            while s[3] > 0.0:
                pedals = motor.after(pedals, [-decel], params)
                nxt = bicycle_step(s, pedals.accel, 0.0, params.dt, 2.6)
                dist += nxt[0] - s[0]
                s = nxt
            assert motor.stopping_distance(start, v, decel, params) == pytest.approx(dist, abs=1e-9)
    # still on the accelerator, the foot needs longer; standing, it needs nothing
    assert motor.stopping_distance(motor.MotorState(2.4, 1, 0), 1.0, 8.0, P) > \
        motor.stopping_distance(motor.MotorState(-2.4, -1, 0), 1.0, 8.0, P)
    assert motor.stopping_distance(motor.MotorState(), 0.0, 8.0, P) == 0.0


@pytest.mark.parametrize("name,value", [("pedal_hold_time", "-0.1"), ("pedal_hold_accel", "0.5"),
                                        ("jerk_max", "0")])
def test_motor_parameters_out_of_range(name, value):
    with pytest.raises(UserError, match=name):
        resolve_params([(name, value, "--set")])

