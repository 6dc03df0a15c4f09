"""OMPL transits: around an obstacle, densely valid, reproducible with a seed."""

import numpy as np
import pytest

from planning.collision_world import CollisionWorld
from planning.example_scenes import left_at, wall_world
from planning.motion_planner import JOINT_LEVER, JointSpacePlanner, MotionPlanningError, densify, resample
from robots import robotiq_2f140 as gripper

OPEN = np.full(2, gripper.MAX_OPENING)


def test_plans_around_a_wall_and_is_reproducible(cell, q_home):
    a = left_at(cell, q_home, [0.0, 0.40, 0.30])
    b = left_at(cell, q_home, [0.0, -0.05, 0.30])
    world = wall_world(cell, a, b, half_size=0.1)
    planner = JointSpacePlanner(world, "RRTConnect", max_tcp_step=0.01)
    assert planner.path_collision(np.stack([a, b]), OPEN) is not None  # the straight line is blocked
    path = planner.plan(a, b, OPEN, arms="left", time_limit=5.0, seed=7)
    assert path.method == "RRTConnect"
    assert np.allclose(path.waypoints[0], a) and np.allclose(path.waypoints[-1], b)
    assert np.allclose(path.waypoints[:, 6:], a[6:])  # the right arm stayed put
    assert planner.path_collision(path.waypoints, OPEN) is None
    again = planner.plan(a, b, OPEN, arms="left", time_limit=5.0, seed=7)
    assert again.waypoints.shape == path.waypoints.shape and np.allclose(again.waypoints, path.waypoints)


def test_direct_path_when_free_and_errors_when_blocked(cell, q_home):
    planner = JointSpacePlanner(CollisionWorld(cell.config))
    b = q_home.copy()
    b[6] += 0.5
    assert planner.plan(q_home, b, OPEN).method == "direct"
    with pytest.raises(MotionPlanningError, match="goal configuration is in collision"):
        low = q_home.copy()
        low[1] = 0.3  # upper arm down through the table
        planner.plan(q_home, low, OPEN)


def test_densify_bounds_the_gripper_step():
    a = np.zeros(12)
    b = np.r_[np.full(6, 0.5), np.zeros(6)]
    dense = densify(np.stack([a, b]), 0.01)
    steps = (np.abs(np.diff(dense, axis=0)).reshape(-1, 2, 6) * JOINT_LEVER).sum(-1).max(-1)
    assert steps.max() <= 0.01 + 1e-12
    assert np.allclose(dense[0], a) and np.allclose(dense[-1], b)


def test_resample_spaces_by_motion_not_by_samples():
    still = np.zeros((50, 12))
    moving = np.linspace(np.zeros(12), np.r_[np.full(6, 0.3), np.zeros(6)], 5)
    Q, where = resample(np.concatenate([still, moving]), 0.01)
    steps = (np.abs(np.diff(Q, axis=0)).reshape(-1, 2, 6) * JOINT_LEVER).sum(-1).max(-1)
    assert steps.max() <= 0.01 + 1e-9
    assert len(Q) < 50 + 5 + int(0.3 * JOINT_LEVER.sum() / 0.01) + 2  # the 50 still samples cost nothing
    assert np.allclose(Q[-1], moving[-1]) and np.all(np.diff(where) >= 0)
