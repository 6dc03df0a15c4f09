"""Visibility consistency of two cameras: no camera may place surface where the other sees through.

A point one camera measured must not lie in space the other camera looked through (its
ray went on to a farther surface). The fraction of such free-space violations measures
how well the two extrinsics agree, including horizontal offsets that ICP on the shared
surfaces cannot observe (a top face shifted within its own plane still fits the plane,
but pokes out of the other camera's view of the object's outline).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from perception.backproject import project
from perception.frame import Frame


def free_space_violations(
    points_world: np.ndarray,
    frame: Frame,
    margin: float,
    frame_object_points: np.ndarray | None = None,
    explained_radius: float = 0.015,
) -> float:
    """Fraction of (N, 3) cell-frame points [m] that `frame`'s camera sees through.

    A point violates when it projects inside the image, in front of the camera, onto a
    valid pixel whose depth is more than `margin` [m] beyond the point's own depth, and
    (if `frame_object_points` (M, 3) are given) lies farther than `explained_radius` [m]
    from all of them: thin parts (rungs, legs) slightly off still count as explained. Points outside
    the image or on invalid pixels count as unknown, not as violations.
    """
    if len(points_world) == 0:
        return 0.0
    h, w = frame.depth.shape
    u, v, z = project(points_world, frame)
    col, row = np.rint(u).astype(np.int64), np.rint(v).astype(np.int64)
    inside = (z > 0) & (col >= 0) & (col < w) & (row >= 0) & (row < h)
    seen = np.zeros(len(points_world))
    seen[inside] = frame.depth[row[inside], col[inside]]
    violating = (seen > 0) & (seen > z + margin)
    if frame_object_points is not None and np.any(violating) and len(frame_object_points):
        candidates = np.flatnonzero(violating)
        distance, _ = cKDTree(frame_object_points).query(
            points_world[candidates], k=1, distance_upper_bound=explained_radius
        )
        violating[candidates[np.isfinite(distance)]] = False
    known = seen > 0
    return float(violating.sum() / max(int(known.sum()), 1))
