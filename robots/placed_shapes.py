"""The collision shapes of one arm and its gripper placed at a configuration."""

from __future__ import annotations

import numpy as np

from robots import robotiq_2f140 as gripper
from robots.arm_kinematics import ur5e_kinematics
from robots.collision_shapes import ArmShape, Frame, arm_collision_shapes, gripper_collision_shapes


def shape_frame_poses(T_world_base: np.ndarray, q: np.ndarray) -> dict[Frame, np.ndarray]:
    """World poses (4, 4) of the frames shapes attach to: "base", links 1..6 and "grasp".

    Args:
        T_world_base: the arm's base pose in the cell (4, 4).
        q: joint angles [rad], (6,).
    """
    chain = ur5e_kinematics().chain_poses(q)  # (7, 4, 4): links 1..6, tool0; checks q
    T_world_base = np.asarray(T_world_base, dtype=np.float64)
    poses: dict[Frame, np.ndarray] = {"base": T_world_base}
    for i in range(len(chain) - 1):
        poses[i + 1] = T_world_base @ chain[i]
    poses["grasp"] = T_world_base @ chain[-1] @ gripper.T_FLANGE_GRASP
    return poses


def arm_shape_poses(T_world_base: np.ndarray, q: np.ndarray, width: float) -> list[tuple[ArmShape, np.ndarray]]:
    """Every shape of one arm and its gripper with its world pose T_world_shape (4, 4).

    Args:
        T_world_base: the arm's base pose in the cell (4, 4).
        q: joint angles [rad], (6,).
        width: gripper opening [m], 0-0.14.
    """
    poses = shape_frame_poses(T_world_base, q)
    shapes = arm_collision_shapes() + gripper_collision_shapes(width)
    return [(shape, poses[shape.frame] @ shape.T_frame_shape) for shape in shapes]
