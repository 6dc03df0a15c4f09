"""validate_plan rejects what is unsafe, naming the time and the joint or link."""

import dataclasses

import numpy as np
import pytest

from planning import PlanValidationError, validate_plan
from planning.collision_world import CollisionWorld
from planning.example_scenes import grasp_pose
from planning.ik import solve_grasp
from planning.motion_planner import JointSpacePlanner
from robots import robotiq_2f140 as gripper


def test_a_plan_through_an_obstacle_is_rejected(cell, box_plan, box_points):
    # A post standing where the left TCP passes half way through the approach transit.
    seg = box_plan.segment("approach_transit")
    k = int(np.argmin(np.abs(box_plan.t - (seg.t0 + seg.t1) / 2)))
    tcp = CollisionWorld(cell.config).tcp_positions(box_plan.q[k])[0, 0]
    rng = np.random.default_rng(1)
    post = tcp + rng.uniform(-0.04, 0.04, (400, 3))
    with pytest.raises(PlanValidationError, match=r"at t = .* s \(segment approach_transit\).*object"):
        validate_plan(cell, box_plan, np.vstack([box_points, post]))


def test_velocity_and_joint_limit_violations_are_named(cell, box_plan, box_points):
    fast = dataclasses.replace(box_plan, t=box_plan.t / 3.0, qd=box_plan.qd * 3.0)
    with pytest.raises(PlanValidationError, match="velocity"):
        validate_plan(cell, fast, box_points)
    qdd = box_plan.qdd.copy()
    qdd[40, 3] += 0.5  # a kick within the acceleration limit, 62 rad/s^3 of jerk at 125 Hz
    with pytest.raises(PlanValidationError, match="left_wrist_1_joint jerk"):
        validate_plan(cell, dataclasses.replace(box_plan, qdd=qdd), box_points)
    q = box_plan.q.copy()
    q[10:, 2] = 3.5  # left elbow past pi
    with pytest.raises(PlanValidationError, match="left_elbow_joint"):
        validate_plan(cell, dataclasses.replace(box_plan, q=q), box_points)


def test_tcp_below_the_table_is_rejected(cell, box_plan):
    T_world_grasp = grasp_pose([-0.1, 0.45, -0.05], [0, 0, -1], [1, 0, 0])  # 5 cm under the top
    T_base = np.linalg.inv(cell.config.arm("left").T_world_base) @ T_world_grasp
    q = box_plan.q[0].copy()
    q[:6] = solve_grasp(T_base, q_ref=q[:6])[0]
    still = dataclasses.replace(
        box_plan,
        q=np.repeat(q[None], len(box_plan.t), axis=0),
        qd=np.zeros_like(box_plan.qd),
        qdd=np.zeros_like(box_plan.qdd),
    )
    with pytest.raises(PlanValidationError, match="left TCP is below the table top"):
        validate_plan(cell, still, None)


def test_dense_check_finds_a_thin_obstacle_between_samples(cell, q_home):
    # Two configurations far apart: the straight line between them crosses a thin plate.
    planner = JointSpacePlanner(CollisionWorld(cell.config), max_tcp_step=0.01)
    a = q_home.copy()
    b = q_home.copy()
    b[0] -= 1.2  # swing the left arm about its base
    widths = np.full(2, gripper.MAX_OPENING)
    assert planner.path_collision(np.stack([a, b]), widths) is None
    mid = a + (b - a) / 2
    tcp = CollisionWorld(cell.config).tcp_positions(np.stack([mid - 0.01 * (b - a), mid]))[:, 0]
    normal = (tcp[1] - tcp[0]) / np.linalg.norm(tcp[1] - tcp[0])
    u = np.cross(normal, [0.0, 0.0, 1.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    st = np.random.default_rng(0).uniform(-0.05, 0.05, (400, 2))
    plate = tcp[1] + st[:, :1] * u + st[:, 1:] * v  # a 10 cm square across the TCP's way
    blocked = JointSpacePlanner(CollisionWorld(cell.config, plate, voxel_size=0.01), max_tcp_step=0.01)
    assert blocked.world.is_free(a, widths) and blocked.world.is_free(b, widths)
    hit = blocked.path_collision(np.stack([a, b]), widths)
    assert hit is not None and "object" in hit[1].reason()
