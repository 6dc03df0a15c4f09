"""The one rule an object cloud meets wherever it enters a computation.

The network, the cloud baselines, the refinement and the planner all take the observed
object cloud; they check it with this one function, so a cloud one accepts the others
accept too.
"""

from __future__ import annotations

import numpy as np

from grasping.errors import InvalidCloudError

MIN_POINTS = 64
"""Points an object cloud needs: fewer is noise or a sliver, not an object for two hands."""


def check_object_cloud(points: object) -> np.ndarray:
    """The cloud as a float64 (N, 3) array of finite points, N >= `MIN_POINTS`.

    Raises:
        InvalidCloudError: saying what is wrong (not numeric, not (N, 3), empty, NaN, too few).
    """
    try:
        cloud = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise InvalidCloudError(f"a point cloud must be a numeric (N, 3) array: {error}") from error
    if cloud.ndim != 2 or cloud.shape[1] != 3:
        raise InvalidCloudError(f"a point cloud must have shape (N, 3), got {cloud.shape}")
    if len(cloud) == 0:
        raise InvalidCloudError("the point cloud is empty; the object was not seen (check the crop and cameras)")
    bad = ~np.isfinite(cloud).all(axis=1)
    if bad.any():
        raise InvalidCloudError(
            f"the point cloud has {int(bad.sum())} points with NaN or infinite coordinates; drop them first"
        )
    if len(cloud) < MIN_POINTS:
        raise InvalidCloudError(f"the point cloud has {len(cloud)} points; at least {MIN_POINTS} are needed")
    return cloud
