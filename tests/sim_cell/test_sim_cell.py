"""The MuJoCo cell: trajectory following, force-limited gripping, and the fault hooks."""

from __future__ import annotations

import numpy as np
import pytest

from cell.backends.sim import sim_bimanual_cell
from cell.errors import CameraError
from cell.hardware import JointTrajectory, min_jerk_trajectory
from planning.ik import solve_grasp
from robots import load_cell
from robots import robotiq_2f140 as gripper
from sim_cell.errors import SimCellError
from sim_cell.objects.primitive import Primitive
from sim_cell.objects.sim_object import build_object
from sim_cell.sim_cell import SimCell
from spatial import pose

CUBE = 0.06  # [m]
CUBE_XY = (0.0, 0.35)


@pytest.fixture(scope="module")
def cell():
    return load_cell()


def _cube():
    return build_object(
        "cube", "test", [Primitive("box", np.full(3, CUBE), pose(translation=(0.0, 0.0, CUBE / 2)))], 500.0
    )


def _world(cell) -> SimCell:
    T = np.eye(4)
    T[:2, 3] = CUBE_XY
    return SimCell(cell, _cube(), T)


def _top_down(cell, z: float, q_ref: np.ndarray) -> np.ndarray:
    """Left-arm joints with the grasp frame pointing down at (CUBE_XY, z), closing along world x."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = (*CUBE_XY, z)
    return solve_grasp(np.linalg.inv(cell.config.arm("left").T_world_base) @ T, q_ref)[0]


def _go_left(hardware, q_left: np.ndarray):
    q = hardware.joint_positions()
    goal = q.copy()
    goal[:6] = q_left
    trajectory = min_jerk_trajectory(q, goal, np.full(12, 1.0), np.full(12, 2.0))
    return hardware.execute(trajectory.t, trajectory.q)


def _grasped(cell):
    world = _world(cell)
    hardware = sim_bimanual_cell(world, camera_noise=False)
    hardware.connect()
    q = hardware.joint_positions()[:6]
    z_grasp = CUBE / 2 + gripper.GRASP_DEPTH
    above = _top_down(cell, z_grasp + 0.15, q)
    assert _go_left(hardware, above).completed
    assert _go_left(hardware, _top_down(cell, z_grasp, above)).completed
    return world, hardware, z_grasp


def test_arms_follow_a_timed_trajectory(cell):
    world = SimCell(cell)
    q0 = world.q()
    goal = q0 + np.array([0.4, 0.3, -0.3, 0.2, 0.1, 0.5, -0.4, 0.2, 0.3, -0.2, 0.1, -0.5])
    trajectory = min_jerk_trajectory(q0, goal, np.full(12, 1.0), np.full(12, 2.0))
    hardware = sim_bimanual_cell(world)
    hardware.connect()
    errors = []
    for side, k in (("left", 0), ("right", 6)):
        hardware.arms[side].start(JointTrajectory(trajectory.t, trajectory.q[:, k : k + 6]))
    t_start = world.time
    while world.motion_status("left")[0] == "running":
        world.step()
        errors.append(np.max(np.abs(world.q() - trajectory.sample(world.time - t_start))))
    assert world.motion_status("right")[0] == "completed"
    assert world.time - t_start == pytest.approx(trajectory.duration, abs=0.01)
    world.advance(0.2)
    assert np.max(errors) < 0.01  # [rad] tracking error while moving
    np.testing.assert_allclose(world.q(), goal, atol=2e-3)
    assert np.max(np.abs(world.q() - q0)) > 0.3  # it did move


def test_grip_lift_hold_and_slip(cell):
    world, hardware, z_grasp = _grasped(cell)
    result = hardware.grippers["left"].close(force=60.0)
    assert result.object_detected and world.finger_contacts("left") == (True, True)
    assert result.width == pytest.approx(CUBE, abs=0.003)
    assert not hardware.grippers["right"].object_detected
    lifted = _go_left(hardware, _top_down(cell, z_grasp + 0.10, hardware.joint_positions()[:6]))
    assert lifted.completed
    world.advance(0.5)
    assert world.object_lift() == pytest.approx(0.10, abs=0.01)
    assert hardware.grippers["left"].object_detected
    heights = np.array([s.T_world_object[2, 3] for s in world.track])  # the recorded track saw it rise
    times = np.array([s.t for s in world.track])
    assert np.all(np.diff(times) >= world.options.record_period - 1e-9)
    assert heights[0] == pytest.approx(0.0, abs=2e-3) and heights[-1] == pytest.approx(0.10, abs=0.01)
    world.set_object_friction(0.0)  # the fault hook: the object slips out
    world.advance(1.0)
    assert world.object_lift() < 0.01
    assert not hardware.grippers["left"].object_detected
    assert hardware.grippers["left"].width < 0.01


def test_close_on_nothing_after_the_object_is_moved_away(cell):
    world, hardware, _ = _grasped(cell)
    away = np.eye(4)
    away[:3, 3] = (0.3, -0.3, 0.0)
    world.move_object(away)
    result = hardware.grippers["left"].close(force=60.0)
    assert not result.object_detected
    assert result.width < world.options.closed_width


def test_protective_stop_mid_trajectory(cell):
    world = SimCell(cell)
    hardware = sim_bimanual_cell(world)
    hardware.connect()
    q0 = world.q()
    goal = q0 + 0.5
    trajectory = min_jerk_trajectory(q0, goal, np.full(12, 1.0), np.full(12, 2.0))
    world.schedule_protective_stop("right", world.time + 0.4)
    execution = hardware.execute(trajectory.t, trajectory.q)
    assert not execution.completed and execution.first_stopped == "right"
    assert execution.results["right"].reason == "protective_stop"
    assert execution.results["right"].t_end == pytest.approx(0.4, abs=0.01)
    assert execution.results["left"].reason == "stopped"  # the other arm was stopped at once
    assert hardware.faults() == {"right": "protective stop"}
    world.advance(0.5)
    q_stop = world.q()
    assert np.max(np.abs(q_stop - goal)) > 0.2  # it did not carry on
    with pytest.raises(SimCellError, match="protective stop"):
        world.start_trajectory("right", trajectory.t, trajectory.q[:, 6:])


def test_cameras_see_the_object_and_blank_on_request(cell):
    world = _world(cell)
    hardware = sim_bimanual_cell(world, camera_noise=False)
    hardware.connect()
    frames = hardware.capture()
    assert [f.camera_name for f in frames] == [c.name for c in cell.config.cameras]
    cube_top = world.object_pose()[:3, 3] + (0.0, 0.0, CUBE)
    for frame in frames:
        assert frame.valid.mean() > 0.2
        # the cube's top centre projects onto a pixel whose depth is the cube's, not the table's
        p_cam = np.linalg.inv(frame.T_world_camera) @ np.append(cube_top - (0, 0, 0.005), 1.0)
        u, v = (frame.intrinsics.K @ p_cam[:3])[:2] / p_cam[2]
        assert frame.depth[int(v), int(u)] == pytest.approx(p_cam[2], abs=0.03)
    world.blank_cameras = True
    with pytest.raises(CameraError, match="valid depth"):
        hardware.capture()
