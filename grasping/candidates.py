"""Ranked bimanual grasp candidates as arrays: what every grasp source hands the planner.

A candidate is a pair of grasps (T_frame_grasp poses, opening widths) and a quality in
[0, 1]; which arm takes which grasp is the planner's decision (ARCHITECTURE.md). Sources
(the network, the cloud sampler, the simulator's oracle) produce a `GraspCandidates`,
filters select rows of it with a mask or an index array, and the planner walks it best
first. `origin` keeps, through every selection, each row's index in the source's own
output, so a report can say which proposal a planned pair was.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasping.errors import InvalidGraspError
from grasping.grasp import BimanualGrasp, Grasp, control_point_distance, poses_to_control_points
from grasping.grasp_set import GraspSet


@dataclass(frozen=True, eq=False)
class GraspCandidates:
    """M bimanual pairs.

    Attributes:
        poses: (M, 2, 4, 4) T_frame_grasp of both grasps of each pair.
        widths: (M, 2) opening widths [m], within the 2F-140 stroke.
        quality: (M,) the source's score in [0, 1]; higher is better.
        source: name of the grasp source that made them ("bigraspformer", "analytic", ...).
        origin: (M,) int, each pair's index in the source's own output.
    """

    poses: np.ndarray
    widths: np.ndarray
    quality: np.ndarray
    source: str = ""
    origin: np.ndarray | None = None

    def __post_init__(self) -> None:
        poses = np.asarray(self.poses, dtype=np.float64)
        if poses.ndim != 4 or poses.shape[1:] != (2, 4, 4):
            raise InvalidGraspError(f"candidate poses must be (M, 2, 4, 4), got shape {poses.shape}")
        M = len(poses)
        widths = np.asarray(self.widths, dtype=np.float64).reshape(M, 2) if M else np.zeros((0, 2))
        quality = np.asarray(self.quality, dtype=np.float64).reshape(-1)
        if quality.shape != (M,):
            raise InvalidGraspError(f"{M} candidate pairs but {quality.shape[0]} qualities")
        if not np.all(np.isfinite(quality)):
            raise InvalidGraspError("candidate qualities contain NaN or infinite values")
        # GraspSet checks every pose is a rotation and every width is within the stroke.
        grasps = GraspSet(poses.reshape(-1, 4, 4), widths.reshape(-1))
        origin = np.arange(M) if self.origin is None else np.asarray(self.origin, dtype=np.int64).reshape(-1)
        if origin.shape != (M,):
            raise InvalidGraspError(f"{M} candidate pairs but {origin.shape[0]} origin indices")
        object.__setattr__(self, "poses", grasps.poses.reshape(M, 2, 4, 4))
        object.__setattr__(self, "widths", grasps.widths.reshape(M, 2))
        object.__setattr__(self, "quality", quality)
        object.__setattr__(self, "origin", origin)

    # -- making them ------------------------------------------------------------------

    @classmethod
    def empty(cls, source: str = "") -> GraspCandidates:
        return cls(np.zeros((0, 2, 4, 4)), np.zeros((0, 2)), np.zeros(0), source)

    @classmethod
    def from_pairs(cls, pairs: list[BimanualGrasp], source: str = "") -> GraspCandidates:
        """From `BimanualGrasp` objects, in their order."""
        if not pairs:
            return cls.empty(source)
        poses = np.array([[p.first.pose, p.second.pose] for p in pairs])
        widths = np.array([[p.first.width, p.second.width] for p in pairs])
        return cls(poses, widths, np.array([p.quality for p in pairs]), source)

    @classmethod
    def concatenate(cls, parts: list[GraspCandidates], source: str | None = None) -> GraspCandidates:
        """Rows of every part in turn; `origin` is kept as each part had it."""
        parts = [p for p in parts if len(p)]
        name = source if source is not None else (parts[0].source if parts else "")
        if not parts:
            return cls.empty(name)
        return cls(
            np.concatenate([p.poses for p in parts]),
            np.concatenate([p.widths for p in parts]),
            np.concatenate([p.quality for p in parts]),
            name,
            np.concatenate([p.origin for p in parts]),
        )

    # -- selecting them ---------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.poses)

    def __getitem__(self, index: int | slice | np.ndarray) -> GraspCandidates:
        """Rows by int, slice, index array or boolean mask (an int gives one row)."""
        if isinstance(index, (int, np.integer)):
            index = np.array([int(index)])
        return GraspCandidates(
            self.poses[index], self.widths[index], self.quality[index], self.source, self.origin[index]
        )

    def ranked(self) -> GraspCandidates:
        """The same pairs, best quality first (stable for ties)."""
        return self[np.argsort(-self.quality, kind="stable")]

    def top(self, k: int | None) -> GraspCandidates:
        """The first `k` rows (all of them for None)."""
        return self if k is None else self[: max(int(k), 0)]

    # -- using them -------------------------------------------------------------------

    def transformed(self, T_new_frame: np.ndarray) -> GraspCandidates:
        """The same pairs in another frame: T_new_frame @ T_frame_grasp."""
        T = np.asarray(T_new_frame, dtype=np.float64)
        return GraspCandidates(T @ self.poses, self.widths, self.quality, self.source, self.origin)

    def control_points(self) -> np.ndarray:
        """(M, 2, 5, 3) both grippers' control points (`grasping.grasp`) in the poses' frame."""
        M = len(self)
        return poses_to_control_points(self.poses.reshape(-1, 4, 4), self.widths.reshape(-1)).reshape(M, 2, 5, 3)

    def pair_distance(self, other: GraspCandidates) -> np.ndarray:
        """(M, K) [m] how far each pair here is from each pair of `other` (same frame).

        The larger of the two grasps' symmetric control-point distances, in the better of
        the two ways of matching the grasps (a pair's grasps have no order).
        """
        a = self.control_points()[:, None, :, None]  # (M, 1, 2, 1, 5, 3)
        b = other.control_points()[None, :, None, :]  # (1, K, 1, 2, 5, 3)
        d = control_point_distance(a, b)  # (M, K, 2, 2): grasp i here against grasp j there
        same = np.maximum(d[..., 0, 0], d[..., 1, 1])
        swapped = np.maximum(d[..., 0, 1], d[..., 1, 0])
        return np.minimum(same, swapped)

    def grasps(self, side: int) -> GraspSet:
        """Grasp `side` (0 or 1) of every pair as a `GraspSet`."""
        if side not in (0, 1):
            raise InvalidGraspError(f"a pair has grasps 0 and 1, got {side!r}")
        return GraspSet(self.poses[:, side], self.widths[:, side])

    def pair(self, i: int) -> BimanualGrasp:
        """Row `i` as a `BimanualGrasp`."""
        first = Grasp(self.poses[i, 0], float(self.widths[i, 0]))
        second = Grasp(self.poses[i, 1], float(self.widths[i, 1]))
        return BimanualGrasp(first, second, float(self.quality[i]))

    def to_pairs(self) -> list[BimanualGrasp]:
        """Every row as a `BimanualGrasp`, in order (for reports and small callers)."""
        return [self.pair(i) for i in range(len(self))]
