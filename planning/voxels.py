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
    keys = np.floor(points / voxel_size).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    centres = np.zeros((len(counts), 3))
    np.add.at(centres, inverse, points)
    return centres / counts[:, None]
