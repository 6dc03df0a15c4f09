"""Grasp diversity: how much of an object the successful grasps cover (PointNetGPD-style).

Each gripper is simplified to its closing region (`robotiq_2f140.closing_region(width)`,
the box swept between the pads). Diversity is the percentage of the object's surface
points that lie inside the closing region of at least one successful gripper; a point
covered by several grippers counts once. Both grasps of every successful pair count.
"""

from __future__ import annotations

import numpy as np
import trimesh

from grasping.candidates import GraspCandidates
from grasping.grasp import BimanualGrasp
from robots import robotiq_2f140 as gripper
from sim_cell.errors import DiversityError

DEFAULT_POINTS = 2048


def surface_points(mesh: object, n: int = DEFAULT_POINTS, seed: int = 0) -> np.ndarray:
    """`n` points sampled uniformly (by area) on a trimesh's surface, (n, 3) [m], seeded."""
    if n < 1:
        raise DiversityError(f"need at least 1 surface point, got n = {n}")
    points, _ = trimesh.sample.sample_surface(mesh, int(n), seed=int(seed))
    return np.asarray(points, dtype=np.float64)


def covered_points(points: np.ndarray, poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """Which points lie in any gripper's closing region.

    Args:
        points: (N, 3) object points [m], same frame as the poses.
        poses: (G, 4, 4) T_frame_grasp of the grippers.
        widths: (G,) opening widths [m].
    Returns:
        (N,) bool.
    """
    points = np.asarray(points, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    widths = np.asarray(widths, dtype=np.float64).reshape(-1)
    if points.ndim != 2 or points.shape[1] != 3 or not np.all(np.isfinite(points)):
        raise DiversityError(f"points must be a finite (N, 3) array, got shape {points.shape}")
    if len(poses) != len(widths):
        raise DiversityError(f"{len(poses)} gripper poses but {len(widths)} widths")
    covered = np.zeros(len(points), dtype=bool)
    if len(poses) == 0 or len(points) == 0:
        return covered
    region = gripper.closing_region(gripper.MAX_OPENING)
    centre_z = region.T_grasp_box[2, 3]
    half = np.stack(
        [np.clip(widths, 0.0, gripper.MAX_OPENING) / 2, np.full_like(widths, region.half_extents[1]),
         np.full_like(widths, region.half_extents[2])], axis=-1
    )  # (G, 3)  # fmt: skip
    R = poses[:, :3, :3]  # (G, 3, 3)
    t = poses[:, :3, 3]  # (G, 3)
    for start in range(0, len(poses), 64):  # bound memory: (64, N, 3)
        sl = slice(start, start + 64)
        local = np.einsum("gji,gnj->gni", R[sl], points[None] - t[sl, None])  # (g, N, 3)
        local[..., 2] -= centre_z
        inside = np.all(np.abs(local) <= half[sl, None], axis=-1)  # (g, N)
        covered |= inside.any(axis=0)
    return covered


def diversity(points: np.ndarray, successful_pairs: GraspCandidates | list[BimanualGrasp]) -> float:
    """Percentage [0, 100] of `points` covered by the closing regions of the successful pairs.

    Args:
        points: (N, 3) object surface points in the pairs' frame.
        successful_pairs: the pairs that succeeded (both grasps of each count).
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or len(points) == 0:
        raise DiversityError(f"diversity needs a non-empty (N, 3) point array, got shape {points.shape}")
    if not isinstance(successful_pairs, GraspCandidates):
        successful_pairs = GraspCandidates.from_pairs(list(successful_pairs))
    if len(successful_pairs) == 0:
        return 0.0
    poses = successful_pairs.poses.reshape(-1, 4, 4)
    widths = successful_pairs.widths.reshape(-1)
    return 100.0 * float(covered_points(points, poses, widths).mean())
