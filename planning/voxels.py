"""An object cloud as occupied voxels."""

from __future__ import annotations

import numpy as np

from planning.errors import PlanningError


def voxelize(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """Centres (M, 3) [m] of the occupied voxels of a cloud (N, 3): the mean of each voxel's points."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise PlanningError(f"an object cloud has shape (N, 3), got {points.shape}")
    points = points[np.all(np.isfinite(points), axis=1)]
    if len(points) == 0:
        return np.zeros((0, 3))
    _, inverse, counts = np.unique(_voxel_keys(points, voxel_size), axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = [np.bincount(inverse, weights=points[:, k], minlength=len(counts)) for k in range(3)]
    return np.stack(sums, axis=1) / counts[:, None]


def _voxel_keys(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """Each point's voxel as one integer (N,) in the order of its (x, y, z) indices, or the
    indices (N, 3) themselves where the cloud spans too many voxels for one integer.
    Sorting one integer is several times faster than sorting rows."""
    keys = np.floor(points / voxel_size).astype(np.int64)
    keys -= keys.min(axis=0)
    extent = keys.max(axis=0) + 1
    if float(np.prod(extent.astype(np.float64))) >= 2.0**62:
        return keys
    return (keys[:, 0] * extent[1] + keys[:, 1]) * extent[2] + keys[:, 2]
