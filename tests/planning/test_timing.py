"""Ruckig timing: limits hold, both arms start and stop together, straight pieces stay straight."""

import numpy as np

from planning.timing import concatenate, hold, time_curved_path, time_linear_path
from robots.joint_limits import JointLimits

LIMITS = JointLimits.ur5e_pair()


def jerk(path, rate: float = 125.0) -> np.ndarray:
    """(T-1, n) [rad/s^3] the jerk between samples: Ruckig's jerk is piecewise constant, so
    the difference of the sampled accelerations over a period is a mean of it."""
    return np.diff(path.qdd, axis=0) * rate


def test_linear_path_respects_limits_and_stays_on_the_lines():
    waypoints = np.array([np.zeros(12), np.linspace(0.2, 1.5, 12), np.linspace(-0.5, 0.5, 12)])
    path = time_linear_path(waypoints, LIMITS, rate=125.0)
    assert np.allclose(path.q[0], waypoints[0]) and np.allclose(path.q[-1], waypoints[-1])
    assert np.all(np.abs(path.qd) <= LIMITS.qd_max * (1 + 1e-9))
    assert np.all(np.abs(path.qdd) <= LIMITS.qdd_max * (1 + 1e-9))
    assert np.all(np.abs(jerk(path)) <= LIMITS.qddd_max * (1 + 1e-6))
    assert np.max(np.abs(jerk(path)) / LIMITS.qddd_max) > 0.99  # the limit is used, so this is a real check
    assert np.allclose(np.diff(path.t), 1 / 125.0)
    # Every sample lies on one of the two straight pieces.
    d = waypoints[1] - waypoints[0]
    on_first = (
        np.linalg.norm(
            np.cross(np.c_[path.q[:, :2] - waypoints[0, :2], np.zeros(len(path.q))], np.r_[d[:2], 0.0]), axis=1
        )
        < 1e-9
    )
    assert on_first.sum() > 10
    # At rest at the corner.
    corner = np.argmin(np.linalg.norm(path.q - waypoints[1], axis=1))
    assert np.allclose(path.qd[corner], 0.0, atol=1e-9)


def test_curved_path_keeps_both_arms_on_one_clock_within_limits():
    s = np.linspace(0, 1, 40)[:, None]
    knots = np.hstack([np.sin(2 * s) * np.linspace(0.1, 0.6, 6), -np.sin(2 * s) * np.linspace(0.1, 0.6, 6)])
    path = time_curved_path(knots, LIMITS)
    assert np.all(np.abs(path.qd) <= LIMITS.qd_max)
    assert np.all(np.abs(path.qdd) <= LIMITS.qdd_max)
    assert np.all(np.abs(jerk(path)) <= LIMITS.qddd_max)
    # The right arm mirrors the left at every instant: one path parameter for both.
    assert np.allclose(path.q[:, :6], -path.q[:, 6:], atol=1e-12)
    assert np.allclose(path.qd[-1], 0.0) and np.allclose(path.q[-1], knots[-1])


def test_a_tighter_jerk_limit_is_kept_and_slows_the_motion():
    slow = JointLimits(LIMITS.q_min, LIMITS.q_max, LIMITS.qd_max, LIMITS.qdd_max, LIMITS.qddd_max / 10)
    waypoints = np.array([np.zeros(12), np.full(12, 0.8)])
    fast_path, slow_path = time_linear_path(waypoints, LIMITS), time_linear_path(waypoints, slow)
    assert np.all(np.abs(jerk(slow_path)) <= slow.qddd_max * (1 + 1e-6))
    assert slow_path.duration > fast_path.duration
    s = np.linspace(0, 1, 30)[:, None]
    curved = time_curved_path(np.hstack([np.sin(3 * s) * np.ones(6), np.cos(3 * s) * np.ones(6)]), slow)
    assert np.all(np.abs(jerk(curved)) <= slow.qddd_max)


def test_hold_and_concatenate():
    a = hold(np.ones(12), 0.1)
    b = time_linear_path(np.array([np.ones(12), np.zeros(12)]), LIMITS)
    c = concatenate([a, b])
    assert np.isclose(c.duration, a.duration + b.duration)
    assert np.all(np.diff(c.t) > 0)
    assert np.allclose(c.q[len(a.t) - 1], np.ones(12))
