"""The kinematic bicycle step against closed forms, and its limits."""
import math

import numpy as np
import pytest

from aif_controller.model.kinematics import LIMITS, bicycle_step, rollout, wrap_angle

L = 4.2


def test_straight_line_is_exact():
    s = np.array([1.0, -2.0, 0.3, 12.0, 0.0])
    for _ in range(50):
        s = bicycle_step(s, 0.0, 0.0, 0.1, L)
    assert s[0] == pytest.approx(1.0 + 12.0 * 5.0 * math.cos(0.3), abs=1e-9)
    assert s[1] == pytest.approx(-2.0 + 12.0 * 5.0 * math.sin(0.3), abs=1e-9)
    assert s[2] == pytest.approx(0.3) and s[3] == pytest.approx(12.0) and s[4] == 0.0


def test_constant_acceleration_matches_closed_form():
    dt, n, a, v0 = 1e-3, 3000, 1.5, 5.0
    s = np.array([0.0, 0.0, 0.0, v0, 0.0])
    for _ in range(n):
        s = bicycle_step(s, a, 0.0, dt, L)
    t = n * dt
    assert s[3] == pytest.approx(v0 + a * t, abs=1e-9)
    assert s[0] == pytest.approx(v0 * t + 0.5 * a * t * t, abs=a * t * dt)  # Euler error O(dt)
    assert s[1] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("delta", [0.05, -0.2, 0.5])
def test_constant_steering_drives_a_circle_of_radius_lr_over_sin_beta(delta):
    dt, v, lr = 1e-3, 8.0, L / 2
    beta = math.atan(0.5 * math.tan(delta))
    radius = lr / abs(math.sin(beta))
    s0 = np.array([3.0, 4.0, 0.7, v, delta])
    # the centre of the circle: left of the velocity direction for delta > 0
    sign = math.copysign(1.0, delta)
    cx = s0[0] - sign * radius * math.sin(s0[2] + beta)
    cy = s0[1] + sign * radius * math.cos(s0[2] + beta)
    steps = int(2 * math.pi * radius / v / dt / 3)  # a third of the circle
    traj = rollout(s0, np.zeros(steps), np.zeros(steps), dt, L)
    dist = np.hypot(traj[:, 0] - cx, traj[:, 1] - cy)
    assert np.max(np.abs(dist - radius)) < 2e-3 * radius
    # heading rate v / l_r sin(beta), speed and steering angle held
    assert traj[-1, 2] - s0[2] == pytest.approx(steps * dt * v / lr * math.sin(beta), rel=1e-9)
    assert np.allclose(traj[:, 3], v) and np.allclose(traj[:, 4], delta)


def test_limits_are_respected():
    s = np.array([0.0, 0.0, 0.0, 2.0, 0.0])
    for _ in range(100):  # hard braking never reverses
        s = bicycle_step(s, -50.0, 5.0, 0.1, L)
        assert s[3] >= 0.0 and abs(s[4]) <= LIMITS.steer + 1e-12
    assert s[3] == 0.0 and s[4] == pytest.approx(LIMITS.steer)
    s = bicycle_step(np.array([0.0, 0.0, 0.0, 10.0, 0.0]), 100.0, -100.0, 0.1, L)
    assert s[3] == pytest.approx(10.0 + LIMITS.accel * 0.1)  # accel clipped to 8 m/s^2
    assert s[4] == pytest.approx(-LIMITS.steer_rate * 0.1)  # steering rate clipped to 1.22 rad/s


def test_vectorised_step_matches_single_steps_and_rollout():
    rng = np.random.default_rng(0)
    states = np.column_stack([rng.normal(size=(7, 3)), rng.uniform(0, 20, 7), rng.uniform(-0.5, 0.5, 7)])
    accel = rng.normal(0, 3, (7, 5))
    omega = rng.normal(0, 0.5, (7, 5))
    traj = rollout(states, accel, omega, 0.2, L)
    assert traj.shape == (7, 5, 5)
    for i in range(7):
        s = states[i]
        for k in range(5):
            s = bicycle_step(s, accel[i, k], omega[i, k], 0.2, L)
            assert np.allclose(traj[i, k], s)


def test_wrap_angle_range():
    a = wrap_angle(np.linspace(-20, 20, 1001))
    assert np.all(a >= -math.pi) and np.all(a < math.pi)
    assert np.allclose(np.cos(a), np.cos(np.linspace(-20, 20, 1001)))


def test_the_egos_tyres_hold_its_lateral_acceleration():
    """Steering at the rate limit from 20 m/s, the ego's curve never asks more than the grip of
    its tyres (``EGO_LIMITS.lateral_accel``), and reaches it; slow, the same steering reaches
    the steering limit; the driver's model of the others has no grip limit."""
    from aif_controller.model.kinematics import EGO_LIMITS

    l_r = 0.5 * 2.52
    for v0, w in ((20.0, -LIMITS.steer_rate), (12.0, LIMITS.steer_rate)):
        s = np.array([0.0, 0.0, 0.0, v0, 0.0])
        lat = []
        for _ in range(10):
            s = bicycle_step(s, 0.0, w, 0.2, 2.52, EGO_LIMITS)
            lat.append(s[3] ** 2 * abs(np.sin(np.arctan(0.5 * np.tan(s[4])))) / l_r)
        assert max(lat) <= EGO_LIMITS.lateral_accel * (1 + 1e-12)
        assert max(lat) == pytest.approx(EGO_LIMITS.lateral_accel, rel=1e-9)
    s = np.array([0.0, 0.0, 0.0, 3.0, 0.0])
    for _ in range(5):
        s = bicycle_step(s, 0.0, LIMITS.steer_rate, 0.2, 2.52, EGO_LIMITS)
    assert s[4] == LIMITS.steer
    free = bicycle_step(np.array([0.0, 0.0, 0.0, 20.0, 0.2]), 0.0, 0.0, 0.2, 2.52)
    assert free[4] == 0.2


def test_grip_steer_compiled_is_numpys():
    """The compiled grip limit (``kernels.grip_steer``) gives the numpy code's angles to the last bit,
    bound and not, at every speed from standing to fast, with its tangent."""
    from aif_controller.model import kernels
    from aif_controller.model.kinematics import grip_steer

    rng = np.random.default_rng(2)
    d = rng.uniform(-0.6, 0.6, 4000)
    v = np.concatenate([[0.0, 1e-3, 2.0], rng.uniform(0.0, 40.0, 3997)])
    want = grip_steer(d, v, 1.26, 8.0)
    got = np.array([kernels.grip_steer(a, b, 1.26, 8.0) for a, b in zip(d, v)])
    np.testing.assert_array_equal(got[:, 0], want)
    np.testing.assert_array_equal(got[:, 1], kernels.libm_tan(want))
    assert 500 < (want != d).sum() < 3500
    np.testing.assert_array_equal(grip_steer(d, v, 1.26, np.inf), d)
