"""Normals and farthest-point sampling of the merged object cloud."""

from __future__ import annotations

import numpy as np
import open3d as o3d

from perception.errors import RegistrationError
from perception.icp import point_cloud


def oriented_normals(points: np.ndarray, viewpoint: np.ndarray, neighbours: int = 16) -> np.ndarray:
    """(N, 3) unit normals of (N, 3) `points` [m], flipped to face `viewpoint` ((3,) or (N, 3)).

    Every point was seen from its camera, so the surface faces that camera: this orients
    the normals outward. Normals come from the plane of the `neighbours` nearest points.
    """
    pcd = point_cloud(points)
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=neighbours))
    normals = np.asarray(pcd.normals)
    flip = np.einsum("ij,ij->i", normals, viewpoint - points) < 0
    normals[flip] *= -1.0
    return normals


def farthest_point_sample(
    points: np.ndarray, normals: np.ndarray, n_points: int, rng: np.random.Generator, oversample: float = 2.5
) -> tuple[np.ndarray, np.ndarray, int]:
    """Exactly `n_points` points (and their normals) spread by farthest-point sampling.

    The cloud is first voxel-thinned to about `oversample` x n_points (FPS cost grows with
    the input size). If it has fewer than n_points, all are kept and the rest are drawn
    again at random (with `rng`). Returns (points (n, 3), normals (n, 3), n_unique).
    """
    if n_points <= 0:
        raise RegistrationError(f"n_points must be a positive integer, got {n_points}")
    if len(points) == 0:
        raise RegistrationError("no object points left to sample from")
    pcd = point_cloud(points)
    pcd.normals = o3d.utility.Vector3dVector(np.ascontiguousarray(normals, dtype=np.float64))
    target = int(oversample * n_points)
    if len(points) > target:
        extent = points.max(axis=0) - points.min(axis=0)
        voxel = float(np.sqrt(max(np.sort(extent)[1:].prod(), 1e-6) * 2.0 / target))
        best = pcd
        for _ in range(3):  # area grows as 1 / voxel^2: adjust toward the target count
            thinned = pcd.voxel_down_sample(voxel)
            count = len(thinned.points)
            if count < n_points:
                voxel *= 0.7
                continue
            best = thinned
            if count <= 2 * target:
                break
            voxel *= float(np.sqrt(count / target))
        pcd = best
    if len(pcd.points) > n_points:
        start = int(rng.integers(len(pcd.points)))
        sampled = pcd.farthest_point_down_sample(n_points, start)
        return np.asarray(sampled.points).copy(), _unit(np.asarray(sampled.normals)), n_points
    p, n = np.asarray(pcd.points), np.asarray(pcd.normals)
    extra = rng.integers(0, len(p), size=n_points - len(p))
    index = np.concatenate([np.arange(len(p)), extra])
    return p[index].copy(), _unit(n[index]), len(p)


def _unit(normals: np.ndarray) -> np.ndarray:
    """Renormalise: voxel thinning averages normals, which shortens them."""
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals / np.maximum(length, 1e-12)
