"""A batch of parallel-jaw grasps as arrays: the vectorised counterpart of `Grasp`.

Poses are T_frame_grasp in whatever frame the caller works in (the dataset uses the
object frame); the convention of the grasp frame is the one of `grasping.grasp`
(z approach, x closing, origin at the base of the fingers).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasping.errors import InvalidGraspError
from grasping.grasp import Grasp, poses_to_control_points
from robots import robotiq_2f140 as gripper


def _check_poses(poses: np.ndarray) -> np.ndarray:
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise InvalidGraspError(f"grasp poses must be (N, 4, 4), got shape {poses.shape}")
    if not np.all(np.isfinite(poses)):
        raise InvalidGraspError("grasp poses contain NaN or infinite values")
    R = poses[:, :3, :3]
    orthonormal = np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max(axis=(1, 2)) < 1e-5
    proper = np.linalg.det(R) > 0 if len(poses) else np.ones(0, bool)
    bad = np.flatnonzero(~(orthonormal & proper))
    if bad.size:
        raise InvalidGraspError(f"grasp poses {bad[:5].tolist()} are not rotations (orthonormal, determinant +1)")
    if len(poses) and not np.allclose(poses[:, 3], [0.0, 0.0, 0.0, 1.0]):
        raise InvalidGraspError("every grasp pose's last row must be [0, 0, 0, 1]")
    return poses


@dataclass(frozen=True)
class GraspSet:
    """N grasps: poses (N, 4, 4) T_frame_grasp and opening widths (N,) [m].

    Widths must lie within the 2F-140 stroke [0, MAX_OPENING]. Indexing with an int,
    slice, index array or boolean mask returns a `GraspSet` (an int gives one of length 1).
    """

    poses: np.ndarray
    widths: np.ndarray

    def __post_init__(self) -> None:
        poses = _check_poses(self.poses)
        widths = np.asarray(self.widths, dtype=np.float64).reshape(-1)
        if widths.shape != (len(poses),):
            raise InvalidGraspError(f"{len(poses)} grasp poses but {widths.shape[0]} widths")
        out = ~np.isfinite(widths) | (widths < -1e-9) | (widths > gripper.MAX_OPENING + 1e-9)
        if np.any(out):
            raise InvalidGraspError(
                f"grasp widths {widths[out][:5].tolist()} m are outside the 2F-140 stroke [0, {gripper.MAX_OPENING}] m"
            )
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "widths", np.clip(widths, 0.0, gripper.MAX_OPENING))

    @classmethod
    def empty(cls) -> GraspSet:
        return cls(np.zeros((0, 4, 4)), np.zeros(0))

    @classmethod
    def from_grasps(cls, grasps: list[Grasp]) -> GraspSet:
        if not grasps:
            return cls.empty()
        return cls(np.stack([g.pose for g in grasps]), np.array([g.width for g in grasps]))

    @classmethod
    def concatenate(cls, sets: list[GraspSet]) -> GraspSet:
        sets = [s for s in sets if len(s)]
        if not sets:
            return cls.empty()
        return cls(np.concatenate([s.poses for s in sets]), np.concatenate([s.widths for s in sets]))

    def __len__(self) -> int:
        return len(self.poses)

    def __getitem__(self, index: int | slice | np.ndarray) -> GraspSet:
        if isinstance(index, (int, np.integer)):
            index = [int(index)]
        return GraspSet(self.poses[index], self.widths[index])

    @property
    def positions(self) -> np.ndarray:
        """Grasp-frame origins [m], (N, 3)."""
        return self.poses[:, :3, 3]

    @property
    def approaches(self) -> np.ndarray:
        """Approach directions (grasp z), (N, 3)."""
        return self.poses[:, :3, 2]

    @property
    def closings(self) -> np.ndarray:
        """Closing directions (grasp x), (N, 3)."""
        return self.poses[:, :3, 0]

    @property
    def centers(self) -> np.ndarray:
        """Points between the pad centres, where the object is held [m], (N, 3)."""
        return self.positions + gripper.GRASP_DEPTH * self.approaches

    def control_points(self) -> np.ndarray:
        """Control points of every grasp in the poses' frame, (N, 5, 3)."""
        return poses_to_control_points(self.poses, self.widths)

    def transformed(self, T_new_frame: np.ndarray) -> GraspSet:
        """The same grasps expressed in another frame: T_new_frame @ T_frame_grasp."""
        return GraspSet(np.asarray(T_new_frame, dtype=np.float64) @ self.poses, self.widths)

    def to_grasps(self) -> list[Grasp]:
        return [Grasp(p, float(w)) for p, w in zip(self.poses, self.widths)]
