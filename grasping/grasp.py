"""Grasp value types and the control-point distance between grasps.

Convention (ARCHITECTURE.md): a grasp is the pose T_world_grasp of the gripper's grasp
frame (z approach, x closing, origin at the base of the fingers) and its opening width.
A bimanual grasp is two grasps and a quality in [0, 1]; which arm takes which grasp is
the planner's decision.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasping.errors import InvalidGraspError
from robots import robotiq_2f140 as gripper


def _check_pose(T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InvalidGraspError(f"a grasp pose is a finite (4, 4) matrix, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-5) or np.linalg.det(R) < 0:
        raise InvalidGraspError("a grasp pose's rotation must be orthonormal with determinant +1")
    if not np.allclose(T[3], [0, 0, 0, 1]):
        raise InvalidGraspError(f"a grasp pose's last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    return T


@dataclass(frozen=True)
class Grasp:
    """One parallel-jaw grasp: T_world_grasp (4, 4) and opening width [m]."""

    pose: np.ndarray
    width: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "pose", _check_pose(self.pose))
        if not np.isfinite(self.width) or not 0.0 <= self.width <= gripper.MAX_OPENING + 1e-9:
            raise InvalidGraspError(
                f"grasp width {self.width!r} m is outside the 2F-140 stroke [0, {gripper.MAX_OPENING}] m"
            )
        object.__setattr__(self, "width", float(min(self.width, gripper.MAX_OPENING)))

    @property
    def position(self) -> np.ndarray:
        """Grasp-frame origin [m], (3,)."""
        return self.pose[:3, 3]

    @property
    def approach(self) -> np.ndarray:
        """Approach direction (grasp z), (3,)."""
        return self.pose[:3, 2]

    @property
    def closing(self) -> np.ndarray:
        """Closing direction (grasp x), (3,)."""
        return self.pose[:3, 0]

    @property
    def center(self) -> np.ndarray:
        """Point between the pad centres, where the object is held [m], (3,)."""
        return self.position + gripper.GRASP_DEPTH * self.approach

    def control_points(self) -> np.ndarray:
        """The gripper's control points in the world frame, (5, 3)."""
        return transform_points(self.pose, gripper.control_points(self.width))

    def transformed(self, T_new_world: np.ndarray) -> Grasp:
        """This grasp expressed in another frame: pose T_new_world @ T_world_grasp."""
        return Grasp(np.asarray(T_new_world) @ self.pose, self.width)


@dataclass(frozen=True)
class BimanualGrasp:
    """Two grasps to be executed together and their bimanual quality in [0, 1]."""

    first: Grasp
    second: Grasp
    quality: float

    def transformed(self, T_new_world: np.ndarray) -> BimanualGrasp:
        return BimanualGrasp(self.first.transformed(T_new_world), self.second.transformed(T_new_world), self.quality)


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply (..., 4, 4) poses to (..., N, 3) points."""
    return points @ np.swapaxes(T[..., :3, :3], -1, -2) + T[..., None, :3, 3]


def poses_to_control_points(poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """World control points of a batch of grasps: (B, 4, 4), (B,) -> (B, 5, 3)."""
    return transform_points(poses, gripper.control_points(widths))


def control_point_distance(cp_a: np.ndarray, cp_b: np.ndarray) -> np.ndarray:
    """Symmetry-aware control-point distance between grasps [m] (Contact-GraspNet).

    The mean Euclidean distance between corresponding control points, taking the smaller
    of the direct and the finger-swapped correspondence, since a parallel-jaw grasp
    rotated 180 deg about its approach axis is the same grasp.

    Args:
        cp_a: (..., 5, 3) control points.
        cp_b: (..., 5, 3), broadcastable against cp_a.
    Returns:
        (...) distances [m].
    """
    direct = np.linalg.norm(cp_a - cp_b, axis=-1).mean(-1)
    swapped = np.linalg.norm(cp_a - cp_b[..., gripper.SYMMETRIC_PERMUTATION, :], axis=-1).mean(-1)
    return np.minimum(direct, swapped)
